r"""Shared machinery of the QP controllers: solver, relaxation, status.

Subclasses implement ``_prepare(f)`` (the costs of the tick),
``_solve_z(f, problem, C, lower, upper)`` returning z (with ``x = x0 + Z z``,
see :mod:`wbc.controllers.formulation`) under the two-sided rows
:math:`l \le C z \le u` and a list of per-level failures, and
``_free_z(f, problem)``, z without rows (for :math:`\alpha_s`).
``QPBackendError`` from ``_solve_z`` means the hard constraints may be
infeasible: the lowest-priority relaxable constraints are relaxed
(:func:`~wbc.controllers.least_squares.relax_constraints`) and the problem
solved again; if that fails too, the base class brakes. A solution that
violates a hard constraint it was not allowed to relax (by more than
:data:`SOLUTION_TOLERANCE`) is treated as a backend failure, so the robot
brakes rather than follow it.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from wbc.constraints.constraint import Constraint
from wbc.constraints.joint_position_limit import JointPositionLimit
from wbc.controllers.command import (
    Command,
    Level,
    Status,
    steady_command,
    steady_status,
)
from wbc.controllers.controller import Controller, torque_weight_of
from wbc.controllers.formulation import Formulation
from wbc.controllers.least_squares import largest_fraction_within, relax_constraints
from wbc.controllers.qp_backend import QPBackend
from wbc.exceptions import ControllerDefinitionError, QPBackendError
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task

SOLUTION_TOLERANCE = 1e-7  # [unit of the constraint] accepted excess of a solution
ACTIVE_TOLERANCE = (
    1e-7  # [unit of the constraint] a row this close to a bound is active
)


def _non_negative(value: float, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise ControllerDefinitionError(
            f"{name} must be a number >= 0, got {value!r}"
        ) from exc
    if not np.isfinite(number) or number < 0.0:
        raise ControllerDefinitionError(
            f"{name} must be finite and >= 0, got {value!r}"
        )
    return number


def _joints_past_their_limits(f: Formulation) -> list[str]:
    """Messages for the joint dampers whose joints start the tick past a limit.

    A damper row then asks for a velocity back into the range (its bound on
    u has the wrong sign): the state breaks the limit even when the rows
    hold, so the status says so on every tick until the joint is back.
    """
    out = []
    for constraint, bounds in f._blocks:
        if not isinstance(constraint, JointPositionLimit):
            continue
        if min(bounds.upper.tolist()) >= 0.0 and max(bounds.lower.tolist()) <= 0.0:
            continue  # the common case: every joint inside (cheap test; finite q)
        past = constraint.past_limits(f.state)
        if past:
            out.append(past)
    return out


class QPController(Controller):
    r"""Base of the weighted and hierarchical QP controllers.

    Args:
        level: ``"velocity"`` or ``"torque"``.
        solver: qpsolvers name (``"proxqp"``, ``"osqp"``, ``"daqp"``, ...).
        damping: :math:`\lambda_{max}` of the singularity damping (0: none).
        singular_threshold: :math:`\sigma_0` below which damping starts.
        regularization: Weight of :math:`\|u\|^2` (or :math:`\|\dot u\|^2`).
        torque_regularization: Weight of :math:`\|W^{1/2}\Gamma\|^2`
            (torque level: distributes torque on over-actuated bases).
        torque_weight: W (n_motors,); default :math:`1/\Gamma_{max}^2`.
        solver_options: Passed to the solver (override the tight defaults).

    Raises:
        ControllerDefinitionError: for an unknown solver or bad parameters.
    """

    def __init__(
        self,
        level: Level = "velocity",
        solver: str = "proxqp",
        damping: float = 0.05,
        singular_threshold: float = 0.02,
        regularization: float = 1e-8,
        torque_regularization: float = 1e-6,
        torque_weight: npt.ArrayLike | None = None,
        solver_options: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(level)
        self.backend = QPBackend(solver, **(solver_options or {}))
        self.damping = _non_negative(damping, "damping")
        self.singular_threshold = _non_negative(
            singular_threshold, "singular_threshold"
        )
        self.regularization = _non_negative(regularization, "regularization")
        self.torque_regularization = _non_negative(
            torque_regularization, "torque_regularization"
        )
        self.torque_weight = torque_weight_of(torque_weight)

    @property
    def solver(self) -> str:
        """Name of the QP solver."""
        return self.backend.solver

    @abc.abstractmethod
    def _prepare(self, f: Formulation) -> object:
        """What the solves of this tick share (costs, factorisations), rows aside."""

    @abc.abstractmethod
    def _solve_z(
        self,
        f: Formulation,
        problem: object,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> tuple[np.ndarray, list[str]]:
        r"""z and failure messages under :math:`l \le C z \le u`.

        Raises:
            QPBackendError: if the first QP fails.
        """

    @abc.abstractmethod
    def _free_z(self, f: Formulation, problem: object) -> np.ndarray:
        """z without any constraint row (for alpha_s)."""

    def _compute(
        self,
        state: RobotState,
        tasks: list[Task],
        constraints: list[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        f = Formulation(state, tasks, constraints, dt, self.level, self.torque_weight)
        return self._compute_formulation(f)

    def _compute_formulation(self, f: Formulation) -> tuple[Command, Status]:
        """:meth:`_compute` on the formulation of the tick (the reference path)."""
        rows = f.rows
        problem = self._prepare(f)
        nz = f.nz
        relaxed: dict[str, float] = {}
        messages: list[str] = []
        C, lower, upper = rows.C, rows.lower, rows.upper
        try:
            z, failures = self._solve_z(f, problem, C, lower, upper)
        except QPBackendError as first_error:
            if not rows.owners:
                raise
            G_blocks, h_blocks = rows.one_sided_blocks()
            try:
                relaxation = relax_constraints(
                    self.backend, rows.owners, G_blocks, h_blocks, nz
                )
            except QPBackendError as error:  # say what failed first, then why
                raise QPBackendError(f"{first_error}; {error}") from error
            relaxed = relaxation.relaxed
            C = np.vstack(G_blocks + [np.zeros((0, nz))])
            upper = np.concatenate(relaxation.h + [np.zeros(0)])
            lower = np.full(upper.shape, -np.inf)
            if not relaxed:
                messages.append(f"{first_error} on the first attempt; solved again")
            z, failures = self._solve_z(f, problem, C, lower, upper)
        messages += [f"relaxed {name!r} by {s:.3g}" for name, s in relaxed.items()]
        messages += failures
        x = f.x_of(z)
        if not math.isfinite(x.dot(x)) and not np.isfinite(x).all():
            raise QPBackendError(f"{self.solver} returned a non-finite point")
        violations = rows.violations(z)
        active_names = []
        broken = False
        for name, value in violations.items():
            if value > -ACTIVE_TOLERANCE:
                active_names.append(name)
                if value > SOLUTION_TOLERANCE and name not in relaxed:
                    broken = True
        if broken:  # a backend may return a wrong point: never pass it on
            shown = ", ".join(
                f"{n!r} by {v:.3g}"
                for n, v in violations.items()
                if n not in relaxed and v > SOLUTION_TOLERANCE
            )
            raise QPBackendError(f"{self.solver} returned a point violating {shown}")
        active = tuple(active_names)
        messages += _joints_past_their_limits(f)
        u, u_dot, torque = f.split(x)
        command = steady_command(u, self.level, u_dot, torque)
        alpha = self._alpha(f, problem, C, lower, upper) if active else 1.0
        if relaxed:
            status = Status(
                ok=False,
                message="; ".join(messages),
                alpha_s=alpha,
                active_constraints=active,
                task_residuals=lambda: f.residuals(x),  # computed when read
                relaxed=tuple(relaxed),
            )
        else:  # the common case, built without Status.__init__ (the same object)
            status = steady_status(
                not failures and not messages,
                "; ".join(messages),
                alpha,
                active,
                lambda: f.residuals(x),  # computed when read
            )
        return command, status

    def _alpha(
        self,
        f: Formulation,
        problem: object,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> Callable[[], float]:
        """alpha_s of the status, computed when read (the rows are this tick's)."""
        z_free = self._free_z(f, problem)  # now: the problem may change later
        return lambda: largest_fraction_within(C, lower, upper, z_free)
