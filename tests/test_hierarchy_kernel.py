"""The hierarchy's compiled pieces: fixed signatures, reused arrays, odd inputs.

1. Every compiled function has the one signature it declares (compiled or
   loaded on import): ticks on several robots, levels and structures never
   add one (a tick that compiled would take seconds).
2. The level arrays are reused tick after tick: a controller copied by
   pickle gives the same commands as the original (its copies would
   otherwise be views of nothing), and a status read a tick late is still
   its own tick's (tests/test_hierarchy_reference.py).
3. Rows that are not C-contiguous float64 give the same solution as the
   same rows in C order.
"""

import pickle
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from test_controllers import DT, aggressive_case
from test_hierarchy_reference import fake_formulation, tiago_problem

import wbc.robots
from wbc.constraints import JointPositionLimit, MotorTorqueLimit, MotorVelocityLimit
from wbc.controllers import HierarchicalQPController, _hierarchy_kernel
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics

DECLARED = {
    "polish": _hierarchy_kernel.POLISH_SIGNATURE,
    "_rows_qr": _hierarchy_kernel.ROWS_QR_SIGNATURE,
    "_ridge": _hierarchy_kernel.RIDGE_SIGNATURE,
    "_jacobi_eigh": _hierarchy_kernel.EIGH_SIGNATURE,
    "_gram_svd": _hierarchy_kernel.GRAM_SVD_SIGNATURE,
    "_advance": _hierarchy_kernel.ADVANCE_SIGNATURE,
    "_working_set_kkt": _hierarchy_kernel.KKT_SIGNATURE,
    "level_step": _hierarchy_kernel.LEVEL_STEP_SIGNATURE,
    "first_level_step": _hierarchy_kernel.FIRST_LEVEL_STEP_SIGNATURE,
    "level_factors": _hierarchy_kernel.LEVEL_FACTORS_SIGNATURE,
    "hierarchy_tick": _hierarchy_kernel.HIERARCHY_SIGNATURE,
    "_clearly_missed": _hierarchy_kernel.CLEARLY_MISSED_SIGNATURE,
}


def dispatchers():
    """Every numba dispatcher of the kernel module, by name."""
    return {
        name: value
        for name, value in vars(_hierarchy_kernel).items()
        if hasattr(value, "signatures") and hasattr(value, "py_func")
    }


def signatures():
    return {name: list(d.signatures) for name, d in dispatchers().items()}


def circle_loop(robot, n_levels, level, ticks):
    """The benchmark's closed loop (tool on a circle, limits active)."""
    q0, center, frame, tasks, constraints = tiago_problem(robot, n_levels, level)
    controller = HierarchicalQPController(level=level)
    q, u = q0.copy(), np.zeros(robot.nu)
    dt = 1e-3
    for k in range(ticks):
        w = 2.0 * np.pi * k * dt
        frame.set_target(center + 0.1 * np.array([0.0, np.cos(w) - 1.0, np.sin(w)]))
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, constraints, dt)
        assert status.ok, status.message
        if level == "velocity":
            u = np.asarray(command.u)
        else:
            u = u + dt * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)


def test_every_compiled_function_has_its_declared_signature_only():
    found = dispatchers()
    assert set(found) == set(DECLARED)
    for name, dispatcher in found.items():
        assert len(dispatcher.signatures) == 1, name
        declared = DECLARED[name]
        assert dispatcher.signatures[0] == declared.args, name
        assert dispatcher.nopython_signatures[0].return_type == declared.return_type


@pytest.mark.parametrize("preset", ["tiago", "pr2", "trike_panda"])
def test_no_tick_compiles(preset):
    """Ticks of 2 and 3 levels at both levels add no signature."""
    before = signatures()
    robot = wbc.robots.load(preset)
    for n_levels in (2, 3):
        for level in ("velocity", "torque"):
            circle_loop(robot, n_levels, level, 60)
    assert signatures() == before


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_no_tick_compiles_on_aggressive_cases(robot, rng, level):
    before = signatures()
    controller = HierarchicalQPController(level=level)
    constraints = [MotorVelocityLimit(robot), JointPositionLimit(robot)]
    if level == "torque":
        constraints = [MotorTorqueLimit(robot, scale=0.5), MotorVelocityLimit(robot)]
    for _ in range(20):
        state, tasks = aggressive_case(robot, rng)
        tasks[2].priority = 1  # two tasks on one level (their rows concatenated)
        controller.compute_command(state, tasks, constraints, DT)
    assert signatures() == before


