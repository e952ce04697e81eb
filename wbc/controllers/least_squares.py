r"""Least-squares problems with hard inequalities, solved exactly when possible.

Each controller level is

.. math::

    \min_z \|A z - r\|^2 + \lambda^2\|z\|^2 \quad \text{s.t.}\quad G z \le h .

The unconstrained minimiser (an SVD) is tried first: if it satisfies the
inequalities it is the answer, exact to rounding (this is what makes the QP
controllers equal to the closed form when no limit is active). Otherwise the
QP goes to the backend; if the backend fails on a level whose current point
is feasible (always so below the first level of a hierarchy),
:func:`primal_active_set` solves it from that point. The damping
:math:`\lambda` grows near singularities only (Nakamura–Chiaverini):
:math:`\lambda^2 = \lambda_{max}^2(1 - (\sigma_{min}/\sigma_0)^2)` when
:math:`\sigma_{min} < \sigma_0`, else 0.

When the hard inequalities have no common point, :func:`relax_constraints`
softens the lowest-priority relaxable constraint by the least amount
(:math:`\min\|s\|^2` with :math:`G z - s \le h`), then the next one, until the
rest is feasible; a relaxed block's bounds are raised by its slack plus a
margin of :data:`RELAXATION_MARGIN` times its largest slack, so the relaxed
rows keep a common point of some width (the QPs that follow solve them to a
tolerance on unit rows).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import lapack

from wbc.constraints.constraint import Constraint
from wbc.controllers.qp_backend import QPBackend
from wbc.exceptions import QPBackendError

logger = logging.getLogger(__name__)

FEASIBILITY_TOLERANCE = 1e-10  # [unit of h] accepted excess of G z over h
QP_REGULARIZATION = 1e-12  # added to the Hessian diagonal of every QP
RELAXATION_TOLERANCE = 1e-8  # slack below this is not reported as a relaxation
RELAXATION_MARGIN = 1e-7  # [relative to a block's largest slack] added to its bounds


def adaptive_damping(sigma_min: float, damping: float, threshold: float) -> float:
    r""":math:`\lambda^2` for the smallest singular value ``sigma_min``."""
    if damping <= 0.0 or threshold <= 0.0 or sigma_min >= threshold:
        return 0.0
    return damping**2 * (1.0 - (sigma_min / threshold) ** 2)


def damped_solve(A: np.ndarray, r: np.ndarray, damping2: float) -> np.ndarray:
    r"""Minimum-norm :math:`\arg\min\|Az - r\|^2 + \lambda^2\|z\|^2` by SVD."""
    n = A.shape[1]
    if A.shape[0] == 0:
        return np.zeros(n)
    U, sigma, Vt = np.linalg.svd(A, full_matrices=False)
    tol = max(A.shape) * np.finfo(float).eps * (sigma[0] if len(sigma) else 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(sigma > tol, sigma / (sigma**2 + damping2), 0.0)
    return Vt.T @ (inv * (U.T @ r))


@dataclass
class SolveResult:
    """A level's solution and whether the QP backend was needed."""

    z: np.ndarray
    used_qp: bool


def solve_constrained(
    backend: QPBackend,
    A: np.ndarray,
    r: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    damping2: float,
    key: object = None,
    center: np.ndarray | None = None,
) -> SolveResult:
    r"""Solve one level: :math:`\min\|Az - r\|^2 + \lambda^2\|z - z_c\|^2`, Gz <= h.

    ``center`` :math:`z_c` (default 0) is where the damping pulls; the
    hierarchy passes the point that makes the damping act on the absolute
    command, so that a level's result does not depend on which of the
    higher levels' optima was returned.

    Raises:
        QPBackendError: if the QP is needed and fails (e.g. infeasible).
    """
    n = A.shape[1]
    c = np.zeros(n) if center is None else center
    z = c + damped_solve(A, r - A @ c, damping2)
    if G.shape[0] == 0 or np.all(
        G @ z <= h + FEASIBILITY_TOLERANCE * (1.0 + np.abs(h))
    ):
        return SolveResult(z, used_qp=False)
    weight = damping2 + QP_REGULARIZATION
    P = A.T @ A + weight * np.eye(n)
    q = -(A.T @ r) - weight * c
    try:
        return SolveResult(backend.solve(P, q, G, h, key=key), used_qp=True)
    except QPBackendError:
        if np.any(h < -FEASIBILITY_TOLERANCE * (1.0 + np.abs(h))):
            raise  # z = 0 is not feasible either: let the caller relax
        logger.debug("QP backend failed on a feasible level; primal active set")
        return SolveResult(primal_active_set(P, q, G, h, np.zeros(n)), used_qp=True)


