"""Scenario: a robot preset, an environment and a mission, for any controller.

A :class:`Scenario` names a preset, says which controllers and control levels
it supports and how long it lasts, and builds an
:class:`~wbc.simulation.runner.Episode` (robot, initial configuration,
environment, mission, per-tick hook). Its ``quick`` version is a shorter but
complete mission (fewer targets, a shorter wipe), for tests.

Controllers are chosen by name (:data:`CONTROLLER_NAMES`) and built by
:func:`make_controller`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from wbc.controllers import (
    LEVELS,
    ClosedFormController,
    Controller,
    HierarchicalQPController,
    WeightedQPController,
)
from wbc.exceptions import (
    ControllerDefinitionError,
    ControllerNotFound,
    LevelNotFound,
    NameNotFound,
)
from wbc.model.robot import MobileManipulator
from wbc.scenarios.building_blocks import default_controller_options
from wbc.simulation.log import SimulationLog
from wbc.simulation.runner import Episode, ProgressCallback, run_episode

CONTROLLERS: dict[str, type[Controller]] = {
    "closed_form": ClosedFormController,
    "weighted_qp": WeightedQPController,
    "hierarchical_qp": HierarchicalQPController,
}
CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLERS)


def make_controller(name: str, level: str = "velocity", **options: Any) -> Controller:
    """Build a controller by name.

    Args:
        name: One of :data:`CONTROLLER_NAMES`.
        level: ``"velocity"`` or ``"torque"``.
        **options: Passed to the controller's constructor (``damping``,
            ``solver``, ...).

    Raises:
        ControllerNotFound: for an unknown name (lists the known ones).
        LevelNotFound: for an unknown level.
        ControllerDefinitionError: for bad options.
    """
    if name not in CONTROLLERS:
        raise ControllerNotFound(name, CONTROLLERS)
    if level not in LEVELS:
        raise LevelNotFound(level, LEVELS)
    try:
        return CONTROLLERS[name](level=level, **options)  # type: ignore[arg-type, call-arg]
    except TypeError as exc:
        raise ControllerDefinitionError(f"{name}: {exc}") from exc


def _unsupported(
    kind: type[NameNotFound], name: str, supported: Sequence[str], scenario: Scenario
) -> NameNotFound:
    """A not-found error that says when the name exists but this scenario lacks it."""
    error = kind(name, supported)
    known = CONTROLLER_NAMES if kind is ControllerNotFound else LEVELS
    if name in known:
        error.args = (
            f"scenario {scenario.name!r} does not support {kind.kind} {name!r} "
            f"(supported: {', '.join(supported)})",
        )
    return error


BuildFunction = Callable[..., Episode]


@dataclass(frozen=True)
class Timing:
    """Control period and simulator substeps of one level.

    Attributes:
        dt: Control period [s].
        substeps: Simulator integration steps per control period.
    """

    dt: float
    substeps: int = 1


DEFAULT_TIMING: dict[str, Timing] = {
    "velocity": Timing(0.01),
    "torque": Timing(0.002, 2),
}


@dataclass(frozen=True)
class Scenario:
    """A runnable scenario.

    Attributes:
        name: Registry name.
        summary: One line for listings.
        robot: Robot preset name (:func:`wbc.robots.load`).
        build: ``build(robot, level=..., quick=..., **params) -> Episode``.
        duration: Longest run of the full mission [s].
        quick_duration: Longest run of the quick mission [s].
        levels: Supported control levels, the default first.
        controllers: Supported controller names.
        timing: Control period and substeps per level.
        params: Default tunables passed to ``build`` (overridable per run).
    """

    name: str
    summary: str
    robot: str
    build: BuildFunction
    duration: float
    quick_duration: float
    levels: tuple[str, ...] = ("velocity",)
    controllers: tuple[str, ...] = CONTROLLER_NAMES
    timing: Mapping[str, Timing] = field(default_factory=lambda: dict(DEFAULT_TIMING))
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def default_level(self) -> str:
        """The first supported level."""
        return self.levels[0]

    def check(self, controller: str | None = None, level: str | None = None) -> None:
        """Raise if the controller or the level is not supported here.

        Raises:
            ControllerNotFound: for a controller the scenario does not list.
            LevelNotFound: for a level the scenario does not support.
        """
        if controller is not None and controller not in self.controllers:
            raise _unsupported(ControllerNotFound, controller, self.controllers, self)
        if level is not None and level not in self.levels:
            raise _unsupported(LevelNotFound, level, self.levels, self)

    def load_robot(self) -> MobileManipulator:
        """The scenario's preset robot (cached)."""
        import wbc.robots

        return wbc.robots.load(self.robot)

    def episode(
        self, level: str | None = None, quick: bool = False, **params: Any
    ) -> Episode:
        """Build a fresh episode (new mission and tasks).

        Args:
            level: Control level; the default level if None.
            quick: The reduced mission (for tests).
            **params: Overrides of :attr:`params`.
        """
        level = level or self.default_level
        self.check(level=level)
        unknown = sorted(set(params) - set(self.params))
        if unknown:
            raise NameNotFound(unknown[0], self.params)
        merged = {**self.params, **params}
        episode = self.build(self.load_robot(), level=level, quick=quick, **merged)
        episode.metadata.update(scenario=self.name, quick=quick, params=merged)
        return episode

    def simulate(
        self,
        controller: str = "closed_form",
        level: str | None = None,
        quick: bool = False,
        duration: float | None = None,
        controller_options: Mapping[str, Any] | None = None,
        progress: ProgressCallback | None = None,
        live: Any = None,
        steps: int | None = None,
        **params: Any,
    ) -> ScenarioRun:
        """Run the scenario under one controller; return the episode and its log.

        Args:
            controller: Controller name.
            level: Control level (default: :attr:`default_level`).
            quick: The reduced mission.
            duration: Longest run [s] (default: the scenario's).
            controller_options: Passed to :func:`make_controller`, over the
                scenarios' defaults
                (:func:`~wbc.scenarios.building_blocks.default_controller_options`).
            progress: ``progress(t, t_end)`` callback.
            live: A live view (``update(q, targets=...)``).
            steps: Run at most this many control ticks (overrides
                ``duration``).
            **params: Scenario tunables (see :attr:`params`).

        Raises:
            ControllerNotFound: for an unsupported controller.
            LevelNotFound: for an unsupported level.
        """
        level = level or self.default_level
        self.check(controller, level)
        make_controller(controller, level, **dict(controller_options or {}))
        episode = self.episode(level=level, quick=quick, **params)
        options = {
            **default_controller_options(controller, level, episode.robot, episode.q0),
            **dict(controller_options or {}),
        }
        timing = self.timing[level]
        if steps is not None:
            duration = max(int(steps), 1) * timing.dt
        if duration is None:
            duration = self.quick_duration if quick else self.duration
        log = run_episode(
            episode,
            lambda: make_controller(controller, level, **options),
            level=level,  # type: ignore[arg-type]
            dt=timing.dt,
            duration=duration,
            substeps=timing.substeps,
            progress=progress,
            live=live,
        )
        log.metadata.update(
            controller_name=controller,
            controller_options=dict(controller_options or {}),
            label=f"{controller}/{level}",
        )
        return ScenarioRun(self, episode, log)

    def run(
        self,
        controller: str = "closed_form",
        level: str | None = None,
        quick: bool = False,
        duration: float | None = None,
        controller_options: Mapping[str, Any] | None = None,
        progress: ProgressCallback | None = None,
        live: Any = None,
        **params: Any,
    ) -> SimulationLog:
        """Like :meth:`simulate`, returning only the log."""
        return self.simulate(
            controller,
            level,
            quick,
            duration,
            controller_options,
            progress,
            live,
            **params,
        ).log


@dataclass(frozen=True)
class ScenarioRun:
    """One run of a scenario.

    Attributes:
        scenario: The scenario.
        episode: The episode that ran (robot, environment, mission).
        log: Its log.
    """

    scenario: Scenario
    episode: Episode
    log: SimulationLog

    @property
    def label(self) -> str:
        """``"<controller>/<level>"``."""
        return str(self.log.metadata.get("label", ""))
