"""The model of every preset against independent truths (paper §III)."""

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.exceptions import FrameNotFound, PresetNotFound
from wbc.model import RobotState
from wbc.model.dynamics import (
    ExternalWrench,
    forward_dynamics,
    mechanical_energy,
    reduced_dynamics,
    wheel_ground_reactions,
)
from wbc.simulation.integrators import rk4_step

PRESETS = wbc.robots.names()
KNOWN_TYPES = {
    "tiago": (2, 0),
    "tiago_pro": (3, 0),
    "pr2": (3, 0),
    "trike_panda": (2, 1),
    "car_panda": (1, 1),
    "twin_steer_ur5": (1, 2),
}


@pytest.fixture(params=PRESETS)
def robot(request):
    return wbc.robots.load(request.param)


def test_every_platform_type_is_covered():
    assert set(KNOWN_TYPES) == set(PRESETS)
    assert set(KNOWN_TYPES.values()) == {(3, 0), (2, 0), (2, 1), (1, 1), (1, 2)}


def test_preset_has_its_known_type(robot):
    assert robot.platform.type == KNOWN_TYPES[robot.name]


def test_rolling_without_slipping_holds_everywhere(robot, rng):
    for _ in range(500):
        q = robot.random_configuration(rng)
        S, D = robot.S(q), robot.D(q)
        assert np.abs(D @ S).max() < 1e-12
    for _ in range(5):
        q = robot.random_configuration(rng)
        S, D = robot.S(q), robot.D(q)
        assert (
            np.linalg.matrix_rank(S) == robot.nv - np.linalg.matrix_rank(D) == robot.nu
        )


def frames_of(robot):
    info = wbc.robots.PRESETS[robot.name]
    mid_arm = robot.model.frames[robot.model.getFrameId(info.end_effector)].parentJoint
    mid_arm_frame = robot.model.names[robot.model.parents[robot.model.parents[mid_arm]]]
    return [info.end_effector, mid_arm_frame, robot.platform_frame]


def test_reduced_jacobian_matches_finite_differences(robot, rng):
    """B̄ u is the derivative of the frame pose along q̇ = S u (pin.integrate)."""
    h = 1e-6
    for _ in range(5):
        q = robot.random_configuration(rng)
        u = rng.normal(size=robot.nu)
        state = RobotState(robot, q, u)
        v = state.S @ u
        q_plus = pin.integrate(robot.model, q, v * h)
        q_minus = pin.integrate(robot.model, q, -v * h)
        for frame in frames_of(robot):
            fid = robot.frame_id(frame)
            pose_plus = RobotState(robot, q_plus).frame_placement(fid)
            pose_minus = RobotState(robot, q_minus).frame_placement(fid)
            twist_fd = pin.log6(pose_minus.inverse() * pose_plus).vector / (2 * h)
            twist = state.frame_jacobian_u(fid, local=True) @ u
            np.testing.assert_allclose(
                twist, twist_fd, atol=1e-6 * (1 + np.abs(twist).max())
            )


def test_S_dot_matches_finite_differences(robot, rng):
    h = 1e-6
    for _ in range(5):
        q = robot.random_configuration(rng)
        u = rng.normal(size=robot.nu)
        v = robot.S(q) @ u
        fd = (
            robot.S(pin.integrate(robot.model, q, v * h))
            - robot.S(pin.integrate(robot.model, q, -v * h))
        ) / (2 * h)
        np.testing.assert_allclose(robot.S_dot(q, u), fd, atol=1e-6)


def test_drift_acceleration_matches_finite_differences(robot, rng):
    """Frame acceleration = J̄ u̇ + drift, checked by differentiating the velocity."""
    h = 1e-6
    frame = wbc.robots.PRESETS[robot.name].end_effector
    q = robot.random_configuration(rng)
    u = rng.normal(size=robot.nu)
    u_dot = rng.normal(size=robot.nu)
    state = RobotState(robot, q, u)
    predicted = state.frame_jacobian_u(frame) @ u_dot + state.frame_drift_acceleration(
        frame
    )

    def velocity(t):
        # q(t) leaves q with velocity v = S u; the frame velocity J(q) S(q) u(t)
        # then changes by J̇ v + J Ṡ u + J S u̇, the classical acceleration
        qt = pin.integrate(robot.model, q, state.v * t)
        return RobotState(robot, qt, u + u_dot * t).frame_velocity(frame)

    fd = (velocity(h) - velocity(-h)) / (2 * h)
    np.testing.assert_allclose(predicted[:3], fd[:3], atol=1e-5)
    np.testing.assert_allclose(predicted[3:], fd[3:], atol=1e-5)


