r"""Compiled point Jacobian of :class:`wbc.tasks.obstacle.DistanceModel`.

:func:`point_jacobian_rows` writes the linear Jacobian of a point fixed on a
robot frame, :math:`J_p = J_v - [r]_\times J_\omega` with :math:`r = p - o`
(:math:`v_p = v + \omega \times r`), with the products and differences of
``J[:3] - np.cross(p - o, J[3:].T).T`` one element at a time: IEEE products
and differences in the same order (no fused multiply-add: numba does not
contract without ``fastmath``), so the same floats. The gradient
:math:`J_p^T n` stays numpy's (BLAS) product. Compiled (or loaded from numba's
on-disk cache) on import.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

_R2 = types.Array(types.float64, 2, "C", readonly=True)  # writeable ones convert
_R1 = types.Array(types.float64, 1, "C", readonly=True)
_W2 = types.Array(types.float64, 2, "C")


@njit(types.void(_R2, _R1, _R1, _W2), cache=True)
def point_jacobian_rows(
    J: np.ndarray, p: np.ndarray, o: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    r"""``out`` (3, nv) = :math:`J_v - [p - o]_\times J_\omega`.

    Args:
        J: The frame's Jacobian on v, (6, nv), rows [linear; angular],
            LOCAL_WORLD_ALIGNED (origin ``o``, world axes).
        p: The point (world) [m], (3,).
        o: The frame's origin (world) [m], (3,).
        out: The point's linear Jacobian (world axes), (3, nv), written.
    """
    r0 = p[0] - o[0]
    r1 = p[1] - o[1]
    r2 = p[2] - o[2]
    for j in range(J.shape[1]):
        w0 = J[3, j]
        w1 = J[4, j]
        w2 = J[5, j]
        out[0, j] = J[0, j] - (r1 * w2 - r2 * w1)  # np.cross's cp0 = a1 b2 - a2 b1
        out[1, j] = J[1, j] - (r2 * w0 - r0 * w2)  # cp1 = a2 b0 - a0 b2
        out[2, j] = J[2, j] - (r0 * w1 - r1 * w0)  # cp2 = a0 b1 - a1 b0
