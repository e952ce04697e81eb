"""The hierarchical QP against two references (issue 6: speed must not change it).

1. A frozen copy of the controller before the speed work
   (``hierarchy_reference_impl``): the same commands, tick by tick, on the
   benchmark's TIAGo problems (2 and 3 levels, velocity and torque level,
   limits active most ticks) and on aggressive random cases of the five
   test robots.
2. A plain lexicographic solve, independent of the controller's algebra:
   level k is min |W^1/2 (A_k x - b_k)|^2 under the rows and A_j x = A_j x_j*
   for every level j above (the optimum of A_j x is unique), each QP by an
   off-the-shelf solver (daqp). Every level's optimal residual must be the
   reference's: a lower level never worsens a higher one, and each level
   reaches its own optimum.
"""

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers
import scipy.linalg
from conftest import torque_loop
from hierarchy_reference_impl import ReferenceHierarchicalQPController
from test_controllers import DT, aggressive_case

import wbc.robots
from wbc.constraints import (
    JointPositionLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.controllers import HierarchicalQPController, _hierarchy_kernel
from wbc.model import RobotState
from wbc.robots.presets import home_configuration
from wbc.tasks import FrameTask, PostureTask

TOL = 1e-8  # [relative to max(1, |command|)] agreement with the reference (seen: 2e-10)


def close(a, b, tol=TOL):
    scale = max(1.0, float(np.abs(b).max(initial=0.0)))
    return float(np.abs(a - b).max(initial=0.0)) / scale <= tol


@pytest.fixture(params=["compiled", "numpy"])
def kernel(request, monkeypatch):
    """The compiled level pieces (numba) or the numpy code they stand for."""
    if request.param == "numpy":
        monkeypatch.setattr(_hierarchy_kernel, "ENABLED", False)
    return request.param


@pytest.fixture(scope="module")
def tiago():
    return wbc.robots.load("tiago")


def tiago_problem(robot, n_levels, level):
    """The benchmark's problem: tool on a circle, (base yaw,) posture, limits."""
    ee = wbc.robots.PRESETS[robot.name].end_effector
    q0 = home_configuration(robot)
    state0 = RobotState(robot, q0)
    center = state0.frame_placement(ee).translation.copy()
    frame = FrameTask(robot, ee, center, axes="position", gain=10.0, priority=0)
    tasks = [frame]
    if n_levels == 3:
        tasks.append(
            FrameTask(
                robot,
                robot.platform_frame,
                state0.frame_placement(robot.platform_frame),
                axes="orientation",
                gain=1.0,
                weight=0.1,
                priority=1,
            )
        )
    tasks.append(
        PostureTask(
            robot,
            robot.arm_positions(q0),
            gain=1.0,
            weight=1e-2,
            priority=n_levels - 1,
        )
    )
    constraints = [MotorVelocityLimit(robot)]
    if level == "velocity":
        constraints.append(JointPositionLimit(robot))
    else:
        constraints.append(MotorTorqueLimit(robot))
    return q0, center, frame, tasks, constraints


@pytest.mark.parametrize("level", ["velocity", "torque"])
@pytest.mark.parametrize("n_levels", [2, 3])
def test_tiago_benchmark_loop_matches_the_reference(tiago, n_levels, level, kernel):
    robot = tiago
    q0, center, frame, tasks, constraints = tiago_problem(robot, n_levels, level)
    controller = HierarchicalQPController(level=level)
    reference = ReferenceHierarchicalQPController(level=level)
    q, u = q0.copy(), np.zeros(robot.nu)
    dt = 1e-3
    worst, qp_ticks = 0.0, 0
    previous = None  # (status, the reference's alpha_s) of the last tick
    for k in range(400):
        w = np.pi * k * dt
        frame.set_target(
            center + 0.1 * np.array([0.0, np.cos(w) - 1.0, np.sin(w)]),
            velocity=0.1 * np.pi * np.array([0.0, -np.sin(w), np.cos(w)]),
        )
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, constraints, dt)
        expected, expected_status = reference.compute_command(
            state, tasks, constraints, dt
        )
        assert status.ok == expected_status.ok, (status.message, k)
        assert status.active_constraints == expected_status.active_constraints
        if previous is not None:  # alpha_s read a tick late: still its own tick's
            assert abs(previous[0].alpha_s - previous[1]) <= 1e-9
        previous = (status, expected_status.alpha_s)
        qp_ticks += bool(expected_status.active_constraints)
        a = command.u if level == "velocity" else command.torque
        b = expected.u if level == "velocity" else expected.torque
        scale = max(1.0, float(np.abs(b).max()))
        worst = max(worst, float(np.abs(a - b).max()) / scale)
        if level == "velocity":
            u = np.asarray(command.u)
        else:
            from wbc.model.dynamics import forward_dynamics

            u = u + dt * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    assert qp_ticks > 100  # the rows are active: the QP levels run
    assert worst <= TOL, worst


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_aggressive_random_cases_match_the_reference(robot, rng, level, kernel):
    controller = HierarchicalQPController(level=level)
    reference = ReferenceHierarchicalQPController(level=level)
    constraints = [MotorVelocityLimit(robot), JointPositionLimit(robot)]
    if level == "torque":
        constraints = [MotorTorqueLimit(robot, scale=0.5), MotorVelocityLimit(robot)]
    active = 0
    for _ in range(40):
        state, tasks = aggressive_case(robot, rng)
        command, status = controller.compute_command(state, tasks, constraints, DT)
        expected, expected_status = reference.compute_command(
            state, tasks, constraints, DT
        )
        assert status.ok == expected_status.ok
        assert status.relaxed == expected_status.relaxed
        active += bool(expected_status.active_constraints)
        assert close(command.u, expected.u)
        if level == "torque":
            assert close(command.torque, expected.torque)
            assert close(command.u_dot, expected.u_dot)
    assert active > 10


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_shared_and_unordered_priorities_match_the_reference(robot, rng, level, kernel):
    """Tasks listed out of priority order, two of them on one level."""
    controller = HierarchicalQPController(level=level)
    reference = ReferenceHierarchicalQPController(level=level)
    constraints = [MotorVelocityLimit(robot), JointPositionLimit(robot)]
    if level == "torque":
        constraints = [MotorTorqueLimit(robot, scale=0.5), MotorVelocityLimit(robot)]
    for _ in range(20):
        state, (task, posture, potential) = aggressive_case(robot, rng)
        potential.priority = 1  # shares the posture's level
        tasks = [potential, task, posture]
        command, status = controller.compute_command(state, tasks, constraints, DT)
        expected, expected_status = reference.compute_command(
            state, tasks, constraints, DT
        )
        assert status.ok == expected_status.ok
        assert close(command.u, expected.u)
        if level == "torque":
            assert close(command.torque, expected.torque)


