"""Fakes shared by the mission tests: tasks and conditions that need no robot."""

from typing import Any

import numpy as np

from wbc.mission import Condition


class FakeTask:
    """A task whose error is read from a dict state: state[name] (k,)."""

    error_unit = "m"

    def __init__(self, name: str, weight: float = 1.0, priority: int = 0) -> None:
        self.name = name
        self.weight = weight
        self.priority = priority
        self.target: Any = None

    def compute_error(self, state: Any) -> np.ndarray:
        return np.atleast_1d(np.asarray(state[self.name], dtype=float))

    def set_target(self, target: Any) -> None:
        self.target = target

    def __repr__(self) -> str:
        return f"FakeTask({self.name!r})"


def flag(name: str) -> Condition:
    """A fake condition reading context.extras[name] (False when absent)."""
    return Condition.from_callable(lambda ctx: bool(ctx.extras.get(name)), name)
