"""Singularities in closed loop (issue 7, item 3): a stretched elbow, an aligned
wrist and a steering singularity keep every command within the motor limits,
and the QPs never change a motor rate faster than MotorAccelerationLimit allows."""

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import ARM_REACH, arm_home, make_test_robot

import wbc.robots
from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.controllers import (
    ClosedFormController,
    HierarchicalQPController,
    WeightedQPController,
)
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics
from wbc.robots.presets import home_configuration
from wbc.tasks import FrameTask, PlatformTask, PostureTask, SteeringTask

DT = 0.01  # [s]
A_MAX = 30.0  # [rad/s^2, m/s^2] every motor
CONTROLLERS = [ClosedFormController, WeightedQPController, HierarchicalQPController]
RUNS = [(c, lv) for c in CONTROLLERS for lv in ("velocity", "torque")]
IDS = [f"{c.__name__}-{lv}" for c, lv in RUNS]


def run(robot, q, level, controller, update, ticks):
    """Closed loop; ``update(k, state) -> tasks``. Returns the motor rates per tick."""
    constraints = [
        MotorVelocityLimit(robot),
        JointPositionLimit(robot),
        MotorAccelerationLimit(robot, A_MAX),
        MotorTorqueLimit(robot),
    ]
    u = np.zeros(robot.nu)
    rates = [np.zeros(robot.n_motors)]
    for k in range(ticks):
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(
            state, update(k, state), constraints, DT
        )
        assert command.is_finite(), status.message
        r = state.motor_rate_map @ command.u
        assert np.all(np.abs(r) <= robot.motor_velocity_limit + 1e-7), k
        if command.torque is not None:
            assert np.all(np.abs(command.torque) <= robot.motor_torque_limit + 1e-7)
        rates.append(r)
        if level == "velocity":
            u = command.u
        else:
            u = u + DT * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, state.S @ u * DT)
    return np.array(rates), q


def assert_no_spike(controller, rates):
    """|r_k - r_{k-1}| / dt <= a_max (5 % for the first-order drift term)."""
    if isinstance(controller, ClosedFormController):
        return  # the closed form cannot hold acceleration limits (it reports them)
    spikes = np.abs(np.diff(rates, axis=0)) / DT
    assert np.max(spikes) <= 1.05 * A_MAX + 1e-6, np.max(spikes)


def hold_the_base(robot):
    return PlatformTask(robot, velocity=np.zeros(3), gain=1.0, weight=10.0)


@pytest.mark.parametrize(("controller_class", "level"), RUNS, ids=IDS)
def test_arm_through_a_stretched_elbow(controller_class, level):
    robot = make_test_robot(3, 0)
    q = arm_home(robot)
    state = RobotState(robot, q)
    shoulder = state.frame_placement("arm_link2").translation
    hand = state.frame_placement("ee").translation
    direction = (hand - shoulder) / np.linalg.norm(hand - shoulder)
    task = FrameTask(robot, "ee", hand, axes="position", gain=4.0, priority=1)
    base = hold_the_base(robot)
    ticks = 400

    def update(k, state):  # out to 0.1 m past the reach and back, twice
        reach = ARM_REACH - 0.15 + 0.25 * math.sin(math.pi * k / 100.0) ** 2
        task.set_target(shoulder + reach * direction)
        return [base, task]

    rates, q = run(robot, q, level, controller_class(level=level), update, ticks)
    assert_no_spike(controller_class(), rates)
    elbow = robot.arm_positions(q)[2]
    assert abs(elbow) < 1.5  # it did stretch and come back, no wrap-around


@pytest.fixture(scope="module")
def ur5_base():
    return wbc.robots.load("twin_steer_ur5")


def joint_index(robot, name):
    return robot.model.joints[robot.model.getJointId(name)].idx_q


@pytest.mark.parametrize(("controller_class", "level"), RUNS, ids=IDS)
def test_ur5_wrist_aligned(ur5_base, controller_class, level):
    """The pose reached with wrist_2 = 0 (wrist 1 and 3 axes aligned) as target."""
    robot = ur5_base
    q = home_configuration(robot, "twin_steer_ur5")
    singular = q.copy()
    singular[joint_index(robot, "wrist_2_joint")] = 0.0
    target = RobotState(robot, singular).frame_placement("tool0")
    q[joint_index(robot, "wrist_2_joint")] = 0.4
    task = FrameTask(robot, "tool0", target, gain=3.0, priority=1)
    posture = PostureTask(robot, target=robot.arm_positions(q), gain=0.5, priority=2)
    base = hold_the_base(robot)
    rates, q = run(
        robot,
        q,
        level,
        controller_class(level=level),
        lambda k, s: [base, task, posture],
        300,
    )
    assert_no_spike(controller_class(), rates)


@pytest.mark.parametrize(("controller_class", "level"), RUNS, ids=IDS)
def test_platform_through_its_steering_singularity(ur5_base, controller_class, level):
    """(1,2): both axles swept through the line joining the steered wheels."""
    robot = ur5_base
    q = home_configuration(robot, "twin_steer_ur5")
    steering = SteeringTask(robot, gain=5.0)
    drive = PlatformTask(robot, velocity=[0.2, 0.0, 0.0], priority=1)
    posture = PostureTask(robot, target=robot.arm_positions(q), priority=1)
    singular = np.array([-math.pi / 2, math.pi / 2])  # both axles on the x axis
    seen = []

    def update(k, state):
        offset = 0.4 - 0.8 * min(k / 150.0, 1.0)  # [rad] from +0.4 through 0
        steering.set_target(singular + np.array([offset, -offset]))
        seen.append(np.max(np.abs(state.steering_angles[:2] - singular)))
        return [steering, drive, posture]

    rates, q = run(robot, q, level, controller_class(level=level), update, 250)
    assert_no_spike(controller_class(), rates)
    assert min(seen) < 0.05  # [rad]: it went through (close to) the singularity