def test_torque_loop_matches_the_reference(robot, kernel):
    """Closed loop at torque level: the warm starts see a sequence of ticks."""
    controller = HierarchicalQPController(level="torque")
    reference = ReferenceHierarchicalQPController(level="torque")
    q = pin.neutral(robot.model)
    state = RobotState(robot, q)
    tasks = [
        FrameTask(
            robot,
            "ee",
            state.frame_placement("ee").translation + np.array([0.3, 0.2, -0.1]),
            axes="position",
            gain=20.0,
        ),
        PostureTask(robot, target=np.zeros(robot.n_arm), gain=5.0, priority=1),
    ]
    constraints = [MotorTorqueLimit(robot, scale=0.3), MotorVelocityLimit(robot)]
    for state, command, status in torque_loop(
        robot, controller, tasks, constraints, q, 150, DT
    ):
        expected, expected_status = reference.compute_command(
            state, tasks, constraints, DT
        )
        assert status.ok == expected_status.ok
        assert close(command.torque, expected.torque)


# --- 2. the lexicographic reference -------------------------------------------


def lexicographic(levels, C, lower, upper):
    """Optimal residual norms of the strict hierarchy by nested QPs.

    levels: (A, b) per level, rows already weighted. Level k: min |A x - b|^2
    + eps |t|^2 over x = x_{k-1} + N t, N an orthonormal basis of the common
    kernel of the levels above (their optimal A x is unique), s.t.
    l <= C x <= u; each QP by daqp (a dual active set) through qpsolvers, proxqp
    where daqp stops.
    """
    n = C.shape[1]
    x = np.zeros(n)
    N = np.eye(n)
    low = np.isfinite(lower)
    G = np.vstack([C, -C[low]])
    h = np.concatenate([upper, -lower[low]])
    residuals = []
    for k, (A, b) in enumerate(levels):
        if N.shape[1] == 0:
            residuals.append(float(np.linalg.norm(A @ x - b)))
            continue
        AN = A @ N
        problem = qpsolvers.Problem(
            AN.T @ AN + 1e-9 * np.eye(N.shape[1]),
            AN.T @ (A @ x - b),
            G @ N,
            # below the first level x holds the rows (to rounding)
            h - G @ x if k == 0 else np.maximum(h - G @ x, 0.0) + 1e-12,
        )
        solution = qpsolvers.solve_problem(problem, solver="daqp")
        if not solution.found:  # daqp can stop at a degenerate vertex
            solution = qpsolvers.solve_problem(
                problem, solver="proxqp", eps_abs=1e-11, eps_rel=0.0
            )
        assert solution.found
        x = x + N @ solution.x
        residuals.append(float(np.linalg.norm(A @ x - b)))
        N = N @ scipy.linalg.null_space(AN, rcond=1e-9)
    return residuals


