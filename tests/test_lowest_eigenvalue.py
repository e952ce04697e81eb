"""The compiled smallest eigenvalue (``_kernel_linalg.lowest_eigenvalue``).

Against LAPACK's ``eigvalsh`` on matrices built from known spectra: well and
badly conditioned, clustered at the bottom, singular, indefinite, and one
whose smallest eigenvector is orthogonal to the iteration's start (the
certificate must catch the larger eigenvalue it settles on).
"""

import numpy as np
import pytest

from wbc.controllers._kernel_linalg import lowest_eigenvalue


def lowest(G: np.ndarray) -> float:
    m = G.shape[0]
    return lowest_eigenvalue(G, np.empty((m, m)), np.empty(m), np.empty(m))


def with_spectrum(values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Q diag(values) Q^T for a random orthogonal Q, made exactly symmetric."""
    Q, _ = np.linalg.qr(rng.normal(size=(len(values), len(values))))
    G = (Q * values) @ Q.T
    return 0.5 * (G + G.T)


@pytest.mark.parametrize("m", [1, 2, 5, 10, 18, 30])
def test_agrees_with_lapack_on_random_spectra(m, rng):
    for _ in range(200):
        values = np.sort(10.0 ** rng.uniform(-8, 1, size=m))
        G = with_spectrum(values, rng)
        expected = np.linalg.eigvalsh(G)[0]
        # to rounding: both are accurate to ~eps |G| in absolute terms
        tolerance = 1e-12 * abs(expected) + 50 * np.finfo(float).eps * values[-1]
        assert abs(lowest(G) - expected) <= tolerance, (values[:3], expected)


def test_a_cluster_at_the_bottom(rng):
    # the iteration then settles slowly: the value lies within the cluster
    # (its width is how far the smallest can be from the others)
    for gap in (1e-3, 1e-6, 1e-9, 1e-12, 0.0):
        values = np.array([1e-3, 1e-3 * (1 + gap), 1e-3 * (1 + 2 * gap), 0.5, 2.0])
        G = with_spectrum(values, rng)
        expected = np.linalg.eigvalsh(G)[0]
        found = lowest(G)
        rounding = 1e-12 * expected
        assert expected - rounding <= found <= values[2] + rounding, gap
        if gap >= 1e-3:  # a clear gap: to rounding
            assert abs(found - expected) <= rounding, gap


def test_a_start_orthogonal_to_the_smallest_eigenvector():
    # eigenvalue 3 along the start, 1 across it: inverse iteration stays on 3
    # (up to rounding), which the certificate must refuse
    start = np.array([1.0, 1.0 + 1.0 / 3.0])  # the iteration's, for m = 2
    v_small = np.array([start[1], -start[0]]) / np.linalg.norm(start)
    v_large = start / np.linalg.norm(start)
    G = 1.0 * np.outer(v_small, v_small) + 3.0 * np.outer(v_large, v_large)
    G = 0.5 * (G + G.T)
    assert lowest(G) == pytest.approx(1.0, rel=1e-12)


def test_singular_indefinite_and_empty(rng):
    values = np.array([0.0, 1e-3, 1.0, 4.0])
    G = with_spectrum(values, rng)
    assert abs(lowest(G) - np.linalg.eigvalsh(G)[0]) <= 1e-14
    values = np.array([-0.5, 1e-3, 1.0, 4.0])
    G = with_spectrum(values, rng)
    assert lowest(G) == pytest.approx(-0.5, rel=1e-12)
    assert lowest(np.zeros((0, 0))) == np.inf
