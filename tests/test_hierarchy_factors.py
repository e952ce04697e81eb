"""The hierarchy's small factorisations (numba): QR of active rows, ridge, polish.

Checked against their definitions: :math:`C_w s_p = d` with s_p the
least-norm point and an orthonormal kernel basis; the ridge regression's
normal equations; the polish's optimum on its active rows (KKT conditions
solved by numpy), and its independence of rounding noise in the directions
its cost does not see.
"""

import numpy as np
import pytest

from wbc.controllers import _hierarchy_kernel as hk


@pytest.mark.parametrize("shape", [(1, 10), (2, 7), (3, 10), (4, 6)])
def test_rows_qr_gives_the_least_norm_point_and_the_kernel(rng, shape):
    k, n = shape
    for _ in range(20):
        C = rng.normal(size=shape) * rng.uniform(0.1, 100.0, (k, 1))
        d = rng.normal(size=k)
        s_p, Q = np.empty(n), np.empty((n, n))
        assert hk._rows_qr(C, d, s_p, Q)
        np.testing.assert_allclose(Q.T @ Q, np.eye(n), atol=1e-14)
        np.testing.assert_allclose(C @ Q[:, k:], 0.0, atol=1e-12 * np.abs(C).max())
        np.testing.assert_allclose(C @ s_p, d, atol=1e-12 * (1 + np.abs(d).max()))
        np.testing.assert_allclose(s_p, np.linalg.pinv(C) @ d, atol=1e-12)


def test_rows_qr_declines_dependent_rows_and_square_ones(rng):
    C = rng.normal(size=(2, 6))
    C = np.vstack([C, C[0] + 1e-9 * rng.normal(size=6)])  # nearly dependent
    s_p, Q = np.empty(6), np.empty((6, 6))
    assert not hk._rows_qr(C, np.zeros(3), s_p, Q)
    assert not hk._rows_qr(rng.normal(size=(6, 6)), np.zeros(6), s_p, Q)
    bad = rng.normal(size=(2, 6))
    bad[0, 0] = np.nan
    assert not hk._rows_qr(bad, np.zeros(2), s_p, Q)


@pytest.mark.parametrize("shape", [(3, 9), (3, 2), (8, 6), (1, 4)])
def test_ridge_solves_its_normal_equations(rng, shape):
    m, t = shape
    for _ in range(20):
        B, e = rng.normal(size=shape), rng.normal(size=m)
        mu = 10.0 ** rng.uniform(-12, -1)
        delta = np.empty(t)
        U, s, Vt = np.linalg.svd(B, full_matrices=False)  # stable for any mu
        expected = Vt.T @ (s / (s * s + mu) * (U.T @ e))
        if hk._ridge(B, e, mu, delta):
            np.testing.assert_allclose(delta, expected, rtol=1e-10, atol=1e-12)
        else:  # declined only for a badly conditioned Gram matrix
            s = np.linalg.svd(B, compute_uv=False)  # G's eigenvalues: s^2 + mu
            # (the bound tr(G) |L^-1|_F^2 is at most g^2 = 64 times cond(G))
            assert (s[0] ** 2 + mu) / (s[-1] ** 2 + mu) > hk.CLEAR_CONDITION / 100


def test_ridge_declines_a_rank_deficient_b(rng):
    B = np.outer(rng.normal(size=3), rng.normal(size=5))  # rank 1
    assert not hk._ridge(B, rng.normal(size=3), 1e-12, np.empty(5))


def polish_problem(rng, n=8, m=3, p=6, rank=None):
    """Rows C (p, n) with the first two active at s; a level A (m, n) of some rank."""
    C = rng.normal(size=(p, n))
    s = rng.normal(size=n)
    value = C @ s
    upper = value + rng.uniform(1e3, 2e3, p)  # far: the optimum keeps them
    lower = value - rng.uniform(1e3, 2e3, p)
    upper[0] = value[0]  # active at the upper bound
    lower[1] = value[1]  # active at the lower bound
    A = rng.normal(size=(m, n))
    if rank is not None:
        A = rng.normal(size=(m, rank)) @ rng.normal(size=(rank, n))
    r, c = rng.normal(size=m), s + 1e-3 * rng.normal(size=n)
    return C, lower, upper, A, r, c, s


def kkt_optimum(C_w, d, A, r, c, s, w, hold2):
    r"""min |A x - r|^2 + w|x - c|^2 + hold2 |N^T(x - s)|^2 s.t. C_w x = d (KKT)."""
    n = A.shape[1]
    _, sigma, Vt = np.linalg.svd(C_w)
    N = Vt[C_w.shape[0] :].T
    H = A.T @ A + w * np.eye(n) + hold2 * N @ N.T
    g = A.T @ r + w * c + hold2 * N @ N.T @ s
    K = np.block([[H, C_w.T], [C_w, np.zeros((C_w.shape[0],) * 2)]])
    return np.linalg.solve(K, np.concatenate([g, d]))[:n]


