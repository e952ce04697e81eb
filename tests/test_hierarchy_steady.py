"""The hierarchy's steady velocity tick against its reference path.

The steady tick (``HierarchicalQPController._steady_tick``) skips the
Formulation and the base class's tick; it must give what the reference path
gives (the same controller code, ``_compute`` and ``_compute_formulation``)
bit for bit: commands, ok, message, active constraints, alpha_s and the task
residuals, also when a status is read ticks later (its rows are its own), and
whatever tasks, constraints or level come back after a change.
"""

import numpy as np
import pinocchio as pin
import pytest
from test_hierarchy_reference import tiago_problem

import wbc.robots
from wbc.constraints import MotorAccelerationLimit, ObstacleAvoidance
from wbc.controllers import HierarchicalQPController
from wbc.model import RobotState
from wbc.tasks.obstacle import Obstacle, RobotBody


@pytest.fixture(scope="module")
def tiago():
    return wbc.robots.load("tiago")


def reference_controller(level="velocity"):
    """A controller that never takes the steady tick (the base class's path)."""
    controller = HierarchicalQPController(level=level)
    controller._plain = False
    return controller


def counted(controller):
    """Count the ticks the steady tick finished (and those it handed over)."""
    counts = {"steady": 0, "handed over": 0}
    method = controller._steady_tick

    def steady_tick(*args):
        result = method(*args)
        counts["steady" if type(result) is tuple else "handed over"] += 1
        return result

    controller._steady_tick = steady_tick
    return counts


def status_fields(status):
    return (
        status.ok,
        status.message,
        status.active_constraints,
        status.alpha_s,
        dict(status.task_residuals),
    )


def target(center, k, dt, radius):
    w = 2.0 * np.pi * k * dt
    return center + radius * np.array([0.0, np.cos(w) - 1.0, np.sin(w)])


@pytest.mark.parametrize("more_rows", [False, True])
@pytest.mark.parametrize("n_levels", [2, 3])
def test_steady_ticks_give_the_reference_path_bit_for_bit(tiago, n_levels, more_rows):
    """The benchmark's limits; ``more_rows``: also rows on u_dot (scaled and
    shifted when stacked) and an obstacle's (a new C every tick)."""
    robot = tiago
    q0, center, frame, tasks, constraints = tiago_problem(robot, n_levels, "velocity")
    if more_rows:
        ee = wbc.robots.PRESETS[robot.name].end_effector
        obstacle = Obstacle.sphere(0.05, center + np.array([0.0, -0.25, 0.3]))
        constraints = constraints + [
            ObstacleAvoidance(robot, [RobotBody(ee, 0.05)], [obstacle]),
            MotorAccelerationLimit(robot, 3.0 * robot.motor_velocity_limit),
        ]
    steady, reference = HierarchicalQPController(), reference_controller()
    counts = counted(steady)
    q, u = q0.copy(), np.zeros(robot.nu)
    dt = 1e-2
    kept, active = [], 0
    for k in range(300):
        # a target far and fast enough for the limits to bind
        frame.set_target(target(center, k, 5 * dt, 0.6))
        state = RobotState(robot, q, u)
        command, status = steady.compute_command(state, tasks, constraints, dt)
        expected, expected_status = reference.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        np.testing.assert_array_equal(command.u, expected.u)
        kept.append((status, status_fields(expected_status)))  # read later
        active += bool(expected_status.active_constraints)
        u = np.asarray(command.u)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    for status, fields in kept:  # read after later ticks: still its own tick's
        assert status_fields(status) == fields
    assert counts["steady"] > 250  # the steady tick took the ticks
    assert active > 50  # with rows active