def test_a_pickled_controller_gives_the_same_commands():
    robot = wbc.robots.load("tiago")
    q0, center, frame, tasks, constraints = tiago_problem(robot, 3, "velocity")
    controller = HierarchicalQPController()
    q, u = q0.copy(), np.zeros(robot.nu)
    copy = None
    for k in range(40):
        w = 2.0 * np.pi * k * 1e-2
        frame.set_target(center + 0.1 * np.array([0.0, np.cos(w) - 1.0, np.sin(w)]))
        state = RobotState(robot, q, u)
        command, _ = controller.compute_command(state, tasks, constraints, 1e-2)
        if copy is None:
            copy = pickle.loads(pickle.dumps(controller))
        else:
            copied, _ = copy.compute_command(state, tasks, constraints, 1e-2)
            np.testing.assert_array_equal(copied.u, command.u)
        u = np.asarray(command.u)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * 1e-2)


def test_rows_in_fortran_order_give_the_same_solution(rng):
    in_c, in_fortran = HierarchicalQPController(), HierarchicalQPController()
    binding = 0
    for _ in range(20):
        n = int(rng.integers(4, 11))
        f = fake_formulation(rng, n, [2, 2, 3])
        m = 2 * n
        C = rng.normal(size=(m, n))
        x_in = 0.1 * rng.normal(size=n)
        lower, upper = C @ x_in - 0.05, C @ x_in + 0.05
        problem = in_c._prepare(f)
        z_free = in_c._free_z(f, problem)
        binding += not ((C @ z_free <= upper).all() and (C @ z_free >= lower).all())
        expected, _ = in_c._solve_z(f, problem, C, lower, upper)
        for t in f.tasks:  # the same values, in Fortran order
            t.jacobian = np.asfortranarray(t.jacobian)
            t.weight = t.weight[::-1].copy()[::-1]  # a negative stride
        problem = in_fortran._prepare(f)
        z, _ = in_fortran._solve_z(f, problem, np.asfortranarray(C), lower, upper)
        np.testing.assert_array_equal(z, expected)
    assert binding > 10  # the rows bind: the level steps run


def test_a_level_without_rows_matches_the_numpy_code(rng, monkeypatch):
    """A task with no rows (the compiled path runs that level in numpy)."""
    for _ in range(20):
        n = int(rng.integers(4, 11))
        f = fake_formulation(rng, n, [2, 1, 3])
        empty = f.tasks[1]
        empty.jacobian, empty.b, empty.weight = (
            np.zeros((0, n)),
            np.zeros(0),
            np.zeros(0),
        )
        C = rng.normal(size=(2 * n, n))
        x_in = 0.1 * rng.normal(size=n)
        lower, upper = C @ x_in - 0.05, C @ x_in + 0.05
        results = []
        for enabled in (True, False):
            monkeypatch.setattr(_hierarchy_kernel, "ENABLED", enabled)
            controller = HierarchicalQPController()
            problem = controller._prepare(f)
            z, failures = controller._solve_z(f, problem, C, lower, upper)
            assert not failures
            alpha = controller._alpha(f, problem, C, lower, upper)()
            results.append((z, alpha))
        (z, alpha), (z_numpy, alpha_numpy) = results
        np.testing.assert_allclose(z, z_numpy, rtol=0.0, atol=1e-10)
        assert abs(alpha - alpha_numpy) <= 1e-9


@pytest.mark.parametrize("enabled", [True, False])
def test_rows_of_the_wrong_size_raise(rng, monkeypatch, enabled):
    """A Jacobian wider than z, or (compiled) a weight per row missing: an
    error (the controller brakes on it), never a write past the level's
    arrays. (The numpy code broadcasts a single weight.)"""
    monkeypatch.setattr(_hierarchy_kernel, "ENABLED", enabled)
    n = 6
    for change in ("wide", "weight") if enabled else ("wide",):
        f = fake_formulation(rng, n, [2, 3])
        task = f.tasks[0]
        if change == "wide":
            task.jacobian = rng.normal(size=(2, n + 2))
        else:
            task.weight = task.weight[:1].copy()
        with pytest.raises(ValueError):
            HierarchicalQPController()._prepare(f)


