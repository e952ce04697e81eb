r"""Braking deceleration the motor torques can give a joint, and viable velocity bounds.

Used by :class:`~wbc.constraints.JointPositionLimit` at torque level: a
joint must be stoppable before its limit with the deceleration the torques
can actually deliver (Del Prete 2018, "Joint position and velocity bounds
in discrete-time acceleration/torque control", IEEE RA-L).

Torque needed for :math:`\dot u` (eq. 25, contact forces left out):
:math:`\Gamma = \bar M^\star(\bar A\dot u + \bar n)`. With only joint j
accelerating, :math:`\dot u = a\,e_j`, it is :math:`\Gamma_0 + t_j a` with
:math:`\Gamma_0 = \bar M^\star\bar n` and :math:`t_j = \bar M^\star\bar A e_j`,
and :math:`|\Gamma| \le \Gamma_{max}` gives an interval :math:`[a_-, a_+]`
of accelerations: a witness that the other joints can hold while joint j
brakes.

Speed: :math:`\bar A, \bar n, \bar M` are those the torque-level
controllers computed for the tick (:attr:`RobotState.computed_dynamics`),
so no second CRBA/RNEA; the gravity along the way takes one pinocchio call
(the centre-of-mass Jacobian) and array operations over the joints.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.model.dynamics import ReducedDynamics, reduced_dynamics
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState

_STEPS = np.linspace(0.0, 1.0, 9)[:, None]  # samples along the way


def _torque_weighted_inverse(M_bar: np.ndarray, torque_max: np.ndarray) -> np.ndarray:
    r""":math:`\bar M^\star`: :math:`\bar M^{-1}`, or the weighted inverse.

    On over-actuated bases with :math:`W = 1/\Gamma_{max}^2`, the
    controllers' default torque weight.
    """
    if M_bar.shape[0] == M_bar.shape[1]:
        return np.linalg.inv(M_bar)
    W_inv_MT = M_bar.T * (torque_max**2)[:, None]  # (n_m, nu)
    return W_inv_MT @ np.linalg.inv(M_bar @ W_inv_MT)


class BrakingEstimate:
    r"""The accelerations toward the limits the torques allow, for some arm joints.

    Holds what does not change between ticks (index maps, the joint types,
    :math:`\bar M^\star` while :math:`\bar M` is constant, a pinocchio Data
    for the centre-of-mass Jacobian). The two sides of each joint are
    stacked, [toward the upper limit; toward the lower one], the lower
    side's accelerations with their sign flipped: ``toward`` is
    :math:`[a_-; -a_+]` of :func:`acceleration_interval`.

    Args:
        robot: The robot.
        columns: Indices in u of the joints, shape (n,).
        torque_max: Motor torque ratings [N·m or N], shape (n_motors,).
        arm: Arm indices of the joints (their motors are the first n_arm).
    """

    def __init__(
        self,
        robot: MobileManipulator,
        columns: np.ndarray,
        torque_max: np.ndarray,
        arm: np.ndarray,
    ) -> None:
        model = robot.model
        n = len(columns)
        self.robot = robot
        self.torque_max = np.asarray(torque_max, dtype=float)
        self._room_up = self.torque_max[:, None]
        self._room_down = -self.torque_max[:, None]
        self._sign = np.concatenate([np.ones(n), -np.ones(n)])
        select = np.zeros((robot.nu, 2 * n))  # u_dot of each side, per unit
        select[columns, np.arange(n)] = 1.0
        select[columns, n + np.arange(n)] = -1.0
        self._select = select
        own = np.zeros((robot.n_motors, 2 * n))  # each joint's own motor
        own[arm, np.arange(n)] = own[arm, n + np.arange(n)] = 1.0
        self._own = own
        self._v_index = np.concatenate([robot.idx_v_arm[arm]] * 2)
        self.data = model.createData()  # the CoM Jacobian only: state kinematics kept
        q0 = pin.neutral(model)
        pin.computeJointJacobians(model, self.data, q0)
        omega = self.data.J[3:, self._v_index]
        revolute = (omega * omega).sum(axis=0) > 0.5  # |ω| = 1; prismatic: 0
        self._span_cap = np.where(revolute, np.pi, 0.0)  # [rad]; none if prismatic
        self._mass = pin.computeTotalMass(model)
        self._gravity: tuple[bytes, np.ndarray] | None = None
        self._constant = robot.platform.n_steered == 0
        self._M_star: np.ndarray | None = None

    def _gravity_rows(self) -> np.ndarray:
        """[g; [g]×], shape (4, 3): g·x and g × x of the model's gravity."""
        gravity = self.robot.model.gravity.linear
        key = gravity.tobytes()
        cached = self._gravity
        if cached is None or cached[0] != key:
            gx, gy, gz = (float(x) for x in gravity)
            rows = np.array(
                [[gx, gy, gz], [0.0, -gz, gy], [gz, 0.0, -gx], [-gy, gx, 0.0]]
            )
            cached = self._gravity = (key, rows)
        return cached[1]

    def gravity_change(self, q: np.ndarray, distances: np.ndarray) -> np.ndarray:
        r"""How much the gravity torque of each joint falls or rises on its way.

        Turning joint j alone by δ turns the centre of mass c of its subtree
        (mass m) about the joint axis ω through p, so the torque that holds
        it against gravity, :math:`g_j = -\omega\cdot((c - p)\times m\,g)`,
        is a sinusoid, :math:`g_j(\delta) = g_j\cos\delta + g_j'\sin\delta`
        with :math:`g_j' = -\omega\cdot((\omega\times(c - p))\times m\,g)`
        (constant for a prismatic joint). With the WORLD Jacobian column
        :math:`(v_0, \omega)`, :math:`v_0 = p\times\omega`, both come from
        the column of the centre-of-mass Jacobian, :math:`m_{tot}J_{com}e_j
        = m(v_0 + \omega\times c)`: :math:`g_j = -g\cdot m_{tot}J_{com}e_j`
        and :math:`g_j' = \omega\cdot(g\times m_{tot}J_{com}e_j)`.

        Args:
            q: Configuration, shape (nq,).
            distances: :math:`[d_{up}; d_{down}]` >= 0 [rad or m], shape (2n,).

        Returns:
            [the lowest change of :math:`g_j` over :math:`\delta\in[0,
            d_{up}]` (<= 0); the highest over :math:`[-d_{down}, 0]` (>= 0)]
            [N·m or N], sampled, shape (2n,).
        """
        model, data = self.robot.model, self.data
        J_com = pin.jacobianCenterOfMass(model, data, q, False)  # and WORLD data.J
        omega = data.J[3:][:, self._v_index]  # (3, 2n)
        moment = J_com[:, self._v_index] * self._mass  # m (v_0 + ω × c)
        rows = self._gravity_rows().dot(moment)  # [g·moment; g × moment]
        hold = -rows[0]  # g_j
        slope = (omega * rows[1:]).sum(axis=0)  # g_j'
        span = _STEPS * np.minimum(distances, self._span_cap)  # (9, 2n)
        # the lower side with its sign flipped: g(δ) = g cos δ - g' sin δ
        values = (self._sign * hold) * np.cos(span) + slope * np.sin(span)
        return self._sign * values.min(axis=0) - hold

    def toward(
        self, state: RobotState, dynamics: ReducedDynamics, distances: np.ndarray
    ) -> np.ndarray:
        r""":math:`[a_-; -a_+]` [rad/s² or m/s²], shape (2n,).

        :math:`|\Gamma_0 + t_j a| \le \Gamma_{max}` (module docstring), with
        the gravity change on the way (:meth:`gravity_change`) on each
        joint's own motor: :math:`a_-` holds on the way to the upper limit,
        :math:`a_+` on the way to the lower one. An empty interval (the
        torques cannot even hold the robot still) has :math:`a_- > a_+`.

        Args:
            state: The robot state (q, u).
            dynamics: Its reduced dynamics (eq. 25), e.g.
                :attr:`RobotState.computed_dynamics`.
            distances: :math:`[d_{up}; d_{down}]` >= 0 [rad or m], shape (2n,).

        Divides by zero where a motor does not couple (call it under
        ``np.errstate(divide="ignore", invalid="ignore")``).
        """
        M_star = self._M_star
        if M_star is None:
            M_star = _torque_weighted_inverse(dynamics.M_bar, self.torque_max)
            if self._constant:
                self._M_star = M_star
        gamma0 = M_star.dot(dynamics.n_bar)  # (n_m,) torque at u_dot = 0
        t = M_star.dot(dynamics.A_bar.dot(self._select))  # (n_m, 2n) per unit
        change = self.gravity_change(state.q, distances)
        gamma = gamma0[:, None] + self._own * change  # (n_m, 2n)
        pos = t > 0.0
        # t a >= -Γmax - Γ where t > 0, t a <= Γmax - Γ where t < 0 (divide="ignore")
        lowest = (np.where(pos, self._room_down, self._room_up) - gamma) / t
        if t.all():
            return lowest.max(axis=0)
        still = ~(pos | (t < 0.0))
        lowest[still] = -np.inf
        toward = lowest.max(axis=0)
        over = np.abs(gamma) > self._room_up  # a motor past its rating
        if over.any():  # one the joint does not move: no a
            toward[(over & still).any(axis=0)] = np.inf
        return toward


