"""Small pieces every scenario uses: motor limits per level, obstacles, poses."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc.constraints import (
    Constraint,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.simulation.environment import Environment
from wbc.tasks.obstacle import DistanceModel, Obstacle, RobotBody


def motor_limits(
    robot: MobileManipulator, level: str, velocity_scale: float = 1.0
) -> list[Constraint]:
    r"""The motors' rated limits as hard constraints for ``level``.

    Velocity level: :math:`|M(q)u| \le \dot q_{max}` (motor rates). Torque
    level: the same on the velocity reached after the tick, and
    :math:`|\Gamma| \le \Gamma_{max}`.

    Args:
        robot: The robot.
        level: ``"velocity"`` or ``"torque"``.
        velocity_scale: Fraction of the rated speeds to allow (margin) [].
    """
    limits: list[Constraint] = [MotorVelocityLimit(robot, scale=velocity_scale)]
    if level == "torque":
        limits.append(MotorTorqueLimit(robot))
    return limits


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
