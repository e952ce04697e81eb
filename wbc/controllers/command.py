"""Command and Status: what every controller returns, every tick."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import numpy as np

Level = Literal["velocity", "torque"]
LEVELS: tuple[Level, ...] = ("velocity", "torque")


@dataclass(frozen=True)
class Command:
    """A control command.

    Attributes:
        u: Reduced velocity to apply over the tick, shape (nu,) (velocity
            level), or the velocity reached after it, ``u + dt * u_dot``
            (torque level).
        level: ``"velocity"`` or ``"torque"``.
        u_dot: Reduced acceleration, shape (nu,) (torque level), else None.
        torque: Motor torques Γ [N·m or N], shape (n_motors,) (torque
            level), else None.
    """

    u: np.ndarray
    level: Level = "velocity"
    u_dot: np.ndarray | None = None
    torque: np.ndarray | None = None

    def is_finite(self) -> bool:
        """True if every entry is finite."""
        u = np.asarray(self.u, dtype=float)
        total = float(u.dot(u))
        for value in (self.u_dot, self.torque):
            if value is not None:
                array = np.asarray(value, dtype=float)
                total += float(array.dot(array))
        if math.isfinite(total):  # no NaN or inf anywhere (one check)
            return True
        return bool(  # the squares overflowed, or an entry is not finite
            np.isfinite(self.u).all()
            and (self.u_dot is None or np.isfinite(self.u_dot).all())
            and (self.torque is None or np.isfinite(self.torque).all())
        )


@dataclass(frozen=True)
class Status:
    r"""What happened during one tick.

    Attributes:
        ok: True if the command satisfies every hard constraint as given (no
            relaxation, no fallback).
        message: Empty when ok; otherwise what was relaxed or why the safe
            command was used.
        alpha_s: Redundancy scaling in [0, alpha_s_max] (closed form, §IV.B);
            for the QPs the fraction of the unconstrained command the hard
            limits allow (1 when no limit is active).
        active_constraints: Names of constraints with an active (or violated)
            row.
        task_residuals: Task name -> norm of its residual (velocity level:
            :math:`\|\bar J u - \dot\xi_d\|`; torque level: acceleration).
        solve_time: Wall time of ``compute_command`` [s].
        relaxed: Names of the constraints relaxed this tick.
    """

    ok: bool
    message: str = ""
    alpha_s: float = 1.0
    active_constraints: tuple[str, ...] = ()
    task_residuals: Mapping[str, float] = field(default_factory=dict)
    solve_time: float = 0.0
    relaxed: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "task_residuals", MappingProxyType(dict(self.task_residuals))
        )
