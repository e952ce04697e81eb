"""RobotState computes the steering angles once and hands them (and Ṡ) on.

S, Ṡ and the drift Jacobian of a state are checked against the robot's
methods called from scratch and against finite differences.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState


@functools.cache
def _preset(name: str) -> MobileManipulator:
    return wbc.robots.load(name)


@pytest.fixture(params=sorted(wbc.robots.PRESETS))
def preset(request: pytest.FixtureRequest) -> MobileManipulator:
    return _preset(request.param)


def test_the_state_terms_are_the_robots(preset: MobileManipulator) -> None:
    """The same floats as the robot's methods without the hints, in any read order."""
    robot = preset
    rng = np.random.default_rng(12)
    for k in range(6):
        q = robot.random_configuration(rng)
        u = rng.standard_normal(robot.nu)
        state = RobotState(robot, q, u)
        if k % 2:  # the Jacobian first: it computes S_dot on the way
            state.drift_jacobian  # noqa: B018
        np.testing.assert_array_equal(state.S, robot.S(q))
        np.testing.assert_array_equal(state.S_dot, robot.S_dot(q, u))
        np.testing.assert_array_equal(state.drift_jacobian, robot.drift_jacobian(q, u))
        np.testing.assert_array_equal(state.steering_angles, robot.steering_angles(q))
        assert not state.steering_angles.flags.writeable


def test_s_dot_and_the_drift_jacobian_are_derivatives(
    preset: MobileManipulator,
) -> None:
    """Ṡ = dS/dt along v = S u; J = d(Ṡ(u) u)/du (central differences)."""
    robot = preset
    rng = np.random.default_rng(13)
    h = 1e-6
    for _ in range(4):
        q = robot.random_configuration(rng)
        u = rng.standard_normal(robot.nu)
        state = RobotState(robot, q, u)
        v = robot.S(q) @ u
        plus = pin.integrate(robot.model, q, h * v)
        minus = pin.integrate(robot.model, q, -h * v)
        numeric = (robot.S(plus) - robot.S(minus)) / (2 * h)
        np.testing.assert_allclose(state.S_dot, numeric, atol=1e-6)
        J = np.empty((robot.nv, robot.nu))
        for j in range(robot.nu):
            e = np.zeros(robot.nu)
            e[j] = h
            J[:, j] = (
                robot.S_dot(q, u + e) @ (u + e) - robot.S_dot(q, u - e) @ (u - e)
            ) / (2 * h)
        np.testing.assert_allclose(state.drift_jacobian, J, atol=1e-6)


def test_the_partials_are_one_fill_per_steering_joint(
    preset: MobileManipulator,
) -> None:
    """fill_partials row k = fill of Ṡ with the rates e_k (bit for bit), = dS/dβ_k."""
    robot = preset
    if robot.platform.n_steered == 0:  # S constant: Ṡ and its partials are zero
        q = robot.random_configuration(np.random.default_rng(14))
        u = np.ones(robot.nu)
        np.testing.assert_array_equal(robot.S_dot(q, u), 0.0)
        np.testing.assert_array_equal(robot.drift_jacobian(q, u), 0.0)
        return
    from wbc.model import _rate_maps_kernel as kernel

    floats, header = robot._kernel_constants  # type: ignore[misc]
    n = robot.platform.n_steered
    rng = np.random.default_rng(14)
    h = 1e-6
    for _ in range(4):
        q = robot.random_configuration(rng)
        steering = robot.steering_angles(q)
        partials = np.zeros((n, robot.nv * robot.nu))
        kernel.fill_partials(steering, floats, header, robot._flat_maps, partials)
        for k in range(n):
            one = np.zeros(robot.nv * robot.nu)
            unit = np.zeros(n)
            unit[k] = 1.0
            kernel.fill(
                steering, unit, floats, header, robot._flat_maps, np.zeros(0), one
            )
            np.testing.assert_array_equal(partials[k], one)
            step = np.zeros(n)
            step[k] = h
            numeric = (
                robot._fill_S(steering + step) - robot._fill_S(steering - step)
            ) / (2 * h)
            np.testing.assert_allclose(
                partials[k].reshape(robot.nv, robot.nu), numeric, atol=1e-6
            )
