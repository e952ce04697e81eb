r"""The numeric part of the closed form's velocity-level tick, in one compiled call.

:func:`velocity_tick` does what
:meth:`~wbc.controllers.closed_form.ClosedFormController._compute` does at
velocity level with the identity metric or a constant one, :math:`W = LL^T`
(the scenarios' motor-rate metric; the pseudo-inverse is then that of
:math:`\bar BL^{-T}`, mapped back by :math:`L^{-T}`, and the projector is
:math:`L^{-T}P_wL^T`), the reference path, which this module is tested
against (to rounding: its sums are not BLAS's):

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
writeable arrays also match), so no call compiles again. A numba call
costs ~0.06–0.1 µs per argument: what stays from tick to tick (parameters,
weights' roots, ratings, outputs, work arrays, the task rows) is packed in
one float workspace per tick kind (:func:`velocity_layout`,
:func:`torque_layout`), the rest is passed as the constraints give it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from wbc.controllers._kernel_linalg import (
    adaptive_damping,
    backward,
    cholesky,
    forward,
    lowest_eigenvalue,
)
from wbc.model._dynamics_kernel import reduce_terms as _reduce

SOLVED = 0
NEEDS_SVD = -1  # undamped and singular, or the damped Gram not SPD
NOT_FINITE = -2

_F1 = types.Array(types.float64, 1, "C")
_F2 = types.Array(types.float64, 2, "C")
_R1 = types.Array(types.float64, 1, "C", readonly=True)  # read-only or not
_R2 = types.Array(types.float64, 2, "C", readonly=True)
_I1 = types.Array(types.int64, 1, "C", readonly=True)
# the velocity tick's arguments, packed (a numba call costs ~0.06-0.1 us per
# argument): one float workspace, one int header, the damper box, and the
# rows and bounds the constraints give each tick
P_DAMPING, P_THRESHOLD, P_ALPHA_MAX = 0, 1, 2  # ws[0:3]: parameters
OUT = 3  # ws[3:7]: [alpha_s, joint excess, motor excess, joint wrong sign]
I_K, I_NU, I_N_M, I_N_PROJECT, I_N_MOTORS, I_N_TASKS, I_METRIC = range(7)  # header
I_ENDS = 7  # ints[7:7 + n_tasks]: the end row of each task in B


def velocity_layout(
    k: int, nu: int, n_motors: int, n_tasks: int = 0
) -> dict[str, slice]:
    r"""Slices of the velocity tick's workspace ws (k task rows, nu, n_motors).

    params (damping, threshold, alpha_s_max), out (4), u, g (the potentials'
    gradient term), z, root (square roots of the weights), rating (the
    motor velocity limit's rate_max), B (k * nu, row-major; the task rows
    as given, left as they are), gram and factor (m * m each, m = min(k,
    nu)), Bs and zs (the rows scaled by root), norms (n_tasks: each task's
    residual at u), L and L_inv (nu * nu each, row-major: the factor of a
    constant metric :math:`W = LL^T` and its inverse, read when
    ``ints[I_METRIC]`` is 1) and Bw (k * nu: :math:`\bar BL^{-T}`); the
    kernel cuts the same slices.
    """
    m = min(k, nu)
    sizes = (
        ("params", 3),
        ("out", 4),
        ("u", nu),
        ("g", nu),
        ("z", k),
        ("root", k),
        ("rating", n_motors),
        ("B", k * nu),
        ("gram", m * m),
        ("factor", m * m),
        ("Bs", k * nu),
        ("zs", k),
        ("norms", n_tasks),
        ("L", nu * nu),
        ("L_inv", nu * nu),
        ("Bw", k * nu),
    )
    out, start = {}, 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    out["all"] = slice(0, start)
    return out


SIGNATURE = types.int64(
    _F1,  # ws: the workspace (velocity_layout), u and out written in place
    _I1,  # ints: [k, nu, n_m (0 without a MotorVelocityLimit block), n_project,
    #         n_motors, n_tasks, metric, the end row of each task]; n_project
    #         0: no potential, 1: c_red = P(-g), 2: c_red = P(-P^T g); metric
    #         0: identity, 1: the constant W = L L^T of ws's L and L_inv
    _R2,  # box (3, n_j): rows, columns (as floats) and entries of the joint
    #       dampers' one-joint rows
    _R2,  # M (rows, nu): the MotorVelocityLimit's rows, the n_m motor rows first
    _R1,  # its lower bounds (rows,)
    _R1,  # its upper bounds (rows,)
    _R1,  # joint lower bounds (all rows)
    _R1,  # joint upper bounds
)


@njit(types.boolean(_R1, _R1), cache=True)
def finite(q: np.ndarray, u: np.ndarray) -> bool:  # pragma: no cover - compiled
    """True if every entry of q and u is finite (one numba call, ~0.2 us)."""
    s = 0.0
    for x in q:
        s += x * 0.0  # NaN for a NaN or inf entry, 0 otherwise
    for x in u:
        s += x * 0.0
    return s == 0.0


@njit(cache=True)
def _solve(L: np.ndarray, b: np.ndarray) -> None:  # pragma: no cover - compiled
    """b <- (L L^T)^-1 b in place."""
    forward(L, b, b)
    backward(L, b, b)


@njit(cache=True)
def _factor(
    gram: np.ndarray, factor: np.ndarray, shift: float
) -> bool:  # pragma: no cover
    """factor <- the lower Cholesky factor of gram + shift I; False if not PD."""
    m = gram.shape[0]
    for i in range(m):
        for j in range(i + 1):
            factor[i, j] = gram[i, j]
        factor[i, i] += shift
    return cholesky(factor)


@njit(cache=True)
def _scaled_rows(  # pragma: no cover - compiled
    B: np.ndarray, z: np.ndarray, root: np.ndarray, Bs: np.ndarray, zs: np.ndarray
) -> None:
    """Bs, zs <- the task rows scaled by the square roots of their weights."""
    for r in range(B.shape[0]):
        w = root[r]
        zs[r] = z[r] * w
        for j in range(B.shape[1]):
            Bs[r, j] = B[r, j] * w


@njit(cache=True)
def _residual_norms(  # pragma: no cover - compiled
    B: np.ndarray, z: np.ndarray, x: np.ndarray, ends: np.ndarray, norms: np.ndarray
) -> None:
    r"""norms[t] <- :math:`\|J_t x - b_t\|`, task t the rows up to ends[t] of B, z."""
    start = 0
    for t in range(ends.shape[0]):
        end = ends[t]
        s = 0.0
        for r in range(start, end):
            e = 0.0
            for j in range(x.shape[0]):
                e += B[r, j] * x[j]
            e -= z[r]
            s += e * e
        norms[t] = math.sqrt(s)
        start = end


@njit(cache=True)
def _damped_factor(  # pragma: no cover - compiled
    B: np.ndarray,
    gram: np.ndarray,
    factor: np.ndarray,
    damping: float,
    threshold: float,
) -> bool:
    r"""The Gram matrix of B into ``gram`` (m = min(k, n)) and the factor of B*.

    :class:`~wbc.controllers.closed_form._DampedInverse`: undamped when a
    Cholesky factorisation of the Gram matrix shifted by :math:`-\sigma_0^2`
    proves :math:`\sigma_{min} \ge \sigma_0`, else :math:`\lambda^2` from
    its smallest eigenvalue (Nakamura–Chiaverini; by inverse iteration:
    :func:`~wbc.controllers._kernel_linalg.lowest_eigenvalue`). False where
    the reference takes its SVD (undamped and singular, or the damped matrix
    not SPD).
    """
    k, nu = B.shape
    wide = k <= nu
    m = k if wide else nu
    if wide:
        for i in range(m):
            for j in range(i + 1):
                s = 0.0
                for p in range(nu):
                    s += B[i, p] * B[j, p]
                gram[i, j] = s
    else:  # B^T B row by row of B (each entry's sum over p in order)
        for i in range(m):
            for j in range(i + 1):
                gram[i, j] = 0.0
        for p in range(k):
            B_p = B[p]
            for i in range(m):
                g = B_p[i]
                for j in range(i + 1):
                    gram[i, j] += g * B_p[j]
    for i in range(m):
        for j in range(i):
            gram[j, i] = gram[i, j]
    probe = threshold if threshold > 0.0 else 1e-6
    if _factor(gram, factor, -probe * probe) and _factor(gram, factor, 0.0):
        return True  # sigma_min >= sigma_0: undamped
    if not (damping > 0.0 and threshold > 0.0):
        return False
    lowest = lowest_eigenvalue(gram, factor, np.empty(m), np.empty(m))
    lam2 = adaptive_damping(math.sqrt(max(lowest, 0.0)), damping, threshold)
    top = 1.0
    for i in range(m):
        top = max(top, gram[i, i])
    return lam2 > 1e-12 * top and _factor(gram, factor, lam2)


@njit(cache=True)
def _apply(  # pragma: no cover - compiled
    B: np.ndarray, factor: np.ndarray, wide: bool, y: np.ndarray, out: np.ndarray
) -> None:
    r"""out <- :math:`B^\star y`, with the factor of the (damped) Gram matrix.

    :math:`B^T(BB^T + \lambda^2)^{-1}y` (wide) or
    :math:`(B^TB + \lambda^2)^{-1}B^Ty` (tall).
    """
    k, nu = B.shape
    w = y
    if wide:
        w = y.copy()
        _solve(factor, w)
    # out = B^T w row by row of B (each entry's sum over r in order)
    for j in range(nu):
        out[j] = 0.0
    for r in range(k):
        B_r = B[r]
        w_r = w[r]
        for j in range(nu):
            out[j] += B_r[j] * w_r
    if not wide:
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
def _one_entry_rows(  # pragma: no cover - compiled
    C: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of C with one nonzero entry: rows, columns, entries (as OneJointRows)."""
    rows_n, n = C.shape
    rows = np.empty(rows_n, dtype=np.int64)
    columns = np.empty(rows_n, dtype=np.int64)
    entries = np.empty(rows_n)
    found = 0
    for i in range(rows_n):
        count, column = 0, -1
        for j in range(n):
            if C[i, j] != 0.0:
                count += 1
                column = j
                if count > 1:
                    break
        if count == 1:
            rows[found], columns[found], entries[found] = i, column, C[i, column]
            found += 1
    return rows[:found], columns[:found], entries[:found]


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


