"""HierarchicalQPController: rows written in place by the tasks (issue 6).

The hierarchy lets the tasks and constraints that can write their rows in
place (``Task._velocity_row_writer``, ``Task._torque_row_writer``,
``Constraint._bounds_writer``). Checked against the tasks' methods
(``fast_path = False``) on the same states of closed loops, and against the
math the rows stand for (a task a subclass changes is met as changed).
"""

import pickle

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.constraints import JointPositionLimit, MotorTorqueLimit, MotorVelocityLimit
from wbc.controllers import HierarchicalQPController
from wbc.model import RobotState
from wbc.robots.presets import PRESETS, home_configuration
from wbc.tasks import FrameTask, PostureTask
from wbc.tasks.task import Task

DT = 1e-3  # [s]
PRESET_NAMES = ("tiago", "trike_panda", "pr2", "car_panda")


def problem(robot, level, gain=10.0):
    """End effector on a circle (0), base orientation (1), posture (2), limits."""
    q0 = home_configuration(robot)
    state = RobotState(robot, q0)
    ee = PRESETS[robot.name].end_effector
    center = state.frame_placement(ee).translation.copy()
    frame = FrameTask(robot, ee, center, axes="position", gain=gain, priority=0)
    base = FrameTask(
        robot,
        robot.platform_frame,
        state.frame_placement(robot.platform_frame),
        axes="orientation",
        gain=1.0,
        weight=0.1,
        priority=1,
    )
    posture = PostureTask(
        robot, robot.arm_positions(q0), gain=1.0, weight=1e-2, priority=2
    )
    constraints = [MotorVelocityLimit(robot)]
    if level == "velocity":
        constraints.append(JointPositionLimit(robot))
    else:
        constraints.append(MotorTorqueLimit(robot))
    return q0, center, frame, [frame, base, posture], constraints


def target(center, t):
    """A 10 cm circle at 1 rad/s: position [m] and velocity [m/s]."""
    c, s = np.cos(t), np.sin(t)
    return center + 0.1 * np.array([c - 1.0, s, 0.0]), 0.1 * np.array([-s, c, 0.0])


def output(command):
    """The command's variables: u (velocity level) or the torques."""
    return np.asarray(command.u if command.level == "velocity" else command.torque)


@pytest.mark.parametrize("level", ["velocity", "torque"])
@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_writers_give_the_commands_of_the_tasks_methods(preset, level):
    """Closed loop: writers on vs off on the same states, to 1e-9 relative."""
    robot = wbc.robots.load(preset)
    q, center, frame, tasks, constraints = problem(robot, level)
    fast = HierarchicalQPController(level=level)
    plain = HierarchicalQPController(level=level)
    plain.fast_path = False
    u = np.zeros(robot.nu)
    worst = 0.0
    for k in range(120):
        p, v = target(center, 5.0 * k * DT)
        frame.set_target(p, velocity=v)
        command, status = fast.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
        expected, expected_status = plain.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
        assert status.ok == expected_status.ok, (status.message, expected_status)
        assert status.active_constraints == expected_status.active_constraints
        x, y = output(command), output(expected)
        worst = max(worst, np.abs(x - y).max() / (1.0 + np.abs(y).max()))
        u = np.asarray(command.u)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * DT)
    assert worst <= 1e-9
    writers = fast._writers
    assert writers is not None and writers.used  # the path was taken
    entries = writers.task_plan
    # world-position frame rows: J and b written; the posture: b only
    assert entries[0] is not None and entries[0][2]
    if entries[2] is not None:
        assert not entries[2][2]
    assert plain._writers is None


class ShiftedFrameTask(FrameTask):
    """A FrameTask asking 5 cm/s more along each axis (a subclass: no writer)."""

    def compute_desired_velocity(self, state):
        return super().compute_desired_velocity(state) + 0.05


