"""Potentials: analytic gradients against central differences along pin.integrate."""

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.exceptions import TaskDefinitionError
from wbc.model import RobotState
from wbc.tasks import (
    JointLimitPotential,
    ManipulabilityPotential,
    Obstacle,
    ObstacleDistancePotential,
    RobotBody,
)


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
