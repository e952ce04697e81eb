"""Torque-level controllers: eq. 26 vs the hierarchy, forward dynamics, limits."""

import numpy as np
import pinocchio as pin
import pytest

from wbc.constraints import MotorTorqueLimit, MotorVelocityLimit
from wbc.controllers import (
    ClosedFormController,
    HierarchicalQPController,
    WeightedQPController,
    available_solvers,
)
from wbc.model import RobotState
from wbc.model.dynamics import ExternalWrench, forward_dynamics, reduced_dynamics
from wbc.tasks import ForceTask, FrameTask, JointLimitPotential, PostureTask, Task

DT = 0.01  # [s]


class InertiaWeightedAcceleration(Task):
    """||u_dot - u_dot0||_A_bar: the second level of eq. 26 (A_bar = L L^T)."""

    def __init__(self, robot, u_dot0, priority=1):
        self.robot, self.u_dot0 = robot, u_dot0
        super().__init__(robot.nu, priority=priority, name="inertia_weighted")

    def _L_T(self, state):
        return np.linalg.cholesky(reduced_dynamics(state).A_bar).T

    def compute_error(self, state):
        return np.zeros(self.dimension)

    def compute_jacobian(self, state):
        return self._L_T(state)

    def compute_desired_acceleration(self, state):
        return self._L_T(state) @ self.u_dot0


def random_state(robot, rng, speed=0.3):
    return RobotState(
        robot, robot.random_configuration(rng), speed * rng.normal(size=robot.nu)
    )


def frame_task(robot, state, rng, frame="ee", axes="position", gain=2.0):
    target = state.frame_placement(frame).translation + 0.1 * rng.normal(size=3)
    if axes == "position":
        return FrameTask(robot, frame, target, axes=axes, gain=gain)
    return FrameTask(
        robot,
        frame,
        pin.SE3(pin.exp3(rng.normal(size=3)), target),
        axes=axes,
        gain=gain,
    )


def check_eq26_equals_hierarchy(robot, rng, count, frame="ee", axes="position"):
    closed = ClosedFormController(level="torque", damping=0.0)
    hierarchy = HierarchicalQPController(level="torque", damping=0.0)
    for _ in range(count):
        state = random_state(robot, rng)
        task = frame_task(robot, state, rng, frame, axes)
        potential = JointLimitPotential(robot, gain=4.0, priority=1)
        command, status = closed.compute_command(state, [task, potential], [], DT)
        assert status.ok, status.message
        second = InertiaWeightedAcceleration(
            robot, potential.compute_desired_acceleration(state)
        )
        command_qp, status_qp = hierarchy.compute_command(state, [task, second], [], DT)
        assert status_qp.ok, status_qp.message
        scale = max(1.0, np.abs(command.torque).max())
        np.testing.assert_allclose(
            command_qp.torque / scale, command.torque / scale, atol=1e-8
        )
        np.testing.assert_allclose(command_qp.u_dot, command.u_dot, atol=1e-8)
        # Gamma through the reduced forward dynamics gives the commanded acceleration
        u_dot = forward_dynamics(state, command.torque)
        np.testing.assert_allclose(u_dot, command.u_dot, atol=1e-8)
        achieved = task.compute_jacobian(state) @ u_dot + task.compute_drift(state)
        np.testing.assert_allclose(
            achieved, task.compute_desired_acceleration(state), atol=1e-8
        )


def test_eq26_equals_the_two_level_hierarchy(robot, rng):
    check_eq26_equals_hierarchy(robot, rng, count=200)


@pytest.mark.parametrize(
    "controller_class", [HierarchicalQPController, ClosedFormController]
)
def test_torque_reproduces_the_commanded_task_accelerations(
    robot, rng, controller_class
):
    """Pose task + posture (subset) + contact force, all feasible: Gamma -> forward
    dynamics (with the contact wrench) -> each task's desired acceleration to 1e-8."""
    controller = controller_class(level="torque", damping=0.0)
    for _ in range(20):
        state = random_state(robot, rng)
        orientation = frame_task(robot, state, rng, axes=["rz"])
        p = state.frame_placement("ee").translation
        normal = np.array([1.0, 0.0, 0.0])
        force = ForceTask(
            robot,
            "ee",
            normal,
            target_force=5.0,
            stiffness=2000.0,
            surface_point=p - 0.002 * normal,
            gain=3.0,
        )
        tasks = [orientation, force]
        if controller_class is HierarchicalQPController:
            tasks.append(
                PostureTask(robot, joints=[robot.arm_joint_names[0]], priority=1)
            )
        command, status = controller.compute_command(state, tasks, [], DT)
        assert status.ok, status.message
        (wrench,) = force.external_wrenches(state)
        assert isinstance(wrench, ExternalWrench)
        u_dot = forward_dynamics(state, command.torque, [wrench])
        for task in tasks[:2]:
            achieved = task.compute_jacobian(state) @ u_dot + task.compute_drift(state)
            np.testing.assert_allclose(
                achieved, task.compute_desired_acceleration(state), atol=1e-8
            )


