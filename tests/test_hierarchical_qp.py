"""HierarchicalQPController: level solvers, degenerate levels, PR2 (issues 6 and 7)."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers
from test_controllers import DT, aggressive_case

import wbc.robots
from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.controllers import HierarchicalQPController
from wbc.controllers.hierarchical_qp import dual_active_set, projection_active_set
from wbc.model import RobotState
from wbc.robots.presets import home_configuration
from wbc.tasks import FrameTask, PlatformTask, PostureTask

LIMITS_TOL = 1e-7  # [rad/s, N m] what the controllers promise
SOAK = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"


def projection_problem(rng, n, m):
    """min 1/2 |y|^2 + q^T y, G y <= h, with y0 strictly feasible."""
    q = 3.0 * rng.normal(size=n)
    G = rng.normal(size=(m, n)) * rng.uniform(0.1, 100.0, (m, 1))  # badly scaled
    y0 = rng.normal(size=n)
    h = G @ y0 + rng.uniform(0.0, 1.0, m) * np.linalg.norm(G, axis=1)
    return q, G, h, y0


def reference(q, G, h):
    """The same QP by daqp (an independent dual active-set code)."""
    norms = np.linalg.norm(G, axis=1)
    problem = qpsolvers.Problem(np.eye(q.shape[0]), q, G / norms[:, None], h / norms)
    solution = qpsolvers.solve_problem(problem, solver="daqp")
    assert solution.found
    return solution.x


@pytest.mark.skipif("daqp" not in qpsolvers.available_solvers, reason="no daqp")
def test_level_solvers_find_the_projection_daqp_finds(rng):
    for _ in range(40):
        n = int(rng.integers(2, 20))
        q, G, h, y0 = projection_problem(rng, n, int(rng.integers(1, 3 * n)))
        expected = reference(q, G, h)
        y = dual_active_set(q, G, h)
        assert y is not None
        np.testing.assert_allclose(y, expected, atol=1e-8)
        y, working = projection_active_set(q, G, h, y0)
        np.testing.assert_allclose(y, expected, atol=1e-8)
        # the working set, tried first on a nearby problem, gives its optimum
        q2 = q + 1e-3 * rng.normal(size=n)
        y2, _ = projection_active_set(q2, G, h, y0, working)
        np.testing.assert_allclose(y2, reference(q2, G, h), atol=1e-8)


def test_dual_active_set_reports_rows_without_a_common_point():
    G = np.array([[1.0, 0.0], [-1.0, 0.0]])
    h = np.array([-1.0, -1.0])  # x <= -1 and x >= 1
    assert dual_active_set(np.zeros(2), G, h) is None


def test_a_level_fixed_by_the_higher_ones_changes_nothing(robot, rng):
    """A copy of the top task one level down is rank 0 there: same command."""
    controller = HierarchicalQPController()
    reference_controller = HierarchicalQPController()
    constraints = [
        MotorVelocityLimit(robot, scale=0.5),
        JointPositionLimit(robot),
        MotorAccelerationLimit(robot, 100.0),
    ]
    for _ in range(20):
        state, (task, posture, potential) = aggressive_case(robot, rng)
        copy = FrameTask(
            robot,
            "ee",
            np.array(task.target.translation),
            axes="position",
            gain=task.gain,
            priority=1,
            name="copy",
        )
        posture.priority = potential.priority = 2
        tasks = [task, posture, potential]
        expected, status = reference_controller.compute_command(
            state, tasks, constraints, DT
        )
        command, with_copy = controller.compute_command(
            state, [task, copy, posture, potential], constraints, DT
        )
        assert status.ok and with_copy.ok, with_copy.message
        np.testing.assert_allclose(command.u, expected.u, atol=1e-7)


def pr2_stack(robot, state, rng, ee):
    """Three levels: hand position, platform pose, a posture."""
    hand = FrameTask(
        robot,
        ee,
        state.frame_placement(ee).translation + 0.5 * rng.normal(size=3),
        axes="position",
        gain=rng.uniform(1.0, 10.0),
        priority=0,
        name="hand",
    )
    x, y, theta = state.platform_pose
    platform = PlatformTask(
        robot,
        [x + rng.normal(), y + rng.normal(), theta + rng.normal()],
        gain=rng.uniform(0.5, 2.0),
        priority=1,
        name="platform",
    )
    posture = PostureTask(
        robot,
        target=robot.arm_positions(robot.random_configuration(rng)),
        gain=rng.uniform(0.5, 2.0),
        weight=rng.uniform(0.01, 1.0),
        priority=2,
        name="posture",
    )
    return [hand, platform, posture]


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_pr2_stacks_hold_the_limits_and_the_hierarchy(rng, level):
    robot = wbc.robots.load("pr2")
    ee = wbc.robots.PRESETS["pr2"].end_effector
    controller = HierarchicalQPController(level=level)
    a_max = 15.0 * robot.motor_velocity_limit  # [rad/s^2] as in the soak
    constraints = [MotorVelocityLimit(robot, scale=0.3)]
    if level == "velocity":
        constraints += [
            JointPositionLimit(robot, gain=10.0),
            MotorAccelerationLimit(robot, a_max),
        ]
    else:  # (joint dampers may need more than the rated torques)
        constraints.append(MotorTorqueLimit(robot))
    tested = 0
    for _ in range(12):
        v = np.zeros(robot.model.nv)
        v[robot.idx_v_arm] = 0.1 * rng.normal(size=robot.n_arm)  # [rad]
        v[robot.idx_v_platform] = rng.normal(size=3)
        q = pin.integrate(robot.model, home_configuration(robot), v)
        lo, hi = robot.arm_position_limits
        q_m = robot.arm_positions(q)
        if np.any(q_m < lo + 0.05) or np.any(q_m > hi - 0.05):
            continue  # a joint past its limit: the damper rows may conflict
        tested += 1
        state = RobotState(robot, q, np.zeros(robot.nu))  # at rest: feasible
        tasks = pr2_stack(robot, state, rng, ee)
        command, full = controller.compute_command(state, tasks, constraints, DT)
        assert full.ok, full.message
        rates = state.motor_rate_map @ command.u
        assert np.all(np.abs(rates) <= constraints[0].rate_max + LIMITS_TOL)
        if command.torque is not None:
            assert np.all(
                np.abs(command.torque) <= robot.motor_torque_limit + LIMITS_TOL
            )
        for depth in (1, 2):
            _, partial = controller.compute_command(
                state, tasks[:depth], constraints, DT
            )
            name = tasks[depth - 1].name
            # to the backend's tolerance, relative to residuals of ~1 here
            bound = partial.task_residuals[name] * (1.0 + 1e-7) + 1e-8
            assert full.task_residuals[name] <= bound
    assert tested >= 4


def load_soak():
    spec = importlib.util.spec_from_file_location("soak", SOAK)
    module = importlib.util.module_from_spec(spec)
    sys.modules["soak"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_pr2_soak_never_brakes_on_a_backend_error(level):
    """The soak (seed 42) braked from tick 1176 on with proxqp points beyond a row."""
    result = load_soak().soak("pr2", "hierarchical_qp", level, 1300, seed=42)
    assert result.exceptions == result.non_finite == 0
    assert result.motor_excess == result.joint_crossings == 0
    brakes = {c: n for c, n in result.causes.items() if c.startswith("QPBackendError")}
    assert not brakes, brakes


def slab_rows(f, rng, gap):
    """Random rows on z plus a slab a^T z in [b + gap, b] of a small-norm row.

    The slab's two rows (norm 1e-2, as torque-level velocity rows) have a
    common point only if gap <= 0; for 0 < gap << 1e-7 they miss by gap in
    their own units but by 100 gap on unit rows (as a relaxation's bounds,
    held to 1e-9 in the rows' units).
    """
    nz = f.nz
    a = rng.normal(size=nz)
    a *= 1e-2 / np.linalg.norm(a)
    point = rng.normal(size=nz)  # keeps the random rows strictly
    other = rng.normal(size=(6, nz))
    b = float(a @ point)
    C = np.vstack([a, other])
    lower = np.concatenate([[b + gap], other @ point - 1.0])
    upper = np.concatenate([[b], other @ point + 1.0])
    return C, lower, upper


def test_first_level_rows_apart_by_less_than_the_tolerance_are_solved(robot, rng):
    """No brake for rows that hold to 1e-7 in their own units; a brake beyond."""
    from wbc.controllers.formulation import Formulation
    from wbc.exceptions import QPBackendError

    controller = HierarchicalQPController()
    for _ in range(5):
        state, tasks = aggressive_case(robot, rng)
        f = Formulation(state, tasks, [], DT, "velocity", None)
        problem = controller._prepare(f)
        C, lower, upper = slab_rows(f, rng, gap=2e-8)
        z, _ = controller._solve_z(f, problem, C, lower, upper)
        value = C @ z
        excess = max(np.max(value - upper), np.max(lower - value))
        assert excess <= 1e-7  # the controller's final check (SOLUTION_TOLERANCE)
        C, lower, upper = slab_rows(f, rng, gap=1e-5)  # really apart
        with pytest.raises(QPBackendError):
            controller._solve_z(f, problem, C, lower, upper)