def test_a_subclass_keeps_its_method():
    robot = wbc.robots.load("tiago")
    q, center, frame, tasks, constraints = problem(robot, "velocity", gain=1.0)
    ee = PRESETS[robot.name].end_effector
    shifted = ShiftedFrameTask(robot, ee, center, axes="position", gain=1.0, priority=0)
    tasks = [shifted] + tasks[1:]
    controller = HierarchicalQPController()
    u = np.zeros(robot.nu)
    for _ in range(3):  # the writers made on the first tick, used after
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, [], DT)
    assert controller._writers is not None and controller._writers.task_plan[0] is None
    # the first level, unconstrained and of full row rank, is met exactly:
    # J u = the shifted desired velocity, not FrameTask's
    J = shifted.compute_jacobian(state)
    b = FrameTask.compute_desired_velocity(shifted, state)
    np.testing.assert_allclose(J @ np.asarray(command.u), b + 0.05, atol=1e-9)


class HalfWriterTask(Task):
    """Joint 0's velocity to 0.1: a writer that writes part of J (not used)."""

    def __init__(self, robot, bad_b=False):
        super().__init__(1, gain=1.0, priority=0)
        self.nu = robot.nu
        self.bad_b = bad_b

    def compute_error(self, state):
        return np.zeros(1)

    def compute_jacobian(self, state):
        J = np.zeros((1, self.nu))
        J[0, 0] = 1.0
        return J

    def compute_reference_velocity(self, state):
        return np.array([0.1])

    def _velocity_row_writer(self):
        def write(state, J_out, b_out):
            if self.bad_b:  # J whole, b wrong
                J_out[...] = self.compute_jacobian(state)
                b_out[...] = 0.3
            else:  # part of J only
                J_out[0, 0] = 1.0
                b_out[...] = 0.1

        return write


@pytest.mark.parametrize("bad_b", [False, True])
def test_a_writer_the_protocol_does_not_know_is_not_used(bad_b):
    robot = wbc.robots.load("tiago")
    task = HalfWriterTask(robot, bad_b=bad_b)
    posture = PostureTask(robot, np.zeros(robot.n_arm), gain=1.0, priority=1)
    controller = HierarchicalQPController()
    q, u = home_configuration(robot), np.zeros(robot.nu)
    for _ in range(3):
        command, _ = controller.compute_command(
            RobotState(robot, q, u), [task, posture], [], DT
        )
    assert controller._writers is not None
    assert controller._writers.task_plan[0] is None
    assert abs(np.asarray(command.u)[0] - 0.1) <= 1e-9  # the task's methods


def test_an_old_status_reads_its_own_rows():
    """A status read after later ticks gives its tick's residuals (fresh arrays)."""
    robot = wbc.robots.load("tiago")
    q, center, frame, tasks, constraints = problem(robot, "velocity")
    fast = HierarchicalQPController()
    plain = HierarchicalQPController()
    plain.fast_path = False
    u = np.zeros(robot.nu)
    kept = []
    for k in range(6):
        p, v = target(center, 0.3 * k)  # large steps: other rows each tick
        frame.set_target(p, velocity=v)
        command, status = fast.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
        _, expected = plain.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
        kept.append((status, dict(expected.task_residuals)))
        u = np.asarray(command.u)
    for status, expected in kept[2:]:  # ticks with the writers
        residuals = status.task_residuals
        assert residuals.keys() == expected.keys()
        for name, value in expected.items():
            assert abs(residuals[name] - value) <= 1e-9 * (1.0 + value)


def test_the_controller_pickles_without_its_writers():
    robot = wbc.robots.load("tiago")
    q, center, frame, tasks, constraints = problem(robot, "velocity")
    controller = HierarchicalQPController()
    u = np.zeros(robot.nu)
    for _ in range(3):
        command, _ = controller.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
    copy = pickle.loads(pickle.dumps(controller))
    assert copy._writers is None
    state = RobotState(robot, q, u)
    again, _ = copy.compute_command(state, tasks, constraints, DT)
    np.testing.assert_allclose(np.asarray(again.u), np.asarray(command.u), atol=1e-12)
