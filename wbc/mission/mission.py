"""Mission: a state machine of modes, stepped with the simulation (§IV.A, §IV.C)."""

from __future__ import annotations

import copy
import difflib
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.exceptions import MissionDefinitionError, WbcWarning
from wbc.mission.blending import Blend, CommandBlender
from wbc.mission.context import MissionContext
from wbc.mission.mode import Mode
from wbc.mission.protocols import TaskLike
from wbc.mission.transition import MissionEvent, Transition


class WeightedTask(NamedTuple):
    r"""A task with its blend weight :math:`w \in [0, 1]` (unpacks as ``task, w``)."""

    task: TaskLike
    weight: float


@dataclass(frozen=True)
class MissionOutput:
    r"""What the mission asks of the controller at one tick.

    Two ways to use it, both continuous across a switch:

    - controller-agnostic (recommended): :meth:`blend_commands` computes the
      command of each mode still weighted and mixes them,
      :math:`c = \beta^2 c_{new} + (1 - \beta^2) c_{old}`;
    - weighted formulations: :attr:`tasks` gives each task its weight
      :math:`w` (1 for a task in both modes), and :meth:`scaled_tasks` returns
      copies whose ``weight`` is multiplied by :math:`w`. In a strict hierarchy
      a weight does not fade a task alone on its level: blend commands there.

    Attributes:
        t: Time [s].
        mode: The active mode (the one last switched to).
        beta: :math:`\beta` of the last switch, 1 when settled.
        components: ``(mode, weight)`` for every mode still weighted, the
            active mode first; the weights sum to 1.
        tasks: Every weighted task once, the active mode's first:
            :math:`w_i = \sum_k w_k [i \in \text{mode}_k]`.
        constraints: The constraints of every weighted mode (the union while
            blending, so none is dropped before the blend ends).
        settings: The active mode's settings.
        event: The transition that fired at this tick, if any.
        finished: The active mode is terminal.
    """

    t: float
    mode: Mode
    beta: float
    components: tuple[tuple[Mode, float], ...]
    tasks: tuple[WeightedTask, ...]
    constraints: tuple[Any, ...]
    settings: Mapping[str, Any]
    event: MissionEvent | None
    finished: bool

    @property
    def mode_name(self) -> str:
        """Name of the active mode."""
        return self.mode.name

    @property
    def blending(self) -> bool:
        """True while more than one mode is weighted."""
        return len(self.components) > 1

    @property
    def weights(self) -> dict[str, float]:
        """Blend weight of each task, by task name."""
        return {wt.task.name: wt.weight for wt in self.tasks}

    def scaled_tasks(self, min_weight: float = 0.0) -> list[TaskLike]:
        """Shallow copies of the tasks with ``weight`` multiplied by the blend weight.

        Tasks at full weight are returned as they are (not copied).

        Args:
            min_weight: Tasks with a blend weight at or under it are left out.
        """
        out: list[TaskLike] = []
        for task, w in self.tasks:
            if w <= min_weight:
                continue
            if w >= 1.0:
                out.append(task)
                continue
            scaled = copy.copy(task)
            scaled.weight = task.weight * w
            out.append(scaled)
        return out

    def blend_commands(self, compute: Callable[[Mode], npt.ArrayLike]) -> np.ndarray:
        r"""Controller-agnostic blend :math:`c = \sum_k w_k c(\text{mode}_k)`.

        Args:
            compute: The command for one mode, e.g.
                ``lambda m: controller.compute_command(state, m.tasks,
                out.constraints, dt)[0].u``. It is called only for modes of
                non-zero weight (once when not blending).
        """
        return CommandBlender.combine(self.components, compute)


