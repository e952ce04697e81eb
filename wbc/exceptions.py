"""Every error wbc raises on purpose, and its one warning class.

Errors are raised when an object is built, never inside the control loop: a
controller that meets a fault while running returns a safe command and a status
that names the cause instead.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class WbcError(Exception):
    """Base class of every error wbc raises on purpose."""


class WbcWarning(UserWarning):
    """Warnings wbc emits (the library never prints)."""


class ModelDefinitionError(WbcError, ValueError):
    """A robot, wheel or platform parameter is wrong (size, sign, NaN, ...)."""


class UnsupportedWheelSet(ModelDefinitionError):
    """A wheel set matches none of the five feasible platform types."""


class NameNotFound(WbcError, KeyError):
    """A name (frame, joint, mode, solver, preset) is not known.

    The message lists the closest known names.
    """

    kind = "name"

    def __init__(self, name: str, available: Iterable[str]) -> None:
        self.name = name
        self.available = sorted(available)
        close = difflib.get_close_matches(name, self.available, n=5, cutoff=0.4)
        hint = f"; closest: {', '.join(close)}" if close else ""
        shown = ", ".join(self.available[:12])
        more = "" if len(self.available) <= 12 else f", ... ({len(self.available)})"
        super().__init__(f"unknown {self.kind} {name!r}{hint} (known: {shown}{more})")

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class FrameNotFound(NameNotFound):
    """A frame name is not in the robot model."""

    kind = "frame"


class JointNotFound(NameNotFound):
    """A joint name is not in the robot model."""

    kind = "joint"


class PresetNotFound(NameNotFound):
    """A robot preset name is unknown."""

    kind = "robot preset"


class ScenarioNotFound(NameNotFound):
    """A scenario name is unknown."""

    kind = "scenario"


class ControllerNotFound(NameNotFound):
    """A controller name is unknown."""

    kind = "controller"


class LevelNotFound(NameNotFound):
    """A control level is unknown or not supported by a scenario."""

    kind = "control level"


class TaskDefinitionError(WbcError, ValueError):
    """A task was given a wrong parameter (gain, weight, target, axes)."""


class TrajectoryDefinitionError(TaskDefinitionError):
    """A trajectory was given a wrong parameter (pose, duration, radius, rate)."""


class ConstraintDefinitionError(WbcError, ValueError):
    """A constraint was given a wrong parameter (limits, sizes, signs)."""


class ControllerDefinitionError(WbcError, ValueError):
    """A controller was given a wrong parameter (solver, damping, levels)."""


class MissionDefinitionError(WbcError, ValueError):
    """A mission names unknown modes, has no initial mode or bad thresholds."""


class VisualizationError(WbcError, ValueError):
    """A playback or figure was given a wrong input (shape, kind, camera)."""


class QPBackendError(WbcError, RuntimeError):
    """A QP solver failed; controllers catch it and return a safe command."""
