"""Tasks: errors, Jacobians on u and drifts against finite differences along v = S u."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import arm_home

from wbc.exceptions import FrameNotFound, JointNotFound, TaskDefinitionError
from wbc.model import RobotState
from wbc.tasks import (
    ForceTask,
    FrameTask,
    PlatformTask,
    PostureTask,
    ReducedVelocityTask,
    SteeringTask,
    parse_axes,
)
from wbc.tasks._so3 import jacobian_rate, left_jacobian_inverse, right_jacobian_inverse

H = 1e-6  # [s] finite-difference step along the motion


def moved(state, t):
    """The state after moving for t seconds at constant v = S(q) u (pin.integrate)."""
    return RobotState(
        state.robot, pin.integrate(state.robot.model, state.q, state.v * t), state.u
    )


def error_rate_fd(task, state):
    return (
        task.compute_error(moved(state, H)) - task.compute_error(moved(state, -H))
    ) / (2 * H)


def drift_fd(task, state):
    """d/dt (J(q(t))) u at t = 0: the drift at u_dot = 0."""
    J_plus = task.compute_jacobian(moved(state, H))
    J_minus = task.compute_jacobian(moved(state, -H))
    return (J_plus - J_minus) / (2 * H) @ state.u


def random_state(robot, rng):
    return RobotState(robot, robot.random_configuration(rng), rng.normal(size=robot.nu))


def random_pose(rng):
    return pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))


@pytest.mark.parametrize("local", [False, True], ids=["world", "local"])
@pytest.mark.parametrize("axes", ["pose", "position", "orientation", ("x", "rz")])
def test_frame_task_jacobian_is_the_error_derivative(robot, rng, local, axes):
    target = random_pose(rng)
    task = FrameTask(
        robot,
        "ee",
        target if axes != "position" else target.translation,
        axes=axes,
        local=local,
    )
    for _ in range(4):
        state = random_state(robot, rng)
        J = task.compute_jacobian(state)
        assert J.shape == (task.dimension, robot.nu)
        np.testing.assert_allclose(J @ state.u, error_rate_fd(task, state), atol=1e-6)


@pytest.mark.parametrize("local", [False, True], ids=["world", "local"])
def test_frame_task_drift_is_the_jacobian_rate(robot, rng, local):
    task = FrameTask(robot, "ee", random_pose(rng), local=local)
    for _ in range(4):
        state = random_state(robot, rng)
        np.testing.assert_allclose(
            task.compute_drift(state), drift_fd(task, state), atol=2e-6
        )


def test_frame_task_drift_matches_the_frame_acceleration_at_the_target(robot, rng):
    """At zero error the task acceleration is the frame's classical acceleration."""
    state = random_state(robot, rng)
    task = FrameTask(robot, "ee", state.frame_placement("ee"))
    np.testing.assert_allclose(
        task.compute_jacobian(state), state.frame_jacobian_u("ee"), atol=1e-12
    )
    np.testing.assert_allclose(
        task.compute_drift(state), state.frame_drift_acceleration("ee"), atol=1e-9
    )


@pytest.mark.parametrize("local", [False, True], ids=["world", "local"])
def test_frame_task_reference_velocity_follows_a_moving_target(robot, rng, local):
    """e(t) for a target moving at twist (v_d, w_d): de/dt = J u - reference."""
    state = random_state(robot, rng)
    target = random_pose(rng)
    twist = rng.normal(size=6)
    task = FrameTask(robot, "ee", target, local=local)
    task.set_target(target, velocity=twist)
    ref = task.compute_reference_velocity(state)

    def error_with_target_at(t):
        moving = pin.SE3(
            pin.exp3(twist[3:] * t) @ target.rotation,
            target.translation + twist[:3] * t,
        )
        probe = FrameTask(robot, "ee", moving, local=local)
        return probe.compute_error(state)

    fd = (error_with_target_at(H) - error_with_target_at(-H)) / (2 * H)
    np.testing.assert_allclose(-ref, fd, atol=1e-6)


def test_frame_task_stores_a_copy_of_its_target(robot):
    target = pin.SE3(np.eye(3), np.array([1.0, 0.0, 0.5]))
    task = FrameTask(robot, "ee", target)
    target.translation[0] = 7.0
    assert task.target.translation[0] == 1.0


