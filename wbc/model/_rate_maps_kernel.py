r"""S(q) and Ṡ of a steered platform in one compiled call (numba).

:func:`fill` is :meth:`wbc.model.platform.Platform.flat_rate_maps` (eq. 9–13:
the entries of Σ, of the spin map :math:`-J_2^{-1}J_1\Sigma` and of the castor
map :math:`-C_{2oc}^{-1}C_{1oc}\Sigma`, and their time derivatives) writing
straight into S and Ṡ: the same operations in the same order, so the same
floats (tested against it). The Python version takes 4–12 µs and its numpy
glue in :class:`~wbc.model.robot.MobileManipulator` as much again; this one
about a microsecond.

The platform's constants are packed once (:func:`pack`, from the Python
version's own constants) into a float array and an int header.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, types

if TYPE_CHECKING:
    from wbc.model.platform import Platform

# header: sizes and offsets into the float constants
H_N_STEERED, H_SIGMA_KIND, H_IDENTITY, H_N_WHEELS, H_N_CASTORS, H_N_COLUMNS = range(6)
H_STEERED, H_SIGMA, H_WHEELS, H_CASTORS = range(6, 10)
N_HEADER = 10
SIGMA_CONSTANT, SIGMA_ROTATING, SIGMA_PAIR = 0, 1, 2  # types (3,0)/(2,0), (2,1), else
WHEEL = 7  # floats per wheel: steering index, ell, J2, has J1, J1 (3)
CASTOR = 3  # floats per castor: steering index, ell, offset d


def pack(platform: Platform) -> tuple[np.ndarray, np.ndarray]:
    """The constants of ``platform.flat_rate_maps`` as (floats, header), read-only."""
    floats: list[float] = []
    header = [0] * N_HEADER
    header[H_N_STEERED] = len(platform._flat_steered)
    header[H_STEERED] = len(floats)
    for alpha, beta0 in platform._flat_steered:
        floats += (alpha, beta0)
    header[H_SIGMA] = len(floats)
    if platform._flat_sigma is not None:
        header[H_SIGMA_KIND] = SIGMA_CONSTANT
        header[H_N_COLUMNS] = len(platform._flat_sigma)
        for column in platform._flat_sigma:
            floats += tuple(column)
    elif platform._flat_b is not None:
        header[H_SIGMA_KIND] = SIGMA_ROTATING
        header[H_N_COLUMNS] = 2
        k, psi0, col1 = platform._flat_b
        floats += (float(k), psi0, *col1)
    else:
        assert platform._flat_pair is not None
        header[H_SIGMA_KIND] = SIGMA_PAIR
        header[H_N_COLUMNS] = 1
        for k, ell, constant in platform._flat_pair:
            floats += (float(k), ell, *constant)
        floats.append(platform._sigma_scale)
    header[H_IDENTITY] = int(platform._flat_identity)
    header[H_N_WHEELS] = len(platform._flat_wheels)
    header[H_WHEELS] = len(floats)
    for k, ell, J2, j1 in platform._flat_wheels:
        floats += (float(k), ell, J2, 0.0 if j1 is None else 1.0)
        floats += (0.0, 0.0, 0.0) if j1 is None else tuple(j1)
    header[H_N_CASTORS] = len(platform._flat_castors)
    header[H_CASTORS] = len(floats)
    for k, ell, d in platform._flat_castors:
        floats += (float(k), ell, d)
    out = np.array(floats, dtype=float), np.array(header, dtype=np.int64)
    for array in out:
        array.setflags(write=False)
    return out


@njit(cache=True)
def _entry(
    x: float, y: float, z: float, cols: np.ndarray, j: int, divisor: float
) -> float:  # pragma: no cover
    """-(x Σ_0j + y Σ_1j + z Σ_2j) / divisor, in the Python version's order."""
    return -(x * cols[j, 0] + y * cols[j, 1] + z * cols[j, 2]) / divisor


@njit(cache=True)
def _d_entry(
    x: float,
    y: float,
    z: float,
    dx: float,
    dy: float,
    dz: float,
    cols: np.ndarray,
    dcols: np.ndarray,
    j: int,
    divisor: float,
) -> float:  # pragma: no cover
    """The derivative of :func:`_entry` when Σ moves too."""
    return (
        -(
            (dx * cols[j, 0] + dy * cols[j, 1] + dz * cols[j, 2])
            + (x * dcols[j, 0] + y * dcols[j, 1] + z * dcols[j, 2])
        )
        / divisor
    )


