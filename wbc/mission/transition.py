"""Transition: an edge of the mission's state machine, guarded by a condition."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from wbc.exceptions import MissionDefinitionError
from wbc.mission.condition import Condition, FromCallable
from wbc.mission.mode import Mode


class MissionEvent(NamedTuple):
    """One entry of a mission's event log (the ``SimulationLog.events`` format).

    Attributes:
        t: Time of the switch [s].
        source: Mode left.
        target: Mode entered.
        reason: What fired the transition (the condition's measurement).
    """

    t: float
    source: str
    target: str
    reason: str


class Transition:
    """Go from mode ``source`` to mode ``target`` when ``when`` holds.

    The transitions out of a mode are checked in the order they were given to
    the :class:`Mission`; the first that holds fires.

    Args:
        source: Name of the mode (or the :class:`Mode`) left.
        target: Name of the mode (or the :class:`Mode`) entered.
        when: A :class:`Condition`, or a ``callable(context) -> bool``.
    """

    def __init__(
        self,
        source: str | Mode,
        target: str | Mode,
        when: Condition | Callable[[Any], Any],
    ) -> None:
        self.source = _mode_name(source, "source")
        self.target = _mode_name(target, "target")
        if isinstance(when, Condition):
            self.when: Condition = when
        elif callable(when):
            self.when = FromCallable(when)
        else:
            raise MissionDefinitionError(
                f"transition {self.source!r} -> {self.target!r}: `when` must be a "
                f"Condition or a callable(context) -> bool, got {when!r}"
            )

    def __repr__(self) -> str:
        return f"Transition({self.source!r} -> {self.target!r}, when={self.when!r})"


def _mode_name(value: str | Mode, role: str) -> str:
    if isinstance(value, Mode):
        return value.name
    if isinstance(value, str) and value:
        return value
    raise MissionDefinitionError(
        f"a transition {role} must be a mode name or a Mode, got {value!r}"
    )
