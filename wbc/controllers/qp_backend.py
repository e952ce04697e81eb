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

The controllers' hot path is :meth:`QPBackend.solve_bounds`, on two-sided rows
:math:`l \le C x \le u` (half the rows of the one-sided form):

1. Hot start: the active set of the previous solution with the same key is
   tried first: one equality-constrained solve (:func:`kkt_point`, an LU of
   the KKT system), accepted only if it is a
   KKT point (every row within 1e-9 of its bounds, every multiplier of the
   right sign), i.e. *the* optimum of the strictly convex QP. While the
   active set does not change between ticks, this is all a tick costs.
2. Otherwise the named solver: ``proxqp`` directly on the two-sided rows
   (one QP object per key and size, updated and warm-started, preconditioner
   kept), its active set then refined to the exact KKT point the same way;
   any other solver, or a proxqp failure, goes through :meth:`QPBackend.solve`
   above (with polish, retries and fallbacks).
3. At a degenerate vertex (dependent active rows, e.g. a motor's velocity
   and acceleration bounds reached together) the active set is cut to an
   independent subset; if no KKT point is found, daqp solves the QP exactly
   and its active set is kept for the next hot start. Only if that fails
   is the solver's point polished. So every point returned (by
   :meth:`QPBackend.solve` too) depends on the problem alone: proxqp's own
   rounding varies with the heap layout (1e-17, but a closed loop amplifies
   it), and would make a run differ between processes.
