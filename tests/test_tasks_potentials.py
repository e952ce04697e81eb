"""Potentials: analytic gradients against central differences along pin.integrate."""

import coal
import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.exceptions import TaskDefinitionError
from wbc.model import RobotState
from wbc.robots.presets import home_configuration
from wbc.tasks import (
    JointLimitPotential,
    ManipulabilityPotential,
    Obstacle,
    ObstacleDistancePotential,
    RobotBody,
)
from wbc.tasks.obstacle import DistanceModel, point_jacobian


def gradient_fd(value, robot, q, h=1e-6):
    """Central differences of value(q) along each tangent direction."""
    grad = np.zeros(robot.nv)
    for k in range(robot.nv):
        dv = np.zeros(robot.nv)
        dv[k] = h
        plus = value(RobotState(robot, pin.integrate(robot.model, q, dv)))
        minus = value(RobotState(robot, pin.integrate(robot.model, q, -dv)))
        grad[k] = (plus - minus) / (2 * h)
    return grad


def check_gradient(potential, robot, q, atol):
    state = RobotState(robot, q)
    grad = potential.compute_gradient(state)
    assert grad.shape == (robot.nv,)
    np.testing.assert_allclose(
        grad, gradient_fd(potential.compute_value, robot, q), atol=atol
    )
    # as a task: error = S^T grad, desired velocity = -K S^T grad
    np.testing.assert_allclose(potential.compute_error(state), state.S.T @ grad)
    np.testing.assert_allclose(
        potential.compute_desired_velocity(state), -potential.gain * state.S.T @ grad
    )


def test_joint_limit_gradient(robot, rng):
    potential = JointLimitPotential(robot, gain=2.0)
    for _ in range(3):
        check_gradient(potential, robot, robot.random_configuration(rng), 1e-8)


@pytest.mark.parametrize("rows", ["position", "orientation", "pose"])
def test_manipulability_gradient(robot, rng, rows):
    potential = ManipulabilityPotential(robot, "ee", rows=rows)
    for _ in range(3):
        check_gradient(potential, robot, robot.random_configuration(rng), 1e-8)


@pytest.mark.parametrize("name", ["tiago", "pr2"])
def test_manipulability_gradient_on_presets(name, rng):
    """Prismatic torso (tiago) and a branching tree of two arms and a head (pr2)."""
    robot = wbc.robots.load(name)
    frame = wbc.robots.PRESETS[name].end_effector
    for rows in ("position", "pose"):
        potential = ManipulabilityPotential(robot, frame, rows=rows)
        check_gradient(potential, robot, robot.random_configuration(rng), 1e-7)


def test_manipulability_is_the_product_of_singular_values_and_ignores_the_base(
    robot, rng
):
    potential = ManipulabilityPotential(robot, "ee", rows="position")
    q = robot.random_configuration(rng)
    state = RobotState(robot, q)
    J = state.frame_jacobian("ee")[:3][:, robot.idx_v_arm]
    assert potential.compute_manipulability(state) == pytest.approx(
        np.sqrt(np.linalg.det(J @ J.T))
    )
    assert np.all(potential.compute_gradient(state)[robot.idx_v_platform] == 0.0)
    dv = np.zeros(robot.nv)
    dv[robot.idx_v_platform] = [0.3, -0.2, 0.7]
    moved = RobotState(robot, pin.integrate(robot.model, q, dv))
    assert potential.compute_value(moved) == pytest.approx(
        potential.compute_value(state)
    )


OBSTACLES = [
    Obstacle.sphere(0.2, [0.8, 0.2, 0.6], name="ball"),
    Obstacle.box(
        [0.3, 0.4, 0.5],
        pin.SE3(pin.exp3(np.array([0.1, 0.2, 0.3])), np.array([0.3, -0.7, 0.5])),
        name="crate",
    ),
    Obstacle.cylinder(0.1, 1.0, [-0.5, 0.3, 0.5], name="post"),
]


