"""relax_constraints leaves the relaxed rows a common point of some width."""

from types import SimpleNamespace

import numpy as np

from wbc.controllers.least_squares import RELAXATION_MARGIN, relax_constraints
from wbc.controllers.qp_backend import QPBackend


def owner(name, relaxable, priority=0):
    return SimpleNamespace(name=name, relaxable=relaxable, priority=priority)


def test_relaxed_rows_keep_a_common_point_of_some_width(rng):
    for _ in range(10):
        n = 4
        direction = rng.normal(size=n)
        direction /= np.linalg.norm(direction)
        scale = rng.uniform(1e-2, 30.0)  # row norms as the limits rows (1e-2 to 30)
        top = rng.uniform(-1.0, 1.0)
        gap = rng.uniform(0.1, 30.0)  # the soft row asks for this much more
        G = [direction[None, :], -scale * direction[None, :]]
        h = [np.array([top]), np.array([-scale * (top + gap)])]
        relaxation = relax_constraints(
            QPBackend("proxqp"),
            [owner("hard", False), owner("soft", True)],
            G,
            h,
            n,
        )
        slack = scale * gap  # the least slack of the soft row, in its units
        assert abs(relaxation.relaxed["soft"] - slack) <= 1e-6 * slack
        # width of {d^T x <= top, -scale d^T x <= relaxed bound} along d
        lowest = -relaxation.h[1][0] / scale
        width = top - lowest
        assert width >= 0.5 * RELAXATION_MARGIN * gap
        assert width <= 1e-6 * gap + 1e-8  # still the least relaxation, nearly
        np.testing.assert_array_equal(relaxation.h[0], h[0])  # hard: untouched
