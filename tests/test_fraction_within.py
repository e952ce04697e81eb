"""``least_squares.largest_fraction_within`` (alpha_s of the QP controllers).

Its compiled form against the definition (the largest alpha in [0, 1] with
l <= alpha C e <= u: alpha e holds, a little more breaks a row) and against
the numpy form it falls back on (NaN, arrays of other types).
"""

import numpy as np
import pytest

from wbc.controllers import least_squares
from wbc.controllers.least_squares import largest_fraction_within


def problem(rng: np.random.Generator, m: int, n: int):  # type: ignore[no-untyped-def]
    C = rng.normal(size=(m, n))
    lower = -rng.uniform(0.0, 2.0, size=m)
    upper = rng.uniform(0.0, 2.0, size=m)
    upper[rng.random(m) < 0.2] = np.inf  # rows bounded on one side
    end = rng.normal(size=n) * 10.0 ** rng.uniform(-2, 1)
    return C, lower, upper, end


@pytest.mark.parametrize("m, n", [(1, 1), (3, 10), (20, 10), (40, 25)])
def test_the_largest_fraction_that_holds(m, n, rng):
    for _ in range(300):
        C, lower, upper, end = problem(rng, m, n)
        alpha = largest_fraction_within(C, lower, upper, end)
        assert 0.0 <= alpha <= 1.0
        value = C @ (alpha * end)
        slack = 1e-12 * (1.0 + np.abs(value))
        assert np.all(value <= upper + slack) and np.all(value >= lower - slack)
        if alpha < 1.0:  # a little more breaks a row
            more = C @ ((alpha * (1 + 1e-9) + 1e-12) * end)
            assert np.any(more > upper) or np.any(more < lower)
        reference = least_squares._largest_fraction_within(C, lower, upper, end)
        assert alpha == pytest.approx(reference, rel=1e-12, abs=1e-15)


def test_zero_outside_and_empty_rows(rng):
    C, lower, upper, end = problem(rng, 5, 4)
    upper[2] = -1e-6  # 0 itself breaks it: alpha 0
    assert largest_fraction_within(C, lower, upper, end) == 0.0
    lower[2], upper[2] = 1e-6, 1.0
    assert largest_fraction_within(C, lower, upper, end) == 0.0
    empty = np.zeros((0, 4))
    assert largest_fraction_within(empty, np.zeros(0), np.zeros(0), end) == 1.0
    # e moves no row: nothing limits it
    C, lower, upper, end = problem(rng, 5, 4)
    assert largest_fraction_within(C, lower, upper, np.zeros(4)) == 1.0


def test_nan_and_other_arrays_take_numpy(rng, monkeypatch):
    calls = []
    numpy_form = least_squares._largest_fraction_within

    def counted(*args):  # type: ignore[no-untyped-def]
        calls.append(1)
        return numpy_form(*args)

    monkeypatch.setattr(least_squares, "_largest_fraction_within", counted)
    C, lower, upper, end = problem(rng, 6, 5)
    expected = numpy_form(C, lower, upper, end)
    assert largest_fraction_within(C, lower, upper, end) == pytest.approx(expected)
    assert not calls  # compiled
    strided = np.asfortranarray(C)  # another layout: numpy's, the same value
    assert largest_fraction_within(strided, lower, upper, end) == pytest.approx(
        expected
    )
    assert len(calls) == 1
    with_nan = end.copy()
    with_nan[1] = np.nan
    got = largest_fraction_within(C, lower, upper, with_nan)
    assert len(calls) == 2
    assert got == numpy_form(C, lower, upper, with_nan) or np.isnan(got)
