"""Constraints: hard linear inequalities on u, u_dot or the motor torques."""

from wbc.constraints._braking import torque_braking_deceleration
from wbc.constraints.constraint import VARIABLES, Bounds, Constraint, Inequality
from wbc.constraints.joint_position_limit import JointPositionLimit
from wbc.constraints.motor_acceleration_limit import MotorAccelerationLimit
from wbc.constraints.motor_torque_limit import MotorTorqueLimit
from wbc.constraints.motor_velocity_limit import MotorVelocityLimit
from wbc.constraints.obstacle_avoidance import ObstacleAvoidance
from wbc.constraints.platform_velocity_limit import PlatformVelocityLimit

__all__ = [
    "VARIABLES",
    "Bounds",
    "Constraint",
    "Inequality",
    "JointPositionLimit",
    "MotorAccelerationLimit",
    "MotorTorqueLimit",
    "MotorVelocityLimit",
    "ObstacleAvoidance",
    "PlatformVelocityLimit",
    "torque_braking_deceleration",
]
