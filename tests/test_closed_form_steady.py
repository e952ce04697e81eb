"""The closed form's steady path (compute_command straight to the compiled tick).

A steady tick (the plan made for the same robot, tasks and constraints, a
float dt in (0, inf), finite q and u) skips the base class's checks and
``_compute``. The truth is the base class's path on the same controller
(``_plain = False``: checks, ``_compute``, the compiled tick or the
reference path), which must give the same command bit for bit and the same
status, tick by tick on a closed loop; and the base class's own answers for
the ticks that are not steady (bad dt, NaN state).
"""

import math

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.constraints import JointPositionLimit, MotorTorqueLimit, MotorVelocityLimit
from wbc.controllers import ClosedFormController
from wbc.controllers import _closed_form_kernel as kernel
from wbc.controllers.formulation import fast_reduced_dynamics
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics
from wbc.robots.presets import PRESETS, home_configuration
from wbc.tasks import FrameTask, PostureTask

DT = 0.01


def _problem(preset: str, level: str):  # type: ignore[no-untyped-def]
    """A hand target beyond reach (limits active) + posture, at home."""
    robot = wbc.robots.load(preset)
    frame = PRESETS[preset].end_effector
    q = home_configuration(robot, preset)
    goal = RobotState(robot, q).frame_placement(frame).translation + [0.6, -0.4, 0.2]
    tasks = [
        FrameTask(robot, frame, goal, axes="position", gain=3.0),
        PostureTask(robot, robot.arm_positions(q), weight=0.05),
    ]
    constraints: list = [MotorVelocityLimit(robot, scale=0.3)]
    constraints.append(
        JointPositionLimit(robot) if level == "velocity" else MotorTorqueLimit(robot)
    )
    return robot, q, tasks, constraints


def _statuses_equal(a, b) -> None:  # type: ignore[no-untyped-def]
    assert (a.ok, a.message, a.active_constraints) == (
        b.ok,
        b.message,
        b.active_constraints,
    )
    assert a.alpha_s == b.alpha_s
    assert dict(a.task_residuals) == dict(b.task_residuals)


def _step(robot, state, command, level):  # type: ignore[no-untyped-def]
    if level == "velocity":
        u = command.u
    else:
        u = state.u + DT * forward_dynamics(state, command.torque)
    return pin.integrate(robot.model, state.q, state.S @ u * DT), u


@pytest.mark.parametrize("level", ("velocity", "torque"))
@pytest.mark.parametrize("preset", ("tiago", "trike_panda"))
def test_the_steady_path_is_the_base_path_bit_for_bit(
    preset: str, level: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """200 closed-loop ticks: the same command (bit for bit) and status.

    The steady path must run on most ticks (the base path's ``_compute`` not
    called), and the kernel must solve most ticks.
    """
    robot, q, tasks, constraints = _problem(preset, level)
    steady = ClosedFormController(level=level)  # type: ignore[arg-type]
    base = ClosedFormController(level=level)  # type: ignore[arg-type]
    base._plain = False  # every tick through Controller.compute_command
    computed = []
    original = ClosedFormController._compute

    def counted(self, *args):  # type: ignore[no-untyped-def]
        computed.append(self is steady)
        return original(self, *args)

    monkeypatch.setattr(ClosedFormController, "_compute", counted)
    u = np.zeros(robot.nu)
    for _ in range(200):
        state = RobotState(robot, q, u)
        (c1, s1) = steady.compute_command(state, tasks, constraints, DT)
        (c2, s2) = base.compute_command(state, tasks, constraints, DT)
        for name in ("u", "u_dot", "torque"):
            a, b = getattr(c1, name), getattr(c2, name)
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)
        _statuses_equal(s1, s2)
        assert s1.solve_time > 0.0
        q, u = _step(robot, state, c1, level)
    assert computed.count(False) == 200  # the base path: every tick
    assert computed.count(True) < 40, computed.count(True)  # steady: rarely


def test_a_subclass_that_overrides_compute_is_called_every_tick() -> None:
    """The steady path skips _compute: not for a subclass that overrides it."""
    calls = []

    class Counting(ClosedFormController):
        def _compute(self, state, tasks, constraints, dt):  # type: ignore[no-untyped-def]
            calls.append(dt)
            return super()._compute(state, tasks, constraints, dt)

    robot, q, tasks, constraints = _problem("tiago", "velocity")
    controller, plain = Counting(), ClosedFormController()
    state = RobotState(robot, q, np.zeros(robot.nu))
    for _ in range(5):
        command, _ = controller.compute_command(state, tasks, constraints, DT)
        expected, _ = plain.compute_command(state, tasks, constraints, DT)
        np.testing.assert_array_equal(command.u, expected.u)
    assert len(calls) == 5
    assert not Counting()._plain and plain._plain