@njit(cache=True)
def _times_transpose(  # pragma: no cover - compiled
    B: np.ndarray, A: np.ndarray, out: np.ndarray
) -> None:
    r"""out <- :math:`BA^T` (each entry's sum over the columns in order)."""
    for i in range(B.shape[0]):
        for j in range(A.shape[0]):
            s = 0.0
            for p in range(B.shape[1]):
                s += B[i, p] * A[j, p]
            out[i, j] = s


@njit(cache=True)
def _transpose_times(  # pragma: no cover - compiled
    A: np.ndarray, x: np.ndarray, out: np.ndarray
) -> None:
    r"""out <- :math:`A^Tx` (row by row of A, each entry's sum in row order)."""
    for j in range(A.shape[1]):
        out[j] = 0.0
    for i in range(A.shape[0]):
        x_i = x[i]
        for j in range(A.shape[1]):
            out[j] += A[i, j] * x_i


@njit(cache=True)
def _metric_projection(  # pragma: no cover - compiled
    B: np.ndarray,
    factor: np.ndarray,
    wide: bool,
    L: np.ndarray,
    L_inv: np.ndarray,
    g: np.ndarray,
    n_project: int,
    c_red: np.ndarray,
) -> None:
    r"""c_red <- :math:`c_{red}` of eq. 18 in the metric :math:`W = LL^T`.

    B is :math:`\bar BL^{-T}`, :math:`P_w = I - B^\star B` (symmetric);
    :math:`(I - \bar B^\star\bar B)x = L^{-T}P_wL^Tx` and its transpose
    :math:`LP_wL^{-1}g`: :math:`c_0 = -g` (n_project 1) or
    :math:`-LP_wL^{-1}g` (2), then :math:`c_{red} = L^{-T}P_wL^Tc_0`.
    """
    nu = g.shape[0]
    c_0 = np.empty(nu)
    w = np.empty(nu)
    if n_project == 2:  # the paper's u_0: the gradient projected first
        for i in range(nu):
            s = 0.0
            for j in range(nu):
                s += L_inv[i, j] * g[j]
            w[i] = -s
        _project(B, factor, wide, w)
        for i in range(nu):
            s = 0.0
            for j in range(nu):
                s += L[i, j] * w[j]
            c_0[i] = s
    else:
        for i in range(nu):
            c_0[i] = -g[i]
    _transpose_times(L, c_0, w)  # L^T c_0
    _project(B, factor, wide, w)
    _transpose_times(L_inv, w, c_red)  # L^-T (P_w L^T c_0)


