"""The closed form reads the motor rows of a MotorVelocityLimit with pivot rows."""

from __future__ import annotations

import numpy as np
import pytest

import wbc.robots
from wbc.constraints import JointPositionLimit, MotorVelocityLimit
from wbc.controllers import ClosedFormController
from wbc.model import RobotState
from wbc.robots.presets import home_configuration
from wbc.tasks import FrameTask, PostureTask

DT = 1e-3


@pytest.mark.parametrize("name", ["pr2", "trike_panda"])
def test_pivot_rows_leave_the_motor_scaling_unchanged(name):
    """Rows after the n_motors motor rows: the same command, within the ratings.

    The closed form scales the task term by the motor rows (the first
    n_motors of the bounds); pivot rows (driven castors) follow them and are
    only reported. So the command equals the one without pivot rows, and its
    motor rates keep the ratings.
    """
    robot = wbc.robots.load(name)
    rng = np.random.default_rng(3)
    q0 = home_configuration(robot)
    ee = wbc.robots.PRESETS[name].end_effector
    plain = MotorVelocityLimit(robot)
    pivot = MotorVelocityLimit(robot, pivot_rows=True)
    for _ in range(5):
        u = 0.3 * rng.normal(size=robot.nu)
        state = RobotState(robot, q0, u)
        assert pivot.compute_bounds(state, DT).C.shape[0] > robot.n_motors
        goal = state.frame_placement(ee).translation + rng.normal(size=3) * 0.2
        tasks = [
            FrameTask(robot, ee, goal, axes="position", gain=10.0),
            PostureTask(robot, robot.arm_positions(q0), weight=1e-2),
        ]
        commands = []
        for limit in (plain, pivot):
            command, status = ClosedFormController().compute_command(
                state, tasks, [limit, JointPositionLimit(robot)], DT
            )
            assert "braking" not in status.message, status.message
            commands.append(command.u)
        np.testing.assert_allclose(commands[1], commands[0], rtol=0, atol=1e-12)
        rates = state.motor_rate_map @ commands[1]
        assert np.all(np.abs(rates) <= pivot.rate_max + 1e-9)