def fake_formulation(rng, n, level_rows):
    """What HierarchicalQPController._prepare reads of a velocity formulation."""
    tasks = []
    for priority, m in enumerate(level_rows):
        J = rng.normal(size=(m, n)) * rng.uniform(0.2, 3.0)
        if rng.uniform() < 0.3 and m > 1:  # a rank-deficient level
            J[-1] = rng.normal() * J[0]
        tasks.append(
            SimpleNamespace(
                task=SimpleNamespace(priority=priority),
                jacobian=J,
                b=rng.normal(size=m),
                weight=rng.uniform(0.1, 2.0, m),
            )
        )
    return SimpleNamespace(nu=n, nz=n, level="velocity", tasks=tasks)


def test_each_level_reaches_the_lexicographic_optimum(rng, kernel):
    controller = HierarchicalQPController(damping=0.0, regularization=0.0)
    checked = binding = 0
    for trial in range(60):
        n = int(rng.integers(4, 11))
        level_rows = [int(rng.integers(1, max(2, n // 2))) for _ in range(3)]
        f = fake_formulation(rng, n, level_rows)
        m = int(rng.integers(2, 2 * n))
        C = rng.normal(size=(m, n)) * rng.uniform(0.1, 10.0, (m, 1))
        x_in = 0.1 * rng.normal(size=n)  # a strictly feasible point
        width = rng.uniform(0.05, 1.0, m) * np.linalg.norm(C, axis=1)
        lower = C @ x_in - width * rng.uniform(0.1, 1.0, m)
        upper = C @ x_in + width
        lower[rng.uniform(size=m) < 0.3] = -np.inf
        problem = controller._prepare(f)
        z_free = controller._free_z(f, problem)
        binding += not ((C @ z_free <= upper).all() and (C @ z_free >= lower).all())
        z, failures = controller._solve_z(f, problem, C, lower, upper)
        assert not failures
        assert (C @ z <= upper + 1e-8).all() and (C @ z >= lower - 1e-8).all()
        levels = [
            (t.jacobian * np.sqrt(t.weight)[:, None], t.b * np.sqrt(t.weight))
            for t in f.tasks
        ]
        expected = lexicographic(levels, C, lower, upper)
        got = [float(np.linalg.norm(A @ z - b)) for A, b in levels]
        # lexicographically no worse than the reference: at the first level
        # where they differ, the controller is the lower (the reference's
        # 1e-9 regularisation can leave it ~1e-5 above the optimum; a lower
        # level may then be lower in the reference, at that level's expense)
        for k, (g, e) in enumerate(zip(got, expected, strict=True)):
            if abs(g - e) > 1e-6 * (1.0 + e):
                assert g < e, (trial, k, got, expected)
                assert g > e - 1e-4 * (1.0 + e), (trial, k, got, expected)
                break
        checked += 1
    assert checked == 60
    assert binding > 30  # the rows bind: the levels' QPs run