def test_polish_reaches_the_optimum_on_its_active_rows(rng):
    hits = 0
    for _ in range(40):
        C, lower, upper, A, r, c, s = polish_problem(rng)
        w, hold2 = 1e-6, 1e-8
        out = np.empty(s.shape[0])
        if not hk.polish(C, lower, upper, A, r, c, s, w, hold2, out):
            continue  # another active row, or no gain: s stands
        hits += 1
        expected = kkt_optimum(
            C[:2], np.array([upper[0], lower[1]]), A, r, c, s, w, hold2
        )
        np.testing.assert_allclose(out, expected, atol=1e-9)
    assert hits >= 20


def test_polish_ignores_rounding_noise_where_its_cost_sees_nothing(rng):
    """A of rank 1 plus noise at rounding level: the same point to 1e-12.

    Without the cut of rounding-level singular values, the noise (1e-16)
    divided by w ~ 1e-12 moved the point by ~1e-4 along directions the
    level cannot see.
    """
    worst = 0.0
    for _ in range(20):
        C, lower, upper, A, r, c, s = polish_problem(rng, rank=1)
        w, hold2 = 1e-12, 1e-11
        out = np.empty(s.shape[0])
        noisy = A + 1e-16 * np.abs(A).max() * rng.normal(size=A.shape)
        out2 = np.empty(s.shape[0])
        first = hk.polish(C, lower, upper, A, r, c, s, w, hold2, out)
        second = hk.polish(C, lower, upper, noisy, r, c, s, w, hold2, out2)
        assert first == second
        if first:
            worst = max(worst, float(np.abs(out - out2).max()))
    assert worst <= 1e-10


def test_jacobi_eigh_diagonalises_a_symmetric_matrix(rng):
    for g in (1, 2, 3, 6, 8):
        M = rng.normal(size=(g, g))
        G = M @ M.T + 1e-3 * np.eye(g)
        W, lam = np.empty((g, g)), np.empty(g)
        assert hk._jacobi_eigh(G.copy(), W, lam)
        np.testing.assert_allclose(W.T @ W, np.eye(g), atol=1e-14)
        np.testing.assert_allclose(W.T @ G @ W, np.diag(lam), atol=1e-13 * lam[0])
        assert np.all(np.diff(lam) <= 0.0)  # descending
        np.testing.assert_allclose(lam, np.linalg.eigvalsh(G)[::-1], rtol=1e-12)


@pytest.mark.parametrize("shape", [(3, 10), (3, 7), (1, 5), (8, 6), (6, 6)])
def test_gram_svd_is_an_svd(rng, shape):
    m, n = shape
    k = min(m, n)
    for _ in range(10):
        # singular values within a factor 10: the Gram path applies
        U0 = np.linalg.qr(rng.normal(size=(m, m)))[0]
        V0 = np.linalg.qr(rng.normal(size=(n, n)))[0]
        s0 = np.sort(rng.uniform(0.1, 1.0, k))[::-1]
        A = U0[:, :k] @ np.diag(s0) @ V0[:, :k].T
        U, sigma, Vt = np.empty((m, m)), np.empty(k), np.empty((n, n))
        assert hk._gram_svd(A, U, sigma, Vt)
        np.testing.assert_allclose(sigma, s0, rtol=1e-12)
        np.testing.assert_allclose(Vt @ Vt.T, np.eye(n), atol=1e-12)
        np.testing.assert_allclose(U[:, :k].T @ U[:, :k], np.eye(k), atol=1e-12)
        np.testing.assert_allclose(U[:, :k] * sigma @ Vt[:k], A, atol=1e-13)
        np.testing.assert_allclose(A @ Vt[k:].T, 0.0, atol=1e-13)  # the kernel


def test_gram_svd_of_rows_with_exact_zeros(rng):
    """The base orientation rows of a planar base: roll and pitch exactly zero."""
    A = np.zeros((3, 7))
    A[2] = rng.normal(size=7)
    U, sigma, Vt = np.empty((3, 3)), np.empty(3), np.empty((7, 7))
    assert hk._gram_svd(A, U, sigma, Vt)
    np.testing.assert_allclose(sigma, [np.linalg.norm(A[2]), 0.0, 0.0], rtol=1e-14)
    np.testing.assert_allclose(U.T @ U, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(Vt @ Vt.T, np.eye(7), atol=1e-14)
    np.testing.assert_allclose(U * sigma @ Vt[:3], A, atol=1e-14)
    np.testing.assert_allclose(A @ Vt[1:].T, 0.0, atol=1e-14)  # ker A: 6 columns


def test_gram_svd_declines_rank_deficient_and_ill_conditioned_rows(rng):
    U, sigma, Vt = np.empty((3, 3)), np.empty(3), np.empty((7, 7))
    A = rng.normal(size=(3, 7))
    A[1] = 2.0 * A[0]  # dependent rows, not zero ones
    assert not hk._gram_svd(A, U, sigma, Vt)
    A = rng.normal(size=(3, 7))
    A[2] = A[0] + 1e-3 * rng.normal(size=7)  # condition ~1e3: Gram ~1e6
    assert not hk._gram_svd(A, U, sigma, Vt)
    A[0, 0] = np.nan
    assert not hk._gram_svd(A, U, sigma, Vt)