@pytest.mark.parametrize("damping", [0.0, 0.05])
def test_the_fused_call_gives_the_levels_calls_solution_bit_for_bit(rng, damping):
    """hierarchy_tick (every level's factors and the levels it solves, one
    call) against the same controller's call per level (_prepare_levels and
    the level loop), on drifting rows that bind, tick after tick (the working
    sets the next ticks start from come from the same solves). Damped levels
    take the fused steps, undamped ones the steps after the free z."""
    for _ in range(8):
        n = int(rng.integers(5, 11))
        level_rows = [int(rng.integers(1, max(2, n // 2))) for _ in range(3)]
        f = fake_formulation(rng, n, level_rows)
        if damping and rng.uniform() < 0.5:
            f.tasks[0].jacobian[-1] = 1e-3 * f.tasks[0].jacobian[0]  # damped
        m = 2 * n
        C = rng.normal(size=(m, n))
        x_in = 0.1 * rng.normal(size=n)
        fused = HierarchicalQPController(damping=damping)
        per_level = HierarchicalQPController(damping=damping)
        solved = 0
        for _tick in range(30):
            for t in f.tasks:  # the targets drift, the rows stay
                t.b = t.b + 0.02 * rng.normal(size=t.b.shape[0])
            lower, upper = C @ x_in - 0.05, C @ x_in + 0.05
            f.rows = SimpleNamespace(C=C, lower=lower, upper=upper)
            problem = fused._prepare(f)
            z, failures = fused._solve_z(f, problem, C, lower, upper)
            solved += problem.fused is not None or problem.steps is not None
            reference = per_level._prepare_levels(f, per_level._level_rows(f))
            expected, expected_failures = per_level._solve_z(
                f, reference, C, lower, upper
            )
            np.testing.assert_array_equal(z, expected)
            assert failures == expected_failures
            np.testing.assert_array_equal(problem.z_free, reference.z_free)
            assert problem.damped_above_last == reference.damped_above_last
        assert solved


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_steps_when_the_free_z_clearly_misses_a_row_give_the_same_ticks(level):
    """No level above the last damped (two levels): the fused call solves the
    levels itself when the unconstrained hierarchy's z misses a row by far
    (``out[1]`` 2); commands and status must be those of the controller that
    computes the free z in numpy, checks it and then calls the steps (the
    path the fused call skips: ``_missed_steps`` 3), bit for bit."""
    robot = wbc.robots.load("tiago")
    q0, center, frame, tasks, constraints = tiago_problem(robot, 2, level)
    fused, plain = (
        HierarchicalQPController(level=level),
        HierarchicalQPController(level=level),
    )
    plain._missed_steps = 3
    q, u = q0.copy(), np.zeros(robot.nu)
    dt = 1e-3
    missed = 0
    for k in range(300):
        w = 2.0 * np.pi * k * dt
        frame.set_target(center + 0.1 * np.array([0.0, np.cos(w) - 1.0, np.sin(w)]))
        state = RobotState(robot, q, u)
        command, status = fused.compute_command(state, tasks, constraints, dt)
        expected, expected_status = plain.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        np.testing.assert_array_equal(command.u, expected.u)
        if level == "torque":
            np.testing.assert_array_equal(command.torque, expected.torque)
        assert status.active_constraints == expected_status.active_constraints
        assert status.alpha_s == expected_status.alpha_s
        assert status.message == expected_status.message
        plan, plain_plan = fused._plan, plain._plan
        assert plan is not None and plain_plan is not None
        missed += int(plan.out[1]) == 2
        assert int(plain_plan.out[1]) != 2
        if level == "velocity":
            u = np.asarray(command.u)
        else:
            u = u + dt * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    assert missed > 100  # the limits bind: the free z misses them
