"""Velocity-level controllers: closed form (eq. 18, §IV.B), QPs, limits, hierarchy."""

import numpy as np
import pinocchio as pin
import pytest

from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorVelocityLimit,
)
from wbc.controllers import (
    ClosedFormController,
    HierarchicalQPController,
    WeightedQPController,
    available_solvers,
    redundancy_scaling,
)
from wbc.model import RobotState
from wbc.tasks import (
    FrameTask,
    JointLimitPotential,
    ManipulabilityPotential,
    PlatformTask,
    PostureTask,
    ReducedVelocityTask,
)

DT = 0.01  # [s]


def random_state(robot, rng, speed=0.1):
    return RobotState(
        robot, robot.random_configuration(rng), speed * rng.normal(size=robot.nu)
    )


def random_frame_task(
    robot, state, rng, frame="ee", axes="position", gain=1.0, priority=0
):
    target = pin.SE3(
        pin.exp3(rng.normal(size=3)),
        state.frame_placement(frame).translation + 0.2 * rng.normal(size=3),
    )
    if axes == "position":
        target = target.translation
    return FrameTask(robot, frame, target, axes=axes, gain=gain, priority=priority)


def weighted_pinv(B, W):
    """W-weighted right inverse W^-1 B^T (B W^-1 B^T)^-1, an independent formula."""
    W_inv = np.linalg.inv(W)
    return W_inv @ B.T @ np.linalg.inv(B @ W_inv @ B.T)


def closed_form_case(robot, rng, frame="ee", axes="position"):
    """A state, a frame task, a potential and a diagonal metric W."""
    state = random_state(robot, rng)
    task = random_frame_task(robot, state, rng, frame, axes)
    potential = JointLimitPotential(robot, gain=2.0, priority=1)
    W = rng.uniform(0.5, 2.0, robot.nu)
    return state, task, potential, W


def check_closed_form_equals_hierarchy(robot, rng, count, frame="ee", axes="position"):
    for _ in range(count):
        state, task, potential, W = closed_form_case(robot, rng, frame, axes)
        closed = ClosedFormController(metric=W, damping=0.0)
        command, status = closed.compute_command(state, [task, potential], [], DT)
        assert status.ok, status.message
        # independent truth: eq. 18 with the paper's u0 = -K (grad^T S P)^T
        B = task.compute_jacobian(state)
        B_star = weighted_pinv(B, np.diag(W))
        P = np.eye(robot.nu) - B_star @ B
        u0 = -potential.gain * P.T @ potential.compute_reduced_gradient(state)
        u_paper = B_star @ task.compute_desired_velocity(state) + P @ u0
        np.testing.assert_allclose(command.u, u_paper, atol=1e-8)
        # the 2-level hierarchy: level 1 the task, level 2 ||u - u0||_W
        second = ReducedVelocityTask(robot, velocity=u0, metric=np.diag(W), priority=1)
        hierarchy = HierarchicalQPController(damping=0.0)
        command_qp, status_qp = hierarchy.compute_command(state, [task, second], [], DT)
        assert status_qp.ok, status_qp.message
        np.testing.assert_allclose(command_qp.u, command.u, atol=1e-8)


def test_closed_form_equals_the_two_level_hierarchy(robot, rng):
    check_closed_form_equals_hierarchy(robot, rng, count=200)


def test_closed_form_without_projection_equals_a_potential_level(robot, rng):
    """u0 = -K S^T grad P as level 2 with the potential's weight as metric."""
    for _ in range(20):
        state, task, potential, W = closed_form_case(robot, rng)
        potential.set_weight(W)
        closed = ClosedFormController(metric=W, damping=0.0, project_gradient=False)
        hierarchy = HierarchicalQPController(damping=0.0)
        command, _ = closed.compute_command(state, [task, potential], [], DT)
        command_qp, _ = hierarchy.compute_command(state, [task, potential], [], DT)
        np.testing.assert_allclose(command_qp.u, command.u, atol=1e-8)


