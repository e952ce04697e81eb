"""The hierarchy's steady ticks on levels of several tasks, against the reference.

Tasks that share a priority make one level: its rows are theirs concatenated
in task-list order (``_level_rows``), the levels by increasing priority, also
when the task list is not sorted by priority. The steady ticks
(``_steady_tick``, ``_steady_torque_tick``) pack each task into its slice of
its level's rows (at velocity level a writer writes there itself); they must
give what the reference path gives on the same states bit for bit (with the
writers, and at velocity level ``fast_path = False`` too: see
:func:`reference_controller`): commands and full statuses (ok, message,
active constraints, relaxed, alpha_s, the task residuals, also when read
ticks later), when a task's priority changes (the levels' groups change), a
task of a group has NaN rows and constraints' rows appear and vanish.
"""

import numpy as np
import pinocchio as pin
import pytest
from test_hierarchy_reference import tiago_problem
from test_hierarchy_steady_torque import Spoiled, Toggled

import wbc.robots
from wbc.controllers import HierarchicalQPController
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics
from wbc.tasks import FrameTask

DT = 1e-2
ROBOTS = ["tiago", "car_panda"]
LEVELS = ["velocity", "torque"]


@pytest.fixture(scope="module")
def robots():
    return {}


def load(robots, name):
    if name not in robots:
        robots[name] = wbc.robots.load(name)
    return robots[name]


def reference_controller(level, methods=False):
    """A controller that never takes a steady tick (the base class's path).

    With the writers (``_plain`` False, as test_hierarchy_steady and
    test_hierarchy_steady_torque), or ``methods``: ``fast_path = False``,
    every task's and constraint's methods. Those give the writers' floats at
    velocity level on these problems; the torque writers' rows are the
    methods' to rounding only (so are car_panda's with rows on u_dot), on
    one-task-per-level problems too (the code before the shared levels too).
    """
    controller = HierarchicalQPController(level=level)
    if methods:
        controller.fast_path = False
    else:
        controller._plain = False
    return controller


class LevelByLevel(HierarchicalQPController):
    """The levels as the code before shared levels made them for a group.

    ``_grouped_rows``' generator (each group concatenated there), factored
    level by level (``_prepare_levels``): no plan, so never a steady tick.
    """

    def _level_rows(self, f):
        return self._grouped_rows(f, tuple([t.task.priority for t in f.tasks]))


def counted(controller):
    """Count the ticks of the reference path (``_compute``) and the steady ticks'."""
    counts = {"reference": 0, "steady": 0, "handed over": 0, "raised": 0}
    compute = controller._compute
    name = "_steady_tick" if controller.level == "velocity" else "_steady_torque_tick"
    tick = getattr(controller, name)

    def counted_compute(*args):
        counts["reference"] += 1
        return compute(*args)

    def counted_tick(*args):
        try:
            result = tick(*args)
        except Exception:
            counts["raised"] += 1
            raise
        counts["steady" if type(result) is tuple else "handed over"] += 1
        return result

    controller._compute = counted_compute  # (instance attributes: _plain stays)
    setattr(controller, name, counted_tick)
    return counts


def status_fields(status):
    """Every field but the solve time, as exact text (NaN, -0.0: their own)."""
    return repr(
        (
            status.ok,
            status.message,
            status.active_constraints,
            status.relaxed,
            status.alpha_s,
            dict(status.task_residuals),
        )
    )


def same_command(command, expected):
    assert command.level == expected.level
    np.testing.assert_array_equal(command.u, expected.u)
    if command.level == "torque":
        np.testing.assert_array_equal(command.torque, expected.torque)
        np.testing.assert_array_equal(command.u_dot, expected.u_dot)


def step(robot, q, u, command, dt=DT):
    """The state after the tick (torque level: forward dynamics, semi-implicit)."""
    if command.level == "velocity":
        u = np.asarray(command.u)
    else:
        u = u + dt * forward_dynamics(RobotState(robot, q, u), command.torque)
    return pin.integrate(robot.model, q, robot.S(q) @ u * dt), u


def target(center, k, radius, period=40):
    w = 2.0 * np.pi * k / period
    return center + radius * np.array([0.0, np.cos(w) - 1.0, np.sin(w)])


def lockstep(robot, level, tasks, constraints, q, u, ticks, before=None, methods=None):
    """The controllers on the same states; the statuses read after the run.

    The steady one against the reference path with the writers, the levels
    made level by level (:class:`LevelByLevel`) and (velocity level, unless
    ``methods`` is False) ``fast_path = False``: commands and statuses
    exactly. Returns the steady controller's counts, the ticks
    with active rows and the plans' level names met.
    """
    steady = HierarchicalQPController(level=level)
    references = [reference_controller(level), LevelByLevel(level=level)]
    if methods or (methods is None and level == "velocity"):
        references.append(reference_controller(level, methods=True))
    counts = counted(steady)
    kept, active, names = [], 0, set()
    for k in range(ticks):
        if before is not None:
            before(k)
        command, status = steady.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
        for reference in references:
            expected, expected_status = reference.compute_command(
                RobotState(robot, q, u), tasks, constraints, DT
            )
            same_command(command, expected)
            kept.append((status, status_fields(expected_status)))
        active += bool(expected_status.active_constraints)
        if steady._plan is not None:
            names.add(tuple(steady._plan.names))
        if command.is_finite() and expected_status.ok:
            q, u = step(robot, q, u, command)
    for status, fields in kept:  # read after later ticks: still its own tick's
        assert status_fields(status) == fields
    return counts, active, names