def holds(C: np.ndarray, lower: np.ndarray, upper: np.ndarray, z: np.ndarray) -> bool:
    r""":math:`l \le Cz \le u` to :data:`FEASIBILITY_TOLERANCE` (1 + |bound|)."""
    if C.shape[0] == 0:
        return True
    value = C.dot(z)
    if np.maximum(value - upper, lower - value).max() <= 0.0:  # NaN: not held
        return True
    tol_u = FEASIBILITY_TOLERANCE * (1.0 + np.abs(upper))
    tol_l = FEASIBILITY_TOLERANCE * (1.0 + np.abs(lower))
    return bool((value <= upper + tol_u).all() and (value >= lower - tol_l).all())


def cholesky(P: np.ndarray) -> np.ndarray | None:
    """Lower Cholesky factor of a symmetric positive definite P, else None."""
    L, info = lapack.dpotrf(P, lower=1)
    return L if info == 0 else None


def solve_bounded(
    backend: QPBackend,
    P: np.ndarray,
    q: np.ndarray,
    z_free: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    key: object = None,
    factor: np.ndarray | None = None,
) -> SolveResult:
    r"""One level with two-sided rows: :math:`\min \tfrac12 z^TPz + q^Tz`, l <= Cz <= u.

    The last tick's active set (the backend's hot start) is tried first: an
    exact KKT point is the optimum. Otherwise ``z_free`` :math:`= -P^{-1}q`
    (the unconstrained optimum) is the answer if it satisfies the rows, and
    else the backend solves the QP (``factor``, the lower Cholesky factor of
    P, speeds up the hot start, tried once per tick). If the
    backend fails while z = 0 is feasible, :func:`primal_active_set` solves
    the level from there.

    Raises:
        QPBackendError: if the QP is needed and fails with z = 0 infeasible.
    """
    n, m = q.shape[0], C.shape[0]
    z = backend.hot_start(P, q, C, lower, upper, key, factor, z_free)
    if z is not None:  # the last active set still gives the optimum
        return SolveResult(z, used_qp=True)
    if holds(C, lower, upper, z_free):
        backend.forget_active_set(key, n, m)  # none is active: next tick too
        return SolveResult(z_free, used_qp=False)
    try:
        z = backend.solve_bounds(P, q, C, lower, upper, key, hot_start=False)
        return SolveResult(z, used_qp=True)
    except QPBackendError:
        if not holds(C, lower, upper, np.zeros(q.shape[0])):
            raise  # z = 0 is not feasible either: let the caller relax
        logger.debug("QP backend failed on a feasible level; primal active set")
        up, low = np.isfinite(upper), np.isfinite(lower)
        G = np.concatenate([C[up], -C[low]])
        h = np.concatenate([upper[up], -lower[low]])
        zeros = np.zeros(q.shape[0])
        return SolveResult(primal_active_set(P, q, G, h, zeros), used_qp=True)


