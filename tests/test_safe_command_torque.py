"""The torque-level safe command: a brake within the torque limits whose
reported command is what the dynamics give, and never worse on the motor
ratings than clipping the braking torques."""

import numpy as np
import pytest

from wbc.constraints import MotorTorqueLimit, MotorVelocityLimit
from wbc.controllers import safe_command
from wbc.controllers.formulation import weighted_inverse
from wbc.controllers.safe_command import BRAKING_TIME
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics, reduced_dynamics

DT = 0.01  # [s]


def stretched(robot):
    """The arm held horizontally: a large gravity load on the shoulder pitch."""
    q = robot.neutral()
    q[robot.model.joints[robot.model.getJointId("arm_joint2")].idx_q] = np.pi / 2
    return q


def rate_excess(state, u):
    """Largest excess of the motor rates M(q) u over the ratings, as a share of each."""
    c = state.robot.motor_velocity_limit
    return float(np.max((np.abs(state.motor_rate_map @ u) - c) / c))


def clipped_brake_rates(state, torque_max):
    """u after one tick under the torques of u_dot = -u/T_b clipped (eq. 25)."""
    dyn = reduced_dynamics(state)
    wanted = weighted_inverse(dyn.M_bar, 1.0 / torque_max**2) @ (
        dyn.A_bar @ (-state.u / BRAKING_TIME) + dyn.n_bar
    )
    torque = np.clip(wanted, -torque_max, torque_max)
    return state.u + DT * forward_dynamics(state, torque)


def over_the_rating(robot, rng, factor):
    """A stretched-arm state whose largest motor rate is ``factor`` times its rating."""
    u = rng.normal(size=robot.nu)
    state = RobotState(robot, stretched(robot), u)
    ratio = np.abs(state.motor_rate_map @ u) / robot.motor_velocity_limit
    return state.with_u(u * factor / ratio.max())


def check_consistent(state, command, torque_max):
    assert command.is_finite()
    assert np.all(np.abs(command.torque) <= torque_max + 1e-12)
    np.testing.assert_allclose(
        command.u_dot, forward_dynamics(state, command.torque), atol=1e-8
    )
    np.testing.assert_allclose(command.u, state.u + DT * command.u_dot, atol=1e-12)


def test_saturated_brake_is_consistent_and_no_worse_than_clipping(robot, rng):
    """Over the rating, torques too weak for gravity: the brake does what it says."""
    torque = MotorTorqueLimit(robot, scale=0.05)
    constraints = [MotorVelocityLimit(robot), torque]
    worse_than_clipping = 0
    for _ in range(10):
        state = over_the_rating(robot, rng, rng.uniform(1.05, 2.0))
        command, status = safe_command(
            robot, state, constraints, "torque", DT, "cause; braking"
        )
        assert not status.ok and status.message == "cause; braking"
        check_consistent(state, command, torque.torque_max)
        clipped = rate_excess(state, clipped_brake_rates(state, torque.torque_max))
        worse_than_clipping += rate_excess(state, command.u) > max(clipped, 0.0) + 1e-9
    assert worse_than_clipping == 0


def test_strong_torques_reach_the_braking_target(robot, rng):
    """Strong torques: u after the tick is s (1 - dt/T_b) u, s fitting the ratings."""
    torque = MotorTorqueLimit(robot, scale=1e4)
    brake = 1.0 - DT / BRAKING_TIME
    for factor in (0.5, 1.5):
        state = over_the_rating(robot, rng, factor)
        command, _ = safe_command(robot, state, [torque], "torque", DT, "x")
        check_consistent(state, command, torque.torque_max)
        s = min(1.0, 1.0 / factor)  # the largest rate is factor times its rating
        np.testing.assert_allclose(command.u, s * brake * state.u, atol=1e-6)
        # with a MotorVelocityLimit: its bounds (held to the tick's end) instead
        velocity = MotorVelocityLimit(robot)
        command, _ = safe_command(robot, state, [velocity, torque], "torque", DT, "x")
        check_consistent(state, command, torque.torque_max)
        k = float(command.u @ state.u) / float(state.u @ state.u)
        np.testing.assert_allclose(command.u, k * state.u, atol=1e-6)  # along u
        assert 0.0 <= k <= s * brake + 1e-9
        _, lower, upper, _ = velocity.compute_bounds(state, DT)
        rates = state.motor_rate_map @ command.u
        assert np.all(rates <= upper + 1e-7) and np.all(rates >= lower - 1e-7)