"""

from __future__ import annotations

import logging
import math
import warnings
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp
from scipy.linalg import lapack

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
KKT_TOLERANCE = 1e-9  # [unit of the row] a KKT point may exceed a bound by this
SOLVED_TOLERANCE = 1e-8  # [unit of the row] ... and a point proxqp calls solved
ROUNDING = 1e-12  # and by this fraction of |bound| (bounds carry shifts like C u/dt)
PIVOT_RATIO = 1e-8  # an LU pivot below this fraction of the largest: not trusted
PRECONDITIONER_ITERATIONS = 30  # proxqp recomputes its preconditioner above this


def _within(
    value: np.ndarray, lower: np.ndarray, upper: np.ndarray, tolerance: float
) -> bool:
    """lower <= value <= upper, to tolerance + ROUNDING |bound| (inf bounds hold)."""
    if value.shape[0] == 0:
        return True
    excess = np.maximum(value - upper, lower - value)  # -inf on infinite bounds
    if excess.max() <= tolerance:  # the common case: no rounding allowance needed
        return True
    return bool(
        (value <= upper + (tolerance + ROUNDING * np.abs(upper))).all()
        and (value >= lower - (tolerance + ROUNDING * np.abs(lower))).all()
    )


MULTIPLIER_TOLERANCE = 1e-10  # ... and have a multiplier this far of the wrong sign


def kkt_point(
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    active: np.ndarray,
    upper_side: np.ndarray,
) -> np.ndarray | None:
    r"""The optimum of :math:`\tfrac12 z^TPz + q^Tz` if ``active`` is its active set.

    Solves the KKT system of the active rows :math:`C_a z = d_a`
    (``upper_side``: at the upper bound, else the lower) by LU,

    .. math::

        \begin{bmatrix} P & C_a^T \\ C_a & 0 \end{bmatrix}
        \begin{bmatrix} z \\ \mu \end{bmatrix} =
        \begin{bmatrix} -q \\ d_a \end{bmatrix},

    and returns z if the LU is well conditioned (:data:`PIVOT_RATIO`), z
    satisfies every row (within :data:`KKT_TOLERANCE`) and every multiplier
    has the sign of its side (:math:`\mu \ge 0` at an
    upper bound, :math:`\le 0` at a lower one): then z is the unique optimum
    of the strictly convex QP. Otherwise (or if the system is singular) None.
    """
    n, a = q.shape[0], active.shape[0]
    K = np.zeros((n + a, n + a))
    K[:n, :n] = P
    C_a = C[active]
    K[n:, :n] = C_a
    K[:n, n:] = C_a.T
    rhs = np.empty(n + a)
    rhs[:n] = -q
    rhs[n:] = np.where(upper_side, upper[active], lower[active])
    lu, pivots, info = lapack.dgetrf(K, overwrite_a=1)
    if info != 0:
        return None
    pivot = np.abs(lu.diagonal())
    if pivot.min() < PIVOT_RATIO * pivot.max():
        return None  # near-singular (e.g. a null space of P no active row pins)
    solution, info = lapack.dgetrs(lu, pivots, rhs, overwrite_b=1)
    if info != 0:
        return None
    z, mu = solution[:n], solution[n:]
    if a and not _signs_hold(mu, upper_side):
        return None
    return _kkt_feasible(z, C, lower, upper)


def _signs_hold(mu: np.ndarray, upper_side: np.ndarray) -> bool:
    """Every multiplier of the right sign (>= 0 at an upper bound), to tolerance."""
    if mu.shape[0] <= _SMALL:  # Python floats: cheaper than numpy calls
        values = mu.tolist()
        signed = [
            m if up else -m for m, up in zip(values, upper_side.tolist(), strict=True)
        ]
        lowest = min(signed)
        return not (
            lowest < 0.0
            and lowest < -MULTIPLIER_TOLERANCE * (1.0 + max(map(abs, values)))
        )
    lowest = np.where(upper_side, mu, -mu).min()
    return not (
        lowest < 0.0 and lowest < -MULTIPLIER_TOLERANCE * (1.0 + np.abs(mu).max())
    )


_SMALL = 16  # up to this many multipliers, the checks run on Python floats


def _kkt_feasible(
    z: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray | None:
    """z if it is finite and keeps every row within KKT_TOLERANCE, else None."""
    if not math.isfinite(z.dot(z)) or not _within(
        C.dot(z), lower, upper, KKT_TOLERANCE
    ):
        return None
    return z


def kkt_point_factored(
    factor: np.ndarray,
    z_free: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    active: np.ndarray,
    upper_side: np.ndarray,
) -> np.ndarray | None:
    r""":func:`kkt_point` from the Cholesky factor L of P (range-space form).

    With :math:`z_f = -P^{-1}q` and :math:`Y = L^{-1}C_a^T`, the multipliers
    solve :math:`(Y^TY)\mu = C_a z_f - d_a` and
    :math:`z = z_f - P^{-1}C_a^T\mu`: a triangular solve and an a x a system
    instead of the LU of the (n + a) KKT matrix. The same acceptance tests
    (conditioning of :math:`Y^TY`, multiplier signs, every row within
    :data:`KKT_TOLERANCE`); None if any fails.
    """
    a = active.shape[0]
    if a == 0:
        z = z_free
    elif a == 1:  # the common hot start: one active row, scalar algebra
        row, at_upper = int(active[0]), bool(upper_side[0])
        c = C[row]
        y = lapack.dtrtrs(factor, c, lower=1)[0]
        g = float(y.dot(y))
        if not g > 0.0:
            return None
        mu = (float(c.dot(z_free)) - float(upper[row] if at_upper else lower[row])) / g
        if (mu if at_upper else -mu) < -MULTIPLIER_TOLERANCE * (1.0 + abs(mu)):
            return None
        z = z_free - mu * lapack.dpotrs(factor, c, lower=1)[0]
    else:
        C_a = C[active]
        Y = lapack.dtrtrs(factor, C_a.T, lower=1)[0]  # (n, a)
        d = np.where(upper_side, upper[active], lower[active])
        residual = C_a.dot(z_free) - d
        G_factor, info = lapack.dpotrf(Y.T.dot(Y), lower=1, overwrite_a=1)
        if info != 0:
            return None  # dependent active rows
        diagonal = [abs(value) for value in G_factor.diagonal().tolist()]
        if min(diagonal) < _FACTOR_RATIO * max(diagonal):
            return None  # near-dependent active rows
        mu = lapack.dpotrs(G_factor, residual, lower=1)[0]
        if not _signs_hold(mu, upper_side):
            return None
        z = z_free - lapack.dpotrs(factor, C_a.T.dot(mu), lower=1)[0]
    return _kkt_feasible(z, C, lower, upper)


_FACTOR_RATIO = 1e-4  # Cholesky diagonal ratio ~ sqrt(PIVOT_RATIO): near-singular
INDEPENDENCE_TOLERANCE = 1e-9  # a unit row this close to the span of others: dependent
EXACT_OPTIONS: dict[str, Any] = {"primal_tol": 1e-12}  # daqp, when refining fails


def independent_rows(C: np.ndarray, tol: float = INDEPENDENCE_TOLERANCE) -> np.ndarray:
    """Indices of a maximal independent subset of the unit rows C, greedily in order.

    A row is kept if its distance to the span of the rows kept before it
    exceeds ``tol`` (Gram–Schmidt, twice for orthogonality).
    """
    basis = np.zeros((0, C.shape[1]))
    keep = []
    for i, row in enumerate(C):
        r = row - basis.T.dot(basis.dot(row))
        r = r - basis.T.dot(basis.dot(r))
        length = float(np.sqrt(r.dot(r)))
        if length > tol:
            basis = np.vstack([basis, r / length])
            keep.append(i)
    return np.array(keep, dtype=int)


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
        self._active_sets: dict[object, tuple[np.ndarray, np.ndarray]] = {}
        self.calls = 0  # QPs solved (for benchmarks)
        self.fallback_count = 0  # QPs the fallback solvers had to solve
        self.hot_starts = 0  # QPs solved by the previous active set alone
        self.fallback_solvers = (
            [
                s
                for s in FALLBACK_SOLVERS
                if s != solver and s in qpsolvers.available_solvers
            ]
            if fallback
            else []
        )

    def __getstate__(self) -> dict[str, Any]:
        """A copy or a pickle without proxsuite's solver objects.

        ``copy.deepcopy`` of a proxsuite QP gives an object that shares the
        original's memory (using both crashed the process); the copy makes its
        own on its first solve of each problem (cold, then warm-started as
        usual). The warm-start points and active sets are kept.
        """
        state = self.__dict__.copy()
        state["_proxqp"] = {}
        return state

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
        # the exact KKT point of its active set: independent of the solver's
        # rounding (the caller may derive bounds from x, as the relaxation)
        self._refine(P, q, G, np.full(h.shape, -np.inf), h, key, x)
        self._warm[key] = x
        return x

    def hot_start(
        self,
        P: np.ndarray,
        q: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        key: object = None,
        factor: np.ndarray | None = None,
        x_free: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """The optimum from the last active set of ``key``, or None.

        None when there is none (or it was forgotten) or when it no longer
        gives a KKT point; arguments as in :meth:`solve_bounds`, plus
        ``factor``, the lower Cholesky factor of P, with ``x_free`` =
        :math:`-P^{-1}q`: the KKT system is then solved by
        :func:`kkt_point_factored`.
        """
        guess = self._active_sets.get((key, q.shape[0], C.shape[0]))
        if guess is None:  # same key and sizes: the row indices still apply
            return None
        if factor is not None and x_free is not None:
            z = kkt_point_factored(factor, x_free, C, lower, upper, *guess)
        else:
            z = kkt_point(P, q, C, lower, upper, *guess)
        if z is not None:
            self.calls += 1
            self.hot_starts += 1
            self._warm[key] = z
        return z

    def forget_active_set(self, key: object, n: int, m: int) -> None:
        """Drop the active set of ``key`` (n variables, m rows): none is active."""
        self._active_sets.pop((key, n, m), None)

    def solve_bounds(
        self,
        P: np.ndarray,
        q: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        key: object = None,
        feasible_start: bool = False,
        hot_start: bool = True,
    ) -> np.ndarray:
        r"""Solve the QP with two-sided rows :math:`l \le C x \le u`.

        Args:
            P: Hessian, shape (n, n), symmetric positive definite.
            q: Linear term, shape (n,).
            C: Rows, shape (m, n).
            lower: Lower bounds, shape (m,); ``-inf`` for none.
            upper: Upper bounds, shape (m,); ``inf`` for none.
            key: Names the problem for warm and hot starts.
            feasible_start: x = 0 satisfies every row (a lower level of a
                hierarchy): if every solver fails, the primal active-set method
                solves from there (every iterate feasible).
            hot_start: Try the last active set first (False when the caller
                has just tried it with :meth:`hot_start`).

        Raises:
            QPBackendError: if the solver finds no (finite, feasible) solution.
        """
        z = self.hot_start(P, q, C, lower, upper, key) if hot_start else None
        if z is not None:
            return z
        duals = None
        if self.solver == "proxqp":
            solved = self._solve_proxqp_bounds(P, q, C, lower, upper, key)
            if solved is not None:
                z, duals = solved
                self.calls += 1
        if z is None:  # the one-sided path: polish, retries, fallback solvers
            up, low = np.isfinite(upper), np.isfinite(lower)
            G = np.concatenate([C[up], -C[low]])
            h = np.concatenate([upper[up], -lower[low]])
            try:
                z = self.solve(P, q, G, h, key=key)
            except QPBackendError:
                if not feasible_start:
                    raise
                from wbc.controllers.least_squares import primal_active_set

                z = primal_active_set(P, q, G, h, np.zeros(q.shape[0]))
        self._warm[key] = z
        self._refine(P, q, C, lower, upper, key, z, duals)
        return z

    def _refine(
        self,
        P: np.ndarray,
        q: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        key: object,
        z: np.ndarray,
        duals: np.ndarray | None = None,
    ) -> None:
        """Replace z by the exact KKT point of its active set, kept for next time.

        The active set is read off the solver's multipliers when given (rows
        with a nonzero one), else (or if that fails) off the rows within 1e-7
        of a bound. At a degenerate vertex these rows are dependent (e.g. a
        velocity and an acceleration bound of the same motor, both reached;
        proxqp splits the multiplier between them) and their KKT matrix is
        singular: the guess is then cut to a maximal independent subset
        (:func:`independent_rows`, strongest multiplier first), which has
        the same KKT point. If no guess gives a KKT point, the dual
        active-set solver daqp solves the QP from scratch, and only if that
        fails too, :func:`polish` refines z.

        The result then depends on the problem only, not on the rounding of
        the iterative solver (proxqp's varies with the heap layout, so a run
        would not repeat bit for bit in another process).
        """
        n = q.shape[0]
        guesses = []
        order: np.ndarray | None = None
        if duals is not None and duals.shape == upper.shape:
            strong = np.abs(duals) > 1e-8 * (1.0 + np.abs(duals).max(initial=0.0))
            guesses.append((strong & (duals > 0.0), strong & (duals < 0.0)))
            order = np.argsort(-np.abs(duals), kind="stable")
        value = C.dot(z)
        with np.errstate(invalid="ignore"):  # inf - inf: never at that bound
            at_upper = value >= upper - 1e-7 * (1.0 + np.abs(upper))
            at_lower = value <= lower + 1e-7 * (1.0 + np.abs(lower))
        guesses.append((at_upper, at_lower & ~at_upper))
        tried: list[np.ndarray] = []
        norms: np.ndarray | None = None
        for at_upper, at_lower in guesses:
            active = np.flatnonzero(at_upper | at_lower)
            candidates = [active]
            if active.shape[0] > 1:
                if norms is None:
                    norms = np.sqrt(np.einsum("ij,ij->i", C, C))
                    norms[norms <= 1e-12] = 1.0
                ranked = active if order is None else order[np.isin(order, active)]
                candidates.append(independent_rows(C[ranked] / norms[ranked, None]))
                candidates[-1] = np.sort(ranked[candidates[-1]])
            for rows in candidates:
                if rows.shape[0] > n or any(
                    np.array_equal(rows, other) for other in tried
                ):
                    continue
                tried.append(rows)
                guess = (rows, at_upper[rows])
                exact = kkt_point(P, q, C, lower, upper, *guess)
                if exact is not None:
                    self._active_sets[(key, n, C.shape[0])] = guess
                    z[:] = exact
                    self._warm[key] = z
                    return
        self._active_sets.pop((key, n, C.shape[0]), None)
        if not C.shape[0]:
            return
        up, low = np.flatnonzero(np.isfinite(upper)), np.flatnonzero(np.isfinite(lower))
        G = np.concatenate([C[up], -C[low]])
        h = np.concatenate([upper[up], -lower[low]])
        row_norms = np.sqrt(np.einsum("ij,ij->i", G, G))
        row_norms[row_norms <= 1e-12] = 1.0
        G, h = G / row_norms[:, None], h / row_norms
        solved = self._exact_solution(P, q, G, h)
        if solved is not None and _within(
            C.dot(solved[0]), lower, upper, KKT_TOLERANCE
        ):
            x, mu = solved
            z[:] = x
            # its active set (rows with a positive multiplier) for the hot start
            rows = np.concatenate([up, low])
            side = np.concatenate(
                [np.ones(up.shape[0], bool), np.zeros(low.shape[0], bool)]
            )
            strong = mu > 1e-9 * (1.0 + np.abs(mu).max(initial=0.0))
            active, upper_side = rows[strong], side[strong]
            order = np.argsort(active, kind="stable")
            guess = (active[order], upper_side[order])
            if np.unique(guess[0]).shape[0] == guess[0].shape[0]:
                exact = kkt_point(P, q, C, lower, upper, *guess)
                if exact is not None:
                    self._active_sets[(key, n, C.shape[0])] = guess
                    z[:] = exact
        else:  # degenerate: a few active-set steps (lstsq) instead
            z[:] = polish(P, q, G, h, z)
        self._warm[key] = z

    def _exact_solution(
        self, P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The QP (unit rows G x <= h) by daqp: (x, multipliers), or None."""
        if "daqp" not in qpsolvers.available_solvers:
            return None
        problem = qpsolvers.Problem(P, q, G, h)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                solution = qpsolvers.solve_problem(
                    problem, solver="daqp", **EXACT_OPTIONS
                )
        except Exception:  # a solver crash: polish instead
            return None
        if not solution.found or solution.x is None or solution.z is None:
            return None
        x = np.asarray(solution.x, dtype=float)
        mu = np.asarray(solution.z, dtype=float)
        if x.shape != q.shape or mu.shape != h.shape or not np.isfinite(x).all():
            return None
        return x, mu

    def _solve_proxqp_bounds(
        self,
        P: np.ndarray,
        q: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        key: object,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """proxqp on the two-sided rows: (x, multipliers); None unless SOLVED.

        Rows are scaled to unit norm (proxqp's tolerances then measure
        distances); the preconditioner is kept between ticks unless the
        previous solve needed many iterations.
        """
        import proxsuite

        n, m = q.shape[0], C.shape[0]
        cache_key = ("bounds", key, n, m)
        qp = self._proxqp.get(cache_key)
        if m:
            norms = np.sqrt(np.einsum("ij,ij->i", C, C))
            norms[norms <= 1e-12] = 1.0
            C_in = C / norms[:, None]
            lo = np.maximum(lower / norms, -_INFINITY)
            hi = np.minimum(upper / norms, _INFINITY)
            rows: tuple[np.ndarray | None, ...] = (C_in, lo, hi)
        else:
            rows = (None, None, None)
        try:
            if qp is None:
                qp = proxsuite.proxqp.dense.QP(n, 0, m)
                for name, value in self._options("proxqp").items():
                    setattr(qp.settings, name, value)
                qp.init(P, q, None, None, *rows)
                qp.solve()
                qp.settings.initial_guess = (
                    proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                )
                self._proxqp[cache_key] = qp
            else:
                hard = qp.results.info.iter > PRECONDITIONER_ITERATIONS
                qp.update(P, q, None, None, *rows, update_preconditioner=hard)
                qp.solve()
        except Exception:  # a solver crash: the robust path takes over
            self._proxqp.pop(cache_key, None)
            return None
        results = qp.results
        if results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            del self._proxqp[cache_key]  # never warm-start from a failed result
            return None
        x = np.array(results.x)
        if x.shape != (n,) or not np.isfinite(x).all():
            return None
        if not m:
            return x, np.zeros(0)
        if not _within(C.dot(x), lower, upper, SOLVED_TOLERANCE):
            return None
        return x, np.array(results.z) / norms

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
        self._active_sets.clear()

    def __repr__(self) -> str:
        return f"QPBackend({self.solver!r})"