class Mission:
    r"""A state machine of :class:`Mode` linked by :class:`Transition` (paper §IV.A).

    Each :meth:`step` checks the active mode's outgoing transitions in order;
    the first whose condition holds fires (one per tick), is logged in
    :attr:`events` as ``(t, from, to, reason)``, and starts a
    :math:`\beta^2` blend of ``blend_time`` from the old task set to the new
    one (paper §IV.C). A mode is terminal if flagged so or if no transition
    leaves it; the mission is :attr:`finished` once in a terminal mode.

    Args:
        modes: The modes (unique names).
        transitions: The transitions, between known modes.
        initial: Name (or :class:`Mode`) of the first mode.
        blend_time: Duration of a switch [s], >= 0 (0 switches at once).

    Raises:
        MissionDefinitionError: naming the wrong thing, if two modes share a
            name, a transition names an unknown mode or loops on one mode, the
            initial mode is unknown, a terminal mode has outgoing transitions,
            or two different task objects share a name across modes.

    Warns:
        WbcWarning: if some mode cannot be reached from the initial one.
    """

    def __init__(
        self,
        modes: Sequence[Mode],
        transitions: Sequence[Transition],
        initial: str | Mode,
        blend_time: float = 0.5,
    ) -> None:
        self.modes: dict[str, Mode] = {}
        for mode in modes:
            if not isinstance(mode, Mode):
                raise MissionDefinitionError(f"expected a Mode, got {mode!r}")
            if mode.name in self.modes:
                raise MissionDefinitionError(f"duplicate mode name {mode.name!r}")
            self.modes[mode.name] = mode
        if not self.modes:
            raise MissionDefinitionError("a mission needs at least one mode")
        self.transitions: tuple[Transition, ...] = tuple(transitions)
        for tr in self.transitions:
            if not isinstance(tr, Transition):
                raise MissionDefinitionError(f"expected a Transition, got {tr!r}")
            for role, name in (("source", tr.source), ("target", tr.target)):
                if name not in self.modes:
                    raise MissionDefinitionError(
                        f"transition {tr.source!r} -> {tr.target!r}: unknown {role} "
                        f"mode {name!r}{self._known(name)}"
                    )
            if tr.source == tr.target:
                raise MissionDefinitionError(
                    f"transition {tr.source!r} -> {tr.target!r} loops on one mode"
                )
        self.initial = initial.name if isinstance(initial, Mode) else initial
        if self.initial not in self.modes:
            raise MissionDefinitionError(
                f"unknown initial mode {self.initial!r}{self._known(str(self.initial))}"
            )
        self._outgoing: dict[str, tuple[Transition, ...]] = {
            name: tuple(tr for tr in self.transitions if tr.source == name)
            for name in self.modes
        }
        for name, mode in self.modes.items():
            if mode.terminal and self._outgoing[name]:
                raise MissionDefinitionError(
                    f"mode {name!r} is flagged terminal but has transitions to "
                    f"{[tr.target for tr in self._outgoing[name]]}"
                )
        self._check_task_names()
        self._warn_unreachable()
        self.blend_time = as_positive(
            blend_time, "blend_time [s]", MissionDefinitionError, strict=False
        )
        self._blend: Blend[str] = Blend(self.initial, self.blend_time)
        self.reset()

    # ---------------------------------------------------------------- checks
    def _known(self, name: str) -> str:
        close = difflib.get_close_matches(name, list(self.modes), n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
        return f" (known modes: {', '.join(map(repr, self.modes))}{hint})"

    def _check_task_names(self) -> None:
        owner: dict[str, tuple[TaskLike, str]] = {}
        for mode in self.modes.values():
            for task in mode.tasks:
                if task.name in owner and owner[task.name][0] is not task:
                    raise MissionDefinitionError(
                        f"task name {task.name!r} is used by two different task "
                        f"objects (modes {owner[task.name][1]!r} and {mode.name!r}): "
                        "share the object or give them distinct names"
                    )
                owner.setdefault(task.name, (task, mode.name))

    def _warn_unreachable(self) -> None:
        reached, frontier = {self.initial}, [self.initial]
        while frontier:
            name = frontier.pop()
            for tr in self._outgoing[name]:
                if tr.target not in reached:
                    reached.add(tr.target)
                    frontier.append(tr.target)
        unreachable = [name for name in self.modes if name not in reached]
        if unreachable:
            warnings.warn(
                f"modes {unreachable} cannot be reached from {self.initial!r}",
                WbcWarning,
                stacklevel=3,
            )

    # ---------------------------------------------------------------- state
    def reset(self) -> None:
        """Back to the initial mode, with an empty event log."""
        self.events: list[MissionEvent] = []
        self._current = self.initial
        self._entered_at: float | None = None
        self._blend.reset(self.initial)

    @property
    def mode(self) -> Mode:
        """The active mode."""
        return self.modes[self._current]

    @property
    def finished(self) -> bool:
        """True once the active mode is terminal."""
        return self.is_terminal(self._current)

    def is_terminal(self, name: str) -> bool:
        """Whether the mode ``name`` ends the mission."""
        return self.modes[name].terminal or not self._outgoing[name]

    def transitions_from(self, name: str) -> tuple[Transition, ...]:
        """The transitions leaving mode ``name``, in checking order."""
        return self._outgoing[name]

    # ---------------------------------------------------------------- loop
    def step(self, context: MissionContext) -> MissionOutput:
        """Advance the state machine by one tick and return what to run.

        Never raises on measurements: a NaN makes a comparison false, so the
        transition does not fire. Exceptions raised by user callables (a task's
        ``compute_error``, a distance function) propagate.

        Args:
            context: Time and measurements of this tick; ``time_in_mode`` and
                ``mode`` are filled in here.
        """
        t = context.t
        if self._entered_at is None:
            self._entered_at = t
            self._reset_conditions(
                replace(context, time_in_mode=0.0, mode=self._current)
            )
        ctx = replace(context, time_in_mode=t - self._entered_at, mode=self._current)
        event = None
        if not self.finished:
            results = [(tr, tr.when.check(ctx)) for tr in self._outgoing[self._current]]
            fired = next(((tr, r) for tr, r in results if r.satisfied), None)
            if fired is not None:
                tr, result = fired
                event = MissionEvent(t, tr.source, tr.target, result.reason)
                self.events.append(event)
                self._current = tr.target
                self._entered_at = t
                self._blend.switch(tr.target, t)
                self._reset_conditions(replace(ctx, time_in_mode=0.0, mode=tr.target))
        return self._output(t, event)

    def _reset_conditions(self, context: MissionContext) -> None:
        for tr in self._outgoing[self._current]:
            tr.when.reset(context)

    def _output(self, t: float, event: MissionEvent | None) -> MissionOutput:
        weights = self._blend.weights(t)
        components = tuple(
            (self.modes[name], w)
            for name, w in weights.items()
            if w > 0.0 or name == self._current
        )
        task_weight: dict[int, list[Any]] = {}
        constraints: dict[int, Any] = {}
        for mode, w in components:
            for task in mode.tasks:
                entry = task_weight.setdefault(id(task), [task, 0.0])
                entry[1] += w
            for constraint in mode.constraints:
                constraints.setdefault(id(constraint), constraint)
        tasks = tuple(
            WeightedTask(task, min(float(w), 1.0)) for task, w in task_weight.values()
        )
        return MissionOutput(
            t=t,
            mode=self.mode,
            beta=self._blend.beta(t),
            components=components,
            tasks=tasks,
            constraints=tuple(constraints.values()),
            settings=self.mode.settings,
            event=event,
            finished=self.finished,
        )

    def __repr__(self) -> str:
        return (
            f"Mission(modes={list(self.modes)}, initial={self.initial!r}, "
            f"blend_time={self.blend_time:g} s, mode={self._current!r})"
        )