@njit(cache=True)
def _write_row(
    x: float,
    y: float,
    z: float,
    dx: float,
    dy: float,
    dz: float,
    divisor: float,
    identity: bool,
    values: bool,
    derive: bool,
    moving: bool,
    cols: np.ndarray,
    dcols: np.ndarray,
    index: np.ndarray,
    e: int,
    S: np.ndarray,
    S_dot: np.ndarray,
) -> int:  # pragma: no cover
    """One wheel's row of the spin or castor map (and its rate) from entry e.

    Returns the next entry.
    """
    if identity:  # Σ = I
        if values:
            S[index[e]] = -x / divisor
            S[index[e + 1]] = -y / divisor
            S[index[e + 2]] = -z / divisor
        if derive:
            S_dot[index[e]] = -dx / divisor
            S_dot[index[e + 1]] = -dy / divisor
            S_dot[index[e + 2]] = -dz / divisor
        return e + 3
    for j in range(cols.shape[0]):
        if values:
            S[index[e]] = _entry(x, y, z, cols, j, divisor)
        if derive:
            S_dot[index[e]] = (
                _d_entry(x, y, z, dx, dy, dz, cols, dcols, j, divisor)
                if moving
                else _entry(dx, dy, dz, cols, j, divisor)
            )
        e += 1
    return e


_F1 = types.Array(types.float64, 1, "C", readonly=True)
_I1 = types.Array(types.int64, 1, "C", readonly=True)
_P1 = types.Array(types.intp, 1, "C", readonly=True)
_W1 = types.Array(types.float64, 1, "C")
SIGNATURE = types.void(_F1, _F1, _F1, _I1, _P1, _W1, _W1)


