"""The weighted QP's lean torque tick against its steady tick, bit for bit.

``FastTick.lean_torque_tick`` takes the torque-level ticks of S-constant
robots whose tasks all write their rows in place: the same calls as
``FastTick.tick`` with less Python in between, and the dynamics reduced in
the compiled tick. Two controllers see the same states: one as it is, one
whose workspace keeps the steady tick (``steady = steady_tick``). Their
commands must be the same floats, their statuses the same; what the lean
tick stores on the state must be what ``fast_reduced_dynamics`` computes.
"""

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.constraints.constraint import Bounds, Constraint
from wbc.controllers import WeightedQPController
from wbc.controllers import _weighted_fast as fast_module
from wbc.controllers.formulation import fast_reduced_dynamics
from wbc.model import RobotState
from wbc.robots.presets import home_configuration
from wbc.tasks import FrameTask, PostureTask

DT = 0.005  # [s]


class Spy:
    """Counts the ticks each path of a workspace took."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.lean = 0
        self.reduced = 0
        lean, run = fast_module.FastTick.lean_torque_tick, fast_module.entry_point

        def counted(workspace, *args):  # type: ignore[no-untyped-def]
            self.lean += 1
            return lean(workspace, *args)

        def entry(function):  # type: ignore[no-untyped-def]
            compiled = run(function)
            if function is not fast_module.kernel.weighted_reduced_tick:
                return compiled

            def reduced(*args):  # type: ignore[no-untyped-def]
                self.reduced += 1
                return compiled(*args)

            return reduced

        monkeypatch.setattr(fast_module.FastTick, "lean_torque_tick", counted)
        monkeypatch.setattr(fast_module, "entry_point", entry)


def steady_only(controller: WeightedQPController) -> None:
    """Its workspace (if any) keeps the steady tick."""
    workspace = controller.__dict__.get("_fast")
    if workspace is not None and hasattr(workspace, "steady"):
        workspace.steady = workspace.steady_tick


def assert_identical(lean_out, steady_out, context: str) -> None:
    (c1, s1), (c2, s2) = lean_out, steady_out
    for a, b in ((c1.u, c2.u), (c1.u_dot, c2.u_dot), (c1.torque, c2.torque)):
        assert np.array_equal(a, b), context
    assert c1.level == c2.level == "torque"
    assert (s1.ok, s1.message, s1.alpha_s, s1.active_constraints, s1.relaxed) == (
        s2.ok,
        s2.message,
        s2.alpha_s,
        s2.active_constraints,
        s2.relaxed,
    ), context
    assert dict(s1.task_residuals) == dict(s2.task_residuals), context


def walk(robot, rng, ticks, speed=0.4):  # type: ignore[no-untyped-def]
    """(k, q, u) along a random walk from home, with jumps now and then."""
    q = home_configuration(robot)
    u = speed * rng.normal(size=robot.nu)
    for k in range(ticks):
        if rng.random() < 0.05:
            u = speed * rng.normal(size=robot.nu) * rng.choice([0.1, 1.0, 5.0])
        else:
            u = u + 0.05 * rng.normal(size=robot.nu)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * DT)
        yield k, q, u


def tiago_problem(robot, constraints=None):  # type: ignore[no-untyped-def]
    ee = wbc.robots.PRESETS[robot.name].end_effector
    center = RobotState(robot, home_configuration(robot)).frame_placement(ee)
    frame = FrameTask(robot, ee, center.translation, axes="position", gain=8.0)
    posture = PostureTask(robot, robot.arm_positions(home_configuration(robot)))
    posture.set_weight(1e-2)
    if constraints is None:
        constraints = [MotorVelocityLimit(robot, scale=0.8), MotorTorqueLimit(robot)]
    return frame, [frame, posture], constraints


def run_lockstep(robot, rng, ticks, frame, tasks, constraints, spy, **changes):  # type: ignore[no-untyped-def]  # noqa: E501
    lean, steady = (
        WeightedQPController(level="torque"),
        WeightedQPController(level="torque"),
    )
    base = frame.target.translation.copy()
    for k, q, u in walk(robot, rng, ticks):
        frame.set_target(base + 0.2 * rng.normal(size=3), velocity=rng.normal(size=3))
        for when, change in changes.items():
            if when == "every":
                change(k)
            elif k == int(when.lstrip("t")):
                change(lean, steady)
        steady_only(steady)
        s1, s2 = RobotState(robot, q, u), RobotState(robot, q, u)
        out = lean.compute_command(s1, tasks, constraints, DT)
        ref = steady.compute_command(s2, tasks, constraints, DT)
        assert_identical(out, ref, f"tick {k}")
        expected = lean._fast.expected_bounds if lean._fast is not None else None
        # a constraint that gives None (no rows) must not match a Bounds just
        # copied: what the lean tick expects is never None
        assert expected is None or not any(e is None for e in expected), k
        stored = s1.computed_dynamics
        if stored is not None:  # what the tick reduced: fast_reduced_dynamics'
            again = fast_reduced_dynamics(RobotState(robot, q, u))
            for a, b in zip(stored, again, strict=True):
                assert np.array_equal(a, b), f"tick {k}"
                assert not a.flags.writeable
    return lean


@pytest.mark.parametrize("name", ["tiago", "tiago_pro"])
def test_the_lean_tick_gives_the_steady_ticks_floats(name, rng, monkeypatch):
    spy = Spy(monkeypatch)
    robot = wbc.robots.load(name)
    frame, tasks, constraints = tiago_problem(robot)
    run_lockstep(robot, rng, 300, frame, tasks, constraints, spy)
    assert spy.lean > 250  # (both controllers' workspaces call it; one goes on)
    assert spy.reduced > 250  # the dynamics reduced in the compiled tick


@pytest.mark.parametrize("torque_aware", [False, True])
def test_limits_that_may_read_the_dynamics(torque_aware, rng, monkeypatch):
    """A joint damper among the limits: the dynamics come before the constraints,
    as in the steady tick (a torque-aware damper reads them: without them it
    would brake otherwise); only limits that never read them let the kernel
    reduce them after."""
    spy = Spy(monkeypatch)
    robot = wbc.robots.load("tiago")
    limits = [
        MotorVelocityLimit(robot, scale=0.8),
        MotorTorqueLimit(robot, scale=0.7),
        MotorAccelerationLimit(robot, 30.0),
    ]
    damper = JointPositionLimit(robot, torque_aware=torque_aware)
    frame, tasks, constraints = tiago_problem(robot, limits[:1] + [damper] + limits[1:])
    run_lockstep(robot, rng, 300, frame, tasks, constraints, spy)
    assert spy.lean > 250
    assert spy.reduced == 0  # (the dynamics came first: the other kernel call)
    spy.lean = 0
    frame, tasks, constraints = tiago_problem(robot, limits)
    run_lockstep(robot, rng, 100, frame, tasks, constraints, spy)
    assert spy.lean > 80 and spy.reduced > 80


class Swapping(Constraint):
    """Torque limits: one of two Bounds of read-only arrays in turn, or none."""

    def __init__(self, robot) -> None:  # type: ignore[no-untyped-def]
        super().__init__("swapping", priority=2)
        limit = robot.motor_torque_limit
        self.choices = [self._bounds(0.9 * limit), self._bounds(0.02 * limit)]
        self.pick = 0

    @staticmethod
    def _bounds(limit: np.ndarray) -> Bounds:
        C, lower, upper = np.eye(limit.size), -limit, limit.copy()
        for a in (C, lower, upper):
            a.setflags(write=False)
        return Bounds(C, lower, upper, "torque")

    def compute_inequalities(self, state, dt):  # pragma: no cover - bounds used
        raise NotImplementedError

    def compute_bounds(self, state, dt):  # type: ignore[no-untyped-def]
        return None if self.pick == 2 else self.choices[self.pick]  # 2: no rows


def test_bounds_that_change_and_changes_between_ticks(rng, monkeypatch):
    """Another Bounds, another torque weight, another task weight, another dt or
    damping: each tick the same floats as the steady tick's."""
    spy = Spy(monkeypatch)
    robot = wbc.robots.load("tiago")
    frame, tasks, _ = tiago_problem(robot)
    swapping = Swapping(robot)
    constraints = [MotorVelocityLimit(robot, scale=0.8), swapping]
    weight = 2.0 / robot.motor_torque_limit**2
    weight.setflags(write=False)

    def torque_weight(*controllers):  # type: ignore[no-untyped-def]
        for controller in controllers:
            controller.torque_weight = weight

    def damping(*controllers):  # type: ignore[no-untyped-def]
        for controller in controllers:
            controller.damping = 0.3

    run_lockstep(
        robot,
        rng,
        200,
        frame,
        tasks,
        constraints,
        spy,
        every=lambda k: setattr(swapping, "pick", [0, 0, 1, 2, 0, 1, 1, 0][k % 8]),
        t50=torque_weight,
        t90=lambda *_: tasks[1].set_weight(0.5),
        t130=damping,
    )
    assert spy.lean > 150


