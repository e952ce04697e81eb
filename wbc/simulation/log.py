"""SimulationLog: what a run records per tick, as numpy arrays at the end."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class SimulationLog:
    """Per-tick records of a run.

    Every ``record`` call appends one row per key; :meth:`array` stacks a key
    into a numpy array of shape (T, ...). Standard keys (all SI units):

    - ``t`` [s]; ``q`` (nq,); ``u`` (nu,); ``command`` (nu or n_motors,)
    - ``motor_rate`` (n_motors,) [rad/s or m/s]; ``motor_torque`` (n_motors,)
      [N·m or N] (torque level only)
    - ``alpha_s`` []; ``ok`` (bool); ``solve_time`` [s]
    - ``task_error/<task name>`` (norm, in the task's unit)
    - ``mode`` (str); ``active_constraints`` (tuple of str); ``message`` (str)
    - ``contact_force`` (3,) [N] world frame, the force the robot applies on
      the environment; ``contact_point`` (3,) [m] world position where it acts;
      ``min_obstacle_distance`` [m]
    - ``target/<name>`` (3,) [m] world positions to draw

    Attributes:
        robot_name: Name of the simulated robot.
        dt: Control period [s].
        metadata: Free-form run information (scenario, controller, level, ...).
        events: Mission events ``(t, from_mode, to_mode, reason)``.
    """

    robot_name: str = ""
    dt: float = 0.0
    metadata: dict[str, Any] = field(default_factory=dict)
    events: list[tuple[float, str, str, str]] = field(default_factory=list)
    _rows: dict[str, list[Any]] = field(default_factory=dict)

    def record(self, **values: Any) -> None:
        """Append one value per key (arrays are copied)."""
        for key, value in values.items():
            if isinstance(value, np.ndarray):
                value = value.copy()
            self._rows.setdefault(key, []).append(value)

    def keys(self) -> list[str]:
        """Recorded keys."""
        return list(self._rows)

    def __contains__(self, key: str) -> bool:
        return key in self._rows

    def __len__(self) -> int:
        return len(self._rows.get("t", []))

    def array(self, key: str) -> np.ndarray:
        """Stack the values of ``key`` into an array of shape (T, ...).

        Raises:
            KeyError: if the key was never recorded (lists the recorded keys).
        """
        if key not in self._rows:
            raise KeyError(f"log has no {key!r}; recorded: {sorted(self._rows)}")
        return np.asarray(self._rows[key])

    def values(self, key: str) -> list[Any]:
        """The raw list of values of ``key`` (for strings and tuples)."""
        if key not in self._rows:
            raise KeyError(f"log has no {key!r}; recorded: {sorted(self._rows)}")
        return self._rows[key]