def test_obstacle_distance_gradients(robot, rng):
    bodies = [
        RobotBody("ee", 0.05),
        RobotBody(
            "arm_link3", 0.06, placement=pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.15]))
        ),
    ]
    potential = ObstacleDistancePotential(
        robot, bodies, OBSTACLES, influence_distance=2.0
    )
    model = potential.distances
    for _ in range(3):
        q = robot.random_configuration(rng, platform_extent=0.3)
        pairs = model.compute(RobotState(robot, q))
        for k, pair in enumerate(pairs):
            if pair.distance < 1e-3:
                continue

            def distance(s, k=k):
                return model.compute(s)[k].distance

            np.testing.assert_allclose(
                pair.gradient, gradient_fd(distance, robot, q), atol=1e-7
            )
            assert np.linalg.norm(pair.normal) == pytest.approx(1.0)
        if min(pair.distance for pair in pairs) < 0.05:
            continue  # the potential is clipped (and huge) in contact
        state = RobotState(robot, q)
        scale = max(1.0, np.abs(potential.compute_gradient(state)).max())
        np.testing.assert_allclose(
            potential.compute_gradient(state) / scale,
            gradient_fd(potential.compute_value, robot, q) / scale,
            atol=1e-6,
        )


def test_obstacle_distance_of_a_sphere_is_analytic(robot):
    q = robot.neutral()
    state = RobotState(robot, q)
    p = state.frame_placement("ee").translation
    ball = Obstacle.sphere(0.1, p + np.array([0.5, 0.0, 0.0]))
    model = ObstacleDistancePotential(robot, [RobotBody("ee", 0.05)], [ball]).distances
    (pair,) = model.compute(state)
    assert pair.distance == pytest.approx(0.5 - 0.15)
    np.testing.assert_allclose(pair.normal, [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(
        pair.gradient, -state.frame_jacobian("ee")[0], atol=1e-12
    )


def test_potential_parameter_errors(robot):
    with pytest.raises(TaskDefinitionError):
        ObstacleDistancePotential(robot, [RobotBody("ee")], [])
    with pytest.raises(TaskDefinitionError):
        ObstacleDistancePotential(
            robot, [RobotBody("ee")], OBSTACLES, influence_distance=-1
        )
    with pytest.raises(TaskDefinitionError):
        ManipulabilityPotential(robot, "ee", rows="xy")
    with pytest.raises(TaskDefinitionError):
        Obstacle.box([1.0, -1.0, 1.0], np.zeros(3))


# ---------------------------------------------------------- the distance kernel
def reference_pairs(model, state):
    """The pairs by the pre-kernel formula: (d, n, p_robot, p_obs, gradient).

    A fresh coal request (the model's settings), ``np.linalg.norm`` and
    ``J[:3] - np.cross(r, J[3:].T).T`` (:math:`v_p = v + \\omega \\times r`).
    """
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    request.gjk_tolerance = 1e-9
    request.epa_tolerance = 1e-9
    out = []
    for fid, body in zip(model._frames, model.bodies, strict=True):
        pose = state.frame_placement(fid) * body.placement
        tf = coal.Transform3s(np.asarray(pose.rotation), np.asarray(pose.translation))
        J = state.frame_jacobian(fid)
        origin = state.frame_placement(fid).translation
        for obstacle in model.obstacles:
            place = obstacle.placement
            otf = coal.Transform3s(
                np.asarray(place.rotation), np.asarray(place.translation)
            )
            result = coal.DistanceResult()
            d = coal.distance(body.geometry(), tf, obstacle.shape, otf, request, result)
            p_robot = np.array(result.getNearestPoint1())
            p_obs = np.array(result.getNearestPoint2())
            n = -np.array(result.normal)
            norm = float(np.linalg.norm(n))
            if norm < 1e-12:
                n = p_robot - p_obs
                norm = max(float(np.linalg.norm(n)), 1e-12)
            n = n / norm
            J_point = J[:3] - np.cross(p_robot - origin, J[3:].T).T
            out.append((float(d), n, p_robot, p_obs, J_point.T @ n))
    return out


def pr2_distance_cases():
    """PR2 with past_the_pole's bodies near the pole and three shapes, 6 states."""
    from wbc.scenarios import past_the_pole

    robot = wbc.robots.load("pr2")
    q0 = home_configuration(robot)
    state0 = RobotState(robot, q0)
    gripper = state0.frame_placement("r_gripper_palm_link").translation
    obstacles = [
        Obstacle.cylinder(0.06, 2.0, gripper + np.array([0.25, -0.1, 0.0]), "pole"),
        Obstacle.sphere(0.1, gripper + np.array([0.1, 0.3, -0.2]), "ball"),
        Obstacle.box(
            [0.3, 0.4, 0.5],
            pin.SE3(pin.exp3(np.array([0.1, 0.2, 0.3])), np.array([0.9, 0.4, 0.3])),
            "crate",
        ),
    ]
    model = DistanceModel(robot, past_the_pole.bodies(), obstacles)
    rng = np.random.default_rng(7)
    states = [state0]
    for _ in range(5):
        dv = 0.15 * rng.standard_normal(robot.nv)
        states.append(RobotState(robot, pin.integrate(robot.model, q0, dv)))
    return robot, model, states


def assert_same_pairs(pairs, reference):
    assert len(pairs) == len(reference)
    for pair, (d, n, p_robot, p_obs, gradient) in zip(pairs, reference, strict=True):
        assert pair.distance == d
        for got, want in (
            (pair.normal, n),
            (pair.robot_point, p_robot),
            (pair.obstacle_point, p_obs),
            (pair.gradient, gradient),
        ):
            assert got.shape == want.shape and got.tobytes() == want.tobytes()


def test_distances_equal_the_pre_kernel_formula_byte_for_byte(robot, rng):
    bodies = [
        RobotBody("ee", 0.05),
        RobotBody(
            "arm_link3", 0.06, placement=pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.15]))
        ),
        RobotBody("arm_link2", shape=coal.Box(0.1, 0.1, 0.3)),
    ]
    model = DistanceModel(robot, bodies, OBSTACLES)
    for _ in range(5):
        state = RobotState(robot, robot.random_configuration(rng, platform_extent=0.3))
        assert_same_pairs(model.compute(state), reference_pairs(model, state))
    pr2, model, states = pr2_distance_cases()
    for state in states:
        assert_same_pairs(model.compute(state), reference_pairs(model, state))


