"""Small dense linear algebra for the compiled ticks (numba), shared by the kernels.

Loops on arrays of n ~ 10–30, where a numpy or LAPACK call costs more than
the arithmetic. Only the lower triangle of a factor is read or written.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from wbc.controllers.least_squares import FEASIBILITY_TOLERANCE


@njit(cache=True)
def cholesky(a: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Lower Cholesky factor of a (n, n) in place (lower triangle); False if not PD."""
    n = a.shape[0]
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        a[j, j] = d
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= a[i, k] * a[j, k]
            a[i, j] = t / d
    return True


@njit(cache=True)
def forward(L: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """out = L^-1 b (out may be b)."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]


@njit(cache=True)
def backward(L: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """out = L^-T b (out may be b)."""
    n = L.shape[0]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@njit(cache=True)
def lowest_eigenvalue(
    gram: np.ndarray, factor: np.ndarray, x: np.ndarray, y: np.ndarray
) -> float:  # pragma: no cover - compiled
    r"""The smallest eigenvalue of a symmetric matrix ``gram`` (m, m).

    For a positive definite one, inverse iteration with its Cholesky factor
    (in ``factor``; ``x``, ``y``: work arrays of m) and the Rayleigh quotient
    :math:`x^TGx` until it moves by less than 1e-14 of itself, certified as
    the smallest by a Cholesky factorisation of :math:`G - (1 - 10^{-6})\lambda
    I` (a larger eigenvalue leaves it indefinite). About 1 µs at m = 10,
    where LAPACK's ``eigvalsh`` takes 4–5 µs; it agrees with it to rounding
    (~1e-13 relative). When the smallest eigenvalues are clustered (closer
    than ~1e-6 relative) the iteration settles slowly: the value then lies
    within the cluster, at most its width above the smallest. A matrix that
    is not positive definite, an iteration that does not settle in 60 steps
    or a failed certificate take
    ``np.linalg.eigvalsh``. An empty matrix gives inf.
    """
    m = gram.shape[0]
    if m == 0:
        return np.inf  # (no eigenvalue: nothing to damp)
    for i in range(m):
        for j in range(i + 1):
            factor[i, j] = gram[i, j]
    if not cholesky(factor):
        return np.linalg.eigvalsh(gram)[0]
    for i in range(m):  # a start with a part along every axis
        x[i] = 1.0 + i / (m + 1.0)
    previous = np.inf
    for _ in range(60):
        forward(factor, x, y)
        backward(factor, y, y)  # y = G^-1 x
        norm = 0.0
        for i in range(m):
            norm += y[i] * y[i]
        norm = math.sqrt(norm)
        if not norm > 0.0 or not math.isfinite(norm):
            break
        for i in range(m):
            x[i] = y[i] / norm
        rayleigh = 0.0  # x^T G x
        for i in range(m):
            s = 0.0
            for j in range(m):
                s += gram[i, j] * x[j]
            rayleigh += x[i] * s
        if abs(rayleigh - previous) <= 1e-14 * abs(rayleigh):
            shift = (1.0 - 1e-6) * rayleigh
            for i in range(m):
                for j in range(i + 1):
                    factor[i, j] = gram[i, j]
                factor[i, i] -= shift
            if cholesky(factor):  # G - shift I positive definite: none below
                return rayleigh
            break
        previous = rayleigh
    return np.linalg.eigvalsh(gram)[0]


@njit(cache=True)
def adaptive_damping(
    sigma: float, damping: float, threshold: float
) -> float:  # pragma: no cover
    """λ² for the smallest singular value (least_squares.adaptive_damping)."""
    if damping <= 0.0 or threshold <= 0.0 or sigma >= threshold:
        return 0.0
    return damping**2 * (1.0 - (sigma / threshold) ** 2)


@njit(cache=True)
def holds(
    value: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> bool:  # pragma: no cover
    """least_squares.holds on C z already computed: every row within its bounds."""
    m = value.shape[0]
    if m == 0:
        return True
    worst = -np.inf
    for i in range(m):
        e = max(value[i] - upper[i], lower[i] - value[i])
        if not e <= worst:
            worst = e
            if e != e:
                break
    if worst <= 0.0:
        return True
    for i in range(m):
        v = value[i]
        if not v <= upper[i] + FEASIBILITY_TOLERANCE * (1.0 + abs(upper[i])):
            return False
        if not v >= lower[i] - FEASIBILITY_TOLERANCE * (1.0 + abs(lower[i])):
            return False
    return True


@njit(cache=True)
def matvec(C: np.ndarray, z: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """out = C z (row by row, each sum in column order)."""
    m, n = C.shape
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += C[i, j] * z[j]
        out[i] = s


_R1 = types.Array(types.float64, 1, "C", readonly=True)  # writeable ones convert
_R2 = types.Array(types.float64, 2, "C", readonly=True)


@njit(types.float64(_R2, _R1, _R1, _R1), cache=True)
def fraction_within(
    C: np.ndarray, lower: np.ndarray, upper: np.ndarray, end: np.ndarray
) -> float:  # pragma: no cover - compiled
    r""":func:`~wbc.controllers.least_squares.largest_fraction_within`, compiled.

    The largest :math:`\alpha \in [0, 1]` with :math:`l \le \alpha Ce \le u`
    (0 if 0 itself is outside by more than 1e-9), the rows' products summed
    in column order (numpy's BLAS may add in another: last bits). -1.0 if a
    bound, a row or ``end`` holds a NaN (the numpy function then says).
    """
    m, n = C.shape
    if m == 0:
        return 1.0
    up_min, lo_max = np.inf, -np.inf
    for r in range(m):
        lo, up = lower[r], upper[r]
        if lo != lo or up != up:
            return -1.0
        up_min = min(up_min, up)
        lo_max = max(lo_max, lo)
    for c in range(n):
        if end[c] != end[c]:
            return -1.0
    if up_min < -1e-9 or lo_max > 1e-9:
        return 0.0
    limit = np.inf
    for r in range(m):
        s = 0.0
        for c in range(n):
            s += C[r, c] * end[c]
        if s != s:
            return -1.0
        if s > 1e-15:
            limit = min(limit, upper[r] / s)
        elif s < -1e-15:
            limit = min(limit, lower[r] / s)
    return min(max(limit, 0.0), 1.0)
