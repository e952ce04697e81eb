r"""Braking deceleration the motor torques can give a joint, and viable velocity bounds.

Used by :class:`~wbc.constraints.JointPositionLimit` at every level: a joint
must be stoppable before its limit with the deceleration the torques can
actually deliver (Del Prete 2018, "Joint position and velocity bounds in
discrete-time acceleration/torque control", IEEE RA-L).

Torque needed for :math:`\dot u` (eq. 25, contact forces left out):
:math:`\Gamma = \bar M^\star(\bar A\dot u + \bar n)`. With only joint j
accelerating, :math:`\dot u = a\,e_j`, it is :math:`\Gamma_0 + t_j a` with
:math:`\Gamma_0 = \bar M^\star\bar n` and :math:`t_j = \bar M^\star\bar A e_j`,
and :math:`|\Gamma| \le \Gamma_{max}` gives an interval :math:`[a_-, a_+]`
of accelerations: a witness that the other joints can hold while joint j
brakes.
"""

from __future__ import annotations

import weakref

import numpy as np
import pinocchio as pin

from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState


class _Actuation:
    """The pinocchio Data and M̄* (while M̄ is constant) of one robot."""

    def __init__(self, robot: MobileManipulator) -> None:
        self.data = robot.model.createData()  # CRBA/RNEA only: state kinematics kept
        nv = robot.model.nv
        self.strictly_lower = np.tri(nv, nv, -1, dtype=bool)
        self.constant = robot.platform.n_steered == 0
        self.M_star: np.ndarray | None = None


_ACTUATION: weakref.WeakKeyDictionary[MobileManipulator, _Actuation] = (
    weakref.WeakKeyDictionary()
)


def _actuation(robot: MobileManipulator) -> _Actuation:
    terms = _ACTUATION.get(robot)
    if terms is None:
        terms = _ACTUATION[robot] = _Actuation(robot)
    return terms


def _torque_weighted_inverse(M_bar: np.ndarray, torque_max: np.ndarray) -> np.ndarray:
    r""":math:`\bar M^\star`: :math:`\bar M^{-1}`, or the weighted inverse.

    On over-actuated bases with :math:`W = 1/\Gamma_{max}^2`, the
    controllers' default torque weight.
    """
    if M_bar.shape[0] == M_bar.shape[1]:
        return np.linalg.inv(M_bar)
    W_inv_MT = M_bar.T * (torque_max**2)[:, None]  # (n_m, nu)
    return W_inv_MT @ np.linalg.inv(M_bar @ W_inv_MT)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross is slow on small ones)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


_STEPS = np.linspace(0.0, 1.0, 9)[None, :]  # samples along the way