@pytest.mark.parametrize(
    "bad", [np.array([np.nan, 0.0, 1.0]), np.array([0.0, np.inf, 0.0])]
)
def test_frame_task_rejects_non_finite_targets(robot, bad):
    with pytest.raises(TaskDefinitionError, match="finite"):
        FrameTask(robot, "ee", bad, axes="position")
    task = FrameTask(robot, "ee", np.zeros(3), axes="position")
    with pytest.raises(TaskDefinitionError, match="finite"):
        task.set_target(bad)
    with pytest.raises(TaskDefinitionError, match="finite"):
        task.set_target(pin.SE3(np.eye(3), bad))


def test_frame_task_parameter_errors_name_the_problem(robot):
    with pytest.raises(FrameNotFound, match="closest"):
        FrameTask(robot, "ee_typo", np.zeros(3), axes="position")
    with pytest.raises(TaskDefinitionError, match="orientation axes"):
        FrameTask(robot, "ee", np.zeros(3))  # position target, pose axes
    with pytest.raises(TaskDefinitionError, match="gain"):
        FrameTask(robot, "ee", np.zeros(3), axes="position", gain=-1.0)
    with pytest.raises(TaskDefinitionError, match="weight"):
        FrameTask(robot, "ee", np.zeros(3), axes="position", weight=[1.0, 2.0])
    with pytest.raises(TaskDefinitionError, match="> 0"):
        FrameTask(robot, "ee", np.zeros(3), axes="position", weight=0.0)
    with pytest.raises(TaskDefinitionError, match="finite"):
        FrameTask(robot, "ee", np.zeros(3), axes="position", weight=np.nan)
    with pytest.raises(TaskDefinitionError, match="no coordinate"):
        FrameTask(robot, "ee", np.zeros(3), axes=[False] * 6)
    no_target = FrameTask(robot, "ee")
    with pytest.raises(TaskDefinitionError, match="no target"):
        no_target.compute_error(RobotState(robot, robot.neutral()))


def test_axes_parse_to_masks():
    assert parse_axes("position").tolist() == [True] * 3 + [False] * 3
    assert parse_axes(["z", "rz"]).tolist() == [False, False, True, False, False, True]
    assert parse_axes([1, 0, 0, 0, 0, 1]).tolist() == [True] + [False] * 4 + [True]
    with pytest.raises(TaskDefinitionError, match="unknown"):
        parse_axes(["q"])


def test_torque_gains_default_to_critical_damping(robot):
    task = FrameTask(robot, "ee", np.zeros(3), axes="position", gain=3.0)
    assert task.kp == pytest.approx(9.0) and task.kd == pytest.approx(6.0)
    task = FrameTask(robot, "ee", np.zeros(3), axes="position", kp=16.0)
    assert task.kd == pytest.approx(8.0)


def test_desired_acceleration_is_pd_on_the_error(robot, rng):
    state = random_state(robot, rng)
    task = FrameTask(robot, "ee", random_pose(rng), gain=2.0)
    e, J = task.compute_error(state), task.compute_jacobian(state)
    expected = -task.kp * e - task.kd * (J @ state.u)
    np.testing.assert_allclose(task.compute_desired_acceleration(state), expected)
    np.testing.assert_allclose(task.compute_desired_velocity(state), -2.0 * e)


def test_rotation_jacobians_match_pinocchio(rng):
    for angle in (1e-7, 1e-3, 0.5, 3.0):
        phi = rng.normal(size=3)
        phi *= angle / np.linalg.norm(phi)
        np.testing.assert_allclose(
            right_jacobian_inverse(phi), pin.Jlog3(pin.exp3(phi)), atol=1e-9
        )
        np.testing.assert_allclose(
            left_jacobian_inverse(phi), pin.Jlog3(pin.exp3(phi)).T, atol=1e-9
        )
        direction = rng.normal(size=3)
        fd = (
            left_jacobian_inverse(phi + 1e-6 * direction)
            - left_jacobian_inverse(phi - 1e-6 * direction)
        ) / 2e-6
        np.testing.assert_allclose(
            jacobian_rate(phi, direction, left=True), fd, atol=1e-8
        )


