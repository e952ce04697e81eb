"""What Formulation reuses between ticks gives the rows computed afresh.

The torque distribution M* against the weighted inverse of M̄ for the
weight of each tick (also a weight changed in place), and the rows of a
constraint on u against dt C.
"""

from __future__ import annotations

import functools

import numpy as np

import wbc.robots
from wbc.constraints import MotorVelocityLimit
from wbc.constraints.constraint import Bounds, Constraint
from wbc.controllers.formulation import Formulation
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks import PostureTask


@functools.cache
def _robot(name: str) -> MobileManipulator:
    return wbc.robots.load(name)


def _weighted_inverse(M: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """W⁻¹Mᵀ(MW⁻¹Mᵀ)⁻¹, written out."""
    W_inv = np.diag(1.0 / weight)
    return W_inv @ M.T @ np.linalg.inv(M @ W_inv @ M.T)


def test_the_torque_distribution_follows_the_weight_of_each_tick() -> None:
    """Over-actuated TIAGo Pro: M* for the default, a new and an in-place weight."""
    robot = _robot("tiago_pro")
    assert robot.n_motors > robot.nu  # over-actuated: M* depends on W
    task = PostureTask(robot, robot.arm_positions(robot.neutral()))
    rng = np.random.default_rng(15)
    weight = rng.uniform(0.5, 2.0, robot.n_motors)
    default = 1.0 / robot.motor_torque_limit**2
    for w in (None, weight, weight, None):
        state = RobotState(robot, robot.random_configuration(rng))
        f = Formulation(state, [task], [], 0.01, "torque", w)
        M_bar = robot.motor_rate_map(state.q).T
        expected = _weighted_inverse(M_bar, default if w is None else w)
        np.testing.assert_allclose(f.M_star, expected, rtol=1e-10, atol=1e-12)
        weight[0] *= 3.0  # in place: the next tick's weight differs


class _Rows(Constraint):
    """Fixed rows on u, read-only or fresh each tick."""

    def __init__(self, C: np.ndarray, fresh: bool) -> None:
        super().__init__("rows", 0)
        self.C, self.fresh = C, fresh
        self.C.setflags(write=False)

    def compute_bounds(self, state: RobotState, dt: float) -> Bounds:
        C = self.C.copy() if self.fresh else self.C
        return Bounds(C, -np.ones(C.shape[0]), np.ones(C.shape[0]), "u")

    def compute_inequalities(self, state: RobotState, dt: float):  # type: ignore[no-untyped-def]
        raise NotImplementedError


def test_rows_on_u_are_dt_c_at_every_tick_and_dt() -> None:
    robot = _robot("tiago")
    rng = np.random.default_rng(16)
    C = rng.standard_normal((4, robot.nu))
    task = PostureTask(robot, robot.arm_positions(robot.neutral()))
    for fresh in (False, True):
        constraint = _Rows(C.copy(), fresh)
        for dt in (0.01, 0.01, 0.002):
            u = rng.standard_normal(robot.nu)
            state = RobotState(robot, robot.random_configuration(rng), u)
            f = Formulation(state, [task], [constraint], dt, "torque")
            np.testing.assert_array_equal(f.rows.C, dt * C)  # u+ = u + dt u_dot
            np.testing.assert_array_equal(f.rows.upper, 1.0 - C @ u)
            np.testing.assert_array_equal(f.rows.lower, -1.0 - C @ u)


def test_the_motor_rows_at_torque_level_are_dt_m() -> None:
    robot = _robot("tiago")
    limit = MotorVelocityLimit(robot)
    rng = np.random.default_rng(17)
    task = PostureTask(robot, robot.arm_positions(robot.neutral()))
    for _ in range(3):
        state = RobotState(robot, robot.random_configuration(rng))
        f = Formulation(state, [task], [limit], 0.01, "torque")
        M = robot.motor_rate_map(state.q)
        np.testing.assert_array_equal(f.rows.C[: robot.n_motors], 0.01 * M)
