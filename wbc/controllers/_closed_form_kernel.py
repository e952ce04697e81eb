r"""The numeric part of the closed form's velocity-level tick, in one compiled call.

:func:`velocity_tick` does what
:meth:`~wbc.controllers.closed_form.ClosedFormController._compute` does at
velocity level with the identity metric (the reference path, which this
module is tested against):

1. :math:`\bar B = W^{1/2}J`, :math:`z = W^{1/2}b` (the task rows scaled by
   the square roots of their weights);
2. :math:`c_{op} = \bar B^\star z` and :math:`c_{red} = (I - \bar B^\star\bar
   B)c_0` (eq. 18; :math:`c_0` the potentials' gradient term), the damped
   pseudo-inverse of
   :class:`~wbc.controllers.closed_form._DampedInverse`: undamped when a
   Cholesky factorisation of the Gram matrix shifted by :math:`\sigma_0^2`
   proves :math:`\sigma_{min} \ge \sigma_0`, else :math:`\lambda^2` from the
   smallest eigenvalue (Nakamura–Chiaverini);
3. stage 1 (§IV.B, eq. 27): the task term keeps the fraction
   :math:`s = \min(1, \min_i c_{max,i}/|Mc_{op}|_i)`, and what the rows
   after the motor rows allow (end-of-tick and pivot rows); with s = 1,
   :math:`u = c_{op} + \alpha_s c_{red}`, :math:`\alpha_s` of §IV.B;
4. stage 2: the arm joint rates clamped into the joint dampers, then the
   motor rows (motors win);
5. for the status: the largest excess of the joint and motor rows at the
   command, and how far the dampers' bounds have the wrong sign (a joint
   past its limit).

It returns a code: 0 when the tick is solved, < 0 when the reference path
must take it (the SVD branch of the pseudo-inverse, NaN). Loops on small
dense arrays (n ~ 10–30): a numpy call costs 0.5–1 µs, the whole kernel a
few µs. Compiled once per machine (``cache=True``), with a fixed signature
(C-contiguous float64 and int64 arrays; the inputs typed read-only, which
writeable arrays also match), so no call compiles again.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

SOLVED = 0
NEEDS_SVD = -1  # undamped and singular, or the damped Gram not SPD
NOT_FINITE = -2

_F1 = types.Array(types.float64, 1, "C")
_F2 = types.Array(types.float64, 2, "C")
_R1 = types.Array(types.float64, 1, "C", readonly=True)  # read-only or not
_R2 = types.Array(types.float64, 2, "C", readonly=True)
_I1 = types.Array(types.int64, 1, "C", readonly=True)
SIGNATURE = types.int64(
    _F2,  # B (k, nu): the task Jacobians stacked, scaled in place
    _F1,  # z (k,): the task velocities stacked, scaled in place
    _R1,  # root (k,): square roots of the task weights
    types.float64,  # damping (lambda_max)
    types.float64,  # singular threshold sigma_0
    _R2,  # C (rows, nu): the MotorVelocityLimit's rows, the n_m motor rows first
    _R1,  # rating (n_m,): its rate_max (unused without the block)
    _R1,  # its lower bounds (rows,)
    _R1,  # its upper bounds (rows,)
    types.int64,  # n_m if there is a MotorVelocityLimit block, else 0
    _I1,  # joint box: rows of the joint bounds
    _I1,  # joint box: columns of u
    _R1,  # joint box: entries
    _R1,  # joint lower bounds (all rows)
    _R1,  # joint upper bounds
    _I1,  # motor box: rows of the motor bounds (one-joint rows)
    _I1,  # motor box: columns of u
    _R1,  # motor box: entries
    _F1,  # out: u (nu,)
    _F1,  # out: [alpha_s, joint excess, motor excess, joint wrong sign]
    _F2,  # work (m, m): the Gram matrix, m = min(k, nu)
    _F2,  # work (m, m): its factor
    _R1,  # g (nu,): sum of the potentials' gains times reduced gradients
    types.int64,  # 0: no potential; 1: c_red = P(-g); 2: c_red = P(-P^T g)
    types.float64,  # alpha_s_max
)


@njit(cache=True)
def _cholesky(a: np.ndarray, out: np.ndarray, shift: float) -> bool:  # pragma: no cover
    """Lower factor of a + shift I into ``out``; False if not positive definite."""
    n = a.shape[0]
    for j in range(n):
        s = a[j, j] + shift
        for p in range(j):
            s -= out[j, p] * out[j, p]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        out[j, j] = d
        for i in range(j + 1, n):
            t = a[i, j]
            for p in range(j):
                t -= out[i, p] * out[j, p]
            out[i, j] = t / d
        for i in range(j):
            out[i, j] = 0.0
    return True


@njit(cache=True)
def _solve(L: np.ndarray, b: np.ndarray) -> None:  # pragma: no cover
    """b <- (L L^T)^-1 b in place."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for p in range(i):
            s -= L[i, p] * b[p]
        b[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for p in range(i + 1, n):
            s -= L[p, i] * b[p]
        b[i] = s / L[i, i]


@njit(cache=True)
def _apply(  # pragma: no cover - compiled
    B: np.ndarray, factor: np.ndarray, wide: bool, y: np.ndarray, out: np.ndarray
) -> None:
    r"""out <- :math:`B^\star y`, with the factor of the (damped) Gram matrix.

    :math:`B^T(BB^T + \lambda^2)^{-1}y` (wide) or
    :math:`(B^TB + \lambda^2)^{-1}B^Ty` (tall).
    """
    k, nu = B.shape
    if wide:
        w = y.copy()
        _solve(factor, w)
        for j in range(nu):
            s = 0.0
            for r in range(k):
                s += B[r, j] * w[r]
            out[j] = s
    else:
        for j in range(nu):
            s = 0.0
            for r in range(k):
                s += B[r, j] * y[r]
            out[j] = s
        _solve(factor, out)


@njit(cache=True)
def _project(  # pragma: no cover - compiled
    B: np.ndarray, factor: np.ndarray, wide: bool, x: np.ndarray
) -> None:
    r"""x <- :math:`(I - B^\star B)x` in place (symmetric: also its transpose)."""
    k, nu = B.shape
    Bx = np.zeros(k)
    for r in range(k):
        s = 0.0
        for j in range(nu):
            s += B[r, j] * x[j]
        Bx[r] = s
    back = np.zeros(nu)
    _apply(B, factor, wide, Bx, back)
    for j in range(nu):
        x[j] -= back[j]


@njit(cache=True)
def _alpha(  # pragma: no cover - compiled
    M: np.ndarray,
    c_op: np.ndarray,
    c_red: np.ndarray,
    rating: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    n_m: int,
) -> float:
    r"""§IV.B: the largest α ≥ 0 keeping the rows at :math:`c_{op} + αc_{red}`.

    Motor rows as :func:`~wbc.controllers.closed_form.redundancy_scaling`
    (|.| within the tightest of rating and bounds), the rows after them as
    two-sided rows; a row already broken that moves further out gives 0.
    """
    nu = c_op.shape[0]
    alpha = np.inf
    for i in range(M.shape[0]):
        a = 0.0
        d = 0.0
        for j in range(nu):
            a += M[i, j] * c_op[j]
            d += M[i, j] * c_red[j]
        if abs(d) <= 1e-15:
            continue
        if i < n_m:
            c = min(rating[i], -lower[i], upper[i])
            if not math.isfinite(c):
                continue
            t = ((c if d > 0.0 else -c) - a) / d
        else:
            t = ((upper[i] if d > 0.0 else lower[i]) - a) / d
            if not math.isfinite(t):
                continue
        alpha = min(alpha, t)
    return max(alpha, 0.0)


@njit(cache=True)
def _clamp(  # pragma: no cover - compiled
    u: np.ndarray,
    rows: np.ndarray,
    columns: np.ndarray,
    entries: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
) -> None:
    r"""u into the box of one-joint rows :math:`l_r \le g_r u_j \le h_r`, in place.

    Per column the tightest bounds (a negative entry swaps them); where they
    cross, the lower one (:func:`~wbc.controllers._joint_box.single_joint_box`).
    """
    n = u.shape[0]
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    for p in range(rows.shape[0]):
        r, j, g = rows[p], columns[p], entries[p]
        a, b = lower[r] / g, upper[r] / g
        if g < 0.0:
            a, b = b, a
        lo[j] = max(lo[j], a)
        hi[j] = min(hi[j], b)
    for p in range(rows.shape[0]):
        j = columns[p]
        u[j] = max(min(u[j], hi[j]), lo[j])


@njit(SIGNATURE, cache=True)
def velocity_tick(  # pragma: no cover - compiled; tested against the reference
    B: np.ndarray,
    z: np.ndarray,
    root: np.ndarray,
    damping: float,
    threshold: float,
    M: np.ndarray,
    rating: np.ndarray,
    motor_lower: np.ndarray,
    motor_upper: np.ndarray,
    n_m: int,
    joint_rows: np.ndarray,
    joint_columns: np.ndarray,
    joint_entries: np.ndarray,
    joint_lower: np.ndarray,
    joint_upper: np.ndarray,
    motor_rows: np.ndarray,
    motor_columns: np.ndarray,
    motor_entries: np.ndarray,
    u: np.ndarray,
    out: np.ndarray,
    gram: np.ndarray,
    factor: np.ndarray,
    g: np.ndarray,
    n_project: int,
    alpha_max: float,
) -> int:
    """The closed form's velocity tick (see the module docstring); u and out filled."""
    k, nu = B.shape
    for r in range(k):
        w = root[r]
        z[r] *= w
        for j in range(nu):
            B[r, j] *= w
    wide = k <= nu
    m = k if wide else nu
    # the Gram matrix
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            if wide:
                for p in range(nu):
                    s += B[i, p] * B[j, p]
            else:
                for p in range(k):
                    s += B[p, i] * B[p, j]
            gram[i, j] = s
            gram[j, i] = s
    probe = threshold if threshold > 0.0 else 1e-6
    solved = False
    if _cholesky(gram, factor, -probe * probe):
        solved = _cholesky(gram, factor, 0.0)  # sigma_min >= sigma_0: undamped
    if not solved:
        if not (damping > 0.0 and threshold > 0.0):
            return NEEDS_SVD
        lowest = np.linalg.eigvalsh(gram)[0]
        sigma = math.sqrt(max(lowest, 0.0))
        lam2 = 0.0
        if sigma < threshold:
            lam2 = damping * damping * (1.0 - (sigma / threshold) ** 2)
        top = 1.0
        for i in range(m):
            top = max(top, gram[i, i])
        if not lam2 > 1e-12 * top or not _cholesky(gram, factor, lam2):
            return NEEDS_SVD
    _apply(B, factor, wide, z, u)  # c_op = B* z into u
    # the potentials' term, c_red = P c_0 (eq. 18), P = I - B* B
    c_red = np.zeros(nu)
    if n_project:
        for j in range(nu):
            c_red[j] = -g[j]
        for _ in range(n_project):
            _project(B, factor, wide, c_red)
    # stage 1: the task term within the motor rates
    if n_m:
        fit = np.inf
        for i in range(n_m):
            c = min(rating[i], -motor_lower[i], motor_upper[i])
            s = 0.0
            for j in range(nu):
                s += M[i, j] * u[j]
            fit = min(fit, c / max(abs(s), 1e-300))
        for i in range(n_m, M.shape[0]):  # end-of-tick and pivot rows, from rest
            s = 0.0
            for j in range(nu):
                s += M[i, j] * u[j]
            if s > 1e-15:
                fit = min(fit, max(motor_upper[i] / s, 0.0))
            elif s < -1e-15:
                fit = min(fit, max(motor_lower[i] / s, 0.0))
        if fit < 1.0:  # eq. 27 fails: the task term slows down, no redundancy
            for j in range(nu):
                u[j] *= fit
            out[0] = 0.0
        elif n_project:  # alpha_s (§IV.B) on the motor rows and the others
            alpha = _alpha(M, u, c_red, rating, motor_lower, motor_upper, n_m)
            alpha = min(alpha, alpha_max)
            for j in range(nu):
                u[j] += alpha * c_red[j]
            out[0] = alpha
    elif n_project:
        for j in range(nu):
            u[j] += alpha_max * c_red[j]
    # stage 2: joint dampers, then the motors' one-joint rows
    _clamp(u, joint_rows, joint_columns, joint_entries, joint_lower, joint_upper)
    _clamp(u, motor_rows, motor_columns, motor_entries, motor_lower, motor_upper)
    # the status: excess of the rows at u, dampers of the wrong sign
    joint_excess, wrong = -np.inf, -np.inf
    for p in range(joint_rows.shape[0]):
        r, j, e = joint_rows[p], joint_columns[p], joint_entries[p]
        value = e * u[j]
        joint_excess = max(joint_excess, value - joint_upper[r], joint_lower[r] - value)
        wrong = max(wrong, -joint_upper[r], joint_lower[r])
    motor_excess = -np.inf
    if n_m:
        for i in range(motor_lower.shape[0]):
            s = 0.0
            for j in range(nu):
                s += M[i, j] * u[j]
            motor_excess = max(motor_excess, s - motor_upper[i], motor_lower[i] - s)
    out[1], out[2], out[3] = joint_excess, motor_excess, wrong
    for j in range(nu):
        if not math.isfinite(u[j]):
            return NOT_FINITE
    return SOLVED
