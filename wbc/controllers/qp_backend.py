r"""The one module that imports the QP solvers: solve a dense QP by solver name.

.. math::

    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.}\quad G x \le h

``"proxqp"`` is driven directly through ``proxsuite.proxqp.dense`` (one QP
object per problem key and size, warm-started from its previous result);
every other name goes through ``qpsolvers.solve_problem``.

- Tolerances are tight (1e-9) because the unknowns can be small
  (millimetres per tick). proxqp's infeasibility thresholds are lowered so
  that tight, feasible problems are not declared infeasible, and its duality
  gap is checked (warm-started, proxqp otherwise reports some far-from-optimal
  points as solved).
- Rows of G are scaled to unit norm; numerically zero rows are dropped (or
  reported infeasible if their bound is negative).
- Every solution is polished by a few active-set steps (:func:`polish`); a
  solution that is not "found" but satisfies every row to 1e-9 once polished
  is accepted.
- If the named solver still fails, the fallback solvers are tried (counted in
  ``QPBackend.fallback_count``); otherwise
  :class:`wbc.exceptions.QPBackendError` is raised, which the controllers catch.
"""

from __future__ import annotations

import logging
import warnings
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp

from wbc.exceptions import ControllerDefinitionError, QPBackendError

logger = logging.getLogger(__name__)

DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "proxqp": {
        "eps_abs": 1e-9,
        "eps_rel": 0.0,
        "eps_primal_inf": 1e-14,
        "eps_dual_inf": 1e-14,
        "check_duality_gap": True,  # without it warm starts stop at wrong points
        "eps_duality_gap_abs": 1e-9,
        "eps_duality_gap_rel": 0.0,
        "max_iter": 200,  # bounded work; a not-converged point is polished
        "max_iter_in": 50,
    },
    "osqp": {  # ADMM stalls at tight tolerances here; polishing gives the rest
        "eps_abs": 1e-5,
        "eps_rel": 1e-5,
        "max_iter": 20000,
        "polish": True,
        "polish_refine_iter": 10,
        "verbose": False,
    },
    "daqp": {"primal_tol": 1e-9},
}
RETRY_OPTIONS: dict[str, list[dict[str, Any]]] = {
    "daqp": [{}],  # daqp's own defaults (primal_tol 1e-6) succeed where 1e-9 fails
}
FOUND_TOLERANCE = 1e-7  # a "found" x may exceed a (unit-norm) row by this, no more
FALLBACK_SOLVERS = ("daqp", "proxqp")  # tried, in order, when the solver fails
WARM_STARTED = {"proxqp", "qpoases", "quadprog"}  # a primal guess helps these
ACCEPT_TOLERANCE = 1e-9  # a not-"found" x within this of every bound is accepted
_SPARSE_SOLVERS = {"osqp", "scs", "clarabel", "ecos", "highs", "piqp", "qpalm"}
_INFINITY = 1e20


