r"""JointPositionLimit: a velocity damper that never lets an arm joint cross a limit.

With :math:`k = \min(K, 1/\Delta t)`,

.. math::

    -k\,(q - q_{min} - m) \le u_m \le k\,(q_{max} - m - q),

so after the tick :math:`q^+ = q + u_m\Delta t` stays in
:math:`[q_{min} + m, q_{max} - m]` whenever q is (:math:`k\Delta t \le 1`);
a joint already outside is brought back at rate k.

Viability (``torque_aware``, ``deceleration``): the damper alone may ask for
more deceleration than the motor torques give (a joint that arrives fast,
or brakes against gravity), and then breaks. With a braking deceleration a
per joint and side (the torque estimate of :mod:`wbc.constraints._braking`
times ``braking_fraction``, capped by ``deceleration``), the velocity after
the tick toward a limit at distance d is bounded by the viable curve B(d)
of :func:`~wbc.constraints._braking.viable_speed` (k d near the limit, the
discrete braking parabola farther away; Del Prete 2018), so the joint can
always stop in time. A bound the torques cannot reach in this tick (the
estimate changed) is eased to the velocity that braking at
``HOLD_FRACTION`` of the torque-limited deceleration gives, as long as the
joint stays inside after the tick: the row stays feasible, so it is not
relaxed for want of torque. A joint already past its limit keeps
:math:`-k|d|`; where that cannot hold, the controllers relax it by the
least amount (the joint comes back as fast as the other rows allow) and
name it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.constraints._braking import acceleration_interval, viable_speed
from wbc.constraints._limits import motor_limits
from wbc.constraints.constraint import Bounds, Constraint, Inequality
from wbc.exceptions import ConstraintDefinitionError, JointNotFound
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState

HOLD_FRACTION = 0.9  # of the torque-limited deceleration a bound may ask for


class JointPositionLimit(Constraint):
    r"""Keep arm joints inside their position limits (minus a margin).

    Args:
        robot: The robot.
        joints: Arm joints; default every arm joint with finite limits.
        gain: Damper gain :math:`K` [1/s]; the effective gain is
            :math:`\min(K, 1/\Delta t)`.
        margin: Distance kept from each limit [rad or m] (>= 0).
        name: Status name.
        priority: 0 is the most important (default 1).
        deceleration: Braking deceleration the joints may use [rad/s² or
            m/s²], scalar or one per arm joint (``robot.arm_joint_names``
            order), e.g. the motor acceleration limits; None: no cap. The
            bound plans with ``HOLD_FRACTION`` of it.
        torque_aware: Estimate each tick the deceleration the motor torque
            ratings (``robot.motor_torque_limit``) give against gravity and
            inertia (reduced dynamics, eq. 25). False with no
            ``deceleration``: the damper alone, as above.
        torque_max: Motor torque ratings of the estimate [N·m or N], scalar
            or (n_motors,) (as given to a scaled
            :class:`~wbc.constraints.MotorTorqueLimit`); default
            ``robot.motor_torque_limit``.
        braking_fraction: Share of the estimated deceleration the viable
            bound plans with, in (0, 1] (the rest covers the coupling
            between joints braking together and the change of the estimate).

    Raises:
        JointNotFound: for a joint that is not an arm joint.
        ConstraintDefinitionError: for bad gains or margins, or no finite limit.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        joints: Sequence[str] | None = None,
        gain: float = 20.0,
        margin: float = 0.0,
        name: str = "joint_position_limit",
        priority: int = 1,
        deceleration: npt.ArrayLike | None = None,
        torque_aware: bool = True,
        torque_max: npt.ArrayLike | None = None,
        braking_fraction: float = 0.5,
    ) -> None:
        super().__init__(name, priority)
        arm = list(robot.arm_joint_names)
        chosen = arm if joints is None else list(joints)
        for joint in chosen:
            if joint not in arm:
                raise JointNotFound(joint, arm)
        lo, hi = robot.arm_position_limits
        index = np.array([arm.index(j) for j in chosen], dtype=int)
        inverted = {
            arm[i]: (float(lo[i]), float(hi[i])) for i in index if lo[i] > hi[i]
        }
        if inverted:
            raise ConstraintDefinitionError(
                f"arm joints with a lower position limit above the upper one, "
                f"(lower, upper) [rad or m]: {inverted}; fix the robot model's limits"
            )
        finite = np.isfinite(lo[index]) & np.isfinite(hi[index])
        if not finite.any():
            raise ConstraintDefinitionError("no selected arm joint has finite limits")
        self.gain = as_positive(gain, "gain [1/s]", ConstraintDefinitionError)
        self.margin = as_positive(
            margin, "margin", ConstraintDefinitionError, strict=False
        )
        self._index = index[finite]
        self.joints = tuple(arm[i] for i in self._index)
        self.lower = lo[self._index] + self.margin
        self.upper = hi[self._index] - self.margin
        if np.any(self.upper <= self.lower):
            narrow = [self.joints[i] for i in np.flatnonzero(self.upper <= self.lower)]
            raise ConstraintDefinitionError(
                f"margin {margin} leaves an empty range for {narrow}"
            )
        n = len(self._index)
        E = np.zeros((n, robot.nu))
        E[np.arange(n), robot.idx_u_arm[self._index]] = 1.0
        self._G = np.vstack([E, -E])
        self._E = E
        self._E.setflags(write=False)
        self._columns = robot.idx_u_arm[self._index]
        self.deceleration: np.ndarray | None = None
        if deceleration is not None:
            cap = np.broadcast_to(
                np.asarray(deceleration, dtype=float), (len(arm),)
            ).copy()
            if np.any(np.isnan(cap)) or np.any(cap <= 0.0):
                raise ConstraintDefinitionError(
                    f"deceleration must be > 0 [rad/s² or m/s²], got {deceleration!r}"
                )
            self.deceleration = cap[self._index]
        self.braking_fraction = as_positive(
            braking_fraction, "braking_fraction", ConstraintDefinitionError
        )
        if self.braking_fraction > 1.0:
            raise ConstraintDefinitionError(
                f"braking_fraction must be in (0, 1], got {braking_fraction!r}"
            )
        ratings = np.asarray(robot.motor_torque_limit, dtype=float)
        if torque_max is None and not (np.isfinite(ratings).all() and ratings.all()):
            torque_aware = False  # no finite ratings to estimate from
        if torque_aware:
            torque_max = motor_limits(torque_max, ratings, robot.n_motors, 1.0, name)
        self.torque_aware = bool(torque_aware)
        self._torque_max = torque_max

    def compute_inequalities(self, state: RobotState, dt: float) -> Inequality:
        """Rows on ``u`` for this tick (the same set as :meth:`compute_bounds`)."""
        _, lower, upper, _ = self.compute_bounds(state, dt)
        return Inequality(G=self._G, h=np.concatenate([upper, -lower]), variable="u")

    def compute_bounds(self, state: RobotState, dt: float) -> Bounds:
        r""":math:`-k(q - q_{min} - m) \le u_m \le k(q_{max} - m - q)`, made viable.

        With a braking deceleration (see the module docstring) the bound toward
        each limit is :math:`B(d)` of
        :func:`~wbc.constraints._braking.viable_speed` (d the distance to
        the limit, :math:`-k|d|` past it), eased to what the torques reach
        in this tick.
        """
        k = min(self.gain, 1.0 / dt) if dt > 0 else self.gain
        q = state.arm_positions[self._index]
        d_up, d_down = self.upper - q, q - self.lower
        if not self.torque_aware and self.deceleration is None:
            return Bounds(self._E, -k * d_down, k * d_up, "u")
        if self.torque_aware:
            a_minus, a_plus = acceleration_interval(
                state, self._columns, self._torque_max, self._index, d_up, d_down
            )
            brake_up = np.maximum(-a_minus, 0.0) * self.braking_fraction
            brake_down = np.maximum(a_plus, 0.0) * self.braking_fraction
        else:
            a_minus = a_plus = None
            brake_up = brake_down = np.full(q.shape, np.inf)

        if self.deceleration is not None:
            # a share of the cap: the curve's junction with the line asks a
            # little more than its a, and the cap is a hard limit elsewhere
            cap = HOLD_FRACTION * self.deceleration
            brake_up = np.minimum(brake_up, cap)
            brake_down = np.minimum(brake_down, cap)
        upper = np.where(
            d_up > 0.0, viable_speed(np.maximum(d_up, 0.0), brake_up, k, dt), k * d_up
        )
        lower = -np.where(
            d_down > 0.0,
            viable_speed(np.maximum(d_down, 0.0), brake_down, k, dt),
            k * d_down,
        )
        # never ask for more than this tick can give: the torques (a fraction
        # HOLD_FRACTION of their interval, toward holding) and the cap
        lowest = np.full(q.shape, -np.inf)  # [rad/s²] acceleration toward lower
        highest = np.full(q.shape, np.inf)
        if a_minus is not None and a_plus is not None:
            feasible = a_minus <= a_plus  # else no torque holds: nothing to ease
            hold = np.minimum(np.maximum(a_minus, 0.0), a_plus)
            with np.errstate(invalid="ignore"):  # inf where nothing couples
                lowest = np.where(
                    feasible,
                    HOLD_FRACTION * a_minus + (1 - HOLD_FRACTION) * hold,
                    lowest,
                )
                highest = np.where(
                    feasible,
                    HOLD_FRACTION * a_plus + (1 - HOLD_FRACTION) * hold,
                    highest,
                )
        if self.deceleration is not None:
            lowest = np.maximum(lowest, -HOLD_FRACTION * self.deceleration)
            highest = np.minimum(highest, HOLD_FRACTION * self.deceleration)
        # inside the limit only, and never past it after the tick; a joint
        # past its limit keeps -k|d| (relaxed if need be, and so named)
        v = state.u[self._columns]
        reach_up = np.minimum(v + dt * lowest, d_up / dt)
        reach_down = np.maximum(v + dt * highest, -d_down / dt)
        upper = np.where(d_up >= 0.0, np.maximum(upper, reach_up), upper)
        lower = np.where(d_down >= 0.0, np.minimum(lower, reach_down), lower)
        return Bounds(self._E, lower, upper, "u")

    def __repr__(self) -> str:
        return (
            f"JointPositionLimit(joints={list(self.joints)}, gain={self.gain}, "
            f"torque_aware={self.torque_aware})"
        )