def test_potential_never_increases_under_the_closed_form(robot, rng):
    """dP/dt = grad^T S u_red <= 0 with the paper's u0 (§III.B)."""
    for _ in range(20):
        state = random_state(robot, rng)
        task = random_frame_task(robot, state, rng)
        potential = ManipulabilityPotential(robot, "ee", gain=1.0, priority=1)
        closed = ClosedFormController(metric=rng.uniform(0.5, 2, robot.nu), damping=0.0)
        with_potential, _ = closed.compute_command(state, [task, potential], [], DT)
        without, _ = closed.compute_command(state, [task], [], DT)
        rate = (
            potential.compute_gradient(state) @ state.S @ (with_potential.u - without.u)
        )
        assert rate <= 1e-12


def within_limits(robot, state, fraction=0.5):
    """The same state with u scaled so that every motor is within fraction * limit."""
    rates = np.abs(state.motor_rates) / (fraction * robot.motor_velocity_limit)
    return state.with_u(state.u / max(1.0, float(np.max(rates))))


def aggressive_case(robot, rng):
    """A far target with a high gain and a strong potential: the limits bind."""
    state = within_limits(robot, random_state(robot, rng, speed=0.5))
    task = random_frame_task(robot, state, rng, gain=20.0)
    task.set_target(state.frame_placement("ee").translation + rng.normal(size=3))
    posture = PostureTask(robot, target=np.zeros(robot.n_arm), gain=5.0, priority=1)
    potential = JointLimitPotential(robot, gain=50.0, priority=2)
    return state, [task, posture, potential]


LIMITS_TOL = 1e-7


@pytest.mark.parametrize(
    "controller_class", [WeightedQPController, HierarchicalQPController]
)
def test_qp_controllers_never_exceed_motor_velocity_limits(
    robot, rng, controller_class
):
    controller = controller_class()
    constraints = [
        MotorVelocityLimit(robot, scale=0.5),
        JointPositionLimit(robot),
        MotorAccelerationLimit(robot, 100.0),
    ]
    rate_max = constraints[0].rate_max
    active = 0
    for _ in range(40):
        state, tasks = aggressive_case(robot, rng)
        command, status = controller.compute_command(state, tasks, constraints, DT)
        assert status.ok, status.message
        rates = state.motor_rate_map @ command.u
        assert np.all(np.abs(rates) <= rate_max + LIMITS_TOL)
        M_dot_u = state.S_dot[robot.motor_v_index] @ state.u
        acc = (rates - state.motor_rates) / DT + M_dot_u  # u_dot = (u - u_prev) / dt
        assert np.all(np.abs(acc) <= 100.0 + 1e-5)
        active += "motor_velocity_limit" in status.active_constraints
        if status.active_constraints:
            assert 0.0 <= status.alpha_s <= 1.0
    assert active > 10  # the test exercises active limits


def test_closed_form_alpha_s_keeps_limits_when_the_task_term_does(robot, rng):
    """§IV.B: with |M c_op| <= c_max, alpha_s keeps |M u| <= c_max."""
    limit = MotorVelocityLimit(robot, scale=0.5)
    controller = ClosedFormController(alpha_s_max=5.0)
    unscaled = ClosedFormController(alpha_s_max=5.0)  # no limit given: no scaling
    kept = scaled = violated_without = 0
    for _ in range(100):
        state = random_state(robot, rng)
        task = random_frame_task(robot, state, rng, gain=0.5)
        potential = JointLimitPotential(robot, gain=30.0, priority=1)
        c_op, _ = controller.compute_command(state, [task], [], DT)
        # the rows as the constraint states them (held to the end of the tick
        # on steered bases, see MotorVelocityLimit.compute_bounds)
        M, lower, upper, _ = limit.compute_bounds(state, DT)
        command, status = controller.compute_command(
            state, [task, potential], [limit], DT
        )
        if np.all((M @ c_op.u <= upper) & (M @ c_op.u >= lower)):
            rates = M @ command.u
            assert np.all((rates <= upper + 1e-9) & (rates >= lower - 1e-9))
            assert status.ok, status.message
            kept += 1
            scaled += status.alpha_s < 5.0
            free, _ = unscaled.compute_command(state, [task, potential], [], DT)
            n = robot.n_motors  # the motor rows (end-of-tick rows follow them)
            violated_without += np.any(np.abs(M[:n] @ free.u) > limit.rate_max)
        elif np.any(np.abs(M[: robot.n_motors] @ command.u) > limit.rate_max + 1e-7):
            assert not status.ok and "motor_velocity_limit" in status.message
    assert kept > 30 and scaled > 5 and violated_without > 5


