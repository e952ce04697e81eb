"""Small pieces every scenario uses: motor limits, metrics, obstacles, poses."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc.constraints import (
    Constraint,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.simulation.environment import Environment
from wbc.tasks.obstacle import DistanceModel, Obstacle, RobotBody

ACCELERATION_TIME = 0.2  # [s] a motor reaches its rated speed from rest in this time


def motor_limits(
    robot: MobileManipulator,
    level: str,
    velocity_scale: float = 1.0,
    acceleration_time: float | None = ACCELERATION_TIME,
) -> list[Constraint]:
    r"""The motors' rated limits as hard constraints for ``level``.

    Velocity level: :math:`|M(q)u| \le \dot q_{max}` (motor rates) and
    :math:`|\ddot q_{mot}| \le \dot q_{max} / T_a` (no motor goes from rest
    to full speed faster than :math:`T_a`). Torque level: the rate limits on
    the velocity reached after the tick, and :math:`|\Gamma| \le
    \Gamma_{max}` (the torques bound the accelerations).

    Args:
        robot: The robot.
        level: ``"velocity"`` or ``"torque"``.
        velocity_scale: Fraction of the rated speeds to allow (margin) [].
        acceleration_time: :math:`T_a` [s]; None: no acceleration limit.
    """
    limits: list[Constraint] = [MotorVelocityLimit(robot, scale=velocity_scale)]
    if level == "torque":
        limits.append(MotorTorqueLimit(robot))
    elif acceleration_time is not None:
        limits.append(
            MotorAccelerationLimit(
                robot, robot.motor_velocity_limit * velocity_scale / acceleration_time
            )
        )
    return limits


def motor_rate_metric(robot: MobileManipulator, q: npt.ArrayLike) -> np.ndarray:
    r"""Metric on u that weighs each motor by its rated speed, (nu, nu).

    .. math::

        W = M^T \mathrm{diag}(\dot q_{max})^{-2} M + \epsilon I, \qquad
        u^T W u = \sum_i (\dot q_{mot,i} / \dot q_{max,i})^2 + \epsilon |u|^2

    with :math:`M = M(q)` the motor-rate map at ``q`` and :math:`\epsilon`
    1e-6 of the mean diagonal. The weighted pseudo-inverse :math:`\bar B^\star`
    of eq. 18 then shares a motion among the motors by their speed, so a slow
    motor (a torso lift at 0.07 m/s) is not asked as much as a wheel.
    """
    state = RobotState(robot, np.asarray(q, dtype=float), np.zeros(robot.nu))
    M = state.motor_rate_map
    W = M.T @ (M / robot.motor_velocity_limit[:, None] ** 2)
    return W + 1e-6 * np.trace(W) / robot.nu * np.eye(robot.nu)


def default_controller_options(
    controller: str, level: str, robot: MobileManipulator, q0: npt.ArrayLike
) -> dict[str, Any]:
    """Options the scenarios give a controller unless the caller overrides them.

    The closed form at velocity level uses :func:`motor_rate_metric` (at the
    initial configuration); everything else keeps its defaults.
    """
    if controller == "closed_form" and level == "velocity":
        return {"metric": motor_rate_metric(robot, q0)}
    return {}


def task_obstacles(environment: Environment) -> list[Obstacle]:
    """The environment's obstacles as distance-model obstacles (coal shapes)."""
    return [
        Obstacle(shape=o.coal_shape(), placement=o.placement(), name=o.name)
        for o in environment.obstacles
    ]


def distance_model(
    robot: MobileManipulator, bodies: Sequence[RobotBody], environment: Environment
) -> DistanceModel | None:
    """Robot bodies against the environment's obstacles (None without obstacles)."""
    obstacles = task_obstacles(environment)
    if not obstacles or not bodies:
        return None
    return DistanceModel(robot, list(bodies), obstacles)


def frame_pose(robot: MobileManipulator, q: npt.ArrayLike, frame: str) -> pin.SE3:
    """Pose of ``frame`` in the world at configuration ``q``."""
    state = RobotState(robot, np.asarray(q, dtype=float), np.zeros(robot.nu))
    return pin.SE3(state.frame_placement(frame))


def with_platform_pose(
    robot: MobileManipulator, q: npt.ArrayLike, x: float, y: float, theta: float
) -> np.ndarray:
    """A copy of ``q`` with the platform at (x [m], y [m], theta [rad])."""
    out = np.array(q, dtype=float)
    joint = robot.model.joints[robot.model.getJointId("root_joint")]
    i = joint.idx_q
    out[i : i + 4] = [x, y, np.cos(theta), np.sin(theta)]
    return out
