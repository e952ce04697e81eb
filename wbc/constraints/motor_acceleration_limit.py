r"""MotorAccelerationLimit: :math:`|M\dot u + \dot M u| \le a_{max}` for every motor.

Motor rates are :math:`r = M(q) u` with :math:`M = M^T S` (``motor_rate_map``),
so their acceleration is :math:`\dot r = M\dot u + \dot M u` with
:math:`\dot M = M^T\dot S`. At velocity level the controller substitutes
:math:`\dot u = (u - u_{prev})/\Delta t`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.constraints._limits import motor_limits
from wbc.constraints.constraint import Bounds, Constraint, Inequality
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState


class MotorAccelerationLimit(Constraint):
    """Keep each motor's acceleration within :math:`a_{max}`.

    Args:
        robot: The robot.
        acceleration_max: Limits [rad/s² or m/s²], scalar or (n_motors,).
        scale: Factor applied to the limits.
        name: Status name.
        priority: 0 is the most important (default 1: relaxed before the
            velocity limits when both cannot hold).

    Raises:
        ConstraintDefinitionError: for bad limits or scale.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        acceleration_max: npt.ArrayLike,
        scale: float = 1.0,
        name: str = "motor_acceleration_limit",
        priority: int = 1,
    ) -> None:
        super().__init__(name, priority)
        self.acceleration_max = motor_limits(
            acceleration_max, None, robot.n_motors, scale, name
        )
        self._motor_v_index = robot.motor_v_index

    def compute_inequalities(self, state: RobotState, dt: float) -> Inequality:
        r""":math:`\pm(M\dot u + \dot M u) \le a_{max}` on ``u_dot``."""
        M = state.motor_rate_map  # (n_motors, nu)
        drift = state.drift_joint_acceleration[self._motor_v_index]  # (n_motors,)
        a = self.acceleration_max
        return Inequality(
            G=np.vstack([M, -M]),
            h=np.concatenate([a - drift, a + drift]),
            variable="u_dot",
        )

    def compute_bounds(self, state: RobotState, dt: float) -> Bounds:
        r""":math:`-a_{max} - \dot M u \le M\dot u \le a_{max} - \dot M u`."""
        drift = state.drift_joint_acceleration[self._motor_v_index]  # (n_motors,)
        a = self.acceleration_max
        return Bounds(state.motor_rate_map, -a - drift, a - drift, "u_dot")

    def __repr__(self) -> str:
        a = np.round(self.acceleration_max, 3)
        return f"MotorAccelerationLimit(acceleration_max={a})"
