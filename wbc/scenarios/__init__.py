"""wbc.scenarios: robot presets, environments and missions, run under any controller.

``names()`` lists the scenarios, ``get(name)`` returns one
(:class:`~wbc.scenarios.scenario.Scenario`); :mod:`wbc.scenarios.compare`
runs one under several controllers and tabulates the logs.

Example:
    >>> from wbc.scenarios import get
    >>> log = get("too_fast").run("closed_form", quick=True)  # doctest: +SKIP
    >>> log.metadata["completed"]  # doctest: +SKIP
    True
"""

from __future__ import annotations

from wbc.exceptions import ControllerNotFound, LevelNotFound, ScenarioNotFound
from wbc.scenarios.scenario import (
    CONTROLLER_NAMES,
    Scenario,
    Timing,
    make_controller,
)

_MODULES = (
    "reach_on_the_move",
    "wipe_the_wall",
    "past_the_pole",
    "too_fast",
    "steer_and_reach",
)


def names() -> list[str]:
    """Names of the registered scenarios."""
    return list(_MODULES)


def get(name: str) -> Scenario:
    """The scenario called ``name``.

    Raises:
        ScenarioNotFound: for an unknown name (lists the known ones).
    """
    if name not in _MODULES:
        raise ScenarioNotFound(name, _MODULES)
    import importlib

    module = importlib.import_module(f"wbc.scenarios.{name}")
    scenario: Scenario = module.SCENARIO
    return scenario


__all__ = [
    "CONTROLLER_NAMES",
    "ControllerNotFound",
    "LevelNotFound",
    "Scenario",
    "ScenarioNotFound",
    "Timing",
    "get",
    "make_controller",
    "names",
]
