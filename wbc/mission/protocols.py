"""The little the mission layer needs from tasks, controllers and clocks.

The mission package does not import the task, controller or trajectory
packages: anything with these attributes works (``typing.Protocol``).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class TaskLike(Protocol):
    """What a mode, a condition and the blending read from a task.

    Attributes:
        name: Unique name (logs key task errors by it).
        weight: Scalar or per-coordinate weight; blending multiplies it.
        priority: Hierarchy level, 0 the highest.
    """

    name: str
    weight: Any
    priority: int

    def compute_error(self, state: Any) -> np.ndarray:
        """Task error (k,) in the task's ``error_unit``."""
        ...


@runtime_checkable
class SaturationStatus(Protocol):
    """A controller status: ``alpha_s`` in [0, 1], 1 = full margin, 0 = saturated."""

    alpha_s: float


@runtime_checkable
class RateControlled(Protocol):
    """A reference whose speed of execution can be scaled (a clock, a filter)."""

    def set_rate(self, rate: float, dt: float | None = None) -> None:
        """Set the speed ratio ``r`` in (0, 1]; ``dt`` [s] since the last call."""
        ...
