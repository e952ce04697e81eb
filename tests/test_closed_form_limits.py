"""Closed form and the motor and joint limits (issue 7): saturation, dampers at torque
level, and no change when no limit is active."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import arm_home, torque_loop

from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.controllers import ClosedFormController
from wbc.controllers.formulation import weighted_inverse
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics, reduced_dynamics
from wbc.tasks import FrameTask, JointLimitPotential, PostureTask

DT = 0.01  # [s]


def gravity_torque(state):
    """Motor torques that hold the robot still, M*(n_bar) (eq. 26 at u_dot = 0)."""
    robot = state.robot
    dyn = reduced_dynamics(state.with_u(np.zeros(robot.nu)))
    return weighted_inverse(dyn.M_bar, 1.0 / robot.motor_torque_limit**2) @ dyn.n_bar


def stretched(robot):
    """The arm held horizontally: the largest gravity load on the shoulder pitch."""
    q = robot.neutral()
    q[robot.model.joints[robot.model.getJointId("arm_joint2")].idx_q] = np.pi / 2
    return q


def test_gravity_above_a_rating_gives_torques_within_it_and_names_it(robot):
    state = RobotState(robot, stretched(robot))
    holding = np.abs(gravity_torque(state))  # independent: the reduced dynamics
    limit = MotorTorqueLimit(robot, torque_max=np.maximum(0.5 * holding, 1.0))
    assert np.any(holding > limit.torque_max)  # the case is the one we want
    tasks = [PostureTask(robot, target=robot.arm_positions(state.q), gain=1.0)]
    controller = ClosedFormController(level="torque")
    command, status = controller.compute_command(state, tasks, [limit], DT)
    assert np.all(np.abs(command.torque) <= limit.torque_max + 1e-9)
    assert not status.ok and "motor_torque_limit" in status.message
    # the acceleration returned is the one the clipped torques give
    np.testing.assert_allclose(
        forward_dynamics(state, command.torque), command.u_dot, atol=1e-8
    )
    np.testing.assert_allclose(command.u, state.u + DT * command.u_dot, atol=1e-12)


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_far_targets_give_commands_within_the_motor_limits(robot, rng, level):
    velocity = MotorVelocityLimit(robot, scale=0.5)
    torque = MotorTorqueLimit(robot, scale=0.5)
    constraints = [velocity, JointPositionLimit(robot), torque]
    controller = ClosedFormController(level=level)
    for _ in range(20):
        state = RobotState(robot, robot.random_configuration(rng))
        target = state.frame_placement("ee").translation + rng.normal(size=3)
        tasks = [
            FrameTask(robot, "ee", target, axes="position", gain=20.0),
            JointLimitPotential(robot, gain=20.0, priority=1),
        ]
        command, status = controller.compute_command(state, tasks, constraints, DT)
        rates = state.motor_rate_map @ command.u
        assert np.all(np.abs(rates) <= velocity.rate_max + 1e-7), status.message
        if level == "torque":
            assert np.all(np.abs(command.torque) <= torque.torque_max + 1e-7)


def test_no_active_limit_leaves_eq26_unchanged(robot, rng):
    """Loose limits: the command is the closed form as written, to rounding."""
    loose = [
        MotorVelocityLimit(robot, scale=1e3),
        MotorTorqueLimit(robot, scale=1e3),
        JointPositionLimit(robot, gain=1.0),
    ]
    limited = ClosedFormController(level="torque", damping=0.0)
    as_written = ClosedFormController(
        level="torque", damping=0.0, scale_task_term=False
    )
    compared = 0
    for _ in range(30):
        state = RobotState(robot, arm_home(robot), 0.05 * rng.normal(size=robot.nu))
        target = state.frame_placement("ee").translation + 0.05 * rng.normal(size=3)
        tasks = [
            FrameTask(robot, "ee", target, axes="position", gain=1.0),
            JointLimitPotential(robot, gain=1.0, priority=1),
        ]
        command, status = limited.compute_command(state, tasks, loose, DT)
        if not status.ok:  # a damper of a joint near its limit: not this case
            continue
        reference, _ = as_written.compute_command(state, tasks, [], DT)
        np.testing.assert_allclose(command.u_dot, reference.u_dot, atol=1e-10)
        np.testing.assert_allclose(command.torque, reference.torque, atol=1e-9)
        compared += 1
    assert compared > 20


def simulate(robot, controller, tasks, constraints, q, ticks):
    """:func:`conftest.torque_loop` at this file's tick, from rest."""
    return torque_loop(robot, controller, tasks, constraints, q, ticks, DT)