def primal_active_set(
    P: np.ndarray,
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    x0: np.ndarray,
    max_iterations: int | None = None,
) -> np.ndarray:
    r"""Primal active-set method from a feasible point (Nocedal–Wright, alg. 16.3).

    :math:`\min \tfrac12 x^TPx + q^Tx` s.t. :math:`Gx \le h`. Every iterate
    stays feasible, so stopping early (at ``max_iterations``, default 4n + 40)
    still returns a feasible point no worse than ``x0``; Bland's rule after
    degenerate steps prevents cycling. Used when the QP backend fails on a
    level whose current point is feasible.
    """
    n, m = q.shape[0], G.shape[0]
    norms = np.linalg.norm(G, axis=1)
    keep = norms > 1e-12
    G, h = G[keep] / norms[keep, None], h[keep] / norms[keep]
    m = G.shape[0]
    x = np.array(x0, dtype=float)
    working = [int(i) for i in np.flatnonzero(G @ x >= h - 1e-12)]
    # keep a linearly independent working set
    independent: list[int] = []
    for i in working:
        rows = G[independent + [i]]
        if np.linalg.matrix_rank(rows, tol=1e-10) == len(independent) + 1:
            independent.append(i)
    working = independent
    limit = max_iterations or 4 * n + 40
    degenerate = False  # last step was of length 0: use Bland's rule (no cycling)
    for _ in range(limit):
        G_w = G[working]
        k = len(working)
        K = np.block([[P, G_w.T], [G_w, np.zeros((k, k))]])
        rhs = np.concatenate([-(P @ x + q), np.zeros(k)])
        solution = np.linalg.lstsq(K, rhs, rcond=None)[0]
        p, mu = solution[:n], solution[n:]
        gradient = P @ x + q
        decrease = -(gradient @ p + 0.5 * p @ P @ p)  # of the cost along p
        cost = 0.5 * x @ P @ x + q @ x
        if decrease <= 1e-13 * (1.0 + abs(cost)):  # stationary on the working set
            tolerance = -1e-10 * (1.0 + np.max(np.abs(mu), initial=0.0))
            if k == 0 or np.min(mu) >= tolerance:
                return x
            negative = np.flatnonzero(mu < tolerance)
            if degenerate:  # smallest row index among the negative multipliers
                working.pop(int(negative[np.argmin(np.array(working)[negative])]))
            else:
                working.pop(int(np.argmin(mu)))
            continue
        rate = G @ p
        slack = h - G @ x
        alpha, blocking = 1.0, -1
        threshold = 1e-12 * np.linalg.norm(p)
        candidates = [i for i in range(m) if i not in working and rate[i] > threshold]
        for i in candidates:
            step = max(slack[i], 0.0) / rate[i]
            if step < alpha:
                alpha, blocking = step, i
        x = x + alpha * p
        degenerate = alpha <= 0.0
        if blocking >= 0:
            working.append(blocking)
    return x


@dataclass
class Relaxation:
    """Bounds after relaxing, and which constraints moved (by how much)."""

    h: list[np.ndarray]
    relaxed: dict[str, float]


def relax_constraints(
    backend: QPBackend,
    constraints: Sequence[Constraint],
    G: Sequence[np.ndarray],
    h: Sequence[np.ndarray],
    n: int,
) -> Relaxation:
    """Soften constraints, lowest priority first, until the rest is feasible.

    Args:
        backend: QP solver.
        constraints: One per block of rows.
        G: Rows on z per block.
        h: Bounds per block.
        n: Size of z.

    Returns:
        New bounds (each relaxed block's h raised by its least slack) and the
        relaxed names with their largest slack.

    Raises:
        QPBackendError: if no relaxation of the relaxable constraints helps.
    """
    order = sorted(
        (i for i, c in enumerate(constraints) if c.relaxable),
        key=lambda i: (constraints[i].priority, i),
        reverse=True,
    )
    hard_only = [j for j, c in enumerate(constraints) if not c.relaxable]
    if hard_only and order:  # no relaxation helps if these alone cannot hold
        try:
            backend.solve(
                1e-8 * np.eye(n),
                np.zeros(n),
                np.vstack([G[j] for j in hard_only]),
                np.concatenate([h[j] for j in hard_only]),
                key=("relax", "fixed"),
            )
        except QPBackendError:
            order = []  # straight to the error below
    soft: list[int] = []
    for i in order:
        soft.append(i)
        hard = [j for j in range(len(constraints)) if j not in soft]
        m_soft = sum(G[j].shape[0] for j in soft)
        G_hard = np.vstack([G[j] for j in hard] + [np.zeros((0, n))])
        G_hard = np.hstack([G_hard, np.zeros((G_hard.shape[0], m_soft))])
        G_soft = np.hstack([np.vstack([G[j] for j in soft]), -np.eye(m_soft)])
        G_all = np.vstack([G_hard, G_soft])
        h_all = np.concatenate([h[j] for j in hard] + [h[j] for j in soft])
        P = np.diag(np.concatenate([np.full(n, 1e-8), np.ones(m_soft)]))
        try:
            x = backend.solve(P, np.zeros(n + m_soft), G_all, h_all, key=("relax", i))
        except QPBackendError:
            continue
        slack = np.maximum(x[n:], 0.0)
        new_h = [np.array(b, dtype=float) for b in h]
        relaxed: dict[str, float] = {}
        start = 0
        for j in soft:
            m = G[j].shape[0]
            s = slack[start : start + m]
            start += m
            largest = float(np.max(s, initial=0.0))
            if largest > RELAXATION_TOLERANCE:
                # a margin beyond the least slack: the relaxed rows then have
                # a common point with room to spare (the least slack alone
                # leaves a set ~1e-10 wide on unit rows, where the level QPs
                # of the hierarchy find no common point to rounding)
                new_h[j] = new_h[j] + s + (1e-9 + RELAXATION_MARGIN * largest)
                name = constraints[j].name
                relaxed[name] = max(relaxed.get(name, 0.0), float(np.max(s)))
        return Relaxation(new_h, relaxed)
    fixed = sorted({c.name for c in constraints if not c.relaxable})
    soft_names = sorted({c.name for c in constraints if c.relaxable})
    raise QPBackendError(
        "no point keeps the constraints that may not be relaxed "
        f"({', '.join(fixed) or 'none'}), even with "
        f"{', '.join(soft_names) or 'nothing'} relaxed"
    )


