"""Motor ratings are never given up to satisfy a contradictory constraint.

MotorVelocityLimit is not relaxable by default (like MotorTorqueLimit): when a
user constraint asks for a motor rate beyond the rating, the QP controllers
relax the user constraint if it is relaxable, else brake; the command stays
within the rating either way, and the status names what happened.
"""

from __future__ import annotations

import numpy as np
import pytest

from wbc.constraints import Constraint, MotorVelocityLimit
from wbc.constraints.constraint import Bounds, Inequality
from wbc.controllers import HierarchicalQPController, WeightedQPController
from wbc.model import MobileManipulator, RobotState
from wbc.tasks import PostureTask

DT = 1e-3


class FirstJointAtLeast(Constraint):
    """u_m[0] >= rate: the first arm joint turns at least this fast [rad/s]."""

    def __init__(self, robot: MobileManipulator, rate: float, relaxable: bool) -> None:
        super().__init__("first_joint_at_least", priority=1, relaxable=relaxable)
        self.row = np.zeros((1, robot.nu))
        self.row[0, robot.idx_u_arm[0]] = 1.0
        self.rate = rate

    def compute_inequalities(self, state: RobotState, dt: float) -> Inequality:
        return Inequality(G=-self.row, h=np.array([-self.rate]), variable="u")

    def compute_bounds(self, state: RobotState, dt: float) -> Bounds:
        return Bounds(self.row, np.array([self.rate]), np.array([np.inf]), "u")


def test_motor_velocity_limit_is_not_relaxable_by_default(robot):
    assert not MotorVelocityLimit(robot).relaxable
    assert MotorVelocityLimit(robot, relaxable=True).relaxable


@pytest.mark.parametrize(
    "controller_class", [WeightedQPController, HierarchicalQPController]
)
@pytest.mark.parametrize("relaxable", [True, False])
def test_a_contradictory_constraint_never_pushes_a_motor_past_its_rating(
    robot, rng, controller_class, relaxable
):
    limit = MotorVelocityLimit(robot)
    first = int(np.flatnonzero(robot.motor_v_index == robot.idx_v_arm[0])[0])
    rating = limit.rate_max[first]
    demand = FirstJointAtLeast(robot, 2.0 * rating, relaxable)  # twice the rating
    controller = controller_class()
    task = PostureTask(robot, target=np.zeros(robot.n_arm), gain=1.0, priority=1)
    for _ in range(5):
        state = RobotState(robot, robot.random_configuration(rng))
        command, status = controller.compute_command(state, [task], [limit, demand], DT)
        rates = state.motor_rate_map @ command.u
        assert np.all(np.abs(rates) <= limit.rate_max + 1e-7)
        assert np.isfinite(command.u).all()
        assert not status.ok
        if relaxable:  # the user constraint gave way, by the excess over the rating
            assert status.relaxed == ("first_joint_at_least",)
            assert rates[first] == pytest.approx(rating, abs=1e-6)
        else:  # nothing can hold both: the robot brakes and says why
            assert "first_joint_at_least" in status.message


def test_motor_rates_stay_within_ratings_after_the_tick_on_steered_bases(rng):
    """With steered wheels M(q) changes during the tick; the bound holds at its end.

    A task asks for twice a velocity at 99 % of the ratings; with acceleration
    limits the command stays close to it. Applied for one tick
    (q+ = q + dt S u), the motor rates of the command at q+ are within the
    ratings to second order in dt (the bounds as given are not enough on a
    steered drive wheel: 2e-3 rad/s over without the end-of-tick bound).
    """
    import pinocchio as pin

    import wbc.robots
    from wbc.constraints import MotorAccelerationLimit
    from wbc.tasks import ReducedVelocityTask

    robot = wbc.robots.load("trike_panda")
    limit = MotorVelocityLimit(robot)
    acceleration = MotorAccelerationLimit(robot, 5.0 * robot.motor_velocity_limit)
    controller = WeightedQPController()
    worst_now = worst_after = -np.inf
    for _ in range(20):
        q = robot.random_configuration(rng)
        u = rng.normal(size=robot.nu)
        u *= 0.99 / np.max(np.abs(robot.motor_rate_map(q) @ u) / limit.rate_max)
        state = RobotState(robot, q, u)
        task = ReducedVelocityTask(robot, velocity=2.0 * u)
        command, _ = controller.compute_command(
            state, [task], [limit, acceleration], DT
        )
        q_next = pin.integrate(robot.model, q, state.S @ command.u * DT)
        now = np.abs(state.motor_rate_map @ command.u) - limit.rate_max
        after = np.abs(robot.motor_rate_map(q_next) @ command.u) - limit.rate_max
        worst_now = max(worst_now, float(now.max()))
        worst_after = max(worst_after, float(after.max()))
    assert worst_now <= 1e-7
    assert worst_after <= 1e-6 * limit.rate_max.max()