def test_reduced_inertia_is_symmetric_positive_definite(robot, rng):
    for _ in range(10):
        state = RobotState(
            robot, robot.random_configuration(rng), rng.normal(size=robot.nu)
        )
        A_bar = reduced_dynamics(state).A_bar
        np.testing.assert_allclose(A_bar, A_bar.T, atol=1e-12)
        assert np.linalg.eigvalsh(A_bar).min() > 0


def test_wheel_ground_reactions_close_the_full_equation(robot, rng):
    """λ from eq. (23): A q̈ + C q̇ + g + Jᵀf = MΓ + Dᵀλ holds to 1e-9."""
    frame = wbc.robots.PRESETS[robot.name].end_effector
    for _ in range(10):
        state = RobotState(
            robot, robot.random_configuration(rng), rng.normal(size=robot.nu)
        )
        torque = rng.normal(size=robot.n_motors)
        wrench = [ExternalWrench(frame, rng.normal(size=6))]
        u_dot = forward_dynamics(state, torque, wrench)
        lam = wheel_ground_reactions(state, torque, u_dot, wrench)
        qdd = state.S_dot @ state.u + state.S @ u_dot
        data = robot.model.createData()
        lhs = pin.rnea(robot.model, data, state.q, state.v, qdd)
        pin.computeJointJacobians(robot.model, data, state.q)
        J = pin.getFrameJacobian(
            robot.model,
            data,
            robot.frame_id(frame),
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )
        residual = (
            lhs
            + J.T @ wrench[0].as_vector()
            - robot.actuation_matrix @ torque
            - state.D.T @ lam
        )
        assert np.abs(residual).max() < 1e-9 * (1 + np.abs(lhs).max())


def test_zero_torque_motion_conserves_energy_and_rolls(robot, rng):
    """2 s, RK4 at 1e-4 s, no torque, no friction: energy within 1e-6 relative."""
    q = robot.random_configuration(rng)
    u = 0.3 * rng.normal(size=robot.nu)
    energy0 = mechanical_energy(RobotState(robot, q, u))
    worst_rolling = 0.0
    torque = np.zeros(robot.n_motors)
    for k in range(20000):
        q, u = rk4_step(robot, q, u, torque, 1e-4)
        if k % 500 == 0:
            state = RobotState(robot, q, u)
            worst_rolling = max(worst_rolling, np.linalg.norm(state.D @ state.v))
    energy = mechanical_energy(RobotState(robot, q, u))
    assert abs(energy - energy0) <= 1e-6 * abs(energy0)
    assert worst_rolling < 1e-10


def test_unknown_names_are_reported_with_close_matches(robot):
    with pytest.raises(FrameNotFound, match="closest"):
        robot.frame_id(wbc.robots.PRESETS[robot.name].end_effector + "x")


def test_unknown_preset_lists_the_presets():
    with pytest.raises(PresetNotFound, match="tiago"):
        wbc.robots.load("tiagoo")


def test_operational_jacobian_selects_axes_and_appends_steering(rng):
    robot = wbc.robots.load("car_panda")
    state = RobotState(
        robot, robot.random_configuration(rng), rng.normal(size=robot.nu)
    )
    full = state.frame_jacobian_u("panda_hand")
    mask = np.array([True, False, True, False, False, True])
    B_bar = state.operational_jacobian("panda_hand", mask, with_steering=True)
    np.testing.assert_array_equal(B_bar[:3], full[mask])
    # z = [xi; beta_c]: the last row maps u to the steering rate, as S does
    steer_rate = (state.S @ state.u)[
        robot.idx_v_steer[robot.platform.centered_in_steered]
    ]
    np.testing.assert_allclose(B_bar[3:] @ state.u, steer_rate)
    # the task rows do not see the steering command (eq. 17: B̄ is block diagonal)
    np.testing.assert_array_equal(full[:, robot.idx_u_st], 0.0)


def test_arm_from_urdf_path_is_mounted_with_meshes():
    import example_robot_data as erd

    from wbc.model import FixedWheel, MobileManipulator, Platform

    ur5 = erd.load("ur5")
    platform = Platform(
        [
            FixedWheel("l", alpha=np.pi / 2, ell=0.2),
            FixedWheel("r", alpha=-np.pi / 2, ell=0.2, beta=np.pi),
        ]
    )
    robot = MobileManipulator.from_arm(
        platform,
        ur5.urdf,
        package_dirs=[
            str(p) for p in __import__("pathlib").Path(ur5.urdf).resolve().parents
        ][:6],
    )
    assert robot.n_arm == 6 and robot.platform.type == (2, 0)
    assert len(robot.visual_model.geometryObjects) > len(platform.wheels) + 1


def test_home_configuration_is_within_joint_limits(robot):
    from wbc.robots.presets import home_configuration

    q = home_configuration(robot)
    lo, hi = robot.arm_position_limits
    positions = robot.arm_positions(q)
    assert np.all(positions >= lo) and np.all(positions <= hi)
