"""Controller: one call shape for every controller, and a command every tick.

``compute_command(state, tasks, constraints, dt) -> (Command, Status)`` never
raises: a non-finite state, a task that cannot be evaluated, or a solver
failure gives the safe command of :mod:`wbc.controllers.safe_command` with
``ok=False`` and a message naming the cause.

Such a fallback is logged at WARNING, rate-limited per controller and cause
(the exception type and its message with numbers stripped): the first
occurrence with its traceback, then one line every
:data:`WARNING_EVERY` occurrences giving the count; the others at DEBUG.
A long run thus logs each distinct cause a few times instead of once a tick.
"""

from __future__ import annotations

import abc
import logging
import math
import re
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from wbc.constraints.constraint import Constraint
from wbc.controllers.command import LEVELS, Command, Level, Status
from wbc.controllers.safe_command import safe_command
from wbc.exceptions import ControllerDefinitionError
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task

logger = logging.getLogger(__name__)

WARNING_EVERY = 1000  # [occurrences] of one cause between two warnings
_clock = time.perf_counter
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def failure_cause(exc: BaseException) -> str:
    """The cause of a failure, for counting: type and message, numbers as ``#``."""
    return f"{type(exc).__name__}: {_NUMBER.sub('#', str(exc))}"[:200]


def torque_weight_of(value: npt.ArrayLike | None) -> np.ndarray | None:
    """Check a torque weight W (n_motors,): None, or finite and > 0.

    Raises:
        ControllerDefinitionError: for a non-numeric, non-finite or non-positive W.
    """
    if value is None:
        return None
    try:
        weight = np.atleast_1d(np.array(value, dtype=float))
    except (TypeError, ValueError) as exc:
        raise ControllerDefinitionError(
            f"torque_weight must be numeric (one per motor), got {value!r}"
        ) from exc
    if weight.ndim != 1 or not np.all(np.isfinite(weight)) or np.any(weight <= 0):
        raise ControllerDefinitionError(
            f"torque_weight must be finite and > 0 (one per motor), got {value!r}"
        )
    return weight


class Controller(abc.ABC):
    """Base class: turns tasks and constraints into a command.

    Args:
        level: ``"velocity"`` (command u) or ``"torque"`` (command Γ).

    Raises:
        ControllerDefinitionError: for an unknown level.
    """

    def __init__(self, level: Level = "velocity") -> None:
        if level not in LEVELS:
            raise ControllerDefinitionError(
                f"level must be one of {LEVELS}, got {level!r}"
            )
        self.level: Level = level
        self._failures: dict[str, int] = {}  # cause -> fallbacks (rate limit)

    def compute_command(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        """Command and status for the tick of length ``dt`` [s] from ``state``."""
        start = _clock()
        robot = state.robot
        tasks, constraints = list(tasks), list(constraints)
        try:
            problem = self._check_inputs(state, dt)
            if problem:
                command, status = safe_command(
                    robot, state, constraints, self.level, dt, problem
                )
            else:
                command, status = self._compute(state, tasks, constraints, float(dt))
                if not command.is_finite():
                    culprits = self._non_finite_inputs(state, tasks, constraints, dt)
                    hint = culprits or "check task targets and gains"
                    command, status = safe_command(
                        robot,
                        state,
                        constraints,
                        self.level,
                        dt,
                        f"non-finite command ({hint}); braking",
                    )
        except Exception as exc:  # never raise in the loop
            self._log_failure(exc)
            culprits = self._non_finite_inputs(state, tasks, constraints, dt)
            cause = f"{type(exc).__name__}: {exc}"
            command, status = safe_command(
                robot,
                state,
                constraints,
                self.level,
                dt,
                f"{culprits + ' (' + cause + ')' if culprits else cause}; braking",
            )
        status._with_solve_time(_clock() - start)  # its own, fresh one
        return command, status

    def _log_failure(self, exc: BaseException) -> None:
        """Log a fallback: first of its cause with traceback, then every Nth."""
        failures = self.__dict__.setdefault("_failures", {})
        cause = failure_cause(exc)
        count = failures.get(cause, 0) + 1
        failures[cause] = count
        if count == 1:
            logger.warning(
                "controller fell back on the safe command: %s", exc, exc_info=True
            )
        elif count % WARNING_EVERY == 0:
            logger.warning(
                "controller fell back on the safe command %d times for: %s (last: %s)",
                count,
                cause,
                exc,
            )
        else:
            logger.debug("controller fell back on the safe command: %s", exc)

    def _check_inputs(self, state: RobotState, dt: float) -> str:
        if type(dt) is not float or not 0.0 < dt < math.inf:  # else a float in (0, inf)
            try:
                dt_ok = math.isfinite(float(dt)) and float(dt) > 0.0
            except (TypeError, ValueError):
                dt_ok = False
            if not dt_ok:
                return f"dt must be finite and > 0 [s], got {dt!r}; braking"
        q, u = state.q, state.u
        if math.isfinite(q.dot(q) + u.dot(u)):  # one check: no NaN or inf
            return ""
        if not np.isfinite(state.q).all():
            return "non-finite configuration q; zero command"
        if not np.isfinite(state.u).all():
            return "non-finite velocity u; braking"
        return ""  # finite entries whose squares overflow

    def _non_finite_inputs(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> str:
        """Name the tasks and constraints whose rows hold NaN or inf ("" if none).

        Called only after a failure, to say what caused it.
        """
        bad: list[str] = []
        for task in tasks:
            try:
                J = np.asarray(task.compute_jacobian(state), dtype=float)
                b = np.asarray(
                    task.compute_desired_velocity(state)
                    if self.level == "velocity"
                    else task.compute_desired_acceleration(state),
                    dtype=float,
                )
                w = np.asarray(task.weight, dtype=float)
            except Exception:  # its own error message says more
                continue
            if not (np.all(np.isfinite(J)) and np.all(np.isfinite(b))):
                bad.append(f"task {task.name!r} gives NaN or inf")
            elif not np.all(np.isfinite(w)):
                bad.append(f"task {task.name!r} has a NaN or inf weight")
        for constraint in constraints:
            try:
                rows = constraint.compute_inequalities(state, dt)
            except Exception:
                continue
            if rows is not None and not (
                np.all(np.isfinite(rows.G)) and np.all(np.isfinite(rows.h))
            ):
                bad.append(f"constraint {constraint.name!r} gives NaN or inf")
        return "; ".join(bad)

    @abc.abstractmethod
    def _compute(
        self,
        state: RobotState,
        tasks: list[Task],
        constraints: list[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        """The controller proper (may raise; the caller turns errors into a status).

        Returns a new Status object each tick (the caller sets its solve_time).
        """
