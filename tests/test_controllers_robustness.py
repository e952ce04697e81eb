"""Controllers never raise in the loop: infeasible constraints and bad inputs."""

import numpy as np
import pytest

from wbc.constraints import (
    Constraint,
    Inequality,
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
from wbc.exceptions import ControllerDefinitionError
from wbc.model import RobotState
from wbc.tasks import FrameTask, PostureTask

DT = 0.01  # [s]
QP_CONTROLLERS = [WeightedQPController, HierarchicalQPController]
ALL_CONTROLLERS = [*QP_CONTROLLERS, ClosedFormController]


def past_its_limit(robot, excess=0.5):
    """Arm joint 2 beyond its upper limit: the damper asks for u_2 <= -excess/dt."""
    q = robot.neutral()
    _, hi = robot.arm_position_limits
    joint = robot.model.joints[robot.arm_joint_ids[1]]
    q[joint.idx_q] = hi[1] + excess
    return RobotState(robot, q)


def check_within_motor_limits(robot, state, command, velocity=1.0, torque=1.0):
    assert command.is_finite()
    rates = state.motor_rate_map @ command.u
    assert np.all(np.abs(rates) <= velocity * robot.motor_velocity_limit + 1e-7)
    if command.torque is not None:
        assert np.all(
            np.abs(command.torque) <= torque * robot.motor_torque_limit + 1e-7
        )


@pytest.mark.parametrize("level", ["velocity", "torque"])
@pytest.mark.parametrize("controller_class", QP_CONTROLLERS)
def test_joint_past_its_limit_relaxes_the_damper(robot, controller_class, level):
    state = past_its_limit(robot)
    constraints = [MotorVelocityLimit(robot), JointPositionLimit(robot, gain=1e3)]
    if level == "torque":
        constraints.append(MotorTorqueLimit(robot))
    task = FrameTask(
        robot, "ee", state.frame_placement("ee").translation, axes="position"
    )
    controller = controller_class(level=level)
    command, status = controller.compute_command(state, [task], constraints, DT)
    assert not status.ok
    assert status.relaxed == ("joint_position_limit",)
    assert "joint_position_limit" in status.message
    check_within_motor_limits(robot, state, command)
    # the relaxed damper still pulls the joint back as fast as the motors allow
    assert command.u[robot.idx_u_arm[1]] < 0.0


class Contradiction(Constraint):
    """u_0 >= 1 and u_0 <= -1: never feasible."""

    def __init__(self, priority=2):
        super().__init__("contradiction", priority)

    def compute_inequalities(self, state, dt):
        G = np.zeros((2, state.robot.nu))
        G[0, 0], G[1, 0] = -1.0, 1.0
        return Inequality(G, np.array([-1.0, -1.0]))


@pytest.mark.parametrize("controller_class", QP_CONTROLLERS)
def test_contradictory_constraint_is_relaxed_by_name(robot, rng, controller_class):
    state = RobotState(robot, robot.random_configuration(rng))
    constraints = [
        MotorVelocityLimit(robot),
        JointPositionLimit(robot),
        Contradiction(),
    ]
    command, status = controller_class().compute_command(
        state, [PostureTask(robot)], constraints, DT
    )
    assert not status.ok and status.relaxed == ("contradiction",)
    assert "contradiction" in status.message
    check_within_motor_limits(robot, state, command)


@pytest.mark.parametrize("controller_class", QP_CONTROLLERS)
def test_unrelaxable_conflict_brakes_within_limits(robot, rng, controller_class):
    """Moving fast and an acceleration limit too low to stop: the acceleration limit
    (lower priority) is relaxed, the velocity limit holds."""
    u = rng.normal(size=robot.nu)
    state = RobotState(robot, robot.random_configuration(rng), u)
    rates = np.abs(state.motor_rates) / robot.motor_velocity_limit
    state = state.with_u(u * 2.0 / np.max(rates))  # twice over the limit
    constraints = [MotorVelocityLimit(robot), MotorAccelerationLimit(robot, 1.0)]
    command, status = controller_class().compute_command(
        state, [PostureTask(robot)], constraints, DT
    )
    assert not status.ok and status.relaxed == ("motor_acceleration_limit",)
    check_within_motor_limits(robot, state, command)


@pytest.mark.parametrize("level", ["velocity", "torque"])
@pytest.mark.parametrize("controller_class", ALL_CONTROLLERS)
def test_non_finite_state_gives_a_safe_command(robot, controller_class, level):
    controller = controller_class(level=level)
    task = FrameTask(robot, "ee", np.zeros(3), axes="position")
    constraints = [MotorVelocityLimit(robot), MotorTorqueLimit(robot)]
    q = robot.neutral()
    q[0] = np.nan
    command, status = controller.compute_command(
        RobotState(robot, q), [task], constraints, DT
    )
    assert not status.ok and "non-finite" in status.message
    assert command.is_finite() and not np.any(command.u)
    u = np.full(robot.nu, np.nan)
    state = RobotState(robot, robot.neutral(), u)
    command, status = controller.compute_command(state, [task], constraints, DT)
    assert not status.ok and command.is_finite()
    check_within_motor_limits(robot, RobotState(robot, robot.neutral()), command)


@pytest.mark.parametrize("controller_class", ALL_CONTROLLERS)
def test_bad_dt_or_task_gives_a_safe_command(robot, controller_class):
    state = RobotState(robot, robot.neutral(), 0.1 * np.ones(robot.nu))
    controller = controller_class()
    command, status = controller.compute_command(
        state, [PostureTask(robot)], [], np.nan
    )
    assert not status.ok and "dt" in status.message and command.is_finite()
    no_target = FrameTask(robot, "ee")
    command, status = controller.compute_command(state, [no_target], [], DT)
    assert not status.ok and "no target" in status.message
    assert command.is_finite() and not np.any(
        command.u
    )  # braked (no acceleration limit)


def test_braking_respects_acceleration_limits(robot, rng):
    """The safe command slows down no faster than the acceleration limit allows."""
    state = RobotState(
        robot, robot.random_configuration(rng), 0.2 * rng.normal(size=robot.nu)
    )
    limit = MotorAccelerationLimit(robot, 5.0)
    command, status = HierarchicalQPController().compute_command(
        state, [FrameTask(robot, "ee")], [MotorVelocityLimit(robot), limit], DT
    )
    assert not status.ok
    change = state.motor_rate_map @ (command.u - state.u) / DT
    assert np.all(np.abs(change) <= 5.0 + 1e-9)
    assert np.linalg.norm(command.u) < np.linalg.norm(state.u)


def test_torque_safe_command_compensates_gravity_within_limits(robot):
    state = RobotState(robot, robot.neutral())
    command, status = HierarchicalQPController(level="torque").compute_command(
        state, [FrameTask(robot, "ee")], [MotorTorqueLimit(robot)], DT
    )
    assert not status.ok and command.torque is not None
    check_within_motor_limits(robot, state, command)
    from wbc.model.dynamics import forward_dynamics

    if np.all(np.abs(command.torque) < robot.motor_torque_limit):  # not clipped
        np.testing.assert_allclose(
            forward_dynamics(state, command.torque), 0.0, atol=1e-8
        )


def test_controller_parameter_errors():
    with pytest.raises(ControllerDefinitionError, match="not available"):
        WeightedQPController(solver="no_such_solver")
    with pytest.raises(ControllerDefinitionError, match="level"):
        HierarchicalQPController(level="jerk")
    with pytest.raises(ControllerDefinitionError, match="damping"):
        ClosedFormController(damping=-1.0)
    with pytest.raises(ControllerDefinitionError, match="metric"):
        ClosedFormController(metric="euclid")