@njit(SIGNATURE, cache=True)
def velocity_tick(  # pragma: no cover - compiled; tested against the reference
    ws: np.ndarray,
    ints: np.ndarray,
    box: np.ndarray,
    M: np.ndarray,
    motor_lower: np.ndarray,
    motor_upper: np.ndarray,
    joint_lower: np.ndarray,
    joint_upper: np.ndarray,
) -> int:
    """The closed form's velocity tick (see the module docstring); u and out filled.

    The workspace's B and z (the rows as given) are left as they are: the
    scaled rows go to Bs and zs, each task's residual at u to norms.
    """
    k, nu, n_m, n_project, n_motors = ints[0], ints[1], ints[2], ints[3], ints[4]
    n_tasks = ints[5]
    m = min(k, nu)
    damping, threshold, alpha_max = ws[0], ws[1], ws[2]
    o = 3
    out = ws[o : o + 4]
    o += 4
    u = ws[o : o + nu]
    o += nu
    g = ws[o : o + nu]
    o += nu
    z = ws[o : o + k]
    o += k
    root = ws[o : o + k]
    o += k
    rating = ws[o : o + n_motors]
    o += n_motors
    B = ws[o : o + k * nu].reshape((k, nu))
    o += k * nu
    gram = ws[o : o + m * m].reshape((m, m))
    o += m * m
    factor = ws[o : o + m * m].reshape((m, m))
    o += m * m
    B_raw, z_raw = B, z  # the rows as given (left as they are)
    B = ws[o : o + k * nu].reshape((k, nu))  # scaled by root
    o += k * nu
    z = ws[o : o + k]
    o += k
    norms = ws[o : o + n_tasks]
    o += n_tasks
    L = ws[o : o + nu * nu].reshape((nu, nu))
    o += nu * nu
    L_inv = ws[o : o + nu * nu].reshape((nu, nu))
    o += nu * nu
    Bw = ws[o : o + k * nu].reshape((k, nu))
    metric = ints[I_METRIC] == 1
    n_j = box.shape[1]
    joint_rows = np.empty(n_j, dtype=np.int64)
    joint_columns = np.empty(n_j, dtype=np.int64)
    for p in range(n_j):
        joint_rows[p] = int(box[0, p])
        joint_columns[p] = int(box[1, p])
    joint_entries = box[2]
    out[0] = alpha_max
    wide = k <= nu
    _scaled_rows(B_raw, z_raw, root, B, z)
    if metric:  # the pseudo-inverse of B L^-T (eq. 18 with W = L L^T)
        _times_transpose(B, L_inv, Bw)
        B = Bw
    if not _damped_factor(B, gram, factor, damping, threshold):
        return NEEDS_SVD
    c_red = np.zeros(nu)
    if metric:  # c_op = L^-T (B L^-T)* z into u
        _apply(B, factor, wide, z, c_red)
        _transpose_times(L_inv, c_red, u)
        c_red[:] = 0.0
    else:
        _apply(B, factor, wide, z, u)  # c_op = B* z into u
    # the potentials' term, c_red = P c_0 (eq. 18), P = I - B* B
    if n_project and metric:
        _metric_projection(B, factor, wide, L, L_inv, g, n_project, c_red)
    elif n_project:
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
    if n_m:  # the motor rows with one entry (arm motors; wheels where one is 0)
        motor_rows, motor_columns, motor_entries = _one_entry_rows(M)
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
    _residual_norms(B_raw, z_raw, u, ints[I_ENDS : I_ENDS + n_tasks], norms)
    return SOLVED


