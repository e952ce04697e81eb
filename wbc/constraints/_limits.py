"""Checks shared by the motor-limit constraints."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.exceptions import ConstraintDefinitionError


def motor_limits(
    value: npt.ArrayLike | None,
    default: np.ndarray | None,
    n_motors: int,
    scale: float,
    what: str,
) -> np.ndarray:
    """Limits per motor (scalar broadcast), times ``scale``, all finite and > 0.

    Raises:
        ConstraintDefinitionError: for a wrong size, NaN, or a non-positive value.
    """
    try:
        s = float(scale)
    except (TypeError, ValueError) as exc:
        raise ConstraintDefinitionError(
            f"scale must be a number, got {scale!r}"
        ) from exc
    if not np.isfinite(s) or s <= 0.0:
        raise ConstraintDefinitionError(f"scale must be finite and > 0, got {scale!r}")
    if value is None:
        if default is None:
            raise ConstraintDefinitionError(f"{what}: give limits (no default)")
        limits = np.array(default, dtype=float)
    else:
        try:
            limits = np.array(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ConstraintDefinitionError(
                f"{what}: limits must be numbers (one per motor), got {value!r}"
            ) from exc
        if limits.ndim == 0:
            limits = np.full(n_motors, float(limits))
    if limits.shape != (n_motors,):
        raise ConstraintDefinitionError(
            f"{what}: need one limit per motor ({n_motors}), got shape {limits.shape}"
        )
    if not np.all(np.isfinite(limits)) or np.any(limits <= 0.0):
        raise ConstraintDefinitionError(
            f"{what}: limits must be finite and > 0, got {limits}"
        )
    return limits * s