def test_posture_task_jacobian_and_error(robot, rng):
    task = PostureTask(robot, target=np.full(robot.n_arm, 0.2))
    state = random_state(robot, rng)
    np.testing.assert_allclose(task.compute_error(state), state.arm_positions - 0.2)
    np.testing.assert_allclose(
        task.compute_jacobian(state) @ state.u, error_rate_fd(task, state), atol=1e-7
    )
    sub = PostureTask(robot, target={"arm_joint2": 0.5}, joints=["arm_joint2"])
    assert sub.compute_error(state)[0] == pytest.approx(state.arm_positions[1] - 0.5)
    with pytest.raises(JointNotFound):
        PostureTask(robot, joints=["wheel"])
    with pytest.raises(TaskDefinitionError, match="finite"):
        task.set_target(np.full(robot.n_arm, np.nan))


def test_steering_task_is_the_beta_c_rows(robot, rng):
    if robot.delta_st == 0:
        with pytest.raises(TaskDefinitionError, match="delta_st"):
            SteeringTask(robot)
        return
    task = SteeringTask(robot, target=np.full(robot.delta_st, 0.3))
    state = random_state(robot, rng)
    J = task.compute_jacobian(state)
    np.testing.assert_array_equal(J[:, robot.idx_u_st], np.eye(robot.delta_st))
    np.testing.assert_allclose(J @ state.u, error_rate_fd(task, state), atol=1e-7)


@pytest.mark.parametrize("mode", ["pose", "velocity"])
def test_platform_task_jacobian_and_drift(robot, rng, mode):
    if mode == "pose":
        task = PlatformTask(robot, target=[0.5, -0.2, 1.0])
        state = random_state(robot, rng)
        np.testing.assert_allclose(
            task.compute_jacobian(state) @ state.u,
            error_rate_fd(task, state),
            atol=1e-7,
        )
    else:
        task = PlatformTask(robot, velocity=[0.2, 0.0, 0.1])
        state = random_state(robot, rng)
        np.testing.assert_allclose(task.compute_error(state), 0.0)
        np.testing.assert_allclose(
            task.compute_desired_velocity(state), [0.2, 0.0, 0.1]
        )
    np.testing.assert_allclose(
        task.compute_drift(state), drift_fd(task, state), atol=1e-6
    )


def test_force_task_error_is_the_force_error_over_stiffness(robot, rng):
    state = RobotState(robot, arm_home(robot), rng.normal(size=robot.nu))
    p = state.frame_placement("ee").translation
    normal = np.array([1.0, 0.0, 0.0])
    task = ForceTask(
        robot,
        "ee",
        normal,
        target_force=10.0,
        stiffness=1000.0,
        surface_point=p - 0.004 * normal,
    )  # 4 mm penetration: 4 N
    assert task.compute_force(state) == pytest.approx(4.0)
    assert task.compute_error(state)[0] == pytest.approx((4.0 - 10.0) / 1000.0)
    np.testing.assert_allclose(
        task.compute_jacobian(state) @ state.u, error_rate_fd(task, state), atol=1e-7
    )
    np.testing.assert_allclose(
        task.compute_drift(state), drift_fd(task, state), atol=1e-6
    )
    (wrench,) = task.external_wrenches(state)
    np.testing.assert_allclose(wrench.as_vector(), [4.0, 0, 0, 0, 0, 0])
    measured = ForceTask(robot, "ee", normal, target_force=10.0, stiffness=1000.0)
    assert measured.external_wrenches(state) == ()
    measured.set_measured_force(12.0)
    assert measured.compute_error(state)[0] == pytest.approx(0.002)
    with pytest.raises(TaskDefinitionError):
        ForceTask(robot, "ee", np.zeros(3), 1.0, 1000.0)
    with pytest.raises(TaskDefinitionError):
        ForceTask(robot, "ee", normal, -1.0, 1000.0)


def test_reduced_velocity_task_weighs_with_its_metric(robot, rng):
    A = rng.normal(size=(robot.nu, robot.nu))
    W = A @ A.T + np.eye(robot.nu)
    u0 = rng.normal(size=robot.nu)
    task = ReducedVelocityTask(robot, velocity=u0, metric=W)
    state = random_state(robot, rng)
    residual = task.compute_jacobian(state) @ state.u - task.compute_desired_velocity(
        state
    )
    assert residual @ residual == pytest.approx((state.u - u0) @ W @ (state.u - u0))
    with pytest.raises(TaskDefinitionError, match="positive definite"):
        ReducedVelocityTask(robot, metric=-np.eye(robot.nu))
