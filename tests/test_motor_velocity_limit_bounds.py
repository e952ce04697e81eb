"""MotorVelocityLimit's bounds at any state: the motor rate map of that state.

The rows are checked against M^T S(q) computed afresh from the model; a
robot without steered wheels shares one Bounds between ticks.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import wbc.robots
from wbc.constraints import MotorVelocityLimit
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState


@functools.cache
def _preset(name: str) -> MobileManipulator:
    return wbc.robots.load(name)


@pytest.fixture(params=sorted(wbc.robots.PRESETS))
def preset(request: pytest.FixtureRequest) -> MobileManipulator:
    return _preset(request.param)


@pytest.mark.parametrize("dt", [0.0, 0.01])
def test_the_motor_rows_are_the_rate_map_of_the_state(
    preset: MobileManipulator, dt: float
) -> None:
    robot = preset
    limit = MotorVelocityLimit(robot, scale=0.9)
    rate_max = 0.9 * robot.motor_velocity_limit
    rng = np.random.default_rng(7)
    steered = robot.platform.n_steered > 0
    for _ in range(6):
        q = robot.random_configuration(rng)
        state = RobotState(robot, q, rng.standard_normal(robot.nu))
        bounds = limit.compute_bounds(state, dt)
        n = robot.n_motors
        S = robot.S(q)
        np.testing.assert_array_equal(bounds.C[:n], S[robot.motor_v_index])
        assert bounds.variable == "u"
        if not steered or dt == 0.0:  # no drift: the ratings themselves
            np.testing.assert_allclose(bounds.upper[:n], rate_max, rtol=1e-15)
            np.testing.assert_allclose(bounds.lower[:n], -rate_max, rtol=1e-15)
        else:  # tightened on the side the rates drift to, never loosened
            assert np.all(bounds.upper[:n] <= rate_max * (1 + 1e-15))
            assert np.all(bounds.lower[:n] >= -rate_max * (1 + 1e-15))
        if not steered:  # shared between ticks: nobody may write it
            for array in bounds[:3]:
                assert not array.flags.writeable


def test_a_robot_without_steering_shares_one_bounds(preset: MobileManipulator) -> None:
    robot = preset
    limit = MotorVelocityLimit(robot)
    rng = np.random.default_rng(8)
    states = [
        RobotState(
            robot, robot.random_configuration(rng), rng.standard_normal(robot.nu)
        )
        for _ in range(2)
    ]
    first, second = (limit.compute_bounds(s, 0.01) for s in states)
    assert (first is second) == (robot.platform.n_steered == 0)


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"pivot_rows": True},
        {"end_of_tick": True},
        {"pivot_rows": True, "end_of_tick": True},
    ],
    ids=["motor", "pivot", "end_of_tick", "both"],
)
def test_the_compiled_rows_are_the_numpy_ones(
    preset: MobileManipulator, options: dict[str, bool]
) -> None:
    """Steered bases: _motor_velocity_kernel.rows gives numpy's floats, bit for bit."""
    robot = preset
    pivot, end = options.get("pivot_rows", False), options.get("end_of_tick", False)
    compiled = MotorVelocityLimit(robot, scale=0.8, pivot_rows=pivot, end_of_tick=end)
    reference = MotorVelocityLimit(robot, scale=0.8, pivot_rows=pivot, end_of_tick=end)
    reference._kernel_constants = None  # the numpy version
    rng = np.random.default_rng(9)
    for _ in range(10):
        q = robot.random_configuration(rng)
        u = 2.0 * rng.standard_normal(robot.nu)
        for dt in (0.01, 0.0):
            got = compiled.compute_bounds(RobotState(robot, q, u), dt)
            want = reference.compute_bounds(RobotState(robot, q, u), dt)
            for a, b in zip(got[:3], want[:3], strict=True):
                assert a.shape == b.shape
                np.testing.assert_array_equal(a, b)


def test_the_end_of_tick_rows_are_the_linearised_rates(
    preset: MobileManipulator,
) -> None:
    """Rows after the pivots: M_m + dt J_m, bounds around dt Ṡ_m u (model terms)."""
    robot = preset
    limit = MotorVelocityLimit(robot, end_of_tick=True)
    moving = limit._moving
    if moving.size == 0:  # no steered wheel: the rows are the motor rows alone
        assert robot.platform.n_steered == 0
        state = RobotState(robot, robot.neutral(), np.ones(robot.nu))
        plain = MotorVelocityLimit(robot).compute_bounds(state, 0.01)
        with_rows = limit.compute_bounds(state, 0.01)
        for a, b in zip(with_rows[:3], plain[:3], strict=True):
            np.testing.assert_array_equal(a, b)
        return
    rng = np.random.default_rng(10)
    dt = 0.01
    for _ in range(5):
        q = robot.random_configuration(rng)
        u = rng.standard_normal(robot.nu)
        bounds = limit.compute_bounds(RobotState(robot, q, u), dt)
        rows = robot.motor_v_index[moving]
        J = robot.drift_jacobian(q, u)
        E = robot.S(q)[robot.motor_v_index][moving] + dt * J[rows]
        delta = dt * robot.S_dot(q, u).dot(u)[rows]
        c = robot.motor_velocity_limit[moving]
        np.testing.assert_allclose(bounds.C[-moving.size :], E, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(
            bounds.lower[-moving.size :], np.minimum(delta - c, 0.0), atol=1e-14
        )
        np.testing.assert_allclose(
            bounds.upper[-moving.size :], np.maximum(delta + c, 0.0), atol=1e-14
        )