def test_point_jacobian_is_np_cross_byte_for_byte(rng):
    for nv in (1, 7, 28):
        J = rng.standard_normal((6, nv))
        r = rng.standard_normal(3)
        want = J[:3] - np.cross(r, J[3:].T).T
        for J_in in (J, np.asfortranarray(J)):
            got = point_jacobian(J_in, r)
            assert got.flags.c_contiguous and got.tobytes() == want.tobytes()


def test_pr2_distance_gradients_are_central_differences():
    robot, model, states = pr2_distance_cases()
    for state in states[:2]:
        for k, pair in enumerate(model.compute(state)):

            def distance(s, k=k):
                return model.compute(s)[k].distance

            np.testing.assert_allclose(
                pair.gradient, gradient_fd(distance, robot, state.q), atol=1e-6
            )


def test_distances_are_memoised_on_the_state_object_only():
    robot, model, states = pr2_distance_cases()
    first = model.compute(states[1])
    again = model.compute(states[1])
    assert again == first and all(a is b for a, b in zip(again, first, strict=True))
    with pytest.raises(ValueError):
        first[0].gradient[0] = 0.0  # shared: read-only
    twin = RobotState(robot, states[1].q)  # equal q, another state: computed anew
    assert all(a is not b for a, b in zip(model.compute(twin), first, strict=True))
    assert_same_pairs(model.compute(twin), reference_pairs(model, twin))
    other = model.compute(states[2])
    assert_same_pairs(other, reference_pairs(model, states[2]))
    assert_same_pairs(model.compute(states[1]), reference_pairs(model, states[1]))


def test_obstacle_potential_gradient_is_the_pre_kernel_sum_byte_for_byte():
    robot, model, states = pr2_distance_cases()
    potential = ObstacleDistancePotential(
        robot, model.bodies, model.obstacles, influence_distance=0.6, name="obstacle"
    )
    active = 0
    for state in states:
        want = np.zeros(robot.nv)
        value = 0.0
        for d, _, _, _, gradient in reference_pairs(model, state):
            if 1e-3 <= d < 0.6:
                want -= (1.0 / d - 1.0 / 0.6) / d**2 * gradient
                active += 1
            if max(d, 1e-3) < 0.6:
                value += 0.5 * (1.0 / max(d, 1e-3) - 1.0 / 0.6) ** 2
        assert potential.compute_gradient(state).tobytes() == want.tobytes()
        assert potential.compute_value(state) == value
    assert active >= len(states)  # pairs within d0 on every state, on average
