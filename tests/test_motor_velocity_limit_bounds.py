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
