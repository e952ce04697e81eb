r"""Compiled rows of the common tasks, written in place (the controllers' steady ticks).

:func:`position_rows` gives a world-position :class:`~wbc.tasks.FrameTask`'s
velocity-level rows (eq. 16–18) in one call: :math:`\bar J = J_{1:3} S` and
:math:`\dot p_{ref} - K (p - p_d)`, from pinocchio's frame Jacobian and the
frame's position. The same operations as the task's numpy methods, in the
order of a plain dot product (the last bit of :math:`\bar J` may differ from
numpy's BLAS). Compiled (or loaded from numba's on-disk cache) on import.
"""

from __future__ import annotations

import cmath

import numpy as np
from numba import njit, types

_R2 = types.Array(types.float64, 2, "C", readonly=True)  # writeable ones convert
_R1 = types.Array(types.float64, 1, "C", readonly=True)
_W2 = types.Array(types.float64, 2, "C")
_W1 = types.Array(types.float64, 1, "C")
# pinocchio's data.J (world-frame joint Jacobian columns): a live column-major view
_JW = types.Array(types.float64, 2, "F", readonly=True)
_S1 = types.Array(types.int64, 1, "C", readonly=True)


@njit(cache=True)
def _frame_position(
    R_i: np.ndarray, t_i: np.ndarray, t_p: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    r"""A frame's position in the world [m]: :math:`t_i + R_i t_p`, (3,).

    :math:`{}^oM_f = {}^oM_i\,{}^iM_f` (the parent joint's placement
    ``data.oMi``, the frame's constant placement): the translation as
    ``pin.updateFramePlacement`` computes it, in Eigen's order (rows 0 and 1
    as one two-double packet, row 2 as its scalar tail), so the same floats.
    """
    for i in range(2):
        out[i] = t_i[i] + (
            (R_i[i, 0] * t_p[0] + R_i[i, 1] * t_p[1]) + R_i[i, 2] * t_p[2]
        )
    out[2] = t_i[2] + (R_i[2, 0] * t_p[0] + (R_i[2, 1] * t_p[1] + R_i[2, 2] * t_p[2]))


@njit(cache=True)
def _frame_rotation(
    R_i: np.ndarray, R_p: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    r"""A frame's orientation in the world, :math:`R_i R_p`, in Eigen's order."""
    for j in range(3):
        for i in range(2):
            out[i, j] = (R_i[i, 0] * R_p[0, j] + R_i[i, 1] * R_p[1, j]) + R_i[
                i, 2
            ] * R_p[2, j]
        out[2, j] = R_i[2, 0] * R_p[0, j] + (
            R_i[2, 1] * R_p[1, j] + R_i[2, 2] * R_p[2, j]
        )


@njit(cache=True)
def _frame_jacobian(
    J_world: np.ndarray, support: np.ndarray, p: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    r"""The frame Jacobian on v in LOCAL_WORLD_ALIGNED at point p, (6, nv).

    From the world-frame joint Jacobian columns (``computeJointJacobians``'s
    ``data.J``: spatial axes at the world origin) of the frame's support:
    linear :math:`v_o + \omega \times p`, angular :math:`\omega`; zero
    elsewhere. The same operations as ``pin.getFrameJacobian``'s (its floats).
    """
    for i in range(6):
        for c in range(out.shape[1]):
            out[i, c] = 0.0
    for k in range(support.shape[0]):
        c = support[k]
        wx, wy, wz = J_world[3, c], J_world[4, c], J_world[5, c]
        out[0, c] = J_world[0, c] + (wy * p[2] - wz * p[1])
        out[1, c] = J_world[1, c] + (wz * p[0] - wx * p[2])
        out[2, c] = J_world[2, c] + (wx * p[1] - wy * p[0])
        out[3, c] = wx
        out[4, c] = wy
        out[5, c] = wz


@njit(cache=True)
def _classical_drift(
    J_world: np.ndarray,
    support: np.ndarray,
    ends: np.ndarray,
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""The frame's classical acceleration at :math:`\dot u = 0`, [a_p; α], (6,).

    :math:`\ddot q = a = \dot S u`: the spatial acceleration (world axes, at
    the origin) :math:`A = \sum_i (V_i \times S_i) v_i + S_i a_i`, with
    :math:`S_i` a support column of ``data.J`` and :math:`V_i` the spatial
    velocity of the body its joint moves (the joints' motion subspaces are
    constant in their child frames, and their bias :math:`c_J` is zero:
    revolute, prismatic, planar, free-flyer, spherical joints); then
    :math:`a_p = a_o + \alpha \times p + \omega \times v_p`,
    :math:`v_p = v_o + \omega \times p`. As
    ``pin.getFrameClassicalAcceleration`` (LOCAL_WORLD_ALIGNED) after a
    second-order ``forwardKinematics``, to rounding (~1e-15 relative).

    Args:
        J_world: ``data.J``, (6, nv).
        support: The frame's support columns, in tree order, (n,).
        ends: Per support column, one past the last column of its joint
            (within ``support``), (n,).
        p: The frame's position [m], (3,).
        v: Joint velocity, (nv,).
        a: Joint acceleration at :math:`\dot u = 0`, :math:`\dot S u`, (nv,).
        out: Receives [a_p (m/s²); α (rad/s²)], world axes.
    """
    # V = [v_o; w]: the spatial velocity of the bodies so far; A the acceleration
    vx = vy = vz = wx = wy = wz = 0.0
    ax = ay = az = bx = by = bz = 0.0  # A = [a_o; alpha]
    n = support.shape[0]
    k = 0
    while k < n:
        e = ends[k]
        for i in range(k, e):  # V: the body this joint moves
            c = support[i]
            q = v[c]
            vx += J_world[0, c] * q
            vy += J_world[1, c] * q
            vz += J_world[2, c] * q
            wx += J_world[3, c] * q
            wy += J_world[4, c] * q
            wz += J_world[5, c] * q
        for i in range(k, e):  # A += (V x S_i) v_i + S_i a_i (motion cross)
            c = support[i]
            sx, sy, sz = J_world[0, c], J_world[1, c], J_world[2, c]
            tx, ty, tz = J_world[3, c], J_world[4, c], J_world[5, c]
            q, r = v[c], a[c]
            # linear: w x s_v + v x s_w; angular: w x s_w
            ax += ((wy * sz - wz * sy) + (vy * tz - vz * ty)) * q + sx * r
            ay += ((wz * sx - wx * sz) + (vz * tx - vx * tz)) * q + sy * r
            az += ((wx * sy - wy * sx) + (vx * ty - vy * tx)) * q + sz * r
            bx += (wy * tz - wz * ty) * q + tx * r
            by += (wz * tx - wx * tz) * q + ty * r
            bz += (wx * ty - wy * tx) * q + tz * r
        k = e
    px, py, pz = p[0], p[1], p[2]
    # v_p = v_o + w x p; a_p = a_o + alpha x p + w x v_p
    ux = vx + (wy * pz - wz * py)
    uy = vy + (wz * px - wx * pz)
    uz = vz + (wx * py - wy * px)
    out[0] = ax + (by * pz - bz * py) + (wy * uz - wz * uy)
    out[1] = ay + (bz * px - bx * pz) + (wz * ux - wx * uz)
    out[2] = az + (bx * py - by * px) + (wx * uy - wy * ux)
    out[3] = bx
    out[4] = by
    out[5] = bz


@njit(cache=True)
def _reduced_rows(
    J: np.ndarray, S: np.ndarray, rows: int, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``out[:rows] = J[:rows] S`` by plain-order dot products."""
    nv, nu = S.shape
    for i in range(rows):
        for j in range(nu):
            total = 0.0
            for c in range(nv):
                total += J[i, c] * S[c, j]
            out[i, j] = total


@njit(cache=True)
def _selected_rows(
    coordinates: np.ndarray, J_bar: np.ndarray, J_inv: np.ndarray, J_out: np.ndarray
) -> None:  # pragma: no cover - compiled
    r"""The selected rows of :math:`[\bar J_{1:3};\ J_l^{-1}\bar J_{4:6}]`."""
    nu = J_bar.shape[1]
    for r in range(coordinates.shape[0]):
        i = coordinates[r]
        if i < 3:
            for j in range(nu):
                J_out[r, j] = J_bar[i, j]
        else:
            a = i - 3
            for j in range(nu):
                J_out[r, j] = (
                    J_inv[a, 0] * J_bar[3, j]
                    + J_inv[a, 1] * J_bar[4, j]
                    + J_inv[a, 2] * J_bar[5, j]
                )


@njit(cache=True)
def _mapped(
    J_inv: np.ndarray, E: np.ndarray, twist: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``out = [twist_linear; J_inv E twist_angular]`` (a target's twist as rates)."""
    moving = False
    for i in range(6):
        if twist[i] != 0.0:
            moving = True
    if not moving:
        out[:] = 0.0
        return
    w = np.empty(3)
    for i in range(3):
        out[i] = twist[i]
        w[i] = E[i, 0] * twist[3] + E[i, 1] * twist[4] + E[i, 2] * twist[5]
    for a in range(3):
        out[3 + a] = J_inv[a, 0] * w[0] + J_inv[a, 1] * w[1] + J_inv[a, 2] * w[2]


@njit((_JW, _S1, _R2, _JW, _R1, _R1, _R1, _R1, types.float64, _W2, _W1), cache=True)
def position_rows(
    J_world: np.ndarray,
    support: np.ndarray,
    S: np.ndarray,
    R_i: np.ndarray,
    t_i: np.ndarray,
    t_p: np.ndarray,
    p_d: np.ndarray,
    v_d: np.ndarray,
    gain: float,
    J_out: np.ndarray,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""World position rows of a frame task, in place.

    Args:
        J_world: ``data.J`` after ``computeJointJacobians``, (6, nv).
        support: The frame's support columns (see :func:`_frame_jacobian`).
        S: S(q), shape (nv, nu).
        R_i: The frame's parent joint's orientation in the world, (3, 3)
            (``data.oMi[parent].rotation``).
        t_i: Its position in the world [m], (3,).
        t_p: The frame's position in its parent joint's frame [m], (3,).
        p_d: Target position [m], (3,).
        v_d: Target twist [m/s; rad/s], (6,) (its linear part is read).
        gain: K [1/s].
        J_out: Receives :math:`J_{1:3} S`, shape (3, nu).
        b_out: Receives :math:`v_{d} - K (p - p_d)` [m/s], (3,),
            :math:`p = t_i + R_i t_p` (see :func:`_frame_position`).
    """
    p = np.empty(3)
    _frame_position(R_i, t_i, t_p, p)
    J = np.empty((6, S.shape[0]))
    _frame_jacobian(J_world, support, p, J)
    _reduced_rows(J, S, 3, J_out)
    for i in range(3):
        b_out[i] = v_d[i] - gain * (p[i] - p_d[i])


@njit(
    (
        _JW, _S1, _S1, _R2, _JW, _R1, _R1, _R1, _R1, _R1, _R1, _R1, _R1,
        types.float64, types.float64, _W2, _W1,
    ),
    cache=True,
)  # fmt: skip
def position_torque_rows(
    J_world: np.ndarray,
    support: np.ndarray,
    ends: np.ndarray,
    S: np.ndarray,
    R_i: np.ndarray,
    t_i: np.ndarray,
    t_p: np.ndarray,
    p_d: np.ndarray,
    v_d: np.ndarray,
    a_d: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    kp: float,
    kd: float,
    J_out: np.ndarray,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""World position rows of a frame task at torque level (eq. 25–26), in place.

    Args:
        J_world: ``data.J`` after ``computeJointJacobians``, (6, nv).
        support: The frame's support columns (see :func:`_classical_drift`).
        ends: Their joints' ends (see :func:`_classical_drift`).
        S: S(q), shape (nv, nu).
        R_i: The frame's parent joint's orientation in the world, (3, 3)
            (``data.oMi[parent].rotation``).
        t_i: Its position in the world [m], (3,).
        t_p: The frame's position in its parent joint's frame [m], (3,); the
            frame's position :math:`p = t_i + R_i t_p` (:func:`_frame_position`).
        p_d: Target position [m], (3,).
        v_d: Target twist [m/s; rad/s], (6,) (its linear part is read).
        a_d: Target acceleration [m/s²; rad/s²], (6,) (its linear part is read).
        u: Reduced velocity, (nu,).
        v: Joint velocity S u, (nv,).
        a: :math:`\dot S u`, (nv,) (zero when S is constant).
        kp: :math:`K_p` [1/s²].
        kd: :math:`K_d` [1/s].
        J_out: Receives :math:`\bar J = J_{1:3} S`, shape (3, nu).
        b_out: Receives :math:`\ddot p_d - K_p e - K_d \dot e - \dot{\bar J} u`
            [m/s²], :math:`\dot e = \bar J u - \dot p_d`, (3,).
    """
    nv, nu = S.shape
    p = np.empty(3)
    _frame_position(R_i, t_i, t_p, p)
    J = np.empty((6, nv))
    _frame_jacobian(J_world, support, p, J)
    drift = np.empty(6)
    _classical_drift(J_world, support, ends, p, v, a, drift)
    _reduced_rows(J, S, 3, J_out)
    for i in range(3):
        rate = 0.0
        for j in range(nu):
            rate += J_out[i, j] * u[j]
        e_dot = rate - v_d[i]
        b_out[i] = a_d[i] - kp * (p[i] - p_d[i]) - kd * e_dot - drift[i]


_I1 = types.Array(types.int64, 1, "C", readonly=True)


_WF2 = types.Array(types.float64, 2, "F")  # column-major, as pinocchio's matrices


@njit((_JW, _R1, _R2, _R1, _WF2, _W1), cache=True)
def frame_placement(
    R_i: np.ndarray,
    t_i: np.ndarray,
    R_p: np.ndarray,
    t_p: np.ndarray,
    R_out: np.ndarray,
    t_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":math:`{}^oM_f = {}^oM_i\,{}^iM_f`: a frame's placement in the world.

    The floats of ``pin.updateFramePlacement`` (:func:`_frame_position`,
    :func:`_frame_rotation`).

    Args:
        R_i: The parent joint's orientation in the world (``data.oMi``), (3, 3).
        t_i: Its position in the world [m], (3,).
        R_p: The frame's orientation in its parent joint's frame, (3, 3).
        t_p: Its position there [m], (3,).
        R_out: Receives the frame's orientation in the world, (3, 3),
            column-major (the layout of ``pin.SE3.rotation``: numpy's
            products of it take the same path).
        t_out: Receives its position in the world [m], (3,).
    """
    _frame_rotation(R_i, R_p, R_out)
    _frame_position(R_i, t_i, t_p, t_out)


@njit((_R1, _I1, _R1, types.float64, _W1), cache=True)
def posture_rows(
    q: np.ndarray,
    q_index: np.ndarray,
    target: np.ndarray,
    gain: float,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":math:`-K (q_m - q_{m,d})` of a posture task (eq. 18), in place.

    Args:
        q: Configuration, shape (nq,).
        q_index: The task's joints' entries of q (joints with nq = 1), (k,).
        target: :math:`q_{m,d}` [rad or m], (k,).
        gain: K [1/s].
        b_out: Receives the desired velocity [rad/s or m/s], (k,).
    """
    negative = -gain
    for i in range(q_index.shape[0]):
        b_out[i] = negative * (q[q_index[i]] - target[i])


@njit((_R1, _I1, _R1, _R1, _I1, types.float64, types.float64, _W1), cache=True)
def posture_torque_rows(
    q: np.ndarray,
    q_index: np.ndarray,
    target: np.ndarray,
    u: np.ndarray,
    u_index: np.ndarray,
    kp: float,
    kd: float,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":math:`-K_p (q_m - q_{m,d}) - K_d \dot q_m` of a posture task (eq. 26).

    Args:
        q: Configuration, shape (nq,).
        q_index: The task's joints' entries of q (joints with nq = 1), (k,).
        target: :math:`q_{m,d}` [rad or m], (k,).
        u: Reduced velocity, (nu,).
        u_index: The task's joints' entries of u, (k,).
        kp: :math:`K_p` [1/s²].
        kd: :math:`K_d` [1/s].
        b_out: Receives the desired acceleration [rad/s² or m/s²], (k,).
    """
    negative = -kp
    for i in range(q_index.shape[0]):
        b_out[i] = negative * (q[q_index[i]] - target[i]) - kd * u[u_index[i]]


@njit(cache=True)
def _wrapped_error(
    q_m: np.ndarray, m_index: np.ndarray, wrap: np.ndarray, target: np.ndarray, i: int
) -> float:  # pragma: no cover - compiled
    """Entry i of :meth:`PostureTask.compute_error`: wrapped to [-pi, pi) if asked.

    The floats of ``wrap_angle``: numpy's float remainder is Python's.
    """
    e = q_m[m_index[i]] - target[i]
    if wrap[i]:
        e = (e + np.pi) % (2.0 * np.pi) - np.pi
    return e


@njit((_R1, _I1, _I1, _R1, types.float64, _W1), cache=True)
def posture_wrapped_rows(
    q_m: np.ndarray,
    m_index: np.ndarray,
    wrap: np.ndarray,
    target: np.ndarray,
    gain: float,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":math:`-K e` of a posture task with angle joints (eq. 18), in place.

    For arms with continuous joints (read from (cos, sin), or without
    limits): e = q_m - q_{m,d}, wrapped to [-pi, pi) where ``wrap`` is set,
    as :meth:`PostureTask.compute_error` does.

    Args:
        q_m: The arm's joint positions [rad or m] (``MobileManipulator.
            arm_positions``: numpy's ``arctan2`` of (sin, cos)), (n_arm,).
        m_index: The task's joints' entries of q_m, (k,).
        wrap: 1 where the joint is continuous (its error wrapped), (k,).
        target: :math:`q_{m,d}` [rad or m], (k,).
        gain: K [1/s].
        b_out: Receives the desired velocity [rad/s or m/s], (k,).
    """
    negative = -gain
    for i in range(m_index.shape[0]):
        b_out[i] = negative * _wrapped_error(q_m, m_index, wrap, target, i)


@njit((_R1, _I1, _I1, _R1, _R1, _I1, types.float64, types.float64, _W1), cache=True)
def posture_wrapped_torque_rows(
    q_m: np.ndarray,
    m_index: np.ndarray,
    wrap: np.ndarray,
    target: np.ndarray,
    u: np.ndarray,
    u_index: np.ndarray,
    kp: float,
    kd: float,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":math:`-K_p e - K_d \dot q_m` with angle joints (eq. 26), in place.

    e as in :func:`posture_wrapped_rows`; ``u`` (nu,) and ``u_index`` (k,)
    as in :func:`posture_torque_rows`.
    """
    negative = -kp
    for i in range(m_index.shape[0]):
        e = _wrapped_error(q_m, m_index, wrap, target, i)
        b_out[i] = negative * e - kd * u[u_index[i]]


@njit(cache=True)
def _joint_limit_gradient(
    q: np.ndarray, q_index: np.ndarray, middle: np.ndarray, span: np.ndarray, i: int
) -> float:  # pragma: no cover - compiled
    """Entry i of :meth:`JointLimitPotential.compute_gradient`'s non-zero part."""
    return (q[q_index[i]] - middle[i]) / (span[i] * span[i])


@njit((_R1, _I1, _I1, _R1, _R1, types.float64, _W1), cache=True)
def joint_limit_rows(
    q: np.ndarray,
    q_index: np.ndarray,
    u_index: np.ndarray,
    middle: np.ndarray,
    span: np.ndarray,
    gain: float,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":math:`-K S^T\nabla\mathcal P` of a joint-limit potential (§III.B), in place.

    The floats of ``compute_desired_velocity``: ``0 - K g`` with g the
    reduced gradient, which is :math:`(q_i - \bar q_i)/\Delta_i^2` on the
    joints' entries of u (an arm column of S is one 1) and 0 elsewhere.

    Args:
        q: Configuration, shape (nq,).
        q_index: The potential's joints' entries of q (nq = 1), (k,).
        u_index: Their entries of u, (k,).
        middle: The middles of their ranges [rad or m], (k,).
        span: The widths of their ranges [rad or m], (k,).
        gain: K [1/s].
        b_out: Receives the desired velocity, (nu,).
    """
    for j in range(b_out.shape[0]):
        b_out[j] = 0.0  # (0 - K (+-0) is +0)
    for i in range(q_index.shape[0]):
        g = _joint_limit_gradient(q, q_index, middle, span, i)
        b_out[u_index[i]] = 0.0 - gain * g


@njit((_R1, _I1, _I1, _R1, _R1, _R1, types.float64, types.float64, _W1), cache=True)
def joint_limit_torque_rows(
    q: np.ndarray,
    q_index: np.ndarray,
    u_index: np.ndarray,
    middle: np.ndarray,
    span: np.ndarray,
    u: np.ndarray,
    kp: float,
    kd: float,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r""":math:`-K_p S^T\nabla\mathcal P - K_d u` of a joint-limit potential, in place.

    The floats of ``compute_desired_acceleration`` minus the zero drift:
    ``((0 - K_p g) - K_d u) - 0`` (:math:`\dot e = I u`: u itself).
    Arguments as :func:`joint_limit_rows`, with u (nu,).
    """
    for j in range(b_out.shape[0]):
        b_out[j] = ((0.0 - kp * 0.0) - kd * u[j]) - 0.0
    for i in range(q_index.shape[0]):
        j = u_index[i]
        g = _joint_limit_gradient(q, q_index, middle, span, i)
        b_out[j] = ((0.0 - kp * g) - kd * u[j]) - 0.0


_R2A = types.Array(types.float64, 2, "A", readonly=True)  # a transposed J^-1


@njit(
    (_JW, _S1, _R2, _R1, _R1, _R2, _R1, _R2A, _R1, _I1, types.float64, _W2, _W1),
    cache=True,
)
def frame_rows(
    J_world: np.ndarray,
    support: np.ndarray,
    S: np.ndarray,
    p: np.ndarray,
    p_d: np.ndarray,
    E: np.ndarray,
    phi: np.ndarray,
    J_inv: np.ndarray,
    v_d: np.ndarray,
    coordinates: np.ndarray,
    gain: float,
    J_out: np.ndarray,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""Selected world-axes rows of a frame task (eq. 16–18), in place.

    Rows :math:`[J_{1:3} S;\ J_l^{-1}(\varphi) J_{4:6} S]` and targets
    :math:`[v_d - K (p - p_d);\ J_l^{-1} E\,\omega_d - K\varphi]`,
    :math:`E = R R_d^T`, :math:`\varphi = \log E` (the reference term is 0
    when the target twist is).

    Args:
        J_world: ``data.J`` after ``computeJointJacobians``, (6, nv).
        support: The frame's support columns (see :func:`_frame_jacobian`).
        S: S(q), shape (nv, nu).
        p: Frame position in the world [m], (3,).
        p_d: Target position [m], (3,).
        E: :math:`R R_d^T`, (3, 3).
        phi: :math:`\log E` [rad], (3,).
        J_inv: :math:`J_l^{-1}(\varphi)`, (3, 3).
        v_d: Target twist [m/s; rad/s], world axes, (6,).
        coordinates: The selected coordinates among x, y, z, rx, ry, rz (0–5),
            in order, (k,).
        gain: K [1/s].
        J_out: Receives the rows, shape (k, nu).
        b_out: Receives the targets [m/s, rad/s], (k,).
    """
    J = np.empty((6, S.shape[0]))
    _frame_jacobian(J_world, support, p, J)
    J_bar = np.empty((6, S.shape[1]))
    _reduced_rows(J, S, 6, J_bar)
    _selected_rows(coordinates, J_bar, J_inv, J_out)
    reference = np.empty(6)
    _mapped(J_inv, E, v_d, reference)
    for r in range(coordinates.shape[0]):
        i = coordinates[r]
        error = p[i] - p_d[i] if i < 3 else phi[i - 3]
        b_out[r] = reference[i] - gain * error


_STEP = 1e-30  # the complex step of wbc.tasks._so3.jacobian_rate
_SMALL2 = 1e-4  # (1e-2 rad)^2: below, c(theta) by its Taylor series (as _so3)


@njit(cache=True)
def _left_inverse_rate(phi: np.ndarray, phi_dot: np.ndarray, out: np.ndarray) -> None:
    r""":math:`\frac{d}{dt}J_l^{-1}(\varphi)` along :math:`\dot\varphi` (complex step).

    :math:`J_l^{-1}(\varphi) = J_r^{-1}(-\varphi)`, written as
    :func:`wbc.tasks._so3.jacobian_rate` does (``left=True``).
    """
    x = complex(-phi[0], -_STEP * phi_dot[0])
    y = complex(-phi[1], -_STEP * phi_dot[1])
    z = complex(-phi[2], -_STEP * phi_dot[2])
    theta2 = x * x + y * y + z * z
    if abs(theta2) < _SMALL2:
        c = 1.0 / 12.0 + theta2 * (
            1.0 / 720.0 + theta2 * (1.0 / 30240.0 + theta2 / 1209600.0)
        )
    else:
        theta = cmath.sqrt(theta2)
        c = 1.0 / theta2 - (1.0 + cmath.cos(theta)) / (2.0 * theta * cmath.sin(theta))
    d = 1.0 - c * theta2
    cx, cy, cz = c * x, c * y, c * z
    hx, hy, hz = 0.5 * x, 0.5 * y, 0.5 * z
    out[0, 0] = (d + cx * x).imag / _STEP
    out[0, 1] = (cx * y - hz).imag / _STEP
    out[0, 2] = (cx * z + hy).imag / _STEP
    out[1, 0] = (cx * y + hz).imag / _STEP
    out[1, 1] = (d + cy * y).imag / _STEP
    out[1, 2] = (cy * z - hx).imag / _STEP
    out[2, 0] = (cx * z - hy).imag / _STEP
    out[2, 1] = (cy * z + hx).imag / _STEP
    out[2, 2] = (d + cz * z).imag / _STEP


@njit(
    (
        _JW, _S1, _S1, _R2, _R1, _R1, _R1, _R1, _R1, _R2, _R1, _R2A, _R1, _R1,
        _I1, types.float64, types.float64, _W2, _W1,
    ),
    cache=True,
)  # fmt: skip
def frame_torque_rows(
    J_world: np.ndarray,
    support: np.ndarray,
    ends: np.ndarray,
    S: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    p: np.ndarray,
    p_d: np.ndarray,
    E: np.ndarray,
    phi: np.ndarray,
    J_inv: np.ndarray,
    v_d: np.ndarray,
    a_d: np.ndarray,
    coordinates: np.ndarray,
    kp: float,
    kd: float,
    J_out: np.ndarray,
    b_out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""Selected world-axes rows of a frame task at torque level (eq. 25–26), in place.

    The rows of :func:`frame_rows` and the targets
    :math:`\ddot\xi_{ref} - K_p e - K_d \dot e - \dot{\bar J}u`, with
    :math:`\dot e = \bar J u - \dot\xi_{ref}`, the references the target's
    twist and acceleration mapped as in :func:`frame_rows`, and the drift
    :math:`[a;\ J_l^{-1}\alpha + \dot J_l^{-1}\omega]`,
    :math:`\dot J_l^{-1}` along :math:`\dot\varphi = J_l^{-1}\omega`.

    Args:
        J_world: ``data.J`` after ``computeJointJacobians``, (6, nv).
        support: The frame's support columns (see :func:`_classical_drift`).
        ends: Their joints' ends (see :func:`_classical_drift`).
        S: S(q), shape (nv, nu).
        v: Joint velocity S u, (nv,).
        a: :math:`\dot S u`, (nv,) (zero when S is constant).
        u: Reduced velocity, (nu,).
        p: Frame position in the world [m], (3,).
        p_d: Target position [m], (3,).
        E: :math:`R R_d^T`, (3, 3).
        phi: :math:`\log E` [rad], (3,).
        J_inv: :math:`J_l^{-1}(\varphi)`, (3, 3).
        v_d: Target twist [m/s; rad/s], world axes, (6,).
        a_d: Target acceleration [m/s²; rad/s²], world axes, (6,).
        coordinates: The selected coordinates (0–5), in order, (k,).
        kp: :math:`K_p` [1/s²].
        kd: :math:`K_d` [1/s].
        J_out: Receives the rows, shape (k, nu).
        b_out: Receives the targets [m/s², rad/s²], (k,).
    """
    nv, nu = S.shape
    J = np.empty((6, nv))
    _frame_jacobian(J_world, support, p, J)
    drift = np.empty(6)  # the frame's classical acceleration at u_dot = 0
    _classical_drift(J_world, support, ends, p, v, a, drift)
    J_bar = np.empty((6, nu))
    _reduced_rows(J, S, 6, J_bar)
    _selected_rows(coordinates, J_bar, J_inv, J_out)
    w = np.empty(3)  # the frame's angular velocity, world axes
    for i in range(3):
        total = 0.0
        for c in range(nv):
            total += J[3 + i, c] * v[c]
        w[i] = total
    phi_dot = np.empty(3)
    for m in range(3):
        phi_dot[m] = J_inv[m, 0] * w[0] + J_inv[m, 1] * w[1] + J_inv[m, 2] * w[2]
    rate = np.empty((3, 3))
    _left_inverse_rate(phi, phi_dot, rate)
    rows_drift = np.empty(6)
    for i in range(3):
        rows_drift[i] = drift[i]
    for m in range(3):
        rows_drift[3 + m] = (
            J_inv[m, 0] * drift[3] + J_inv[m, 1] * drift[4] + J_inv[m, 2] * drift[5]
        ) + (rate[m, 0] * w[0] + rate[m, 1] * w[1] + rate[m, 2] * w[2])
    reference_v = np.empty(6)
    reference_a = np.empty(6)
    _mapped(J_inv, E, v_d, reference_v)
    _mapped(J_inv, E, a_d, reference_a)
    for r in range(coordinates.shape[0]):
        i = coordinates[r]
        error = p[i] - p_d[i] if i < 3 else phi[i - 3]
        total = 0.0
        for j in range(nu):
            total += J_out[r, j] * u[j]
        e_dot = total - reference_v[i]
        b_out[r] = reference_a[i] - kp * error - kd * e_dot - rows_drift[i]
