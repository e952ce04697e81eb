r"""The command a controller returns when it cannot solve its problem.

Velocity level: brake. The previous command is scaled down,
:math:`u = s\,u_{prev}`, as fast as the motor acceleration limits allow
(if a :class:`~wbc.constraints.MotorAccelerationLimit` is given; otherwise
:math:`s = 0`), and further until every motor is within its velocity limit.
With a non-finite state the command is zero.

Torque level: brake within the torque limits (:func:`torque_brake`). The
torques :math:`|\Gamma| \le \Gamma_{max}` are chosen so that the rates after
the tick, :math:`u^+ = u + \Delta t\,\dot u(\Gamma)` with eq. (25),
:math:`\dot u(\Gamma) = \bar A^{-1}(\bar M\Gamma - \bar n)`, are

1. within the motor velocity ratings, :math:`|Mu^+| \le c_{max}`, or as
   close to them as the torques allow (the least largest excess), and then
2. as close as possible to the braking target
   :math:`u_b = s\,(1 - \Delta t/T_b)\,u` (s scales the rates into the motor
   velocity bounds, held to the end of the tick on steered bases).

Without a limit in the way this is :math:`\Gamma = \bar M^\star(\bar A\dot
u_b + \bar n)`, :math:`\dot u_b = (u_b - u)/\Delta t`: brake and compensate
gravity. The command is consistent: :math:`\dot u` is the forward dynamics
of the torques returned and :math:`u^+ = u + \Delta t\,\dot u`. Zero torques
and :math:`\dot u = 0` if the state is not finite.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.constraints.constraint import Constraint
from wbc.constraints.joint_position_limit import JointPositionLimit
from wbc.constraints.motor_acceleration_limit import MotorAccelerationLimit
from wbc.constraints.motor_torque_limit import MotorTorqueLimit
from wbc.constraints.motor_velocity_limit import MotorVelocityLimit
from wbc.controllers._joint_box import single_joint_box
from wbc.controllers.command import Command, Level, Status
from wbc.controllers.formulation import (
    fast_reduced_dynamics,
    null_space,
    weighted_inverse,
)
from wbc.controllers.least_squares import primal_active_set
from wbc.controllers.qp_backend import QPBackend, available_solvers
from wbc.exceptions import QPBackendError
from wbc.model.dynamics import ReducedDynamics
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState

BRAKING_TIME = 0.2  # [s] T_b of the torque-level braking acceleration
REGULARIZATION = 1e-6  # of the two least-squares problems of the torque brake
_BACKEND: list[QPBackend] = []  # daqp (if installed), made on first use


def _solve_from(
    P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray, x0: np.ndarray
) -> np.ndarray:
    r""":math:`\min \tfrac12 x^TPx + q^Tx` s.t. :math:`Gx \le h`, no worse than x0.

    x0 is feasible. The QP backend first (fast); its answer is kept only if
    it keeps the rows (1e-9) and costs no more than x0, else a primal active
    set from x0 (every iterate feasible, never worse than x0).
    """
    if not _BACKEND:
        solvers = available_solvers()
        solver = "daqp" if "daqp" in solvers else solvers[0]
        _BACKEND.append(QPBackend(solver, fallback=False))

    def cost(x: np.ndarray) -> float:
        return float(0.5 * x @ P @ x + q @ x)

    try:
        x = _BACKEND[0].solve(P, q, G, h, key=("safe_command", G.shape))
    except QPBackendError:
        x = None
    scale = 1.0 + np.abs(h)
    if (
        x is not None
        and np.all(G @ x - h <= 1e-9 * scale)
        and cost(x) <= cost(x0) + 1e-12 * (1.0 + abs(cost(x0)))
    ):
        return x
    return primal_active_set(P, q, G, h, x0)


def _limit(
    constraints: Sequence[Constraint], kind: type, attr: str
) -> np.ndarray | None:
    values = [getattr(c, attr) for c in constraints if isinstance(c, kind)]
    return np.min(values, axis=0) if values else None


def velocity_limits(
    robot: MobileManipulator, constraints: Sequence[Constraint], default: bool = True
) -> np.ndarray:
    """The tightest MotorVelocityLimit's rates, else the robot's (or inf)."""
    found = _limit(constraints, MotorVelocityLimit, "rate_max")
    if found is None:
        return (
            robot.motor_velocity_limit if default else np.full(robot.n_motors, np.inf)
        )
    return found


def torque_limits(
    robot: MobileManipulator, constraints: Sequence[Constraint], default: bool = True
) -> np.ndarray:
    """The tightest MotorTorqueLimit's torques, else the robot's (or inf)."""
    found = _limit(constraints, MotorTorqueLimit, "torque_max")
    if found is None:
        return robot.motor_torque_limit if default else np.full(robot.n_motors, np.inf)
    return found


def _tick_length(dt: object) -> float:
    """``dt`` [s] as a float, 0 if it is not a finite positive number."""
    try:
        tick = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return 0.0
    return tick if np.isfinite(tick) and tick > 0.0 else 0.0


def _rate_bounds(
    state: RobotState, constraints: Sequence[Constraint], dt: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""Bounds of :math:`Mu^+` [rad/s, m/s], held to the end of the tick.

    Every MotorVelocityLimit's bounds, else the robot's ratings.
    """
    c_max = state.robot.motor_velocity_limit
    lower, upper = -c_max, c_max
    found = False
    for c in constraints:
        if isinstance(c, MotorVelocityLimit):
            b = c.compute_bounds(state, dt)
            n = state.robot.n_motors  # the motor rows (then any castor pivot rows)
            b_lower, b_upper = b.lower[:n], b.upper[:n]
            lower = b_lower if not found else np.maximum(lower, b_lower)
            upper = b_upper if not found else np.minimum(upper, b_upper)
            found = True
    return lower, np.maximum(upper, lower)


