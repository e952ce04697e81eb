"""Compiled bounds of the common limits, written in place (for steady ticks).

:func:`damper_bounds` gives a :class:`~wbc.constraints.JointPositionLimit`'s
velocity damper (see its module docstring) in one call,
with the same operations as its numpy method, so the same bits. Compiled (or
loaded from numba's on-disk cache) on import.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

_R1 = types.Array(types.float64, 1, "C", readonly=True)  # writeable ones convert
_I1 = types.Array(types.int64, 1, "C", readonly=True)
_W1 = types.Array(types.float64, 1, "C")


@njit((_R1, _I1, _R1, _R1, types.float64, _W1, _W1), cache=True)
def damper_bounds(
    q: np.ndarray,
    q_index: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    gain: float,
    lower_out: np.ndarray,
    upper_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":math:`-k(q - q_{min}) \le u_m \le k(q_{max} - q)`, in place.

    Args:
        q: Configuration, shape (nq,).
        q_index: The limited joints' entries of q (joints with nq = 1), (n,).
        lower: :math:`q_{min}` (margin included) [rad or m], (n,).
        upper: :math:`q_{max}` (margin included) [rad or m], (n,).
        gain: k [1/s].
        lower_out: Receives the lower bounds [rad/s or m/s], (n,).
        upper_out: Receives the upper bounds [rad/s or m/s], (n,).
    """
    negative = -gain
    for i in range(q_index.shape[0]):
        x = q[q_index[i]]
        lower_out[i] = negative * (x - lower[i])
        upper_out[i] = gain * (upper[i] - x)
