"""Tasks and potentials: residuals and Jacobians on the reduced velocity u.

Every task gives an error, a Jacobian on u and (torque level) a drift, so that
the controllers treat them alike; a potential is a task on all of u whose
desired velocity is the gradient-descent :math:`u_0` (paper §III.B).
"""

from wbc.tasks.force_task import ForceTask
from wbc.tasks.frame_task import AXIS_NAMES, FrameTask, parse_axes
from wbc.tasks.joint_limit_potential import JointLimitPotential
from wbc.tasks.manipulability_potential import ManipulabilityPotential
from wbc.tasks.obstacle import Distance, DistanceModel, Obstacle, RobotBody
from wbc.tasks.obstacle_distance_potential import ObstacleDistancePotential
from wbc.tasks.platform_task import PlatformTask
from wbc.tasks.posture_task import PostureTask, wrap_angle
from wbc.tasks.potential import Potential
from wbc.tasks.reduced_velocity_task import ReducedVelocityTask
from wbc.tasks.steering_task import SteeringTask
from wbc.tasks.task import Task

__all__ = [
    "AXIS_NAMES",
    "Distance",
    "DistanceModel",
    "FrameTask",
    "ForceTask",
    "JointLimitPotential",
    "ManipulabilityPotential",
    "Obstacle",
    "ObstacleDistancePotential",
    "PlatformTask",
    "PostureTask",
    "Potential",
    "ReducedVelocityTask",
    "RobotBody",
    "SteeringTask",
    "Task",
    "parse_axes",
    "wrap_angle",
]
