"""wbc: reactive whole-body control of wheeled mobile manipulators."""

from wbc.exceptions import WbcError, WbcWarning
from wbc.model import (
    CenteredWheel,
    FixedWheel,
    MobileManipulator,
    OffCenteredWheel,
    Platform,
    RobotState,
    SwedishWheel,
)

__version__ = "0.1.0"

__all__ = [
    "CenteredWheel",
    "FixedWheel",
    "MobileManipulator",
    "OffCenteredWheel",
    "Platform",
    "RobotState",
    "SwedishWheel",
    "WbcError",
    "WbcWarning",
    "__version__",
]
