r"""HierarchicalQPController: strict priorities, one least-squares QP per level.

Levels are the distinct task priorities (0 first). With :math:`x = x_0 + Z_0 z`
(:mod:`wbc.controllers.formulation`), level k solves

.. math::

    \min_{z_k} \|W_k^{1/2}(A_k(x_{k-1} + Z_{k-1}z_k) - b_k)\|^2 + \lambda_k^2\|z_k\|^2
    \quad\text{s.t.}\quad G(x_{k-1} + Z_{k-1}z_k) \le h,

(the damping :math:`\lambda_k^2` acting on the part of the whole command that
level k can still change, so the result does not depend on which optimum the
higher levels returned), then :math:`x_k = x_{k-1} + Z_{k-1}z_k` and
:math:`Z_k = Z_{k-1}\,\mathrm{null}(A_kZ_{k-1})`: every lower level moves
only where :math:`A_k x` keeps its optimum, so it can never increase a higher
level's residual (the "equality" form of the hierarchy, exact since the
optimal :math:`A_k x` is unique). Hard inequalities hold at every level. At
torque level a last level distributes torque
(:math:`\min\|W_\Gamma^{1/2}\Gamma\|`), then a minimum-norm level makes the
command unique.

With no inequality active, level 1 = a task and level 2 =
:math:`\|u - u_0\|_W` equals the closed form of eq. 18 (and eq. 26 with
:math:`W = \bar A`) to rounding.

The SVD of each level's rows (its damping, its damped minimum-norm step and
the null space :math:`Z_k`) does not depend on the constraints: it is
computed once per tick and serves both the constrained pass and the
unconstrained one that :math:`\alpha_s` needs.
"""

from __future__ import annotations

import numpy as np

from wbc.controllers.formulation import Formulation
from wbc.controllers.least_squares import (
    QP_REGULARIZATION,
    adaptive_damping,
    holds,
    primal_active_set,
)
from wbc.controllers.qp_controller import QPController
from wbc.exceptions import QPBackendError

RANK_TOLERANCE = 1e-9  # singular values of a level below this leave its null space
LEVEL_REGULARIZATION = 0.0  # [relative to sigma_max^2] pull of a level's QP to c


class _Level:
    """One level of the hierarchy: its rows on z and their SVD in the level basis."""

    __slots__ = ("name", "A_z", "b", "basis", "A", "lam2", "step_map", "V", "sigma2")

    def __init__(
        self,
        name: str,
        A_z: np.ndarray,
        b: np.ndarray,
        basis: np.ndarray | None,
        A: np.ndarray,
        lam2: float,
        step_map: np.ndarray,
        V: np.ndarray,
        sigma2: np.ndarray,
    ) -> None:
        self.name = name
        self.A_z = A_z  # (m, nz0) rows on z, scaled by sqrt(weight)
        self.b = b  # (m,) right-hand side minus A x0
        self.basis = basis  # (nz0, n_k) Z_{k-1} in z coordinates; None: identity
        self.A = A  # (m, n_k) = A_z @ basis
        self.lam2 = lam2
        self.step_map = step_map  # (n_k, m): damped minimum-norm inverse of A
        self.V = V  # (n_k, n_k) right singular vectors of A
        self.sigma2 = sigma2  # (n_k,) squared singular values, zero-padded


class _Hierarchy:
    __slots__ = ("levels", "nz")

    def __init__(self, levels: list[_Level], nz: int) -> None:
        self.levels = levels
        self.nz = nz


