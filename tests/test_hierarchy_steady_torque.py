"""The hierarchy's steady torque tick against its reference path.

The steady torque tick (``HierarchicalQPController._steady_torque_tick``)
skips the Formulation and the base class's tick: it computes the torque
distribution's map and offset (eq. 25) from the state's reduced dynamics,
stacks the rows on z = (u_dot, gamma) and packs the plan itself. It must give
what the reference path gives (the same controller code with ``_plain``
False: ``_compute`` and ``_compute_formulation``) bit for bit: commands (u,
u_dot, torques), ok, message, active constraints, alpha_s and the task
residuals, also when a status is read ticks later, when constraints appear
and vanish, weights change, a task is replaced, the state or a target is not
finite, or a level fails (the tick handed over, solved once).
"""

import numpy as np
import pinocchio as pin
import pytest
from test_hierarchy_reference import tiago_problem

import wbc.robots
from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    ObstacleAvoidance,
)
from wbc.constraints.constraint import Bounds, Constraint
from wbc.controllers import HierarchicalQPController
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics
from wbc.tasks import ForceTask, PostureTask
from wbc.tasks.obstacle import Obstacle, RobotBody
from wbc.tasks.task import Task

DT = 1e-2


@pytest.fixture(scope="module")
def robots():
    return {}


def load(robots, name):
    if name not in robots:
        robots[name] = wbc.robots.load(name)
    return robots[name]


def reference_controller(**kwargs):
    """A controller that never takes a steady tick (the base class's path)."""
    controller = HierarchicalQPController(level="torque", **kwargs)
    controller._plain = False
    return controller


def counted(controller):
    """Count the ticks the steady torque tick finished (and those it handed over)."""
    counts = {"steady": 0, "handed over": 0}
    method = controller._steady_torque_tick

    def steady_tick(*args):
        result = method(*args)
        counts["steady" if type(result) is tuple else "handed over"] += 1
        return result

    controller._steady_torque_tick = steady_tick
    return counts


def status_fields(status):
    return (
        status.ok,
        status.message,
        status.active_constraints,
        status.relaxed,
        status.alpha_s,
        dict(status.task_residuals),
    )


def same_command(command, expected):
    assert command.level == expected.level == "torque"
    np.testing.assert_array_equal(command.torque, expected.torque)
    np.testing.assert_array_equal(command.u_dot, expected.u_dot)
    np.testing.assert_array_equal(command.u, expected.u)


def target(center, k, radius, period=40):
    w = 2.0 * np.pi * k / period
    return center + radius * np.array([0.0, np.cos(w) - 1.0, np.sin(w)])


def step(robot, q, u, command, dt=DT):
    """The robot's state after the tick (forward dynamics, semi-implicit Euler)."""
    state = RobotState(robot, q, u)
    u = u + dt * forward_dynamics(state, command.torque)
    return pin.integrate(robot.model, q, robot.S(q) @ u * dt), u


def lockstep(
    robot, q, u, steady, reference, tasks, constraints, ticks, before=None, dts=None
):
    """Both controllers on the same states; the statuses kept, to read later.

    ``dts``: the tick lengths, in turn (DT if None)."""
    kept = []
    active = 0
    for k in range(ticks):
        if before is not None:
            before(k)
        dt = DT if dts is None else dts[k % len(dts)]
        command, status = steady.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        expected, expected_status = reference.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        same_command(command, expected)
        kept.append((status, status_fields(expected_status)))
        active += bool(expected_status.active_constraints)
        q, u = step(robot, q, u, command, dt)
    for status, fields in kept:  # read after later ticks: still its own tick's
        assert status_fields(status) == fields
    return q, u, active


class Toggled(Constraint):
    """Rows on ``variable`` that some ticks give and others not (``on``).

    ``constant``: the same Bounds of read-only arrays each tick (as
    MotorTorqueLimit gives), else a new one (new C, lower and upper) each
    tick; the test sets bounds that bind at times.
    """

    def __init__(self, C, variable, limit, constant=True):
        super().__init__(f"toggled {variable}")
        m = C.shape[0]
        self.bounds = Bounds(C.copy(), np.full(m, -limit), np.full(m, limit), variable)
        for array in self.bounds[:3]:
            array.setflags(write=not constant)
        self.constant = constant
        self.on = True

    def compute_inequalities(self, state, dt):
        raise NotImplementedError  # (compute_bounds is what the controllers read)

    def compute_bounds(self, state, dt):
        if not self.on:
            return None
        if self.constant:
            return self.bounds
        C, lower, upper, variable = self.bounds
        return Bounds(C.copy(), lower.copy(), upper.copy(), variable)


