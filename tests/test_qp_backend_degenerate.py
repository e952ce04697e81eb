"""QPBackend at degenerate vertices: dependent active rows of very different norms.

At torque and velocity level a motor's velocity bound and its acceleration
bound (rows M_i and M_i/dt, norms ~1 and ~1e3) can be reached together: the
active rows are then dependent, their KKT matrix singular. The backend must
still return the exact optimum (every row held in its own units, not only
to the solver's tolerance on unit rows), the same in every process, and hot
start from it on the next tick.
"""

from pathlib import Path

import numpy as np
import pytest
import qpsolvers

from wbc.controllers.qp_backend import QPBackend, independent_rows


def degenerate_problem(rng, n=12, k=5):
    """min 1/2|x - a|^2 with x_i <= 1 reached by k coordinates, each bound thrice.

    Rows per bounded coordinate i: x_i <= 1, s x_i <= s (s ~ 1e3, as an
    acceleration row M_i/dt), and x_i + x_j <= 2 with the next bounded j;
    the optimum is x_i = 1 on the bounded coordinates and a elsewhere.
    """
    a = rng.uniform(-0.5, 0.5, n)
    bounded = rng.choice(n, k, replace=False)
    a[bounded] = rng.uniform(1.5, 3.0, k)
    rows, upper = [], []
    for idx, i in enumerate(bounded):
        s = rng.uniform(500.0, 3000.0)
        e = np.zeros(n)
        e[i] = 1.0
        rows += [e, s * e]
        upper += [1.0, s]
        j = bounded[(idx + 1) % k]
        pair = e.copy()
        pair[j] = 1.0
        rows.append(pair)
        upper.append(2.0)
    # some inactive two-sided rows
    extra = rng.normal(size=(8, n))
    C = np.vstack([np.array(rows), extra])
    upper = np.concatenate([upper, np.full(8, 50.0)])
    lower = np.concatenate([np.full(3 * k, -np.inf), np.full(8, -50.0)])
    x_opt = a.copy()
    x_opt[bounded] = 1.0
    P = np.eye(n)
    return P, -a, C, lower, upper, x_opt


@pytest.mark.skipif("daqp" not in qpsolvers.available_solvers, reason="no daqp")
def test_degenerate_vertex_gives_the_exact_optimum_and_a_hot_start(rng):
    backend = QPBackend("proxqp")
    for trial in range(10):
        P, q, C, lower, upper, x_opt = degenerate_problem(rng)
        key = ("degenerate", trial)
        x = backend.solve_bounds(P, q, C, lower, upper, key)
        np.testing.assert_allclose(x, x_opt, atol=1e-12)
        value = C @ x
        # in the rows' own units (norms up to 3e3), not only on unit rows
        assert np.all(value <= upper + 1e-9) and np.all(value >= lower - 1e-9)
        hot = backend.hot_starts
        y = backend.solve_bounds(P, q, C, lower, upper, key)
        assert backend.hot_starts == hot + 1  # the active set was kept
        np.testing.assert_array_equal(x, y)


def test_independent_rows_spans_the_same_space(rng):
    for _ in range(20):
        base = rng.normal(size=(4, 9))
        mix = rng.normal(size=(7, 4))
        C = np.vstack([base, mix @ base])  # rank 4, 11 rows
        C /= np.linalg.norm(C, axis=1)[:, None]
        order = rng.permutation(C.shape[0])
        keep = independent_rows(C[order])
        assert keep.shape[0] == 4
        kept = C[order][keep]
        assert np.linalg.matrix_rank(kept) == 4
        # the first row in the order is always kept (greedy, in order)
        assert keep[0] == 0


PR2_CASE = Path(__file__).parent / "data" / "pr2_weighted_velocity_degenerate.npz"


@pytest.mark.skipif("daqp" not in qpsolvers.available_solvers, reason="no daqp")
def test_pr2_soak_tick_that_used_to_brake_is_solved():
    """The weighted QP of a PR2 soak tick (seed 42, velocity level, tick 19585).

    15 rows active at the optimum, rank 12 (velocity and acceleration bounds
    of the same caster motors, row norms up to 2e3): proxqp's point, refined
    before by polish only, exceeded an acceleration row by 1.5e-6 rad/s^2,
    the controller braked ("proxqp returned a point violating
    'motor_acceleration_limit'").
    """
    data = np.load(PR2_CASE)
    P, q, C = data["P"], data["q"], data["C"]
    lower, upper = data["lower"], data["upper"]
    x = QPBackend("proxqp").solve_bounds(P, q, C, lower, upper, "weighted")
    value = C @ x
    assert np.all(value <= upper + 1e-9) and np.all(value >= lower - 1e-9)
    # the optimum: daqp (independent dual active set) on the same QP
    up, low = np.isfinite(upper), np.isfinite(lower)
    G = np.concatenate([C[up], -C[low]])
    h = np.concatenate([upper[up], -lower[low]])
    norms = np.linalg.norm(G, axis=1)
    problem = qpsolvers.Problem(P, q, G / norms[:, None], h / norms)
    reference = qpsolvers.solve_problem(problem, solver="daqp", primal_tol=1e-12).x

    def cost(z):
        return 0.5 * z @ P @ z + q @ z

    assert abs(cost(x) - cost(reference)) <= 1e-9 * (1.0 + abs(cost(reference)))
    np.testing.assert_allclose(x, reference, atol=1e-7)
