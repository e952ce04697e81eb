"""The constraint types whose bounds never read the state's dynamics.

A torque-level tick may then compute the reduced dynamics (eq. 25) after the
constraints, in its compiled call, instead of before them
(:attr:`wbc.model.RobotState.computed_dynamics` is what a constraint such as
a torque-aware :class:`~wbc.constraints.JointPositionLimit` reads). Exact
types: a subclass, or a type not listed, may read them.
"""

from __future__ import annotations

from wbc.constraints.motor_acceleration_limit import MotorAccelerationLimit
from wbc.constraints.motor_torque_limit import MotorTorqueLimit
from wbc.constraints.motor_velocity_limit import MotorVelocityLimit
from wbc.constraints.obstacle_avoidance import ObstacleAvoidance
from wbc.constraints.platform_velocity_limit import PlatformVelocityLimit

DYNAMICS_FREE: frozenset[type] = frozenset(
    (
        MotorAccelerationLimit,
        MotorTorqueLimit,
        MotorVelocityLimit,
        ObstacleAvoidance,
        PlatformVelocityLimit,
    )
)