def torques_within(
    state: RobotState,
    dyn: ReducedDynamics,
    n_bar: np.ndarray,
    tau: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    dt: float,
    start: np.ndarray,
    P_u: np.ndarray,
    u_dot_target: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Torques within their limits that keep the motor rates after the tick.

    Variables :math:`z = (\dot u, \gamma)`, :math:`\Gamma = \bar M^\star(\bar
    A\dot u + \bar n) + N\gamma` (eq. 25 through the torque-weighted inverse;
    N spans :math:`\ker\bar M`, over-actuated bases), rates after the tick
    :math:`r = M(u + \Delta t\,\dot u)` with bounds :math:`l \le r \le h`
    (``bounds``):

    1. :math:`t^* = \min t` s.t. :math:`|\Gamma| \le \Gamma_{max}`,
       :math:`l - tc \le r \le h + tc`, :math:`t \ge 0`: the least largest
       excess of the rates, as a fraction of each motor's rating c (the
       half-width of its bounds; a torso rated 0.07 m/s and a wheel rated
       10 rad/s compare by share, not by value), that the torques allow (0
       when the bounds can be kept).
    2. :math:`\min (\dot u - \dot u_t)^TP_u(\dot u - \dot u_t) +
       \|\gamma\|^2/\bar\Gamma^2` s.t. :math:`|\Gamma| \le \Gamma_{max}`,
       :math:`l - t^*c \le r \le h + t^*c`.

    Both start from a feasible point and never end worse (:func:`_solve_from`):
    phase 1 from ``start`` (torques within the limits, so the excess is
    never above theirs), phase 2 from phase 1's result. ``n_bar`` is
    :math:`\bar n` plus any contact force. Returns ``(torque, u_dot)``,
    ``u_dot`` the forward dynamics of ``torque`` (eq. 25).
    """
    robot = state.robot
    nu, n_m = robot.nu, robot.n_motors
    A_bar, M_bar = dyn.A_bar, dyn.M_bar
    finite_tau = np.isfinite(tau)
    if M_bar.shape[0] == M_bar.shape[1]:
        M_star, N = np.linalg.inv(M_bar), np.zeros((n_m, 0))
    else:
        M_star, N = weighted_inverse(M_bar, _torque_weight(tau)), null_space(M_bar)
    n_null = N.shape[1]
    nz = nu + n_null
    offset = M_star @ n_bar  # Γ at u_dot = 0, gamma = 0
    T = np.hstack([M_star @ A_bar, N])  # Γ = offset + T z, (n_m, nz)

    def dynamics(torque: np.ndarray) -> np.ndarray:
        return np.linalg.solve(A_bar, M_bar @ torque - n_bar)

    u_dot_s = dynamics(start)
    z_s = np.concatenate([u_dot_s, N.T @ (start - offset - T[:, :nu] @ u_dot_s)])
    lower, upper = bounds
    M = state.motor_rate_map  # (n_m, nu)
    r0 = M @ state.u
    keep = np.isfinite(lower) | np.isfinite(upper)
    # rates r0 + R z, each as a fraction of its rating (the half-width of its
    # bounds): the excess is compared across motors in m/s and rad/s alike
    lo, hi = lower[keep], upper[keep]
    with np.errstate(invalid="ignore"):
        half = np.where(np.isfinite(hi - lo), 0.5 * (hi - lo), 0.0)
    rating = np.maximum(
        np.maximum(half, np.where(np.isfinite(hi), np.abs(hi), 0.0)),
        np.where(np.isfinite(lo), np.abs(lo), 0.0),
    )
    rating = np.where(rating > 1e-9, rating, 1.0)
    R = np.hstack([dt * M, np.zeros((n_m, n_null))])[keep] / rating[:, None]
    r, lo, hi = r0[keep] / rating, lo / rating, hi / rating

    def excess(z: np.ndarray) -> float:
        value = r + R @ z
        return max(0.0, float(np.max(np.maximum(value - hi, lo - value), initial=0.0)))

    G_tau = np.vstack([T[finite_tau], -T[finite_tau]])
    h_tau = np.concatenate([(tau - offset)[finite_tau], (tau + offset)[finite_tau]])
    tau_mean = float(np.mean(np.where(finite_tau, tau, 1.0)))
    H = np.zeros((nz, nz))
    H[:nu, :nu] = P_u
    H[nu:, nu:] = np.eye(n_null) / tau_mean**2
    H += 1e-10 * (np.trace(H) / nz + 1e-300) * np.eye(nz)

    # the target itself when the torques and the bounds allow it (no QP)
    z_free = np.concatenate([u_dot_target, np.zeros(n_null)])
    if excess(z_free) == 0.0 and np.all(G_tau @ z_free <= h_tau):
        torque = np.clip(offset + T @ z_free, -tau, tau)
        return torque, dynamics(torque)

    # phase 1: the least largest excess t >= 0 (x = (z, t)), from the start
    z1, t_s = z_s, excess(z_s)
    if t_s > 0.0 and dt > 0.0:
        ones = np.ones((R.shape[0], 1))
        G1 = np.block(
            [
                [G_tau, np.zeros((G_tau.shape[0], 1))],
                [R, -ones],
                [-R, -ones],
                [np.zeros((1, nz)), -np.ones((1, 1))],
            ]
        )
        h1 = np.concatenate([h_tau, hi - r, r - lo, [0.0]])
        P1 = np.zeros((nz + 1, nz + 1))
        P1[:nz, :nz] = REGULARIZATION * H / max(float(np.trace(H)) / nz, 1e-300)
        P1[nz, nz] = REGULARIZATION
        q1 = np.zeros(nz + 1)
        q1[:nz] = -P1[:nz, :nz] @ z_s  # the regularization is centred on z_s
        q1[nz] = 1.0
        finite = np.isfinite(h1)
        x1 = _solve_from(P1, q1, G1[finite], h1[finite], np.concatenate([z_s, [t_s]]))
        z1 = x1[:nz]
    slack = excess(z1) + 1e-12

    # phase 2: nearest to the target within the torques and the bounds + t*
    q2 = np.zeros(nz)
    q2[:nu] = -P_u @ u_dot_target
    G2 = np.vstack([G_tau, R, -R])
    h2 = np.concatenate([h_tau, hi + slack - r, r - lo + slack])
    finite = np.isfinite(h2)
    z2 = _solve_from(H, q2, G2[finite], h2[finite], z1)
    torque = np.clip(offset + T @ z2, -tau, tau)
    return torque, dynamics(torque)


def torque_brake(
    state: RobotState, constraints: Sequence[Constraint], dt: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""Braking torques within the torque limits, and their :math:`\dot u`.

    :func:`torques_within` with the bounds :math:`|r| \le c` (c the tightest
    MotorVelocityLimit's ratings, else the robot's), the start
    :math:`\Gamma = \bar M^\star(-\bar Au/T_b + \bar n)` clipped into the
    torque limits (so the largest rate excess is never above that of the
    clipped brake) and the target :math:`u_b = s\,(1 - \Delta t/T_b)\,u`, s
    fitting the rates into the MotorVelocityLimit bounds held to the end of
    the tick, each joint rate clamped into its JointPositionLimit damper (a
    joint that brakes towards its limit stops there), nearest in
    :math:`\|D(r - Mu_b)\|`, :math:`D = \mathrm{diag}(1/c)`. Returns
    ``(torque, u_dot)``, shapes (n_motors,), (nu,).
    """
    robot = state.robot
    u = state.u
    dyn = fast_reduced_dynamics(state)
    tau = torque_limits(robot, constraints)
    start, u_dot = _clipped(dyn, dyn.n_bar, tau, -u / max(BRAKING_TIME, dt))
    if dt <= 0.0:
        return start, u_dot
    c = velocity_limits(robot, constraints)
    M = state.motor_rate_map
    r0 = M @ u
    lower, upper = _rate_bounds(state, constraints, dt)
    with np.errstate(divide="ignore", invalid="ignore"):
        fit = np.where(r0 > 0, upper / r0, np.where(r0 < 0, lower / r0, np.inf))
    s = max(0.0, min(1.0, float(np.min(fit, initial=np.inf))))
    u_b = s * max(0.0, 1.0 - dt / BRAKING_TIME) * u
    dampers = [
        (c, c.compute_bounds(state, dt))
        for c in constraints
        if isinstance(c, JointPositionLimit)
    ]
    box = single_joint_box(dampers, JointPositionLimit, robot.nu, {})
    if box is not None:  # joints towards a limit: into their dampers
        u_b = np.clip(u_b, *box)
    D_M = dt * M / np.where(np.isfinite(c), c, 1.0)[:, None]
    return torques_within(
        state, dyn, dyn.n_bar, tau, (-c, c), dt, start, D_M.T @ D_M, (u_b - u) / dt
    )