@pytest.mark.parametrize("level", ("velocity", "torque"))
def test_ticks_that_are_not_steady_get_the_base_class_answer(level: str) -> None:
    """A bad dt, a NaN q or u after steady ticks: the base class's safe command."""
    robot, q, tasks, constraints = _problem("tiago", level)
    controller = ClosedFormController(level=level)  # type: ignore[arg-type]
    u = np.zeros(robot.nu)
    for _ in range(3):  # the plan made
        controller.compute_command(RobotState(robot, q, u), tasks, constraints, DT)
    bad_q, bad_u = q.copy(), u.copy()
    bad_q[0], bad_u[-1] = np.nan, np.inf
    for state, dt, words in (
        (RobotState(robot, q, u), 0.0, "dt must be finite"),
        (RobotState(robot, q, u), math.inf, "dt must be finite"),
        (RobotState(robot, q, u), 1, ""),  # an int dt: base path, solved
        (RobotState(robot, bad_q, u), DT, "non-finite configuration q"),
        (RobotState(robot, q, bad_u), DT, "non-finite velocity u"),
    ):
        command, status = controller.compute_command(state, tasks, constraints, dt)
        assert np.isfinite(command.u).all()
        if words:
            assert not status.ok and words in status.message, status.message
        else:
            assert "dt" not in status.message


@pytest.mark.parametrize(
    "level, name",
    (
        ("velocity", "velocity_tick"),
        ("torque", "reduced_torque_tick"),  # constraints that never read dynamics
        ("torque", "torque_tick"),  # + a torque-aware joint damper: dynamics first
    ),
)
def test_a_handed_over_tick_runs_the_kernel_once(
    level: str, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ticks the kernel declines (made so every third tick): one call each.

    Such a tick is the reference path's (numpy, no kernel): the same command
    as a controller without the compiled tick; the others are solved. At
    torque level the kernel reduces the dynamics itself
    (``reduced_torque_tick``) unless a constraint may read them; what it
    reduced is what the reference path then reads.
    """
    robot, q, tasks, constraints = _problem("tiago", level)
    if name == "torque_tick":
        constraints.append(JointPositionLimit(robot, torque_aware=True))
    controller = ClosedFormController(level=level)  # type: ignore[arg-type]
    reference = ClosedFormController(level=level)  # type: ignore[arg-type]
    reference._fast = reference._fast_torque = False
    compiled = getattr(kernel, name)
    calls: list[int] = []

    def declining(*args):  # type: ignore[no-untyped-def]
        code = compiled(*args)
        calls.append(code)
        return kernel.NOT_FINITE if len(calls) % 3 == 0 else code

    monkeypatch.setattr(kernel, name, declining)
    u = np.zeros(robot.nu)
    for tick in range(30):
        state = RobotState(robot, q, u)
        before = len(calls)
        c1, s1 = controller.compute_command(state, tasks, constraints, DT)
        if level == "torque":  # what it kept: fast_reduced_dynamics' floats
            stored = state.computed_dynamics
            assert stored is not None
            fresh = fast_reduced_dynamics(RobotState(robot, q, u))
            for a, b in zip(stored, fresh, strict=True):
                np.testing.assert_array_equal(a, b)
        c2, s2 = reference.compute_command(state, tasks, constraints, DT)
        assert len(calls) == before + 1, tick
        if len(calls) % 3 == 0:  # the reference path's command, bit for bit
            np.testing.assert_array_equal(c1.u, c2.u)
            _statuses_equal(s1, s2)
        else:
            np.testing.assert_allclose(c1.u, c2.u, rtol=0, atol=1e-9)
        q, u = _step(robot, state, c1, level)
    assert calls.count(kernel.SOLVED) == 30


def test_the_known_status_is_the_generic_status() -> None:
    """_known_status == _status for blocks whose excess the kernel found.

    Every combination of one or two blocks (names equal or not), each row
    inactive, active or violated: the same ok, message and active names.
    """
    from wbc.constraints.constraint import Bounds
    from wbc.controllers import closed_form

    robot = wbc.robots.load("tiago")
    motor, joint = MotorVelocityLimit(robot), JointPositionLimit(robot)
    twin = JointPositionLimit(robot, name=motor.name)  # a repeated name
    empty = Bounds(np.zeros((1, robot.nu)), np.zeros(1), np.zeros(1))
    levels = (-1.0, -1e-8, 0.0, 1e-3)  # inactive, active, active, violated
    x, checked = np.zeros(robot.nu), 0
    for pair in ((motor,), (motor, joint), (joint, motor), (motor, twin)):
        for first in levels:
            for second in levels[: 4 if len(pair) == 2 else 1]:
                values = [0.5, first, second, -np.inf]
                blocks: list = [(c, empty) for c in pair]
                slots = [1, 2][: len(pair)]
                a = closed_form._known_status(blocks, slots, values, dict)
                b = closed_form._status(
                    blocks, slots, values, x, None, x, DT, 0.5, dict, past=False
                )
                assert (a.ok, a.message, a.active_constraints, a.alpha_s) == (
                    b.ok,
                    b.message,
                    b.active_constraints,
                    b.alpha_s,
                )
                checked += 1
    assert checked == 4 + 3 * 16
