"""The closed form's compiled velocity tick against its reference path.

The reference is the numpy path of ``ClosedFormController._compute`` (the
paper's eq. 18 with the limits' stages, itself tested against independent
truths in test_controllers*.py and test_closed_form_limits.py). Both get the
same states, from the soak's random missions: reachable and unreachable
targets, random weights and gains, joints at and past their limits,
obstacles, acceleration limits, mode switches, singular arms.
"""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import wbc.robots
from wbc.controllers import ClosedFormController
from wbc.controllers import _closed_form_kernel as kernel
from wbc.model import RobotState
from wbc.robots.presets import PRESETS, home_configuration
from wbc.simulation.integrators import kinematic_step
from wbc.tasks import PostureTask
from wbc.tasks.potential import Potential

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"
DT = 0.01


def _out(args: tuple) -> np.ndarray:
    """The out slots of kernel.velocity_tick's workspace (its first argument)."""
    return args[0][kernel.OUT : kernel.OUT + 4]


def _soak():
    spec = importlib.util.spec_from_file_location("soak", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["soak"] = module
    spec.loader.exec_module(module)
    return module


def _with_arm(robot, q: np.ndarray, arm: np.ndarray) -> np.ndarray:
    """q with the arm joints at ``arm`` (continuous joints as cos, sin)."""
    q = q.copy()
    for value, joint in zip(arm, robot.arm_joint_ids, strict=True):
        i, nq = robot.model.joints[joint].idx_q, robot.model.joints[joint].nq
        if nq == 1:
            q[i] = value
        else:
            q[i], q[i + 1] = math.cos(value), math.sin(value)
    return q


def _reference() -> ClosedFormController:
    controller = ClosedFormController(level="velocity")
    controller._fast = False  # the numpy path of _compute
    return controller


def _same(fast, reference) -> None:
    """Same command (velocity: u; torque: Γ and u̇) and the same status."""
    (c1, s1), (c2, s2) = fast, reference
    if c2.torque is None:
        scale = 1.0 + float(np.abs(c2.u).max())
        np.testing.assert_allclose(c1.u, c2.u, rtol=0.0, atol=1e-9 * scale)
        rel, abs_ = 1e-7, 1e-9  # of the residuals
    else:
        scale = 1.0 + float(np.abs(c2.torque).max())
        np.testing.assert_allclose(c1.torque, c2.torque, rtol=0.0, atol=1e-9 * scale)
        np.testing.assert_allclose(c1.u_dot, c2.u_dot, rtol=0.0, atol=1e-7 * scale)
        rel, abs_ = 1e-6, 1e-8
    assert (s1.ok, s1.active_constraints) == (s2.ok, s2.active_constraints)
    assert s1.message.split(" by ")[0] == s2.message.split(" by ")[0]
    assert s1.alpha_s == pytest.approx(s2.alpha_s, abs=1e-9)
    r1, r2 = s1.task_residuals, s2.task_residuals
    assert r1.keys() == r2.keys()
    for name in r1:
        assert r1[name] == pytest.approx(r2[name], rel=rel, abs=abs_)


@pytest.mark.parametrize("preset", wbc.robots.names())
def test_the_compiled_tick_gives_the_reference_command_and_status(
    preset: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """800 ticks of a random mission: same command (1e-9) and same status.

    The kernel must run on nearly every tick (not in the SVD branch), and
    ticks with the task term scaled must occur.
    """
    soak = _soak()
    robot = wbc.robots.load(preset)
    rng = np.random.default_rng(3)
    mission = soak.RandomMission(robot, PRESETS[preset].end_effector, rng)
    fast, reference = ClosedFormController(level="velocity"), _reference()
    calls = {"kernel": 0, "scaled": 0}
    compiled = kernel.velocity_tick

    def counted(*args):  # type: ignore[no-untyped-def]
        code = compiled(*args)
        calls["kernel"] += code == kernel.SOLVED
        calls["scaled"] += _out(args)[0] == 0.0
        return code

    monkeypatch.setattr(kernel, "velocity_tick", counted)
    q, u = home_configuration(robot, preset), np.zeros(robot.nu)
    lower, upper = robot.arm_position_limits
    beyond = np.where(np.isfinite(upper), upper + 0.5, robot.arm_positions(q) + 1.0)
    constraints, tasks = [], []
    for tick in range(800):
        state = RobotState(robot, q, u)
        if tick % 100 == 0:
            mission.switch(state)
            constraints = soak.constraints_for(
                robot, "velocity", mission.obstacle, PRESETS[preset].end_effector
            )
            tasks = list(mission.tasks)
            mode = tick // 100
            if mode % 2 == 0:  # no potentials
                tasks = [t for t in tasks if not isinstance(t, Potential)]
            if mode % 4 == 0:  # the arm driven past its limits: clamped
                tasks = [PostureTask(robot, beyond, gain=10.0)]
        a = fast.compute_command(state, tasks, constraints, DT)
        b = reference.compute_command(state, tasks, constraints, DT)
        _same(a, b)
        u = a[0].u
        q = kinematic_step(robot, q, u, DT)
    assert calls["kernel"] >= 700, calls
    assert calls["scaled"] > 0, calls


@pytest.mark.parametrize("preset", ("tiago", "pr2", "car_panda"))
def test_joints_at_their_limits_are_clamped_alike(
    preset: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every arm joint 1e-3 from a limit, driven past it: the dampers bind."""
    robot = wbc.robots.load(preset)
    soak = _soak()
    frame = PRESETS[preset].end_effector
    rng = np.random.default_rng(5)
    lower, upper = robot.arm_position_limits
    limited = np.isfinite(lower) & np.isfinite(upper)
    clamped = []
    compiled = kernel.velocity_tick

    def spy(*args):  # type: ignore[no-untyped-def]
        code = compiled(*args)
        clamped.append(_out(args)[1] > -1e-9)  # a joint row at its bound
        return code

    monkeypatch.setattr(kernel, "velocity_tick", spy)
    q0 = home_configuration(robot, preset)
    for _ in range(10):
        side = rng.random(robot.n_arm) < 0.5
        arm = np.where(side, upper - 1e-3, lower + 1e-3)
        arm = np.where(limited, arm, robot.arm_positions(q0))
        q = _with_arm(robot, q0, arm)
        u = 0.2 * rng.normal(size=robot.nu)
        state = RobotState(robot, q, u)
        beyond = np.where(side, upper + 0.5, lower - 0.5)
        beyond = np.where(limited, beyond, arm)
        tasks = [PostureTask(robot, beyond, gain=10.0)]
        constraints = soak.constraints_for(robot, "velocity", None, frame)
        _same(
            ClosedFormController(level="velocity").compute_command(
                state, tasks, constraints, DT
            ),
            _reference().compute_command(state, tasks, constraints, DT),
        )
    assert sum(clamped) >= 8, clamped


def test_a_singular_arm_takes_the_damped_branch_in_both(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Rank-deficient rows (σ_min = 0): λ² > 0 in the kernel, the same command.

    The same position task twice: its rows are dependent, as at an arm's
    singularity, and the Gram matrix is singular.
    """
    from wbc.tasks import FrameTask

    robot = wbc.robots.load("tiago")
    q = home_configuration(robot, "tiago")
    state = RobotState(robot, q, np.zeros(robot.nu))
    frame = PRESETS["tiago"].end_effector
    far = state.frame_placement(frame).translation + np.array([2.0, 0.0, 0.5])
    tasks = [FrameTask(robot, frame, far, axes="position", gain=5.0) for _ in "ab"]
    gram_lowest = []
    compiled = kernel.velocity_tick

    def spy(*args):  # type: ignore[no-untyped-def]
        code = compiled(*args)
        gram_lowest.append(float(np.linalg.eigvalsh(fast._plan.gram)[0]))
        return code

    monkeypatch.setattr(kernel, "velocity_tick", spy)
    fast, reference = ClosedFormController(level="velocity"), _reference()
    _same(
        fast.compute_command(state, tasks, [], DT),
        reference.compute_command(state, tasks, [], DT),
    )
    assert gram_lowest, "the kernel did not run"
    assert gram_lowest[0] < 0.02**2  # sigma_min below the threshold: damped


@pytest.mark.parametrize("project_gradient", (True, False))
def test_the_potentials_term_is_the_reference_one(
    project_gradient: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """c_red = P c_0 and α_s (§IV.B) in the kernel: the reference's, 30 states."""
    from wbc.constraints import JointPositionLimit, MotorVelocityLimit
    from wbc.tasks import FrameTask, JointLimitPotential

    robot = wbc.robots.load("tiago")
    frame = PRESETS["tiago"].end_effector
    rng = np.random.default_rng(2)
    ran = []
    compiled = kernel.velocity_tick

    def spy(*args):  # type: ignore[no-untyped-def]
        ran.append(int(args[1][kernel.I_N_PROJECT]))
        return compiled(*args)

    monkeypatch.setattr(kernel, "velocity_tick", spy)
    alphas = []
    for _ in range(30):
        q = robot.random_configuration(rng)
        state = RobotState(robot, q, 0.2 * rng.normal(size=robot.nu))
        goal = state.frame_placement(frame).translation + 0.1 * rng.normal(size=3)
        tasks = [
            FrameTask(robot, frame, goal, axes="position", gain=2.0),
            JointLimitPotential(robot, gain=float(rng.uniform(1.0, 30.0))),
        ]
        constraints = [MotorVelocityLimit(robot, scale=0.5), JointPositionLimit(robot)]
        fast = ClosedFormController(project_gradient=project_gradient)
        reference = ClosedFormController(project_gradient=project_gradient)
        reference._fast = False
        a = fast.compute_command(state, tasks, constraints, DT)
        _same(a, reference.compute_command(state, tasks, constraints, DT))
        alphas.append(a[1].alpha_s)
    assert ran == [2 if project_gradient else 1] * 30
    assert any(0.0 < x < 1.0 for x in alphas), alphas  # α_s bound by a row


@pytest.mark.parametrize("preset", wbc.robots.names())
def test_the_compiled_torque_tick_gives_the_reference_command_and_status(
    preset: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """600 torque-level ticks of a random mission: same torques, same status.

    The soak's torque-level constraints (torque, velocity with pivot and
    end-of-tick rows, dampers, accelerations, obstacles, the mobility bound);
    the kernel takes the ticks where stage 1 keeps every row, the numpy path
    the others (stages 2 and 3; on most presets both occur).
    """
    import pinocchio as pin

    from wbc.model.dynamics import forward_dynamics

    soak = _soak()
    robot = wbc.robots.load(preset)
    rng = np.random.default_rng(4)
    frame = PRESETS[preset].end_effector
    mission = soak.RandomMission(robot, frame, rng)
    fast, reference = (
        ClosedFormController(level="torque"),
        ClosedFormController(level="torque"),
    )
    reference._fast_torque = False
    codes: list[int] = []

    def counted(compiled):  # type: ignore[no-untyped-def]
        def run(*args):  # type: ignore[no-untyped-def]
            code = compiled(*args)
            codes.append(code)
            return code

        return run

    for name in ("torque_tick", "reduced_torque_tick"):  # (see _torque_tick)
        monkeypatch.setattr(kernel, name, counted(getattr(kernel, name)))
    q, u = home_configuration(robot, preset), np.zeros(robot.nu)
    constraints: list = []
    for tick in range(600):
        state = RobotState(robot, q, u)
        if tick % 100 == 0:
            mission.switch(state)
            constraints = soak.constraints_for(
                robot, "torque", mission.obstacle, frame, end_of_tick=True
            )
        (c1, s1), (c2, s2) = (
            fast.compute_command(state, mission.tasks, constraints, DT),
            reference.compute_command(state, mission.tasks, constraints, DT),
        )
        _same((c1, s1), (c2, s2))
        u = u + DT * forward_dynamics(state, c1.torque)
        q = pin.integrate(robot.model, q, state.S @ u * DT)
    assert codes.count(kernel.SOLVED) >= 200, codes
