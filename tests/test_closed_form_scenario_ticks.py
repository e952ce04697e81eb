"""The closed form's ticks in the velocity-level scenarios' problem shape.

The scenarios (reach_on_the_move, past_the_pole, steer_and_reach) give the
closed form a constant (nu, nu) metric (:func:`motor_rate_metric`), a
FrameTask, a JointLimitPotential, and MotorVelocityLimit,
MotorAccelerationLimit and JointPositionLimit. These ticks must take the
compiled tick (they took the numpy reference path before: 207 -> 69 us on
reach_on_the_move) and give the reference's command (to rounding: the
kernel's sums are not BLAS's) and its status; and the steady path must be the
base class's path bit for bit.
"""

import numpy as np
import pytest

import wbc.robots
from wbc.constraints import JointPositionLimit
from wbc.controllers import ClosedFormController
from wbc.controllers import _closed_form_kernel as kernel
from wbc.controllers.closed_form import _norms
from wbc.model import RobotState
from wbc.robots.presets import PRESETS, home_configuration
from wbc.scenarios.building_blocks import motor_limits, motor_rate_metric
from wbc.scenarios.posture_potential import PosturePotential
from wbc.simulation.integrators import kinematic_step
from wbc.tasks import FrameTask, JointLimitPotential

DT = 0.01
TICKS = 300


def _problem(preset: str, metric: str = "motor rates"):  # type: ignore[no-untyped-def]
    """A hand line 1.2 m away (the base drives, the limits bind) + the potential."""
    robot = wbc.robots.load(preset)
    q = home_configuration(robot, preset)
    frame = PRESETS[preset].end_effector
    task = FrameTask(robot, frame, axes="position", gain=4.0, priority=0)
    start = RobotState(robot, q).frame_placement(frame).translation.copy()
    goal = start + np.array([1.0, -0.6, 0.3])
    potential = JointLimitPotential(robot, gain=2.0, weight=1e-2, priority=1)
    constraints = [
        *motor_limits(robot, "velocity"),
        JointPositionLimit(robot, margin=0.05),
    ]
    W = motor_rate_metric(robot, q)
    if metric == "diagonal":
        W = np.diag(W)
    return robot, q, task, start, goal, [task, potential], constraints, W


def _same(fast, reference) -> None:  # type: ignore[no-untyped-def]
    """The reference's command (1e-9, relative to its size) and status."""
    (c1, s1), (c2, s2) = fast, reference
    scale = 1.0 + float(np.abs(c2.u).max())
    np.testing.assert_allclose(c1.u, c2.u, rtol=0.0, atol=1e-9 * scale)
    assert (s1.ok, s1.active_constraints) == (s2.ok, s2.active_constraints)
    assert s1.message.split(" by ")[0] == s2.message.split(" by ")[0]
    assert s1.alpha_s == pytest.approx(s2.alpha_s, abs=1e-9)
    r1, r2 = s1.task_residuals, s2.task_residuals
    assert r1.keys() == r2.keys()
    for name in r1:
        assert r1[name] == pytest.approx(r2[name], rel=1e-7, abs=1e-9)