@njit(SIGNATURE, cache=True)  # compiled (or loaded from the cache) on import
def fill(
    steering: np.ndarray,
    rates: np.ndarray,
    floats: np.ndarray,
    header: np.ndarray,
    index: np.ndarray,
    S: np.ndarray,
    S_dot: np.ndarray,
) -> None:  # pragma: no cover
    """Write the entries of S (if S has entries) and of Ṡ (if rates has).

    Args:
        steering: Steering-joint angles [rad], shape (N_st,).
        rates: Their rates [rad/s], shape (N_st,), or (0,) for S alone.
        floats: The constants of :func:`pack`.
        header: Its header.
        index: Where the entries go in S flattened (row-major), in the order
            of ``flat_rate_maps``.
        S: S flattened (its other entries are left as they are), or (0,).
        S_dot: Ṡ flattened (likewise), or (0,) for S alone.
    """
    n_steered = header[H_N_STEERED]
    derive = rates.shape[0] > 0 and S_dot.shape[0] > 0
    values = S.shape[0] > 0
    trig = np.empty((n_steered, 4))  # cos psi, sin psi, cos beta, sin beta
    o = header[H_STEERED]
    for k in range(n_steered):
        beta = floats[o + 2 * k + 1] + steering[k]
        psi = floats[o + 2 * k] + beta
        trig[k, 0] = math.cos(psi)
        trig[k, 1] = math.sin(psi)
        trig[k, 2] = math.cos(beta)
        trig[k, 3] = math.sin(beta)
    # ---- Σ and its derivative (by columns)
    n_cols = header[H_N_COLUMNS]
    cols = np.zeros((n_cols, 3))
    dcols = np.zeros((n_cols, 3))
    moving = False  # Σ depends on the steering
    kind = header[H_SIGMA_KIND]
    o = header[H_SIGMA]
    if kind == SIGMA_CONSTANT:
        for j in range(n_cols):
            for r in range(3):
                cols[j, r] = floats[o + 3 * j + r]
    elif kind == SIGMA_ROTATING:  # (sin psi_b, -cos psi_b, 0), (p_y, -p_x, 1)
        k = int(floats[o])
        psi_b = floats[o + 1] + steering[k]
        s, c = math.sin(psi_b), math.cos(psi_b)
        cols[0, 0], cols[0, 1], cols[0, 2] = s, -c, 0.0
        for r in range(3):
            cols[1, r] = floats[o + 2 + r]
        if derive:
            moving = True
            rho = rates[k]
            dcols[0, 0], dcols[0, 1], dcols[0, 2] = rho * c, rho * s, 0.0
    else:  # (c_a x c_b) / scale
        rows = np.zeros((2, 3))
        drows = np.zeros((2, 3))
        for i in range(2):
            p = o + 5 * i
            k = int(floats[p])
            if k < 0:
                for r in range(3):
                    rows[i, r] = floats[p + 2 + r]
                continue
            ell = floats[p + 1]
            c, s, cb, sb = trig[k, 0], trig[k, 1], trig[k, 2], trig[k, 3]
            rows[i, 0], rows[i, 1], rows[i, 2] = c, s, ell * sb
            if derive:
                rho = rates[k]
                drows[i, 0] = -rho * s
                drows[i, 1] = rho * c
                drows[i, 2] = rho * (ell * cb)
        scale = floats[o + 10]
        a0, a1, a2 = rows[0, 0], rows[0, 1], rows[0, 2]
        b0, b1, b2 = rows[1, 0], rows[1, 1], rows[1, 2]
        cols[0, 0] = (a1 * b2 - a2 * b1) / scale
        cols[0, 1] = (a2 * b0 - a0 * b2) / scale
        cols[0, 2] = (a0 * b1 - a1 * b0) / scale
        if derive:
            moving = True
            da0, da1, da2 = drows[0, 0], drows[0, 1], drows[0, 2]
            db0, db1, db2 = drows[1, 0], drows[1, 1], drows[1, 2]
            dcols[0, 0] = ((da1 * b2 + a1 * db2) - (da2 * b1 + a2 * db1)) / scale
            dcols[0, 1] = ((da2 * b0 + a2 * db0) - (da0 * b2 + a0 * db2)) / scale
            dcols[0, 2] = ((da0 * b1 + a0 * db1) - (da1 * b0 + a1 * db0)) / scale
    e = 0  # the next entry
    for r in range(3):  # Σ, row-major
        for j in range(n_cols):
            if values:
                S[index[e]] = cols[j, r]
            if derive:
                S_dot[index[e]] = dcols[j, r] if moving else 0.0
            e += 1
    identity = header[H_IDENTITY] != 0
    # ---- spin map: -J1 Σ / J2
    o = header[H_WHEELS]
    for w in range(header[H_N_WHEELS]):
        p = o + WHEEL * w
        k = int(floats[p])
        ell, J2 = floats[p + 1], floats[p + 2]
        steered = floats[p + 3] == 0.0  # no constant J1: it turns with beta_k
        c = s = cb = sb = 0.0
        if steered:
            c, s, cb, sb = trig[k, 0], trig[k, 1], trig[k, 2], trig[k, 3]
            x, y, z = -s, c, ell * cb
        else:
            x, y, z = floats[p + 4], floats[p + 5], floats[p + 6]
        dx = dy = dz = 0.0
        if derive and steered:
            rho = rates[k]
            dx, dy, dz = -rho * c, -rho * s, -rho * (ell * sb)
        e = _write_row(
            x,
            y,
            z,
            dx,
            dy,
            dz,
            J2,
            identity,
            values,
            derive,
            moving,
            cols,
            dcols,
            index,
            e,
            S,
            S_dot,
        )
    # ---- castor map: -C1oc Σ / C2oc
    o = header[H_CASTORS]
    for w in range(header[H_N_CASTORS]):
        p = o + CASTOR * w
        k = int(floats[p])
        ell, d = floats[p + 1], floats[p + 2]
        c, s, cb, sb = trig[k, 0], trig[k, 1], trig[k, 2], trig[k, 3]
        x, y, z = c, s, d + ell * sb
        dx = dy = dz = 0.0
        if derive:
            rho = rates[k]
            dx, dy, dz = -rho * s, rho * c, rho * (ell * cb)
        e = _write_row(
            x,
            y,
            z,
            dx,
            dy,
            dz,
            d,
            identity,
            values,
            derive,
            moving,
            cols,
            dcols,
            index,
            e,
            S,
            S_dot,
        )


_W2 = types.Array(types.float64, 2, "C")
PARTIALS_SIGNATURE = types.void(_F1, _F1, _I1, _P1, _W2)


@njit(PARTIALS_SIGNATURE, cache=True)  # compiled (or loaded from the cache) on import
def fill_partials(
    steering: np.ndarray,
    floats: np.ndarray,
    header: np.ndarray,
    index: np.ndarray,
    partials: np.ndarray,
) -> None:  # pragma: no cover
    r"""Row k: :math:`\partial S/\partial\beta_k` flattened, for every steering joint k.

    :func:`fill` of Ṡ with the rates :math:`e_k`, one k after the other (the
    same floats as calling it once per k).

    Args:
        steering: Steering-joint angles [rad], shape (N_st,).
        floats: The constants of :func:`pack`.
        header: Its header.
        index: As in :func:`fill`.
        partials: Output, shape (N_st, nv * nu): the entries at ``index``
            are written, the others left as they are.
    """
    n_steered = steering.shape[0]
    unit = np.zeros(n_steered)
    no_values = np.zeros(0)
    for k in range(n_steered):
        unit[k] = 1.0
        fill(steering, unit, floats, header, index, no_values, partials[k])
        unit[k] = 0.0
