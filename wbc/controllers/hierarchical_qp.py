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
"""

from __future__ import annotations

import numpy as np

from wbc.controllers.formulation import Formulation
from wbc.controllers.least_squares import adaptive_damping, solve_constrained
from wbc.controllers.qp_controller import QPController
from wbc.exceptions import QPBackendError

RANK_TOLERANCE = 1e-9  # singular values of a level below this leave its null space


class HierarchicalQPController(QPController):
    """Strict task hierarchy by priority, hard inequalities at every level.

    See :class:`~wbc.controllers.qp_controller.QPController` for the arguments.
    """

    def _levels(self, f: Formulation) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, A, b) per level, rows already scaled by sqrt(weight)."""
        levels = []
        for priority in sorted({t.task.priority for t in f.tasks}):
            group = [t for t in f.tasks if t.task.priority == priority]
            A = np.vstack([np.sqrt(t.weight)[:, None] * t.A for t in group])
            b = np.concatenate([np.sqrt(t.weight) * t.b for t in group])
            levels.append((f"priority {priority}", A, b))
        if f.level == "torque":
            scale = np.sqrt(f.torque_weight)
            A = np.zeros((f.n_motors, f.nx))
            A[:, f.nu :] = np.diag(scale)
            levels.append(("torque distribution", A, np.zeros(f.n_motors)))
        A = np.zeros((f.nu, f.nx))
        A[:, : f.nu] = np.eye(f.nu)
        levels.append(("minimum norm", A, np.zeros(f.nu)))
        return levels

    def _solve_z(
        self, f: Formulation, G: np.ndarray, h: np.ndarray, constrained: bool
    ) -> tuple[np.ndarray, list[str]]:
        nz0 = f.Z.shape[1]
        z = np.zeros(nz0)  # accumulated in the coordinates of Z_0
        basis = np.eye(nz0)  # Z_k expressed in z coordinates
        failures: list[str] = []
        G_z = G  # rows on z
        for index, (name, A_x, b) in enumerate(self._levels(f)):
            if basis.shape[1] == 0:
                break
            A_z = A_x @ f.Z  # (m, nz0)
            A = A_z @ basis
            r = b - A_x @ f.x0 - A_z @ z
            U, sigma, Vt = np.linalg.svd(A, full_matrices=True)
            k = min(A.shape)
            sigma_min = float(sigma[k - 1]) if k else 1.0
            lam2 = adaptive_damping(sigma_min, self.damping, self.singular_threshold)
            lam2 += self.regularization if name == "minimum norm" else 0.0
            G_level = G_z @ basis
            # z = 0 (the higher levels' solution) must stay feasible: rows the
            # previous QP left a rounding error beyond their bound are held at it
            h_level = h - G_z @ z
            if index > 0:
                h_level = np.maximum(h_level, 0.0)
            try:
                step = solve_constrained(
                    self.backend,
                    A,
                    r,
                    G_level,
                    h_level,
                    lam2,
                    key=("level", index, basis.shape[1]),
                    center=-(basis.T @ z),
                ).z
            except QPBackendError as exc:
                if index == 0:
                    raise
                failures.append(f"{name}: {exc}; kept the higher levels' solution")
                step = np.zeros(basis.shape[1])
            z = z + basis @ step
            rank = int(
                np.sum(sigma > RANK_TOLERANCE * max(1.0, float(sigma[0]) if k else 1.0))
            )
            basis = basis @ Vt[rank:].T
        return z, failures

    def __repr__(self) -> str:
        return f"HierarchicalQPController(level={self.level!r}, solver={self.solver!r})"
