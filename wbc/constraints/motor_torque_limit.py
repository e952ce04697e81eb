r"""MotorTorqueLimit: :math:`|\Gamma| \le \Gamma_{max}` (torque level).

A physical limit: it is never relaxed (``relaxable=False``); when nothing
within it satisfies the other constraints, the controller relaxes those or
brakes.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.constraints._limits import motor_limits
from wbc.constraints.constraint import (
    Bounds,
    Constraint,
    Inequality,
    identity_rows,
)
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState


class MotorTorqueLimit(Constraint):
    """Keep each motor torque within its rating.

    Args:
        robot: The robot.
        torque_max: Limits [N·m or N], scalar or (n_motors,); default
            ``robot.motor_torque_limit``.
        scale: Factor applied to the limits.
        name: Status name.
        priority: 0 is the most important.

    Raises:
        ConstraintDefinitionError: for bad limits or scale.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        torque_max: npt.ArrayLike | None = None,
        scale: float = 1.0,
        name: str = "motor_torque_limit",
        priority: int = 0,
    ) -> None:
        super().__init__(name, priority, relaxable=False)
        self.torque_max = motor_limits(
            torque_max, robot.motor_torque_limit, robot.n_motors, scale, name
        )
        eye = identity_rows(robot.n_motors)
        self._inequality = Inequality(
            G=np.vstack([eye, -eye]),
            h=np.concatenate([self.torque_max, self.torque_max]),
            variable="torque",
        )
        lower = -self.torque_max
        for bound in (self.torque_max, lower):  # shared by every tick's Bounds
            bound.setflags(write=False)
        self._bounds = Bounds(eye, lower, self.torque_max, "torque")

    def compute_inequalities(self, state: RobotState, dt: float) -> Inequality:
        r""":math:`[I; -I]\Gamma \le [\Gamma_{max}; \Gamma_{max}]`."""
        return self._inequality

    def compute_bounds(self, state: RobotState, dt: float) -> Bounds:
        r""":math:`-\Gamma_{max} \le \Gamma \le \Gamma_{max}`."""
        return self._bounds

    def __repr__(self) -> str:
        return f"MotorTorqueLimit(torque_max={np.round(self.torque_max, 3)})"