# ---------------------------------------------------------------- torque level
NEEDS_REFERENCE = -3  # stage 2 (a row broken) or stage 3 (torques clipped): numpy


@njit(cache=True)
def _broken(
    value: float, lower: float, upper: float, hold: float
) -> bool:  # pragma: no cover
    """A row out of its bounds by more than the hold tolerance (relative)."""
    scale = 1.0 + min(abs(upper), abs(lower))
    if not math.isfinite(scale):
        scale = 1.0
    return value > upper + hold * scale or value < lower - hold * scale


# the torque tick's workspace: parameters, outputs, task rows, ratings
(
    T_DAMPING,
    T_THRESHOLD,
    T_ALPHA_MAX,
    T_DT,
    T_BRAKING_TIME,
    T_HOLD,
) = range(6)
T_OUT = 6  # ws[6:12]: [alpha_s, torque, velocity, joint, acceleration excess, wrong]


def torque_layout(k: int, nu: int, n_m: int, n_tasks: int = 0) -> dict[str, slice]:
    """Slices of the torque tick's workspace ws (k task rows, nu, n_m motors).

    params (damping, threshold, alpha_s_max, dt [s], braking time [s], hold
    tolerance), out (6), u_dot, torque, u_new (u + dt u_dot), z, root,
    tau_max (inf without a MotorTorqueLimit), rating (the
    MotorVelocityLimit's rate_max, inf without), B (k * nu, row-major; the
    task rows as given, left as they are), Bs and zs (the rows scaled by
    root), norms (n_tasks: each task's residual at u_dot); the kernel cuts
    the same slices.
    """
    sizes = (
        ("params", 6),
        ("out", 6),
        ("u_dot", nu),
        ("torque", n_m),
        ("u_new", nu),
        ("z", k),
        ("root", k),
        ("tau_max", n_m),
        ("rating", n_m),
        ("B", k * nu),
        ("Bs", k * nu),
        ("zs", k),
        ("norms", n_tasks),
    )
    out, start = {}, 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    out["all"] = slice(0, start)
    return out


