r"""The torque distribution of a steered base, block by block, compiled.

:math:`\bar M` (nu, n_m) maps the motor torques to the reduced forces
(eq. 25). Over-actuated, the controllers need its weighted inverse
:math:`\bar M^\star = W^{-1}\bar M^T(\bar M W^{-1}\bar M^T)^{-1}` and a basis
N of its kernel (:func:`wbc.controllers.formulation.weighted_inverse`,
:func:`~wbc.controllers.formulation.null_space`). On a steered base
:math:`\bar M` changes every tick, but its structure does not: a u
coordinate and a motor each for the arm and steering joints, the platform's
coordinates and its drive motors together
(:func:`wbc.controllers.formulation.actuation_blocks`). :func:`blocked_actuation`
computes both on those blocks: a single entry is inverted, a block's Gram
matrix goes through a Cholesky factorisation and its kernel through an SVD
(pr2: a 3 × 8 block instead of a 20 × 25 matrix).
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

from wbc.controllers._kernel_linalg import backward, cholesky, forward

_R2 = types.Array(types.float64, 2, "C", readonly=True)
_R1 = types.Array(types.float64, 1, "C", readonly=True)
_I1 = types.Array(types.int64, 1, "C", readonly=True)
_W2 = types.Array(types.float64, 2, "C")

NULL_TOLERANCE = 1e-10  # = formulation.null_space's default (checked by a test)


@njit(
    types.int64(_R2, _R1, _I1, _I1, _I1, _I1, _I1, _I1, types.boolean, _W2, _W2),
    cache=True,
    error_model="numpy",  # a zero weight gives inf, not an exception
)
def blocked_actuation(
    M_bar: np.ndarray,
    weight: np.ndarray,
    unit_rows: np.ndarray,
    unit_columns: np.ndarray,
    block_rows: np.ndarray,
    row_starts: np.ndarray,
    block_columns: np.ndarray,
    column_starts: np.ndarray,
    with_null: bool,
    M_star: np.ndarray,
    N: np.ndarray,
) -> int:  # pragma: no cover - compiled
    r""":math:`\bar M^\star` and N of a block-structured :math:`\bar M`, in place.

    Args:
        M_bar: :math:`\bar M`, shape (nu, n_m), zero outside the blocks.
        weight: W > 0, shape (n_m,).
        unit_rows: The single-entry blocks' u coordinate, shape (n1,).
        unit_columns: Their motor, shape (n1,).
        block_rows: The larger blocks' u coordinates, block after block;
            block b's are ``block_rows[row_starts[b]:row_starts[b + 1]]``.
        row_starts: Shape (n_blocks + 1,).
        block_columns: Their motors, likewise.
        column_starts: Shape (n_blocks + 1,).
        with_null: Also N (else N is not touched).
        M_star: Receives :math:`\bar M^\star`, shape (n_m, nu).
        N: Receives an orthonormal basis of :math:`\ker\bar M` (the blocks'
            kernels, block after block), shape (n_m, n_m - nu) (full rank).

    Returns:
        The number of kernel directions (n_m - rank, as ``null_space`` decides
        the rank: singular values above 1e-10 max(1, largest)); -1 if a
        single entry or a block's Gram matrix is (near) singular: the caller
        then takes the dense computation.
    """
    nu, n_m = M_bar.shape
    for i in range(n_m):
        for j in range(nu):
            M_star[i, j] = 0.0
    largest = 0.0
    for k in range(unit_rows.shape[0]):
        entry = M_bar[unit_rows[k], unit_columns[k]]
        if entry == 0.0:
            return -1
        M_star[unit_columns[k], unit_rows[k]] = 1.0 / entry
        largest = max(largest, abs(entry))
    n_blocks = row_starts.shape[0] - 1
    for b in range(n_blocks):
        rows = block_rows[row_starts[b] : row_starts[b + 1]]
        columns = block_columns[column_starts[b] : column_starts[b + 1]]
        r, c = rows.shape[0], columns.shape[0]
        B = np.empty((r, c))
        for i in range(r):
            for j in range(c):
                B[i, j] = M_bar[rows[i], columns[j]]
        # G = B W^-1 B^T (r, r), its Cholesky factor L; M*_b = W^-1 B^T G^-1
        G = np.zeros((r, r))
        for i in range(r):
            for j in range(i + 1):
                s = 0.0
                for k in range(c):
                    s += B[i, k] * B[j, k] / weight[columns[k]]
                G[i, j] = s
        if not cholesky(G):  # in place: G's lower triangle becomes L
            return -1
        x = np.empty(r)
        column = np.empty(r)
        for k in range(c):  # column k of G^-1 B: L L^T x = B[:, k]
            for i in range(r):
                column[i] = B[i, k]
            forward(G, column, x)
            backward(G, x, x)
            w = weight[columns[k]]
            for i in range(r):
                M_star[columns[k], rows[i]] = x[i] / w
    if not with_null:
        return n_m - nu
    # the kernel: each block's SVD; the rank relative to the largest of all
    svds = []
    for b in range(n_blocks):
        rows = block_rows[row_starts[b] : row_starts[b + 1]]
        columns = block_columns[column_starts[b] : column_starts[b + 1]]
        B = np.empty((rows.shape[0], columns.shape[0]))
        for i in range(rows.shape[0]):
            for j in range(columns.shape[0]):
                B[i, j] = M_bar[rows[i], columns[j]]
        _, sigma, Vt = np.linalg.svd(B, full_matrices=True)
        if sigma.shape[0]:
            largest = max(largest, sigma[0])
        svds.append((sigma, Vt))
    tolerance = NULL_TOLERANCE * max(1.0, largest)
    for k in range(unit_rows.shape[0]):
        if not abs(M_bar[unit_rows[k], unit_columns[k]]) > tolerance:
            return -1
    found = 0
    for b in range(n_blocks):
        columns = block_columns[column_starts[b] : column_starts[b + 1]]
        sigma, Vt = svds[b]
        rank = 0
        for s in sigma:
            if s > tolerance:
                rank += 1
        for j in range(rank, columns.shape[0]):
            if found >= N.shape[1]:
                return found + 1  # more than expected: the caller's rank check
            for i in range(n_m):
                N[i, found] = 0.0
            for i in range(columns.shape[0]):
                N[columns[i], found] = Vt[j, i]
            found += 1
    return found
