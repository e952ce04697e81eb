"""MissionContext: what conditions can measure at one tick."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class MissionContext:
    """The measurements a mission's conditions read, built by the caller each tick.

    Attributes:
        t: Time [s].
        state: The robot state (a ``RobotState`` in a simulation; anything in
            tests); tasks compute their error from it.
        measured_force: Measured contact force (3,) [N], world frame.
        extras: Any other named measurement (distances, flags, ...).
        time_in_mode: Time since the current mode was entered [s]; filled in
            by :meth:`Mission.step`.
        mode: Name of the current mode; filled in by :meth:`Mission.step`.
    """

    t: float
    state: Any = None
    measured_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    extras: Mapping[str, Any] = field(default_factory=dict)
    time_in_mode: float = 0.0
    mode: str = ""

    def __post_init__(self) -> None:
        force = np.array(self.measured_force, dtype=float).reshape(3)
        force.flags.writeable = False
        object.__setattr__(self, "measured_force", force)
        object.__setattr__(self, "t", float(self.t))
