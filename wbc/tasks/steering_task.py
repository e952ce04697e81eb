r"""SteeringTask: the :math:`\beta_c` rows of :math:`z` (eq. 14–15).

:math:`\dot\beta_c = u_{st}`, so the Jacobian is the rows of the identity on
:math:`u_{st}` of :math:`\bar B` (eq. 17) and the drift is zero.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.exceptions import TaskDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.posture_task import wrap_angle
from wbc.tasks.task import Task


class SteeringTask(Task):
    """Drive the steering angles of the centred orientable wheels to targets.

    Args:
        robot: The robot; it needs delta_st >= 1.
        target: Steering angles [rad], shape (delta_st,); default zeros.
        weight: Weight per wheel [1/rad].
        gain: :math:`K` [1/s].
        priority: Hierarchy level (0 highest).
        name: Status name; default ``"steering"``.
        kp: Torque-level stiffness [1/s²].
        kd: Torque-level damping [1/s].

    Raises:
        TaskDefinitionError: if the robot has no centred steered wheel, or for
            a bad target.
    """

    error_unit = "rad"

    def __init__(
        self,
        robot: MobileManipulator,
        target: npt.ArrayLike | None = None,
        weight: npt.ArrayLike = 1.0,
        gain: float = 1.0,
        priority: int = 0,
        name: str | None = None,
        kp: float | None = None,
        kd: float | None = None,
    ) -> None:
        if robot.delta_st == 0:
            raise TaskDefinitionError(
                f"robot {robot.name!r} of type {robot.platform.type} has no centred "
                "steered wheel (delta_st = 0): a steering task needs delta_st >= 1"
            )
        self.robot = robot
        self._centered = np.asarray(robot.platform.centered_in_steered, dtype=int)
        self._jacobian = np.zeros((robot.delta_st, robot.nu))
        self._jacobian[np.arange(robot.delta_st), robot.idx_u_st] = 1.0
        self._jacobian.flags.writeable = False
        super().__init__(robot.delta_st, weight, gain, priority, name, kp, kd)
        self.target = np.zeros(self.dimension)
        if target is not None:
            self.set_target(target)

    def _default_name(self) -> str:
        return "steering"

    def set_target(self, target: npt.ArrayLike) -> None:
        """Set the steering angle targets [rad], shape (delta_st,).

        Raises:
            TaskDefinitionError: for a wrong size or NaN.
        """
        t = np.array(target, dtype=float).ravel()
        if t.shape != (self.dimension,) or not np.all(np.isfinite(t)):
            raise TaskDefinitionError(
                f"{self.name}: target must be {self.dimension} finite angles [rad], "
                "got "
                f"{target!r}"
            )
        self.target = t

    def compute_error(self, state: RobotState) -> np.ndarray:
        r""":math:`\beta_c - \beta_{c,d}` wrapped to [-pi, pi) [rad], (delta_st,)."""
        return wrap_angle(state.steering_angles[self._centered] - self.target)

    def compute_jacobian(self, state: RobotState) -> np.ndarray:
        """Rows of the identity on :math:`u_{st}`, shape (delta_st, nu)."""
        return self._jacobian

    def __repr__(self) -> str:
        return f"SteeringTask(target={np.round(self.target, 4)}, gain={self.gain})"