def acceleration_interval(
    state: RobotState,
    dynamics: ReducedDynamics,
    columns: np.ndarray,
    torque_max: np.ndarray,
    arm: np.ndarray,
    distances: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Per column j of u, :math:`[a_-, a_+]` within the torque ratings.

    :meth:`BrakingEstimate.toward` unstacked (a new estimate each call: the
    constraint keeps its own).

    Returns:
        ``(a_minus, a_plus)`` [rad/s² or m/s²], each shape (n,).
    """
    n = len(columns)
    estimate = BrakingEstimate(state.robot, columns, torque_max, arm)
    with np.errstate(divide="ignore", invalid="ignore"):
        toward = estimate.toward(state, dynamics, distances)
    return toward[:n], -toward[n:]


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
    c = a * ((1.0 - k * dt) / (2.0 * k * k))
    half = a * (0.5 * dt)
    curve = np.sqrt(half * half + 2.0 * a * np.maximum(distance - c, 0.0)) - half
    return np.where(distance <= d0, line, curve)


def torque_braking_deceleration(
    robot: MobileManipulator,
    torque_max: np.ndarray | None = None,
    samples: int = 256,
    seed: int = 0,
) -> np.ndarray:
    r"""Deceleration the motor torques give each arm joint everywhere, at rest.

    For ``samples`` random configurations (arm joints uniform within their
    limits, steering at random) and :math:`u = 0`, the interval
    :math:`[a_-, a_+]` of one joint accelerating alone with the others held
    (:func:`acceleration_interval`, eq. 25 with :math:`\Gamma_0 = \bar
    M^\star\bar n` the torque that holds the robot against gravity); the
    braking deceleration is the smaller of :math:`-a_-` (toward the upper
    limit) and :math:`a_+` (toward the lower one), and the function returns
    its least value over the samples. The sampling covers the gravity along
    any way to a limit; it does not cover several joints braking together
    or the velocity terms of :math:`\bar n` (a fast arm): plan with a
    fraction of it, e.g. half, as :class:`~wbc.constraints.JointPositionLimit`
    does with ``deceleration="torques"``.

    Args:
        robot: The robot.
        torque_max: Motor torque ratings [N·m or N], shape (n_motors,);
            default ``robot.motor_torque_limit``.
        samples: Random configurations (>= 1).
        seed: Seed of their generator (the result depends on it only).

    Returns:
        [rad/s² or m/s²], shape (n_arm,), ``robot.arm_joint_names`` order:
        ``inf`` for a joint no motor rating limits, 0 or less where the
        torques cannot even hold the joint still in some sampled configuration.
    """
    rng = np.random.default_rng(seed)
    ratings = np.asarray(
        robot.motor_torque_limit if torque_max is None else torque_max, dtype=float
    )
    columns = np.asarray(robot.idx_u_arm, dtype=int)
    arm = np.arange(robot.n_arm)
    estimate = BrakingEstimate(robot, columns, ratings, arm)
    zeros = np.zeros(2 * robot.n_arm)
    u = np.zeros(robot.nu)
    worst = np.full(2 * robot.n_arm, np.inf)
    for _ in range(max(int(samples), 1)):
        state = RobotState(robot, robot.random_configuration(rng, 0.0), u)
        dynamics = reduced_dynamics(state)
        with np.errstate(divide="ignore", invalid="ignore"):
            toward = estimate.toward(state, dynamics, zeros)  # [a_-; -a_+]
        np.minimum(worst, -toward, out=worst)
    n = robot.n_arm
    return np.minimum(worst[:n], worst[n:])
