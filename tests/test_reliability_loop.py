"""In the loop, never raise (issue 7, item 2): each fault gives a finite command
within the motor limits, a status naming the cause, and the next good tick
recovers. At every controller and level."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import arm_home

from wbc.constraints import (
    Constraint,
    Inequality,
    JointPositionLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.controllers import (
    ClosedFormController,
    HierarchicalQPController,
    WeightedQPController,
)
from wbc.controllers.qp_backend import QPBackend
from wbc.exceptions import QPBackendError
from wbc.model import RobotState
from wbc.tasks import FrameTask, PostureTask

DT = 0.01  # [s]
CONTROLLERS = [ClosedFormController, WeightedQPController, HierarchicalQPController]
QP_CONTROLLERS = CONTROLLERS[1:]
LEVELS = ["velocity", "torque"]


def limits(robot):
    return [
        MotorVelocityLimit(robot),
        JointPositionLimit(robot),
        MotorTorqueLimit(robot),
    ]


def assert_safe(robot, state, command):
    """Finite, every motor within its rated speed and torque (1e-7)."""
    assert command.is_finite()
    q = state.q if np.all(np.isfinite(state.q)) else robot.neutral()
    rates = robot.motor_rate_map(q) @ command.u
    assert np.all(np.abs(rates) <= robot.motor_velocity_limit + 1e-7)
    if command.torque is not None:
        assert np.all(np.abs(command.torque) <= robot.motor_torque_limit + 1e-7)


def reach(robot, state, offset=(0.1, 0.0, 0.05)):
    target = state.frame_placement("ee").translation + np.array(offset)
    return FrameTask(robot, "ee", target, axes="position", gain=2.0)


def good_tick(controller, robot, tasks, constraints):
    state = RobotState(robot, arm_home(robot))
    command, status = controller.compute_command(state, tasks, constraints, DT)
    assert status.ok, status.message
    assert_safe(robot, state, command)


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("controller_class", CONTROLLERS)
@pytest.mark.parametrize("bad", ["nan_q", "inf_q", "nan_u", "inf_u"])
def test_non_finite_state_then_recovery(robot, controller_class, level, bad):
    controller = controller_class(level=level)
    good = RobotState(robot, arm_home(robot))
    tasks = [reach(robot, good), PostureTask(robot, priority=1)]
    q, u = arm_home(robot), np.zeros(robot.nu)
    value = np.nan if bad.startswith("nan") else np.inf
    (q if bad.endswith("q") else u)[0] = value
    state = RobotState(robot, q, u)
    command, status = controller.compute_command(state, tasks, limits(robot), DT)
    assert not status.ok and "non-finite" in status.message
    assert_safe(robot, state, command)
    good_tick(controller, robot, tasks, limits(robot))


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("controller_class", CONTROLLERS)
@pytest.mark.parametrize("which", ["frame", "posture"])
def test_a_target_that_becomes_nan_is_named(robot, controller_class, level, which):
    controller = controller_class(level=level)
    state = RobotState(robot, arm_home(robot), 0.05 * np.ones(robot.nu))
    frame, posture = reach(robot, state), PostureTask(robot, priority=1)
    tasks = [frame, posture]
    saved = (pin.SE3(frame.target), posture.target.copy())
    if which == "frame":  # e.g. a sensor-fed target written in place
        frame.target = pin.SE3(np.eye(3), np.array([np.nan, 0.0, 1.0]))
    else:
        posture.target[1] = np.inf
    command, status = controller.compute_command(state, tasks, limits(robot), DT)
    assert not status.ok
    assert (frame if which == "frame" else posture).name in status.message
    assert_safe(robot, state, command)
    frame.target, posture.target = saved
    good_tick(controller, robot, tasks, limits(robot))


def saturating_problem(robot):
    """A far target and tight limits: the QP backend is needed to solve it."""
    state = RobotState(robot, arm_home(robot))
    far = reach(robot, state, (1.0, 1.0, 0.5))
    far.gain = 30.0  # [1/s]: at torque level kp = 900 [1/s^2] needs the limits
    tasks = [far, PostureTask(robot, priority=1)]
    constraints = [
        MotorVelocityLimit(robot, scale=0.05),
        JointPositionLimit(robot),
        MotorTorqueLimit(robot, scale=0.8),
    ]
    return state, tasks, constraints


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("controller_class", QP_CONTROLLERS)
@pytest.mark.parametrize("failure", ["raises", "garbage", "nan"])
def test_a_failing_qp_backend_brakes_and_says_so(
    robot, controller_class, level, failure, monkeypatch
):
    controller = controller_class(level=level)
    state, tasks, constraints = saturating_problem(robot)
    calls = []

    def broken(self, P, q, *args, **kwargs):
        calls.append(1)
        if failure == "raises":
            raise QPBackendError("backend down")
        return np.full(q.shape[0], 1e3 if failure == "garbage" else np.nan)

    for name in ("solve", "solve_bounds"):  # every entry point of the backend
        if hasattr(QPBackend, name):
            monkeypatch.setattr(QPBackend, name, broken)
    command, status = controller.compute_command(state, tasks, constraints, DT)
    assert calls, "the problem did not reach the backend"
    assert_safe(robot, state, command)
    if not status.ok:  # braked, and says why
        assert "QPBackendError" in status.message
    else:  # or a fallback solved the level: then every hard row holds
        for c in constraints:
            rows = c.compute_inequalities(state, DT)
            if rows is not None and rows.variable == "u":
                assert np.all(rows.G @ command.u <= rows.h + 1e-7)
    monkeypatch.undo()
    command, status = controller.compute_command(state, tasks, constraints, DT)
    assert status.ok, status.message
    assert_safe(robot, state, command)


class Contradiction(Constraint):
    """u_0 >= 1 and u_0 <= -1, not relaxable: never feasible."""

    def __init__(self):
        super().__init__("contradiction", priority=0, relaxable=False)

    def compute_inequalities(self, state, dt):
        G = np.zeros((2, state.robot.nu))
        G[0, 0], G[1, 0] = -1.0, 1.0
        return Inequality(G, np.array([-1.0, -1.0]))


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("controller_class", CONTROLLERS)
def test_contradictory_hard_constraints_are_named(robot, controller_class, level):
    controller = controller_class(level=level)
    state = RobotState(robot, arm_home(robot))
    tasks = [reach(robot, state), PostureTask(robot, priority=1)]
    constraints = [*limits(robot), Contradiction()]
    command, status = controller.compute_command(state, tasks, constraints, DT)
    assert not status.ok and "contradiction" in status.message
    assert_safe(robot, state, command)
    good_tick(controller, robot, tasks, limits(robot))


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("controller_class", CONTROLLERS)
def test_a_joint_beyond_its_limit_is_named_then_recovers(
    robot, controller_class, level
):
    controller = controller_class(level=level)
    q = arm_home(robot)
    _, hi = robot.arm_position_limits
    index = robot.model.joints[robot.arm_joint_ids[1]].idx_q
    q[index] = hi[1] + 0.3
    state = RobotState(robot, q)
    tasks = [reach(robot, state), PostureTask(robot, priority=1)]
    constraints = limits(robot)
    command, status = controller.compute_command(state, tasks, constraints, DT)
    assert not status.ok and "joint_position_limit" in status.message
    assert_safe(robot, state, command)
    assert command.u[robot.idx_u_arm[1]] < 0.0  # pulled back
    good_tick(controller, robot, tasks, constraints)


def bad_dt_values():
    return [0.0, -0.01, np.nan, np.inf, None, "0.01x"]


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("controller_class", CONTROLLERS)
def test_bad_time_steps_brake_and_name_dt(robot, controller_class, level):
    controller = controller_class(level=level)
    state = RobotState(robot, arm_home(robot), 0.05 * np.ones(robot.nu))
    tasks = [reach(robot, state)]
    for dt in bad_dt_values():
        command, status = controller.compute_command(state, tasks, limits(robot), dt)
        assert not status.ok and "dt" in status.message, dt
        assert_safe(robot, state, command)
    good_tick(controller, robot, tasks, limits(robot))