TORQUE_SIGNATURE = types.int64(
    _F1,  # ws: the workspace (torque_layout), B and z scaled in place
    _I1,  # ints: [k, nu, n_m, 1 if there are potentials, n_tasks, the end row
    #         of each task]
    _R2,  # A_bar (nu, nu)
    _R1,  # n_bar (nu,), with the external wrenches
    _R2,  # M_star (n_m, nu): Gamma = M* (A_bar u_dot + n_bar)
    _R1,  # u (nu,): the state's
    _R1,  # c_0 (nu,): the potentials' accelerations
    _R1,  # torque lower bounds (n_m,)
    _R1,  # torque upper bounds (n_m,)
    _R2,  # velocity rows C_v (r_v, nu) on u, the motor rows first
    _R1,  # their lower bounds
    _R1,  # their upper bounds
    _R2,  # joint rows C_j (r_j, nu) on u
    _R1,  # their lower bounds
    _R1,  # their upper bounds
    _R2,  # acceleration rows C_a (r_a, nu) on u_dot
    _R1,  # their lower bounds
    _R1,  # their upper bounds
)


@njit(cache=True)
def _fraction(  # pragma: no cover - compiled
    value: np.ndarray, rate: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> float:
    r"""Largest t in [0, 1] with :math:`l \le value + t\,rate \le h` (moving rows)."""
    t = np.inf
    for i in range(value.shape[0]):
        r = rate[i]
        if abs(r) > 1e-15:
            t = min(t, ((upper[i] if r > 0.0 else lower[i]) - value[i]) / r)
    if not t < np.inf:
        return 1.0
    return max(min(1.0, t), 0.0)


@njit(cache=True)
def _rows_value(  # pragma: no cover - compiled
    a: np.ndarray, G: np.ndarray, v: np.ndarray, out: np.ndarray
) -> None:
    """out <- a + G v."""
    for i in range(G.shape[0]):
        s = a[i]
        for j in range(G.shape[1]):
            s += G[i, j] * v[j]
        out[i] = s


@njit(TORQUE_SIGNATURE, cache=True)
def torque_tick(  # pragma: no cover - compiled; tested against the reference
    ws: np.ndarray,
    ints: np.ndarray,
    A_bar: np.ndarray,
    n_bar: np.ndarray,
    M_star: np.ndarray,
    u: np.ndarray,
    c_0: np.ndarray,
    tau_lower: np.ndarray,
    tau_upper: np.ndarray,
    C_v: np.ndarray,
    v_lower: np.ndarray,
    v_upper: np.ndarray,
    C_j: np.ndarray,
    j_lower: np.ndarray,
    j_upper: np.ndarray,
    C_a: np.ndarray,
    a_lower: np.ndarray,
    a_upper: np.ndarray,
) -> int:
    r"""The closed form's torque-level tick (eq. 26) without stages 2 and 3.

    The inertia metric :math:`W = \bar A = LL^T`: :math:`c_{op} = L^{-T}
    (\bar BL^{-T})^\star z`, :math:`c_{red} = L^{-T}(I - \tilde B^\star\tilde B)
    L^Tc_0`; :math:`\Gamma = \Gamma_0 + T\dot u` with :math:`\Gamma_0 = \bar
    M^\star\bar n`, :math:`T = \bar M^\star\bar A`; the start point
    :math:`v_s` brings u within the velocity rows in one tick and brakes
    (:meth:`~wbc.controllers.closed_form.ClosedFormController._into_velocity_limits`);
    stage 1 scales the task term within the motor rows relaxed at
    :math:`v_s` and :math:`\alpha_s` on the torques
    (:meth:`~wbc.controllers.closed_form.ClosedFormController._scaled`).
    Returns NEEDS_REFERENCE when a row breaks at the result (stage 2), or the
    torques or the rates after the tick break a rating (stage 3): the numpy
    path then takes the tick.
    """
    k, nu, n_m, has_red, n_tasks = ints[0], ints[1], ints[2], ints[3], ints[4]
    damping, threshold, alpha_max = ws[0], ws[1], ws[2]
    dt, braking_time, hold = ws[3], ws[4], ws[5]
    o = 6
    out = ws[o : o + 6]
    o += 6
    u_dot = ws[o : o + nu]
    o += nu
    torque = ws[o : o + n_m]
    o += n_m
    u_new = ws[o : o + nu]
    o += nu
    z = ws[o : o + k]
    o += k
    root = ws[o : o + k]
    o += k
    tau_max = ws[o : o + n_m]
    o += n_m
    rating = ws[o : o + n_m]
    o += n_m
    B_raw, z_raw = ws[o : o + k * nu].reshape((k, nu)), z  # as given
    o += k * nu
    B = ws[o : o + k * nu].reshape((k, nu))  # scaled by root
    o += k * nu
    z = ws[o : o + k]
    o += k
    norms = ws[o : o + n_tasks]
    _scaled_rows(B_raw, z_raw, root, B, z)
    # the work arrays, cut from one allocation
    wide = k <= nu
    m = k if wide else nu
    n_rows = n_m + C_v.shape[0]  # the motor rows: torques, then velocities
    work = np.empty(
        nu * nu
        + k * nu
        + 2 * m * m
        + 5 * nu
        + n_m
        + n_m * nu
        + n_rows * nu
        + 10 * n_rows
    )
    o = 0
    L = work[o : o + nu * nu].reshape((nu, nu))
    o += nu * nu
    Bt = work[o : o + k * nu].reshape((k, nu))
    o += k * nu
    gram = work[o : o + m * m].reshape((m, m))
    o += m * m
    factor = work[o : o + m * m].reshape((m, m))
    o += m * m
    c_op, c_red = work[o : o + nu], work[o + nu : o + 2 * nu]
    v_s, v = work[o + 2 * nu : o + 3 * nu], work[o + 3 * nu : o + 4 * nu]
    step = work[o + 4 * nu : o + 5 * nu]
    o += 5 * nu
    gamma_0 = work[o : o + n_m]
    o += n_m
    T = work[o : o + n_m * nu].reshape((n_m, nu))
    o += n_m * nu
    G = work[o : o + n_rows * nu].reshape((n_rows, nu))
    o += n_rows * nu
    a, lo, hi, at_s, lo_r = (
        work[o : o + n_rows],
        work[o + n_rows : o + 2 * n_rows],
        work[o + 2 * n_rows : o + 3 * n_rows],
        work[o + 3 * n_rows : o + 4 * n_rows],
        work[o + 4 * n_rows : o + 5 * n_rows],
    )
    o += 5 * n_rows
    hi_r, rate, no_offset, at_op, value = (
        work[o : o + n_rows],
        work[o + n_rows : o + 2 * n_rows],
        work[o + 2 * n_rows : o + 3 * n_rows],
        work[o + 3 * n_rows : o + 4 * n_rows],
        work[o + 4 * n_rows : o + 5 * n_rows],
    )
    no_offset[:] = 0.0
    # the metric's factor and the task rows in it, B~ = B L^-T
    L[:, :] = A_bar
    if not cholesky(L):
        return NEEDS_REFERENCE
    for r in range(k):  # row r of B L^-T: L^-1 B_r^T
        forward(L, B[r], Bt[r])
    factor[:, :] = 0.0
    if not _damped_factor(Bt, gram, factor, damping, threshold):
        return NEEDS_SVD
    _apply(Bt, factor, wide, z, c_op)
    backward(L, c_op, c_op)  # L^-T
    c_red[:] = 0.0
    if has_red:
        for i in range(nu):  # w = L^T c_0
            s = 0.0
            for p in range(i, nu):
                s += L[p, i] * c_0[p]
            c_red[i] = s
        _project(Bt, factor, wide, c_red)
        backward(L, c_red, c_red)
    # the torque map
    T[:, :] = 0.0
    for i in range(n_m):
        s = 0.0
        for p in range(nu):
            s += M_star[i, p] * n_bar[p]
        gamma_0[i] = s
        # T[i] = sum over p of M*[i, p] A_bar[p], p in order for every entry
        # (the sums of a dot product each, independent over j: they pipeline)
        T_i = T[i]
        for p in range(nu):
            g = M_star[i, p]
            A_p = A_bar[p]
            for j in range(nu):
                T_i[j] += g * A_p[j]
    # the start point v_s: u scaled into the velocity rows, and braked
    v_s[:] = 0.0
    moving = False
    for j in range(nu):
        if u[j] != 0.0:
            moving = True
    if moving:
        fit = 1.0
        for i in range(C_v.shape[0]):
            s = 0.0
            for j in range(nu):
                s += C_v[i, j] * u[j]
            speed, c = abs(s), min(-v_lower[i], v_upper[i])
            if speed > c:
                fit = min(fit, c / speed)
        brake = max(0.0, 1.0 - dt / braking_time)
        for j in range(nu):
            v_s[j] = (fit * brake - 1.0) * u[j] / dt
    # the motor rows on u_dot (torques, velocities), relaxed at v_s
    r_v = C_v.shape[0]
    for i in range(n_m):
        a[i] = gamma_0[i]
        G[i] = T[i]
        lo[i], hi[i] = tau_lower[i], tau_upper[i]
    for i in range(r_v):
        s = 0.0
        for j in range(nu):
            s += C_v[i, j] * u[j]
            G[n_m + i, j] = dt * C_v[i, j]
        a[n_m + i] = s
        lo[n_m + i], hi[n_m + i] = v_lower[i], v_upper[i]
    _rows_value(a, G, v_s, at_s)
    for i in range(n_rows):
        lo_r[i] = min(lo[i], at_s[i])
        hi_r[i] = max(hi[i], at_s[i])
    for i in range(n_m, n_rows):  # the velocity rows stay relaxed at v_s
        lo[i], hi[i] = lo_r[i], hi_r[i]
    # stage 1: alpha_s on the torques (§IV.B), the task term within the rows
    alpha = alpha_max
    if has_red:
        alpha = np.inf
        for i in range(n_m):
            if not math.isfinite(tau_max[i]):
                continue
            d = 0.0
            s = gamma_0[i]
            for j in range(nu):
                d += T[i, j] * c_red[j]
                s += T[i, j] * c_op[j]
            if abs(d) > 1e-15:
                alpha = min(alpha, ((tau_max[i] if d > 0.0 else -tau_max[i]) - s) / d)
        alpha = min(max(alpha, 0.0), alpha_max) if alpha < np.inf else alpha_max
    if n_rows == 0:
        for j in range(nu):
            v[j] = c_op[j] + (alpha * c_red[j] if has_red else 0.0)
    else:
        for j in range(nu):
            step[j] = c_op[j] - v_s[j]
        _rows_value(no_offset, G, step, rate)
        fit = _fraction(at_s, rate, lo_r, hi_r)
        if fit < 1.0:
            for j in range(nu):
                v[j] = v_s[j] + fit * step[j]
            alpha = 0.0
        elif not has_red or alpha <= 0.0:
            for j in range(nu):
                v[j] = c_op[j]
        else:
            _rows_value(a, G, c_op, at_op)
            for j in range(nu):
                step[j] = alpha * c_red[j]
            _rows_value(no_offset, G, step, rate)
            alpha *= _fraction(at_op, rate, lo_r, hi_r)
            for j in range(nu):
                v[j] = c_op[j] + alpha * c_red[j]
    # stage 2 would move v: any row (torques, relaxed velocities, dampers,
    # accelerations) broken at v
    _rows_value(a, G, v, value)
    for i in range(n_rows):
        if _broken(value[i], lo[i], hi[i], hold):
            return NEEDS_REFERENCE
    for j in range(nu):
        u_new[j] = u[j] + dt * v[j]
    joint_excess, wrong = -np.inf, -np.inf
    for i in range(C_j.shape[0]):
        s, g = 0.0, 0.0
        for j in range(nu):
            s += C_j[i, j] * u[j]
            g += C_j[i, j] * v[j]
        x = s + dt * g
        if _broken(x, j_lower[i], j_upper[i], hold):
            return NEEDS_REFERENCE
        joint_excess = max(joint_excess, x - j_upper[i], j_lower[i] - x)
        wrong = max(wrong, -j_upper[i], j_lower[i])
    acc_excess = -np.inf
    for i in range(C_a.shape[0]):
        s = 0.0
        for j in range(nu):
            s += C_a[i, j] * v[j]
        if _broken(s, a_lower[i], a_upper[i], hold):
            return NEEDS_REFERENCE
        acc_excess = max(acc_excess, s - a_upper[i], a_lower[i] - s)
    # stage 3 would clip: torques past their maxima, rates after the tick
    tau_excess = -np.inf
    for i in range(n_m):
        s = gamma_0[i]
        for j in range(nu):
            s += T[i, j] * v[j]
        torque[i] = s
        if abs(s) - tau_max[i] > hold:
            return NEEDS_REFERENCE
        tau_excess = max(tau_excess, s - tau_upper[i], tau_lower[i] - s)
    vel_excess = -np.inf
    for i in range(r_v):
        s = 0.0
        for j in range(nu):
            s += C_v[i, j] * u_new[j]
        if i < n_m and abs(s) > rating[i] + hold:
            return NEEDS_REFERENCE
        vel_excess = max(vel_excess, s - v_upper[i], v_lower[i] - s)
    for j in range(nu):
        u_dot[j] = v[j]
        if not (math.isfinite(v[j]) and math.isfinite(u_new[j])):
            return NOT_FINITE
    for i in range(n_m):
        if not math.isfinite(torque[i]):
            return NOT_FINITE
    out[0], out[1], out[2] = alpha, tau_excess, vel_excess
    out[3], out[4], out[5] = joint_excess, acc_excess, wrong
    _residual_norms(B_raw, z_raw, v, ints[5 : 5 + n_tasks], norms)
    return SOLVED


_W2 = types.Array(types.float64, 2, "C")
REDUCED_TORQUE_SIGNATURE = types.int64(
    _F1,  # ws (see TORQUE_SIGNATURE)
    _I1,  # ints
    _W2,  # A (nv, nv): CRBA's inertia matrix, made symmetric here
    _R1,  # bias (nv,): RNEA's C v + g (S constant: S_dot u = 0)
    _R2,  # S (nv, nu), constant
    _I1,  # S's pattern (wbc.model._dynamics_kernel.pattern)
    _W2,  # reduced (nu + 1, nu): receives [A_bar; n_bar]
    *TORQUE_SIGNATURE.args[4:],  # M_star, u, c_0 and the rows
)


@njit(REDUCED_TORQUE_SIGNATURE, cache=True)
def reduced_torque_tick(  # pragma: no cover - compiled
    ws: np.ndarray,
    ints: np.ndarray,
    A: np.ndarray,
    bias: np.ndarray,
    S: np.ndarray,
    columns: np.ndarray,
    reduced: np.ndarray,
    M_star: np.ndarray,
    u: np.ndarray,
    c_0: np.ndarray,
    tau_lower: np.ndarray,
    tau_upper: np.ndarray,
    C_v: np.ndarray,
    v_lower: np.ndarray,
    v_upper: np.ndarray,
    C_j: np.ndarray,
    j_lower: np.ndarray,
    j_upper: np.ndarray,
    C_a: np.ndarray,
    a_lower: np.ndarray,
    a_upper: np.ndarray,
) -> int:
    r""":func:`torque_tick` from CRBA's and RNEA's results (S constant).

    First reduces them into ``reduced`` as
    :func:`~wbc.controllers.formulation.fast_reduced_dynamics` does
    (:func:`wbc.model._dynamics_kernel.reduce_terms`: A made symmetric,
    :math:`[\bar A; \bar n]`, eq. 25: the same floats), then the tick on
    them. ``reduced`` is written whatever the code returned.
    """
    _reduce(A, bias, S, columns, reduced)
    nu = S.shape[1]
    return torque_tick(
        ws, ints, reduced[:nu], reduced[nu], M_star, u, c_0, tau_lower, tau_upper,
        C_v, v_lower, v_upper, C_j, j_lower, j_upper, C_a, a_lower, a_upper,
    )  # fmt: skip
