"""JointPositionLimit is viable at torque level: a joint always stops before its limit.

The viable bound (Del Prete 2018) in a hand-built case, the damper unchanged
without a braking deceleration or without the state's dynamics (velocity
level), the torque interval against the ratings, the gravity torque along
the way against pinocchio, and closed loops (forward dynamics, torque
level) in which the damper alone crosses the limit under gravity with tight
torque ratings and the viable bound does not, for the QPs and the closed
form.
"""

import numpy as np
import pinocchio as pin
import pytest
from conftest import arm_home, make_test_robot, torque_loop

from wbc.constraints import (
    JointPositionLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
    torque_braking_deceleration,
)
from wbc.constraints._braking import (
    BrakingEstimate,
    acceleration_interval,
    viable_speed,
)
from wbc.constraints.joint_position_limit import HOLD_FRACTION
from wbc.controllers import (
    ClosedFormController,
    HierarchicalQPController,
    WeightedQPController,
)
from wbc.controllers.formulation import fast_reduced_dynamics
from wbc.exceptions import ConstraintDefinitionError
from wbc.model import RobotState
from wbc.model.dynamics import reduced_dynamics
from wbc.tasks import PostureTask

DT = 0.01  # [s]
K = 10.0  # [1/s] damper gain
SHOULDER = 1  # arm index of the shoulder pitch (arm_joint2), loaded by gravity
CONTROLLERS = [HierarchicalQPController, WeightedQPController, ClosedFormController]


@pytest.fixture(scope="module")
def robot():
    return make_test_robot(2, 0)


def with_joint(robot, q, arm_index, value):
    q = q.copy()
    joint = robot.model.joints[robot.arm_joint_ids[arm_index]]
    q[joint.idx_q] = value
    return q


def test_the_bound_is_k_d_near_the_limit_and_the_braking_parabola_away(robot):
    """Hand-built: a = 2 rad/s², k = 10 /s, dt = 10 ms, at rest."""
    cap = 2.0 / HOLD_FRACTION  # the bound plans with HOLD_FRACTION of the cap
    a = 2.0
    limit = JointPositionLimit(
        robot, gain=K, torque_aware=False, deceleration=cap, margin=0.0
    )
    lo, hi = robot.arm_position_limits
    j = SHOULDER
    c = a * (1 - K * DT) / (2 * K**2)  # where the parabola stops
    for d in (0.005, 0.01, 0.02, 0.1, 0.5, 1.0):
        q = with_joint(robot, robot.neutral(), j, hi[j] - d)
        b = limit.compute_bounds(RobotState(robot, q), DT)
        if d <= a / K**2:
            expected = K * d
        else:
            half = a * DT / 2
            expected = -half + np.sqrt(half**2 + 2 * a * (d - c))
        assert b.upper[j] == pytest.approx(expected, rel=1e-12)
        # the continuous-time sqrt(2 a d) is an upper envelope, within a dt
        assert b.upper[j] <= np.sqrt(2 * a * d) + 1e-12
        if d > 0.1:
            assert b.upper[j] >= np.sqrt(2 * a * d) - a * DT - a / K**2
        # the other side is far: the lower row is the parabola on lo's side
        d_lo = q[robot.model.joints[robot.arm_joint_ids[j]].idx_q] - lo[j]
        assert b.lower[j] == pytest.approx(-viable_speed(d_lo, a, K, DT), rel=1e-12)


@pytest.mark.parametrize("d", [0.003, 0.02, 0.05, 0.3, 1.2])
def test_braking_at_a_from_the_bound_stops_before_the_limit(d):
    """Discrete braking (q+ = q + dt v+) from v = B(d) never crosses, any a."""
    for a in (0.5, 3.0, 40.0):
        for fraction in (0.5, 0.9, 1.0):
            v = float(viable_speed(np.array([d]), np.array([fraction * a]), K, DT)[0])
            x = 0.0  # travelled [rad]
            x += DT * v
            while v > 0:
                v = max(0.0, v - a * DT)  # the true deceleration a >= planned
                x += DT * v
            assert x <= d + 1e-12, (d, a, fraction)


