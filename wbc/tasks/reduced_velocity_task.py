r"""ReducedVelocityTask: ask for a given reduced velocity, :math:`\|u - u_0\|_W`.

The Jacobian is :math:`L^T` with :math:`W = L L^T` (identity by default), so
the weighted residual is :math:`\|L^T(u - u_0)\|`. It is the second level of
the paper's scheme (eq. 18: :math:`u_0` in the null space of the task) and a
regulariser. At torque level it asks for
:math:`\dot u = \dot u_0 - K_d (u - u_0)`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.exceptions import TaskDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task


class ReducedVelocityTask(Task):
    r"""Track a reduced velocity :math:`u_0` (and acceleration :math:`\dot u_0`).

    Args:
        robot: The robot.
        velocity: :math:`u_0`, shape (nu,); default zeros (damping).
        acceleration: :math:`\dot u_0` for the torque level, shape (nu,).
        metric: Symmetric positive definite W, shape (nu, nu); default I.
        weight: Weight per coordinate of :math:`L^T u`.
        priority: Hierarchy level (0 highest).
        name: Status name; default ``"reduced_velocity"``.
        kd: Torque-level damping [1/s] (default 0: :math:`\dot u_0` as is).

    Raises:
        TaskDefinitionError: for bad sizes, NaN or a metric that is not SPD.
    """

    error_unit = "u"

    def __init__(
        self,
        robot: MobileManipulator,
        velocity: npt.ArrayLike | None = None,
        acceleration: npt.ArrayLike | None = None,
        metric: npt.ArrayLike | None = None,
        weight: npt.ArrayLike = 1.0,
        priority: int = 0,
        name: str | None = None,
        kd: float = 0.0,
    ) -> None:
        self.robot = robot
        nu = robot.nu
        if metric is None:
            self._L_T = np.eye(nu)
        else:
            W = np.array(metric, dtype=float)
            if (
                W.shape != (nu, nu)
                or not np.all(np.isfinite(W))
                or not np.allclose(W, W.T)
            ):
                raise TaskDefinitionError(
                    f"metric must be a finite symmetric ({nu}, {nu}) matrix"
                )
            try:
                self._L_T = np.linalg.cholesky(W).T
            except np.linalg.LinAlgError as exc:
                raise TaskDefinitionError("metric must be positive definite") from exc
        self._L_T.flags.writeable = False
        super().__init__(nu, weight, 0.0, priority, name, 0.0, kd)
        self.velocity = np.zeros(nu)
        self.acceleration = np.zeros(nu)
        self.set_target(velocity, acceleration)

    def _default_name(self) -> str:
        return "reduced_velocity"

    def set_target(
        self,
        velocity: npt.ArrayLike | None = None,
        acceleration: npt.ArrayLike | None = None,
    ) -> None:
        r"""Set :math:`u_0` and :math:`\dot u_0` (None: zeros), shape (nu,).

        Raises:
            TaskDefinitionError: for a wrong size or NaN.
        """
        for attr, value in (("velocity", velocity), ("acceleration", acceleration)):
            v = (
                np.zeros(self.dimension)
                if value is None
                else np.array(value, dtype=float)
            )
            if v.shape != (self.dimension,) or not np.all(np.isfinite(v)):
                raise TaskDefinitionError(
                    f"{self.name}: {attr} must be finite, shape ({self.dimension},), "
                    "got "
                    f"{value!r}"
                )
            setattr(self, attr, v)

    def compute_error(self, state: RobotState) -> np.ndarray:
        """No position error: zeros, shape (nu,)."""
        return np.zeros(self.dimension)

    def compute_jacobian(self, state: RobotState) -> np.ndarray:
        """:math:`L^T`, shape (nu, nu)."""
        return self._L_T

    def compute_reference_velocity(self, state: RobotState) -> np.ndarray:
        """:math:`L^T u_0`, shape (nu,)."""
        return self._L_T @ self.velocity

    def compute_reference_acceleration(self, state: RobotState) -> np.ndarray:
        r""":math:`L^T \dot u_0`, shape (nu,)."""
        return self._L_T @ self.acceleration

    def __repr__(self) -> str:
        return f"ReducedVelocityTask(name={self.name!r}, kd={self.kd})"