def test_at_rest_the_brake_compensates_gravity(robot):
    state = RobotState(robot, stretched(robot))
    limit = MotorTorqueLimit(robot, scale=1e3)
    command, _ = safe_command(robot, state, [limit], "torque", DT, "x")
    np.testing.assert_allclose(forward_dynamics(state, command.torque), 0.0, atol=1e-8)
    np.testing.assert_allclose(command.u, 0.0, atol=1e-10)


@pytest.mark.parametrize("dt", [0.0, np.nan])
def test_bad_tick_length_still_gives_a_consistent_brake(robot, rng, dt):
    state = over_the_rating(robot, rng, 1.5)
    limit = MotorTorqueLimit(robot)
    command, status = safe_command(robot, state, [limit], "torque", dt, "dt")
    assert not status.ok and command.is_finite()
    assert np.all(np.abs(command.torque) <= limit.torque_max + 1e-12)
    np.testing.assert_allclose(command.u, state.u)  # no time passes


@pytest.mark.parametrize("preset", ["trike_panda", "twin_steer_ur5"])
def test_closed_loop_from_over_the_rating_recovers_and_keeps_the_rates(preset):
    """Weighted QP at torque level, started 3 times over a rating: the rows
    that may not be relaxed have no common point, the brake takes over; every
    command is what the dynamics do, the excess never grows, and once back
    within the ratings the rates stay there (1e-7) for the rest of the run."""
    import pinocchio as pin

    import wbc.robots
    from wbc.constraints import JointPositionLimit
    from wbc.controllers import WeightedQPController
    from wbc.robots.presets import home_configuration
    from wbc.tasks import PostureTask

    robot = wbc.robots.load(preset)
    rng = np.random.default_rng(3)
    q = home_configuration(robot, preset)
    u = rng.normal(size=robot.nu)
    state = RobotState(robot, q, u)
    ratio = np.abs(state.motor_rate_map @ u) / robot.motor_velocity_limit
    u = 3.0 * u / ratio.max()
    limits = [
        MotorVelocityLimit(robot),
        JointPositionLimit(robot, gain=10.0),
        MotorTorqueLimit(robot),
    ]
    controller = WeightedQPController(level="torque")
    tasks = [PostureTask(robot, gain=1.0)]
    excess, braked = [], 0
    for _ in range(200):
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, limits, DT)
        braked += not status.ok
        check_consistent(state, command, robot.motor_torque_limit)
        excess.append(max(rate_excess(state, command.u), 0.0))
        u = command.u
        q = pin.integrate(robot.model, q, state.S @ u * DT)
    assert braked >= 1 and excess[0] > 1e-7  # the case is the one we want
    back = next(k for k, e in enumerate(excess) if e <= 1e-7)
    assert back <= 100
    assert np.all(np.diff(excess[: back + 1]) <= 1e-9)
    assert max(excess[back:]) <= 1e-7


def test_a_joint_braking_towards_its_limit_stops_at_its_damper(robot):
    """Strong torques: the brake holds an arm joint that heads for its limit
    within the joint's damper bound on u (JointPositionLimit)."""
    from wbc.constraints import JointPositionLimit

    damper = JointPositionLimit(robot, gain=10.0)
    lo, hi = robot.arm_position_limits
    j = int(np.flatnonzero(np.isfinite(hi))[0])  # a limited arm joint
    q = robot.neutral()
    index = robot.model.joints[robot.arm_joint_ids[j]].idx_q
    q[index] = hi[j] - 0.02
    state = RobotState(robot, q)
    u = np.zeros(robot.nu)
    C, lower, upper, _ = damper.compute_bounds(state, DT)
    row = int(np.flatnonzero(np.count_nonzero(C, axis=1) == 1)[j])
    column = int(np.flatnonzero(C[row])[0])
    u[column] = 0.5 * robot.motor_velocity_limit.min() + upper[row] / C[row, column]
    state = state.with_u(u)
    C, lower, upper, _ = damper.compute_bounds(state, DT)
    assert C[row] @ u > upper[row] + 1e-3  # the case is the one we want
    torque = MotorTorqueLimit(robot, scale=1e4)
    command, _ = safe_command(robot, state, [damper, torque], "torque", DT, "x")
    check_consistent(state, command, torque.torque_max)
    assert C[row] @ command.u <= upper[row] + 1e-6