class Spoiled(Task):
    """Rows J u driven to zero; their error NaN while ``nan`` (its methods only)."""

    def __init__(self, J, priority):
        super().__init__(J.shape[0], weight=1.0, gain=1.0, priority=priority)
        self.J = J
        self.nan = False

    def compute_error(self, state):
        return np.full(self.dimension, np.nan if self.nan else 0.0)

    def compute_jacobian(self, state):
        return self.J


@pytest.mark.parametrize(
    ("name", "n_levels", "more_rows"),
    [
        ("tiago", 2, False),
        ("tiago", 3, False),
        ("tiago", 3, True),
        ("car_panda", 3, False),  # over-actuated, steered: z = (u_dot, gamma)
        ("car_panda", 2, True),
    ],
)
def test_steady_torque_ticks_give_the_reference_path_bit_for_bit(
    robots, name, n_levels, more_rows
):
    """The benchmark's limits (motor velocities on u, torques); ``more_rows``:
    rows on u_dot, joint dampers on u and an obstacle's (a new C every tick)."""
    robot = load(robots, name)
    q0, center, frame, tasks, constraints = tiago_problem(robot, n_levels, "torque")
    radius = 0.6
    if more_rows:
        ee = wbc.robots.PRESETS[robot.name].end_effector
        obstacle = Obstacle.sphere(0.05, center + np.array([0.0, -0.15, 0.2]))
        constraints = constraints + [
            ObstacleAvoidance(robot, [RobotBody(ee, 0.05)], [obstacle]),
            MotorAccelerationLimit(robot, 30.0 * robot.motor_velocity_limit),
            JointPositionLimit(robot),
        ]
        radius = 0.3
    steady, reference = HierarchicalQPController(level="torque"), reference_controller()
    counts = counted(steady)

    def before(k):
        frame.set_target(target(center, k, radius))  # far and fast: limits bind

    _, _, active = lockstep(
        robot,
        q0.copy(),
        np.zeros(robot.nu),
        steady,
        reference,
        tasks,
        constraints,
        300,
        before,
    )
    assert counts["steady"] > 250  # the steady tick took the ticks
    assert active > 50  # with rows active