def test_posture_targets_edited_replaced_or_of_another_type(rng, monkeypatch):
    """A posture target edited in place, replaced, of another dtype; a new gain:
    each tick the same floats as the steady tick's."""
    spy = Spy(monkeypatch)
    robot = wbc.robots.load("tiago")
    frame, tasks, constraints = tiago_problem(robot)
    posture = tasks[1]
    home = posture.target.copy()

    def edit(*_):  # type: ignore[no-untyped-def]
        posture.target[0] += 0.3

    def replace(*_):  # type: ignore[no-untyped-def]
        posture.set_target(home - 0.2)

    def integers(*_):  # type: ignore[no-untyped-def]
        posture.target = np.round(home).astype(np.int64)

    def gains(*_):  # type: ignore[no-untyped-def]
        posture.gain = 3.0

    run_lockstep(
        robot, rng, 160, frame, tasks, constraints, spy,
        t30=edit, t60=replace, t90=gains, t120=integers,
    )  # fmt: skip
    assert spy.reduced > 100


def test_a_non_finite_state_is_refused_before_anything_is_kept(rng, monkeypatch):
    spy = Spy(monkeypatch)
    robot = wbc.robots.load("tiago")
    frame, tasks, constraints = tiago_problem(robot)
    controller = WeightedQPController(level="torque")
    q0 = home_configuration(robot)
    for _ in range(5):  # a workspace and its lean tick
        controller.compute_command(RobotState(robot, q0), tasks, constraints, DT)
    assert spy.reduced > 0
    for where in ("q", "u"):
        q, u = q0.copy(), np.zeros(robot.nu)
        (q if where == "q" else u)[-1] = np.nan
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, constraints, DT)
        assert not status.ok and where in status.message
        assert np.all(np.isfinite(command.torque))
        assert state.computed_dynamics is None  # (refused before they are kept)
    command, status = controller.compute_command(
        RobotState(robot, q0), tasks, constraints, DT
    )
    assert status.ok and np.all(np.isfinite(command.torque))


