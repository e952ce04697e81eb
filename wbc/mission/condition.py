"""Conditions: measured predicates that fire a mission's transitions.

Conditions combine with ``&`` (and), ``|`` (or) and ``~`` (not). Their
``repr`` is readable (``TaskErrorBelow(ee, 0.002 m) | ElapsedTime(8 s)``) and
:meth:`Condition.check` says what was measured, which becomes the reason of a
transition in the mission's event log. Every part of a combination is
evaluated at every tick (no short-circuit), so that stateful conditions such
as :class:`Sustained` see every tick.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from wbc._validation import as_finite_array, as_positive
from wbc.exceptions import MissionDefinitionError
from wbc.mission.context import MissionContext
from wbc.mission.protocols import TaskLike


class ConditionResult(NamedTuple):
    """Outcome of a condition at one tick.

    Attributes:
        satisfied: Whether the condition holds.
        reason: What was measured, e.g. ``"TaskErrorBelow(ee, 0.002 m): 0.0015 m"``.
    """

    satisfied: bool
    reason: str


class Condition(abc.ABC):
    """A predicate on a :class:`MissionContext`."""

    @abc.abstractmethod
    def check(self, context: MissionContext) -> ConditionResult:
        """Evaluate the condition and explain the result."""

    def reset(self, context: MissionContext) -> None:  # noqa: B027 (optional hook)
        """Called when the mode this condition leaves is entered (default: nothing)."""

    def __call__(self, context: MissionContext) -> bool:
        """Whether the condition holds now."""
        return self.check(context).satisfied

    def __and__(self, other: Condition) -> Condition:
        return AllOf(self, _as_condition(other))

    def __or__(self, other: Condition) -> Condition:
        return AnyOf(self, _as_condition(other))

    def __invert__(self) -> Condition:
        return Not(self)

    def held_for(self, duration: float) -> Sustained:
        """This condition, true once it has held for ``duration`` [s] unbroken."""
        return Sustained(self, duration)

    @staticmethod
    def from_callable(
        function: Callable[[MissionContext], Any], name: str | None = None
    ) -> Condition:
        """Wrap ``function(context) -> bool`` as a condition named ``name``."""
        return FromCallable(function, name)


def _as_condition(value: Any) -> Condition:
    if isinstance(value, Condition):
        return value
    if callable(value):
        return FromCallable(value)
    raise MissionDefinitionError(
        f"a condition must be a Condition or a callable(context) -> bool, got {value!r}"
    )


class FromCallable(Condition):
    """A user predicate ``function(context) -> bool``.

    Args:
        function: The predicate.
        name: Shown in the event log; the function's name if None.
    """

    def __init__(
        self, function: Callable[[MissionContext], Any], name: str | None = None
    ) -> None:
        if not callable(function):
            raise MissionDefinitionError(f"expected a callable, got {function!r}")
        self.function = function
        self.name: str = name or str(getattr(function, "__name__", repr(function)))

    def check(self, context: MissionContext) -> ConditionResult:
        """Call the function."""
        satisfied = bool(self.function(context))
        return ConditionResult(satisfied, f"{self.name}: {satisfied}")

    def __repr__(self) -> str:
        return self.name


class AllOf(Condition):
    """True when every part is true (``a & b``)."""

    parts: tuple[Condition, ...]

    def __init__(self, *parts: Condition) -> None:
        flat: list[Condition] = []
        for part in parts:
            flat.extend(part.parts if isinstance(part, AllOf) else [part])
        self.parts = tuple(flat)

    def check(self, context: MissionContext) -> ConditionResult:
        """Evaluate every part; the reason lists them all."""
        results = [part.check(context) for part in self.parts]
        satisfied = all(r.satisfied for r in results)
        return ConditionResult(satisfied, " & ".join(r.reason for r in results))

    def reset(self, context: MissionContext) -> None:
        """Reset every part."""
        for part in self.parts:
            part.reset(context)

    def __repr__(self) -> str:
        return "(" + " & ".join(repr(p) for p in self.parts) + ")"


class AnyOf(Condition):
    """True when at least one part is true (``a | b``)."""

    parts: tuple[Condition, ...]

    def __init__(self, *parts: Condition) -> None:
        flat: list[Condition] = []
        for part in parts:
            flat.extend(part.parts if isinstance(part, AnyOf) else [part])
        self.parts = tuple(flat)

    def check(self, context: MissionContext) -> ConditionResult:
        """Evaluate every part; the reason lists the true ones."""
        results = [part.check(context) for part in self.parts]
        true = [r.reason for r in results if r.satisfied]
        if true:
            return ConditionResult(True, " | ".join(true))
        return ConditionResult(False, " | ".join(r.reason for r in results))

    def reset(self, context: MissionContext) -> None:
        """Reset every part."""
        for part in self.parts:
            part.reset(context)

    def __repr__(self) -> str:
        return "(" + " | ".join(repr(p) for p in self.parts) + ")"


class Not(Condition):
    """True when the part is false (``~a``)."""

    def __init__(self, part: Condition) -> None:
        self.part = part

    def check(self, context: MissionContext) -> ConditionResult:
        """Negate the part."""
        result = self.part.check(context)
        return ConditionResult(not result.satisfied, f"not ({result.reason})")

    def reset(self, context: MissionContext) -> None:
        """Reset the part."""
        self.part.reset(context)

    def __repr__(self) -> str:
        return f"~{self.part!r}"


class Sustained(Condition):
    """True once ``condition`` has held for ``duration`` [s] without interruption.

    Filters out a task error that dips under its tolerance for one tick. The
    timer restarts when the mode is entered (:meth:`reset`).

    Args:
        condition: The condition to debounce.
        duration: Time it must hold [s], >= 0.
    """

    def __init__(self, condition: Condition, duration: float) -> None:
        self.condition = condition
        self.duration = as_positive(
            duration, "duration [s]", MissionDefinitionError, strict=False
        )
        self._since: float | None = None

    def check(self, context: MissionContext) -> ConditionResult:
        """Evaluate the inner condition and the time it has held."""
        result = self.condition.check(context)
        if not result.satisfied:
            self._since = None
            return ConditionResult(False, result.reason)
        if self._since is None:
            self._since = context.t
        held = context.t - self._since
        satisfied = held >= self.duration
        return ConditionResult(satisfied, f"{result.reason} for {held:.3g} s")

    def reset(self, context: MissionContext) -> None:
        """Restart the timer."""
        self._since = None
        self.condition.reset(context)

    def __repr__(self) -> str:
        return f"{self.condition!r}.held_for({self.duration:g} s)"


def _shown(value: float, threshold: float) -> str:
    """``value`` with 4 significant digits, more if it would print as the threshold."""
    text = f"{value:.4g}"
    if value != threshold and text == f"{threshold:.4g}":
        text = repr(float(value))
    return text


def _error_unit(task: Any) -> str:
    unit = getattr(task, "error_unit", "")
    return f" {unit}" if unit else ""


class TaskErrorBelow(Condition):
    r"""True when :math:`\|e\| <` ``tolerance``, with ``e = task.compute_error(state)``.

    Args:
        task: Any object with ``name`` and ``compute_error(state)``; its
            ``error_unit`` (if any) is the unit of ``tolerance``.
        tolerance: Threshold on the error norm, in the task's error unit, > 0.
    """

    _symbol = "<"

    def __init__(self, task: TaskLike, tolerance: float) -> None:
        if not callable(getattr(task, "compute_error", None)):
            raise MissionDefinitionError(
                f"{type(self).__name__} needs a task with compute_error(state), "
                f"got {task!r}"
            )
        self.task = task
        self.tolerance = as_positive(
            tolerance,
            f"tolerance [{_error_unit(task).strip() or '-'}]",
            MissionDefinitionError,
        )

    def _holds(self, value: float) -> bool:
        return value < self.tolerance

    def check(self, context: MissionContext) -> ConditionResult:
        """Compare the error norm with the tolerance."""
        error = float(np.linalg.norm(self.task.compute_error(context.state)))
        unit = _error_unit(self.task)
        return ConditionResult(
            self._holds(error),
            f"{self!r}: |e| = {_shown(error, self.tolerance)}{unit} {self._symbol} "
            f"{self.tolerance:g}{unit}"
            if self._holds(error)
            else f"{self!r}: |e| = {_shown(error, self.tolerance)}{unit}",
        )

    def __repr__(self) -> str:
        name = getattr(self.task, "name", type(self.task).__name__)
        return (
            f"{type(self).__name__}({name}, {self.tolerance:g}{_error_unit(self.task)})"
        )


class TaskErrorAbove(TaskErrorBelow):
    r"""True when :math:`\|e\| >` ``threshold`` (the task has drifted away)."""

    _symbol = ">"

    def _holds(self, value: float) -> bool:
        return value > self.tolerance


class _ForceCondition(Condition):
    _symbol = ">"

    def __init__(
        self, threshold: float, direction: npt.ArrayLike | None = None
    ) -> None:
        value = float(threshold)
        if not math.isfinite(value):
            raise MissionDefinitionError(
                f"threshold must be finite [N], got {threshold}"
            )
        self.threshold = value
        if direction is None:
            self.direction: np.ndarray | None = None
        else:
            n = as_finite_array(direction, "direction", (3,), MissionDefinitionError)
            if np.linalg.norm(n) < 1e-12:
                raise MissionDefinitionError("direction must be a non-zero 3-vector")
            self.direction = n / np.linalg.norm(n)

    def _measure(self, context: MissionContext) -> float:
        f = context.measured_force
        return float(
            np.linalg.norm(f) if self.direction is None else f @ self.direction
        )

    def _holds(self, value: float) -> bool:
        return value > self.threshold

    def check(self, context: MissionContext) -> ConditionResult:
        """Compare the measured force with the threshold."""
        value = self._measure(context)
        holds = self._holds(value)
        text = f"{self!r}: f = {_shown(value, self.threshold)} N"
        if holds:
            text += f" {self._symbol} {self.threshold:g} N"
        return ConditionResult(holds, text)

    def __repr__(self) -> str:
        along = (
            ""
            if self.direction is None
            else f" along {np.array2string(self.direction, precision=3)}"
        )
        return f"{type(self).__name__}({self.threshold:g} N{along})"


class ForceAbove(_ForceCondition):
    """True when the measured force exceeds ``threshold`` [N].

    Reads ``context.measured_force`` (3,) [N]: its norm, or its component along
    ``direction`` (normalised here) if given.

    Args:
        threshold: [N].
        direction: Optional axis (3,), world frame.
    """


class ForceBelow(_ForceCondition):
    """True when the measured force is under ``threshold`` [N] (norm or component).

    Args:
        threshold: [N].
        direction: Optional axis (3,), world frame.
    """

    _symbol = "<"

    def _holds(self, value: float) -> bool:
        return value < self.threshold


class ElapsedTime(Condition):
    """True once ``seconds`` have passed since the current mode was entered.

    Args:
        seconds: [s], >= 0.
    """

    def __init__(self, seconds: float) -> None:
        self.seconds = as_positive(
            seconds, "seconds [s]", MissionDefinitionError, strict=False
        )

    def check(self, context: MissionContext) -> ConditionResult:
        """Compare the time in mode with ``seconds``."""
        holds = context.time_in_mode >= self.seconds
        return ConditionResult(
            holds, f"{self!r}: {_shown(context.time_in_mode, self.seconds)} s in mode"
        )

    def __repr__(self) -> str:
        return f"ElapsedTime({self.seconds:g} s)"


class DistanceBelow(Condition):
    """True when ``distance(context)`` [m] is under ``threshold`` [m].

    Args:
        distance: ``context -> distance [m]`` (e.g. from the end effector to an
            object, using ``context.state``).
        threshold: [m].
        name: Shown in the log; the function's name if None.
    """

    _symbol = "<"

    def __init__(
        self,
        distance: Callable[[MissionContext], float],
        threshold: float,
        name: str | None = None,
    ) -> None:
        if not callable(distance):
            raise MissionDefinitionError(
                f"distance must be a callable(context) -> float [m], got {distance!r}"
            )
        value = float(threshold)
        if not math.isfinite(value):
            raise MissionDefinitionError(
                f"threshold must be finite [m], got {threshold}"
            )
        self.distance = distance
        self.threshold = value
        self.name = name or getattr(distance, "__name__", "distance")

    def _holds(self, value: float) -> bool:
        return value < self.threshold

    def check(self, context: MissionContext) -> ConditionResult:
        """Compare the distance with the threshold."""
        value = float(self.distance(context))
        holds = self._holds(value)
        text = f"{self!r}: d = {_shown(value, self.threshold)} m"
        if holds:
            text += f" {self._symbol} {self.threshold:g} m"
        return ConditionResult(holds, text)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name}, {self.threshold:g} m)"


class DistanceAbove(DistanceBelow):
    """True when ``distance(context)`` [m] exceeds ``threshold`` [m]."""

    _symbol = ">"

    def _holds(self, value: float) -> bool:
        return value > self.threshold
