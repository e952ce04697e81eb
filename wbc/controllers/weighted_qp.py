r"""WeightedQPController: every task as a weighted cost, every constraint hard.

Velocity level (x = u):

.. math::

    \min_u \sum_i \|W_i^{1/2}(\bar J_i u - \dot\xi_{d,i})\|^2
    + (\epsilon + \lambda^2)\|u\|^2 \quad \text{s.t.}\quad G u \le h .

Torque level (x = (u̇, Γ) with the dynamics eliminated, see
:mod:`wbc.controllers.formulation`): the task rows are accelerations, and
:math:`\epsilon_\Gamma\|W_\Gamma^{1/2}\Gamma\|^2` distributes the torque of
over-actuated bases. Task priorities are ignored (use the hierarchical
controller for strict priorities); potentials enter as
:math:`\|u - u_0\|^2_{W}` with :math:`u_0 = -K S^T\nabla\mathcal P`.
"""

from __future__ import annotations

import numpy as np

from wbc.controllers.formulation import Formulation
from wbc.controllers.least_squares import adaptive_damping, solve_constrained
from wbc.controllers.qp_controller import QPController


class WeightedQPController(QPController):
    """Weighted least squares on the tasks under hard inequalities.

    See :class:`~wbc.controllers.qp_controller.QPController` for the arguments.
    """

    def _solve_z(
        self, f: Formulation, G: np.ndarray, h: np.ndarray, constrained: bool
    ) -> tuple[np.ndarray, list[str]]:
        rows, rhs = [], []
        for t in f.tasks:
            s = np.sqrt(t.weight)[:, None]
            rows.append(s * (t.A @ f.Z))
            rhs.append(s[:, 0] * (t.b - t.A @ f.x0))
        nz = f.Z.shape[1]
        A_tasks = np.vstack(rows + [np.zeros((0, nz))])
        sigma = (
            np.linalg.svd(A_tasks, compute_uv=False) if A_tasks.shape[0] else np.ones(1)
        )
        lam2 = adaptive_damping(
            float(sigma[min(len(sigma), nz) - 1]), self.damping, self.singular_threshold
        )
        if f.level == "torque" and self.torque_regularization > 0:
            scale = np.sqrt(self.torque_regularization * f.torque_weight)[:, None]
            rows.append(scale * f.Z[f.nu :])
            rhs.append(-scale[:, 0] * f.x0[f.nu :])
        A = np.vstack(rows + [np.zeros((0, nz))])
        r = np.concatenate(rhs + [np.zeros(0)])
        result = solve_constrained(
            self.backend, A, r, G, h, lam2 + self.regularization, key="weighted"
        )
        return result.z, []

    def __repr__(self) -> str:
        return f"WeightedQPController(level={self.level!r}, solver={self.solver!r})"
