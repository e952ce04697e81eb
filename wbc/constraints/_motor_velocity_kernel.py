r"""MotorVelocityLimit's rows on a steered base in one compiled call (numba).

:func:`rows` writes what :meth:`MotorVelocityLimit.compute_bounds` stacks
with numpy when M depends on q: the motor rows with their bounds tightened
by the drift, the driven castors' pivot rows (computed in Python, copied
here) and the end-of-tick rows. Element by element the same operations as
the numpy version (a product, a sum, ``np.minimum``/``np.maximum`` against
0, which return their second argument on a tie), so the same floats; no
fused multiply-add (numba's default). The numpy version costs ~10 µs of
calls (fancy indexing, six ufuncs per block, ``vstack``, ``concatenate``);
this one about a microsecond.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types


def pack(
    motor_v_index: np.ndarray,
    moving: np.ndarray,
    moving_v: np.ndarray,
    n_castors: int,
    rate_max: np.ndarray,
    moving_rate: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The constant indices and ratings of :func:`rows`, read-only.

    Returns:
        ``ints = [n_motors, n_castors, n_moving, motor_v_index, moving,
        moving_v]`` and ``floats = [rate_max, moving_rate]``.
    """
    ints = np.concatenate(
        [[len(motor_v_index), n_castors, len(moving)], motor_v_index, moving, moving_v]
    ).astype(np.int64)
    floats = np.concatenate([rate_max, moving_rate]).astype(float)
    for array in (ints, floats):
        array.setflags(write=False)
    return ints, floats


_R1 = types.Array(types.float64, 1, "C", readonly=True)  # writeable ones convert
_R2 = types.Array(types.float64, 2, "C", readonly=True)
_W2 = types.Array(types.float64, 2, "C")
_I1 = types.Array(types.int64, 1, "C", readonly=True)
SIGNATURE = types.void(_R2, _R2, _R2, _R1, _I1, _R1, types.float64, _R2, _W2, _W2)


@njit(cache=True)
def _minimum(a: float, b: float) -> float:  # pragma: no cover - compiled
    """``np.minimum(a, b)``: NaN if a is, b on a tie."""
    return a if (a < b or a != a) else b


@njit(cache=True)
def _maximum(a: float, b: float) -> float:  # pragma: no cover - compiled
    """``np.maximum(a, b)``: NaN if a is, b on a tie."""
    return a if (a > b or a != a) else b


@njit(SIGNATURE, cache=True)  # compiled (or loaded from the cache) on import
def rows(
    M: np.ndarray,
    P: np.ndarray,
    J: np.ndarray,
    drift: np.ndarray,
    ints: np.ndarray,
    floats: np.ndarray,
    dt: float,
    pivot: np.ndarray,
    C: np.ndarray,
    bounds: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""The stacked rows C and their bounds ``[lower; upper]`` (see compute_bounds).

    Args:
        M: The motor rate map, shape (n_motors, nu).
        P: The pivot rows, shape (n_castors, nu).
        J: The drift Jacobian, shape (nv, nu) (not read without moving rows).
        drift: :math:`\dot S u`, shape (nv,) [rad/s²].
        ints: From :func:`pack`.
        floats: From :func:`pack`.
        dt: Tick length [s], > 0.
        pivot: The pivot rows' bounds [lower; upper], shape (2, n_castors).
        C: Output, shape (n_motors + n_castors + n_moving, nu), or (0, nu)
            for the motor rows' bounds alone.
        bounds: Output, [lower; upper], shape (2, rows of C or n_motors).
    """
    n_m, n_c, n_e = ints[0], ints[1], ints[2]
    nu = M.shape[1]
    o_v = 3  # motor_v_index
    o_moving = o_v + n_m
    o_moving_v = o_moving + n_e
    if C.shape[0] == 0:  # the motor rows' bounds alone (C is M)
        n_c = n_e = 0
    for i in range(n_m):  # motor rows: tightened on the side the rates drift to
        if n_c or n_e:
            for j in range(nu):
                C[i, j] = M[i, j]
        c = floats[i]
        d = dt * drift[ints[o_v + i]]
        bounds[0, i] = _minimum(-c - _minimum(d, 0.0), 0.0)
        bounds[1, i] = _maximum(c - _maximum(d, 0.0), 0.0)
    for k in range(n_c):  # pivot rows, as computed
        r = n_m + k
        for j in range(nu):
            C[r, j] = P[k, j]
        bounds[0, r] = pivot[0, k]
        bounds[1, r] = pivot[1, k]
    for k in range(n_e):  # end-of-tick rows: (M + dt J_m) u+ - delta
        r = n_m + n_c + k
        row = ints[o_moving + k]
        v_row = ints[o_moving_v + k]
        for j in range(nu):
            C[r, j] = M[row, j] + dt * J[v_row, j]
        c = floats[n_m + k]
        delta = dt * drift[v_row]
        bounds[0, r] = _minimum(delta - c, 0.0)
        bounds[1, r] = _maximum(delta + c, 0.0)