def test_the_dynamics_kept_unwrapped_are_wrapped_once_when_read(rng, monkeypatch):
    """The lean tick keeps A and [A_bar; n_bar] writeable on the state; the
    first read (computed_dynamics, fast_reduced_dynamics) makes them the
    read-only ReducedDynamics that fast_reduced_dynamics computes, and every
    later read gives that object, without computing them again."""
    spy = Spy(monkeypatch)
    robot = wbc.robots.load("tiago")
    frame, tasks, constraints = tiago_problem(robot)
    controller = WeightedQPController(level="torque")
    crba_calls: list[int] = []
    real_crba = pin.crba

    def counted_crba(*args):  # type: ignore[no-untyped-def]
        crba_calls.append(1)
        return real_crba(*args)

    for k, q, u in walk(robot, rng, 40):
        state = RobotState(robot, q, u)
        controller.compute_command(state, tasks, constraints, DT)
        if k < 5:
            continue
        assert state._raw_dynamics is not None  # (the lean tick took it)
        crba_calls.clear()
        monkeypatch.setattr(pin, "crba", counted_crba)
        first = fast_reduced_dynamics(state) if k % 2 else state.computed_dynamics
        assert first is not None and state._raw_dynamics is None
        assert state.computed_dynamics is first
        assert fast_reduced_dynamics(state) is first
        assert not crba_calls  # read, not computed again
        monkeypatch.setattr(pin, "crba", real_crba)
        again = fast_reduced_dynamics(RobotState(robot, q, u))
        for a, b in zip(first, again, strict=True):
            assert np.array_equal(a, b), k
            assert not a.flags.writeable
            with pytest.raises(ValueError):
                a.flat[0] = 1.0
    assert spy.reduced > 30
