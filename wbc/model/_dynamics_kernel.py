r"""The inertia's projection of eq. (24)–(25) in one compiled call (numba).

:func:`project` takes pinocchio's CRBA result and writes :math:`A`
(symmetric) and :math:`\bar A = S^TAS` (symmetrised): what
:func:`wbc.model.dynamics.reduced_dynamics` does with numpy (``np.where``,
two matrix products, a sum with the transpose), without its temporaries and
its numpy calls of ~0.5–1 µs each. :func:`reduce_terms` adds
:math:`\bar n = S^Tb` to the same call (a product of BLAS, ~0.4 µs, may add
in another order: last bits differ).

S is sparse: most of its columns (the arm joints', the centred steering
joints') are unit vectors, and the others have a few entries that may be
non-zero, fixed per robot (:func:`pattern`). The sums run over those
entries in increasing row order, each product added with one rounding
(``fastmath={"contract"}`` makes ``s += a * b`` a fused multiply-add), as a
BLAS product does on a machine with FMA when it adds in that order; a unit
column's entries are copies (a product by 1 and a sum with zeros are exact
in any order).
"""

from __future__ import annotations

import numpy as np
from numba import njit, types


def pattern(S_template: np.ndarray, flat_maps: np.ndarray) -> np.ndarray:
    """S's possibly non-zero entries by column, for :func:`project`, read-only.

    Args:
        S_template: S's constant entries, shape (nv, nu).
        flat_maps: The indices (row-major, flattened) of its entries that
            depend on the steering (the rate maps'); may be empty.

    Returns:
        ``[unit_0, ..., unit_{nu-1}, start_0, ..., start_nu, rows...]``:
        ``unit_j`` is the row of column j's only entry if that entry is a
        constant 1, else -1; column j's rows (increasing) are
        ``rows[start_j:start_{j+1}]``.
    """
    nv, nu = S_template.shape
    steered = np.zeros(nv * nu, dtype=bool)
    steered[np.asarray(flat_maps, dtype=np.intp)] = True
    steered = steered.reshape(nv, nu)
    mask = (S_template != 0.0) | steered
    units, starts, rows = [], [0], []
    for j in range(nu):
        found = [int(k) for k in np.flatnonzero(mask[:, j])]
        unit = len(found) == 1 and not steered[found[0], j]
        units.append(found[0] if unit and S_template[found[0], j] == 1.0 else -1)
        rows.extend(found)
        starts.append(len(rows))
    out = np.array(units + starts + rows, dtype=np.int64)
    out.setflags(write=False)
    return out


_R2 = types.Array(types.float64, 2, "C", readonly=True)  # writeable ones convert
_W2 = types.Array(types.float64, 2, "C")
_I1 = types.Array(types.int64, 1, "C", readonly=True)
SIGNATURE = types.void(_W2, _R2, _I1, _W2)


@njit(SIGNATURE, cache=True, fastmath={"contract"})  # compiled (or loaded) on import
def project(
    A: np.ndarray,
    S: np.ndarray,
    columns: np.ndarray,
    A_bar: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""A made symmetric and :math:`\bar A = (X + X^T)/2`, :math:`X = S^TAS` (eq. 25).

    Args:
        A: CRBA's inertia matrix, shape (nv, nv): its upper triangle is
            read, its strictly lower one overwritten with the transpose.
        S: S(q), shape (nv, nu).
        columns: S's possibly non-zero entries (:func:`pattern`).
        A_bar: Output, shape (nu, nu).
    """
    nv = A.shape[0]
    nu = S.shape[1]
    for i in range(1, nv):
        for j in range(i):
            A[i, j] = A[j, i]
    o = 2 * nu + 1  # rows of column j: columns[o + start_j : o + start_j+1]
    AS = np.empty((nv, nu))  # A S, the columns that are not unit vectors
    for j in range(nu):
        if columns[j] >= 0:
            continue
        lo, hi = o + columns[nu + j], o + columns[nu + j + 1]
        for i in range(nv):
            s = 0.0
            for p in range(lo, hi):
                k = columns[p]
                s += A[i, k] * S[k, j]
            AS[i, j] = s
    for i in range(nu):
        unit_i = columns[i]
        lo_i, hi_i = o + columns[nu + i], o + columns[nu + i + 1]
        for j in range(i, nu):
            unit_j = columns[j]
            if unit_i >= 0 and unit_j >= 0:
                value = A[unit_i, unit_j] + 0.0  # (a + 0) as the sums: -0 -> 0
            elif unit_i >= 0:  # X_ij = (AS)_{k_i j} = X_ji: the same products
                value = AS[unit_i, j] + 0.0
            elif unit_j >= 0:
                value = AS[unit_j, i] + 0.0
            else:
                lo_j, hi_j = o + columns[nu + j], o + columns[nu + j + 1]
                x_ij = 0.0
                for p in range(lo_i, hi_i):
                    k = columns[p]
                    x_ij += S[k, i] * AS[k, j]
                x_ji = 0.0
                for p in range(lo_j, hi_j):
                    k = columns[p]
                    x_ji += S[k, j] * AS[k, i]
                value = (x_ij + x_ji) * 0.5
            A_bar[i, j] = value
            A_bar[j, i] = value


@njit(types.void(_W2), cache=True)  # compiled (or loaded from the cache) on import
def mirror_upper(A: np.ndarray) -> None:  # pragma: no cover - compiled
    """The strictly lower triangle of A (n, n) overwritten with the upper one's."""
    n = A.shape[0]
    for i in range(1, n):
        for j in range(i):
            A[i, j] = A[j, i]


@njit(types.void(_W2), cache=True)  # compiled (or loaded from the cache) on import
def symmetrise(X: np.ndarray) -> None:  # pragma: no cover - compiled
    r""":math:`X \leftarrow (X + X^T)/2` in place, as numpy's ``X += X.T; X *= 0.5``.

    The same floats: :math:`x_{ij} + x_{ji}` is the same sum both ways, and
    on the diagonal :math:`(x + x)/2 = x`.
    """
    n = X.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            value = (X[i, j] + X[j, i]) * 0.5
            X[i, j] = value
            X[j, i] = value


_R1 = types.Array(types.float64, 1, "C", readonly=True)


@njit(
    types.void(_W2, _R1, _R2, _I1, _W2), cache=True, fastmath={"contract"}
)  # compiled (or loaded from the cache) on import
def reduce_terms(
    A: np.ndarray,
    bias: np.ndarray,
    S: np.ndarray,
    columns: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":func:`project` and :math:`\bar n = S^T b` (eq. 25) in one call.

    n̄'s sums run over S's pattern in increasing row order, each product
    added with one rounding (a unit column's entry is a copy): numpy's BLAS
    product may add in another order (other last bits).

    Args:
        A: CRBA's inertia matrix, shape (nv, nv), made symmetric in place.
        bias: RNEA's :math:`A\dot S u + C v + g`, shape (nv,).
        S: S(q), shape (nv, nu).
        columns: S's possibly non-zero entries (:func:`pattern`).
        out: Output, shape (nu + 1, nu): Ā in rows 0..nu-1, n̄ in row nu.
    """
    nu = S.shape[1]
    project(A, S, columns, out[:nu])
    o = 2 * nu + 1
    for j in range(nu):
        unit = columns[j]
        if unit >= 0:
            out[nu, j] = bias[unit] + 0.0
            continue
        s = 0.0
        for p in range(o + columns[nu + j], o + columns[nu + j + 1]):
            k = columns[p]
            s += S[k, j] * bias[k]
        out[nu, j] = s
