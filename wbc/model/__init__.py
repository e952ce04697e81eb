"""The unified kinematic and dynamic model of wheeled mobile manipulators."""

from wbc.model.platform import FEASIBLE_TYPES, Platform
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.model.wheel import (
    CenteredWheel,
    FixedWheel,
    OffCenteredWheel,
    SwedishWheel,
    Wheel,
    WheelKind,
)

__all__ = [
    "FEASIBLE_TYPES",
    "CenteredWheel",
    "FixedWheel",
    "MobileManipulator",
    "OffCenteredWheel",
    "Platform",
    "RobotState",
    "SwedishWheel",
    "Wheel",
    "WheelKind",
]