def elbow_task(robot, q0, priority):
    """A position task on an arm body halfway along the arm."""
    frames = [
        f.name
        for f in robot.model.frames
        if f.type == pin.FrameType.BODY and f.parentJoint in robot.arm_joint_ids
    ]
    name = frames[len(frames) // 2]
    placement = RobotState(robot, q0).frame_placement(name)
    return FrameTask(
        robot,
        name,
        placement,
        axes="position",
        gain=1.0,
        weight=1e-3,
        priority=priority,
    )


def problem(robot, level, layout):
    """tiago_problem's tool (0), base yaw (1) and posture (2), rearranged."""
    q0, center, frame, tasks, constraints = tiago_problem(robot, 3, level)
    tool, base, posture = tasks
    if layout == "two on one level":
        base.priority = 2
    elif layout == "three on one level":
        base.priority = posture.priority = 1
        tasks = [tool, base, posture, elbow_task(robot, q0, 1)]
    elif layout == "out of order":
        tasks = [posture, base, tool]
    elif layout == "out of order, shared":
        base.priority = 2
        tasks = [posture, tool, base]  # level 2: the posture's rows, the base's
    return q0, center, frame, tasks, constraints


LAYOUTS = {
    # layout: the plan's levels
    "two on one level": ("priority 0", "priority 2"),
    "three on one level": ("priority 0", "priority 1"),
    "out of order": ("priority 0", "priority 1", "priority 2"),
    "out of order, shared": ("priority 0", "priority 2"),
}


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("name", ROBOTS)
def test_shared_levels_give_the_reference_path_bit_for_bit(robots, name, level, layout):
    """Far and fast targets (the limits bind); the steady tick takes the ticks."""
    robot = load(robots, name)
    q0, center, frame, tasks, constraints = problem(robot, level, layout)
    radius = 0.6 if level == "velocity" else 0.3

    def before(k):
        frame.set_target(target(center, k, radius))

    counts, active, names = lockstep(
        robot, level, tasks, constraints, q0.copy(), np.zeros(robot.nu), 200, before
    )
    levels = LAYOUTS[layout] + (("torque distribution",) if level == "torque" else ())
    assert names == {levels + ("minimum norm",)}
    assert counts["reference"] <= 2  # the first ticks: the writers, the workspace
    assert counts["steady"] >= 198
    assert active > 20  # with rows active


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("name", ROBOTS)
def test_a_task_that_changes_level_gives_the_reference_path(robots, name, level):
    """The base task's priority changes every 15 ticks: levels of one task,
    the base with the posture, the base with the tool; each change hands a
    tick over (the plan made again), then the steady tick takes over. The
    posture's weight changes every 7 ticks (copied into its slice)."""
    robot = load(robots, name)
    q0, center, frame, tasks, constraints = problem(robot, level, "distinct")
    base, posture = tasks[1], tasks[2]
    changes = 0

    def before(k):
        nonlocal changes
        frame.set_target(target(center, k, 0.3))
        if k % 15 == 0 and k:
            changes += 1
            base.priority = (1, 2, 0, 2)[(k // 15) % 4]
        if k % 7 == 3:
            posture.weight = (1e-2, 3e-2)[(k // 7) % 2]

    counts, _, names = lockstep(
        robot, level, tasks, constraints, q0.copy(), np.zeros(robot.nu), 150, before
    )
    torque = ("torque distribution",) if level == "torque" else ()
    tail = (*torque, "minimum norm")
    assert names == {
        ("priority 0", "priority 1", "priority 2", *tail),
        ("priority 0", "priority 2", *tail),
    }
    assert changes == 9
    assert counts["handed over"] == changes
    assert counts["reference"] <= 2 + changes
    assert counts["steady"] >= 150 - 2 - 2 * changes


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("name", ROBOTS)
def test_nan_rows_in_a_group_give_the_reference_safe_command(robots, name, level):
    """A task of the posture's level (its methods' rows) with a NaN target on
    some ticks, NaN Jacobian rows on others: the steady tick hands those
    over (or raises), the reference path's safe command and status; then the
    steady tick again."""
    robot = load(robots, name)
    q0, center, frame, tasks, constraints = problem(robot, level, "two on one level")
    spoiled = Spoiled(np.eye(robot.nu)[:2], priority=2)
    good_J = spoiled.J
    nan_J = good_J.copy()
    nan_J[1, 0] = np.nan
    tasks = [tasks[0], tasks[1], spoiled, tasks[2]]  # (base, spoiled, posture)
    bad = (20, 21, 40, 41)

    def before(k):
        frame.set_target(target(center, k, 0.3))
        spoiled.nan = k in (20, 21)
        spoiled.J = nan_J if k in (40, 41) else good_J

    counts, _, _ = lockstep(
        robot, level, tasks, constraints, q0.copy(), np.zeros(robot.nu), 60, before
    )
    # (a NaN Jacobian may make the steady tick raise: the reference path then)
    assert counts["handed over"] + counts["raised"] == len(bad)
    assert counts["reference"] == 2 + len(bad)
    assert counts["steady"] >= 60 - 2 - 2 * len(bad)


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("name", ROBOTS)
def test_rows_that_appear_and_vanish_give_the_reference_path(robots, name, level):
    """Shared levels with constraints whose rows appear and vanish (on u,
    u_dot and, at torque level, torques; the same read-only C or a new one)."""
    robot = load(robots, name)
    q0, center, frame, tasks, constraints = problem(
        robot, level, "out of order, shared"
    )
    rng = np.random.default_rng(5)
    limits = {"tiago": (5.0, 200.0, 400.0), "car_panda": (3.0, 100.0, 60.0)}[name]
    toggled = [
        Toggled(rng.standard_normal((2, robot.nu)), "u", limits[0]),
        Toggled(rng.standard_normal((3, robot.nu)), "u_dot", limits[1], constant=False),
    ]
    if level == "torque":
        toggled.append(
            Toggled(rng.standard_normal((2, robot.n_motors)), "torque", limits[2])
        )
    constraints = constraints + toggled
    changes = 0

    def before(k):
        nonlocal changes
        frame.set_target(target(center, k, 0.3))
        if k % 10 == 0 and k:
            changes += 1
            toggled[(k // 10) % len(toggled)].on ^= True

    counts, active, _ = lockstep(
        robot,
        level,
        tasks,
        constraints,
        q0.copy(),
        np.zeros(robot.nu),
        180,
        before,
        methods=None if name == "tiago" else False,  # (car_panda: to rounding)
    )
    assert changes == 17
    # each change: one tick handed over (the workspace made again)
    assert counts["handed over"] == changes
    assert counts["reference"] == 2 + changes
    assert counts["steady"] == 180 - 2 - changes
    assert active > 100


@pytest.mark.parametrize("name", ROBOTS)
def test_the_writers_of_a_group_write_into_its_slices(robots, name):
    """Velocity level, the posture and the base on one level after the tool
    (listed posture, tool, base): each task's writer writes into its own
    slice of its level's rows in the plan (nothing copied), in task-list
    order, and the reference path's commands come out."""
    robot = load(robots, name)
    q0, center, frame, tasks, constraints = problem(
        robot, "velocity", "out of order, shared"
    )
    steady = HierarchicalQPController()
    reference = reference_controller("velocity", methods=True)
    counts = counted(steady)
    q, u = q0.copy(), np.zeros(robot.nu)
    written = {}
    wrapped = None
    for k in range(40):
        writers = steady._writers
        if writers is not None and writers is not wrapped:
            wrapped = writers
            entries = []
            for index, entry in enumerate(writers.task_plan):
                assert entry is not None  # the three tasks have writers
                writer, m, writes_J, scratch = entry

                def spy(state, J_out, b_out, writer=writer, index=index):
                    written[index] = (J_out, b_out)
                    writer(state, J_out, b_out)

                entries.append((spy, m, writes_J, scratch))
            writers.task_plan = tuple(entries)
        frame.set_target(target(center, k, 0.6))
        before = counts["steady"]
        written.clear()
        command, _ = steady.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
        expected, _ = reference.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
        np.testing.assert_array_equal(command.u, expected.u)
        if counts["steady"] > before:
            plan = steady._plan
            assert plan.names == ["priority 0", "priority 2", "minimum norm"]
            (J0, b0, _), (J2, b2, _), _ = plan.views
            posture_b = written[0][1]
            tool_J, tool_b = written[1]
            base_J, base_b = written[2]
            n = posture_b.shape[0]
            # the tool alone on level 0, the posture then the base on level 2
            assert tool_J is J0 and tool_b is b0
            assert np.shares_memory(base_J, J2) and np.shares_memory(base_b, b2)
            assert np.shares_memory(posture_b, b2)
            np.testing.assert_array_equal(J2[n:], base_J)
            np.testing.assert_array_equal(b2[n:], base_b)
            np.testing.assert_array_equal(b2[:n], posture_b)
            posture_J = tasks[0].compute_jacobian(RobotState(robot, q, u))
            np.testing.assert_array_equal(J2[:n], posture_J)
        q, u = step(robot, q, u, command)
    assert counts["steady"] >= 38