@pytest.mark.parametrize(
    ("name", "limits"),
    [
        ("tiago", (5.0, 200.0, 400.0)),  # the limits' Bounds kept: stacked once
        ("car_panda", (3.0, 100.0, 60.0)),  # steered: new motor velocity rows
    ],
)
def test_changing_rows_weights_and_tasks_give_the_reference_path(robots, name, limits):
    """Mid-run: constraints whose rows appear and vanish (on u, u_dot and
    torques; constant and new C), task weights and the torque weight changed,
    a task replaced by another object, dt changing every few ticks. Each
    change goes to the reference path for a tick at most, then the steady
    tick takes over again."""
    robot = load(robots, name)
    q0, center, frame, tasks, constraints = tiago_problem(robot, 3, "torque")
    rng = np.random.default_rng(3)
    # (read-only arrays kept from tick to tick; the obstacle test: a new C)
    on_u = Toggled(rng.standard_normal((2, robot.nu)), "u", limits[0])
    on_u_dot = Toggled(rng.standard_normal((3, robot.nu)), "u_dot", limits[1])
    on_torque = Toggled(rng.standard_normal((2, robot.n_motors)), "torque", limits[2])
    on_u_dot.name = on_u.name  # two owners of one name: the largest excess
    constraints = constraints + [on_u, on_u_dot, on_torque]
    steady, reference = HierarchicalQPController(level="torque"), reference_controller()
    counts = counted(steady)
    posture = tasks[-1]
    other = PostureTask(
        robot, robot.arm_positions(q0), gain=2.0, weight=1e-2, priority=2
    )
    weights = [None, 1.0 / (0.5 * robot.motor_torque_limit) ** 2]
    changes = 0

    def before(k):
        nonlocal changes
        frame.set_target(target(center, k, 0.4))
        if k % 10 == 0:
            changes += 1
            what = (k // 10) % 6
            if what == 0:
                on_u.on = not on_u.on
            elif what == 1:
                on_torque.on = not on_torque.on
            elif what == 2:
                on_u_dot.on = not on_u_dot.on
            elif what == 3:
                tasks[1].weight = 0.1 if tasks[1].weight[0] != 0.1 else 0.3
            elif what == 4:
                w = weights[(k // 60) % 2]
                steady.torque_weight = reference.torque_weight = w
            else:
                tasks[-1] = other if tasks[-1] is posture else posture

    lockstep(
        robot,
        q0.copy(),
        np.zeros(robot.nu),
        steady,
        reference,
        tasks,
        constraints,
        240,
        before,
        dts=[DT] * 7 + [0.5 * DT] * 5,
    )
    assert changes == 24
    # each change costs at most the reference tick that makes the workspace
    # again (a replaced task: two, the writers first)
    assert counts["steady"] > 240 - 2 * changes - 10


def test_non_finite_state_or_target_gives_the_reference_safe_command(robots):
    """A NaN state (checked before any tick) and a task whose rows turn NaN
    (the steady tick hands the tick over: the reference path refuses the
    point): the reference path's safe command and status, never an
    exception; the steady tick then takes over again."""
    robot = load(robots, "tiago")
    q0, center, frame, tasks, constraints = tiago_problem(robot, 3, "torque")
    spoiled = Spoiled(np.eye(robot.nu)[:2], priority=1)
    tasks = [tasks[0], spoiled, tasks[2]]
    steady, reference = HierarchicalQPController(level="torque"), reference_controller()
    counts = counted(steady)
    q, u = q0.copy(), np.zeros(robot.nu)
    for k in range(60):
        frame.set_target(target(center, k, 0.3))
        spoiled.nan = k in (20, 21)
        q_k = np.full_like(q, np.nan) if k == 40 else q
        command, status = steady.compute_command(
            RobotState(robot, q_k, u), tasks, constraints, DT
        )
        expected, expected_status = reference.compute_command(
            RobotState(robot, q_k, u), tasks, constraints, DT
        )
        np.testing.assert_array_equal(command.u, expected.u)
        np.testing.assert_array_equal(command.torque, expected.torque)
        assert status_fields(status) == status_fields(expected_status)
        if k in (20, 21, 40):
            assert not status.ok and command.is_finite()
            assert "non-finite" in status.message or "NaN" in status.message
        else:
            assert status.ok
            q, u = step(robot, q, u, command)
    assert counts["handed over"] == 2  # the NaN rows; the NaN state: none
    assert counts["steady"] > 50


def test_a_failing_level_is_handed_over_and_solved_once(robots, monkeypatch):
    """A level that fails (its message in ``_solve_z``'s failures) makes the
    steady tick hand the tick over: the reference path's status (ok False,
    the message), the levels solved once (the fused call not run again)."""
    robot = load(robots, "tiago")
    q0, center, frame, tasks, constraints = tiago_problem(robot, 3, "torque")
    steady, reference = HierarchicalQPController(level="torque"), reference_controller()
    counts = counted(steady)
    failing = {"now": False}
    fused_calls = {id(steady): 0, id(reference): 0}
    solve_z = HierarchicalQPController._solve_z
    fused = HierarchicalQPController._fused

    def failing_solve_z(self, f, problem, C, lower, upper):
        z, failures = solve_z(self, f, problem, C, lower, upper)
        if failing["now"] and "priority 1: injected" not in failures:
            failures = [*failures, "priority 1: injected"]
        return z, failures

    def counted_fused(self, *args):
        fused_calls[id(self)] += 1
        return fused(self, *args)

    for controller in (steady, reference):  # (instance attributes: _plain stays)
        controller._solve_z = failing_solve_z.__get__(controller)
        controller._fused = counted_fused.__get__(controller)
    q, u = q0.copy(), np.zeros(robot.nu)
    for k in range(80):
        failing["now"] = k % 9 == 4
        frame.set_target(target(center, k, 0.3))
        command, status = steady.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
        expected, expected_status = reference.compute_command(
            RobotState(robot, q, u), tasks, constraints, DT
        )
        same_command(command, expected)
        assert status_fields(status) == status_fields(expected_status)
        assert status.ok == (not failing["now"])
        if failing["now"]:
            assert "injected" in status.message
        q, u = step(robot, q, u, command)
    assert counts["handed over"] == 9
    assert counts["steady"] > 60
    assert fused_calls[id(steady)] == fused_calls[id(reference)]


def test_torque_distribution_found_needed_gives_the_reference_path(robots):
    """The tasks leave no freedom on some ticks (the torque distribution not
    copied, not built) and some on others (the steady tick finds it needed:
    copied, the levels made again), with the same structure."""
    robot = load(robots, "tiago")
    q0, center, frame, _, constraints = tiago_problem(robot, 2, "torque")
    full = np.eye(robot.nu)
    short = full.copy()
    short[:4] = 0.0  # 4 directions fewer than the frame task's 3 rows restore
    last = Spoiled(full, priority=1)
    tasks = [frame, last]
    steady, reference = HierarchicalQPController(level="torque"), reference_controller()
    counts = counted(steady)
    wanted = []

    def before(k):
        last.J = short if (k // 3) % 2 else full
        frame.set_target(center + 0.1 * np.array([0.0, np.sin(0.2 * k), 0.0]))
        if steady._plan is not None:
            wanted.append(steady._plan.torque_wanted)

    lockstep(
        robot,
        q0.copy(),
        0.1 * np.ones(robot.nu),
        steady,
        reference,
        tasks,
        constraints,
        120,
        before,
    )
    assert counts["steady"] > 110
    # skipped, then found needed (built by the steady tick) at least once
    assert any(not a and b for a, b in zip(wanted, wanted[1:], strict=False))


def test_a_modelled_contact_force_gives_the_reference_path(robots):
    """A task that models a contact wrench (:class:`ForceTask`): the steady
    tick adds its generalised force to the reduced dynamics (x0 of eq. 25)
    as Formulation does."""
    robot = load(robots, "tiago")
    q0, center, frame, tasks, constraints = tiago_problem(robot, 2, "torque")
    ee = wbc.robots.PRESETS[robot.name].end_effector
    normal = np.array([1.0, 0.0, 0.0])
    force = ForceTask(
        robot,
        ee,
        normal,
        target_force=5.0,
        stiffness=2000.0,
        surface_point=center - 0.002 * normal,
        gain=3.0,
        priority=1,
    )
    posture = PostureTask(
        robot, robot.arm_positions(q0), gain=1.0, weight=1e-2, priority=2
    )
    tasks = [frame, force, posture]
    steady, reference = HierarchicalQPController(level="torque"), reference_controller()
    counts = counted(steady)
    pushing = []
    wrenches = force.external_wrenches

    def recorded(state):
        found = wrenches(state)
        pushing.append(bool(found))
        return found

    force.external_wrenches = recorded

    def before(k):
        frame.set_target(target(center, k, 0.05))

    lockstep(
        robot,
        q0.copy(),
        np.zeros(robot.nu),
        steady,
        reference,
        tasks,
        constraints,
        200,
        before,
    )
    assert counts["steady"] > 180
    assert sum(pushing) > 0.9 * len(pushing)  # a wrench modelled on most ticks


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_no_constraint_rows_take_the_steady_tick(robots, level):
    """No constraint (no rows on z): the steady tick takes the ticks and gives
    the reference path's commands and statuses."""
    robot = load(robots, "tiago")
    q0, center, frame, tasks, _ = tiago_problem(robot, 3, level)
    steady = HierarchicalQPController(level=level)
    reference = HierarchicalQPController(level=level)
    reference._plain = False
    method = "_steady_tick" if level == "velocity" else "_steady_torque_tick"
    finished = []
    tick = getattr(steady, method)

    def counted_tick(*args):
        result = tick(*args)
        finished.append(type(result) is tuple)
        return result

    setattr(steady, method, counted_tick)
    q, u = q0.copy(), np.zeros(robot.nu)
    for k in range(60):
        frame.set_target(target(center, k, 0.3))
        command, status = steady.compute_command(RobotState(robot, q, u), tasks, [], DT)
        expected, expected_status = reference.compute_command(
            RobotState(robot, q, u), tasks, [], DT
        )
        np.testing.assert_array_equal(command.u, expected.u)
        if level == "torque":
            same_command(command, expected)
            q, u = step(robot, q, u, command)
        else:
            u = np.asarray(command.u)
            q = pin.integrate(robot.model, q, robot.S(q) @ u * DT)
        assert status_fields(status) == status_fields(expected_status)
    assert sum(finished) > 55
