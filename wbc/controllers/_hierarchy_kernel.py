r"""Compiled pieces of the hierarchical QP's level solve (numba, optional).

:func:`polish` is
:meth:`~wbc.controllers.hierarchical_qp.HierarchicalQPController._exact_on_active`
in one call: the rows active at s, an orthonormal basis of their kernel
(SVD), the level's exact optimum on them as a ridge regression (SVD of
:math:`AN`), and the checks.

It is some 40 numpy calls in the numpy code (0.5–1 µs each on these small
arrays, ~45 µs on TIAGo) and a few µs here. Loops on small dense arrays; LAPACK
through numba's ``np.linalg``. ``AVAILABLE`` is False without numba: the
numpy code then runs (it is what these are tested against).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

# the tolerances of the hierarchy (hierarchical_qp imports them from here)
RANK_TOLERANCE = 1e-9  # singular values of a level below this leave its null space
ROW_TOLERANCE = 1e-8  # [unit of the row] accepted excess of a level's step ...
ROW_ROUNDING = 1e-15  # ... plus this fraction of |bound| (the final check is absolute)
ACTIVE_SET_TOLERANCE = 1e-11  # [unit-norm row] accepted excess in the active set
MULTIPLIER_TOLERANCE = 1e-12  # accepted negative multiplier at an optimum
BIG = 1e300  # cap of |bound| in tolerances (inf - inf would be NaN)

try:
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - numba is optional
    njit = None  # type: ignore[assignment]
    AVAILABLE = False


def _compiled(function: Callable[..., Any]) -> Callable[..., Any]:
    """njit(cache=True) when numba is there, else the plain function (unused)."""
    return njit(cache=True)(function) if AVAILABLE else function


@_compiled
def polish(
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    A: np.ndarray,
    r: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    w: float,
    hold2: float,
) -> tuple[np.ndarray, bool]:  # pragma: no cover - compiled
    r"""The level's exact optimum on the rows active at s, or (s, False).

    Rows: :math:`l \le Cs \le u` (p, n); the level's cost
    :math:`\|As - r\|^2 + w\|s - c\|^2`; ``hold2`` pulls the part of s that
    the cost does not see to s. As ``_exact_on_active``.
    """
    p, n = C.shape
    m = A.shape[0]
    value = np.zeros(p)
    for i in range(p):
        acc = 0.0
        for j in range(n):
            acc += C[i, j] * s[j]
        value[i] = acc
    rows = np.empty(p, np.int64)
    d = np.empty(p)
    k = 0
    for i in range(p):
        u, low, v = upper[i], lower[i], value[i]
        if v >= u - 10.0 * (ROW_TOLERANCE + ROW_ROUNDING * min(abs(u), BIG)):
            rows[k] = i
            d[k] = u
            k += 1
        elif v <= low + 10.0 * (ROW_TOLERANCE + ROW_ROUNDING * min(abs(low), BIG)):
            rows[k] = i
            d[k] = low
            k += 1
    if k == 0:
        return s, False
    C_w = np.empty((k, n))
    for a in range(k):
        for j in range(n):
            C_w[a, j] = C[rows[a], j]
    U, sigma, Vt = np.linalg.svd(C_w, full_matrices=True)
    threshold = RANK_TOLERANCE * max(1.0, sigma[0])
    rank = 0
    for a in range(sigma.shape[0]):
        if sigma[a] > threshold:
            rank += 1
    if rank == n:
        return s, False
    # s_p = V_r diag(1/sigma) U_r^T d_w: the least-norm point of the active rows
    coef = np.zeros(rank)
    for a in range(rank):
        acc = 0.0
        for b in range(k):
            acc += U[b, a] * d[b]
        coef[a] = acc / sigma[a]
    s_p = np.zeros(n)
    for j in range(n):
        acc = 0.0
        for a in range(rank):
            acc += Vt[a, j] * coef[a]
        s_p[j] = acc
    n_t = n - rank
    N = np.empty((n, n_t))  # orthonormal basis of ker C_w
    for j in range(n):
        for a in range(n_t):
            N[j, a] = Vt[rank + a, j]
    mu = w + hold2
    g = np.empty(n)
    for j in range(n):
        g[j] = (w / mu) * (c[j] - s_p[j]) + (hold2 / mu) * (s[j] - s_p[j])
    t0 = np.zeros(n_t)
    for a in range(n_t):
        acc = 0.0
        for j in range(n):
            acc += N[j, a] * g[j]
        t0[a] = acc
    x0 = s_p.copy()
    for j in range(n):
        acc = 0.0
        for a in range(n_t):
            acc += N[j, a] * t0[a]
        x0[j] += acc
    B = np.zeros((m, n_t))
    for i in range(m):
        for a in range(n_t):
            acc = 0.0
            for j in range(n):
                acc += A[i, j] * N[j, a]
            B[i, a] = acc
    e = np.empty(m)
    for i in range(m):
        acc = r[i]
        for j in range(n):
            acc -= A[i, j] * x0[j]
        e[i] = acc
    delta = np.zeros(n_t)
    if m > 0 and n_t > 0:
        Ub, sb, Vbt = np.linalg.svd(B, full_matrices=False)
        for a in range(sb.shape[0]):
            acc = 0.0
            for i in range(m):
                acc += Ub[i, a] * e[i]
            factor = sb[a] / (sb[a] * sb[a] + mu) * acc
            for b in range(n_t):
                delta[b] += Vbt[a, b] * factor
    s_exact = x0.copy()
    for j in range(n):
        acc = 0.0
        for a in range(n_t):
            acc += N[j, a] * delta[a]
        s_exact[j] += acc
    for i in range(p):  # every row held to ROW_TOLERANCE + ROW_ROUNDING |bound|
        acc = 0.0
        for j in range(n):
            acc += C[i, j] * s_exact[j]
        u, low = upper[i], lower[i]
        if not acc <= u + (ROW_TOLERANCE + ROW_ROUNDING * abs(u)):
            return s, False
        if not acc >= low - (ROW_TOLERANCE + ROW_ROUNDING * abs(low)):
            return s, False
    before = 0.0
    after = 0.0
    for i in range(m):
        e_s = -r[i]
        e_x = -r[i]
        for j in range(n):
            e_s += A[i, j] * s[j]
            e_x += A[i, j] * s_exact[j]
        before += e_s * e_s
        after += e_x * e_x
    d_s = 0.0
    d_x = 0.0
    for j in range(n):
        d_s += (s[j] - c[j]) * (s[j] - c[j])
        d_x += (s_exact[j] - c[j]) * (s_exact[j] - c[j])
    before += w * d_s
    after += w * d_x
    if after <= before + 1e-12 * (1.0 + before):
        return s_exact, True
    return s, False