def test_without_a_deceleration_the_bounds_are_the_damper(robot, rng):
    """torque_aware=False, no deceleration: -k(q - q_min) <= u <= k(q_max - q)."""
    limit = JointPositionLimit(robot, gain=K, torque_aware=False)
    lo, hi = robot.arm_position_limits
    for _ in range(20):
        q = pin.randomConfiguration(robot.model)
        u = rng.normal(size=robot.nu)
        b = limit.compute_bounds(RobotState(robot, q, u), DT)
        q_m = robot.arm_positions(q)
        np.testing.assert_array_equal(b.upper, K * (hi - q_m))
        np.testing.assert_array_equal(b.lower, K * (lo - q_m))


def test_strong_motors_far_from_gravity_leave_the_damper_near_the_limits(robot):
    """Torque aware, at rest, close to a limit: the bound is k d (the line)."""
    limit = JointPositionLimit(robot, gain=K, torque_aware=True)
    plain = JointPositionLimit(robot, gain=K, torque_aware=False)
    lo, hi = robot.arm_position_limits
    q = with_joint(robot, arm_home(robot), 2, hi[2] - 0.01)
    state = RobotState(robot, q)
    fast_reduced_dynamics(state)  # torque level
    b, b0 = limit.compute_bounds(state, DT), plain.compute_bounds(state, DT)
    assert b.upper[2] == pytest.approx(b0.upper[2], rel=1e-12)


def test_gravity_along_the_path_matches_pinocchio(robot, rng):
    """The sinusoid's extremes against computeGeneralizedGravity on a grid."""
    arm = np.arange(robot.n_arm)
    est = BrakingEstimate(robot, robot.idx_u_arm, robot.motor_torque_limit, arm)
    for _ in range(5):
        q = with_joint(robot, robot.neutral(), 1, rng.uniform(-1.5, 1.5))
        q = with_joint(robot, q, 2, rng.uniform(-2.0, 2.0))
        d_up, d_down = rng.uniform(0.1, 1.5, robot.n_arm), rng.uniform(0.1, 1.5, 3)
        change = est.gravity_change(q, np.concatenate([d_up, d_down]))
        fall, rise = change[: robot.n_arm], change[robot.n_arm :]
        g0 = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
        for k in arm:
            iv = robot.idx_v_arm[k]
            values = {}
            for side, span in (("up", d_up[k]), ("down", -d_down[k])):
                out = []
                for s in np.linspace(0.0, span, 201):
                    step = np.zeros(robot.model.nv)
                    step[iv] = s
                    qs = pin.integrate(robot.model, q, step)
                    g = pin.computeGeneralizedGravity(
                        robot.model, robot.model.createData(), qs
                    )
                    out.append(g[iv] - g0[iv])
                values[side] = np.array(out)
            # sampled at 9 points: within the sinusoid's curvature between them
            tol = 1e-9 + 0.01 * np.abs(values["up"]).max()
            assert fall[k] == pytest.approx(values["up"].min(), abs=tol)
            tol = 1e-9 + 0.01 * np.abs(values["down"]).max()
            assert rise[k] == pytest.approx(values["down"].max(), abs=tol)


def _tight_ratings(robot, factor):
    """The shoulder pitch rated ``factor`` times its gravity torque held level."""
    q = with_joint(robot, robot.neutral(), SHOULDER, np.pi / 2)
    dyn = reduced_dynamics(RobotState(robot, q))
    ratings = robot.motor_torque_limit.copy()
    ratings[SHOULDER] = factor * abs(dyn.n_bar[robot.idx_u_arm[SHOULDER]])
    return ratings


