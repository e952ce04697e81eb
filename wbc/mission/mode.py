"""Mode: one state of a mission, the tasks, constraints and settings it runs."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import Any

from wbc.exceptions import MissionDefinitionError
from wbc.mission.protocols import TaskLike


class Mode:
    """A state of the mission: which tasks and constraints run, and with what settings.

    A mode only chooses; it never talks to a solver. Settings are free-form
    (gains, a potential arbitrator, the controller to use, ...) and are passed
    through :class:`MissionOutput` unchanged.

    Args:
        name: Unique name in the mission.
        tasks: Task objects (``name``, ``compute_error(state)``, ``weight``,
            ``priority``); names must be unique within the mode.
        constraints: Constraint objects, passed to the controller as they are.
        settings: Read-only mapping of anything else.
        terminal: The mission finishes when it reaches this mode. A mode with
            no outgoing transition is terminal anyway.

    Raises:
        MissionDefinitionError: if the name is empty, a task lacks a ``name``
            or ``compute_error``, or two tasks share a name.
    """

    def __init__(
        self,
        name: str,
        tasks: Iterable[TaskLike] = (),
        constraints: Iterable[Any] = (),
        settings: Mapping[str, Any] | None = None,
        terminal: bool = False,
    ) -> None:
        if not isinstance(name, str) or not name:
            raise MissionDefinitionError(f"a mode needs a non-empty name, got {name!r}")
        self.name = name
        self.tasks: tuple[TaskLike, ...] = tuple(tasks)
        seen: set[str] = set()
        for task in self.tasks:
            task_name = getattr(task, "name", None)
            if not isinstance(task_name, str) or not callable(
                getattr(task, "compute_error", None)
            ):
                raise MissionDefinitionError(
                    f"mode {name!r}: {task!r} is not a task (needs a str name and "
                    "compute_error(state))"
                )
            if task_name in seen:
                raise MissionDefinitionError(
                    f"mode {name!r} has two tasks named {task_name!r}: task names "
                    "must be unique (logs and blend weights are keyed by them)"
                )
            seen.add(task_name)
        self.constraints: tuple[Any, ...] = tuple(constraints)
        self.settings: Mapping[str, Any] = MappingProxyType(dict(settings or {}))
        self.terminal = bool(terminal)

    @property
    def task_names(self) -> tuple[str, ...]:
        """Names of the mode's tasks, in order."""
        return tuple(task.name for task in self.tasks)

    def __repr__(self) -> str:
        flag = ", terminal" if self.terminal else ""
        return f"Mode({self.name!r}, tasks={list(self.task_names)}{flag})"
