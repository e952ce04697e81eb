r"""PlatformVelocityLimit: each mobility parameter within a bound, |u_mobp,i| <= η_max.

:math:`u_{mobp}` (eq. 12) is the platform's own velocity: the twist is
:math:`\Sigma(\beta_c)\,u_{mobp}`, so its units are those of
:math:`\Sigma`'s columns (README, "What u_mobp means on each platform
type"): [m/s, m/s, rad/s] on an omnidirectional base, [m/s, rad/s] on a
differential drive, and on steered bases a speed along the motion the
steering allows.

Why bound it: on a steered base near a steering singularity (the axles of a
(1,2) base's two steered wheels on the line between them, where
:math:`\Sigma` loses rank) a modest twist needs a mobility parameter that
grows without bound, and with it the velocity terms of :math:`\bar n` the
torques must hold. In the soak (twin_steer_ur5, torque level) |Σ| fell
from 0.02 to 0.001 in four ticks while v went from 45 to 168, every motor
still within its rating, and then no torque held the robot: 11–14 ticks over a
rating and 142 with a wrist past its limit. A bound keeps the base out of
that corner whatever the tasks ask.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.constraints.constraint import Bounds, Constraint, Inequality
from wbc.exceptions import ConstraintDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState


class PlatformVelocityLimit(Constraint):
    r"""Keep each platform mobility parameter within :math:`\pm\eta_{max}`.

    Args:
        robot: The robot.
        limit: :math:`\eta_{max}`, scalar or one per component of
            :math:`u_{mobp}` (``robot.delta_mob`` of them), > 0, in the
            units of :math:`u_{mobp}` (module docstring).
        name: Status name.
        priority: 0 is the most important.
        relaxable: False by default: with it the base cannot run into a
            steering singularity however the other rows are relaxed.

    Raises:
        ConstraintDefinitionError: for a wrong size, NaN, or a limit <= 0.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        limit: npt.ArrayLike,
        name: str = "platform_velocity_limit",
        priority: int = 0,
        relaxable: bool = False,
    ) -> None:
        super().__init__(name, priority, relaxable=relaxable)
        n = robot.delta_mob
        try:
            values = np.broadcast_to(np.asarray(limit, dtype=float), (n,)).copy()
        except (TypeError, ValueError) as exc:
            raise ConstraintDefinitionError(
                f"{name}: limit must be a number or one per component of u_mobp "
                f"({n}), got {limit!r}"
            ) from exc
        if not np.all(np.isfinite(values)) or np.any(values <= 0.0):
            raise ConstraintDefinitionError(
                f"{name}: limit must be finite and > 0, got {limit!r}"
            )
        self.limit = values
        E = np.zeros((n, robot.nu))
        E[np.arange(n), robot.idx_u_mobp] = 1.0
        E.setflags(write=False)
        self._E = E
        self._lower = -values

    def compute_inequalities(self, state: RobotState, dt: float) -> Inequality:
        r""":math:`[E; -E]\,u \le [\eta_{max}; \eta_{max}]` on ``u``."""
        return Inequality(
            G=np.vstack([self._E, -self._E]),
            h=np.concatenate([self.limit, self.limit]),
            variable="u",
        )

    def compute_bounds(self, state: RobotState, dt: float) -> Bounds:
        r""":math:`-\eta_{max} \le u_{mobp} \le \eta_{max}`."""
        return Bounds(self._E, self._lower, self.limit, "u")

    def __repr__(self) -> str:
        return f"PlatformVelocityLimit(limit={np.round(self.limit, 3)})"