def test_without_the_dynamics_the_bounds_are_the_plain_damper(robot, rng):
    """Velocity level (no dynamics on the state): the damper, capped if asked."""
    ratings = _tight_ratings(robot, 1.1)
    aware = JointPositionLimit(robot, gain=K, torque_aware=True, torque_max=ratings)
    plain = JointPositionLimit(robot, gain=K, torque_aware=False)
    capped = JointPositionLimit(
        robot, gain=K, torque_aware=True, torque_max=ratings, deceleration=3.0
    )
    only_cap = JointPositionLimit(robot, gain=K, torque_aware=False, deceleration=3.0)
    lo, hi = robot.arm_position_limits
    for _ in range(20):
        q = with_joint(robot, arm_home(robot), SHOULDER, hi[SHOULDER] - 0.05)
        u = rng.normal(size=robot.nu)
        state = RobotState(robot, q, u)
        assert state.computed_dynamics is None
        b, b0 = aware.compute_bounds(state, DT), plain.compute_bounds(state, DT)
        q_m = robot.arm_positions(q)
        np.testing.assert_array_equal(b.upper, K * (hi - q_m))
        np.testing.assert_array_equal(b.lower, K * (lo - q_m))
        np.testing.assert_array_equal(b.upper, b0.upper)
        c, c0 = capped.compute_bounds(state, DT), only_cap.compute_bounds(state, DT)
        np.testing.assert_array_equal(c.upper, c0.upper)
        np.testing.assert_array_equal(c.lower, c0.lower)
        # at torque level the same constraint reads the estimate
        fast_reduced_dynamics(state)
        assert not np.array_equal(aware.compute_bounds(state, DT).upper, b.upper)


def test_the_bounds_are_never_looser_than_the_damper(robot, rng):
    """Eased or not, -k (q - q_min) <= lower <= upper <= k (q_max - q) inside."""
    lo, hi = robot.arm_position_limits
    for ratings in (_tight_ratings(robot, 1.05), _tight_ratings(robot, 3.0)):
        for cap in (None, 2.0):
            limit = JointPositionLimit(
                robot, gain=K, torque_aware=True, torque_max=ratings, deceleration=cap
            )
            for _ in range(20):
                q = robot.random_configuration(rng)
                state = RobotState(robot, q, 3.0 * rng.normal(size=robot.nu))
                fast_reduced_dynamics(state)  # torque level
                b = limit.compute_bounds(state, DT)
                q_m = robot.arm_positions(q)
                assert np.all(b.upper <= K * (hi - q_m) + 1e-12)
                assert np.all(b.lower >= K * (lo - q_m) - 1e-12)