@pytest.mark.parametrize(
    "controller_class", [WeightedQPController, HierarchicalQPController]
)
def test_qp_controllers_never_exceed_torque_limits(robot, rng, controller_class):
    controller = controller_class(level="torque")
    torque_limit = MotorTorqueLimit(robot, scale=0.3)
    velocity_limit = MotorVelocityLimit(robot)
    active = 0
    for _ in range(30):
        state = random_state(robot, rng, speed=0.1)
        task = frame_task(robot, state, rng, gain=30.0)
        posture = PostureTask(
            robot, target=np.zeros(robot.n_arm), gain=10.0, priority=1
        )
        command, status = controller.compute_command(
            state, [task, posture], [torque_limit, velocity_limit], DT
        )
        assert status.ok, status.message
        assert np.all(np.abs(command.torque) <= torque_limit.torque_max + 1e-7)
        rates = state.motor_rate_map @ command.u  # u after the tick
        assert np.all(np.abs(rates) <= velocity_limit.rate_max + 1e-7)
        # the command is dynamically consistent
        np.testing.assert_allclose(
            forward_dynamics(state, command.torque), command.u_dot, atol=1e-7
        )
        active += "motor_torque_limit" in status.active_constraints
    assert active > 5


def test_over_actuated_bases_get_the_least_weighted_torque(robot, rng):
    """Of the torques giving the same u_dot, the hierarchy takes min ||W^1/2 Gamma||."""
    controller = HierarchicalQPController(level="torque")
    W = 1.0 / robot.motor_torque_limit**2
    for _ in range(5):
        state = random_state(robot, rng)
        command, status = controller.compute_command(
            state, [frame_task(robot, state, rng)], [], DT
        )
        M_bar = reduced_dynamics(state).M_bar
        _, sigma, Vt = np.linalg.svd(M_bar)
        N = Vt[robot.nu :].T  # ker M_bar: torques that change nothing
        if N.shape[1]:
            np.testing.assert_allclose(N.T @ (W * command.torque), 0.0, atol=1e-9)


@pytest.mark.parametrize("solver", available_solvers())
def test_solvers_agree_at_torque_level(robot, rng, solver):
    controller = HierarchicalQPController(level="torque", solver=solver)
    reference = HierarchicalQPController(
        level="torque", solver="daqp" if solver != "daqp" else "proxqp"
    )
    constraints = [MotorTorqueLimit(robot, scale=0.3), MotorVelocityLimit(robot)]
    for _ in range(10):
        state = random_state(robot, rng, speed=0.1)
        tasks = [
            frame_task(robot, state, rng, gain=30.0),
            PostureTask(robot, target=np.zeros(robot.n_arm), gain=10.0, priority=1),
        ]
        command, status = controller.compute_command(state, tasks, constraints, DT)
        expected, _ = reference.compute_command(state, tasks, constraints, DT)
        assert status.ok, status.message
        scale = max(1.0, np.abs(expected.torque).max())
        np.testing.assert_allclose(
            command.torque / scale, expected.torque / scale, atol=1e-5
        )
        scale = max(1.0, np.abs(expected.u_dot).max())
        np.testing.assert_allclose(
            command.u_dot / scale, expected.u_dot / scale, atol=1e-5
        )
    backend = controller.backend  # the solver itself solved (nearly) every QP
    allowed = 0.2 if solver == "osqp" else 0.05  # ADMM stalls on degenerate levels
    assert backend.fallback_count <= allowed * max(backend.calls, 1)


def test_closed_form_torque_alpha_s_keeps_torque_limits(robot, rng):
    """Eq. 26 with alpha_s on torques: |Gamma| <= Gamma_max whenever |Gamma_op| is."""
    limit = MotorTorqueLimit(robot, scale=0.5)
    controller = ClosedFormController(level="torque", alpha_s_max=5.0)
    kept = scaled = 0
    for _ in range(60):
        state = random_state(robot, rng, speed=0.1)
        task = frame_task(robot, state, rng, gain=1.0)
        potential = JointLimitPotential(robot, gain=400.0, priority=1)
        operational, _ = controller.compute_command(state, [task], [limit], DT)
        command, status = controller.compute_command(
            state, [task, potential], [limit], DT
        )
        if np.all(np.abs(operational.torque) <= limit.torque_max):
            assert np.all(np.abs(command.torque) <= limit.torque_max + 1e-9)
            kept += 1
            scaled += status.alpha_s < 5.0
    assert kept > 20 and scaled > 5
