r"""Compiled pieces of the hierarchical QP's level solve (numba).

:func:`polish` is
:meth:`~wbc.controllers.hierarchical_qp.HierarchicalQPController._exact_on_active`
in one call: the rows active at s, an orthonormal basis of their kernel
(SVD), the level's exact optimum on them as a ridge regression (SVD of
:math:`AN`), and the checks. :func:`level_step` is a whole level below the first
(``_solve_z`` with ``_level_qp``'s primal path) when its free step holds or
the last working set still gives the optimum (the KKT conditions); it says
so by its code, else the numpy code solves the level. :func:`first_level_step`
is the first level on the rows active at the last tick's optimum (their KKT
point, checked). :func:`level_factors` is a level's part of ``_prepare``
(its SVD, damping, damped inverse and null space).

The polish is some 40 numpy calls in the numpy code (0.5–1 µs each on these small
arrays, ~45 µs on TIAGo) and a few µs here. Loops on small dense arrays; LAPACK
through numba's ``np.linalg``.

Every function has a fixed signature (C-contiguous float64, int64 and bool
arrays; the inputs read-only, which writeable arrays convert to), so it is
compiled, or loaded from numba's cache, on import and no tick compiles. The
entry points write their arrays into the caller's (preallocated) arrays and
return scalars: numba boxes every array it returns, ~0.5 µs each.
``ENABLED`` False makes the controller run the numpy code these stand for
(the tests compare the two).
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

from wbc.controllers import _kernel_linalg as kernel_linalg
from wbc.controllers.least_squares import QP_REGULARIZATION

# the tolerances of the hierarchy (hierarchical_qp imports them from here)
RANK_TOLERANCE = 1e-9  # singular values of a level below this leave its null space
ROW_TOLERANCE = 1e-8  # [unit of the row] accepted excess of a level's step ...
ROW_ROUNDING = 1e-15  # ... plus this fraction of |bound| (the final check is absolute)
ACTIVE_SET_TOLERANCE = 1e-11  # [unit-norm row] accepted excess in the active set
MULTIPLIER_TOLERANCE = 1e-12  # accepted negative multiplier at an optimum
BIG = 1e300  # cap of |bound| in tolerances (inf - inf would be NaN)
LEVEL_REGULARIZATION = 0.0  # [relative to sigma_max^2] pull of a level's QP to c
NULL_REGULARIZATION = 1e-7  # [relative to sigma_max^2] pull to c in ker A of a level
FIXED_ROW_TOLERANCE = 1e-9  # a row this small relative to its norm is fixed above
# a compiled first level's KKT point may exceed a row by this fraction of
# (1 + |bound| + sum_j |C_ij s_j|): rounding only
STRICT_TOLERANCE = 1e-12

ENABLED = True  # False: the controller runs the numpy code (tests)

# argument types: read-only inputs (writeable arrays convert), writeable outputs
_R1 = types.Array(types.float64, 1, "C", readonly=True)
_R2 = types.Array(types.float64, 2, "C", readonly=True)
_W1 = types.Array(types.float64, 1, "C")
_W2 = types.Array(types.float64, 2, "C")
_I1 = types.Array(types.int64, 1, "C", readonly=True)
_B1 = types.Array(types.bool_, 1, "C", readonly=True)
_F = types.float64
_N = types.int64
_BOOL = types.boolean

POLISH_SIGNATURE = _BOOL(_R2, _R1, _R1, _R2, _R1, _R1, _R1, _F, _F, _W1)
ROWS_QR_SIGNATURE = _BOOL(_R2, _R1, _W1, _W2)
RIDGE_SIGNATURE = _BOOL(_R2, _R1, _F, _W1)
EIGH_SIGNATURE = _BOOL(_W2, _W2, _W1)
GRAM_SVD_SIGNATURE = _BOOL(_R2, _W2, _W1, _W2)
ADVANCE_SIGNATURE = types.void(_W1, _R2, _R1)
KKT_SIGNATURE = _BOOL(_R2, _R1, _R1, _BOOL, _W1)
LEVEL_STEP_SIGNATURE = _N(
    _W1, _R2, _R2, _R1, _R2, _R2, _R2, _R1, _N, _F, _R2, _R1, _R1, _I1, _N
)
FIRST_LEVEL_STEP_SIGNATURE = _N(
    _R1, _R2, _R2, _R2, _R1, _N, _F, _R2, _R1, _R1, _I1, _B1, _W1
)
LEVEL_FACTORS_SIGNATURE = types.Tuple((_F, _N))(
    _R2, _R1, _R1, _R2, _BOOL, _F, _F, _F, _W2, _W1, _W2, _W2, _W2, _W1, _W1, _W1, _W1
)


# a factorisation is used only when its rank (or conditioning) is beyond doubt:
# the smallest singular value of the active rows at least this fraction of
# max(1, |C_w|_F) (the SVD's rank threshold is RANK_TOLERANCE), and the ridge
# regression's Gram matrix at most this condition number (so its solve
# agrees with the SVD's formula to ~1e-12)
CLEAR_RANK = 1e-6
CLEAR_CONDITION = 1e4


@njit(ROWS_QR_SIGNATURE, cache=True)
def _rows_qr(
    C_w: np.ndarray, d: np.ndarray, s_p: np.ndarray, Q: np.ndarray
) -> bool:  # pragma: no cover - compiled
    r"""Least-norm point and kernel of :math:`C_w s = d` by Householder QR, or False.

    :math:`C_w^T = QR` (Q (n, n) orthogonal, R (k, k) upper triangular):
    :math:`s_p = Q_1 R^{-T} d` (the least-norm point, into ``s_p``) and the
    last n - k columns of Q (into ``Q``) an orthonormal basis of
    :math:`\ker C_w`. True only when C_w (k, n), k < n, has full row rank
    beyond doubt: :math:`\sigma_{min} \ge 1/\|R^{-1}\|_F` above
    :data:`CLEAR_RANK` :math:`\max(1, \|C_w\|_F)` (then the SVD's rank is
    k too); else False (the caller takes the SVD).
    """
    k, n = C_w.shape
    if k == 0 or k >= n:
        return False
    M = np.empty((n, k))
    total = 0.0
    for a in range(k):
        for j in range(n):
            value = C_w[a, j]
            M[j, a] = value
            total += value * value
    if not np.isfinite(total):
        return False
    for i in range(n):
        for j in range(n):
            Q[i, j] = 0.0
        Q[i, i] = 1.0
    v = np.empty(n)
    for c in range(k):
        sq = 0.0
        for i in range(c, n):
            sq += M[i, c] * M[i, c]
        norm = np.sqrt(sq)
        if norm == 0.0:
            return False
        alpha = -norm if M[c, c] >= 0.0 else norm
        vv = 0.0
        for i in range(c, n):
            v[i] = M[i, c]
        v[c] -= alpha
        for i in range(c, n):
            vv += v[i] * v[i]
        if vv == 0.0:
            return False
        for col in range(c, k):  # M <- H M
            t = 0.0
            for i in range(c, n):
                t += v[i] * M[i, col]
            f = 2.0 * t / vv
            for i in range(c, n):
                M[i, col] -= f * v[i]
        for row in range(n):  # Q <- Q H
            t = 0.0
            for i in range(c, n):
                t += Q[row, i] * v[i]
            f = 2.0 * t / vv
            for i in range(c, n):
                Q[row, i] -= f * v[i]
    # R = M[:k, :k]; its inverse (upper triangular) for sigma_min >= 1/|R^-1|_F
    inv_sq = 0.0
    x = np.empty(k)
    for col in range(k):
        for a in range(k - 1, -1, -1):
            acc = 1.0 if a == col else 0.0
            for b in range(a + 1, k):
                acc -= M[a, b] * x[b]
            x[a] = acc / M[a, a]
            inv_sq += x[a] * x[a]
    if not 1.0 / np.sqrt(inv_sq) > CLEAR_RANK * max(1.0, np.sqrt(total)):
        return False
    # R^T y = d (forward), s_p = Q_1 y
    for a in range(k):
        acc = d[a]
        for b in range(a):
            acc -= M[b, a] * x[b]
        x[a] = acc / M[a, a]
    for j in range(n):
        acc = 0.0
        for a in range(k):
            acc += Q[j, a] * x[a]
        s_p[j] = acc
    return True


@njit(RIDGE_SIGNATURE, cache=True)
def _ridge(
    B: np.ndarray, e: np.ndarray, mu: float, delta: np.ndarray
) -> bool:  # pragma: no cover - compiled
    r"""The ridge regression :math:`\min \|B\delta - e\|^2 + \mu\|\delta\|^2`, or False.

    :math:`\delta = B^T(BB^T + \mu I)^{-1}e` (B (m, t), m <= t) or
    :math:`(B^TB + \mu I)^{-1}B^Te`, the same as the SVD's
    :math:`V\,\mathrm{diag}(\sigma/(\sigma^2 + \mu))U^Te`; into ``delta``
    (t,) when the Gram matrix G's condition bound
    :math:`\mathrm{tr}(G)\|L^{-1}\|_F^2` is below :data:`CLEAR_CONDITION`,
    else False (the caller takes the SVD).
    """
    m, t = B.shape
    small = m <= t
    g = m if small else t
    G = np.empty((g, g))
    rhs = np.empty(g)
    for a in range(g):
        for b in range(a + 1):
            acc = 0.0
            if small:
                for j in range(t):
                    acc += B[a, j] * B[b, j]
            else:
                for i in range(m):
                    acc += B[i, a] * B[i, b]
            G[a, b] = acc
            G[b, a] = acc
        G[a, a] += mu
        if small:
            rhs[a] = e[a]
        else:
            acc = 0.0
            for i in range(m):
                acc += B[i, a] * e[i]
            rhs[a] = acc
    trace = 0.0
    for a in range(g):
        trace += G[a, a]
    if not kernel_linalg.cholesky(G):  # G's lower triangle <- L
        return False
    # |L^-1|_F^2 (L^-1 lower triangular, column by column)
    inv_sq = 0.0
    x = np.empty(g)
    for col in range(g):
        for a in range(g):
            acc = 1.0 if a == col else 0.0
            for b in range(col, a):
                acc -= G[a, b] * x[b]
            x[a] = acc / G[a, a] if a >= col else 0.0
            inv_sq += x[a] * x[a]
    if not trace * inv_sq < CLEAR_CONDITION:
        return False
    w = np.empty(g)
    kernel_linalg.forward(G, rhs, x)
    kernel_linalg.backward(G, x, w)
    if small:
        for j in range(t):
            acc = 0.0
            for a in range(m):
                acc += B[a, j] * w[a]
            delta[j] = acc
    else:
        for j in range(t):
            delta[j] = w[j]
    return True


@njit(EIGH_SIGNATURE, cache=True)
def _jacobi_eigh(
    G: np.ndarray, W: np.ndarray, lam: np.ndarray
) -> bool:  # pragma: no cover - compiled
    r"""Eigenvalues (descending, into ``lam``) and vectors (columns of ``W``) of G.

    Cyclic Jacobi rotations on the symmetric G (g, g) (destroyed) until every
    off-diagonal entry is below 1e-17 of its diagonal's geometric mean
    (Golub and Van Loan, alg. 8.5.3; high relative accuracy). False if 30
    sweeps do not get there (or NaN).
    """
    g = G.shape[0]
    for i in range(g):
        for j in range(g):
            W[i, j] = 0.0
        W[i, i] = 1.0
    done = False
    for _ in range(30):
        rotated = False
        for p in range(g - 1):
            for q in range(p + 1, g):
                apq = G[p, q]
                app, aqq = G[p, p], G[q, q]
                if not abs(apq) > 1e-17 * np.sqrt(abs(app * aqq)):
                    if apq != apq:
                        return False
                    continue
                rotated = True
                theta = (aqq - app) / (2.0 * apq)
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                sn = t * c
                for k in range(g):  # G <- G J
                    gkp, gkq = G[k, p], G[k, q]
                    G[k, p] = c * gkp - sn * gkq
                    G[k, q] = sn * gkp + c * gkq
                for k in range(g):  # G <- J^T G
                    gpk, gqk = G[p, k], G[q, k]
                    G[p, k] = c * gpk - sn * gqk
                    G[q, k] = sn * gpk + c * gqk
                G[p, q] = 0.0
                G[q, p] = 0.0
                for k in range(g):  # W <- W J
                    wkp, wkq = W[k, p], W[k, q]
                    W[k, p] = c * wkp - sn * wkq
                    W[k, q] = sn * wkp + c * wkq
        if not rotated:
            done = True
            break
    if not done:
        return False
    for i in range(g):
        lam[i] = G[i, i]
    for i in range(g):  # selection sort, descending, with the vectors
        best = i
        for j in range(i + 1, g):
            if lam[j] > lam[best]:
                best = j
        if best != i:
            lam[i], lam[best] = lam[best], lam[i]
            for k in range(g):
                W[k, i], W[k, best] = W[k, best], W[k, i]
    return True


@njit(GRAM_SVD_SIGNATURE, cache=True)
def _gram_svd(
    A: np.ndarray, U: np.ndarray, sigma: np.ndarray, Vt: np.ndarray
) -> bool:  # pragma: no cover - compiled
    r"""An SVD :math:`A = U\Sigma V^T` from the eigenvectors of the smaller Gram matrix.

    m <= n: :math:`AA^T = U\Lambda U^T` (rows exactly zero aside:
    singular value 0, a unit vector of U), :math:`V_1 = A^TU\Sigma^{-1}`, the
    rest of V an orthonormal completion (Householder, :func:`_rows_qr`);
    m > n: :math:`A^TA = V\Lambda V^T`, the first n columns of U
    :math:`AV\Sigma^{-1}` (the others zero: ``level_factors`` reads the
    first min(m, n) only). Into U (m, m), sigma (min(m, n),) descending,
    Vt (n, n). Only when the Gram matrix's condition number is below
    :data:`CLEAR_CONDITION` (then its eigenvectors are orthonormal and
    singular to ~1e-12, and every singular value is well above the rank
    threshold); else False (the caller takes LAPACK's SVD).
    """
    m, n = A.shape
    small = m <= n
    if min(m, n) == 0:
        return False
    # m <= n: rows exactly zero (e.g. a planar base's roll and pitch) have
    # singular value 0 and a unit vector of U; the Gram matrix of the others
    rows = np.empty(m, np.int64)
    g = 0
    if small:
        for i in range(m):
            for j in range(n):
                if A[i, j] != 0.0:
                    rows[g] = i
                    g += 1
                    break
        if g == 0:
            return False
    else:
        g = n
    G = np.empty((g, g))
    for a in range(g):
        for b in range(a + 1):
            acc = 0.0
            if small:
                ra, rb = rows[a], rows[b]
                for j in range(n):
                    acc += A[ra, j] * A[rb, j]
            else:
                for i in range(m):
                    acc += A[i, a] * A[i, b]
            G[a, b] = acc
            G[b, a] = acc
    W = np.empty((g, g))
    lam = np.empty(g)
    if not _jacobi_eigh(G, W, lam):
        return False
    if not (lam[g - 1] > 0.0 and lam[0] < CLEAR_CONDITION * lam[g - 1]):
        return False
    for a in range(g):
        sigma[a] = np.sqrt(lam[a])
    if small:
        for i in range(m):
            for a in range(m):
                U[i, a] = 0.0
        for a in range(g):
            for b in range(g):
                U[rows[b], a] = W[b, a]
        zero = g  # the zero rows: sigma 0, last
        for i in range(m):
            found = False
            for b in range(g):
                if rows[b] == i:
                    found = True
                    break
            if not found:
                U[i, zero] = 1.0
                sigma[zero] = 0.0
                zero += 1
        V1 = np.empty((g, n))  # rows: V_1^T
        for a in range(g):
            for j in range(n):
                acc = 0.0
                for b in range(g):
                    acc += A[rows[b], j] * W[b, a]
                V1[a, j] = acc / sigma[a]
        for a in range(g):
            for j in range(n):
                Vt[a, j] = V1[a, j]
        if n > g:
            Q = np.empty((n, n))
            s_p = np.empty(n)
            if not _rows_qr(V1, np.zeros(g), s_p, Q):
                return False
            for b in range(n - g):
                for j in range(n):
                    Vt[g + b, j] = Q[j, g + b]
    else:
        for a in range(n):
            for j in range(n):
                Vt[a, j] = W[j, a]
        for i in range(m):
            for a in range(n):
                acc = 0.0
                for j in range(n):
                    acc += A[i, j] * W[j, a]
                U[i, a] = acc / sigma[a]
            for a in range(n, m):
                U[i, a] = 0.0
    return True


@njit(POLISH_SIGNATURE, cache=True)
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
    out: np.ndarray,
) -> bool:  # pragma: no cover - compiled
    r"""The level's exact optimum on the rows active at s into ``out``, or False.

    Rows: :math:`l \le Cs \le u` (p, n); the level's cost
    :math:`\|As - r\|^2 + w\|s - c\|^2`; ``hold2`` pulls the part of s that
    the cost does not see to s. As ``_exact_on_active``: True when ``out``
    (shape (n,), not s) holds that optimum, False when s stands.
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
        return False
    C_w = np.empty((k, n))
    for a in range(k):
        for j in range(n):
            C_w[a, j] = C[rows[a], j]
    s_p = np.zeros(n)
    Q = np.empty((n, n))
    if _rows_qr(C_w, d[:k], s_p, Q):  # full row rank beyond doubt: QR
        rank = k
        n_t = n - rank
        N = np.empty((n, n_t))  # orthonormal basis of ker C_w
        for j in range(n):
            for a in range(n_t):
                N[j, a] = Q[j, rank + a]
    else:
        U, sigma, Vt = np.linalg.svd(C_w, full_matrices=True)
        threshold = RANK_TOLERANCE * max(1.0, sigma[0])
        rank = 0
        for a in range(sigma.shape[0]):
            if sigma[a] > threshold:
                rank += 1
        if rank == n:
            return False
        # s_p = V_r diag(1/sigma) U_r^T d_w: the least-norm point of the active rows
        coef = np.zeros(rank)
        for a in range(rank):
            acc = 0.0
            for b in range(k):
                acc += U[b, a] * d[b]
            coef[a] = acc / sigma[a]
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
    if m > 0 and n_t > 0 and not _ridge(B, e, mu, delta):
        # (B nearly rank deficient: its SVD's formula, stable there)
        for a in range(n_t):
            delta[a] = 0.0
        Ub, sb, Vbt = np.linalg.svd(B, full_matrices=False)
        # singular values at rounding level are zero (as the levels' step
        # maps): sigma / (sigma^2 + mu) would scale their noise by 1 / mu
        cut = max(m, n_t) * 2.220446049250313e-16 * sb[0]
        for a in range(sb.shape[0]):
            if not sb[a] > cut:
                continue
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
            return False
        if not acc >= low - (ROW_TOLERANCE + ROW_ROUNDING * abs(low)):
            return False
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
        for j in range(n):
            out[j] = s_exact[j]
        return True
    return False


@njit(ADVANCE_SIGNATURE, cache=True)
def _advance(
    z: np.ndarray, basis: np.ndarray, step: np.ndarray
) -> None:  # pragma: no cover - compiled
    """z += basis step, in place."""
    nz, n = basis.shape
    for j in range(nz):
        acc = 0.0
        for a in range(n):
            acc += basis[j, a] * step[a]
        z[j] += acc


@njit(KKT_SIGNATURE, cache=True)
def _working_set_kkt(
    G_w: np.ndarray, e_w: np.ndarray, q: np.ndarray, conditioned: bool, y: np.ndarray
) -> bool:  # pragma: no cover - compiled
    r"""The KKT point of :math:`\min \tfrac12\|y\|^2 + q^Ty` on the working set, into y.

    Its rows :math:`G_w y = e_w` (unit rows) active: :math:`G_wG_w^T\mu =
    -G_wq - e_w` by LU with partial pivoting (as LAPACK gesv), then
    :math:`y = -q - G_w^T\mu`. False (y unwritten) on an exact zero pivot, a
    negative multiplier, or (``conditioned``) nearly dependent rows.
    """
    n_w, n = G_w.shape
    M = np.empty((n_w, n_w))
    rhs = np.empty(n_w)
    for a in range(n_w):
        acc = 0.0
        for j in range(n):
            acc += G_w[a, j] * q[j]
        rhs[a] = -acc - e_w[a]
        for c in range(n_w):
            acc = 0.0
            for j in range(n):
                acc += G_w[a, j] * G_w[c, j]
            M[a, c] = acc
    largest = 0.0
    smallest = np.inf
    for col in range(n_w):
        pivot = col
        for a in range(col + 1, n_w):
            if abs(M[a, col]) > abs(M[pivot, col]):
                pivot = a
        if pivot != col:
            for c in range(n_w):
                M[col, c], M[pivot, c] = M[pivot, c], M[col, c]
            rhs[col], rhs[pivot] = rhs[pivot], rhs[col]
        value = abs(M[col, col])
        largest = max(largest, value)
        smallest = min(smallest, value)
        if value == 0.0:
            return False
        for a in range(col + 1, n_w):
            factor = M[a, col] / M[col, col]
            for c in range(col, n_w):
                M[a, c] -= factor * M[col, c]
            rhs[a] -= factor * rhs[col]
    if conditioned and smallest < 1e-8 * largest:  # nearly dependent rows
        return False
    mu = np.empty(n_w)
    for a in range(n_w - 1, -1, -1):
        acc = rhs[a]
        for c in range(a + 1, n_w):
            acc -= M[a, c] * mu[c]
        mu[a] = acc / M[a, a]
    mu_min = np.inf
    mu_max = 0.0
    for a in range(n_w):
        mu_min = min(mu_min, mu[a])
        mu_max = max(mu_max, abs(mu[a]))
    if not mu_min >= -MULTIPLIER_TOLERANCE * (1.0 + mu_max):
        return False
    for j in range(n):
        y[j] = -q[j]
    for a in range(n_w):
        for j in range(n):
            y[j] -= G_w[a, j] * mu[a]
    return True


@njit(LEVEL_STEP_SIGNATURE, cache=True)
def level_step(
    z: np.ndarray,
    basis: np.ndarray,
    A_z: np.ndarray,
    b: np.ndarray,
    A: np.ndarray,
    step_map: np.ndarray,
    V: np.ndarray,
    sigma2: np.ndarray,
    n_null: int,
    lam2: float,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    guess: np.ndarray,
    guess_rows: int,
) -> int:  # pragma: no cover - compiled
    r"""A level below the first: z += basis step, in place, and a code.

    As ``_solve_z`` (level index > 0) and ``_level_qp``: the damped free
    step if it holds the rows (code 0); else, on the rows not fixed by the
    higher levels, the whitened QP's optimum on the last working set
    ``guess`` (indices into the one-sided rows, of which there were
    ``guess_rows``) if it satisfies the KKT conditions, polished and kept
    within the rows (code 1). Code -1: neither, z unchanged; the numpy code
    solves the level.
    """
    nz, n = basis.shape
    m = A.shape[0]
    p = C.shape[0]
    # c = -basis^T z, r = b - A_z z, rc = r - A c, free = c + step_map rc
    c = np.zeros(n)
    for a in range(n):
        acc = 0.0
        for j in range(nz):
            acc += basis[j, a] * z[j]
        c[a] = -acc
    r = np.empty(m)
    rc = np.empty(m)
    for i in range(m):
        acc = b[i]
        for j in range(nz):
            acc -= A_z[i, j] * z[j]
        r[i] = acc
        acc2 = acc
        for a in range(n):
            acc2 -= A[i, a] * c[a]
        rc[i] = acc2
    free = c.copy()
    for a in range(n):
        acc = 0.0
        for i in range(m):
            acc += step_map[a, i] * rc[i]
        free[a] += acc
    # the level's rows: C basis, bounds shifted by C z and held at s = 0
    C_level = np.zeros((p, n))
    lower_level = np.empty(p)
    upper_level = np.empty(p)
    row_sq = np.empty(p)  # |C_i|^2
    for i in range(p):
        value = 0.0
        sq = 0.0
        for j in range(nz):
            value += C[i, j] * z[j]
            sq += C[i, j] * C[i, j]
        row_sq[i] = sq
        lower_level[i] = min(lower[i] - value, 0.0)
        upper_level[i] = max(upper[i] - value, 0.0)
        for a in range(n):
            acc = 0.0
            for j in range(nz):
                acc += C[i, j] * basis[j, a]
            C_level[i, a] = acc
    at_free = np.empty(p)  # the rows at the free step
    kernel_linalg.matvec(C_level, free, at_free)
    if kernel_linalg.holds(at_free, lower_level, upper_level):
        _advance(z, basis, free)
        return 0
    if guess.shape[0] == 0 or guess.shape[0] > n:
        return -1
    # rows fixed by the higher levels: zero, unbounded (_free_rows)
    C_qp = C_level.copy()
    lower_qp = lower_level.copy()
    upper_qp = upper_level.copy()
    for i in range(p):
        sq = 0.0
        for a in range(n):
            sq += C_level[i, a] * C_level[i, a]
        if sq <= FIXED_ROW_TOLERANCE * FIXED_ROW_TOLERANCE * row_sq[i]:
            for a in range(n):
                C_qp[i, a] = 0.0
            lower_qp[i] = -np.inf
            upper_qp[i] = np.inf
    # whitening (_level_qp): s = c + T y, T = V / sqrt(d)
    top2 = max(1.0, sigma2[0]) if n else 1.0
    weight = lam2 + max(QP_REGULARIZATION, LEVEL_REGULARIZATION * top2)
    root = np.empty(n)
    for a in range(n):
        d = sigma2[a] + weight
        if a >= n - n_null:
            d += NULL_REGULARIZATION * top2
        root[a] = np.sqrt(d)
    T = np.empty((n, n))
    for j in range(n):
        for a in range(n):
            T[j, a] = V[j, a] / root[a]
    # q = -(T^T (A^T rc))
    Atrc = np.zeros(n)
    for j in range(n):
        acc = 0.0
        for i in range(m):
            acc += A[i, j] * rc[i]
        Atrc[j] = acc
    q = np.empty(n)
    for a in range(n):
        acc = 0.0
        for j in range(n):
            acc += T[j, a] * Atrc[j]
        q[a] = -acc
    # one-sided rows in y: upper rows first, then lower rows (negated)
    C_y = np.zeros((p, n))
    shift = np.zeros(p)
    for i in range(p):
        acc = 0.0
        for j in range(n):
            acc += C_qp[i, j] * c[j]
        shift[i] = acc
        for a in range(n):
            acc = 0.0
            for j in range(n):
                acc += C_qp[i, j] * T[j, a]
            C_y[i, a] = acc
    n_up = 0
    n_low = 0
    for i in range(p):
        if np.isfinite(upper_qp[i] - shift[i]):
            n_up += 1
        if np.isfinite(lower_qp[i] - shift[i]):
            n_low += 1
    rows = n_up + n_low
    if rows != guess_rows:
        return -1
    G = np.empty((rows, n))
    h = np.empty(rows)
    k = 0
    for i in range(p):
        bound = upper_qp[i] - shift[i]
        if np.isfinite(bound):
            G[k] = C_y[i]
            h[k] = bound
            k += 1
    for i in range(p):
        bound = lower_qp[i] - shift[i]
        if np.isfinite(bound):
            G[k] = -C_y[i]
            h[k] = -bound
            k += 1
    # projection_active_set, its first step: unit rows, then the guess
    keep = np.empty(rows, np.bool_)
    for i in range(rows):
        sq = 0.0
        for a in range(n):
            sq += G[i, a] * G[i, a]
        norm = np.sqrt(sq)
        keep[i] = norm > 1e-12
        if keep[i]:
            for a in range(n):
                G[i, a] /= norm
            h[i] /= norm
        else:
            for a in range(n):
                G[i, a] = 0.0
            h[i] = np.inf
    n_w = guess.shape[0]
    for a in range(n_w):
        if guess[a] < 0 or guess[a] >= rows or not keep[guess[a]]:
            return -1
    G_w = np.empty((n_w, n))
    e_w = np.empty(n_w)
    for a in range(n_w):
        ga = guess[a]
        for j in range(n):
            G_w[a, j] = G[ga, j]
        e_w[a] = h[ga]
    y = np.empty(n)
    if not _working_set_kkt(G_w, e_w, q, False, y):
        return -1
    for i in range(rows):
        acc = 0.0
        for j in range(n):
            acc += G[i, j] * y[j]
        if not acc <= h[i] + ACTIVE_SET_TOLERANCE * (1.0 + abs(h[i])):
            return -1
    s = c.copy()
    for j in range(n):
        acc = 0.0
        for a in range(n):
            acc += T[j, a] * y[a]
        s[j] += acc
    if p and n_null:  # _exact_on_active
        top2_level = max(1.0, sigma2[0]) if sigma2.shape[0] else 1.0
        exact = np.empty(n)
        if polish(
            C_qp,
            lower_qp,
            upper_qp,
            A,
            r,
            c,
            s,
            lam2 + QP_REGULARIZATION,
            QP_REGULARIZATION * top2_level,
            exact,
        ):
            s = exact
    # _within_rows: shortened if it overshoots a row of the level
    t = 1.0
    for i in range(p):
        v = 0.0
        for a in range(n):
            v += C_level[i, a] * s[a]
        u, low = upper_level[i], lower_level[i]
        tol_u = ROW_TOLERANCE + ROW_ROUNDING * abs(u)
        tol_l = ROW_TOLERANCE + ROW_ROUNDING * abs(low)
        if v > u + tol_u:
            t = min(t, (u + tol_u) / v)
        elif v < low - tol_l:
            t = min(t, (low - tol_l) / v)
    if t < 1.0:
        t = max(t, 0.0)
        for a in range(n):
            s[a] *= t
    _advance(z, basis, s)
    return 1


@njit(FIRST_LEVEL_STEP_SIGNATURE, cache=True)
def first_level_step(
    b: np.ndarray,
    A: np.ndarray,
    step_map: np.ndarray,
    V: np.ndarray,
    sigma2: np.ndarray,
    n_null: int,
    lam2: float,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    active: np.ndarray,
    at_upper: np.ndarray,
    z: np.ndarray,
) -> int:  # pragma: no cover - compiled
    r"""The first level's step (z from 0) into z, and a code.

    As ``_solve_z`` and ``_level_qp`` at the first level: the damped free
    step if it holds the rows (code 0); else the whitened QP's KKT point on
    the rows ``active`` (at their upper bound where ``at_upper``), if its
    multipliers have their signs and it keeps every row, polished (code 1):
    the QP is strictly convex, so that point is its optimum whoever found
    the rows. Code -1: neither, z unwritten; the numpy code (the backend)
    solves it.
    """
    m, n = A.shape
    p = C.shape[0]
    free = np.zeros(n)
    for a in range(n):
        acc = 0.0
        for i in range(m):
            acc += step_map[a, i] * b[i]
        free[a] = acc
    at_free = np.empty(p)  # the rows at the free step
    kernel_linalg.matvec(C, free, at_free)
    if kernel_linalg.holds(at_free, lower, upper):
        for j in range(n):
            z[j] = free[j]
        return 0
    n_w = active.shape[0]
    if n_w == 0 or n_w > n:
        return -1
    top2 = max(1.0, sigma2[0]) if n else 1.0
    weight = lam2 + max(QP_REGULARIZATION, LEVEL_REGULARIZATION * top2)
    root = np.empty(n)
    for a in range(n):
        d = sigma2[a] + weight
        if a >= n - n_null:
            d += NULL_REGULARIZATION * top2
        root[a] = np.sqrt(d)
    T = np.empty((n, n))
    for j in range(n):
        for a in range(n):
            T[j, a] = V[j, a] / root[a]
    Atb = np.zeros(n)  # c = 0 at the first level: r - A c = b
    for j in range(n):
        acc = 0.0
        for i in range(m):
            acc += A[i, j] * b[i]
        Atb[j] = acc
    q = np.empty(n)
    for a in range(n):
        acc = 0.0
        for j in range(n):
            acc += T[j, a] * Atb[j]
        q[a] = -acc
    C_y = np.empty((p, n))
    for i in range(p):
        for a in range(n):
            acc = 0.0
            for j in range(n):
                acc += C[i, j] * T[j, a]
            C_y[i, a] = acc
    # the active rows as unit rows g^T y <= e (a lower bound negated)
    G_w = np.empty((n_w, n))
    e_w = np.empty(n_w)
    for a in range(n_w):
        i = active[a]
        if i < 0 or i >= p:
            return -1
        sign = 1.0 if at_upper[a] else -1.0
        bound = upper[i] if at_upper[a] else lower[i]
        if not np.isfinite(bound):
            return -1
        sq = 0.0
        for j in range(n):
            sq += C_y[i, j] * C_y[i, j]
        norm = np.sqrt(sq)
        if not norm > 1e-12:
            return -1
        for j in range(n):
            G_w[a, j] = sign * C_y[i, j] / norm
        e_w[a] = sign * bound / norm
    y = np.empty(n)
    if not _working_set_kkt(G_w, e_w, q, True, y):
        return -1
    s = np.zeros(n)
    for j in range(n):
        acc = 0.0
        for a in range(n):
            acc += T[j, a] * y[a]
        s[j] = acc
    # every row held: the rows of the set are at their bounds (to rounding),
    # any other row must hold to rounding too (one that exceeds even slightly
    # is entering the active set: the numpy code then solves the level)
    for i in range(p):
        v = 0.0
        scale = 0.0
        for j in range(n):
            v += C[i, j] * s[j]
            scale += abs(C[i, j] * s[j])
        u, low = upper[i], lower[i]
        if not v <= u + STRICT_TOLERANCE * (1.0 + abs(u) + scale):
            return -1
        if not v >= low - STRICT_TOLERANCE * (1.0 + abs(low) + scale):
            return -1
    if p and n_null:  # _exact_on_active
        exact = np.empty(n)
        if polish(
            C,
            lower,
            upper,
            A,
            b,
            np.zeros(n),
            s,
            lam2 + QP_REGULARIZATION,
            QP_REGULARIZATION * top2,
            exact,
        ):
            s = exact
    for j in range(n):
        z[j] = s[j]
    return 1


@njit(LEVEL_FACTORS_SIGNATURE, cache=True)
def level_factors(
    J: np.ndarray,
    b_raw: np.ndarray,
    weight: np.ndarray,
    basis: np.ndarray,
    has_basis: bool,
    damping: float,
    singular_threshold: float,
    extra_damping: float,
    A_z: np.ndarray,
    b: np.ndarray,
    A: np.ndarray,
    step_map: np.ndarray,
    V: np.ndarray,
    sigma2: np.ndarray,
    null: np.ndarray,
    next_basis: np.ndarray,
    z_free: np.ndarray,
) -> tuple[float, int]:  # pragma: no cover - compiled
    r"""A level of ``_prepare`` into the caller's arrays; returns lambda^2 and the rank.

    The rows on z, :math:`A_z = \mathrm{diag}(s)[J, 0]` (s the square roots
    of ``weight``, zero columns up to nz = A_z's width; shape (m, nz)) and
    :math:`b = s\,b_{raw}` (m,); :math:`A = A_z Z_{k-1}` (``basis``; A_z
    itself without one), shape (m, n_k), its SVD :math:`U\Sigma V^T`, the
    damping :math:`\lambda^2` of its smallest singular value
    (``least_squares.adaptive_damping``) plus ``extra_damping``, the damped
    minimum-norm inverse :math:`V\,\mathrm{diag}(\sigma/(\sigma^2+\lambda^2))
    \,U^T` (``step_map``, (n_k, m); singular values below rounding dropped),
    V (n_k, n_k), :math:`\sigma^2` zero-padded to n_k, the orthonormal basis
    of ker A (singular values below RANK_TOLERANCE sigma_max; ``null``, flat:
    its first n_k (n_k - rank) entries are the (n_k, n_k - rank) array) and
    :math:`Z_k = Z_{k-1}\,\mathrm{null}` (``next_basis``, flat likewise:
    (nz, n_k - rank)). ``z_free`` (nz,), the unconstrained hierarchy's z of
    the levels above, gets this level's damped free step (as ``_free_z``,
    summed in another order: for :math:`\alpha_s`). Needs m, n_k > 0;
    raises ValueError if J is wider than nz or b and the weights have
    another row count (rather than write past the arrays).
    """
    rows, width = J.shape
    nz = A_z.shape[1]
    if width > nz or b_raw.shape[0] != rows or weight.shape[0] != rows:
        raise ValueError("a level's rows: J, b and weight do not match")
    if A_z.shape[0] != rows or b.shape[0] != rows or z_free.shape[0] != nz:
        raise ValueError("level_factors: output arrays of the wrong size")
    for i in range(rows):
        scale = np.sqrt(weight[i])
        b[i] = b_raw[i] * scale
        for j in range(width):
            A_z[i, j] = J[i, j] * scale
        for j in range(width, nz):
            A_z[i, j] = 0.0
    if has_basis:
        np.dot(A_z, basis, A)
    else:
        for i in range(rows):
            for j in range(nz):
                A[i, j] = A_z[i, j]
    m, n = A.shape
    U = np.empty((m, m))
    sigma = np.empty(min(m, n))
    Vt = np.empty((n, n))
    if not _gram_svd(A, U, sigma, Vt):  # (well conditioned: the Gram matrix's)
        U, sigma, Vt = np.linalg.svd(A, full_matrices=True)
    k = sigma.shape[0]
    top = sigma[0]
    sigma_min = sigma[k - 1]
    lam2 = 0.0
    if damping > 0.0 and singular_threshold > 0.0 and sigma_min < singular_threshold:
        ratio = sigma_min / singular_threshold
        lam2 = damping * damping * (1.0 - ratio * ratio)
    lam2 += extra_damping
    tol = max(m, n) * 2.220446049250313e-16 * top
    inv = np.zeros(k)
    for a in range(k):
        if sigma[a] > tol:
            inv[a] = sigma[a] / (sigma[a] * sigma[a] + lam2)
    for j in range(n):
        for i in range(m):
            acc = 0.0
            for a in range(k):
                acc += Vt[a, j] * inv[a] * U[i, a]
            step_map[j, i] = acc
    for a in range(n):
        sigma2[a] = 0.0
    for a in range(k):
        sigma2[a] = sigma[a] * sigma[a]
    for j in range(n):
        for a in range(n):
            V[j, a] = Vt[a, j]
    threshold = RANK_TOLERANCE * max(1.0, top)
    rank = 0
    for a in range(k):
        if sigma[a] > threshold:
            rank += 1
    n_null = n - rank
    N = null[: n * n_null].reshape((n, n_null))
    for j in range(n):
        for a in range(n_null):
            N[j, a] = Vt[rank + a, j]
    Z = next_basis[: nz * n_null].reshape((nz, n_null))
    if has_basis:
        if n_null:
            np.dot(basis, N, Z)
    else:
        for j in range(nz):
            for a in range(n_null):
                Z[j, a] = N[j, a]
    # the free step: c = -basis^T z, step = c + step_map (b - A_z z - A c)
    c = np.empty(n)
    for a in range(n):
        acc = 0.0
        if has_basis:
            for j in range(nz):
                acc += basis[j, a] * z_free[j]
        else:
            acc = z_free[a]
        c[a] = -acc
    rc = np.empty(m)
    for i in range(m):
        acc = b[i]
        for j in range(nz):
            acc -= A_z[i, j] * z_free[j]
        for a in range(n):
            acc -= A[i, a] * c[a]
        rc[i] = acc
    step = c
    for a in range(n):
        acc = 0.0
        for i in range(m):
            acc += step_map[a, i] * rc[i]
        step[a] += acc
    if has_basis:
        for j in range(nz):
            acc = 0.0
            for a in range(n):
                acc += basis[j, a] * step[a]
            z_free[j] += acc
    else:
        for j in range(nz):
            z_free[j] += step[j]
    return lam2, rank


# the layout of hierarchy_tick's int64 arguments and outputs
_I1W = types.Array(types.int64, 1, "C")
HIERARCHY_SIGNATURE = _N(
    _R1, _I1, _R1, _W1, _R2, _R1, _R1, _I1, _B1, _I1, _W1, _W1, _W1, _I1W
)
# layout: [levels L, nz0, steps (1: solve if damped), has_active0, then per
# level: m, width, offset in rows, offset in store]
LAYOUT_HEAD = 4
LAYOUT_LEVEL = 4
# out: [levels built, damped (1; 2: not damped, the steps run as the free z
# clearly misses a row), levels solved, then per level n_k, rank]
OUT_HEAD = 3
# [relative to 1 + |bound| + sum_j |C_ij| max|z|] a row the free z misses by
# more than this: holds() (FEASIBILITY_TOLERANCE 1e-10 of 1 + |bound|) fails
# on every z within rounding of it, the numpy _free_z's too (they differ by
# ~1e-15 max|z|)
CLEARLY_MISSED = 1e-6
CLEARLY_MISSED_SIGNATURE = _BOOL(_R2, _R1, _R1, _W1)


@njit(CLEARLY_MISSED_SIGNATURE, cache=True)
def _clearly_missed(
    C: np.ndarray, lower: np.ndarray, upper: np.ndarray, z: np.ndarray
) -> bool:  # pragma: no cover - compiled
    """A row of C z beyond its bound by more than :data:`CLEARLY_MISSED`."""
    n = z.shape[0]
    size = 0.0
    for j in range(n):
        size = max(size, abs(z[j]))
    for i in range(C.shape[0]):
        value = 0.0
        scale = 0.0
        for j in range(n):
            value += C[i, j] * z[j]
            scale += abs(C[i, j])
        scale = 1.0 + scale * size
        if value - upper[i] > CLEARLY_MISSED * (scale + abs(upper[i])):
            return True
        if lower[i] - value > CLEARLY_MISSED * (scale + abs(lower[i])):
            return True
    return False


@njit(HIERARCHY_SIGNATURE, cache=True)
def hierarchy_tick(
    rows: np.ndarray,
    layout: np.ndarray,
    params: np.ndarray,
    store: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    active0: np.ndarray,
    at_upper0: np.ndarray,
    working: np.ndarray,
    z_free: np.ndarray,
    z: np.ndarray,
    lam2s: np.ndarray,
    out: np.ndarray,
) -> int:  # pragma: no cover - compiled
    r"""``_prepare`` (each level's :func:`level_factors`) and ``_solve_z``'s steps.

    One call for what the controller did in one call per level. The levels'
    rows come flat in ``rows`` (per level J (m, width), b (m) and the
    weights (m), at the offsets of ``layout``); their arrays go to
    ``store`` (per level, at its offset: A_z (m, nz0), b (m), A, step_map,
    V, sigma2, null and the next basis, each sized for n_k = nz0); ``params``
    is [damping, singular threshold, the extra damping of each level]. The
    levels stop after the one that leaves no freedom. ``z_free`` gets the
    unconstrained hierarchy's z, ``lam2s`` each level's damping, ``out``
    [levels built, a level above the last damped, levels solved, then n_k
    and the rank of each level].

    If ``layout`` asks for the steps (``layout[2]`` 1) and a level above the
    last is damped or the unconstrained hierarchy's z clearly misses a row
    (:func:`_clearly_missed`; ``out[1]`` 2; ``layout[2]`` 3: only if
    damped), or for the steps only (2: the
    levels are those of the last call, ``store`` and ``out`` as it left
    them; rows and params are not read), the levels are then solved from
    z = 0 as ``_solve_z`` does where it
    calls the compiled steps: the first by :func:`first_level_step` on the
    rows ``active0`` (if ``layout`` says there are such rows and C has rows),
    the others by :func:`level_step` on their last working set, packed in
    ``working`` per level below the first as [n_k it was kept for, 1 if there
    is one, its row count, its size, its rows]. The first level they do not
    solve (a code -1, a working set kept for another n_k, the end of
    ``working``) stops them: z holds the levels solved (their count in
    ``out``), the caller solves the rest. Returns the levels built.
    """
    n_levels = layout[0]
    nz0 = layout[1]
    damping = params[0]
    threshold = params[1]
    n = nz0
    has_basis = False
    basis = np.zeros((0, 0))
    damped = False
    lam2 = 0.0
    built = 0
    steps_only = layout[2] == 2
    if steps_only:  # the levels of the last call (this tick's)
        n_levels = 0
        built = out[0]
        damped = out[1] == 1
    for k in range(n_levels):
        base = LAYOUT_HEAD + LAYOUT_LEVEL * k
        m = layout[base]
        width = layout[base + 1]
        ro = layout[base + 2]
        o = layout[base + 3]
        J = rows[ro : ro + m * width].reshape((m, width))
        ro += m * width
        b_raw = rows[ro : ro + m]
        weight = rows[ro + m : ro + 2 * m]
        A_z = store[o : o + m * nz0].reshape((m, nz0))
        o += m * nz0
        b = store[o : o + m]
        o += m
        A = store[o : o + m * n].reshape((m, n))
        o += m * nz0
        step_map = store[o : o + n * m].reshape((n, m))
        o += nz0 * m
        V = store[o : o + n * n].reshape((n, n))
        o += nz0 * nz0
        sigma2 = store[o : o + n]
        o += nz0
        null = store[o : o + n * n]
        o += nz0 * nz0
        next_basis = store[o : o + nz0 * n]
        damped = damped or lam2 != 0.0  # (the level above)
        lam2, rank = level_factors(
            J,
            b_raw,
            weight,
            basis,
            has_basis,
            damping,
            threshold,
            params[2 + k],
            A_z,
            b,
            A,
            step_map,
            V,
            sigma2,
            null,
            next_basis,
            z_free,
        )
        lam2s[k] = lam2
        out[OUT_HEAD + 2 * k] = n
        out[OUT_HEAD + 2 * k + 1] = rank
        built = k + 1
        n_null = n - rank
        if not n_null:
            break
        basis = next_basis[: nz0 * n_null].reshape((nz0, n_null))
        has_basis = True
        n = n_null
    out[0] = built
    out[1] = 1 if damped else 0
    out[2] = 0
    for j in range(nz0):
        z[j] = 0.0
    if layout[2] == 0:
        return built
    if not (damped or steps_only):
        # the unconstrained hierarchy may be the answer (the caller checks
        # it), unless its z clearly misses a row: then the steps now
        if (
            layout[2] == 3  # (the steps if damped only)
            or C.shape[0] == 0
            or not _clearly_missed(C, lower, upper, z_free)
        ):
            return built
        out[1] = 2
    p = C.shape[0]
    position = 0  # in working
    no_rows = np.zeros(0, np.int64)
    for k in range(built):
        base = LAYOUT_HEAD + LAYOUT_LEVEL * k
        m = layout[base]
        o = layout[base + 3]
        n = out[OUT_HEAD + 2 * k]
        n_null = n - out[OUT_HEAD + 2 * k + 1]
        A_z = store[o : o + m * nz0].reshape((m, nz0))
        o += m * nz0
        b = store[o : o + m]
        o += m
        A = store[o : o + m * n].reshape((m, n))
        o += m * nz0
        step_map = store[o : o + n * m].reshape((n, m))
        o += nz0 * m
        V = store[o : o + n * n].reshape((n, n))
        o += nz0 * nz0
        sigma2 = store[o : o + n]
        if k == 0:
            if p == 0 or layout[3] == 0:
                return built
            code = first_level_step(
                b,
                A,
                step_map,
                V,
                sigma2,
                n_null,
                lam2s[0],
                C,
                lower,
                upper,
                active0,
                at_upper0,
                z,
            )
        else:
            if position + 4 > working.shape[0] or working[position] != n:
                return built
            present = working[position + 1]
            guess_rows = working[position + 2]
            count = working[position + 3]
            start = position + 4
            position = start + count
            # the basis of this level: the level above's next basis
            above = LAYOUT_HEAD + LAYOUT_LEVEL * (k - 1)
            m_above = layout[above]
            o_above = layout[above + 3] + m_above * (3 * nz0 + 1) + 2 * nz0 * nz0 + nz0
            basis = store[o_above : o_above + nz0 * n].reshape((nz0, n))
            code = level_step(
                z,
                basis,
                A_z,
                b,
                A,
                step_map,
                V,
                sigma2,
                n_null,
                lam2s[k],
                C,
                lower,
                upper,
                working[start:position] if present else no_rows,
                guess_rows if present else -1,
            )
        if code < 0:
            return built
        out[2] = k + 1
    return built
