"""Read a pose given as ``pin.SE3``, a 4x4 matrix, a position or a sample."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from wbc.exceptions import TaskDefinitionError


def as_pose(
    value: Any, name: str, error: type[Exception] = TaskDefinitionError
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(rotation (3, 3), position (3,))`` of a pose-like value.

    Accepted: ``pin.SE3``; a homogeneous matrix (4, 4); a position (3,) (identity
    rotation); any object with ``rotation`` and ``position`` attributes (such as
    a :class:`~wbc.trajectories.TrajectorySample`).

    Raises:
        error: if the value is none of these, is not finite, or its rotation is
            not in SO(3) (tolerance 1e-6).
    """
    if isinstance(value, pin.SE3):
        rotation, position = np.array(value.rotation), np.array(value.translation)
    elif hasattr(value, "rotation") and hasattr(value, "position"):
        rotation = np.array(value.rotation, dtype=float)
        position = np.array(value.position, dtype=float)
    else:
        try:
            array = np.array(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise error(
                f"{name} must be a pin.SE3, a (4, 4) matrix or a position (3,) [m], "
                f"got {value!r}"
            ) from exc
        if array.shape == (3,):
            rotation, position = np.eye(3), array
        elif array.shape == (4, 4):
            rotation, position = array[:3, :3].copy(), array[:3, 3].copy()
        else:
            raise error(
                f"{name} must be a pin.SE3, a (4, 4) matrix or a position (3,) [m], "
                f"got an array of shape {array.shape}"
            )
    if rotation.shape != (3, 3) or position.shape != (3,):
        raise error(f"{name}: rotation must be (3, 3) and position (3,)")
    if not (np.all(np.isfinite(rotation)) and np.all(np.isfinite(position))):
        raise error(f"{name} must be finite (no NaN or inf)")
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or (
        np.linalg.det(rotation) < 0.0
    ):
        raise error(f"{name}: rotation is not a rotation matrix (R^T R != I or det<0)")
    return rotation, position


def as_vector3(
    value: Any, name: str, error: type[Exception] = TaskDefinitionError
) -> np.ndarray:
    """Return a finite (3,) float vector.

    Raises:
        error: if the value has another shape or is not finite.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} must be a 3-vector, got {value!r}") from exc
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise error(f"{name} must be a finite 3-vector, got {value!r}")
    return array
