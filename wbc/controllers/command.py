"""Command and Status: what every controller returns, every tick."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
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


class Status:
    r"""What happened during one tick (read-only).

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

    ``alpha_s`` and ``task_residuals`` may be given as functions of no
    argument: they are then computed on first read (a control loop that never
    reads them does not pay for them).
    """

    ok: bool
    message: str
    _alpha_s: float | Callable[[], float]
    active_constraints: tuple[str, ...]
    _task_residuals: Mapping[str, float] | Callable[[], Mapping[str, float]] | None
    solve_time: float
    relaxed: tuple[str, ...]

    __slots__ = (
        "ok",
        "message",
        "_alpha_s",
        "active_constraints",
        "_task_residuals",
        "solve_time",
        "relaxed",
    )

    def __init__(
        self,
        ok: bool,
        message: str = "",
        alpha_s: float | Callable[[], float] = 1.0,
        active_constraints: tuple[str, ...] = (),
        task_residuals: Mapping[str, float]
        | Callable[[], Mapping[str, float]]
        | None = None,
        solve_time: float = 0.0,
        relaxed: tuple[str, ...] = (),
    ) -> None:
        setattr_ = object.__setattr__
        setattr_(self, "ok", ok)
        setattr_(self, "message", message)
        setattr_(self, "_alpha_s", alpha_s)
        setattr_(self, "active_constraints", active_constraints)
        if task_residuals is not None and not callable(task_residuals):
            task_residuals = MappingProxyType(dict(task_residuals))
        setattr_(self, "_task_residuals", task_residuals)
        setattr_(self, "solve_time", solve_time)
        setattr_(self, "relaxed", relaxed)

    @property
    def alpha_s(self) -> float:
        """See the class docstring."""
        value = self._alpha_s
        if callable(value):
            value = float(value())
            object.__setattr__(self, "_alpha_s", value)
        return value

    @property
    def task_residuals(self) -> Mapping[str, float]:
        """See the class docstring (a read-only mapping)."""
        value = self._task_residuals
        if value is None:
            value = _EMPTY
        elif callable(value):
            value = MappingProxyType(dict(value()))
            object.__setattr__(self, "_task_residuals", value)
        return value

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Status is read-only (cannot set {name!r})")

    def _with_solve_time(self, seconds: float) -> None:
        """Set the wall time of the tick (the controller base class only)."""
        object.__setattr__(self, "solve_time", seconds)

    def _fields(self) -> tuple[object, ...]:
        return (
            self.ok,
            self.message,
            self.alpha_s,
            self.active_constraints,
            dict(self.task_residuals),
            self.solve_time,
            self.relaxed,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Status):
            return NotImplemented
        return self._fields() == other._fields()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Status(ok={self.ok!r}, message={self.message!r}, "
            f"alpha_s={self.alpha_s!r}, "
            f"active_constraints={self.active_constraints!r}, "
            f"task_residuals={dict(self.task_residuals)!r}, "
            f"solve_time={self.solve_time!r}, relaxed={self.relaxed!r})"
        )


_EMPTY: Mapping[str, float] = MappingProxyType({})


_new = object.__new__
_set_dict = object.__setattr__
(
    _set_ok,
    _set_message,
    _set_alpha,
    _set_active,
    _set_residuals,
    _set_time,
    _set_relaxed,
) = (Status.__dict__[name].__set__ for name in Status.__slots__)


def steady_command(
    u: np.ndarray,
    level: Level = "velocity",
    u_dot: np.ndarray | None = None,
    torque: np.ndarray | None = None,
) -> Command:
    """``Command(u, level, u_dot, torque)`` without the dataclass's checks.

    For the controllers' steady ticks (the fields are set directly: ~0.3 µs
    less per tick); the same object as the constructor gives (tested).
    """
    command = _new(Command)
    _set_dict(
        command, "__dict__", {"u": u, "level": level, "u_dot": u_dot, "torque": torque}
    )
    return command


def steady_result(
    u: np.ndarray,
    level: Level,
    u_dot: np.ndarray | None,
    torque: np.ndarray | None,
    ok: bool,
    message: str,
    alpha_s: float | Callable[[], float],
    active_constraints: tuple[str, ...],
    task_residuals: Callable[[], Mapping[str, float]],
) -> tuple[Command, Status]:
    """:func:`steady_command` and :func:`steady_status` (inlined: one call a tick)."""
    command = _new(Command)
    _set_dict(
        command, "__dict__", {"u": u, "level": level, "u_dot": u_dot, "torque": torque}
    )
    status = _new(Status)
    _set_ok(status, ok)
    _set_message(status, message)
    _set_alpha(status, alpha_s)
    _set_active(status, active_constraints)
    _set_residuals(status, task_residuals)
    _set_time(status, 0.0)
    _set_relaxed(status, ())
    return command, status


def steady_status(
    ok: bool,
    message: str,
    alpha_s: float | Callable[[], float],
    active_constraints: tuple[str, ...],
    task_residuals: Callable[[], Mapping[str, float]],
) -> Status:
    """``Status(ok, message, alpha_s, active_constraints, task_residuals)``, faster.

    For the controllers' steady ticks: the slots set directly (~0.4 µs less
    per tick); ``task_residuals`` must be a function (read on first use).
    """
    status = _new(Status)
    _set_ok(status, ok)
    _set_message(status, message)
    _set_alpha(status, alpha_s)
    _set_active(status, active_constraints)
    _set_residuals(status, task_residuals)
    _set_time(status, 0.0)
    _set_relaxed(status, ())
    return status