def _spied(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Count the kernel's solved ticks and the alpha_s it found (< 1: bound)."""
    calls = {"solved": 0, "bound": 0, "scaled": 0}
    compiled = kernel.velocity_tick

    def counted(*args):  # type: ignore[no-untyped-def]
        code = compiled(*args)
        alpha = args[0][kernel.OUT]
        calls["solved"] += code == kernel.SOLVED
        calls["bound"] += 0.0 < alpha < 1.0
        calls["scaled"] += alpha == 0.0
        return code

    monkeypatch.setattr(kernel, "velocity_tick", counted)
    return calls


@pytest.mark.parametrize("metric", ("motor rates", "diagonal"))
@pytest.mark.parametrize("preset", ("tiago", "pr2", "twin_steer_ur5"))
def test_the_scenarios_ticks_take_the_compiled_tick_with_the_reference_answer(
    preset: str, metric: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """300 closed-loop ticks: compiled on every tick, the reference's answers.

    The reference is the numpy path (``_fast = False``) on the same states;
    ticks with alpha_s bound by the motor rates must occur.
    """
    robot, q, task, start, goal, tasks, constraints, W = _problem(preset, metric)
    fast = ClosedFormController(level="velocity", metric=W)
    reference = ClosedFormController(level="velocity", metric=W)
    reference._fast = False
    calls = _spied(monkeypatch)
    u = np.zeros(robot.nu)
    for tick in range(TICKS):
        s = min(1.0, tick / 40)
        task.set_target(start + s * (goal - start))
        state = RobotState(robot, q, u)
        a = fast.compute_command(state, tasks, constraints, DT)
        b = reference.compute_command(state, tasks, constraints, DT)
        _same(a, b)
        u = a[0].u
        q = kinematic_step(robot, q, u, DT)
    assert calls["solved"] == TICKS, calls
    assert calls["bound"] + calls["scaled"] > 0, calls


@pytest.mark.parametrize("preset", ("tiago", "pr2"))
def test_the_steady_path_is_the_base_path_bit_for_bit_with_a_metric(
    preset: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The steady path (compute_command straight to the kernel) = the base path.

    Bit for bit and the same status (``_plain = False``: the base class's
    checks and ``_compute``); the steady one calls ``_compute`` rarely.
    """
    robot, q, task, start, goal, tasks, constraints, W = _problem(preset)
    steady = ClosedFormController(level="velocity", metric=W)
    base = ClosedFormController(level="velocity", metric=W)
    base._plain = False
    computed: list[bool] = []
    original = ClosedFormController._compute

    def counted(self, *args):  # type: ignore[no-untyped-def]
        computed.append(self is steady)
        return original(self, *args)

    monkeypatch.setattr(ClosedFormController, "_compute", counted)
    u = np.zeros(robot.nu)
    for tick in range(200):
        task.set_target(start + min(1.0, tick / 100) * (goal - start))
        state = RobotState(robot, q, u)
        c1, s1 = steady.compute_command(state, tasks, constraints, DT)
        c2, s2 = base.compute_command(state, tasks, constraints, DT)
        np.testing.assert_array_equal(c1.u, c2.u)
        assert (s1.ok, s1.message, s1.active_constraints) == (
            s2.ok,
            s2.message,
            s2.active_constraints,
        )
        assert s1.alpha_s == s2.alpha_s
        assert dict(s1.task_residuals) == dict(s2.task_residuals)
        u = c1.u
        q = kinematic_step(robot, q, u, DT)
    assert computed.count(False) == 200
    assert computed.count(True) <= 2, computed.count(True)


def test_the_metric_changes_the_command() -> None:
    """The compiled tick uses the metric: not the identity's command."""
    robot, q, task, start, goal, tasks, constraints, W = _problem("tiago")
    task.set_target(start + 0.1 * (goal - start))
    state = RobotState(robot, q, np.zeros(robot.nu))
    weighted = ClosedFormController(level="velocity", metric=W)
    plain = ClosedFormController(level="velocity")
    a, _ = weighted.compute_command(state, tasks, constraints, DT)
    b, _ = plain.compute_command(state, tasks, constraints, DT)
    assert weighted._plan is not None and weighted._plan.ints[kernel.I_METRIC] == 1
    assert plain._plan is not None and plain._plan.ints[kernel.I_METRIC] == 0
    assert float(np.abs(a.u - b.u).max()) > 1e-3


class _Offset(JointLimitPotential):
    """A feed-forward velocity on top of the gradient term (no row writer)."""

    def compute_reference_velocity(self, state: RobotState) -> np.ndarray:
        return np.linspace(-0.01, 0.02, self.robot.nu)


class _Own(JointLimitPotential):
    """Its own desired velocity (not -K g): the methods, as the reference."""

    def compute_desired_velocity(self, state: RobotState) -> np.ndarray:
        return 0.5 * super().compute_desired_velocity(state) + 0.001


@pytest.mark.parametrize("preset", ("tiago", "pr2"))
def test_the_potentials_term_and_rows_are_their_methods_bit_for_bit(
    preset: str,
) -> None:
    """The gradient term and each potential's residual: its methods' floats.

    A JointLimitPotential (its row writer), a PosturePotential (the
    gradient reused for its rows), one with a feed-forward velocity and one
    with its own desired velocity (their methods): the kernel's gradient sum
    is :math:`\\sum_i K_i S^T\\nabla\\mathcal P_i` as numpy adds it, and each
    residual is :math:`\\|u - b_i\\|` with b_i from compute_desired_velocity.
    """
    robot, q, task, start, goal, _, constraints, W = _problem(preset)
    potentials = [
        JointLimitPotential(robot, gain=2.0, weight=1e-2, name="joints"),
        PosturePotential(robot, robot.arm_positions(q) + 0.3, gain=0.7),
        _Offset(robot, gain=1.5, name="offset"),
        _Own(robot, gain=1.0, name="own"),
    ]
    # the offset one with a row writer (its twin's, without the offset): the
    # writer's b is not its desired velocity, its methods must be used
    twin = JointLimitPotential(robot, gain=1.5, name="offset")
    potentials[2]._velocity_row_writer = twin._velocity_row_writer  # type: ignore[method-assign]
    tasks = [task, *potentials]
    controller = ClosedFormController(level="velocity", metric=W)
    u = np.zeros(robot.nu)
    for tick in range(60):
        task.set_target(start + min(1.0, tick / 40) * (goal - start))
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, constraints, DT)
        plan = controller._plan
        assert plan is not None
        assert [how for how, _, _ in plan.reuse] == [2, 1, 1, 0]
        expected = np.zeros(robot.nu)
        for p in potentials:
            expected += p.gain * p.compute_reduced_gradient(state)
        assert plan.gradient.tobytes() == expected.tobytes()
        residuals = status.task_residuals
        for p in potentials:
            b = p.compute_desired_velocity(state)
            row = [(p.name, p.compute_jacobian(state), b)]
            assert residuals[p.name] == _norms(row, command.u)[0], p.name
        u = command.u
        q = kinematic_step(robot, q, u, DT)