def test_the_cached_dynamics_give_the_bounds_of_the_model_dynamics(robot, rng):
    """fast_reduced_dynamics (stored on the state) vs reduced_dynamics of the model."""
    ratings = _tight_ratings(robot, 1.2)
    limit = JointPositionLimit(robot, gain=K, torque_aware=True, torque_max=ratings)
    for _ in range(10):
        q = with_joint(robot, arm_home(robot), SHOULDER, rng.uniform(0.2, 2.0))
        state = RobotState(robot, q, rng.normal(size=robot.nu))
        assert fast_reduced_dynamics(state) is fast_reduced_dynamics(state)
        assert state.computed_dynamics is fast_reduced_dynamics(state)
        b = limit.compute_bounds(state, DT)
        other = RobotState(robot, q, state.u)
        other._dynamics = reduced_dynamics(other)  # computed apart
        b0 = limit.compute_bounds(other, DT)
        np.testing.assert_allclose(b.upper, b0.upper, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(b.lower, b0.lower, rtol=1e-10, atol=1e-12)


def test_the_interval_ends_put_a_motor_at_its_rating(robot, rng):
    """Γ = M̄*(Ā e_j a + n̄) (eq. 25) within the ratings on [a_-, a_+], not past."""
    ratings = _tight_ratings(robot, 1.3)
    arm = np.arange(robot.n_arm)
    columns = robot.idx_u_arm
    checked = 0
    for _ in range(5):
        q = with_joint(robot, arm_home(robot), SHOULDER, rng.uniform(-1.0, 1.5))
        state = RobotState(robot, q, rng.normal(size=robot.nu) * 0.3)
        dyn = reduced_dynamics(state)
        zero = np.zeros(2 * robot.n_arm)  # no gravity change along the way
        a_minus, a_plus = acceleration_interval(state, dyn, columns, ratings, arm, zero)
        M_inv = np.linalg.inv(dyn.M_bar)  # not over-actuated: M̄* = M̄^-1
        for j, col in enumerate(columns):
            if not a_minus[j] <= a_plus[j]:
                continue
            for a, outward in ((a_minus[j], -1.0), (a_plus[j], 1.0)):
                torque = M_inv @ (dyn.A_bar[:, col] * a + dyn.n_bar)
                assert np.all(np.abs(torque) <= ratings * (1 + 1e-9))
                past = a + outward * 1e-6 * max(1.0, abs(a))
                torque = M_inv @ (dyn.A_bar[:, col] * past + dyn.n_bar)
                assert np.any(np.abs(torque) > ratings)
                checked += 1
    assert checked > 0


def _drive_at_the_limit(robot, controller, ratings, q, ticks, u=None, **limit_options):
    """A posture target 1 rad past the shoulder's upper limit, forward dynamics."""
    lo, hi = robot.arm_position_limits
    target = robot.arm_positions(q).copy()
    target[SHOULDER] = hi[SHOULDER] + 1.0
    tasks = [PostureTask(robot, target=target, gain=8.0)]
    constraints = [
        MotorVelocityLimit(robot),
        MotorTorqueLimit(robot, torque_max=ratings),
        JointPositionLimit(
            robot,
            gain=K,
            torque_max=ratings,
            **({"torque_aware": True} | limit_options),
        ),
    ]
    return torque_loop(robot, controller, tasks, constraints, q, ticks, DT, u)


@pytest.mark.parametrize("controller_type", CONTROLLERS)
@pytest.mark.parametrize("factor", [1.05, 1.1, 1.3])
def test_a_joint_driven_at_its_limit_under_gravity_never_crosses(
    robot, controller_type, factor
):
    """Gravity pulls the shoulder toward its limit; torques just above holding."""
    lo, hi = robot.arm_position_limits
    ratings = _tight_ratings(robot, factor)
    q0 = with_joint(robot, robot.neutral(), SHOULDER, 0.3)
    controller = controller_type(level="torque")
    closest = np.inf
    for state, command, status in _drive_at_the_limit(
        robot, controller, ratings, q0, 250
    ):
        q_m = state.arm_positions
        assert np.all(q_m <= hi + 1e-9) and np.all(q_m >= lo - 1e-9)
        assert np.all(np.abs(command.torque) <= ratings + 1e-7)
        assert "joint_position_limit" not in status.relaxed
        closest = min(closest, hi[SHOULDER] - q_m[SHOULDER])
    assert closest < 0.01  # it did get to the limit


@pytest.mark.parametrize("controller_type", CONTROLLERS[:2])
def test_the_damper_alone_crosses_in_the_same_loop(robot, controller_type):
    """The loop above exercises viability: without it the joint crosses."""
    hi = robot.arm_position_limits[1]
    ratings = _tight_ratings(robot, 1.1)
    q0 = with_joint(robot, robot.neutral(), SHOULDER, 0.3)
    loop = _drive_at_the_limit(
        robot, controller_type(level="torque"), ratings, q0, 250, torque_aware=False
    )
    assert any(s.arm_positions[SHOULDER] > hi[SHOULDER] + 1e-3 for s, _, _ in loop)


@pytest.mark.parametrize("controller_type", CONTROLLERS[:2])
def test_a_joint_past_its_limit_is_named_and_pulled_back(robot, controller_type):
    """Start 0.05 rad past the limit, moving out at 1 rad/s, tight torques."""
    lo, hi = robot.arm_position_limits
    ratings = _tight_ratings(robot, 1.1)
    q0 = with_joint(robot, robot.neutral(), SHOULDER, hi[SHOULDER] + 0.05)
    u0 = np.zeros(robot.nu)
    u0[robot.idx_u_arm[SHOULDER]] = 1.0
    controller = controller_type(level="torque")
    past = []
    for state, command, status in _drive_at_the_limit(
        robot, controller, ratings, q0, 200, u=u0
    ):
        assert np.all(np.abs(command.torque) <= ratings + 1e-7)
        past.append(state.arm_positions[SHOULDER] - hi[SHOULDER])
        if past[-1] > 1e-6:  # named on every tick until it is back
            assert not status.ok
            assert robot.arm_joint_names[SHOULDER] in status.message
        if "joint_position_limit" in status.relaxed:
            assert not status.ok  # never silent while it cannot hold
        q = state.q
    past = np.array(past)
    assert past[-1] <= 1e-4  # back (the damper returns at rate k)
    peak = int(np.argmax(past))
    assert np.all(np.diff(past[peak:]) <= 1e-9)  # turned back, then monotone
    # the peak is within what braking at the torque-limited rate allows
    v0 = 1.0
    dyn = reduced_dynamics(RobotState(robot, q))
    i = robot.idx_u_arm[SHOULDER]
    a = (ratings[SHOULDER] + dyn.n_bar[i]) / dyn.A_bar[i, i]  # own-motor braking
    assert past[peak] <= 0.05 + v0**2 / (2 * a * 0.5) + 1e-3


# ------------------------------------------- deceleration="torques" (constant)
def test_the_torque_deceleration_is_what_rnea_needs_at_every_sample(robot):
    """Braking at the figure needs torques within the ratings (full-model RNEA).

    The samples are ``robot.random_configuration(rng, 0.0)`` of
    ``default_rng(seed)``, at rest: Γ = M̄⁻¹ Sᵀ τ with τ = RNEA(q, 0, S u̇)
    (eq. 25, M̄ square here). At the sample that sets a joint's figure,
    braking 0.1 % harder breaks a rating.
    """
    ratings = _tight_ratings(robot, 1.6)
    figure = torque_braking_deceleration(robot, ratings, samples=40, seed=3)
    assert np.all(figure > 0.0) and np.all(np.isfinite(figure))
    rng = np.random.default_rng(3)
    data = robot.model.createData()
    worst = np.full(robot.n_arm, np.inf)  # least margin ratio per joint
    for _ in range(40):
        q = robot.random_configuration(rng, 0.0)
        state = RobotState(robot, q)
        M_bar = reduced_dynamics(state).M_bar
        for j, col in enumerate(robot.idx_u_arm):
            for sign in (-1.0, 1.0):
                for scale in (1.0, 1.001):
                    u_dot = np.zeros(robot.nu)
                    u_dot[col] = sign * scale * figure[j]
                    tau = pin.rnea(
                        robot.model, data, q, np.zeros(robot.model.nv), state.S @ u_dot
                    )
                    torque = np.linalg.solve(M_bar, state.S.T @ tau)
                    ratio = float(np.max(np.abs(torque) / ratings))
                    if scale == 1.0:
                        assert ratio <= 1.0 + 1e-9
                    else:
                        worst[j] = min(worst[j], -ratio)
    assert np.all(-worst > 1.0)  # somewhere 0.1 % more breaks a rating


def test_deceleration_torques_is_the_share_of_the_figure(robot):
    ratings = _tight_ratings(robot, 1.6)
    limit = JointPositionLimit(
        robot, deceleration="torques", torque_max=ratings, braking_fraction=0.4
    )
    figure = torque_braking_deceleration(robot, ratings)
    np.testing.assert_allclose(limit.deceleration, 0.4 * figure[limit._index])


def test_deceleration_torques_names_what_is_wrong(robot):
    with pytest.raises(ConstraintDefinitionError, match="'torque'"):
        JointPositionLimit(robot, deceleration="torque")
    weak = _tight_ratings(robot, 0.5)  # the shoulder cannot hold itself level
    with pytest.raises(ConstraintDefinitionError, match=robot.arm_joint_names[1]):
        JointPositionLimit(robot, deceleration="torques", torque_max=weak)
    no_ratings = np.full(robot.n_motors, np.inf)
    with pytest.raises(ConstraintDefinitionError, match="finite"):
        JointPositionLimit(robot, deceleration="torques", torque_max=no_ratings)


@pytest.mark.parametrize("controller_type", CONTROLLERS)
@pytest.mark.parametrize("factor", [1.1, 1.3])
def test_the_constant_torque_deceleration_never_crosses(robot, controller_type, factor):
    """The loop of the torque-aware test with the constant figure instead."""
    lo, hi = robot.arm_position_limits
    ratings = _tight_ratings(robot, factor)
    q0 = with_joint(robot, robot.neutral(), SHOULDER, 0.3)
    closest = np.inf
    for state, command, status in _drive_at_the_limit(
        robot,
        controller_type(level="torque"),
        ratings,
        q0,
        250,
        torque_aware=False,
        deceleration="torques",
    ):
        q_m = state.arm_positions
        assert np.all(q_m <= hi + 1e-9) and np.all(q_m >= lo - 1e-9)
        assert np.all(np.abs(command.torque) <= ratings + 1e-7)
        assert "joint_position_limit" not in status.relaxed
        closest = min(closest, hi[SHOULDER] - q_m[SHOULDER])
    assert closest < 0.05  # it came near the limit
