"""Shared machinery of the QP controllers: solver, relaxation, status.

Subclasses implement ``_solve_z(f, G, h, constrained)`` returning z (with
``x = x0 + Z z``, see :mod:`wbc.controllers.formulation`) and a list of
per-level failures. ``QPBackendError`` from it means the hard constraints
may be infeasible: the lowest-priority relaxable constraints are relaxed
(:func:`~wbc.controllers.least_squares.relax_constraints`) and the problem
solved again; if that fails too, the base class brakes. A solution that
violates a hard constraint it was not allowed to relax (by more than
:data:`SOLUTION_TOLERANCE`) is treated as a backend failure, so the robot
brakes rather than follow it.
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np
import numpy.typing as npt

from wbc.constraints.constraint import Constraint
from wbc.controllers.command import Command, Level, Status
from wbc.controllers.controller import Controller, torque_weight_of
from wbc.controllers.formulation import Formulation
from wbc.controllers.least_squares import largest_feasible_fraction, relax_constraints
from wbc.controllers.qp_backend import QPBackend
from wbc.exceptions import ControllerDefinitionError, QPBackendError
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task

SOLUTION_TOLERANCE = 1e-7  # [unit of the constraint] accepted excess of a solution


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
    def _solve_z(
        self, f: Formulation, G: np.ndarray, h: np.ndarray, constrained: bool
    ) -> tuple[np.ndarray, list[str]]:
        """z and failure messages; raises QPBackendError if the first QP fails."""

    def _compute(
        self,
        state: RobotState,
        tasks: list[Task],
        constraints: list[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        f = Formulation(state, tasks, constraints, dt, self.level, self.torque_weight)
        owners = [rows.constraint for rows in f.inequalities]
        G_blocks = [rows.G @ f.Z for rows in f.inequalities]
        h_blocks = [rows.h - rows.G @ f.x0 for rows in f.inequalities]
        nz = f.Z.shape[1]
        relaxed: dict[str, float] = {}
        messages: list[str] = []

        def stack(h_list: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
            G = np.vstack(G_blocks + [np.zeros((0, nz))])
            return G, np.concatenate(h_list + [np.zeros(0)])

        G, h = stack(h_blocks)
        try:
            z, failures = self._solve_z(f, G, h, constrained=True)
        except QPBackendError as first_error:
            if not G_blocks:
                raise
            try:
                relaxation = relax_constraints(
                    self.backend, owners, G_blocks, h_blocks, nz
                )
            except QPBackendError as error:  # say what failed first, then why
                raise QPBackendError(f"{first_error}; {error}") from error
            relaxed = relaxation.relaxed
            G, h = stack(relaxation.h)
            if not relaxed:
                messages.append(f"{first_error} on the first attempt; solved again")
            z, failures = self._solve_z(f, G, h, constrained=True)
        messages += [f"relaxed {name!r} by {s:.3g}" for name, s in relaxed.items()]
        messages += failures
        x = f.x0 + f.Z @ z
        if not np.all(np.isfinite(x)):
            raise QPBackendError(f"{self.solver} returned a non-finite point")
        broken = {  # a backend may return a wrong point: never pass it on
            name: value
            for name, value in f.violations(x).items()
            if name not in relaxed and value > SOLUTION_TOLERANCE
        }
        if broken:
            shown = ", ".join(f"{n!r} by {v:.3g}" for n, v in broken.items())
            raise QPBackendError(f"{self.solver} returned a point violating {shown}")
        active = f.active(x)
        alpha = 1.0
        if active:
            z_free, _ = self._solve_z(
                f, np.zeros((0, nz)), np.zeros(0), constrained=False
            )
            alpha = largest_feasible_fraction(G, h, np.zeros(nz), z_free)
        u, u_dot, torque = f.split(x)
        command = Command(u=u, level=self.level, u_dot=u_dot, torque=torque)
        status = Status(
            ok=not relaxed and not failures and not messages,
            message="; ".join(messages),
            alpha_s=alpha,
            active_constraints=active,
            task_residuals=f.residuals(x),
            relaxed=tuple(relaxed),
        )
        return command, status
