r"""The decision variables of one tick and the rows every controller reads.

Velocity level: :math:`x = u` (nu). Torque level: :math:`x = (\dot u, \Gamma)`
(nu + n_motors) with the reduced dynamics (eq. 25) as an equality,

.. math::

    \bar A\dot u + \bar n + \bar B^T f_c = \bar M\Gamma ,

eliminated once and for all: :math:`x = x_0 + Z z` with

.. math::

    x_0 = \begin{bmatrix} 0 \\ \bar M^\star(\bar n + \bar B^T f_c) \end{bmatrix},\quad
    Z = \begin{bmatrix} I & 0 \\ \bar M^\star\bar A & N \end{bmatrix},\quad
    z = (\dot u, \gamma),

where :math:`\bar M^\star = W^{-1}\bar M^T(\bar M W^{-1}\bar M^T)^{-1}` (the
torque-weighted inverse, :math:`W = \mathrm{diag}(1/\Gamma_{max}^2)`) and the
columns of N span :math:`\ker\bar M` (over-actuated bases: torque
distribution). At velocity level :math:`x_0 = 0, Z = I`.

Tasks become rows :math:`A x \approx b`: velocity level
:math:`\bar J u = \dot\xi_d`; torque level
:math:`\bar J\dot u = \ddot\xi_d - \dot{\bar J}u`. Constraints become rows
:math:`G x \le h` (see :mod:`wbc.constraints.constraint` for the mapping of
each variable).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wbc.constraints.constraint import Constraint
from wbc.controllers.command import Level
from wbc.model.dynamics import (
    ExternalWrench,
    ReducedDynamics,
    generalized_wrench_force,
    reduced_dynamics,
)
from wbc.model.robot_state import RobotState
from wbc.tasks.potential import Potential
from wbc.tasks.task import Task


@dataclass
class TaskRows:
    r"""A task as rows on x: :math:`A x \approx b`, weights per row."""

    task: Task
    A: np.ndarray  # (k, nx)
    b: np.ndarray  # (k,)
    weight: np.ndarray  # (k,)
    jacobian: np.ndarray  # (k, nu)

    @property
    def is_potential(self) -> bool:
        """True for a :class:`~wbc.tasks.potential.Potential`."""
        return isinstance(self.task, Potential)


@dataclass
class InequalityRows:
    r"""A constraint as rows on x: :math:`G x \le h`."""

    constraint: Constraint
    G: np.ndarray  # (m, nx)
    h: np.ndarray  # (m,)


def weighted_inverse(M: np.ndarray, weight: np.ndarray) -> np.ndarray:
    r""":math:`W^{-1}M^T(MW^{-1}M^T)^{-1}` for a full-row-rank M, diagonal W."""
    W_inv_MT = M.T / weight[:, None]  # (n, m)
    return W_inv_MT @ np.linalg.inv(M @ W_inv_MT)


def null_space(M: np.ndarray, tolerance: float = 1e-10) -> np.ndarray:
    """Orthonormal basis of ker M, shape (n, n - rank)."""
    n = M.shape[1]
    if M.shape[0] == 0:
        return np.eye(n)
    _, sigma, Vt = np.linalg.svd(M, full_matrices=True)
    rank = int(np.sum(sigma > tolerance * max(1.0, sigma[0] if len(sigma) else 0.0)))
    return Vt[rank:].T


class Formulation:
    r"""Rows and parametrisation of one tick (see module docstring).

    Args:
        state: The robot state.
        tasks: Tasks (and potentials).
        constraints: Hard constraints.
        dt: Tick length [s].
        level: ``"velocity"`` or ``"torque"``.
        torque_weight: W of the torque distribution, shape (n_motors,);
            default :math:`1/\Gamma_{max}^2`.
    """

    def __init__(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
        level: Level,
        torque_weight: np.ndarray | None = None,
    ) -> None:
        robot = state.robot
        self.state, self.level, self.dt = state, level, dt
        self.nu, self.n_motors = robot.nu, robot.n_motors
        self.torque_weight = (
            1.0 / robot.motor_torque_limit**2
            if torque_weight is None
            else torque_weight
        )
        self.dynamics: ReducedDynamics | None = None
        self.wrenches: tuple[ExternalWrench, ...] = ()
        self.contact_force = np.zeros(self.nu)  # B_bar^T f_c, reduced
        if level == "velocity":
            self.nx = self.nu
            self.x0 = np.zeros(self.nx)
            self.Z = np.eye(self.nx)
        else:
            self._setup_torque(state, tasks)
        self.tasks = [self._task_rows(t) for t in tasks]
        self.inequalities = [r for c in constraints if (r := self._rows(c)) is not None]

    # ------------------------------------------------------------ torque level
    def _setup_torque(self, state: RobotState, tasks: Sequence[Task]) -> None:
        nu, n_m = self.nu, self.n_motors
        dyn = reduced_dynamics(state)
        self.dynamics = dyn
        self.wrenches = tuple(w for t in tasks for w in t.external_wrenches(state))
        if self.wrenches:
            self.contact_force = state.S.T @ generalized_wrench_force(
                state, self.wrenches
            )
        self.M_star = weighted_inverse(dyn.M_bar, self.torque_weight)  # (n_m, nu)
        N = null_space(dyn.M_bar)  # (n_m, n_m - nu)
        self.nx = nu + n_m
        self.x0 = np.concatenate(
            [np.zeros(nu), self.M_star @ (dyn.n_bar + self.contact_force)]
        )
        Z = np.zeros((self.nx, nu + N.shape[1]))
        Z[:nu, :nu] = np.eye(nu)
        Z[nu:, :nu] = self.M_star @ dyn.A_bar
        Z[nu:, nu:] = N
        self.Z = Z

    # ------------------------------------------------------------ rows
    def _task_rows(self, task: Task) -> TaskRows:
        state = self.state
        J = np.asarray(task.compute_jacobian(state), dtype=float)  # (k, nu)
        if self.level == "velocity":
            A = J
            b = np.asarray(task.compute_desired_velocity(state), dtype=float)
        else:
            A = np.hstack([J, np.zeros((J.shape[0], self.n_motors))])
            b = task.compute_desired_acceleration(state) - task.compute_drift(state)
        return TaskRows(task, A, b, task.weight, J)

    def _rows(self, constraint: Constraint) -> InequalityRows | None:
        ineq = constraint.compute_inequalities(self.state, self.dt)
        if ineq is None or ineq.G.shape[0] == 0:
            return None
        G, h, var = ineq.G, ineq.h, ineq.variable
        u_prev = self.state.u
        if self.level == "velocity":
            if var == "u":
                return InequalityRows(constraint, G, h)
            if var == "u_dot":  # u_dot = (u - u_prev) / dt
                return InequalityRows(constraint, G / self.dt, h + G @ u_prev / self.dt)
            return None  # torque rows do not apply at velocity level
        G_x = np.zeros((G.shape[0], self.nx))
        if var == "u":  # u = u_prev + dt u_dot
            G_x[:, : self.nu] = self.dt * G
            return InequalityRows(constraint, G_x, h - G @ u_prev)
        if var == "u_dot":
            G_x[:, : self.nu] = G
        else:
            G_x[:, self.nu :] = G
        return InequalityRows(constraint, G_x, h)

    # ------------------------------------------------------------ results
    def split(
        self, x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(u, u_dot, torque)`` from x (u_dot, torque None at velocity level)."""
        if self.level == "velocity":
            return x, None, None
        u_dot, torque = x[: self.nu], x[self.nu :]
        return self.state.u + self.dt * u_dot, u_dot, torque

    def residuals(self, x: np.ndarray) -> dict[str, float]:
        r"""Task name -> :math:`\|A x - b\|` (unweighted)."""
        out: dict[str, float] = {}
        for rows in self.tasks:
            name = rows.task.name
            if name in out:
                k = 2
                while f"{name}#{k}" in out:
                    k += 1
                name = f"{name}#{k}"
            out[name] = float(np.linalg.norm(rows.A @ x - rows.b))
        return out

    def violations(self, x: np.ndarray) -> dict[str, float]:
        """Constraint name -> largest :math:`(Gx - h)_i`."""
        out: dict[str, float] = {}
        for rows in self.inequalities:
            value = float(np.max(rows.G @ x - rows.h))
            name = rows.constraint.name
            out[name] = max(value, out.get(name, -np.inf))
        return out

    def active(self, x: np.ndarray, tolerance: float = 1e-7) -> tuple[str, ...]:
        """Names of constraints with a row within ``tolerance`` of its bound."""
        return tuple(name for name, v in self.violations(x).items() if v > -tolerance)