_fraction_within: Any = None  # the compiled one (False: numba missing)


def largest_fraction_within(
    C: np.ndarray, lower: np.ndarray, upper: np.ndarray, end: np.ndarray
) -> float:
    r"""Largest :math:`\alpha\in[0,1]` with :math:`l \le \alpha C e \le u`.

    :func:`largest_feasible_fraction` from 0 on two-sided rows. Compiled
    (:func:`wbc.controllers._kernel_linalg.fraction_within`: about 1 µs
    instead of 10–13 with numpy's calls; the rows' products summed in
    column order) for float64 C arrays without NaN; numpy for the others.
    """
    global _fraction_within
    compiled = _fraction_within
    if compiled is None:
        try:
            from wbc.controllers import _kernel_linalg

            compiled = _kernel_linalg.fraction_within
        except ImportError:  # pragma: no cover - numba is a dependency
            compiled = False
        _fraction_within = compiled
    if compiled:
        try:
            value = compiled(C, lower, upper, end)
        except TypeError:  # not float64 C arrays: numpy's
            value = -1.0
        if value >= 0.0:
            return float(value)
    return _largest_fraction_within(C, lower, upper, end)


def _largest_fraction_within(
    C: np.ndarray, lower: np.ndarray, upper: np.ndarray, end: np.ndarray
) -> float:
    """:func:`largest_fraction_within` with numpy (the reference)."""
    if C.shape[0] == 0:
        return 1.0
    if upper.min() < -1e-9 or lower.max() > 1e-9:
        return 0.0
    rate = C @ end
    limits = np.full(rate.shape, np.inf)  # rows z does not move never limit
    np.divide(upper, rate, out=limits, where=rate > 1e-15)
    np.divide(lower, rate, out=limits, where=rate < -1e-15)
    return min(max(float(limits.min()), 0.0), 1.0)


def largest_feasible_fraction(
    G: np.ndarray, h: np.ndarray, start: np.ndarray, end: np.ndarray
) -> float:
    r"""Largest :math:`\alpha\in[0,1]` with :math:`G(s + \alpha(e - s)) \le h`."""
    if G.shape[0] == 0:
        return 1.0
    base = G @ start - h
    if np.any(base > 1e-9):
        return 0.0
    rate = G @ (end - start)
    with np.errstate(divide="ignore", invalid="ignore"):
        limits = np.where(rate > 1e-15, -base / rate, np.inf)
    return float(np.clip(np.min(limits), 0.0, 1.0))
