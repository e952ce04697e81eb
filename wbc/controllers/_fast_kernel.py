r"""The numeric part of the weighted QP's steady tick, in one compiled call (numba).

:func:`weighted_tick` does what
:class:`~wbc.controllers.weighted_qp.WeightedQPController` does on a tick
whose last active set still holds (the reference path, which this module is
tested against, is ``_prepare`` + ``solve_bounded`` + the tail of
:meth:`~wbc.controllers.qp_controller.QPController._compute_formulation`):

1. rows on z from the constraints' bounds (the substitutions of
   :meth:`~wbc.controllers.formulation.Formulation._constraint_rows`);
   at torque level :math:`\Gamma = \Gamma_0 + T\dot u` with
   :math:`T = \bar M^{-1}\bar A`, :math:`\Gamma_0 = \bar M^{-1}\bar n`;
2. :math:`A = W^{1/2}\bar J`, :math:`r = W^{1/2}b`, the damping probe
   (:math:`A^TA - \sigma_0^2 I` positive definite, else the smallest
   eigenvalue gives :math:`\lambda^2`, Nakamura–Chiaverini),
   :math:`P = A^TA (+ T^T\epsilon W T) + (\epsilon + \lambda^2)I`, its
   Cholesky factor L and :math:`z_f = -P^{-1}q`;
3. the KKT point of the last active set (range-space form of
   :func:`~wbc.controllers.qp_backend.kkt_point_factored`), or :math:`z_f`
   when it keeps every row, else a few working-set changes from the last
   active set (:func:`_search`: the QP's optimum when they find a point
   that meets the KKT conditions);
4. per constraint block its largest excess, whether a bound has the wrong
   sign (a joint past its limit), :math:`\alpha_s` and the task residuals.

It returns a code: >= 0 when the tick is solved, < 0 when the reference path
must take it (a QP to solve, an SVD to take, a row broken, NaN).

Everything is written with loops on small dense arrays (n ~ 10–30): a numpy
call costs 0.5–1 µs here, the whole kernel a few µs. :func:`_weighted_tick` and
:func:`_packed_tick` are inlined into each entry point (:func:`weighted_tick`,
:func:`weighted_reduced_tick`): the calls' reference counting of every array
argument cost ~0.4 µs of ~5. Compiled once per
machine (``cache=True``); the signature is fixed (C-contiguous float64 and
int64 arrays), so no call compiles again.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from wbc.controllers._kernel_linalg import adaptive_damping as _adaptive_damping
from wbc.controllers._kernel_linalg import backward as _backward
from wbc.controllers._kernel_linalg import cholesky as _cholesky
from wbc.controllers._kernel_linalg import forward as _forward
from wbc.controllers._kernel_linalg import holds as _holds
from wbc.controllers._kernel_linalg import matvec as _matvec
from wbc.controllers.least_squares import QP_REGULARIZATION
from wbc.controllers.qp_backend import (
    _FACTOR_RATIO,
    KKT_TOLERANCE,
    MULTIPLIER_TOLERANCE,
    ROUNDING,
)
from wbc.model._dynamics_kernel import reduce_terms as _reduce

CONDITION_LIMIT = 1e9  # = weighted_qp.CONDITION_LIMIT (checked by a test)
PROBE_THRESHOLD = 0.02  # = weighted_qp._PROBE_THRESHOLD

# codes
HOT = 0  # the last active set gave the KKT point
FREE_FORGET = 1  # it did not, the unconstrained optimum holds: forget it
FREE = 2  # no active set was kept, the unconstrained optimum holds
SEARCHED = 3  # neither: a few active-set changes here found the optimum
NEEDS_QP = -1  # the QP must be solved (reference path)
NEEDS_SVD = -2  # P too ill-conditioned for the normal equations
NOT_FINITE = -3
BROKEN = -4  # a row exceeded by more than the solution tolerance
NOT_FINITE_STATE = -5  # q or u (weighted_reduced_tick): the controller's checks say

# kinds of constraint blocks (rows l <= C z <= u from bounds on one variable)
AS_IS = 0  # rows on z already
U_DOT_AT_VELOCITY = 1  # (u - u_prev)/dt
U_AT_TORQUE = 2  # u_prev + dt u_dot
TORQUE_ALL = 3  # the torque identity: rows T, shift Gamma_0
TORQUE_ROWS = 4  # C Gamma: rows C T, shift C Gamma_0

SEARCH_STEPS = 8  # active-set changes tried here before the QP solver is called
MASK_BLOCKS = 20  # up to this many blocks, the active ones come back as bits

# params
P_DAMPING, P_THRESHOLD, P_REGULARIZATION, P_DT, P_EPS_TORQUE, P_SOLUTION_TOL = range(6)
P_ACTIVE_TOL = 6
N_PARAMS = 7


@njit(cache=True)
def _within(
    value: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float
) -> bool:  # pragma: no cover
    """qp_backend._within: every row within tol (+ ROUNDING |bound| if need be)."""
    m = value.shape[0]
    worst = -np.inf
    for i in range(m):
        e = max(value[i] - upper[i], lower[i] - value[i])
        if not e <= worst:
            worst = e  # NaN sticks
            if e != e:
                break
    if worst <= tol:
        return True
    for i in range(m):
        v = value[i]
        if not v <= upper[i] + (tol + ROUNDING * abs(upper[i])):
            return False
        if not v >= lower[i] - (tol + ROUNDING * abs(lower[i])):
            return False
    return True


@njit(cache=True)
def _kkt_on(
    L: np.ndarray,
    z_free: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    active: np.ndarray,
    side: np.ndarray,
    a: int,
    z: np.ndarray,
    mu: np.ndarray,
) -> bool:  # pragma: no cover
    r"""The KKT point z of the rows ``active[:a]`` held at their bounds, and mu.

    With :math:`P = LL^T` and :math:`z_f = -P^{-1}q`: :math:`z = z_f -
    P^{-1}C_a^T\mu`, :math:`(C_aP^{-1}C_a^T)\mu = C_az_f - d_a` (d the bound
    of each row's side). False if the rows are (nearly) dependent.
    """
    n = z_free.shape[0]
    for i in range(n):
        z[i] = z_free[i]
    if a == 0:
        return True
    Y = np.empty((a, n))  # rows: L^-1 c_j
    for j in range(a):
        _forward(L, C[active[j]], Y[j])
    G = np.empty((a, a))
    for i in range(a):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += Y[i, k] * Y[j, k]
            G[i, j] = s
            G[j, i] = s
    norms = np.empty(a)  # |L^-1 c_j|: the rows' lengths in the metric
    for i in range(a):
        norms[i] = math.sqrt(G[i, i])
    if not _cholesky(G):
        return False
    for i in range(a):  # pivot / length: the sine of the angle to the rows before
        if not abs(G[i, i]) >= _FACTOR_RATIO * norms[i]:
            return False  # (nearly) dependent, whatever the rows' scales
    residual = np.empty(a)
    for j in range(a):
        row = active[j]
        s = 0.0
        for k in range(n):
            s += C[row, k] * z_free[k]
        residual[j] = s - (upper[row] if side[j] != 0 else lower[row])
    t = np.empty(a)
    _forward(G, residual, t)
    _backward(G, t, mu[:a])
    v = np.zeros(n)  # C_a^T mu
    for j in range(a):
        row = active[j]
        for k in range(n):
            v[k] += C[row, k] * mu[j]
    t2 = np.empty(n)
    w = np.empty(n)
    _forward(L, v, t2)
    _backward(L, t2, w)
    for i in range(n):
        z[i] = z_free[i] - w[i]
    return True


@njit(cache=True)
def _hot_start(
    L: np.ndarray,
    z_free: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    active: np.ndarray,
    side: np.ndarray,
    z: np.ndarray,
) -> bool:  # pragma: no cover
    """qp_backend.kkt_point_factored into z: True if it is the optimum."""
    n = z_free.shape[0]
    a = active.shape[0]
    for i in range(n):
        z[i] = z_free[i]
    if a == 1:
        row = active[0]
        at_upper = side[0] != 0
        y = np.empty(n)
        _forward(L, C[row], y)
        g = 0.0
        for i in range(n):
            g += y[i] * y[i]
        if not g > 0.0:
            return False
        cz = 0.0
        for i in range(n):
            cz += C[row, i] * z_free[i]
        mu = (cz - (upper[row] if at_upper else lower[row])) / g
        if (mu if at_upper else -mu) < -MULTIPLIER_TOLERANCE * (1.0 + abs(mu)):
            return False
        w = np.empty(n)
        _backward(L, y, w)  # P^-1 c
        for i in range(n):
            z[i] = z_free[i] - mu * w[i]
    elif a > 1:
        mu = np.empty(a)
        if not _kkt_on(L, z_free, C, lower, upper, active, side, a, z, mu):
            return False  # (nearly) dependent active rows
        lowest, largest = np.inf, 0.0
        for j in range(a):
            signed = mu[j] if side[j] != 0 else -mu[j]
            lowest = min(lowest, signed)
            largest = max(largest, abs(mu[j]))
        if lowest < 0.0 and lowest < -MULTIPLIER_TOLERANCE * (1.0 + largest):
            return False
    total = 0.0
    for i in range(n):
        total += z[i] * z[i]
    if not math.isfinite(total):
        return False
    value = np.empty(C.shape[0])
    _matvec(C, z, value)
    return _within(value, lower, upper, KKT_TOLERANCE)


@njit(cache=True)
def _search(
    L: np.ndarray,
    z_free: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    active: np.ndarray,
    side: np.ndarray,
    has_guess: bool,
    z: np.ndarray,
    found: np.ndarray,
    found_side: np.ndarray,
) -> int:  # pragma: no cover
    """The optimum by a few working-set changes from the last active set.

    Each step solves the KKT system of the working set (:func:`_kkt_on`),
    then drops the row whose multiplier has the most wrong sign, else adds
    the row the point exceeds most (on that side), else stops: the point
    keeps every row (within ``KKT_TOLERANCE``) and every multiplier has its
    sign, which are the KKT conditions of this strictly convex QP, so it is
    its unique optimum (the one the QP solver would return, to tolerance).
    At most ``SEARCH_STEPS`` changes (no cycling); -1 when it did not stop
    there, or the rows became dependent (the QP solver then takes the tick).

    Returns:
        The number a of rows found active (``found[:a]``, ``found_side[:a]``
        1 at the upper bound), or -1; z holds the optimum when a >= 0.
    """
    m, n = C.shape
    work = np.empty(m + 1, dtype=np.int64)
    work_side = np.empty(m + 1, dtype=np.int64)
    a = 0
    if has_guess:
        for j in range(active.shape[0]):
            work[a] = active[j]
            work_side[a] = side[j]
            a += 1
    mu = np.empty(m + 1)
    value = np.empty(m)
    for _ in range(SEARCH_STEPS + 1):
        if not _kkt_on(L, z_free, C, lower, upper, work, work_side, a, z, mu):
            return -1
        drop, lowest, largest = -1, 0.0, 0.0
        for j in range(a):
            signed = mu[j] if work_side[j] != 0 else -mu[j]
            largest = max(largest, abs(mu[j]))
            if signed < lowest:
                drop, lowest = j, signed
        if drop >= 0 and lowest < -MULTIPLIER_TOLERANCE * (1.0 + largest):
            for j in range(drop, a - 1):
                work[j] = work[j + 1]
                work_side[j] = work_side[j + 1]
            a -= 1
            continue
        _matvec(C, z, value)
        if _within(value, lower, upper, KKT_TOLERANCE):
            total = 0.0
            for i in range(n):
                total += z[i] * z[i]
            if not math.isfinite(total):
                return -1
            for j in range(a):
                found[j] = work[j]
                found_side[j] = work_side[j]
            return a
        add, add_upper, worst = -1, 0, 0.0
        for r in range(m):
            over, under = value[r] - upper[r], lower[r] - value[r]
            if over > worst:
                add, add_upper, worst = r, 1, over
            if under > worst:
                add, add_upper, worst = r, 0, under
        if add < 0 or a >= n:
            return -1
        for j in range(a):
            if work[j] == add:
                return -1  # held at its other bound, or rounding: the solver
        work[a] = add
        work_side[a] = add_upper
        a += 1
    return -1


# what _weighted_tick returns (see its docstring)
_TickResult = tuple[
    int,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    float,
    np.ndarray,
    int,
    np.ndarray,
    np.ndarray,
    int,
]


@njit(cache=True)
def _failed(
    code: int,
) -> _TickResult:  # pragma: no cover
    """What :func:`_weighted_tick` returns when the reference path must take it."""
    empty = np.empty(0)
    no_rows = np.empty(0, dtype=np.int64)
    return code, empty, empty, empty, empty, 1.0, empty, 0, no_rows, no_rows, 0


# inlined into the entry points (numba IR): a call passes each array with an
# incref and a decref (~5 ns each, not pruned in a function this size)
@njit(cache=True, inline="always")
def _weighted_tick(
    J: np.ndarray,
    b: np.ndarray,
    sqrt_w: np.ndarray,
    task_starts: np.ndarray,
    C_raw: np.ndarray,
    lower_raw: np.ndarray,
    upper_raw: np.ndarray,
    kinds: np.ndarray,
    starts: np.ndarray,
    u: np.ndarray,
    M_star: np.ndarray,
    A_bar: np.ndarray,
    n_bar: np.ndarray,
    torque_weight: np.ndarray,
    N: np.ndarray,
    params: np.ndarray,
    active: np.ndarray,
    side: np.ndarray,
) -> _TickResult:  # pragma: no cover
    r"""One steady tick (see the module docstring); z is u, u_dot or (u_dot, gamma).

    Called through :func:`weighted_tick` (packed arguments).

    Args:
        J: Stacked task rows on u, shape (k, nu).
        b: Their targets, shape (k,).
        sqrt_w: Square roots of their weights, shape (k,).
        task_starts: First row of each task, shape (n_tasks + 1,).
        C_raw: The constraints' rows as given, shape (m, max(nu, n_m)); rows
            ``starts[i]:starts[i + 1]`` form block i (a torque block uses
            the first n_m columns).
        lower_raw: Their lower bounds, shape (m,).
        upper_raw: Their upper bounds, shape (m,).
        kinds: Kind of each block (``AS_IS`` ...), shape (n_blocks,).
        starts: First row of each block, shape (n_blocks + 1,).
        u: The state's reduced velocity, shape (nu,).
        M_star: Torque level: :math:`\bar M^{-1}`, shape (n_m, nu); (0, 0)
            at velocity level.
        A_bar: Torque level: :math:`\bar A`, shape (nu, nu).
        n_bar: Torque level: :math:`\bar n (+\bar B^Tf_c)`, shape (nu,).
        torque_weight: Torque level: W, shape (n_m,).
        N: Torque level, over-actuated base: a basis of ker M_bar, shape
            (n_m, n_null), else (0, 0); z then is (u_dot, gamma),
            :math:`\Gamma = \Gamma_0 + T\dot u + N\gamma`.
        params: See ``P_*``.
        active: The rows of the last active set, or ``[-1]`` for none.
        side: 1 where such a row is at its upper bound, else 0.

    Returns:
        (code, z, excess per block, wrong-sign flag per block, residual
        norm per task, alpha_s, torque (n_m,) or empty, number of blocks with
        an active row, and for ``SEARCHED`` the rows found active, their
        sides (1: upper) and their number).
    """
    k, nu = J.shape
    nz = nu + N.shape[1]  # z = (u or u_dot, gamma): gamma on ker M_bar
    m = lower_raw.shape[0]
    nb = kinds.shape[0]
    n_m = M_star.shape[0]
    torque_level = n_m > 0
    dt = params[P_DT]
    empty = np.empty(0)
    # ---- torque level: T = [M* A_bar, N], Gamma_0 = M* n_bar
    T = np.empty((n_m, nz))
    offset = np.empty(n_m)
    if torque_level:  # M* is sparse (the arm's motors: a diagonal): its zeros skipped
        for i in range(n_m):
            s = 0.0
            for c in range(nu):
                T[i, c] = 0.0
            for j in range(nu):
                factor = M_star[i, j]
                if factor != 0.0:  # (the sums keep their order: the same floats)
                    s += factor * n_bar[j]
                    for c in range(nu):
                        T[i, c] += factor * A_bar[j, c]
            offset[i] = s
            for c in range(nu, nz):
                T[i, c] = N[i, c - nu]
    # ---- rows on z
    C = np.empty((m, nz))
    lower = np.empty(m)
    upper = np.empty(m)
    for blk in range(nb):
        kind = kinds[blk]
        for r in range(starts[blk], starts[blk + 1]):
            if kind == AS_IS:
                for c in range(nz):
                    C[r, c] = C_raw[r, c]
                lower[r] = lower_raw[r]
                upper[r] = upper_raw[r]
            elif kind == U_DOT_AT_VELOCITY:
                s = 0.0
                for c in range(nu):
                    s += C_raw[r, c] * u[c]
                    C[r, c] = C_raw[r, c] / dt
                s = s / dt
                lower[r] = lower_raw[r] + s
                upper[r] = upper_raw[r] + s
            elif kind == U_AT_TORQUE:
                s = 0.0
                for c in range(nu):
                    s += C_raw[r, c] * u[c]
                    C[r, c] = dt * C_raw[r, c]
                for c in range(nu, nz):
                    C[r, c] = 0.0
                lower[r] = lower_raw[r] - s
                upper[r] = upper_raw[r] - s
            elif kind == TORQUE_ALL:
                i = r - starts[blk]
                for c in range(nz):
                    C[r, c] = T[i, c]
                lower[r] = lower_raw[r] - offset[i]
                upper[r] = upper_raw[r] - offset[i]
            else:  # TORQUE_ROWS
                s = 0.0
                for i in range(n_m):
                    s += C_raw[r, i] * offset[i]
                for c in range(nz):
                    t = 0.0
                    for i in range(n_m):
                        t += C_raw[r, i] * T[i, c]
                    C[r, c] = t
                lower[r] = lower_raw[r] - s
                upper[r] = upper_raw[r] - s
    for r in range(m):  # NaN anywhere in the rows: the reference path says why
        if lower[r] != lower[r] or upper[r] != upper[r]:
            return _failed(NOT_FINITE)
        for c in range(nz):
            if C[r, c] != C[r, c]:
                return _failed(NOT_FINITE)
    # ---- A = W^1/2 J, r = W^1/2 b, gram = A^T A
    A = np.empty((k, nu))
    rhs = np.empty(k)
    for i in range(k):
        w = sqrt_w[i]
        rhs[i] = b[i] * w
        for c in range(nu):
            A[i, c] = J[i, c] * w
    P = np.zeros((nz, nz))
    for i in range(nu):
        for j in range(i + 1):
            s = 0.0
            for r in range(k):
                s += A[r, i] * A[r, j]
            P[i, j] = s
            P[j, i] = s
    # ---- damping (WeightedQPController._damping)
    damping, threshold = params[P_DAMPING], params[P_THRESHOLD]
    damped = damping > 0.0 and threshold > 0.0
    mm = min(k, nz)
    lam2, lowest = 0.0, 0.0
    if mm == 0:
        lam2 = _adaptive_damping(1.0, damping, threshold)
    elif mm > nu:  # structurally rank deficient on z (gamma carries no task row)
        lam2 = _adaptive_damping(0.0, damping, threshold)
    else:
        if mm == nu:
            gram = P[:nu, :nu].copy()
        else:  # k < nu: A A^T (k, k), the same nonzero eigenvalues
            gram = np.empty((mm, mm))
            for i in range(mm):
                for j in range(i + 1):
                    s = 0.0
                    for c in range(nu):
                        s += A[i, c] * A[j, c]
                    gram[i, j] = s
                    gram[j, i] = s
        probe = threshold if damped else PROBE_THRESHOLD
        shifted = gram.copy()
        for i in range(mm):
            shifted[i, i] -= probe * probe
        if _cholesky(shifted):
            lam2 = 0.0
            lowest = probe * probe if mm == nu == nz else 0.0
        elif damped:
            eigenvalues = np.linalg.eigvalsh(gram)
            low = max(eigenvalues[0], 0.0)
            lam2 = _adaptive_damping(math.sqrt(low), damping, threshold)
            lowest = low if mm == nu == nz else 0.0
    weight = lam2 + params[P_REGULARIZATION] + QP_REGULARIZATION
    # ---- q = -A^T r (+ torque rows)
    q = np.zeros(nz)
    for c in range(nu):
        s = 0.0
        for r in range(k):
            s += A[r, c] * rhs[r]
        q[c] = -s
    eps = params[P_EPS_TORQUE]
    if torque_level and eps > 0.0:
        s2 = np.empty(n_m)
        for i in range(n_m):
            s2[i] = eps * torque_weight[i]
        for a_ in range(nz):
            s = 0.0
            for i in range(n_m):
                s += T[i, a_] * (s2[i] * offset[i])
            q[a_] += s
            for c in range(a_ + 1):
                s = 0.0
                for i in range(n_m):
                    s += T[i, a_] * (s2[i] * T[i, c])
                P[a_, c] += s
                if c != a_:
                    P[c, a_] += s
    trace = 0.0
    for i in range(nz):
        trace += P[i, i]
    bound = (trace + nz * weight) / (lowest + weight)
    for i in range(nz):
        P[i, i] += weight
    if not bound <= CONDITION_LIMIT:
        return _failed(NEEDS_SVD)
    L = P.copy()
    if not _cholesky(L):
        return _failed(NEEDS_SVD)
    half = np.empty(nz)
    z_free = np.empty(nz)
    _forward(L, q, half)
    _backward(L, half, z_free)
    for i in range(nz):
        z_free[i] = -z_free[i]
    # ---- the last active set, else the unconstrained optimum
    z = np.empty(nz)
    code = NEEDS_QP
    has_guess = active.shape[0] == 0 or active[0] >= 0
    found = np.empty(m, dtype=np.int64)
    found_side = np.empty(m, dtype=np.int64)
    n_found = 0
    if has_guess and _hot_start(L, z_free, C, lower, upper, active, side, z):
        code = HOT
    else:
        value = np.empty(m)
        _matvec(C, z_free, value)
        if _holds(value, lower, upper):
            for i in range(nz):
                z[i] = z_free[i]
            code = FREE_FORGET if has_guess else FREE
        else:
            n_found = _search(
                L,
                z_free,
                C,
                lower,
                upper,
                active,
                side,
                has_guess,
                z,
                found,
                found_side,
            )
            if n_found >= 0:
                code = SEARCHED
    if code < 0:
        return _failed(code)
    total = 0.0
    for i in range(nz):
        total += z[i] * z[i]
    if not math.isfinite(total):
        return _failed(NOT_FINITE)
    # ---- per block: largest excess, wrong-sign bounds
    excess = np.empty(nb)
    flags = np.zeros(nb)
    n_active = 0
    tolerance, active_tolerance = params[P_SOLUTION_TOL], params[P_ACTIVE_TOL]
    for blk in range(nb):
        worst = -np.inf
        for r in range(starts[blk], starts[blk + 1]):
            s = 0.0
            for c in range(nz):
                s += C[r, c] * z[c]
            e = max(s - upper[r], lower[r] - s)
            if e > worst:
                worst = e
            if not (upper_raw[r] >= 0.0 and lower_raw[r] <= 0.0):
                flags[blk] = 1.0  # as given: a joint damper past its limit
        if worst > tolerance:
            return _failed(BROKEN)
        excess[blk] = worst
        if worst > -active_tolerance:
            n_active += 1
    # ---- alpha_s (least_squares.largest_fraction_within from 0 to z_free)
    alpha = 1.0
    if n_active > 0 and m > 0:
        lo_max, up_min = -np.inf, np.inf
        for r in range(m):
            lo_max = max(lo_max, lower[r])
            up_min = min(up_min, upper[r])
        if up_min < -1e-9 or lo_max > 1e-9:
            alpha = 0.0
        else:
            limit = np.inf
            for r in range(m):
                s = 0.0
                for c in range(nz):
                    s += C[r, c] * z_free[c]
                if s > 1e-15:
                    limit = min(limit, upper[r] / s)
                elif s < -1e-15:
                    limit = min(limit, lower[r] / s)
            alpha = min(max(limit, 0.0), 1.0)
    # ---- task residuals |J_i u - b_i| (unweighted), on u or u_dot
    n_tasks = task_starts.shape[0] - 1
    norms = np.empty(n_tasks)
    for i in range(n_tasks):
        s = 0.0
        for r in range(task_starts[i], task_starts[i + 1]):
            e = -b[r]
            for c in range(nu):
                e += J[r, c] * z[c]
            s += e * e
        norms[i] = math.sqrt(s)
    torque = empty
    if torque_level:
        torque = np.empty(n_m)
        for i in range(n_m):
            s = offset[i]
            for c in range(nz):
                s += T[i, c] * z[c]
            torque[i] = s
    return (
        code,
        z,
        excess,
        flags,
        norms,
        alpha,
        torque,
        n_active,
        found,
        found_side,
        n_found,
    )


# The entry point: few arguments and no arrays returned (a numba call costs
# ~0.1 us per argument and ~0.2 us per array it returns).
_F2 = types.Array(types.float64, 2, "C", readonly=True)  # writeable ones convert
_F1 = types.Array(types.float64, 1, "C", readonly=True)
_I1 = types.Array(types.int64, 1, "C", readonly=True)
_W1 = types.Array(types.float64, 1, "C")
SIGNATURE = (_F2, _F2, _F1, _I1, _F1, _F2, _F2, _F1, _F1, _F2, _W1, _W1, _W1, _W1)


@njit(cache=True, inline="always")  # (see _weighted_tick)
def _packed_tick(
    J: np.ndarray,
    C_raw: np.ndarray,
    floats: np.ndarray,
    ints: np.ndarray,
    u: np.ndarray,
    M_star: np.ndarray,
    A_bar: np.ndarray,
    n_bar: np.ndarray,
    torque_weight: np.ndarray,
    N: np.ndarray,
    z_out: np.ndarray,
    torque_out: np.ndarray,
    u_next_out: np.ndarray,
    out: np.ndarray,
) -> tuple[int, float, int]:  # pragma: no cover
    """:func:`_weighted_tick` on packed arguments.

    Args:
        J: Stacked task rows on u, shape (k, nu).
        C_raw: The constraints' rows as given (see :func:`_weighted_tick`).
        floats: ``[b (k), sqrt_w (k), lower_raw (m), upper_raw (m), params]``.
        ints: ``[n_blocks, n_tasks, task_starts, kinds, starts, a, active (a),
            side (a)]``; ``a = 1, active = side = [-1]`` for no active set.
        u: The state's reduced velocity, shape (nu,).
        M_star: Torque level, else (0, 0) (see :func:`_weighted_tick`).
        A_bar: Torque level, else (0, 0).
        n_bar: Torque level, else (0,).
        torque_weight: Torque level, else (0,).
        N: Torque level, over-actuated base: a basis of ker M_bar, else (0, 0).
        z_out: Receives z, shape (nz,) (nu + the columns of N).
        torque_out: Receives the torques, shape (n_m,) ((0,) at velocity level).
        u_next_out: Torque level: receives u + dt u_dot, shape (nu,) (the command's u);
            (0,) at velocity level.
        out: Receives ``[excess (n_blocks), flags (n_blocks), norms (n_tasks),
            a, rows found active (m slots), their sides (m slots)]`` (a and
            the rows: ``SEARCHED`` only).

    Returns:
        (code, alpha_s, active key); z_out, torque_out, u_next_out and out are
        written when code >= 0. Torques that are not finite give
        ``NOT_FINITE`` (the reference path says why). The key has bit i set
        when block i has an active row (0: none; -1: some, with more than
        :data:`MASK_BLOCKS` blocks).
    """
    k = J.shape[0]
    m = C_raw.shape[0]
    nb, n_tasks = ints[0], ints[1]
    o = 2
    task_starts = ints[o : o + n_tasks + 1]
    o += n_tasks + 1
    kinds = ints[o : o + nb]
    o += nb
    starts = ints[o : o + nb + 1]
    o += nb + 1
    a = ints[o]
    o += 1
    active = ints[o : o + a]
    side = ints[o + a : o + 2 * a]
    b = floats[0:k]
    sqrt_w = floats[k : 2 * k]
    lower_raw = floats[2 * k : 2 * k + m]
    upper_raw = floats[2 * k + m : 2 * k + 2 * m]
    params = floats[2 * k + 2 * m :]
    result = _weighted_tick(
        J,
        b,
        sqrt_w,
        task_starts,
        C_raw,
        lower_raw,
        upper_raw,
        kinds,
        starts,
        u,
        M_star,
        A_bar,
        n_bar,
        torque_weight,
        N,
        params,
        active,
        side,
    )
    code, z, excess, flags, norms, alpha, torque, n_active = result[:8]
    found, found_side, n_found = result[8], result[9], result[10]
    if code >= 0 and torque.shape[0]:
        total = 0.0
        for i in range(torque.shape[0]):
            total += torque[i] * torque[i]
        if not math.isfinite(total):  # as numpy's dot of the torques would say
            return NOT_FINITE, 1.0, 0
        dt = params[P_DT]
        for i in range(u_next_out.shape[0]):
            u_next_out[i] = u[i] + dt * z[i]
    if code >= 0:
        for i in range(z.shape[0]):
            z_out[i] = z[i]
        for i in range(torque.shape[0]):
            torque_out[i] = torque[i]
        for i in range(nb):
            out[i] = excess[i]
            out[nb + i] = flags[i]
        o = 2 * nb
        for i in range(n_tasks):
            out[o + i] = norms[i]
        o += n_tasks
        out[o] = n_found
        for i in range(n_found):
            out[o + 1 + i] = found[i]
            out[o + 1 + m + i] = found_side[i]
    key = 0  # the blocks with an active row: a bit each (up to MASK_BLOCKS), or -1
    if code >= 0 and n_active > 0:
        if nb <= MASK_BLOCKS:
            active_tolerance = params[P_ACTIVE_TOL]
            for i in range(nb):
                if excess[i] > -active_tolerance:
                    key |= 1 << i
        else:
            key = -1
    return code, alpha, key


@njit(SIGNATURE, cache=True)  # compiled (or loaded from the cache) on import
def weighted_tick(
    J: np.ndarray,
    C_raw: np.ndarray,
    floats: np.ndarray,
    ints: np.ndarray,
    u: np.ndarray,
    M_star: np.ndarray,
    A_bar: np.ndarray,
    n_bar: np.ndarray,
    torque_weight: np.ndarray,
    N: np.ndarray,
    z_out: np.ndarray,
    torque_out: np.ndarray,
    u_next_out: np.ndarray,
    out: np.ndarray,
) -> tuple[int, float, int]:  # pragma: no cover
    """:func:`_weighted_tick` on packed arguments (see :func:`_packed_tick`)."""
    return _packed_tick(
        J, C_raw, floats, ints, u, M_star, A_bar, n_bar, torque_weight, N, z_out,
        torque_out, u_next_out, out,
    )  # fmt: skip


_W2 = types.Array(types.float64, 2, "C")
_R1 = types.Array(types.float64, 1, "C", readonly=True)
REDUCED_SIGNATURE = (
    _F2, _F2, _F1, _I1, _F1, _F1, _F2, _W2, _R1, _F2, _I1, _W2, _F1, _F2, _W1, _W1,
    _W1, _W1,
)  # fmt: skip


@njit(REDUCED_SIGNATURE, cache=True)  # compiled (or loaded from the cache) on import
def weighted_reduced_tick(
    J: np.ndarray,
    C_raw: np.ndarray,
    floats: np.ndarray,
    ints: np.ndarray,
    q: np.ndarray,
    u: np.ndarray,
    M_star: np.ndarray,
    A: np.ndarray,
    bias: np.ndarray,
    S: np.ndarray,
    columns: np.ndarray,
    reduced: np.ndarray,
    torque_weight: np.ndarray,
    N: np.ndarray,
    z_out: np.ndarray,
    torque_out: np.ndarray,
    u_next_out: np.ndarray,
    out: np.ndarray,
) -> tuple[int, float, int]:  # pragma: no cover
    r""":func:`weighted_tick` at torque level from CRBA and RNEA (S constant).

    First checks that q and u are finite (:math:`q^Tq + u^Tu`, as the
    controller's steady tick does: ``NOT_FINITE_STATE`` and nothing written
    if not), then reduces the dynamics into ``reduced``
    (:func:`wbc.model._dynamics_kernel.reduce_terms`: A made symmetric,
    :math:`[\bar A; \bar n]`, eq. 25), then the tick on them.

    Args:
        J: See :func:`weighted_tick`.
        C_raw: See :func:`weighted_tick`.
        floats: See :func:`weighted_tick`.
        ints: See :func:`weighted_tick`.
        q: Configuration, shape (nq,).
        u: Reduced velocity, shape (nu,).
        M_star: :math:`\bar M^{-1}`, shape (n_m, nu).
        A: CRBA's inertia matrix, shape (nv, nv) (made symmetric).
        bias: RNEA's :math:`C v + g` (:math:`\dot S u = 0`), shape (nv,).
        S: S, constant, shape (nv, nu).
        columns: S's pattern (:func:`wbc.model._dynamics_kernel.pattern`).
        reduced: Receives :math:`[\bar A; \bar n]`, shape (nu + 1, nu).
        torque_weight: W, shape (n_m,).
        N: A basis of ker M_bar, or (0, 0).
        z_out: See :func:`weighted_tick`.
        torque_out: See :func:`weighted_tick`.
        u_next_out: See :func:`weighted_tick`.
        out: See :func:`weighted_tick`.
    """
    total = 0.0
    for i in range(q.shape[0]):
        total += q[i] * q[i]
    for i in range(u.shape[0]):
        total += u[i] * u[i]
    if not math.isfinite(total):
        return NOT_FINITE_STATE, 1.0, 0
    _reduce(A, bias, S, columns, reduced)
    nu = S.shape[1]
    return _packed_tick(
        J, C_raw, floats, ints, u, M_star, reduced[:nu], reduced[nu], torque_weight,
        N, z_out, torque_out, u_next_out, out,
    )  # fmt: skip


@njit((_F2, _F2, _F1, _I1, _F1, _W1, _W1), cache=True)
def weighted_velocity_tick(
    J: np.ndarray,
    C_raw: np.ndarray,
    floats: np.ndarray,
    ints: np.ndarray,
    u: np.ndarray,
    z_out: np.ndarray,
    out: np.ndarray,
) -> tuple[int, float, int]:  # pragma: no cover
    """:func:`weighted_tick` at velocity level: no torque arguments (6 fewer)."""
    none2 = np.zeros((0, 0))
    none1 = np.zeros(0)
    return weighted_tick(
        J, C_raw, floats, ints, u, none2, none2, none1, none1, none2, z_out, none1,
        none1, out,
    )  # fmt: skip