def _gravity_along_the_path(
    robot: MobileManipulator,
    data: pin.Data,
    q: np.ndarray,
    arm: np.ndarray,
    d_up: np.ndarray,
    d_down: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    r"""How much the gravity torque of each arm joint falls and rises on its way.

    Turning joint j alone by δ turns the centre of mass c of its subtree
    (mass m) about the joint axis ω through p, so the torque that holds it
    against gravity, :math:`g_j = -\omega\cdot((c - p)\times m\,g)`, is a
    sinusoid, :math:`g_j(\delta) = g_j\cos\delta + g_j'\sin\delta` with
    :math:`g_j' = -\omega\cdot((\omega\times(c - p))\times m\,g)`
    (constant for a prismatic joint), read off the WORLD Jacobian column
    :math:`(v_0, \omega)`, :math:`v_0 = p\times\omega`. Returns the lowest
    change of :math:`g_j` over :math:`\delta\in[0, d_{up}]` (<= 0) and the highest
    over :math:`[-d_{down}, 0]` (>= 0), sampled.
    """
    model = robot.model
    pin.computeJointJacobians(model, data, q)  # WORLD columns (v_0, ω), placements
    pin.centerOfMass(model, data, pin.KinematicLevel.POSITION, True)  # subtrees
    ids = np.asarray(robot.arm_joint_ids)[arm]
    v_idx = robot.idx_v_arm[arm]
    v0, omega = data.J[:3, v_idx].T, data.J[3:, v_idx].T  # (n, 3) each
    # subtree centres of mass, stored in the joint frames
    c = np.array([data.oMi[j].act(data.com[j]) for j in ids.tolist()])  # (n, 3)
    F = np.array([data.mass[j] for j in ids.tolist()])[:, None] * model.gravity.linear
    # hold torque -(v_0·F + ω·(c × F)); c moves at v_0 + ω × c as the joint turns
    g = -((v0 * F).sum(axis=1) + (omega * _cross(c, F)).sum(axis=1))
    dg = -(omega * _cross(v0 + _cross(omega, c), F)).sum(axis=1)
    revolute = (omega * omega).sum(axis=1) > 0.5
    steps = _STEPS
    span_up = np.minimum(np.where(revolute, d_up, 0.0), np.pi)[:, None] * steps
    span_down = np.minimum(np.where(revolute, d_down, 0.0), np.pi)[:, None] * steps
    up = g[:, None] * np.cos(span_up) + dg[:, None] * np.sin(span_up)
    down = g[:, None] * np.cos(span_down) - dg[:, None] * np.sin(span_down)
    return up.min(axis=1) - g, down.max(axis=1) - g


def acceleration_interval(
    state: RobotState,
    columns: np.ndarray,
    torque_max: np.ndarray,
    arm: np.ndarray | None = None,
    d_up: np.ndarray | None = None,
    d_down: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Per column j of u, :math:`[a_-, a_+]` within the torque ratings.

    :math:`|\Gamma_0 + t_j a| \le \Gamma_{max}` (module docstring).

    Accelerations [rad/s² or m/s²] of joint j alone (the other entries of
    :math:`\dot u` zero) that the motor torques can give at this state; see
    the module docstring. An empty interval (the torques cannot even hold
    the robot still) comes back as :math:`a_- > a_+`.

    Args:
        state: The robot state (q, u).
        columns: Indices in u of the joints, shape (n,).
        torque_max: Motor torque ratings [N·m or N], shape (n_motors,).
        arm: Arm indices of the joints (their motors are the first n_arm).
            Given with the distances, :math:`a_-` holds on the way to the
            upper limit and :math:`a_+` on the way to the lower one, against
            the gravity torque of the joint there
            (:func:`_gravity_along_the_path`).
        d_up: Distances to the upper limits [rad or m], shape (n,).
        d_down: Distances to the lower limits [rad or m], shape (n,).

    Returns:
        ``(a_minus, a_plus)``, each shape (n,).
    """
    robot = state.robot
    terms = _actuation(robot)
    model, data = robot.model, terms.data
    A = pin.crba(model, data, state.q)
    A = np.where(terms.strictly_lower, A.T, A)  # pinocchio fills the upper triangle
    S = state.S
    bias = pin.rnea(model, data, state.q, state.v, state.drift_joint_acceleration)
    M_star = terms.M_star
    if M_star is None:
        M_star = _torque_weighted_inverse(state.motor_rate_map.T, torque_max)
        if terms.constant:
            terms.M_star = M_star
    gamma0 = M_star @ (S.T @ bias)  # (n_m,) torque at u_dot = 0
    t = M_star @ (S.T @ (A @ S[:, columns]))  # (n_m, n) torque per unit a
    n = len(columns)
    gamma_up = np.repeat(gamma0[:, None], n, axis=1)  # (n_m, n) on the way up
    gamma_down = gamma_up.copy()
    if arm is not None and d_up is not None and d_down is not None:
        fall, rise = _gravity_along_the_path(
            robot, data, state.q, arm, np.maximum(d_up, 0.0), np.maximum(d_down, 0.0)
        )
        own = (arm, np.arange(n))
        gamma_up[own] += fall
        gamma_down[own] += rise
    a_minus = _interval(gamma_up, t, torque_max)[0]
    a_plus = _interval(gamma_down, t, torque_max)[1]
    return a_minus, a_plus


def _interval(
    gamma0: np.ndarray, t: np.ndarray, torque_max: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    r"""Per column, the a with :math:`|\Gamma_0 + t a| \le \Gamma_{max}` (rows)."""
    room_up = torque_max[:, None] - gamma0  # t a <= room_up
    room_down = -torque_max[:, None] - gamma0  # t a >= room_down
    with np.errstate(divide="ignore", invalid="ignore"):
        pos, neg = t > 0.0, t < 0.0
        hi = np.where(pos, room_up / t, np.where(neg, room_down / t, np.inf))
        lo = np.where(pos, room_down / t, np.where(neg, room_up / t, -np.inf))
    a_plus, a_minus = hi.min(axis=0), lo.max(axis=0)
    # a motor the joint does not move that is already past its rating: no a
    stuck = ((room_up < 0.0) | (room_down > 0.0)) & ~(pos | neg)
    if stuck.any():
        dead = stuck.any(axis=0)
        a_plus = np.where(dead, -np.inf, a_plus)
        a_minus = np.where(dead, np.inf, a_minus)
    return a_minus, a_plus


def viable_speed(
    distance: np.ndarray, deceleration: np.ndarray, gain: float, dt: float
) -> np.ndarray:
    r"""Largest velocity toward a limit after the tick that can still stop before it.

    With damper gain k (:math:`k\Delta t \le 1`) and braking deceleration a
    (> 0), on a distance d >= 0:

    .. math::

        B(d) = \begin{cases} k\,d & d \le d_0 = a/k^2 \\
        -\tfrac{a\Delta t}{2} + \sqrt{\tfrac{a^2\Delta t^2}{4} + 2a(d - c)}
        & d > d_0, \quad c = \tfrac{a(1 - k\Delta t)}{2k^2}.\end{cases}

    The second branch is the discrete-time braking curve (Del Prete 2018):
    with :math:`q^+ = q + \Delta t\,v^+`, a velocity on it falls by exactly
    :math:`a\Delta t` per tick down to rest at :math:`d = c`, so
    :math:`B(d - \Delta t B(d)) = B(d) - a\Delta t`; it meets the damper
    line at :math:`d_0` (where the damper asks for :math:`k^2 d_0 = a`).
    a = 0 gives 0, a = inf the damper alone.

    Args:
        distance: d [rad or m], shape (n,), >= 0.
        deceleration: a [rad/s² or m/s²], shape (n,), >= 0 (inf allowed).
        gain: k [1/s].
        dt: Tick [s].

    Returns:
        B(d) [rad/s or m/s], shape (n,).
    """
    k = gain
    line = k * distance
    a = np.minimum(deceleration, 1e12)  # inf: the damper alone
    d0 = a / (k * k)
    c = a * (1.0 - k * dt) / (2.0 * k * k)
    half = 0.5 * a * dt
    curve = -half + np.sqrt(half * half + 2.0 * a * np.maximum(distance - c, 0.0))
    return np.where(distance <= d0, line, curve)
