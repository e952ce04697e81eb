r"""MotorVelocityLimit: every motor within its rated speed, :math:`|M(q)u| \le c_{max}`.

The motor rates are a linear map of u (arm joint rates, wheel spin rates
:math:`-J_2^{-1}J_1\Sigma u_{mobp}`, steering rates; eq. 9–13):
``state.motor_rate_map`` :math:`= M^T S(q)`, shape (n_motors, nu).

A physical limit: not relaxable by default (``relaxable=False``). When the
constraints of a tick cannot all hold, the controllers relax the others
(joint dampers, obstacle dampers, acceleration limits) or brake, but never
command a motor beyond its rating.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.constraints._limits import motor_limits
from wbc.constraints.constraint import Bounds, Constraint, Inequality
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState


class MotorVelocityLimit(Constraint):
    r"""Keep each motor within its rated speed: :math:`|M(q) u| \le c_{max}`.

    Args:
        robot: The robot.
        rate_max: Limits [rad/s or m/s], scalar or (n_motors,); default
            ``robot.motor_velocity_limit``.
        scale: Factor applied to the limits (e.g. 0.9 for a margin).
        name: Status name.
        priority: 0 is the most important.
        relaxable: Let a controller exceed the rating when the constraints
            of a tick contradict each other (False: relax the others or brake).

    Raises:
        ConstraintDefinitionError: for bad limits or scale.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        rate_max: npt.ArrayLike | None = None,
        scale: float = 1.0,
        name: str = "motor_velocity_limit",
        priority: int = 0,
        relaxable: bool = False,
    ) -> None:
        super().__init__(name, priority, relaxable=relaxable)
        self.rate_max = motor_limits(  # (n_motors,) [rad/s]
            rate_max, robot.motor_velocity_limit, robot.n_motors, scale, name
        )
        self._lower = -self.rate_max

    def compute_inequalities(self, state: RobotState, dt: float) -> Inequality:
        r""":math:`[M; -M] u \le [c_{max}; c_{max}]` (see :meth:`compute_bounds`)."""
        M, lower, upper, _ = self.compute_bounds(state, dt)
        return Inequality(
            G=np.vstack([M, -M]), h=np.concatenate([upper, -lower]), variable="u"
        )

    def compute_bounds(self, state: RobotState, dt: float) -> Bounds:
        r""":math:`-c_{max} \le M u \le c_{max}`, held to the end of the tick.

        With steered wheels M depends on q: at the end of the tick the rates
        are :math:`(M + \Delta t\,\dot M)u`. With :math:`\delta = \Delta t\,
        \dot M u` (the current u; the error is second order in
        :math:`\Delta t`) the bound on the side the rates drift to is
        tightened by :math:`|\delta|`, so the rates stay within the ratings
        both now and after the tick (a torque-level controller could not
        bring a motor that drifted past its rating back in one tick).

        Decision (torque level): when a rate is past its bound by more than
        the torques can take back in one tick, these rows and the torque
        limits have no common point. The bound is not moved (a physical
        limit, and the same rows serve the velocity level, where they always
        hold at u = 0); the controller brakes, and the torque-level brake
        (:func:`wbc.controllers.safe_command.torque_brake`) breaks the rows by
        the least amount the torque limits allow, so the excess never grows
        and the state comes back within the ratings as fast as the torques
        can. Known limit of the tightening: :math:`\delta` is linear about
        the current u, so a command that reverses a steering rate near a
        steering singularity (the wheel rates then change by several rad/s
        per 0.01 rad of steering), or a castor that swivels fast, leaves the
        state past a rating after the tick.
        """
        M = state.motor_rate_map
        if state.robot.platform.n_steered == 0 or not dt > 0.0:  # M constant
            return Bounds(M, self._lower, self.rate_max, "u")
        drift = dt * state.drift_joint_acceleration[state.robot.motor_v_index]
        lower = self._lower - np.minimum(drift, 0.0)
        upper = self.rate_max - np.maximum(drift, 0.0)
        return Bounds(M, np.minimum(lower, 0.0), np.maximum(upper, 0.0), "u")

    def __repr__(self) -> str:
        return f"MotorVelocityLimit(rate_max={np.round(self.rate_max, 3)})"