def test_redundancy_scaling_formula():
    c_max = np.array([1.0, 2.0])
    assert (
        redundancy_scaling(np.array([0.5, 0.0]), np.array([1.0, 0.0]), c_max, 10) == 0.5
    )
    assert (
        redundancy_scaling(np.array([0.5, 1.0]), np.array([-1.0, 4.0]), c_max, 10)
        == 0.25
    )
    assert redundancy_scaling(np.zeros(2), np.zeros(2), c_max, 3.0) == 3.0
    assert (
        redundancy_scaling(np.array([1.5, 0.0]), np.array([1.0, 0.0]), c_max, 3.0)
        == 0.0
    )


def random_task(robot, state, rng, priority, name):
    kind = rng.integers(3)
    gain = rng.uniform(0.5, 5)
    if kind == 0:
        axes = [bool(a) for a in rng.integers(0, 2, 6)]
        axes[rng.integers(6)] = True
        target = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
        return FrameTask(
            robot,
            "ee",
            target,
            axes=axes,
            gain=gain,
            priority=priority,
            weight=rng.uniform(0.5, 2),
            name=name,
        )
    if kind == 1:
        joints = [j for j in robot.arm_joint_names if rng.random() < 0.6]
        joints = joints or [robot.arm_joint_names[0]]
        return PostureTask(
            robot,
            target=rng.uniform(-1, 1, len(joints)),
            joints=joints,
            gain=gain,
            priority=priority,
            name=name,
        )
    return PlatformTask(
        robot, target=rng.normal(size=3), gain=gain, priority=priority, name=name
    )


@pytest.mark.parametrize("constrained", [False, True], ids=["free", "limits"])
def test_lower_levels_never_increase_higher_residuals(robot, rng, constrained):
    controller = HierarchicalQPController()
    constraints = (
        [MotorVelocityLimit(robot, scale=0.3), JointPositionLimit(robot)]
        if constrained
        else []
    )
    for _ in range(30):
        state = random_state(robot, rng)
        levels = [
            [
                random_task(robot, state, rng, p, f"level{p}_{i}")
                for i in range(rng.integers(1, 3))
            ]
            for p in range(3)
        ]
        _, full = controller.compute_command(state, sum(levels, []), constraints, DT)
        assert full.ok, full.message
        for depth in (1, 2):
            _, partial = controller.compute_command(
                state, sum(levels[:depth], []), constraints, DT
            )
            for task in levels[depth - 1]:
                assert full.task_residuals[task.name] <= (
                    partial.task_residuals[task.name] + 1e-8
                )


def limited_problem(robot, rng):
    state, tasks = aggressive_case(robot, rng)
    constraints = [MotorVelocityLimit(robot, scale=0.5), JointPositionLimit(robot)]
    return state, tasks, constraints


@pytest.mark.parametrize("solver", available_solvers())
@pytest.mark.parametrize(
    "controller_class", [WeightedQPController, HierarchicalQPController]
)
def test_solvers_agree(robot, rng, solver, controller_class):
    reference = controller_class(solver="daqp" if solver != "daqp" else "proxqp")
    controller = controller_class(solver=solver)
    for _ in range(15):
        state, tasks, constraints = limited_problem(robot, rng)
        command, status = controller.compute_command(state, tasks, constraints, DT)
        expected, _ = reference.compute_command(state, tasks, constraints, DT)
        assert status.ok, status.message
        np.testing.assert_allclose(command.u, expected.u, atol=1e-5)
    backend = controller.backend  # the solver itself solved (nearly) every QP
    allowed = 0.2 if solver == "osqp" else 0.05  # ADMM stalls on degenerate levels
    assert backend.fallback_count <= allowed * max(backend.calls, 1)


def test_status_reports_residuals_and_active_constraints(robot, rng):
    state, tasks, constraints = limited_problem(robot, rng)
    command, status = WeightedQPController().compute_command(
        state, tasks, constraints, DT
    )
    assert set(status.task_residuals) == {t.name for t in tasks}
    assert status.solve_time > 0.0
    assert set(status.active_constraints) <= {c.name for c in constraints}
    task = tasks[0]
    expected = np.linalg.norm(
        task.compute_jacobian(state) @ command.u - task.compute_desired_velocity(state)
    )
    assert status.task_residuals[task.name] == pytest.approx(expected)