def polish(
    P: np.ndarray,
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    x: np.ndarray,
    guess_tolerance: float = 1e-5,
    rounds: int = 8,
) -> np.ndarray:
    r"""Refine an approximate solution by a few active-set steps (exact to rounding).

    Rows within ``guess_tolerance`` of their bound (or within twice the
    largest violation of x, if larger) start as active; each round
    solves the KKT system :math:`[P, G_a^T; G_a, 0][x; \mu] = [-q; h_a]`
    (least squares), adds the most violated row or drops the row with the most
    negative multiplier, and stops when the point is primal and dual feasible.
    The refined point replaces x only if it is feasible and no costlier.
    """
    n = q.shape[0]
    scale = 1.0 + np.abs(h)
    slack = (h - G @ x) / scale
    tolerance = max(guess_tolerance, -2.0 * float(np.min(slack, initial=0.0)))
    active = slack < tolerance
    best = x

    def cost(y: np.ndarray) -> float:
        return float(0.5 * y @ P @ y + q @ y)

    for _ in range(rounds):
        index = np.flatnonzero(active)
        G_a = G[index]
        m_a = len(index)
        K = np.block([[P, G_a.T], [G_a, np.zeros((m_a, m_a))]])
        rhs = np.concatenate([-q, h[index]])
        try:
            solution = np.linalg.lstsq(K, rhs, rcond=None)[0]
        except np.linalg.LinAlgError:
            break
        x_p, mu = solution[:n], solution[n:]
        if not np.all(np.isfinite(solution)):
            break
        excess = (G @ x_p - h) / scale
        if np.any(excess > 1e-12):
            active[int(np.argmax(excess))] = True
            continue
        if m_a and np.min(mu) < -1e-9 * (1.0 + np.max(np.abs(mu))):
            active[index[int(np.argmin(mu))]] = False
            continue
        best = x_p
        break
    if best is x:
        return x
    c_x = cost(x)
    feasible_x = bool(np.all(G @ x <= h + 1e-9 * scale))
    if not feasible_x or cost(best) <= c_x + 1e-9 * (1.0 + abs(c_x)):
        return best
    return x


def available_solvers() -> list[str]:
    """Names of the QP solvers installed (``qpsolvers.available_solvers``)."""
    return list(qpsolvers.available_solvers)


