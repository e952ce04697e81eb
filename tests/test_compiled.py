"""The compiled entry point of a one-signature kernel (wbc._compiled)."""

import numpy as np
from numba import njit, types

from wbc._compiled import entry_point

_F1 = types.Array(types.float64, 1, "C")


@njit((_F1, _F1), cache=False)
def _scaled_sum(x, out):  # pragma: no cover - compiled
    s = 0.0
    for i in range(x.shape[0]):
        out[i] = 2.0 * x[i]
        s += x[i]
    return s


@njit(cache=False)
def _lazy(x):  # pragma: no cover - compiled
    return x + 1.0


def test_one_signature_gives_its_compiled_function():
    run = entry_point(_scaled_sum)
    assert run is not _scaled_sum  # past the dispatcher
    x = np.arange(5.0)
    out = np.zeros(5)
    assert run(x, out) == 10.0
    np.testing.assert_array_equal(out, 2.0 * x)


def test_other_dispatchers_are_kept():
    assert entry_point(_lazy) is _lazy  # no signature compiled yet
    _lazy(1.0)
    _lazy(np.ones(2))
    assert entry_point(_lazy) is _lazy  # two signatures
    assert entry_point(len) is len  # not a numba dispatcher
