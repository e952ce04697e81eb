"""PlatformVelocityLimit: |u_mobp| within its bound under a task that asks more."""

import numpy as np
import pytest
from conftest import arm_home, make_test_robot

from wbc.constraints import MotorVelocityLimit, PlatformVelocityLimit
from wbc.controllers import HierarchicalQPController, WeightedQPController
from wbc.exceptions import ConstraintDefinitionError
from wbc.model import RobotState
from wbc.tasks import PlatformTask

DT = 0.01  # [s]


@pytest.fixture(scope="module", params=[(2, 0), (1, 2)])
def robot(request):
    return make_test_robot(*request.param)


def _fast_platform_task(robot):
    """A platform target 5 m ahead and turned, with a high gain (fast motion)."""
    return PlatformTask(robot, target=[5.0, 3.0, 1.0], gain=20.0)


@pytest.mark.parametrize(
    "controller_type", [WeightedQPController, HierarchicalQPController]
)
@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_the_bound_holds_and_binds(robot, controller_type, level):
    state = RobotState(robot, arm_home(robot))  # steering at 0: not singular
    tasks = [_fast_platform_task(robot)]
    free = controller_type(level=level).compute_command(
        state, tasks, [MotorVelocityLimit(robot)], DT
    )[0]
    wanted = np.abs(free.u[robot.idx_u_mobp]).max()
    limit = 0.5 * wanted  # the task asks twice the bound
    assert limit > 1e-3
    command, status = controller_type(level=level).compute_command(
        state,
        tasks,
        [MotorVelocityLimit(robot), PlatformVelocityLimit(robot, limit)],
        DT,
    )
    assert np.abs(command.u[robot.idx_u_mobp]).max() <= limit + 1e-7
    assert np.abs(command.u[robot.idx_u_mobp]).max() >= limit - 1e-6  # it binds
    assert "platform_velocity_limit" in status.active_constraints


def test_bad_limits_are_named(robot):
    with pytest.raises(ConstraintDefinitionError, match="> 0"):
        PlatformVelocityLimit(robot, 0.0)
    with pytest.raises(ConstraintDefinitionError, match="> 0"):
        PlatformVelocityLimit(robot, np.nan)
    with pytest.raises(ConstraintDefinitionError, match="u_mobp"):
        PlatformVelocityLimit(robot, np.ones(robot.delta_mob + 1))
