r"""MotorVelocityLimit: every motor within its rated speed, :math:`|M(q)u| \le c_{max}`.

The motor rates are a linear map of u (arm joint rates, wheel spin rates
:math:`-J_2^{-1}J_1\Sigma u_{mobp}`, steering rates; eq. 9–13):
``state.motor_rate_map`` :math:`= M^T S(q)`, shape (n_motors, nu).

A physical limit: not relaxable by default (``relaxable=False``). When the
constraints of a tick cannot all hold, the controllers relax the others
(joint dampers, obstacle dampers, acceleration limits) or brake, but never
command a motor beyond its rating.

With ``pivot_rows=True`` the bounds also hold the pivot of every driven
castor to :math:`r c_{max}` (see :meth:`MotorVelocityLimit.compute_bounds`):
one row per castor after the n_motors motor rows. With ``end_of_tick=True``
on a steered base the wheel-spin and castor motors also get their rates at
the end of the tick, to first order in the change of u (after the pivot
rows). Readers of the motor rows take the first n_motors rows.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from wbc.constraints._limits import motor_limits
from wbc.constraints.constraint import Bounds, Constraint, Inequality
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState


def _kernel() -> Any:
    """:mod:`wbc.constraints._motor_velocity_kernel` (numba), on first use.

    Only steered bases use it; they have loaded numba for S already.
    """
    global _KERNEL
    if _KERNEL is None:
        from wbc.constraints import _motor_velocity_kernel

        _KERNEL = _motor_velocity_kernel
    return _KERNEL


_KERNEL: Any = None
_NO_BOUNDS = np.zeros((2, 0))  # no pivot rows
_NO_BOUNDS.setflags(write=False)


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
        pivot_rows: Add a row per driven castor that holds its pivot speed
            to what its spin motor can follow once the castor has turned
            (rows n_motors onwards; readers of the motor rows take the first
            n_motors).
        end_of_tick: On a steered base, add a row per wheel-spin and castor
            motor that holds its rate at the end of the tick to first order
            in the change of u (after the pivot rows; see
            :meth:`_end_of_tick_rows`). Recommended at torque level, where a
            rate past its rating may take more than one tick to bring back;
            off by default: the rows are nearly parallel to the motor rows,
            which makes the QPs' active sets degenerate (more solver
            fallbacks in the tests), and at velocity level the tightened
            motor rows suffice.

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
        pivot_rows: bool = False,
        end_of_tick: bool = False,
    ) -> None:
        super().__init__(name, priority, relaxable=relaxable)
        self.rate_max = motor_limits(  # (n_motors,) [rad/s], read-only
            rate_max, robot.motor_velocity_limit, robot.n_motors, scale, name
        )
        self._lower = -self.rate_max
        for bound in (self.rate_max, self._lower):  # shared by every tick's Bounds
            bound.setflags(write=False)
        self.pivot_rows = bool(pivot_rows)
        # driven castors: (spin motor row, pivot position p_x, p_y [m] in the
        # platform frame, J2 = r cos(gamma) [m]) of each off-centred wheel
        # whose spin has a motor
        platform = robot.platform
        motor_row = {int(v): k for k, v in enumerate(robot.motor_v_index)}
        castors = []
        for i in platform.off_centered_index.tolist():
            row = motor_row.get(int(robot.idx_v_spin[i]))
            wheel = platform.wheels[i]
            if row is not None and self.pivot_rows:
                castors.append(
                    (
                        row,
                        wheel.ell * math.cos(wheel.alpha),
                        wheel.ell * math.sin(wheel.alpha),
                        wheel.radius * math.cos(wheel.gamma),
                    )
                )
        self._castors = tuple(castors)
        self._castor_rates = [float(self.rate_max[row]) for row, *_ in castors]
        platform_v = robot.idx_v_platform
        start = int(platform_v[0])  # a slice when contiguous (always so far)
        contiguous = np.array_equal(platform_v, np.arange(start, start + 3))
        self._v_platform = slice(start, start + 3) if contiguous else platform_v
        # motors whose rate map moves with the steering: wheel spins and
        # castor swivels (their end-of-tick rows, see compute_bounds)
        moving_v = np.concatenate([robot.idx_v_spin, robot._steer_oc_v])
        moving = np.flatnonzero(np.isin(robot.motor_v_index, moving_v))
        self.end_of_tick = bool(end_of_tick)
        steered = robot.platform.n_steered > 0 and self.end_of_tick
        self._moving = moving if steered else moving[:0]
        self._moving_v = robot.motor_v_index[self._moving]
        self._moving_rate = self.rate_max[self._moving]
        # steered: the rows in one compiled call (_motor_velocity_kernel)
        self._kernel_constants: tuple[np.ndarray, np.ndarray] | None = None
        if robot.platform.n_steered > 0:
            self._kernel_constants = _kernel().pack(
                robot.motor_v_index,
                self._moving,
                self._moving_v,
                len(self._castors),
                self.rate_max,
                self._moving_rate,
            )
        self._no_rows = np.zeros((0, robot.nu))  # never written: no entries
        # S constant (no steered wheel): the same Bounds every tick
        constant = robot._motor_rate_map_constant
        self._constant: tuple[np.ndarray, Bounds] | None = (
            None
            if constant is None or self._castors
            else (constant, Bounds(constant, self._lower, self.rate_max, "u"))
        )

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

        Pivot rows (``pivot_rows=True``, driven castors: off-centred wheels
        with a spin motor): a castor swivels by itself (eq. 11) until it
        rolls along the velocity :math:`v_P` of its pivot, and its spin rate
        then is :math:`|v_P|/r` (eq. 1 with :math:`\gamma = 0`; in general
        :math:`|v_P|^2 = (r\dot\varphi)^2 + d^2(\dot\beta + \omega)^2`, d the
        castor offset, ω the yaw rate).
        A bound on the spin row alone cannot see this coming: in the soak
        (trike_panda, torque level) castors swivelled at 40 rad/s with
        :math:`|v_P| = 1.8\,r c_{max}`, their spin rates rose by up to
        0.4 :math:`c_{max}` per tick as they turned, and the torques could not
        take that back. So a row per castor holds
        :math:`|e^T v_P(u)|/r \le c_{max}`, :math:`e` the direction of
        :math:`v_P` at the current u: a command held (the centred wheels'
        steering too) from a state within these rows never spins a castor
        past its rating, however it swivels. Decision: one tangent row, not
        a polygon around :math:`|v_P| \le r c_{max}`: at torque level
        :math:`u^+` stays near u, and the spin row itself catches the last
        bit once the castor is aligned.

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
        constant = self._constant
        if constant is not None and state.robot._motor_rate_map_constant is constant[0]:
            return constant[1]  # M constant: M u within the ratings, shared
        M = state.motor_rate_map
        steered = state.robot.platform.n_steered > 0 and dt > 0.0
        constants = self._kernel_constants
        if steered and constants is not None:
            return self._steered_bounds(state, dt, M, constants)
        if steered:
            drift = dt * state.drift_joint_acceleration[state.robot.motor_v_index]
            lower = np.minimum(self._lower - np.minimum(drift, 0.0), 0.0)
            upper = np.maximum(self.rate_max - np.maximum(drift, 0.0), 0.0)
        else:  # M constant, or no tick
            lower, upper = self._lower, self.rate_max
        moving = steered and self._moving.size > 0
        if not (self._castors or moving):
            return Bounds(M, lower, upper, "u")
        rows, lowers, uppers = [M], [lower], [upper]
        if self._castors:
            P, p_lower, p_upper = self._pivot_rows(state, dt if steered else 0.0)
            rows.append(P)
            lowers.append(np.asarray(p_lower))
            uppers.append(np.asarray(p_upper))
        if moving:
            E, e_lower, e_upper = self._end_of_tick_rows(state, dt)
            rows.append(E)
            lowers.append(e_lower)
            uppers.append(e_upper)
        return Bounds(
            np.vstack(rows), np.concatenate(lowers), np.concatenate(uppers), "u"
        )

    def _steered_bounds(
        self,
        state: RobotState,
        dt: float,
        M: np.ndarray,
        constants: tuple[np.ndarray, np.ndarray],
    ) -> Bounds:
        """:meth:`compute_bounds` with dt > 0 on a steered base, compiled.

        The same rows and floats as the numpy version below (tested).
        """
        drift = state.drift_joint_acceleration
        P, pivot = self._no_rows, _NO_BOUNDS
        if self._castors:
            P, p_lower, p_upper = self._pivot_rows(state, dt)
            pivot = np.array((p_lower, p_upper))
        n_moving = self._moving.size
        J = state.drift_jacobian if n_moving else self._no_rows
        m = M.shape[0] + P.shape[0] + n_moving
        bounds = np.empty((2, m))
        ints, floats = constants
        if m == M.shape[0]:  # the motor rows alone: M itself
            _kernel().rows(
                M, P, J, drift, ints, floats, dt, pivot, self._no_rows, bounds
            )
            return Bounds(M, bounds[0], bounds[1], "u")
        C = np.empty((m, M.shape[1]))
        _kernel().rows(M, P, J, drift, ints, floats, dt, pivot, C, bounds)
        return Bounds(C, bounds[0], bounds[1], "u")

    def _end_of_tick_rows(
        self, state: RobotState, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The rates of the steering-dependent motors after the tick, to first order.

        At the end of the tick the rates are :math:`M(q^+)u^+` with
        :math:`q^+ = q \oplus \Delta t\,S u^+`: to first order
        :math:`M u^+ + \Delta t\,\dot S_m(u^+)u^+`, and the drift
        :math:`\dot S_m(u^+)u^+` (quadratic in :math:`u^+`) is linearised
        about the current u with its Jacobian :math:`J_m`
        (:meth:`MobileManipulator.drift_jacobian`, :math:`J_m u = 2\dot S_m u`):
        :math:`(M + \Delta t J_m)u^+ - \delta`, :math:`\delta = \Delta t\,
        \dot S_m u`. The tightened motor rows above use :math:`\delta` at the
        current u and miss the change of the drift with :math:`u^+`: in the
        soak (car_panda, torque level) a car steering at its rated rate while
        its drive wheels sped up ended each tick 0.02 rad/s past the bound
        those rows had kept, and the torques could not take that back. These
        rows see it; the bounds keep :math:`u^+ = 0` inside (there the rates
        after the tick are 0, which the linearisation about u would miss).
        Shape (n_moving, nu).
        """
        index = self._moving
        E = state.motor_rate_map[index] + dt * state.drift_jacobian[self._moving_v]
        delta = dt * state.drift_joint_acceleration[self._moving_v]
        c = self._moving_rate
        return (
            E,
            np.minimum(delta - c, 0.0),
            np.maximum(delta + c, 0.0),
        )

    def _pivot_rows(
        self, state: RobotState, dt: float
    ) -> tuple[np.ndarray, list[float], list[float]]:
        r"""Rows :math:`|e^T v_P(u)|/r \le c_{max}` of the driven castors.

        :math:`v_P = E_P v_p` (platform frame, eq. 5–6), :math:`e` the
        direction of :math:`v_P` at the current u (the x axis at rest),
        tightened by the drift :math:`\Delta t\,e^TE_P\dot S_p u/r` like
        the motor rows. Shape (n_castors, nu), and the bounds (lists).
        """
        index = self._v_platform
        vx, vy, omega = state.v[index].tolist()  # v_p, platform frame
        wx, wy, w_omega = (
            (dt * state.drift_joint_acceleration[index]).tolist()
            if dt > 0.0
            else (0.0, 0.0, 0.0)
        )  # drift of v_p over the tick
        E, lower, upper = [], [], []  # rows of e^T E_P / r on v_p, bounds
        for (_, px, py, radius), c in zip(
            self._castors, self._castor_rates, strict=True
        ):
            ex, ey = vx - omega * py, vy + omega * px  # v_P [m/s]
            speed = math.hypot(ex, ey)
            ex, ey = (ex / speed, ey / speed) if speed > 1e-12 else (1.0, 0.0)
            row = (ex / radius, ey / radius, (ey * px - ex * py) / radius)
            E.append(row)
            delta = row[0] * wx + row[1] * wy + row[2] * w_omega
            lower.append(min(-c - min(delta, 0.0), 0.0))
            upper.append(max(c - max(delta, 0.0), 0.0))
        return np.array(E).dot(state.S[index]), lower, upper

    def __repr__(self) -> str:
        return f"MotorVelocityLimit(rate_max={np.round(self.rate_max, 3)})"