class HierarchicalQPController(QPController):
    """Strict task hierarchy by priority, hard inequalities at every level.

    See :class:`~wbc.controllers.qp_controller.QPController` for the arguments.
    """

    def _level_rows(self, f: Formulation) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, A on z, b - A x0) per level, rows already scaled by sqrt(weight)."""
        nu, nz = f.nu, f.nz
        levels = []
        for priority in sorted({t.task.priority for t in f.tasks}):
            group = [t for t in f.tasks if t.task.priority == priority]
            if len(group) == 1:
                J, b, w = group[0].jacobian, group[0].b, group[0].weight
            else:
                J = np.concatenate([t.jacobian for t in group])
                b = np.concatenate([t.b for t in group])
                w = np.concatenate([t.weight for t in group])
            s = np.sqrt(w)
            A = J * s[:, None]
            if nz != nu:
                A = np.hstack([A, np.zeros((A.shape[0], nz - nu))])
            levels.append((f"priority {priority}", A, b * s))
        if f.level == "torque":
            scale = np.sqrt(f.torque_weight)
            levels.append(
                (
                    "torque distribution",
                    scale[:, None] * f.torque_map,
                    -scale * f.torque_offset,
                )
            )
        A = np.zeros((nu, nz))
        A.flat[:: nz + 1] = 1.0  # [I, 0]
        levels.append(("minimum norm", A, np.zeros(nu)))
        return levels

    def _prepare(self, f: Formulation) -> _Hierarchy:
        nz0 = f.nz
        basis: np.ndarray | None = None  # identity
        levels: list[_Level] = []
        for name, A_z, b in self._level_rows(f):
            n_k = nz0 if basis is None else basis.shape[1]
            if n_k == 0:
                break
            A = A_z if basis is None else A_z @ basis
            U, sigma, Vt = np.linalg.svd(A, full_matrices=True)
            k = min(A.shape)
            sigma_min = float(sigma[k - 1]) if k else 1.0
            lam2 = adaptive_damping(sigma_min, self.damping, self.singular_threshold)
            lam2 += self.regularization if name == "minimum norm" else 0.0
            # damped minimum-norm inverse (as damped_solve): V diag(inv) U^T
            tol = max(A.shape) * np.finfo(float).eps * (float(sigma[0]) if k else 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.where(sigma > tol, sigma / (sigma**2 + lam2), 0.0)
            step_map = (Vt[:k].T * inv) @ U[:, :k].T  # (n_k, m)
            top = float(sigma[0]) if k else 0.0
            sigma2 = np.zeros(n_k)
            sigma2[:k] = sigma * sigma
            V = Vt.T
            levels.append(_Level(name, A_z, b, basis, A, lam2, step_map, V, sigma2))
            rank = int(np.sum(sigma > RANK_TOLERANCE * max(1.0, top)))
            null = Vt[rank:].T  # (n_k, n_k - rank)
            basis = null if basis is None else basis @ null
        return _Hierarchy(levels, nz0)

    def _free_z(self, f: Formulation, problem: object) -> np.ndarray:
        assert isinstance(problem, _Hierarchy)
        z = np.zeros(problem.nz)
        for level in problem.levels:
            basis = level.basis
            c = -z if basis is None else -(basis.T @ z)  # damping acts on x
            r = level.b - level.A_z @ z
            step = c + level.step_map @ (r - level.A @ c)
            z = z + step if basis is None else z + basis @ step
        return z

    def _solve_z(
        self,
        f: Formulation,
        problem: object,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> tuple[np.ndarray, list[str]]:
        assert isinstance(problem, _Hierarchy)
        z = np.zeros(problem.nz)  # accumulated in the coordinates of Z_0
        failures: list[str] = []
        for index, level in enumerate(problem.levels):
            basis = level.basis
            c = -z if basis is None else -(basis.T @ z)  # damping acts on x
            A = level.A
            r = level.b - level.A_z @ z
            step_free = c + level.step_map @ (r - A @ c)
            C_level = C if basis is None else C @ basis
            if C.shape[0]:
                value = C @ z
                lower_level, upper_level = lower - value, upper - value
                if index > 0:
                    # z = 0 (the higher levels' solution) must stay feasible:
                    # rows the previous QP left a rounding error beyond their
                    # bound are held at it
                    lower_level = np.minimum(lower_level, 0.0)
                    upper_level = np.maximum(upper_level, 0.0)
            else:
                lower_level = upper_level = np.zeros(0)
            if holds(C_level, lower_level, upper_level, step_free):
                step = step_free
            else:
                try:
                    step = self._level_qp(
                        level, index, r, c, C_level, lower_level, upper_level
                    )
                except QPBackendError as exc:
                    if index == 0:
                        raise
                    failures.append(
                        f"{level.name}: {exc}; kept the higher levels' solution"
                    )
                    step = np.zeros(A.shape[1])
            z = z + step if basis is None else z + basis @ step
        return z, failures

    def _level_qp(
        self,
        level: _Level,
        index: int,
        r: np.ndarray,
        c: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> np.ndarray:
        r""":math:`\min\|A s - r\|^2 + w\|s - c\|^2` under the rows (QP backend)."""
        A = level.A
        n = A.shape[1]
        sigma2 = level.sigma2
        weight = level.lam2 + max(
            QP_REGULARIZATION, LEVEL_REGULARIZATION * max(1.0, float(sigma2[0]))
        )
        P = A.T @ A
        P.flat[:: n + 1] += weight
        q = -(A.T @ r) - weight * c
        try:
            return self.backend.solve_bounds(
                P, q, C, lower, upper, ("level", index, n), feasible_start=index > 0
            )
        except QPBackendError:
            if not holds(C, lower, upper, np.zeros(n)):
                raise  # z = 0 is not feasible either: let the caller relax
            up, low = np.isfinite(upper), np.isfinite(lower)
            G = np.concatenate([C[up], -C[low]])
            h = np.concatenate([upper[up], -lower[low]])
            return primal_active_set(P, q, G, h, np.zeros(n))

    def __repr__(self) -> str:
        return f"HierarchicalQPController(level={self.level!r}, solver={self.solver!r})"