def test_tasks_that_change_and_come_back_give_the_reference_path(tiago):
    """Two problems of the same structure in turn, then a level change."""
    robot = tiago
    first = tiago_problem(robot, 3, "velocity")
    second = tiago_problem(robot, 3, "velocity")
    second[2].set_target(second[1] + np.array([0.0, -0.3, 0.2]))
    steady, reference = HierarchicalQPController(), reference_controller()
    counts = counted(steady)
    q, u = first[0].copy(), np.zeros(robot.nu)
    dt = 1e-2
    for k in range(120):
        _, center, frame, tasks, constraints = first if (k // 7) % 2 else second
        if frame is first[2]:
            frame.set_target(target(center, k, 5 * dt, 0.4))
        state = RobotState(robot, q, u)
        command, status = steady.compute_command(state, tasks, constraints, dt)
        expected, expected_status = reference.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        np.testing.assert_array_equal(command.u, expected.u)
        assert status_fields(status) == status_fields(expected_status)
        u = np.asarray(command.u)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    assert counts["steady"] > 60
    # the same tasks at torque level (the constraints of that level)
    _, _, _, tasks, _ = first
    constraints = tiago_problem(robot, 3, "torque")[4]
    steady.level = reference.level = "torque"
    for _ in range(5):
        state = RobotState(robot, q, u)
        command, _ = steady.compute_command(state, tasks, constraints, dt)
        expected, _ = reference.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        assert command.torque is not None
        np.testing.assert_array_equal(command.torque, expected.torque)
        np.testing.assert_array_equal(command.u, expected.u)


def test_the_writers_write_into_the_plan_and_statuses_keep_their_rows(tiago):
    """The writers of the tool and base tasks write into the plan's level rows
    (nothing copied in) and the posture writer its b; the commands are the
    reference path's bit for bit and a status read ticks later gives its own
    tick's residuals, not those of the rows written since."""
    robot = tiago
    q0, center, frame, tasks, constraints = tiago_problem(robot, 3, "velocity")
    steady, reference = HierarchicalQPController(), reference_controller()
    counts = counted(steady)
    q, u = q0.copy(), np.zeros(robot.nu)
    dt = 1e-2
    into = []  # per writer call on a steady tick: (task, J_out, b_out in the plan)
    kept = []
    wrapped = None
    for k in range(80):
        writers = steady._writers
        if writers is not None and writers is not wrapped:
            wrapped = writers
            plan_entries = []
            for index, entry in enumerate(writers.task_plan):
                assert entry is not None  # the three tasks have writers
                writer, m, writes_J, scratch = entry

                def spy(state, J_out, b_out, writer=writer, index=index):
                    rows = steady._plan.rows if steady._plan is not None else None
                    into.append(
                        (
                            index,
                            rows is not None and np.shares_memory(J_out, rows),
                            rows is not None and np.shares_memory(b_out, rows),
                        )
                    )
                    writer(state, J_out, b_out)

                plan_entries.append((spy, m, writes_J, scratch))
            writers.task_plan = tuple(plan_entries)
        frame.set_target(target(center, k, 5 * dt, 0.6))  # large steps
        before = counts["steady"]
        into.clear()
        command, status = steady.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        expected, expected_status = reference.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        np.testing.assert_array_equal(command.u, expected.u)
        kept.append((status, status_fields(expected_status)))
        if counts["steady"] > before:  # a steady tick: the plan's rows written
            assert into == [(0, True, True), (1, True, True), (2, False, True)]
        u = np.asarray(command.u)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    for status, fields in kept:
        assert status_fields(status) == fields
    assert counts["steady"] > 70


def test_a_tick_handed_over_hands_over_rows_of_its_own(tiago, monkeypatch):
    """A level that fails makes the steady tick hand the tick over with what
    the writers wrote into the plan: the reference path's command and status
    (ok False), also when the status is read after later ticks (its rows
    copied: the plan's are overwritten by the next tick)."""
    robot = tiago
    q0, center, frame, tasks, constraints = tiago_problem(robot, 3, "velocity")
    steady, reference = HierarchicalQPController(), reference_controller()
    counts = counted(steady)
    failing = {"now": False}
    solve_z = HierarchicalQPController._solve_z

    def failing_solve_z(self, f, problem, C, lower, upper):
        z, failures = solve_z(self, f, problem, C, lower, upper)
        if failing["now"] and "priority 1: injected" not in failures:
            failures = [*failures, "priority 1: injected"]
        return z, failures

    for controller in (steady, reference):  # (instance attributes: _plain stays)
        controller._solve_z = failing_solve_z.__get__(controller)
    q, u = q0.copy(), np.zeros(robot.nu)
    dt = 1e-2
    kept = []
    for k in range(60):
        failing["now"] = k % 7 == 4
        frame.set_target(target(center, k, 5 * dt, 0.6))
        command, status = steady.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        expected, expected_status = reference.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        np.testing.assert_array_equal(command.u, expected.u)
        assert status.ok == (not failing["now"])
        kept.append((status, status_fields(expected_status)))
        u = np.asarray(command.u)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    for status, fields in kept:  # read after later ticks
        assert status_fields(status) == fields
    assert counts["handed over"] == 8
    assert counts["steady"] > 45
