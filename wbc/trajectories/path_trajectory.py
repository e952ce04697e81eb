"""PathTrajectory: a geometric path covered with a time law, orientation by log/exp."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc.exceptions import TaskDefinitionError
from wbc.trajectories._pose import as_pose, as_vector3
from wbc.trajectories.path import Path
from wbc.trajectories.time_law import TimeLaw
from wbc.trajectories.trajectory import Trajectory
from wbc.trajectories.trajectory_sample import TrajectorySample


class PathTrajectory(Trajectory):
    r"""Position along a path and orientation along a geodesic, one time law for both.

    With :math:`(\sigma, \sigma', \sigma'')` from the time law at ``s``:

    .. math::

        p &= p(\sigma), \quad \dot p = p_\sigma \sigma', \quad
        \ddot p = p_{\sigma\sigma} \sigma'^2 + p_\sigma \sigma'' \\
        R &= \exp([\sigma w]_\times) R_0, \quad \omega = w \sigma', \quad
        \dot\omega = w \sigma''

    where :math:`w` is the world-frame rotation vector from :math:`R_0` to the
    final orientation, :math:`w = R_0 \log(R_0^T R_1)` (SLERP: the shortest
    rotation, about a fixed axis). The orientation therefore stays on SO(3).

    Args:
        path: Geometric path.
        time_law: Progress along it.
        rotation: :math:`R_0` (3, 3), or any pose-like (``pin.SE3``, (4, 4))
            whose rotation is taken; identity if None.
        rotation_end: :math:`R_1`, same forms; defaults to ``rotation``
            (constant orientation).
        rotation_vector: :math:`w` (3,) [rad] in world axes, instead of
            ``rotation_end`` (for turns of more than :math:`\pi`).
    """

    def __init__(
        self,
        path: Path,
        time_law: TimeLaw,
        rotation: Any = None,
        rotation_end: Any = None,
        rotation_vector: npt.ArrayLike | None = None,
    ) -> None:
        self.path = path
        self.time_law = time_law
        self.rotation_start = _as_rotation(rotation, "rotation")
        if rotation_end is not None and rotation_vector is not None:
            raise TaskDefinitionError("give rotation_end or rotation_vector, not both")
        if rotation_vector is not None:
            self.rotation_vector = as_vector3(rotation_vector, "rotation_vector [rad]")
        elif rotation_end is not None:
            R1 = _as_rotation(rotation_end, "rotation_end")
            R0 = self.rotation_start
            self.rotation_vector = R0 @ pin.log3(R0.T @ R1)  # (3,) world
        else:
            self.rotation_vector = np.zeros(3)

    @property
    def duration(self) -> float:
        """Nominal duration [s] (the time law's)."""
        return self.time_law.duration

    def sample(self, s: float) -> TrajectorySample:
        """Pose, velocity and acceleration at path parameter ``s`` [s]."""
        sigma, d_sigma, dd_sigma = self.time_law.evaluate(s)
        p, dp, ddp = self.path.evaluate(sigma)
        w = self.rotation_vector
        return TrajectorySample(
            s=s,
            position=p,
            rotation=pin.exp3(sigma * w) @ self.rotation_start,
            linear_velocity=dp * d_sigma,
            angular_velocity=w * d_sigma,
            linear_acceleration=ddp * d_sigma**2 + dp * dd_sigma,
            angular_acceleration=w * dd_sigma,
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.path!r}, {self.time_law!r})"


def _as_rotation(value: Any, name: str) -> np.ndarray:
    if value is None:
        return np.eye(3)
    array = None
    if not isinstance(value, pin.SE3) and not hasattr(value, "rotation"):
        array = np.asarray(value, dtype=float)
    if array is not None and array.shape == (3, 3):
        value = np.block(
            [[array, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]
        )
    return as_pose(value, name)[0]
