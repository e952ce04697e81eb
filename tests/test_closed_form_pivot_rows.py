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
def test_pivot_rows_scale_the_task_term_too(name):
    """Rows after the n_motors motor rows scale the task term (stage 1) too.

    Where the command without pivot rows keeps them, the command is the
    same; where it breaks them, the task term slows down until they hold
    (the joint clamps of stage 2 only touch arm joints, which the pivot rows
    do not involve). Either way the motor rates keep the ratings.
    """
    robot = wbc.robots.load(name)
    rng = np.random.default_rng(3)
    q0 = home_configuration(robot)
    ee = wbc.robots.PRESETS[name].end_effector
    plain = MotorVelocityLimit(robot)
    pivot = MotorVelocityLimit(robot, pivot_rows=True)
    n = robot.n_motors
    same = scaled = 0
    for _ in range(20):
        u = 0.3 * rng.normal(size=robot.nu)
        state = RobotState(robot, q0, u)
        bounds = pivot.compute_bounds(state, DT)
        assert bounds.C.shape[0] > n
        goal = state.frame_placement(ee).translation + rng.normal(size=3) * 0.5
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
        value = bounds.C[n:] @ commands[0]
        if np.all((value <= bounds.upper[n:]) & (value >= bounds.lower[n:])):
            np.testing.assert_allclose(commands[1], commands[0], rtol=0, atol=1e-12)
            same += 1
        else:
            value = bounds.C[n:] @ commands[1]
            assert np.all(value <= bounds.upper[n:] + 1e-9)
            assert np.all(value >= bounds.lower[n:] - 1e-9)
            scaled += 1
        rates = state.motor_rate_map @ commands[1]
        assert np.all(np.abs(rates) <= pivot.rate_max + 1e-9)
    # PR2's pivot rows (its castor spin ratings are high) bind in none of these
    assert same > 0 and (scaled > 0 or name == "pr2"), (same, scaled)