def _torque_weight(tau: np.ndarray) -> np.ndarray:
    """W = 1/Γ_max² of the torque distribution, a small weight where Γ_max = inf."""
    finite = np.isfinite(tau)
    return np.where(finite, 1.0 / np.where(finite, tau, 1.0) ** 2, 1e-12)


def _clipped(
    dyn: ReducedDynamics, n_bar: np.ndarray, tau: np.ndarray, u_dot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    r"""Γ of eq. (25) for ``u_dot``, clipped into the torque limits.

    Returns the torques and the :math:`\dot u` they give.
    """
    M_star = weighted_inverse(dyn.M_bar, _torque_weight(tau))
    torque = np.clip(M_star @ (dyn.A_bar @ u_dot + n_bar), -tau, tau)
    return torque, np.linalg.solve(dyn.A_bar, dyn.M_bar @ torque - n_bar)


def safe_command(
    robot: MobileManipulator,
    state: RobotState | None,
    constraints: Sequence[Constraint],
    level: Level,
    dt: float,
    message: str,
) -> tuple[Command, Status]:
    """A braking command within the motor limits, and a status with ok=False."""
    dt = _tick_length(dt)
    zeros = np.zeros(robot.nu)
    finite_q = state is not None and bool(np.all(np.isfinite(state.q)))
    u_prev = state.u if state is not None and np.all(np.isfinite(state.u)) else zeros
    if level == "velocity":
        u = zeros
        if finite_q and state is not None and np.any(u_prev):
            M = robot.motor_rate_map(state.q)  # (n_motors, nu)
            rates = np.abs(M @ u_prev)
            a_max = _limit(constraints, MotorAccelerationLimit, "acceleration_max")
            scale = 0.0
            if a_max is not None and dt > 0:
                with np.errstate(divide="ignore"):
                    step = np.where(rates > 0, a_max * dt / rates, np.inf)
                scale = max(0.0, 1.0 - float(np.min(step)))
            c_max = velocity_limits(robot, constraints)
            with np.errstate(divide="ignore"):
                fit = np.where(rates > 0, c_max / rates, np.inf)
            scale = min(scale, float(np.min(fit)))
            u = scale * u_prev
        command = Command(u=u, level="velocity")
    else:
        torque, u_dot = np.zeros(robot.n_motors), zeros
        if finite_q and state is not None:
            braking = RobotState(robot, state.q, u_prev)
            try:
                torque, u_dot = torque_brake(braking, constraints, dt)
                if not (np.all(np.isfinite(torque)) and np.all(np.isfinite(u_dot))):
                    raise FloatingPointError("non-finite brake")
            except Exception:  # the fallback must not fail: the clipped brake
                torque, u_dot = _clipped_brake(braking, constraints, dt)
        command = Command(
            u=u_prev + dt * u_dot, level="torque", u_dot=u_dot, torque=torque
        )
    if finite_q and state is not None:
        message += _joints_past_their_limits(state, constraints)
    return command, Status(ok=False, message=message, alpha_s=0.0)


def _joints_past_their_limits(
    state: RobotState, constraints: Sequence[Constraint]
) -> str:
    """The joints past their limits, per damper, to append to a message ("" if none)."""
    return "".join(
        f"; {past}"
        for c in constraints
        if isinstance(c, JointPositionLimit) and (past := c.past_limits(state))
    )


def _clipped_brake(
    state: RobotState, constraints: Sequence[Constraint], dt: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""The brake of :math:`\dot u = -u/T_b` with its torques clipped.

    :math:`\Gamma = \bar M^\star(\bar A\dot u + \bar n)` clipped into the
    torque limits, and the :math:`\dot u` they give (eq. 25); zeros if that fails.
    """
    robot = state.robot
    zeros = np.zeros(robot.n_motors), np.zeros(robot.nu)
    try:
        dyn = fast_reduced_dynamics(state)
        tau = torque_limits(robot, constraints)
        u_dot = -state.u / max(BRAKING_TIME, dt)
        torque, u_dot = _clipped(dyn, dyn.n_bar, tau, u_dot)
    except Exception:  # the fallback must not fail
        return zeros
    if np.all(np.isfinite(torque)) and np.all(np.isfinite(u_dot)):
        return torque, u_dot
    return zeros
