r"""JointPositionLimit: a velocity damper that never lets an arm joint cross a limit.

With :math:`k = \min(K, 1/\Delta t)`,

.. math::

    -k\,(q - q_{min} - m) \le u_m \le k\,(q_{max} - m - q),

so after the tick :math:`q^+ = q + u_m\Delta t` stays in
:math:`[q_{min} + m, q_{max} - m]` whenever q is (:math:`k\Delta t \le 1`);
a joint already outside is brought back at rate k.

Viability (``torque_aware``, off by default, and ``deceleration``): the
damper alone may ask for more deceleration than the motor torques give (a
joint that arrives fast, or brakes against gravity), and then breaks. With a
braking deceleration a per joint and side (the torque estimate of
:mod:`wbc.constraints._braking` times ``braking_fraction``, capped by
``deceleration``), the velocity after the tick toward a limit at distance d
is bounded by the viable curve B(d) of
:func:`~wbc.constraints._braking.viable_speed` (k d near the limit, the
discrete braking parabola farther away; Del Prete 2018), so the joint can
always stop in time. A bound the torques cannot reach in this tick (the
estimate changed) is eased to the velocity that braking at ``HOLD_FRACTION``
of the torque-limited deceleration gives, as long as the joint stays inside
after the tick and never beyond the damper k d: the easing only undoes the
curve's extra tightening, never the damper itself (a version that eased past
k d let a TIAGo elbow run at 4.5 rad/s into its limit in the soak, where the
single-joint estimate, with the other joints held, promised less braking
than the QP found with all of them). A joint already past its limit keeps
:math:`-k|d|`; where that cannot hold, the controllers relax it by the least
amount (the joint comes back as fast as the other rows allow) and name it.

Torque level only: the torque estimate needs :math:`\bar A, \bar n, \bar M`
of the tick, and reads them from the state
(:attr:`~wbc.model.RobotState.computed_dynamics`), where the torque-level
controllers leave them (:func:`~wbc.controllers.formulation.fast_reduced_dynamics`,
called before the constraints' rows: one CRBA and one RNEA per tick, shared).
A state without them (velocity level: the controllers command no torques,
and the plain damper held the velocity-level soaks without a crossing)
gets the damper, capped by ``deceleration`` if given, at no extra cost. A
torque-level controller of one's own calls ``fast_reduced_dynamics(state)``
before :meth:`JointPositionLimit.compute_bounds`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.constraints._braking import (
    BrakingEstimate,
    torque_braking_deceleration,
    viable_speed,
)
from wbc.constraints._limits import motor_limits
from wbc.constraints.constraint import Bounds, BoundsWriter, Constraint, Inequality
from wbc.exceptions import ConstraintDefinitionError, JointNotFound
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState

HOLD_FRACTION = 0.9  # of the torque-limited deceleration a bound may ask for
PAST_TOLERANCE = 1e-7  # [rad or m] a joint this far beyond its limit is past it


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
            order), e.g. the motor acceleration limits; None: no cap;
            ``"torques"``: ``braking_fraction`` times what the motor torque
            ratings (``torque_max``) give each joint in its worst sampled
            configuration, at rest, against gravity
            (:func:`~wbc.constraints.torque_braking_deceleration`: 256
            configurations, seed 0, computed once here). The bound plans
            with ``HOLD_FRACTION`` of it. At torque level a cap the torques
            cannot give breaks the damper (a joint that arrives too fast),
            so take the smaller of the acceleration limits and the
            torques' figure.
        torque_aware: Estimate each tick the deceleration the motor torque
            ratings (``robot.motor_torque_limit``) give against gravity and
            inertia (reduced dynamics, eq. 25), when the state carries its
            reduced dynamics (torque level, see the module docstring);
            otherwise, or False, and with no ``deceleration``: the damper
            alone, as above. Off by default: the estimate (one joint
            braking, the others held) moves with the configuration and the
            velocities, and in the soak its bound fell faster than a fast
            TIAGo joint could brake (64 crossings in 8000 torque-level
            hierarchy ticks, against 0 with the damper). It helps where the
            damper fails, an arm braking against gravity with torques
            barely above holding (tests/test_joint_limit_viability.py).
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
        torque_aware: bool = False,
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
        self._robot = robot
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
        self.braking_fraction = as_positive(
            braking_fraction, "braking_fraction", ConstraintDefinitionError
        )
        if self.braking_fraction > 1.0:
            raise ConstraintDefinitionError(
                f"braking_fraction must be in (0, 1], got {braking_fraction!r}"
            )
        self.deceleration: np.ndarray | None = None
        if isinstance(deceleration, str):
            deceleration = self._from_torques(
                robot, deceleration, torque_max, index[finite]
            )
        if deceleration is not None:
            cap = np.broadcast_to(
                np.asarray(deceleration, dtype=float), (len(arm),)
            ).copy()
            if np.any(np.isnan(cap)) or np.any(cap <= 0.0):
                raise ConstraintDefinitionError(
                    f"deceleration must be > 0 [rad/s² or m/s²], got {deceleration!r}"
                )
            self.deceleration = cap[self._index]
        ratings = np.asarray(robot.motor_torque_limit, dtype=float)
        if torque_max is None and not (np.isfinite(ratings).all() and ratings.all()):
            torque_aware = False  # no finite ratings to estimate from
        self.torque_aware = bool(torque_aware)
        self._torque_max: np.ndarray | None = (
            motor_limits(torque_max, ratings, robot.n_motors, 1.0, name)
            if self.torque_aware
            else None
        )
        # the two sides stacked: [upper; lower] with the lower side's sign flipped
        self._both = np.concatenate([self._index, self._index])
        self._both_columns = np.concatenate([self._columns, self._columns])
        self._signs = np.concatenate([np.ones(n), -np.ones(n)])
        self._signed_limits = np.concatenate([self.upper, -self.lower])
        self._cap = (
            None
            if self.deceleration is None
            else np.tile(HOLD_FRACTION * self.deceleration, 2)
        )
        self._swap = np.concatenate([np.arange(n, 2 * n), np.arange(n)])
        self._estimate = (
            BrakingEstimate(robot, self._columns, self._torque_max, self._index)
            if self._torque_max is not None
            else None
        )

    def _from_torques(
        self,
        robot: MobileManipulator,
        option: str,
        torque_max: npt.ArrayLike | None,
        chosen: np.ndarray,
    ) -> np.ndarray:
        """``deceleration="torques"``: braking_fraction x the torques' worst case."""
        if option != "torques":
            raise ConstraintDefinitionError(
                f"deceleration must be a number, one per arm joint, None or "
                f"'torques', got {option!r}"
            )
        ratings = motor_limits(
            torque_max, robot.motor_torque_limit, robot.n_motors, 1.0, self.name
        )
        if not np.isfinite(ratings).all():
            raise ConstraintDefinitionError(
                "deceleration='torques' needs finite motor torque ratings "
                f"(robot.motor_torque_limit or torque_max), got {ratings}"
            )
        worst = torque_braking_deceleration(robot, ratings)
        weak = [robot.arm_joint_names[i] for i in chosen if not worst[i] > 0.0]
        if weak:
            raise ConstraintDefinitionError(
                f"deceleration='torques': the motor torque ratings cannot hold "
                f"{weak} still everywhere in their range (against gravity); "
                "give a deceleration [rad/s²] or higher torque ratings"
            )
        return self.braking_fraction * np.minimum(worst, 1e12)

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
        in this tick. The torque estimate needs the state's
        :attr:`~wbc.model.RobotState.computed_dynamics` (torque level);
        without them only ``deceleration`` caps the braking.
        """
        k = min(self.gain, 1.0 / dt) if dt > 0 else self.gain
        dynamics = state.computed_dynamics if self.torque_aware else None
        if dynamics is None and self.deceleration is None:
            q = state.arm_positions[self._index]
            return Bounds(self._E, -k * (q - self.lower), k * (self.upper - q), "u")
        # both sides at once: [toward the upper limit; toward the lower one],
        # the lower side with its sign flipped (distances, speeds, accelerations)
        d = self._signed_limits - self._signs * state.arm_positions[self._both]
        n = len(self._index)
        if dynamics is None:  # the cap alone
            assert self._cap is not None
            reach = np.minimum(
                self._signs * state.u[self._both_columns] - dt * self._cap, d / dt
            )
            eased = np.maximum(
                viable_speed(np.maximum(d, 0.0), self._cap, k, dt), reach
            )
            bound = np.minimum(eased, k * d)  # never looser than the damper
            return Bounds(self._E, -bound[n:], bound[:n], "u")
        assert self._estimate is not None
        with np.errstate(divide="ignore", invalid="ignore"):  # inf: nothing couples
            distance = np.maximum(d, 0.0)
            toward = self._estimate.toward(state, dynamics, distance)
            brake = np.maximum(toward * -self.braking_fraction, 0.0)
            if self._cap is not None:
                # a share of the cap: the curve's junction with the line asks
                # a little more than its a, and the cap is a hard limit elsewhere
                brake = np.minimum(brake, self._cap)
            # never ask for more than this tick can give: the torques (a
            # fraction HOLD_FRACTION of their interval, toward holding), the cap
            other = -toward[self._swap]  # the interval's other end
            hold = np.minimum(np.maximum(toward, 0.0), other)
            lowest = np.where(
                toward <= other,  # else no torque holds: nothing to ease
                HOLD_FRACTION * toward + (1 - HOLD_FRACTION) * hold,
                -np.inf,
            )
            if self._cap is not None:
                lowest = np.maximum(lowest, -self._cap)
            # inside the limit only, and never past it after the tick; a joint
            # past its limit keeps -k|d| (relaxed if need be, and so named)
            v = self._signs * state.u[self._both_columns]
            reach = np.minimum(v + dt * lowest, d / dt)
        # eased, but never looser than the damper k d (past the limit: k d)
        bound = np.minimum(
            np.maximum(viable_speed(distance, brake, k, dt), reach), k * d
        )
        return Bounds(self._E, -bound[n:], bound[:n], "u")

    def _bounds_writer(self) -> BoundsWriter | None:
        """:meth:`_write_bounds` (see Constraint): C is always the same E."""
        if type(self) is not JointPositionLimit:
            return None
        model, arm = self._robot.model, self._robot.arm_joint_ids
        joints = [model.joints[arm[i]] for i in self._index]
        if any(joint.nq != 1 for joint in joints):
            return None  # an angle read from (cos, sin): compute_bounds
        from wbc.constraints import _bounds_kernel  # numba: with the first workspace

        self._damper_bounds = _bounds_kernel.damper_bounds
        self._q_index = np.array([joint.idx_q for joint in joints], dtype=np.int64)
        return self._write_bounds

    def _write_bounds(
        self, state: RobotState, dt: float, lower_out: np.ndarray, upper_out: np.ndarray
    ) -> None:
        """:meth:`compute_bounds`' lower and upper, in place (the same operations).

        The damper alone in one compiled call
        (:func:`wbc.constraints._bounds_kernel.damper_bounds`); the braking
        cases through :meth:`compute_bounds`.
        """
        dynamics = state.computed_dynamics if self.torque_aware else None
        if dynamics is not None or self.deceleration is not None or not dt > 0:
            bounds = self.compute_bounds(state, dt)
            np.copyto(lower_out, bounds.lower)
            np.copyto(upper_out, bounds.upper)
            return
        gain = self.gain
        self._damper_bounds(
            state.q,
            self._q_index,
            self.lower,
            self.upper,
            gain if gain < 1.0 / dt else 1.0 / dt,  # min(gain, 1 / dt)
            lower_out,
            upper_out,
        )

    def past_limits(self, state: RobotState) -> str:
        """The joints beyond their limits (minus the margin), for a status.

        ``"'joint_position_limit': joints past their limits: 'j2' by 0.003"``
        [rad or m], or ``""`` when every joint is inside.
        """
        q = state.arm_positions[self._index]
        past = np.maximum(self.lower - q, q - self.upper)
        beyond = np.flatnonzero(past > PAST_TOLERANCE)
        if not len(beyond):
            return ""
        shown = ", ".join(f"{self.joints[i]!r} by {past[i]:.3g}" for i in beyond)
        return f"{self.name!r}: joints past their limits: {shown}"

    def __repr__(self) -> str:
        return (
            f"JointPositionLimit(joints={list(self.joints)}, gain={self.gain}, "
            f"torque_aware={self.torque_aware})"
        )
