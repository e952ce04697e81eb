"""The key controller properties on every robot preset (wbc.robots.names())."""

import numpy as np
import pinocchio as pin
import pytest
from test_controllers import check_closed_form_equals_hierarchy
from test_controllers_torque import check_eq26_equals_hierarchy

import wbc.robots
from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.controllers import HierarchicalQPController, WeightedQPController
from wbc.model import RobotState
from wbc.robots.presets import home_configuration
from wbc.tasks import FrameTask, JointLimitPotential, PostureTask

DT = 0.01  # [s]
PRESETS = wbc.robots.names()


def within_limits(robot, q, margin=0.05):
    """q with every (bounded) arm joint moved at least ``margin`` inside its limits.

    (tiago_pro's preset home puts arm_*_4_joint at 1.2 rad, past its 1.134 rad limit.)
    """
    q = q.copy()
    lo, hi = robot.arm_position_limits
    for k, j in enumerate(robot.arm_joint_ids):
        joint = robot.model.joints[j]
        if joint.nq == 1 and np.isfinite(lo[k]) and np.isfinite(hi[k]):
            q[joint.idx_q] = np.clip(q[joint.idx_q], lo[k] + margin, hi[k] - margin)
    return q


@pytest.fixture(params=PRESETS)
def preset(request):
    name = request.param
    return wbc.robots.load(name), wbc.robots.PRESETS[name].end_effector


def test_closed_form_equals_the_hierarchy_on_presets(preset, rng):
    robot, frame = preset
    check_closed_form_equals_hierarchy(robot, rng, count=30, frame=frame, axes="pose")


def test_eq26_equals_the_hierarchy_on_presets(preset, rng):
    robot, frame = preset
    check_eq26_equals_hierarchy(robot, rng, count=15, frame=frame, axes="pose")


@pytest.mark.parametrize("level", ["velocity", "torque"])
@pytest.mark.parametrize(
    "controller_class", [WeightedQPController, HierarchicalQPController]
)
def test_limits_hold_on_presets(preset, rng, level, controller_class):
    robot, frame = preset
    controller = controller_class(level=level)
    velocity = MotorVelocityLimit(robot, scale=0.5)
    torque = MotorTorqueLimit(robot, scale=0.5)
    constraints = [velocity, JointPositionLimit(robot), torque]
    for _ in range(8):
        state = RobotState(robot, robot.random_configuration(rng))
        target = state.frame_placement(frame).translation + rng.normal(size=3)
        tasks = [
            FrameTask(robot, frame, target, axes="position", gain=20.0),
            JointLimitPotential(robot, gain=20.0, priority=1),
        ]
        command, status = controller.compute_command(state, tasks, constraints, DT)
        assert status.ok, status.message
        rates = state.motor_rate_map @ command.u
        assert np.all(np.abs(rates) <= velocity.rate_max + 1e-7)
        if level == "torque":
            assert np.all(np.abs(command.torque) <= torque.torque_max + 1e-7)


def test_closed_loop_reach_on_presets(preset):
    """A target 0.5 m ahead of the hand: under 1 mm within 10 s, every limit held."""
    robot, frame = preset
    q = within_limits(robot, home_configuration(robot))
    state = RobotState(robot, q)
    theta = state.platform_pose[2]
    target = state.frame_placement(frame).translation + 0.5 * np.array(
        [np.cos(theta), np.sin(theta), 0.0]
    )
    task = FrameTask(robot, frame, target, axes="position", gain=3.0)
    tasks = [task, PostureTask(robot, target=robot.arm_positions(q), priority=1)]
    velocity = MotorVelocityLimit(robot, scale=0.5)
    constraints = [
        velocity,
        JointPositionLimit(robot),
        MotorAccelerationLimit(robot, 200.0),
    ]
    controller = HierarchicalQPController()
    u = np.zeros(robot.nu)
    for _ in range(1000):
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, constraints, DT)
        assert status.ok, status.message
        u = command.u
        assert np.all(np.abs(state.motor_rate_map @ u) <= velocity.rate_max + 1e-7)
        q = pin.integrate(robot.model, q, state.S @ u * DT)
    assert np.linalg.norm(task.compute_error(RobotState(robot, q))) < 1e-3