def test_a_joint_driven_at_its_limit_never_crosses_it_at_torque_level(robot):
    """A posture target beyond the upper limit of the elbow, in closed loop."""
    lo, hi = robot.arm_position_limits
    q = arm_home(robot)
    target = robot.arm_positions(q).copy()
    target[2] = hi[2] + 0.5  # [rad] past the limit
    tasks = [PostureTask(robot, target=target, gain=6.0)]
    constraints = [
        MotorVelocityLimit(robot),
        MotorTorqueLimit(robot),
        JointPositionLimit(robot, gain=10.0),
    ]
    controller = ClosedFormController(level="torque")
    free = ClosedFormController(level="torque", scale_task_term=False)
    closest = np.inf
    for state, command, _ in simulate(robot, controller, tasks, constraints, q, 300):
        q_m = state.arm_positions
        assert np.all(q_m <= hi + 1e-9) and np.all(q_m >= lo - 1e-9)
        assert np.all(np.abs(command.torque) <= robot.motor_torque_limit + 1e-9)
        closest = min(closest, hi[2] - q_m[2])
    assert closest < 0.05  # it did reach the limit
    # without the limits the same loop crosses it: the test exercises the damper
    crossed = any(
        state.arm_positions[2] > hi[2]
        for state, _, _ in simulate(robot, free, tasks, [], q, 300)
    )
    assert crossed


def least_rate_excess(state, torque_max, rate_max):
    """Least largest excess of M(u + dt u_dot(Γ)) over rate_max, |Γ| <= Γ_max (LP)."""
    from scipy.optimize import linprog

    dyn = reduced_dynamics(state)
    M = state.motor_rate_map
    K = DT * M @ np.linalg.solve(dyn.A_bar, dyn.M_bar)  # rates per torque
    r0 = M @ (state.u - DT * np.linalg.solve(dyn.A_bar, dyn.n_bar))
    n = K.shape[1]
    ones = np.ones((K.shape[0], 1))
    result = linprog(
        np.r_[np.zeros(n), 1.0],
        A_ub=np.block([[K, -ones], [-K, -ones]]),
        b_ub=np.r_[rate_max - r0, rate_max + r0],
        bounds=[(-t, t) for t in torque_max] + [(0.0, None)],
        method="highs",
    )
    assert result.status == 0
    return float(result.x[-1])


def test_saturated_torques_keep_the_ratings_when_they_can(robot, rng):
    """Stage 3: clipped torques never leave a rate further past its rating than
    the torque limits force (the least excess, by linear programming)."""
    velocity = MotorVelocityLimit(robot)
    torque = MotorTorqueLimit(robot, scale=0.3)
    controller = ClosedFormController(level="torque")
    for _ in range(40):
        q = robot.random_configuration(rng)
        u = rng.normal(size=robot.nu)
        state = RobotState(robot, q, u)
        ratio = np.abs(state.motor_rate_map @ u) / velocity.rate_max
        state = state.with_u(u * rng.uniform(0.9, 1.0) / ratio.max())
        target = state.frame_placement("ee").translation + rng.normal(size=3)
        tasks = [FrameTask(robot, "ee", target, axes="position", gain=30.0)]
        command, status = controller.compute_command(
            state, tasks, [velocity, torque], DT
        )
        rates = state.motor_rate_map @ command.u
        excess = max(0.0, float(np.max(np.abs(rates) - velocity.rate_max)))
        least = least_rate_excess(state, torque.torque_max, velocity.rate_max)
        assert excess <= least + 1e-6, (excess, least)
        np.testing.assert_allclose(
            forward_dynamics(state, command.torque), command.u_dot, atol=1e-8
        )


def motor_acceleration(state, u_dot, h=1e-6):
    """Central difference of the motor rates (S(q) u)[motors] along q_dot = S u."""
    robot = state.robot

    def rates(t):
        q = pin.integrate(robot.model, state.q, t * (state.S @ state.u))
        return RobotState(robot, q, state.u + t * u_dot).motor_rates

    return (rates(h) - rates(-h)) / (2 * h)


def test_torque_level_holds_the_motor_acceleration_limits(robot, rng):
    """Eq. 26 asks for more than a_max; stage 2 keeps every motor within it.

    From rest, so that u_dot = 0 keeps every row (with u != 0 the drift of the
    steered wheels' rates may leave no point within a_max).
    """
    a_max = np.full(robot.n_motors, 0.5)  # [rad/s² or m/s²]
    limit = MotorAccelerationLimit(robot, a_max)
    loose = [MotorTorqueLimit(robot, scale=1e3)]
    controller = ClosedFormController(level="torque")
    broken = 0
    for _ in range(10):
        q = robot.random_configuration(rng)
        state = RobotState(robot, q)
        target = state.frame_placement("ee").translation + rng.normal(size=3)
        tasks = [FrameTask(robot, "ee", target, axes="position", gain=20.0)]
        free, _ = controller.compute_command(state, tasks, loose, DT)
        command, _ = controller.compute_command(state, tasks, [*loose, limit], DT)
        broken += np.any(np.abs(motor_acceleration(state, free.u_dot)) > a_max + 1e-3)
        reached = np.abs(motor_acceleration(state, command.u_dot))
        assert np.all(reached <= a_max + 1e-5)
        np.testing.assert_allclose(
            forward_dynamics(state, command.torque), command.u_dot, atol=1e-8
        )
    assert broken  # eq. 26 alone breaks the limit: the case is the one we want
