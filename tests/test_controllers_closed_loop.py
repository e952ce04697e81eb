"""Closed loop per platform type: reach 0.3 m beyond the arm by moving the base.

The loop is integrated here, q <- pin.integrate(model, q, S(q) u dt) at dt = 0.01 s,
independently of the simulators.
"""

import numpy as np
import pinocchio as pin
import pytest
from conftest import ARM_BASE_HEIGHT, ARM_REACH, arm_home

from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorVelocityLimit,
)
from wbc.controllers import ClosedFormController, HierarchicalQPController
from wbc.model import RobotState
from wbc.tasks import FrameTask, PostureTask

DT = 0.01  # [s]
DURATION = 10.0  # [s]
TOLERANCE = 1e-3  # [m]


def reach_beyond(robot, q, extra=0.3):
    """A point ahead of the platform, `extra` [m] beyond the reach of the shoulder."""
    state = RobotState(robot, q)
    shoulder = state.frame_placement("arm_link1").translation + [
        0.0,
        0.0,
        ARM_BASE_HEIGHT,
    ]
    theta = state.platform_pose[2]
    ahead = np.array([np.cos(theta), np.sin(theta), 0.0])
    return shoulder + (ARM_REACH + extra) * ahead


def run(robot, controller, tasks, constraints, q, rate_scale=1.0):
    """Integrate the loop from rest.

    Returns:
        Error history [m], worst motor-rate excess, worst joint-limit excess,
        final q and the number of ticks with an active constraint.
    """
    u = np.zeros(robot.nu)
    frame_task = tasks[0]
    errors, worst_rate, worst_joint, active = [], -np.inf, -np.inf, 0
    lo, hi = robot.arm_position_limits
    rate_max = rate_scale * robot.motor_velocity_limit
    for _ in range(int(DURATION / DT)):
        state = RobotState(robot, q, u)
        errors.append(np.linalg.norm(frame_task.compute_error(state)))
        command, status = controller.compute_command(state, tasks, constraints, DT)
        assert status.ok, status.message
        active += bool(status.active_constraints)
        u = command.u
        rates = np.abs(state.motor_rate_map @ u) - rate_max
        worst_rate = max(worst_rate, float(np.max(rates)))
        q = pin.integrate(robot.model, q, state.S @ u * DT)
        arm = robot.arm_positions(q)
        worst_joint = max(worst_joint, float(np.max(arm - hi)), float(np.max(lo - arm)))
    errors.append(np.linalg.norm(frame_task.compute_error(RobotState(robot, q, u))))
    return np.array(errors), worst_rate, worst_joint, q, active


def test_hierarchy_reaches_beyond_the_arm_ahead_by_moving_the_base(robot):
    """Target 0.3 m beyond reach, ahead of the platform, for every type."""
    reach_beyond_the_arm(robot, "ahead")


def test_omnidirectional_base_reaches_beyond_the_arm_sideways():
    """Target 0.3 m beyond reach to the side: only a (3, 0) base moves there at once."""
    from conftest import make_test_robot

    reach_beyond_the_arm(make_test_robot(3, 0), "aside")


def reach_beyond_the_arm(robot, direction):
    q = arm_home(robot)
    target = reach_beyond(robot, q)
    if direction == "aside":
        shoulder = target - [ARM_REACH + 0.3, 0.0, 0.0]
        target = shoulder + (ARM_REACH + 0.3) * np.array([0.0, 1.0, 0.0])
    tasks = [
        FrameTask(robot, "ee", target, axes="position", gain=5.0),
        PostureTask(robot, target=robot.arm_positions(q), gain=1.0, priority=1),
    ]
    constraints = [
        MotorVelocityLimit(robot, scale=0.5),
        JointPositionLimit(robot),
        MotorAccelerationLimit(robot, 200.0),  # driven castors swivel fast
    ]
    controller = HierarchicalQPController()
    errors, worst_rate, worst_joint, q_end, active = run(
        robot, controller, tasks, constraints, q, rate_scale=0.5
    )
    assert errors[0] > 0.3  # out of reach at the start
    assert errors[-1] < TOLERANCE and np.all(errors[-50:] < TOLERANCE)
    assert worst_rate <= 1e-7 and worst_joint <= 1e-9
    assert active > 10  # the motor limits did bind on the way
    moved = np.linalg.norm(robot.platform_pose(q_end)[:2] - robot.platform_pose(q)[:2])
    assert moved > 0.25  # the base did the work


@pytest.mark.parametrize("level", ["velocity"])
def test_closed_form_reaches_beyond_the_arm(robot, level):
    """The paper's scheme with alpha_s: the joint-limit potential in the null space."""
    from wbc.tasks import JointLimitPotential

    q = arm_home(robot)
    target = reach_beyond(robot, q)
    tasks = [
        FrameTask(robot, "ee", target, axes="position", gain=1.5),
        JointLimitPotential(robot, gain=2.0),
    ]
    constraints = [MotorVelocityLimit(robot)]
    errors, worst_rate, _, _, _ = run(
        robot, ClosedFormController(level=level), tasks, constraints, q
    )
    assert errors[-1] < TOLERANCE
    assert worst_rate <= 1e-7


def test_obstacle_damper_keeps_the_hand_off_an_obstacle_in_the_way():
    """The straight path to the target crosses a ball: the hand goes around it."""
    from conftest import make_test_robot

    from wbc.constraints import ObstacleAvoidance
    from wbc.tasks import Obstacle, RobotBody

    robot = make_test_robot(3, 0)
    q = arm_home(robot)
    start = RobotState(robot, q).frame_placement("ee").translation
    target = start + np.array([0.0, 0.6, 0.0])
    ball = Obstacle.sphere(0.08, start + np.array([0.0, 0.3, 0.02]), name="ball")
    hand = RobotBody("ee", radius=0.04)
    damper = ObstacleAvoidance(
        robot, [hand], [ball], safety_distance=0.02, influence_distance=0.2, gain=5.0
    )
    tasks = [
        FrameTask(robot, "ee", target, axes="position", gain=2.0),
        PostureTask(robot, target=robot.arm_positions(q), priority=1),
    ]
    constraints = [MotorVelocityLimit(robot), JointPositionLimit(robot), damper]
    controller = HierarchicalQPController()
    u = np.zeros(robot.nu)
    closest, active = np.inf, 0
    for _ in range(500):
        state = RobotState(robot, q, u)
        closest = min(closest, damper.distances.compute(state)[0].distance)
        command, status = controller.compute_command(state, tasks, constraints, DT)
        assert status.ok, status.message
        active += "obstacle_avoidance" in status.active_constraints
        u = command.u
        q = pin.integrate(robot.model, q, state.S @ u * DT)
    assert active > 10
    assert closest >= 0.02 - 1e-3  # first order in dt: a small overshoot at most
    assert np.linalg.norm(tasks[0].compute_error(RobotState(robot, q))) < 1e-2