class QPBackend:
    """A named QP solver with warm start.

    Args:
        solver: Any name in :func:`available_solvers`; ``"proxqp"`` by default.
        fallback: If the solver fails on a problem, try :data:`FALLBACK_SOLVERS`
            before raising (counted in ``fallback_count``). ADMM (osqp) can stall
            on the degenerate lower levels of a hierarchy, whose feasible set
            may have no interior.
        **options: Solver options, overriding :data:`DEFAULT_OPTIONS`.

    Raises:
        ControllerDefinitionError: if the solver is not installed.
    """

    def __init__(
        self,
        solver: str = "proxqp",
        fallback: bool = True,
        **options: Any,
    ) -> None:
        if solver not in qpsolvers.available_solvers:
            raise ControllerDefinitionError(
                f"QP solver {solver!r} is not available; installed: "
                f"{sorted(qpsolvers.available_solvers)}"
            )
        self.solver = solver
        self.options = {**DEFAULT_OPTIONS.get(solver, {}), **options}
        self._warm: dict[object, np.ndarray] = {}
        self._proxqp: dict[object, Any] = {}
        self.calls = 0  # QPs solved (for benchmarks)
        self.fallback_count = 0  # QPs the fallback solvers had to solve
        self.fallback_solvers = (
            [
                s
                for s in FALLBACK_SOLVERS
                if s != solver and s in qpsolvers.available_solvers
            ]
            if fallback
            else []
        )

    def _options(self, solver: str) -> dict[str, Any]:
        return (
            self.options if solver == self.solver else DEFAULT_OPTIONS.get(solver, {})
        )

    def solve(
        self,
        P: np.ndarray,
        q: np.ndarray,
        G: np.ndarray | None = None,
        h: np.ndarray | None = None,
        key: object = None,
    ) -> np.ndarray:
        """Solve the QP; ``key`` names the problem for warm starting.

        Raises:
            QPBackendError: if the solver finds no (finite, feasible) solution.
        """
        self.calls += 1
        n = q.shape[0]
        if G is None or h is None or G.shape[0] == 0:
            G, h = np.zeros((0, n)), np.zeros(0)
        norms = np.linalg.norm(G, axis=1)
        empty = norms <= 1e-12 * max(1.0, float(np.max(norms, initial=0.0)))
        if np.any(h[empty] < -ACCEPT_TOLERANCE):
            raise QPBackendError(
                f"{self.solver}: a zero row has a negative bound (infeasible)"
            )
        G, h = G[~empty] / norms[~empty, None], h[~empty] / norms[~empty]
        try:
            x = self._solve_with(self.solver, P, q, G, h, key)
        except QPBackendError as error:
            for other in self.fallback_solvers:
                try:
                    x = self._solve_with(other, P, q, G, h, key)
                except QPBackendError:
                    continue
                self.fallback_count += 1
                logger.debug("%s; solved by the fallback %s", error, other)
                break
            else:
                raise
        self._warm[key] = x
        return x

    def _solve_with(
        self,
        solver: str,
        P: np.ndarray,
        q: np.ndarray,
        G: np.ndarray,
        h: np.ndarray,
        key: object,
    ) -> np.ndarray:
        n = q.shape[0]
        attempts: list[dict[str, Any] | None] = [None, *RETRY_OPTIONS.get(solver, [])]
        for options in attempts:
            try:
                if solver == "proxqp":
                    x, found = self._solve_proxqp(P, q, G, h, key)
                else:
                    x, found = self._solve_qpsolvers(solver, P, q, G, h, key, options)
            except Exception as exc:  # a solver crash is reported, never raw
                raise QPBackendError(f"{solver} failed: {exc}") from exc
            if x is None or x.shape != (n,) or not np.all(np.isfinite(x)):
                continue
            x = polish(P, q, G, h, x)
            excess = float(np.max((G @ x - h) / (1.0 + np.abs(h)), initial=0.0))
            if excess <= ACCEPT_TOLERANCE or (found and excess <= FOUND_TOLERANCE):
                return x
        raise QPBackendError(f"{solver} found no solution (infeasible or failed)")

    def _solve_proxqp(
        self, P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray, key: object
    ) -> tuple[np.ndarray | None, bool]:
        import proxsuite

        n, m = q.shape[0], G.shape[0]
        cache_key = (key, n, m)
        qp = self._proxqp.get(cache_key)
        lower = np.full(m, -_INFINITY)
        G_in = G if m else None
        bounds = (lower, h) if m else (None, None)
        if qp is None:
            qp = proxsuite.proxqp.dense.QP(n, 0, m)
            for name, value in self._options("proxqp").items():
                setattr(qp.settings, name, value)
            qp.init(P, q, None, None, G_in, *bounds)
            qp.solve()
            # warm start from the previous result only once there is one
            # (setting it before the first solve crashes proxsuite 0.8)
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            self._proxqp[cache_key] = qp
        else:
            qp.update(P, q, None, None, G_in, *bounds, update_preconditioner=True)
            qp.solve()
        solved = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        x = np.array(qp.results.x, dtype=float)
        if not solved:  # never warm-start from a failed result
            del self._proxqp[cache_key]
        return x, solved

    def _solve_qpsolvers(
        self,
        solver: str,
        P: np.ndarray,
        q: np.ndarray,
        G: np.ndarray,
        h: np.ndarray,
        key: object,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray | None, bool]:
        n = q.shape[0]
        warm = self._warm.get(key)
        initvals = warm if warm is not None and warm.shape == (n,) else None
        if solver not in WARM_STARTED:
            initvals = None
        G_opt: Any = G if G.shape[0] else None
        h_opt = h if G.shape[0] else None
        P_in: Any = P
        if solver in _SPARSE_SOLVERS:
            P_in = sp.csc_matrix(P)
            G_opt = None if G_opt is None else sp.csc_matrix(G_opt)
        problem = qpsolvers.Problem(P_in, q, G_opt, h_opt)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            solution = qpsolvers.solve_problem(
                problem,
                solver=solver,
                initvals=initvals,
                **(self._options(solver) if options is None else options),
            )
        x = None if solution.x is None else np.asarray(solution.x, dtype=float)
        return x, bool(solution.found)

    def reset(self) -> None:
        """Forget the warm-start data and the cached solver objects."""
        self._warm.clear()
        self._proxqp.clear()

    def __repr__(self) -> str:
        return f"QPBackend({self.solver!r})"
