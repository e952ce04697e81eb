r"""ClosedFormController: the paper's redundancy resolution (eq. 18, 26, §IV.B).

Velocity level (eq. 18), with the tasks stacked into :math:`\bar B` (rows
scaled by the square roots of the task weights) and a metric
:math:`W = LL^T` on u:

.. math::

    c_{op} = \bar B^\star\dot z,\quad
    c_{red} = (I - \bar B^\star\bar B)\,u_0,\quad
    u = c_{op} + \alpha_s c_{red},\qquad
    \bar B^\star = L^{-T}(\bar B L^{-T})^{\star}

where :math:`(\cdot)^\star` is the damped pseudo-inverse
:math:`V\,\mathrm{diag}(\sigma/(\sigma^2+\lambda^2))\,U^T` (damped only near
singularities) and, from the potentials :math:`\mathcal P_i`,

.. math::

    u_0 = -\sum_i K_i\left(\nabla\mathcal P_i^T S (I - \bar B^\star\bar B)\right)^T

(or :math:`u_0 = -\sum_i K_i S^T\nabla\mathcal P_i` with
``project_gradient=False``).

§IV.B, generalised to the motor rates :math:`M u` (``motor_rate_map``):
:math:`\alpha_s` is the largest value in :math:`[0, \alpha_{s,max}]` with
:math:`|M(c_{op} + \alpha_s c_{red})| \le c_{max}`,

.. math::

    \alpha_s = \min\Big(\min_i
      \frac{c_{max,i}\,\mathrm{sign}(M c_{red})_i - (M c_{op})_i}{(M c_{red})_i},
      \ \alpha_{s,max}\Big),

which keeps the limits whenever :math:`|M c_{op}| \le c_{max}` (eq. 27).
The limits are those of the :class:`~wbc.constraints.MotorVelocityLimit`
constraints given (none given: no scaling).

Torque level (eq. 26), with the inertia-weighted inverse (:math:`W = \bar A`,
dynamically consistent):

.. math::

    \dot u_{op} = \bar B^\star(\ddot z_d - \dot{\bar B}u),\quad
    \dot u_{red} = (I - \bar B^\star\bar B)\,\dot u_0,\quad
    \Gamma = \bar M^\star\left(\bar A(\dot u_{op} + \alpha_s\dot u_{red})
             + \bar n + \bar B^T f_c\right),

with :math:`\dot u_0 = \sum_i(-K_{p,i}S^T\nabla\mathcal P_i - K_{d,i}u)`
(i.e. :math:`\bar\Gamma_0 = \bar A\dot u_0`, whose projection
:math:`(I - \bar B^T\bar B^{T\star})\bar\Gamma_0` is
:math:`\bar A\dot u_{red}`) and :math:`\alpha_s` chosen as above on the
motor torques against :math:`\Gamma_{max}`.

Limits (``scale_task_term=True``, the default), in three stages:

1. Where eq. 27 fails (the task term alone breaks a motor limit), the task
   term is scaled down first, :math:`c_{op} \leftarrow v_s + s\,(c_{op} - v_s)`
   with the largest :math:`s\in[0,1]` that keeps the motor velocity and torque
   rows (:class:`~wbc.constraints.MotorVelocityLimit`,
   :class:`~wbc.constraints.MotorTorqueLimit`), and :math:`\alpha_s = 0`: the
   robot slows down along the task direction instead of breaking a motor
   rating. :math:`v_s` is rest (:math:`u = 0`) at velocity level and, at
   torque level, the acceleration that brings u back within the motor
   velocity limits (they depend on q through the steering). Within that room
   :math:`\alpha_s` is also bounded by those rows.
2. Joint dampers (:class:`~wbc.constraints.JointPositionLimit`). Velocity
   level: each arm joint rate is clamped into its damper and its motor limit
   (a box, so the other joints keep the task going). Torque level: only on a
   tick where the stage-1 result :math:`\dot u_1` breaks a row (joint
   dampers, motor velocity rows relaxed to the start point, motor torque
   rows, motor acceleration rows; all on :math:`\dot u`, with
   :math:`u^+ = u + \Delta t\,\dot u` and
   :math:`\Gamma = \bar M^\star(\bar A\dot u + \bar n + \bar B^T f_c)`),
   the nearest acceleration within them is taken, a small QP on nu
   variables (a safety filter, in the spirit of saturation in the null
   space: the free joints take over the task from those a limit holds
   back),

   .. math::

       \dot u = \dot u_1 + L^{-T}d,\quad
       \min_d\|\bar BL^{-T}d\|^2 + \epsilon\|d\|^2
       \ \text{s.t. the rows}.

   Without a solution the acceleration limits, then the dampers, then the
   motor velocity rows become penalties (broken by the least amount). Γ
   then follows from eq. 25 through :math:`\bar M^\star`. With no row
   broken nothing changes: the command is eq. 26 exactly.
3. Saturation, as the motors would: Γ is clipped into every
   :class:`~wbc.constraints.MotorTorqueLimit` (the torque command is always
   within them; where eq. 26 asks for more, for example gravity alone above a
   rating, the status is ``ok=False`` and names the saturated constraint, and
   the returned :math:`\dot u` is the one the clipped torques give). If the
   clipped torques break a motor velocity row, the torques are chosen within
   the torque limits to keep those rows, or to break them by the least
   amount the torques allow, nearest to the stage-2 :math:`\dot u`
   (:func:`~wbc.controllers.safe_command.torques_within`). At
   velocity level stage 1 and 2 already keep every
   :class:`~wbc.constraints.MotorVelocityLimit`.

The closed form cannot enforce the other constraints (obstacle dampers;
acceleration limits at velocity level), nor a damper that the torque
limits cannot hold (a joint that arrives too fast for the torque left after
gravity): it reports
any it violates (``ok=False``, named in the message).
``scale_task_term=False`` gives the closed form as written.

Speed: the closed form reads the task rows and the constraint bounds itself
(no QP matrices are built); :math:`\sigma_{min}` is bounded by a Cholesky
test of the Gram matrix of :math:`\bar BL^{-T}` (the SVD runs only near a
singularity), the projector is applied as :math:`x - \bar B^\star(\bar B x)`
and never built, :math:`\bar M^\star` is reused while it is constant, and the
potentials' and limits' stages are skipped when there is nothing to do.
Steady ticks (the same robot, task and constraint objects as the compiled
tick's plan, a float dt, finite q and u) go from ``compute_command``
straight to the compiled tick (numba; velocity level: the identity or a
constant metric, torque level: the inertia), the tasks and the joint damper
writing their rows into its workspace where they can, each potential's
gradient found once; every other tick takes the base class's checks and the
reference path.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg import lapack

from wbc._validation import as_positive
from wbc.constraints.constraint import Bounds, Constraint, is_identity_rows
from wbc.constraints.joint_position_limit import JointPositionLimit
from wbc.constraints.motor_acceleration_limit import MotorAccelerationLimit
from wbc.constraints.motor_torque_limit import MotorTorqueLimit
from wbc.constraints.motor_velocity_limit import MotorVelocityLimit

try:  # the compiled velocity tick (numba, a dependency; optional here)
    from wbc.controllers import _closed_form_kernel as kernel
except ImportError:  # pragma: no cover - the numpy path runs
    kernel = None  # type: ignore[assignment]
from wbc.constraints._dynamics_free import DYNAMICS_FREE
from wbc.controllers._joint_box import OneJointRows, one_joint_rows, single_joint_box
from wbc.controllers.command import (
    Command,
    Level,
    Status,
    steady_command,
    steady_status,
)
from wbc.controllers.controller import Controller, torque_weight_of
from wbc.controllers.formulation import (
    _reduce_terms,
    _robot_terms,
    blocked_actuation,
    fast_reduced_dynamics,
    gathered_wrenches,
    same_objects,
    scaled_identity,
    weighted_inverse,
    wrench_tasks,
)
from wbc.controllers.least_squares import adaptive_damping
from wbc.controllers.qp_backend import QPBackend, available_solvers
from wbc.controllers.safe_command import BRAKING_TIME, torques_within
from wbc.exceptions import ControllerDefinitionError, QPBackendError
from wbc.model.dynamics import ReducedDynamics, generalized_wrench_force
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.potential import Potential
from wbc.tasks.task import Task

_clock = time.perf_counter  # as the base class's solve time
VIOLATION_TOLERANCE = 1e-7  # [unit of the constraint] reported above this
HOLD_TOLERANCE = 1e-9  # [unit of the constraint] a row within this of h holds
PROJECTION_REGULARIZATION = 1e-6  # epsilon of stage 2, relative to tr(B^T B) / nu
SLACK_WEIGHT = 1e6  # rho of the soft rows of stage 2, relative to tr(B^T B) / nu


def redundancy_scaling(
    c_op: np.ndarray, c_red: np.ndarray, c_max: np.ndarray, alpha_s_max: float
) -> float:
    r"""§IV.B: the largest :math:`\alpha\in[0,\alpha_{s,max}]` keeping the limits.

    The limits are :math:`|c_{op}+\alpha c_{red}|\le c_{max}` row by row.

    Rows where :math:`|c_{op}| > c_{max}` already give :math:`\alpha_s = 0`
    (the paper assumes eq. 27 holds).
    """
    moving = (np.abs(c_red) > 1e-15) & np.isfinite(c_max)
    if not moving.any():
        return float(alpha_s_max)
    ratios = (c_max[moving] * np.sign(c_red[moving]) - c_op[moving]) / c_red[moving]
    return min(max(float(ratios.min()), 0.0), float(alpha_s_max))


def _ratio(
    start: np.ndarray, slope: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> float:
    r"""The largest :math:`t \ge 0` with :math:`l \le s + t\,d \le h` row by row.

    Rows already outside that move further out give 0 (as
    :func:`redundancy_scaling`); ``inf`` if no row limits t.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(slope > 0.0, (upper - start) / slope, (lower - start) / slope)
    t = t[(np.abs(slope) > 1e-15) & np.isfinite(t)]
    return max(float(t.min()), 0.0) if t.size else math.inf


def _metric(metric: str | npt.ArrayLike, nu: int) -> str | np.ndarray:
    if isinstance(metric, str):
        if metric not in ("identity", "inertia"):
            raise ControllerDefinitionError(
                f"metric must be 'identity', 'inertia' or an array, got {metric!r}"
            )
        return metric
    try:
        W = np.array(metric, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ControllerDefinitionError(
            f"metric must be 'identity', 'inertia' or an array, got {metric!r}"
        ) from exc
    if W.shape == (nu,):
        W = np.diag(W)
    if W.ndim != 2 or W.shape[0] != W.shape[1] or not np.all(np.isfinite(W)):
        raise ControllerDefinitionError(
            f"metric must be finite, shape (nu,) or (nu, nu) with nu = {nu}, got "
            f"shape {W.shape}"
        )
    if not np.allclose(W, W.T) or np.any(np.linalg.eigvalsh(W) <= 0):
        raise ControllerDefinitionError(
            "metric must be symmetric positive definite, got eigenvalues "
            f"{np.round(np.linalg.eigvalsh(0.5 * (W + W.T)), 6)}"
        )
    return W


# ---------------------------------------------------------------- the metric
class _Metric:
    r"""The factor L of :math:`W = LL^T`: products with :math:`L^T, L^{-T}, L^{-1}, L`.

    ``scale`` holds the diagonal of L for a diagonal W (None for identity);
    ``L``/``L_inv`` the full factor otherwise.
    """

    __slots__ = ("scale", "L", "L_inv")

    def __init__(
        self,
        scale: np.ndarray | None = None,
        L: np.ndarray | None = None,
        L_inv: np.ndarray | None = None,
    ) -> None:
        self.scale, self.L, self.L_inv = scale, L, L_inv

    @classmethod
    def of(cls, W: np.ndarray) -> _Metric:
        """The factor of an SPD matrix (diagonal ones kept as a vector)."""
        if np.count_nonzero(W - np.diag(np.diag(W))) == 0:
            return cls(scale=np.sqrt(np.diag(W)))
        L = np.linalg.cholesky(W)
        return cls(L=L, L_inv=np.linalg.inv(L))

    def columns(self, B: np.ndarray) -> np.ndarray:
        r""":math:`BL^{-T}`."""
        if self.scale is not None:
            return B / self.scale
        if self.L_inv is not None:
            return B @ self.L_inv.T
        return B

    def up(self, x: np.ndarray) -> np.ndarray:
        r""":math:`L^Tx` (u-space to w-space)."""
        if self.scale is not None:
            return self.scale * x
        if self.L is not None:
            return self.L.T @ x
        return x

    def down(self, w: np.ndarray) -> np.ndarray:
        r""":math:`L^{-T}w` (w-space to u-space)."""
        if self.scale is not None:
            return w / self.scale
        if self.L_inv is not None:
            return self.L_inv.T @ w
        return w

    def dual_up(self, g: np.ndarray) -> np.ndarray:
        r""":math:`L^{-1}g` (a gradient to w-space)."""
        if self.scale is not None:
            return g / self.scale
        if self.L_inv is not None:
            return self.L_inv @ g
        return g

    def dual_down(self, y: np.ndarray) -> np.ndarray:
        r""":math:`Ly` (a w-space gradient back)."""
        if self.scale is not None:
            return self.scale * y
        if self.L is not None:
            return self.L @ y
        return y


_IDENTITY = _Metric()


# ---------------------------------------------------------------- pseudo-inverse
class _DampedInverse:
    r"""The damped pseudo-inverse :math:`C^\star` of C (k, n), applied, never built.

    Away from singularities (:math:`\sigma_{min} \ge \sigma_0`, proved by a
    Cholesky factorisation of the shifted Gram matrix) it is
    :math:`C^T(CC^T)^{-1}` (k <= n) or :math:`(C^TC)^{-1}C^T` (k > n), by
    Cholesky; near one, with :math:`\lambda > 0` (:math:`\sigma_{min}` from
    the Gram eigenvalues), :math:`C^T(CC^T + \lambda^2I)^{-1}` (or its tall
    twin), the same as the SVD form; otherwise (undamped and singular) the SVD
    :math:`V\,\mathrm{diag}(\sigma/(\sigma^2+\lambda^2))\,U^T`.
    """

    __slots__ = ("C", "wide", "factor", "svd", "lam2")

    def __init__(self, C: np.ndarray, damping: float, threshold: float) -> None:
        self.C = C
        k, n = C.shape
        self.wide = k <= n
        self.factor: np.ndarray | None = None
        self.svd: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.lam2 = 0.0
        gram = C.dot(C.T) if self.wide else C.T.dot(C)  # (m, m), m = min(k, n)
        m = gram.shape[0]
        probe = threshold if threshold > 0.0 else 1e-6
        shifted = gram - scaled_identity(m, probe * probe)
        if lapack.dpotrf(shifted, lower=1, overwrite_a=1)[1] == 0:
            factor, info = lapack.dpotrf(gram, lower=1)  # sigma_min >= sigma_0
            if info == 0:
                self.factor = factor
                return
        if damping > 0.0 and threshold > 0.0:  # lambda from sigma_min
            lowest = float(lapack.dsyevd(gram, compute_v=0)[0][0])
            self.lam2 = adaptive_damping(
                math.sqrt(max(lowest, 0.0)), damping, threshold
            )
            if self.lam2 > 1e-12 * max(1.0, float(gram.diagonal().max())):
                damped = gram.copy()
                damped.ravel()[:: m + 1] += self.lam2  # a view: damped is a copy
                factor, info = lapack.dpotrf(damped, lower=1)
                if info == 0:  # C*(C C^T + lambda^2)^-1, or its tall twin
                    self.factor = factor
                    return
        U, sigma, Vt = np.linalg.svd(C, full_matrices=False)
        self.lam2 = adaptive_damping(float(sigma[-1]), damping, threshold)
        tol = max(C.shape) * np.finfo(float).eps * sigma[0]
        inv = np.where(sigma > tol, sigma / (sigma**2 + self.lam2), 0.0)
        self.svd = (U, inv, Vt)

    def _gram_solve(self, y: np.ndarray) -> np.ndarray:
        assert self.factor is not None
        return lapack.dpotrs(self.factor, y, lower=1)[0]

    def apply(self, y: np.ndarray) -> np.ndarray:
        r""":math:`C^\star y`, y shape (k,)."""
        if self.svd is not None:
            U, inv, Vt = self.svd
            return Vt.T @ (inv * (U.T @ y))
        if self.wide:
            return self.C.T.dot(self._gram_solve(y))
        return self._gram_solve(self.C.T.dot(y))

    def apply_transpose(self, x: np.ndarray) -> np.ndarray:
        r""":math:`C^{\star T}x`, x shape (n,)."""
        if self.svd is not None:
            U, inv, Vt = self.svd
            return U @ (inv * (Vt @ x))
        if self.wide:
            return self._gram_solve(self.C @ x)
        return self.C @ self._gram_solve(x)


# ---------------------------------------------------------------- per-robot cache
class _RobotCache:
    r""":math:`\bar M^\star` of a robot without steered wheels (then constant)."""

    __slots__ = ("M_star", "key")

    def __init__(self) -> None:
        self.M_star: np.ndarray | None = None
        self.key = b""


_CACHE: weakref.WeakKeyDictionary[MobileManipulator, _RobotCache] = (
    weakref.WeakKeyDictionary()
)


def _actuation_inverse(
    robot: MobileManipulator, M_bar: np.ndarray, weight: np.ndarray
) -> np.ndarray:
    r""":math:`\bar M^\star` (n_motors, nu), reused while :math:`\bar M` is constant."""
    constant = robot.platform.n_steered == 0
    cache = _CACHE.get(robot) if constant else None
    key = weight.tobytes()
    if cache is not None and cache.M_star is not None and cache.key == key:
        return cache.M_star
    if M_bar.shape[0] == M_bar.shape[1]:
        M_star = np.linalg.inv(M_bar)
    else:
        found = (
            None
            if constant
            else blocked_actuation(_robot_terms(robot), robot, M_bar, weight, False)
        )
        M_star = weighted_inverse(M_bar, weight) if found is None else found[0]
    if constant:
        cache = _CACHE.setdefault(robot, _RobotCache())
        cache.M_star, cache.key = M_star, key
    return M_star


# ---------------------------------------------------------------- rows on v
class _Rows:
    r"""Two-sided rows on the controller's variable v: :math:`l \le a + Gv \le h`."""

    __slots__ = ("a", "G", "lower", "upper", "at")

    def __init__(
        self, a: np.ndarray, G: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> None:
        self.a, self.G, self.lower, self.upper = a, G, lower, upper
        self.at: tuple[np.ndarray, np.ndarray] | None = None  # (v, a + G v) known

    @classmethod
    def stack(cls, rows: list[_Rows], n: int) -> _Rows:
        if not rows:
            empty = np.zeros(0)
            return cls(empty, np.zeros((0, n)), empty, empty)
        if len(rows) == 1:
            return rows[0]
        return cls(
            np.concatenate([r.a for r in rows]),
            np.concatenate([r.G for r in rows]),
            np.concatenate([r.lower for r in rows]),
            np.concatenate([r.upper for r in rows]),
        )

    def relaxed_at(self, v: np.ndarray) -> _Rows:
        """The same rows, with the bounds a row breaks at v moved to its value."""
        value = self.a + self.G.dot(v)
        rows = _Rows(
            self.a,
            self.G,
            np.minimum(self.lower, value),
            np.maximum(self.upper, value),
        )
        rows.at = (v, value)
        return rows

    def fraction(self, start: np.ndarray, end: np.ndarray) -> float:
        r"""Largest :math:`t\in[0,1]` keeping the rows from start to end."""
        if self.G.shape[0] == 0:
            return 1.0
        at = self.at
        value = (
            at[1] if at is not None and at[0] is start else self.a + self.G.dot(start)
        )
        rate = self.G.dot(end - start)
        moving = np.abs(rate) > 1e-15
        if not moving.any():
            return 1.0
        bound = np.where(rate > 0.0, self.upper, self.lower)  # the side it moves to
        t = float(((bound - value)[moving] / rate[moving]).min())
        return max(min(1.0, t), 0.0)


def _on_v(
    bounds: Bounds,
    level: Level,
    state: RobotState,
    dt: float,
    torque: tuple[np.ndarray, np.ndarray] | None,
) -> _Rows | None:
    r"""A constraint's bounds as rows on v (u, or :math:`\dot u` at torque level).

    ``torque`` is :math:`(\Gamma_0, T)` with :math:`\Gamma = \Gamma_0 + T\dot u`.
    """
    C, lower, upper, var = bounds
    if level == "velocity":
        if var == "u":
            return _Rows(np.zeros(C.shape[0]), C, lower, upper)
        if var == "u_dot":  # u_dot = (u - u_prev) / dt
            return _Rows(-(C @ state.u) / dt, C / dt, lower, upper)
        return None  # torque rows do not apply at velocity level
    if var == "u":  # u = u_prev + dt u_dot
        return _Rows(C @ state.u, dt * C, lower, upper)
    if var == "u_dot":
        return _Rows(np.zeros(C.shape[0]), C, lower, upper)
    assert torque is not None
    return _Rows(C @ torque[0], C @ torque[1], lower, upper)


def _is_identity(C: np.ndarray) -> bool:
    """True for a square identity matrix (the motor torque rows)."""
    n = C.shape[0]
    return (
        C.shape[1] == n
        and bool((C.diagonal() == 1.0).all())
        and np.count_nonzero(C) == n
    )


class _TorqueLevelRows:
    r"""The limits of the torque level as rows on :math:`\dot u`.

    Kinds: 0 motor torques, 1 motor velocities (relaxed to the start point
    :math:`v_s`), 2 joint dampers, 3 motor accelerations.
    """

    __slots__ = ("rows", "parts", "kinds", "owners", "v_s", "_kind_of")

    def __init__(
        self,
        rows: _Rows,
        parts: list[_Rows],
        kinds: list[int],
        owners: list[str],
        v_s: np.ndarray,
    ) -> None:
        self.rows, self.parts, self.kinds = rows, parts, kinds
        self.owners, self.v_s = owners, v_s
        self._kind_of: np.ndarray | None = None

    @property
    def kind_of(self) -> np.ndarray:
        """The kind of each row, shape (m,) (made when first read)."""
        if self._kind_of is None:
            parts, kinds = self.parts, self.kinds
            self._kind_of = (
                np.concatenate(
                    [
                        np.full(p.a.shape[0], k)
                        for p, k in zip(parts, kinds, strict=True)
                    ]
                )
                if parts
                else np.zeros(0, dtype=int)
            )
        return self._kind_of

    def motor(self) -> _Rows | None:
        """The motor rows (torque and velocity; the first rows), or None."""
        n = 0
        for p, k in zip(self.parts, self.kinds, strict=True):
            if k < 2:
                n += p.a.shape[0]
        if not n:
            return None
        r = self.rows
        if n == r.a.shape[0]:
            return r
        return _Rows(r.a[:n], r.G[:n], r.lower[:n], r.upper[:n])


_OTHER, _TORQUE, _MOTOR_VELOCITY, _JOINT, _ACCELERATION = range(5)
_ROW_KIND = (-1, 0, 1, 2, 3)  # kind of the torque level's rows (-1: none)
_KINDS: dict[type, int] = {}
_LIMIT_KINDS = (_TORQUE, _MOTOR_VELOCITY, _JOINT, _ACCELERATION)
_EXCESS_SLOT = {_TORQUE: 1, _MOTOR_VELOCITY: 2, _JOINT: 3, _ACCELERATION: 4}


def _kind(constraint: Constraint) -> int:
    """The kind of a constraint the closed form knows (isinstance, cached by type)."""
    kind = _KINDS.get(type(constraint))
    if kind is None:
        kind = _OTHER
        for cls, value in (
            (MotorTorqueLimit, _TORQUE),
            (MotorVelocityLimit, _MOTOR_VELOCITY),
            (JointPositionLimit, _JOINT),
            (MotorAccelerationLimit, _ACCELERATION),
        ):
            if isinstance(constraint, cls):
                kind = value
                break
        _KINDS[type(constraint)] = kind
    return kind


def _joints_past_their_limits(
    blocks: list[tuple[Constraint, Bounds]], dt: float, worst: dict[str, float]
) -> list[str]:
    r"""Messages for the joint dampers whose joint is already past its limit.

    The damper then holds (it pulls the joint back at rate k), but the
    state breaks the limit: :math:`k(q_{max} - q) < -km` or
    :math:`k(q_{min} - q) > km` (m the damper's margin). Dampers already
    reported as violated are left out.
    """
    out = []
    for c, b in blocks:
        if _kind(c) != _JOINT or b.variable != "u":
            continue
        assert isinstance(c, JointPositionLimit)
        if worst.get(c.name, -np.inf) > VIOLATION_TOLERANCE:
            continue
        k = min(c.gain, 1.0 / dt) if dt > 0 else c.gain
        past = max(-float(b.upper.min()), float(b.lower.max())) / k - c.margin
        if past > VIOLATION_TOLERANCE:
            out.append(
                f"closed form violates {c.name!r}: a joint is past its limit by "
                f"{past:.3g} (pulled back)"
            )
    return out


def _potential_rows(potential: Potential, nu: int) -> tuple[int, Any, np.ndarray]:
    r"""How the compiled velocity tick finds a potential's term and its rows.

    ``(how, writer, b)``: how 1 where its desired velocity is
    :math:`\dot\xi_{ref} - Kg` (its class keeps
    :meth:`Task.compute_desired_velocity` and :meth:`Potential.compute_error`,
    g the reduced gradient): the rows for its residual follow from the
    gradient already found, the same floats. How 2 where, moreover,
    :math:`\dot\xi_{ref}` is Task's zero and the potential writes its b in
    place (``_velocity_row_writer``, the floats of compute_desired_velocity,
    :math:`0 - Kg`): :math:`Kg` is :math:`-b` exactly, and the gradient sum
    :math:`s + Kg` is :math:`s - b`. How 0: its methods, as the reference.
    """
    cls = type(potential)
    if not (
        cls.compute_desired_velocity is Task.compute_desired_velocity
        and cls.compute_error is Potential.compute_error
    ):
        return 0, None, _NO_VALUES
    writer = potential._velocity_row_writer()
    if writer is None or cls.compute_reference_velocity is not (
        Task.compute_reference_velocity
    ):
        return 1, None, _NO_VALUES
    return 2, writer, np.zeros(nu)


def _named(names: Sequence[str], norms: Sequence[float]) -> dict[str, float]:
    """Task name -> residual, in order (a repeated name gets ``#2``, ``#3``...)."""
    residuals: dict[str, float] = {}
    for name, value in zip(names, norms, strict=True):
        if name in residuals:
            k = 2
            while f"{name}#{k}" in residuals:
                k += 1
            name = f"{name}#{k}"
        residuals[name] = value
    return residuals


def _norms(
    rows: list[tuple[str, np.ndarray, np.ndarray]], x: np.ndarray
) -> list[float]:
    r""":math:`\|J x - b\|` of each row block."""
    out = []
    for _, J, b in rows:
        r = J @ x - b
        out.append(math.sqrt(float(r @ r)))
    return out


def _residuals(
    rows: list[tuple[str, np.ndarray, np.ndarray]], x: np.ndarray
) -> dict[str, float]:
    r"""Task name -> :math:`\|J x - b\|` (a repeated name gets ``#2``, ``#3``...)."""
    return _named([row[0] for row in rows], _norms(rows, x))


def _compiled_residuals(
    tasks: Sequence[Task],
    norms: list[float],
    potentials: list[tuple[str, np.ndarray, np.ndarray]],
    x: np.ndarray,
) -> dict[str, float]:
    """Task name -> residual: the tasks' as the kernel found them, then potentials'."""
    names = [task.name for task in tasks] + [row[0] for row in potentials]
    return _named(names, norms + _norms(potentials, x))


def _task_rows(
    rows: list[tuple[str, np.ndarray, np.ndarray]],
    potentials: Sequence[Potential],
    state: RobotState,
    torque_level: bool,
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, J, b) of every task (given), potentials appended, for the residuals."""
    for p in potentials:
        b = (
            p.compute_desired_acceleration(state) - p.compute_drift(state)
            if torque_level
            else p.compute_desired_velocity(state)
        )
        rows.append((p.name, p.compute_jacobian(state), b))
    return rows


def _status(
    blocks: list[tuple[Constraint, Bounds]],
    slots: list[int] | None,
    values: list[float],
    u: np.ndarray,
    rate: np.ndarray | None,
    torque: np.ndarray,
    dt: float,
    alpha: float,
    residuals: Callable[[], dict[str, float]],
    saturated: str = "",
    past: bool = True,
    u_prev: np.ndarray | None = None,
) -> Status:
    r"""The closed form's status: violated and active constraints, residuals.

    Each block's largest excess at the command (u after the tick, the rate
    :math:`\dot u` (None: :math:`(u - u_{prev})/\Delta t`, made if a block
    needs it), the torques), or ``values[slots[i]]`` where a compiled tick
    found it (slots parallel to blocks, -1: not found; None: none found);
    ``past``: look for joints past their limits (False when the dampers'
    bounds all have the right sign).
    """
    broken: list[str] = [saturated] if saturated else []
    worst: dict[str, float] = {}
    if slots is None:
        slots = [-1] * len(blocks)
    for (constraint, bounds), slot in zip(blocks, slots, strict=True):
        if slot >= 0:
            excess = values[slot]
        else:
            C, lower, upper, var = bounds
            if var == "u":
                value = C.dot(u)
            elif var == "u_dot":
                if rate is None:
                    assert u_prev is not None
                    rate = (u - u_prev) / dt
                value = C @ rate
            else:
                value = C @ torque
            excess = float(np.maximum(value - upper, lower - value).max())
        name = constraint.name
        if name not in worst or excess > worst[name]:
            worst[name] = excess
    active: list[str] = []
    for name, excess in worst.items():
        if excess > -VIOLATION_TOLERANCE:
            active.append(name)
            if excess > VIOLATION_TOLERANCE:
                broken.append(f"closed form violates {name!r} by {excess:.3g}")
    if past:
        broken += _joints_past_their_limits(blocks, dt, worst)
    return Status(
        ok=not broken,
        message="; ".join(broken),
        alpha_s=alpha,
        active_constraints=tuple(active),
        task_residuals=residuals,  # computed when read
    )


def _known_status(
    blocks: list[tuple[Constraint, Bounds]],
    slots: list[int],
    values: list[float],
    residuals: Callable[[], dict[str, float]],
) -> Status:
    """:func:`_status` where the compiled tick found every block's excess.

    Every block has a slot in ``values`` and no joint is past its limit (the
    dampers' bounds have the right sign); nothing saturated. The same status
    as :func:`_status` (the worst excess of each name, in the blocks' order).
    """
    low, high = -VIOLATION_TOLERANCE, VIOLATION_TOLERANCE
    if len(blocks) == 2:  # the common case, unrolled (a loop costs ~2 us)
        a, b = values[slots[0]], values[slots[1]]
        name_a, name_b = blocks[0][0].name, blocks[1][0].name
        if a <= high and b <= high and name_a != name_b:  # none violated
            if a > low:
                active: tuple[str, ...] = (name_a, name_b) if b > low else (name_a,)
            else:
                active = (name_b,) if b > low else ()
            return steady_status(True, "", values[0], active, residuals)
    worst: dict[str, float] = {}
    for (constraint, _), slot in zip(blocks, slots, strict=True):
        name, value = constraint.name, values[slot]
        if name not in worst or value > worst[name]:
            worst[name] = value
    active_names: list[str] = []
    broken: list[str] = []
    for name, value in worst.items():
        if value > low:
            active_names.append(name)
            if value > high:
                broken.append(f"closed form violates {name!r} by {value:.3g}")
    return Status(
        not broken,
        "; ".join(broken),
        values[0],
        tuple(active_names),
        residuals,  # computed when read
    )


class _VelocityPlan:
    """What the compiled velocity tick needs for one task and constraint list.

    Made when the list changes (the same objects, in order: the same plan),
    with the kernel's packed workspace (:func:`~._closed_form_kernel.velocity_layout`),
    written in place tick after tick.
    """

    __slots__ = (
        "tasks",
        "constraints",
        "rows",
        "weights",
        "potentials",
        "ws",
        "ints",
        "params",
        "out",
        "u",
        "gradient",
        "z",
        "root",
        "rating",
        "rating_of",
        "B",
        "gram",
        "joint",
        "motor",
        "n_motors",
        "boxes",
        "box_of",
        "last_box",
        "counts",
        "views",
        "robot",
        "task_list",
        "norms",
        "joint_written",
        "joint_tried",
        "L",
        "L_inv",
        "reuse",
    )

    def __init__(
        self,
        tasks: list[Task],
        constraints: list[Constraint],
        rows: list[tuple[Task, int, int, int]],
        potentials: list[Potential],
        nu: int,
        joint: int,
        motor: int,
        n_motors: int,
        jacobians: list[np.ndarray] | None = None,
    ) -> None:
        self.tasks, self.constraints = tasks, constraints
        self.rows = rows  # (task, first row, end row in B, its index in weights)
        # the weight arrays root holds the square roots of (None: none yet,
        # or a writeable one, never reused)
        self.weights: list[np.ndarray | None] = [None] * len(rows)
        self.potentials = potentials
        # per potential: how its gradient term and residual rows are found
        # (_potential_rows: 0 its methods, 1 its rows from the gradient, 2 its
        # row writer) and the writer's b
        self.reuse = [_potential_rows(p, nu) for p in potentials]
        k = rows[-1][2] if rows else 0
        layout = kernel.velocity_layout(k, nu, n_motors, len(rows))
        self.ws = ws = np.zeros(layout["all"].stop)
        self.ints = np.array(
            [k, nu, 0, 0, n_motors, len(rows), 0] + [end for _, _, end, _ in rows],
            dtype=np.int64,
        )
        self.L = ws[layout["L"]].reshape(nu, nu)  # a constant metric's factor
        self.L_inv = ws[layout["L_inv"]].reshape(nu, nu)
        self.task_list = tuple(row[0] for row in rows)  # for the residuals' names
        self.norms = ws[layout["norms"]]  # each task's residual at u
        self.counts = (0, 0)  # n_m, n_project as in ints[2:4]
        self.params: tuple[float, float, float] | None = None  # as in ws[0:3]
        self.out = ws[layout["out"]]
        self.u = ws[layout["u"]]
        self.gradient = ws[layout["g"]]  # sum of gain x reduced gradient
        self.z = ws[layout["z"]]
        self.root = ws[layout["root"]]
        self.rating = ws[layout["rating"]]
        self.rating_of: np.ndarray | None = None  # the rate_max rating holds
        self.B = ws[layout["B"]].reshape(k, nu)
        # per task: (task, its rows of B and z (views), its index, row count,
        # the function writing its rows in place or None); a writer that
        # leaves a constant J as it is finds it here, from ``jacobians``
        self.views: list[tuple[Task, np.ndarray, np.ndarray, int, int, Any]] = []
        for task, first, end, index in rows:
            writer = task._velocity_row_writer() if jacobians is not None else None
            if writer is not None:
                assert jacobians is not None
                self.B[first:end] = jacobians[index]
            self.views.append(
                (task, self.B[first:end], self.z[first:end], index, end - first, writer)
            )
        m = min(k, nu)
        self.gram = ws[layout["gram"]].reshape(m, m)
        self.joint, self.motor = joint, motor  # their index in constraints, or -1
        self.n_motors = n_motors
        # id of a bounds matrix -> (it, box (3, n) for the kernel, all rows one)
        self.boxes: dict[int, tuple[np.ndarray, np.ndarray, bool]] = {}
        # the last read-only joint rows and their box (all rows one-joint)
        self.box_of: np.ndarray | None = None
        self.last_box = _NO_BOX
        self.robot: MobileManipulator | None = None  # set by the controller
        # the joint damper's bounds written in place: (writer, its Bounds with
        # the arrays written, the kernel's box), once its first tick ran
        self.joint_written: tuple[Any, Bounds, np.ndarray] | None = None
        self.joint_tried = False  # whether its writer was asked for

    def matches(self, tasks: Sequence[Task], constraints: Sequence[Constraint]) -> bool:
        """The same tasks and constraints (the same objects, in order)?"""
        return same_objects(tasks, self.tasks) and same_objects(
            constraints, self.constraints
        )

    def set_weight(self, index: int, weight: np.ndarray) -> None:
        """Its task's rows of root <- sqrt(weight), kept while the same read-only."""
        _, first, end, _ = self.rows[index]
        self.root[first:end] = np.sqrt(weight)
        writeable = type(weight) is not np.ndarray or weight.flags.writeable
        self.weights[index] = None if writeable else weight

    def set_metric(self, metric: _Metric) -> None:
        r"""The kernel's metric :math:`W = LL^T` (identity: none; diagonal as L)."""
        if metric.scale is not None:
            self.L[...] = np.diag(metric.scale)
            self.L_inv[...] = np.diag(1.0 / metric.scale)
        elif metric.L is not None and metric.L_inv is not None:
            self.L[...] = metric.L
            self.L_inv[...] = metric.L_inv
        else:
            self.ints[kernel.I_METRIC] = 0
            return
        self.ints[kernel.I_METRIC] = 1

    def box(
        self, C: np.ndarray, cache: dict[int, OneJointRows]
    ) -> tuple[np.ndarray, bool]:
        """C's one-joint rows as the kernel's box (rows, columns, entries); all one?

        Made once per read-only C (a writeable one, new each tick, each time).
        """
        found = self.boxes.get(id(C))
        if found is not None and found[0] is C and not C.flags.writeable:
            return found[1], found[2]
        one = one_joint_rows(C, cache)
        if len(self.boxes) > 8:
            self.boxes.clear()
        box = np.array([one.rows, one.columns, one.entries], dtype=float)
        box.setflags(write=False)
        found = (C, box, one.every_row)
        self.boxes[id(C)] = found
        return box, one.every_row


class _TorquePlan:
    """What the compiled torque tick needs for one task and constraint list.

    Made when the list changes (the same objects, in order: the same plan),
    with the kernel's packed workspace (:func:`~._closed_form_kernel.torque_layout`).
    """

    __slots__ = (
        "tasks",
        "constraints",
        "kinds",
        "rows",
        "weights",
        "potentials",
        "wrenching",
        "ws",
        "ints",
        "params",
        "out",
        "u_dot",
        "torque",
        "u_new",
        "z",
        "root",
        "B",
        "tau_max",
        "tau_max_of",
        "rating",
        "rating_of",
        "M_star",
        "M_star_of",
        "identity_of",
        "empty",
        "no_torque_limit",
        "default_weight",
        "robot",
        "task_list",
        "norms",
        "views",
        "lean",
    )

    def __init__(
        self,
        tasks: list[Task],
        constraints: list[Constraint],
        kinds: list[int],
        rows: list[tuple[Task, int, int, int]],
        nu: int,
        n_m: int,
        default_weight: np.ndarray,
        jacobians: list[np.ndarray] | None = None,
    ) -> None:
        self.tasks, self.constraints, self.kinds = tasks, constraints, kinds
        self.rows = rows  # (task, first row, end row in B, its index in weights)
        self.weights: list[np.ndarray | None] = [None] * len(rows)
        self.potentials = [t for t in tasks if isinstance(t, Potential)]
        # the tasks that may model contact wrenches (the others give none)
        self.wrenching = wrench_tasks(tasks)
        k = rows[-1][2] if rows else 0
        layout = kernel.torque_layout(k, nu, n_m, len(rows))
        self.ws = ws = np.zeros(layout["all"].stop)
        self.ints = np.array(
            [k, nu, n_m, int(bool(self.potentials)), len(rows)]
            + [end for _, _, end, _ in rows],
            dtype=np.int64,
        )
        self.task_list = tuple(row[0] for row in rows)  # for the residuals' names
        self.norms = ws[layout["norms"]]  # each task's residual at u_dot
        self.params: tuple[float, ...] | None = None  # as in ws[0:6]
        self.out = ws[layout["out"]]
        self.u_dot, self.torque = ws[layout["u_dot"]], ws[layout["torque"]]
        self.u_new = ws[layout["u_new"]]
        self.z, self.root = ws[layout["z"]], ws[layout["root"]]
        self.B = ws[layout["B"]].reshape(k, nu)
        # per task: (task, its rows of B and z (views), its index, row count)
        # per task: (task, its rows of B and z (views), its index, row count,
        # the function writing J and b in place or None); a writer that
        # leaves a constant J as it is finds it here, from ``jacobians``
        self.views: list[tuple[Task, np.ndarray, np.ndarray, int, int, Any]] = []
        for task, first, end, index in rows:
            writer = task._torque_row_writer() if jacobians is not None else None
            if writer is not None:
                assert jacobians is not None
                self.B[first:end] = jacobians[index]
            self.views.append(
                (task, self.B[first:end], self.z[first:end], index, end - first, writer)
            )
        self.tau_max, self.rating = ws[layout["tau_max"]], ws[layout["rating"]]
        self.tau_max[:] = np.inf
        self.rating[:] = np.inf
        # the read-only arrays tau_max and rating hold (_HELD_INF: inf, no
        # limit; None: a writeable one, copied again next tick)
        self.tau_max_of: np.ndarray | None = _HELD_INF
        self.rating_of: np.ndarray | None = _HELD_INF
        self.M_star: np.ndarray | None = None
        self.M_star_of: np.ndarray | None = None  # the torque weight it is for
        self.identity_of: np.ndarray | None = None  # torque rows known identity
        self.empty = np.zeros((0, nu))
        self.no_torque_limit = (_infinite(n_m, -1.0), _infinite(n_m, 1.0))
        self.default_weight = default_weight  # 1 / torque_max^2
        self.robot: MobileManipulator | None = None  # set by the controller
        # the robot's torque terms if the kernel may reduce the dynamics itself
        # (set by the controller: see ClosedFormController._torque_tick)
        self.lean: Any = None

    def matches(self, tasks: Sequence[Task], constraints: Sequence[Constraint]) -> bool:
        """The same tasks and constraints (the same objects, in order)?"""
        return same_objects(tasks, self.tasks) and same_objects(
            constraints, self.constraints
        )

    def set_weight(self, index: int, weight: np.ndarray) -> None:
        """Its task's rows of root <- sqrt(weight), kept while the same read-only."""
        _, first, end, _ = self.rows[index]
        self.root[first:end] = np.sqrt(weight)
        writeable = type(weight) is not np.ndarray or weight.flags.writeable
        self.weights[index] = None if writeable else weight

    @staticmethod
    def held(target: np.ndarray, source: np.ndarray) -> np.ndarray | None:
        """target[:] <- source; source if it is read-only (kept), else None."""
        target[:] = source
        return None if source.flags.writeable else source


_NO_BOX = np.zeros((3, 0))
_HELD_INF = np.zeros(0)  # marks a plan's ratings as inf (no such limit)
_EMPTY_ROWS: dict[int, np.ndarray] = {}
_INFINITE: dict[tuple[int, float], np.ndarray] = {}


def _empty_rows(nu: int) -> np.ndarray:
    """An empty (0, nu) matrix, shared."""
    found = _EMPTY_ROWS.get(nu)
    if found is None:
        found = _EMPTY_ROWS[nu] = np.zeros((0, nu))
    return found


def _infinite(n: int, sign: float) -> np.ndarray:
    """A shared (n,) array of sign * inf."""
    found = _INFINITE.get((n, sign))
    if found is None:
        found = _INFINITE[(n, sign)] = np.full(n, sign * np.inf)
    return found


_NO_VALUES = np.zeros(0)
_NO_MATRIX = np.zeros((0, 0))


class ClosedFormController(Controller):
    r"""Weighted damped pseudo-inverse, null-space gradient descent and α_s.

    Args:
        level: ``"velocity"`` (eq. 18) or ``"torque"`` (eq. 26).
        metric: W on u: ``"identity"``, ``"inertia"`` (:math:`\bar A`), a
            diagonal (nu,) or a (nu, nu) SPD matrix; default ``"identity"``
            at velocity level and ``"inertia"`` at torque level.
        damping: :math:`\lambda_{max}` of the damped inverse (0: none).
        singular_threshold: :math:`\sigma_0` below which damping starts.
        alpha_s_max: :math:`\alpha_{s,max}` (> 0).
        project_gradient: Use the paper's :math:`u_0` (projected gradient);
            False uses :math:`-K S^T\nabla\mathcal P` (velocity level).
        torque_weight: W of :math:`\bar M^\star` (n_motors,); default
            :math:`1/\Gamma_{max}^2`.
        scale_task_term: Keep the limits (default; see the module docstring:
            task term scaled where eq. 27 fails, joint dampers, torque
            saturation); False gives the closed form as written, whose
            command then exceeds them (reported, ``ok=False``).

    Raises:
        ControllerDefinitionError: for bad parameters.
    """

    _plain: bool = False  # set per instance: nothing the steady path skips overridden

    def __init__(
        self,
        level: Level = "velocity",
        metric: str | npt.ArrayLike | None = None,
        damping: float = 0.05,
        singular_threshold: float = 0.02,
        alpha_s_max: float = 1.0,
        project_gradient: bool = True,
        torque_weight: npt.ArrayLike | None = None,
        scale_task_term: bool = True,
    ) -> None:
        super().__init__(level)
        self.scale_task_term = bool(scale_task_term)
        self._metric_spec = metric
        err = ControllerDefinitionError
        self.damping = as_positive(damping, "damping", err, strict=False)
        self.singular_threshold = as_positive(
            singular_threshold, "singular_threshold", err, strict=False
        )
        self.alpha_s_max = as_positive(alpha_s_max, "alpha_s_max", err)
        self.project_gradient = bool(project_gradient)
        self.torque_weight = torque_weight_of(torque_weight)
        if isinstance(metric, str) or metric is None:
            _metric(metric or "identity", 1)
        else:  # its size is checked against the robot's nu in the loop
            _metric(metric, int(np.shape(metric)[0]) if np.ndim(metric) else 0)
        self._fixed_metric: tuple[int, _Metric] | None = None  # (nu, factor)
        self._structure: dict[int, OneJointRows] = {}  # one-joint rows by matrix
        self._box_indices: dict[
            int, tuple[OneJointRows, slice | np.ndarray, slice | np.ndarray]
        ] = {}  # their rows and columns, as slices where they are ranges
        self._qp: QPBackend | None = None  # stage 2 at torque level
        self._plan: _VelocityPlan | None = None  # the compiled velocity tick's
        self._fast_torque = (
            kernel is not None
            and self.scale_task_term
            and (metric is None or (isinstance(metric, str) and metric == "inertia"))
        )
        self._torque_plan: _TorquePlan | None = None  # the compiled torque tick's
        # identity or a constant metric (the scenarios' motor-rate metric)
        self._fast = (
            kernel is not None
            and self.scale_task_term
            and not (isinstance(metric, str) and metric != "identity")
        )
        # (ids of the task weights, the weights, sqrt stacked, as column, all 1)
        self._weight_cache: (
            tuple[tuple[int, ...], tuple[np.ndarray, ...], np.ndarray, np.ndarray, bool]
            | None
        ) = None
        # compute_command may go straight to the compiled ticks (not if a
        # subclass overrides what they stand for)
        cls = type(self)
        self._plain = all(
            getattr(cls, name) is getattr(ClosedFormController, name)
            for name in ("_compute", "_check_inputs", "_velocity_tick", "_torque_tick")
        )

    def compute_command(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        """See :meth:`Controller.compute_command`.

        A steady tick (a float dt in (0, inf), finite q and u, the compiled
        tick's plan made for these robot, tasks and constraints) goes
        straight to the compiled tick; any other tick, and one the compiled
        tick hands over (the reference path must take it) or fails, takes
        the base class's path, whose checks and fallbacks say what went
        wrong. A subclass that overrides ``_compute``, ``_check_inputs`` or
        the compiled ticks always takes the base path.
        """
        if self._plain:
            start = _clock()
            try:
                result = self._steady_tick(state, tasks, constraints, dt)
            except Exception:  # the base class's path says what went wrong
                result = None
            if result is not None:
                if type(result) is tuple:  # (command, status), checked finite
                    result[1]._with_solve_time(_clock() - start)
                    return result
                self._handed_over = True  # _compute needs not run the kernel again
                try:
                    return super().compute_command(state, tasks, constraints, dt)
                finally:
                    self.__dict__.pop("_handed_over", None)  # never kept past the tick
        return super().compute_command(state, tasks, constraints, dt)

    def _steady_tick(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> tuple[Command, Status] | bool | None:
        """The compiled tick of a steady tick: (command, status), or False or None.

        None: not a steady tick (nothing evaluated); False: the compiled tick
        ran and handed the tick over to the reference path. A command
        returned is finite (the kernels check it).
        """
        if type(dt) is not float or not 0.0 < dt < math.inf:
            return None
        if self.level == "velocity":
            if not self._fast:
                return None
            plan: _VelocityPlan | _TorquePlan | None = self._plan
        else:
            if not self._fast_torque:
                return None
            plan = self._torque_plan
        if (
            plan is None
            or state.robot is not plan.robot
            or not plan.matches(tasks, constraints)
            or not kernel.finite(state.q, state.u)
        ):
            return None
        if isinstance(plan, _VelocityPlan):
            result = self._velocity_tick(state, tasks, constraints, dt, plan)
        else:
            result = self._torque_tick(state, tasks, constraints, dt, plan=plan)
        return False if result is None else result

    # ------------------------------------------------------------ pieces
    def _sqrt_weights(
        self, weights: list[np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """Stacked square roots of the task weights (k,), as a column (k, 1), all 1?

        Reused while the tasks keep their weight arrays (read-only, see
        :attr:`wbc.tasks.Task.weight`: the same arrays mean the same values);
        a writeable weight (a task not derived from Task) is never reused.
        """
        key = tuple(map(id, weights))
        cached = self._weight_cache
        if cached is not None and cached[0] == key:
            return cached[2], cached[3], cached[4]
        root = np.sqrt(np.concatenate(weights)) if weights else np.zeros(0)
        column = root[:, None]
        unit = bool((root == 1.0).all())
        if not any(w.flags.writeable for w in weights):
            self._weight_cache = (key, tuple(weights), root, column, unit)
        return root, column, unit

    def _metric_factor(self, nu: int, dyn: ReducedDynamics | None) -> _Metric:
        """L with W = L L^T (identity, diagonal, constant or the inertia)."""
        spec = self._metric_spec
        if spec is None:
            spec = "identity" if self.level == "velocity" else "inertia"
        if isinstance(spec, str):
            if spec == "identity":
                return _IDENTITY
            assert spec == "inertia", spec
            if dyn is None:
                raise ControllerDefinitionError(
                    "metric 'inertia' needs the dynamics (torque level)"
                )
            L, info = lapack.dpotrf(dyn.A_bar, lower=1)
            if info != 0:
                L = np.linalg.cholesky(dyn.A_bar)  # raises: A_bar is not SPD
            L_inv, info = lapack.dtrtri(L, lower=1)
            if info != 0:
                L_inv = np.linalg.inv(L)
            return _Metric(L=L, L_inv=L_inv)
        if self._fixed_metric is None or self._fixed_metric[0] != nu:
            W = _metric(spec, nu)
            assert not isinstance(W, str)
            self._fixed_metric = (nu, _Metric.of(W))
        return self._fixed_metric[1]

    # ------------------------------------------------------------ main
    def _compute(
        self,
        state: RobotState,
        tasks: list[Task],
        constraints: list[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        if self.__dict__.pop("_handed_over", False):
            pass  # the compiled tick ran in compute_command and handed it over
        elif self._fast and self.level == "velocity":
            compiled = self._velocity_tick(state, tasks, constraints, dt)
            if compiled is not None:
                return compiled
        elif self._fast_torque and self.level == "torque":
            compiled = self._torque_tick(state, tasks, constraints, dt)
            if compiled is not None:
                return compiled
        robot = state.robot
        nu = robot.nu
        level = self.level
        torque_level = level == "torque"

        # the task rows: J (k, nu) and b (k,), potentials apart
        potentials: list[Potential] = []
        jacobians: list[np.ndarray] = []
        targets: list[np.ndarray] = []
        weights: list[np.ndarray] = []
        named: list[tuple[str, np.ndarray, np.ndarray]] = []
        for task in tasks:
            if isinstance(task, Potential):
                potentials.append(task)
                continue
            J = task.compute_jacobian(state)
            if type(J) is not np.ndarray or J.dtype != np.float64:
                J = np.asarray(J, dtype=float)
            if torque_level:
                b = task.compute_desired_acceleration(state) - task.compute_drift(state)
            else:
                b = task.compute_desired_velocity(state)
            if type(b) is not np.ndarray or b.dtype != np.float64:
                b = np.asarray(b, dtype=float)
            jacobians.append(J)
            targets.append(b)
            w = task.weight
            if type(w) is not np.ndarray:
                w = np.asarray(w, dtype=float)  # writeable: never cached
            weights.append(w)
            named.append((task.name, J, b))

        # dynamics (torque level): Γ = Γ_0 + T u_dot, eq. 25 through M*
        dyn: ReducedDynamics | None = None
        torque_map: tuple[np.ndarray, np.ndarray] | None = None
        n_bar_c = np.zeros(0)
        if torque_level:
            dyn = fast_reduced_dynamics(state)
            wrenches = tuple(w for t in tasks for w in t.external_wrenches(state))
            n_bar_c = dyn.n_bar
            if wrenches:
                n_bar_c = n_bar_c + state.S.T @ generalized_wrench_force(
                    state, wrenches
                )
            weight = (
                self.torque_weight
                if self.torque_weight is not None
                else _robot_terms(robot).default_weight  # 1 / torque_max^2
            )
            M_star = _actuation_inverse(robot, dyn.M_bar, weight)
            torque_map = (M_star @ n_bar_c, M_star @ dyn.A_bar)

        # eq. 18 / 26: c_op = B* z, c_red = (I - B* B) c_0
        metric = self._metric_factor(nu, dyn)
        inverse: _DampedInverse | None = None
        root, column, unit = self._sqrt_weights(weights)
        if root.shape[0]:
            if len(jacobians) == 1:
                B, z = jacobians[0], targets[0]
            else:
                B, z = np.concatenate(jacobians), np.concatenate(targets)
            if not unit:  # rows scaled by the square roots of the weights
                B = B * column
                z = z * root
            inverse = _DampedInverse(
                metric.columns(B), self.damping, self.singular_threshold
            )
            c_op = metric.down(inverse.apply(z))
        else:
            c_op = np.zeros(nu)

        def project(x: np.ndarray) -> np.ndarray:
            r""":math:`(I - \bar B^\star\bar B)x`."""
            if inverse is None:
                return x
            w = metric.up(x)
            return metric.down(w - inverse.apply(inverse.C @ w))

        def project_transpose(g: np.ndarray) -> np.ndarray:
            r""":math:`(I - \bar B^\star\bar B)^Tg`."""
            if inverse is None:
                return g
            y = metric.dual_up(g)
            return metric.dual_down(y - inverse.C.T @ inverse.apply_transpose(y))

        c_red: np.ndarray | None = None
        if potentials:
            c0 = np.zeros(nu)
            for p in potentials:
                if torque_level:
                    c0 += p.compute_desired_acceleration(state)
                else:
                    g = p.compute_reduced_gradient(state)
                    c0 -= p.gain * (
                        project_transpose(g) if self.project_gradient else g
                    )
            c_red = project(c0)

        # the constraints' bounds, once
        blocks: list[tuple[Constraint, Bounds]] = []
        for constraint in constraints:
            bounds = constraint.compute_bounds(state, dt)
            if bounds is None or bounds.C.shape[0] == 0:
                continue
            if not torque_level and bounds.variable == "torque":
                continue
            blocks.append((constraint, bounds))

        # §IV.B α_s on the motor rates (velocity) or torques (torque level)
        found: np.ndarray | None = None
        if torque_level:
            for c in constraints:
                if _kind(c) == _TORQUE:
                    assert isinstance(c, MotorTorqueLimit)
                    value = c.torque_max
                    found = value if found is None else np.minimum(found, value)
        else:  # the rating, and the rates' bounds as given (held to the tick's end)
            for c in constraints:
                if _kind(c) == _MOTOR_VELOCITY:
                    assert isinstance(c, MotorVelocityLimit)
                    value = c.rate_max
                    found = value if found is None else np.minimum(found, value)
            n = robot.n_motors  # the motor rows (pivot rows may follow them)
            for c, b in blocks:
                if _kind(c) == _MOTOR_VELOCITY:
                    value = np.minimum(-b.lower[:n], b.upper[:n])
                    found = value if found is None else np.minimum(found, value)
        c_limit = np.full(robot.n_motors, np.inf) if found is None else found

        def paper_alpha(c_op: np.ndarray) -> float:
            if c_red is None:
                return float(self.alpha_s_max)
            if torque_level:
                assert torque_map is not None
                return redundancy_scaling(
                    torque_map[0] + torque_map[1] @ c_op,
                    torque_map[1] @ c_red,
                    c_limit,
                    self.alpha_s_max,
                )
            M = state.motor_rate_map
            return redundancy_scaling(M @ c_op, M @ c_red, c_limit, self.alpha_s_max)

        saturated = ""
        if not self.scale_task_term:
            alpha = paper_alpha(c_op)
            v = c_op if c_red is None else c_op + alpha * c_red
        elif torque_level:
            assert torque_map is not None
            limits = self._torque_rows(state, dt, blocks, torque_map)
            v, alpha = self._scaled(
                limits.motor(), limits.v_s, c_op, c_red, paper_alpha
            )
            v, saturated = self._project_into_limits(limits, metric, inverse, v)
        else:
            v, alpha = self._velocity_within_limits(state, blocks, c_op, c_red, found)

        # the command
        if torque_level:
            assert torque_map is not None and dyn is not None
            u_dot = v
            torque = torque_map[0] + torque_map[1] @ u_dot
            if self.scale_task_term:
                u_dot, torque, clipped = self._clip_torque(
                    state, dt, constraints, dyn, n_bar_c, u_dot, torque
                )
                saturated = clipped or saturated
            command = Command(
                u=state.u + dt * u_dot, level="torque", u_dot=u_dot, torque=torque
            )
        else:
            u_dot, torque = np.zeros(0), np.zeros(0)
            command = Command(u=v, level="velocity")

        # the status: violations, active rows, residuals
        u_new = command.u
        rows = _task_rows(named, potentials, state, torque_level)
        x_u = u_dot if torque_level else u_new
        status = _status(
            blocks,
            None,
            [],
            u_new,
            u_dot if torque_level else None,
            torque,
            dt,
            alpha,
            lambda: _residuals(rows, x_u),
            saturated,
            u_prev=state.u,
        )
        return command, status

    # ------------------------------------------------------------ fast path
    def _velocity_plan(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
    ) -> _VelocityPlan | None:
        """The plan of the compiled tick, or None where it does not apply.

        It applies at velocity level with the identity or a constant metric and the task
        term scaled, with at most one joint damper and one motor velocity
        limit (others are only checked for the status).
        """
        plan = self._plan
        if plan is not None and plan.matches(tasks, constraints):
            return plan
        rows: list[tuple[Task, int, int, int]] = []
        jacobians: list[np.ndarray] = []
        start = 0
        for task in tasks:
            if isinstance(task, Potential):
                continue
            J = task.compute_jacobian(state)
            k = int(np.shape(J)[0])
            rows.append((task, start, start + k, len(rows)))
            jacobians.append(J)
            start += k
        kinds = [_kind(c) for c in constraints]
        if kinds.count(_JOINT) > 1 or kinds.count(_MOTOR_VELOCITY) > 1:
            return None
        joint = kinds.index(_JOINT) if _JOINT in kinds else -1
        motor = kinds.index(_MOTOR_VELOCITY) if _MOTOR_VELOCITY in kinds else -1
        robot = state.robot
        potentials = [t for t in tasks if isinstance(t, Potential)]
        plan = _VelocityPlan(
            list(tasks),
            list(constraints),
            rows,
            potentials,
            robot.nu,
            joint,
            motor,
            robot.n_motors,
            jacobians,
        )
        plan.set_metric(self._metric_factor(robot.nu, None))
        plan.robot = robot
        self._plan = plan
        return plan

    def _velocity_tick(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
        plan: _VelocityPlan | None = None,
    ) -> tuple[Command, Status] | None:
        r"""The velocity-level tick by :func:`~._closed_form_kernel.velocity_tick`.

        The same command and status as the reference path (the rest of
        :meth:`_compute`), tested against it; None when the kernel does not
        apply (the reference path then runs). ``plan``: the plan, already
        known to match the tasks and constraints. Tasks and a joint damper
        that write their rows in place (``_velocity_row_writer``,
        ``_bounds_writer``) write them into the workspace.
        """
        if plan is None:
            plan = self._velocity_plan(state, tasks, constraints)
            if plan is None:
                return None
        weights = plan.weights
        for task, B_rows, z_rows, index, k, writer in plan.views:
            if writer is not None:
                writer(state, B_rows, z_rows)
            else:
                J = task.compute_jacobian(state)
                b = task.compute_desired_velocity(state)
                if J.shape[0] != k:
                    self._plan = None
                    return None
                B_rows[...] = J
                z_rows[...] = b
            w = task.weight
            if w is not weights[index]:
                plan.set_weight(index, w)
        n_project = 0
        extra: list[tuple[str, np.ndarray, np.ndarray]] = []  # for the residuals
        if plan.potentials:
            gradient = plan.gradient
            gradient[:] = 0.0
            for p, (how, writer, b) in zip(plan.potentials, plan.reuse, strict=True):
                if how == 2:  # b = 0 - K g written: K g is -b, bit for bit
                    writer(state, _NO_MATRIX, b)
                    np.subtract(gradient, b, out=gradient)
                    extra.append((p.name, p.compute_jacobian(state), b.copy()))
                    continue
                g = p.compute_reduced_gradient(state)
                gradient += p.gain * g
                if how == 1:  # compute_desired_velocity's floats, g not found again
                    b = p.compute_reference_velocity(state) - p.gain * g
                    extra.append((p.name, p.compute_jacobian(state), b))
                else:
                    _task_rows(extra, (p,), state, False)
            n_project = 2 if self.project_gradient else 1
        params = (self.damping, self.singular_threshold, self.alpha_s_max)
        if params != plan.params:
            plan.ws[0:3] = params
            plan.params = params
        blocks: list[tuple[Constraint, Bounds]] = []
        slots: list[int] = []  # of each block's excess in out (-1: not there)
        joint_bounds = motor_bounds = None
        joint, motor = plan.joint, plan.motor
        written = plan.joint_written
        index = 0
        for constraint in constraints:
            if index == joint and written is not None:
                written[0](state, dt, written[1].lower, written[1].upper)
                joint_bounds = written[1]
                slots.append(1)
                blocks.append((constraint, joint_bounds))
                index += 1
                continue
            bounds = constraint.compute_bounds(state, dt)
            if bounds is not None and bounds[3] != "torque" and bounds[0].shape[0]:
                if index == joint:
                    joint_bounds = bounds
                    slots.append(1)
                elif index == motor:
                    motor_bounds = bounds
                    slots.append(2)
                else:
                    slots.append(-1)
                blocks.append((constraint, bounds))
            index += 1
        box, j_lower, j_upper = _NO_BOX, _NO_VALUES, _NO_VALUES
        if written is not None:
            box, j_lower, j_upper = written[2], written[1].lower, written[1].upper
        elif joint_bounds is not None:
            C, j_lower, j_upper, variable = joint_bounds
            if variable != "u":
                return None
            if C is plan.box_of:  # the same read-only rows as last tick
                box = plan.last_box
            else:
                box, every = plan.box(C, self._structure)
                if not every:
                    return None
                if not C.flags.writeable:
                    plan.box_of, plan.last_box = C, box
            if not plan.joint_tried:  # from the next tick: bounds written in place
                plan.joint_tried = True
                self._write_joint_bounds(plan, constraints[joint], joint_bounds, box)
        C_motor, m_lower, m_upper, n_m = _NO_MATRIX, _NO_VALUES, _NO_VALUES, 0
        if motor_bounds is not None:
            C_motor, m_lower, m_upper, variable = motor_bounds
            if variable != "u":
                return None
            limit = constraints[motor]
            assert isinstance(limit, MotorVelocityLimit)
            rating = limit.rate_max
            if rating is not plan.rating_of:
                plan.rating[:] = rating
                plan.rating_of = None if rating.flags.writeable else rating
            n_m = plan.n_motors
        if n_m != plan.counts[0] or n_project != plan.counts[1]:  # ints[2:4]
            plan.ints[2], plan.ints[3] = n_m, n_project
            plan.counts = (n_m, n_project)
        code = kernel.NOT_FINITE
        try:
            code = kernel.velocity_tick(
                plan.ws, plan.ints, box, C_motor, m_lower, m_upper, j_lower, j_upper
            )
        except (TypeError, ValueError):  # arrays numba does not take: reference
            pass
        if code != kernel.SOLVED:
            return None
        values = plan.out.tolist()  # alpha_s, joint, motor excess, wrong sign
        u_new = plan.u.copy()
        command = steady_command(u_new, "velocity")
        norms = plan.norms.tolist()
        task_list = plan.task_list

        def residuals() -> dict[str, float]:
            return _compiled_residuals(task_list, norms, extra, u_new)

        past = values[3] > 0.0
        if not past and -1 not in slots:  # every block's excess found
            return command, _known_status(blocks, slots, values, residuals)
        return command, _status(
            blocks,
            slots,
            values,
            u_new,
            None,
            _NO_VALUES,
            dt,
            values[0],
            residuals,
            past=past,
            u_prev=state.u,
        )

    @staticmethod
    def _write_joint_bounds(
        plan: _VelocityPlan, damper: Constraint, bounds: Bounds, box: np.ndarray
    ) -> None:
        """Let the joint damper write its bounds into the plan, if it can.

        From its ``_bounds_writer`` (None: it cannot); its C, the same every
        tick, is this tick's.
        """
        writer = damper._bounds_writer()
        if writer is None or bounds.variable != "u":
            return
        lower = np.empty(bounds.lower.shape)
        upper = np.empty(bounds.upper.shape)
        plan.joint_written = (writer, Bounds(bounds.C, lower, upper, "u"), box)

    def _torque_tick(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
        retry: bool = True,
        plan: _TorquePlan | None = None,
    ) -> tuple[Command, Status] | None:
        r"""The torque-level tick by :func:`~._closed_form_kernel.torque_tick`.

        The inertia metric, at most one motor torque (identity rows), motor
        velocity, joint damper and motor acceleration limit (others only for
        the status); the ticks where stage 1 leaves every row and rating
        kept. The same command and status as the reference path (the rest of
        :meth:`_compute`), tested against it; None otherwise (the reference
        path then runs, stages 2 and 3 included). When no constraint may read
        the dynamics (``plan.lean``), CRBA and RNEA come after the
        constraints and are reduced (eq. 25) in the compiled call
        (:func:`~._closed_form_kernel.reduced_torque_tick`), kept on the state
        unwrapped (:attr:`RobotState.computed_dynamics` wraps them).
        """
        if plan is None:  # else known to match
            plan = self._torque_plan
            if plan is not None and not plan.matches(tasks, constraints):
                plan = None
        if plan is None:
            kinds = [_kind(c) for c in constraints]
            if any(kinds.count(k) > 1 for k in _LIMIT_KINDS):
                return None
            plan = self._new_torque_plan(state, tasks, constraints, kinds)
        kinds = plan.kinds
        robot = state.robot
        weights = plan.weights
        for task, B_rows, z_rows, index, k, writer in plan.views:
            if writer is not None:  # J and b = acceleration - drift in place
                writer(state, B_rows, z_rows)
                w = task.weight
                if w is not weights[index]:
                    plan.set_weight(index, w)
                continue
            J = task.compute_jacobian(state)
            acceleration = task.compute_desired_acceleration(state)
            drift = task.compute_drift(state)
            if J.shape[0] != k:  # a task changed its row count
                if not retry:
                    return None
                self._new_torque_plan(state, tasks, constraints, kinds)
                return self._torque_tick(state, tasks, constraints, dt, retry=False)
            B_rows[...] = J
            np.subtract(acceleration, drift, out=z_rows)  # b, as the reference
            w = task.weight
            if w is not weights[index]:
                plan.set_weight(index, w)
        # the dynamics in the kernel, after the constraints, if they never
        # read them (plan.lean): the same floats as fast_reduced_dynamics'
        lean = plan.lean
        dyn: ReducedDynamics | None = None
        if (
            lean is None
            or type(state) is not RobotState
            or state._dynamics is not None
            or state._raw_dynamics is not None
        ):
            dyn = fast_reduced_dynamics(state)
            n_bar_c, M_bar = dyn.n_bar, dyn.M_bar
        else:
            n_bar_c, M_bar = _NO_VALUES, lean.constant_M_bar
        if plan.wrenching:
            wrenches = gathered_wrenches(plan.wrenching, state)
            if wrenches:
                n_bar_c = n_bar_c + state.S.T @ generalized_wrench_force(
                    state, wrenches
                )
        weight = self.torque_weight
        if weight is None:
            weight = plan.default_weight
        M_star = plan.M_star
        if M_star is None or weight is not plan.M_star_of:
            M_star = _actuation_inverse(robot, M_bar, weight)
            if robot.platform.n_steered == 0 and not weight.flags.writeable:
                plan.M_star, plan.M_star_of = M_star, weight  # constant
        potentials = plan.potentials
        c_0 = _NO_VALUES
        if potentials:
            c_0 = np.zeros(robot.nu)
            for p in potentials:
                c_0 = c_0 + p.compute_desired_acceleration(state)
        params = (
            self.damping,
            self.singular_threshold,
            self.alpha_s_max,
            dt,
            BRAKING_TIME,
            HOLD_TOLERANCE,
        )
        if params != plan.params:
            plan.ws[0:6] = params
            plan.params = params
        blocks: list[tuple[Constraint, Bounds]] = []
        slots: list[int] = []  # of each block's excess in out (-1: not there)
        found: list[Bounds | None] = [None] * 5  # by kind (at most one each)
        for constraint, kind in zip(constraints, kinds, strict=True):
            bounds = constraint.compute_bounds(state, dt)
            if bounds is None or bounds.C.shape[0] == 0:
                continue
            blocks.append((constraint, bounds))
            if kind != _OTHER:
                found[kind] = bounds
                slots.append(_EXCESS_SLOT[kind])
            else:
                slots.append(-1)
        empty = plan.empty
        C_v, C_j, C_a = empty, empty, empty
        v_lower = v_upper = j_lower = j_upper = a_lower = a_upper = _NO_VALUES
        tau_lower, tau_upper = plan.no_torque_limit
        b = found[_TORQUE]
        if b is not None:
            if b.variable != "torque":
                return None
            C = b.C
            if C is not plan.identity_of:
                if not (is_identity_rows(C) or _is_identity(C)):
                    return None
                plan.identity_of = None if C.flags.writeable else C
            tau_lower, tau_upper = b.lower, b.upper
            limit = constraints[kinds.index(_TORQUE)]
            assert isinstance(limit, MotorTorqueLimit)
            if limit.torque_max is not plan.tau_max_of:
                plan.tau_max_of = plan.held(plan.tau_max, limit.torque_max)
        elif plan.tau_max_of is not _HELD_INF:
            plan.tau_max[:] = np.inf
            plan.tau_max_of = _HELD_INF
        b = found[_MOTOR_VELOCITY]
        if b is not None:
            if b.variable != "u":
                return None
            C_v, v_lower, v_upper = b.C, b.lower, b.upper
            velocity = constraints[kinds.index(_MOTOR_VELOCITY)]
            assert isinstance(velocity, MotorVelocityLimit)
            if velocity.rate_max is not plan.rating_of:
                plan.rating_of = plan.held(plan.rating, velocity.rate_max)
        elif plan.rating_of is not _HELD_INF:
            plan.rating[:] = np.inf
            plan.rating_of = _HELD_INF
        b = found[_JOINT]
        if b is not None:
            if b.variable != "u":
                return None
            C_j, j_lower, j_upper = b.C, b.lower, b.upper
        b = found[_ACCELERATION]
        if b is not None:
            if b.variable != "u_dot":
                return None
            C_a, a_lower, a_upper = b.C, b.lower, b.upper
        code = kernel.NOT_FINITE
        try:
            if dyn is None:
                assert lean is not None
                q, nu = state.q, robot.nu
                model, data = robot.model, lean.data
                A = pin.crba(model, data, q)  # a copy; its upper triangle is valid
                bias = pin.rnea(model, data, q, state.v, lean.zero_drift)
                reduced = np.empty((nu + 1, nu))  # [A_bar; n_bar]
                code = kernel.reduced_torque_tick(
                    plan.ws, plan.ints, A, bias, state.S, lean.columns, reduced,
                    M_star, state.u, c_0, tau_lower, tau_upper, C_v, v_lower,
                    v_upper, C_j, j_lower, j_upper, C_a, a_lower, a_upper,
                )  # fmt: skip
                # reduced: wrapped as fast_reduced_dynamics stores them when read
                state._raw_dynamics = (A, reduced, M_bar)
            else:
                code = kernel.torque_tick(
                    plan.ws, plan.ints, dyn.A_bar, n_bar_c, M_star, state.u, c_0,
                    tau_lower, tau_upper, C_v, v_lower, v_upper, C_j, j_lower,
                    j_upper, C_a, a_lower, a_upper,
                )  # fmt: skip
        except (TypeError, ValueError):  # arrays numba does not take: reference
            pass
        if code != kernel.SOLVED:
            return None
        values = plan.out.tolist()  # alpha_s, the excess by kind, wrong sign
        u_dot, torque = plan.u_dot.copy(), plan.torque.copy()
        u_new = plan.u_new.copy()  # u + dt u_dot
        command = steady_command(u_new, "torque", u_dot, torque)
        norms = plan.norms.tolist()
        extra = _task_rows([], potentials, state, True) if potentials else []
        task_list = plan.task_list

        def residuals() -> dict[str, float]:
            return _compiled_residuals(task_list, norms, extra, u_dot)

        past = values[5] > 0.0
        if not past and -1 not in slots:  # every block's excess found
            return command, _known_status(blocks, slots, values, residuals)
        return command, _status(
            blocks,
            slots,
            values,
            u_new,
            u_dot,
            torque,
            dt,
            values[0],
            residuals,
            past=past,
        )

    def _new_torque_plan(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        kinds: list[int],
    ) -> _TorquePlan:
        """The compiled torque tick's plan for these tasks (their rows now)."""
        rows: list[tuple[Task, int, int, int]] = []
        jacobians: list[np.ndarray] = []
        start = 0
        for task in tasks:
            if isinstance(task, Potential):
                continue
            J = task.compute_jacobian(state)
            k = int(np.shape(J)[0])
            rows.append((task, start, start + k, len(rows)))
            jacobians.append(J)
            start += k
        robot = state.robot
        plan = _TorquePlan(
            list(tasks),
            list(constraints),
            kinds,
            rows,
            robot.nu,
            robot.n_motors,
            _robot_terms(robot).default_weight,
            jacobians,
        )
        plan.robot = robot
        terms = _robot_terms(robot)
        if (  # the kernel reduces the dynamics after the constraints
            terms.constant_M_bar is not None
            and not plan.potentials
            and not plan.wrenching
            and all(type(c) in DYNAMICS_FREE for c in constraints)
        ):
            if terms.reduce_terms is None:
                _reduce_terms(terms, robot)  # (S's pattern in terms.columns)
            plan.lean = terms
        self._torque_plan = plan
        return plan

    # ------------------------------------------------------------ limits
    def _torque_rows(
        self,
        state: RobotState,
        dt: float,
        blocks: list[tuple[Constraint, Bounds]],
        torque_map: tuple[np.ndarray, np.ndarray],
    ) -> _TorqueLevelRows:
        r"""The limits of the torque level as rows on :math:`\dot u`, built once."""
        nu = state.robot.nu
        parts: list[_Rows] = []
        kinds: list[int] = []
        owners: list[str] = []
        v_s = self._into_velocity_limits(state, dt, blocks)
        for c, b in blocks:
            kind = _ROW_KIND[_kind(c)]
            if kind < 0:
                continue
            if (
                kind == 0
                and b.variable == "torque"
                and (is_identity_rows(b.C) or _is_identity(b.C))
            ):
                r = _Rows(torque_map[0], torque_map[1], b.lower, b.upper)
            else:
                found = _on_v(b, "torque", state, dt, torque_map)
                if found is None:
                    continue
                r = found
            if kind == 1:  # from the start point: rows broken there get no worse
                r = r.relaxed_at(v_s)
            parts.append(r)
            kinds.append(kind)
            owners.append(c.name)
        # motor torque and velocity rows first (read by ``motor()``)
        if any(a >= 2 and b < 2 for a, b in zip(kinds, kinds[1:], strict=False)):
            order = sorted(range(len(parts)), key=lambda k: kinds[k] >= 2)
            parts = [parts[k] for k in order]
            kinds = [kinds[k] for k in order]
            owners = [owners[k] for k in order]
        return _TorqueLevelRows(_Rows.stack(parts, nu), parts, kinds, owners, v_s)

    def _scaled(
        self,
        motor: _Rows | None,
        v_s: np.ndarray,
        c_op: np.ndarray,
        c_red: np.ndarray | None,
        paper_alpha: Callable[[np.ndarray], float],
    ) -> tuple[np.ndarray, float]:
        r"""Stage 1: :math:`v = c_{op} + \alpha_s c_{red}` within the motor rows.

        Motor rows that hold at the start point :math:`v_s` (torque level:
        the acceleration that brings u within the motor velocity limits) are
        kept, rows broken there get no worse; the task term is scaled from
        :math:`v_s` if it breaks one (then :math:`\alpha_s = 0`).
        """
        alpha = paper_alpha(c_op)
        if motor is None or motor.G.shape[0] == 0:
            return (c_op if c_red is None else c_op + alpha * c_red), alpha
        rows = motor.relaxed_at(v_s)
        fit = rows.fraction(v_s, c_op)
        if fit < 1.0:  # eq. 27 fails: the task term slows down, no redundancy
            return v_s + fit * (c_op - v_s), 0.0
        if c_red is None or alpha <= 0.0:
            return c_op, alpha
        alpha *= rows.fraction(c_op, c_op + alpha * c_red)
        return c_op + alpha * c_red, alpha

    def _into_velocity_limits(
        self, state: RobotState, dt: float, blocks: list[tuple[Constraint, Bounds]]
    ) -> np.ndarray:
        r""":math:`\dot u` that scales u into the motor velocity limits in one tick.

        And brakes on top, :math:`u^+ = s\,(1 - \Delta t/T_b)\,u`, so that the
        task term, scaled from there, never finds a motor row already tight.
        """
        u = state.u
        if not u.dot(u) > 0.0 and not u.any():  # at rest (the dot skips any())
            return np.zeros_like(u)
        fit = 1.0
        for c, b in blocks:
            if _kind(c) == _MOTOR_VELOCITY:
                rates = np.abs(b.C.dot(u))
                c_max = np.minimum(-b.lower, b.upper)
                over = rates > c_max
                if over.any():
                    fit = min(fit, float((c_max[over] / rates[over]).min()))
        brake = max(0.0, 1.0 - dt / BRAKING_TIME)
        return (fit * brake - 1.0) * u / dt

    def _velocity_within_limits(
        self,
        state: RobotState,
        blocks: list[tuple[Constraint, Bounds]],
        c_op: np.ndarray,
        c_red: np.ndarray | None,
        c_max: np.ndarray | None,
    ) -> tuple[np.ndarray, float]:
        r"""Stages 1 and 2, velocity level: scale into :math:`|Mu| \le c_{max}`, clamp.

        From rest, the task term keeps the fraction
        :math:`s = \min(1, \min_i c_{max,i}/|Mc_{op}|_i)`; with s = 1,
        :math:`\alpha_s` of §IV.B. Then the arm joints are clamped.
        """
        alpha = float(self.alpha_s_max)
        if c_max is None:
            u = c_op if c_red is None else c_op + alpha * c_red
        else:
            M = state.motor_rate_map
            M_c_op = M.dot(c_op)
            ratio = np.abs(M_c_op)
            np.maximum(ratio, 1e-300, out=ratio)
            np.divide(c_max, ratio, out=ratio)
            fit = float(ratio.min())
            extra = self._extra_motor_rows(state, blocks)
            if extra is not None:  # rows after the motor rows, from rest
                fit = min(
                    fit, _ratio(np.zeros(extra[1].shape), extra[0] @ c_op, *extra[1:])
                )
            if fit < 1.0:  # eq. 27 fails: the task term slows down, no redundancy
                u, alpha = fit * c_op, 0.0
            elif c_red is None:
                u = c_op
            else:
                alpha = redundancy_scaling(M_c_op, M @ c_red, c_max, alpha)
                if extra is not None:
                    E = extra[0]
                    alpha = min(alpha, _ratio(E @ c_op, E @ c_red, *extra[1:]))
                u = c_op + alpha * c_red
        return self._clamp_arm(blocks, c_op.shape[0], u), alpha

    @staticmethod
    def _extra_motor_rows(
        state: RobotState, blocks: list[tuple[Constraint, Bounds]]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Rows of the MotorVelocityLimits after their n_motors motor rows.

        The end-of-tick rows of a steered base and the castors' pivot rows
        (see :meth:`MotorVelocityLimit.compute_bounds`): ``(C, lower, upper)``
        stacked, or None.
        """
        n = state.robot.n_motors
        found = [
            (b.C[n:], b.lower[n:], b.upper[n:])
            for c, b in blocks
            if _kind(c) == _MOTOR_VELOCITY and b.C.shape[0] > n
        ]
        if not found:
            return None
        if len(found) == 1:
            return found[0]
        return (
            np.vstack([f[0] for f in found]),
            np.concatenate([f[1] for f in found]),
            np.concatenate([f[2] for f in found]),
        )

    def _box_index(
        self, one: OneJointRows
    ) -> tuple[slice | np.ndarray, slice | np.ndarray]:
        """Rows and columns of one-joint rows, as slices where they are ranges."""
        found = self._box_indices.get(id(one))
        if found is not None and found[0] is one:
            return found[1], found[2]

        def index(values: np.ndarray) -> slice | np.ndarray:
            n = values.shape[0]
            if n and bool((values == np.arange(values[0], values[0] + n)).all()):
                return slice(int(values[0]), int(values[0]) + n)
            return values

        rows, columns = index(one.rows), index(one.columns)
        if len(self._box_indices) > 64:
            self._box_indices.clear()
        self._box_indices[id(one)] = (one, rows, columns)
        return rows, columns

    def _clamp_arm(
        self, blocks: list[tuple[Constraint, Bounds]], nu: int, u: np.ndarray
    ) -> np.ndarray:
        """Stage 2, velocity level: arm joint rates into their dampers and motors."""
        joint_boxes: list[tuple[type, Bounds]] = []
        motor_boxes: list[tuple[type, Bounds]] = []
        for c, b in blocks:
            if b.variable != "u":
                continue
            k = _kind(c)
            if k == _JOINT:
                joint_boxes.append((JointPositionLimit, b))
            elif k == _MOTOR_VELOCITY:
                motor_boxes.append((MotorVelocityLimit, b))
        boxes = joint_boxes + motor_boxes  # motors win
        if len(joint_boxes) <= 1 and len(motor_boxes) <= 1:
            u = np.array(u)
            for kind, bounds in boxes:
                one = one_joint_rows(bounds.C, self._structure)
                if not one.rows.size:
                    continue
                if not one.simple:
                    box = single_joint_box(
                        [(c, b) for c, b in blocks if b is bounds],
                        kind,
                        nu,
                        self._structure,
                    )
                    assert box is not None
                    u = np.minimum(np.maximum(u, box[0]), box[1])
                    continue
                rows, j = self._box_index(one)
                if one.every_row:
                    lo, hi = bounds.lower, bounds.upper
                else:
                    lo, hi = bounds.lower[rows], bounds.upper[rows]
                if not one.unit:
                    lo, hi = lo / one.entries, hi / one.entries
                if isinstance(j, slice):  # a view: clamped in place
                    view = u[j]
                    np.minimum(view, hi, out=view)
                    np.maximum(view, lo, out=view)
                else:  # an inverted box gives its lower bound:
                    u[j] = np.maximum(np.minimum(u[j], hi), lo)
            return u
        joints = single_joint_box(blocks, JointPositionLimit, nu, self._structure)
        motors = single_joint_box(blocks, MotorVelocityLimit, nu, self._structure)
        if joints is not None:
            u = np.minimum(np.maximum(u, joints[0]), joints[1])
        if motors is not None:
            u = np.minimum(np.maximum(u, motors[0]), motors[1])
        return u

    def _project_into_limits(
        self,
        limits: _TorqueLevelRows,
        metric: _Metric,
        inverse: _DampedInverse | None,
        v: np.ndarray,
    ) -> tuple[np.ndarray, str]:
        r"""Stage 2, torque level: the nearest :math:`\dot u` within the limits.

        Only when the stage-1 result :math:`\dot u_1` breaks one of the rows
        (motor torques, motor velocities relaxed to the start point, joint
        dampers, motor accelerations; all on :math:`\dot u`):
        :math:`\dot u = \dot u_1 +
        L^{-T}d` with

        .. math::

            \min_d \|\bar BL^{-T}d\|^2 + \epsilon\|d\|^2
            \quad\text{s.t. the rows,}

        a small QP (nu variables): the other joints take over the task where a
        limit holds some back. If it has no solution the acceleration rows,
        then the joint dampers, then the motor velocity rows become
        penalties; if it still has none,
        :math:`\dot u_1` is kept (and stage 3 clips the torques). Returns
        :math:`\dot u` and a message naming the motor torque limits that
        :math:`\dot u_1` broke ("" if none).
        """
        nu = v.shape[0]
        rows, parts, owners = limits.rows, limits.parts, limits.owners
        if not parts:
            return v, ""
        value = rows.a + rows.G.dot(v)
        scale = 1.0 + np.minimum(np.abs(rows.upper), np.abs(rows.lower))
        scale[~np.isfinite(scale)] = 1.0
        broken = (value > rows.upper + HOLD_TOLERANCE * scale) | (
            value < rows.lower - HOLD_TOLERANCE * scale
        )
        if not broken.any():
            return v, ""  # no limit broken: eq. 26 as it is
        kind_of = limits.kind_of
        saturated: list[str] = []
        excess, start = 0.0, 0
        for part, kind, name in zip(parts, limits.kinds, owners, strict=True):
            stop = start + part.a.shape[0]
            if kind == 0 and broken[start:stop].any():
                over = np.maximum(value - rows.upper, rows.lower - value)[start:stop]
                excess = max(excess, float(over.max()))
                if name not in saturated:
                    saturated.append(name)
            start = stop
        message = (
            f"closed form saturates {', '.join(repr(n) for n in saturated)} "
            f"(eq. 26 violates it by {excess:.3g})"
            if saturated
            else ""
        )
        G_w = metric.columns(rows.G)  # rows on d
        room_up, room_down = rows.upper - value, value - rows.lower
        C = inverse.C if inverse is not None else np.zeros((0, nu))
        P = C.T @ C
        epsilon = PROJECTION_REGULARIZATION * max(1.0, float(np.trace(P)) / nu)
        P.flat[:: nu + 1] += epsilon
        rho = SLACK_WEIGHT * max(1.0, float(np.trace(P)) / nu)
        # acceleration limits, then dampers, then velocities, made soft
        for soft in ((), (3,), (2, 3), (1, 2, 3)):
            d = self._least_violation(
                P, rho, G_w, room_up, room_down, rows, kind_of, soft
            )
            if d is not None:
                return v + metric.down(d), message
        return v, message

    def _least_violation(
        self,
        P: np.ndarray,
        rho: float,
        G_w: np.ndarray,
        room_up: np.ndarray,
        room_down: np.ndarray,
        rows: _Rows,
        kind_of: np.ndarray,
        soft: tuple[int, ...],
    ) -> np.ndarray | None:
        r"""The QP of stage 2 with the rows of the ``soft`` kinds as penalties.

        Soft rows get a slack :math:`s \ge 0`, :math:`g^Td - s \le r`, at
        cost :math:`\rho s^2`: they are broken by the least amount the hard
        rows allow. None if the QP has no solution.
        """
        nu = P.shape[0]
        up, down = np.isfinite(rows.upper), np.isfinite(rows.lower)
        G = np.vstack([G_w[up], -G_w[down]])
        h = np.concatenate([room_up[up], room_down[down]])
        kinds = np.concatenate([kind_of[up], kind_of[down]])
        slack = np.isin(kinds, soft)
        n_s = int(np.count_nonzero(slack))
        if n_s:
            S = np.zeros((G.shape[0], n_s))
            S[np.flatnonzero(slack), np.arange(n_s)] = -1.0
            G = np.block([[G, S], [np.zeros((n_s, nu)), -np.eye(n_s)]])
            h = np.concatenate([h, np.zeros(n_s)])
            P = np.block(
                [[P, np.zeros((nu, n_s))], [np.zeros((n_s, nu)), rho * np.eye(n_s)]]
            )
        try:
            x = self._backend().solve(
                P, np.zeros(nu + n_s), G, h, key=("closed_form", G.shape)
            )
        except QPBackendError:
            return None
        return x[:nu]

    def _backend(self) -> QPBackend:
        """The QP solver of stage 2 (daqp if installed), made on first use."""
        if self._qp is None:
            solvers = available_solvers()
            self._qp = QPBackend("daqp" if "daqp" in solvers else solvers[0])
        return self._qp

    def _clip_torque(
        self,
        state: RobotState,
        dt: float,
        constraints: Sequence[Constraint],
        dyn: ReducedDynamics,
        n_bar_c: np.ndarray,
        u_dot: np.ndarray,
        torque: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, str]:
        r"""Stage 3: Γ into the motor torque limits, and its :math:`\dot u`.

        Γ is clipped; if the (clipped) torques put a motor rate after the tick,
        :math:`M(u + \Delta t\,\dot u)`, past its rating (the tightest
        MotorVelocityLimit's ``rate_max``), the torques are
        :func:`~wbc.controllers.safe_command.torques_within` the ratings
        instead: the least largest excess the torque limits allow (none if
        the ratings can be kept), then the :math:`\dot u` nearest to the
        stage-2 one in the metric :math:`\bar A` (the torque-space distance
        of eq. 25). The ratings, not the bounds held to the end of the tick:
        those may be out of the torques' reach when the state is already past
        them, and aiming at them could leave the ratings broken when they
        could be kept. Returns ``(u_dot, torque, message)``; the message
        names the saturated constraints ("" if none).
        """
        names, excess = [], 0.0
        clipped = torque
        tau: np.ndarray | None = None
        for c in constraints:
            if _kind(c) != _TORQUE:
                continue
            assert isinstance(c, MotorTorqueLimit)
            tau = c.torque_max if tau is None else np.minimum(tau, c.torque_max)
            over = float((np.abs(clipped) - c.torque_max).max())
            if over > HOLD_TOLERANCE:
                names.append(c.name)
                excess = max(excess, over)
                clipped = np.clip(clipped, -c.torque_max, c.torque_max)
        wanted = u_dot
        if names:  # A_bar u_dot + n_bar + f = M_bar Γ: the change of Γ, via A_bar^-1
            change = dyn.M_bar @ (clipped - torque)
            factor = lapack.dpotrf(dyn.A_bar, lower=1)[0]
            u_dot = u_dot + lapack.dpotrs(factor, change, lower=1)[0]
        rating = None  # the tightest MotorVelocityLimit's rates [rad/s, m/s]
        for c in constraints:
            if _kind(c) == _MOTOR_VELOCITY:
                assert isinstance(c, MotorVelocityLimit)
                rating = (
                    c.rate_max if rating is None else np.minimum(rating, c.rate_max)
                )
        if rating is not None and dt > 0.0:
            rates = state.motor_rate_map.dot(state.u + dt * u_dot)
            if (np.abs(rates) > rating + HOLD_TOLERANCE).any():
                if tau is None:
                    tau = np.full(torque.shape, np.inf)
                lower, upper = -rating, rating
                try:
                    found, found_u_dot = torques_within(
                        state,
                        dyn,
                        n_bar_c,
                        tau,
                        (lower, upper),
                        dt,
                        clipped,
                        dyn.A_bar,
                        wanted,
                    )
                    if np.all(np.isfinite(found)) and np.all(np.isfinite(found_u_dot)):
                        clipped, u_dot = found, found_u_dot
                except (np.linalg.LinAlgError, ValueError):  # keep the clipped Γ
                    pass
        if not names:
            return u_dot, clipped, ""
        listed = ", ".join(repr(n) for n in names)
        return (
            u_dot,
            clipped,
            f"closed form saturates {listed} (eq. 26 violates it by {excess:.3g}; "
            "torques clipped)",
        )

    def __getstate__(self) -> dict[str, Any]:
        """Without the compiled ticks' plans, made again on the next tick.

        (Their arrays are views of one workspace: a copy would split them.)
        """
        state = self.__dict__.copy()
        state["_plan"] = None
        state["_torque_plan"] = None
        return state

    def __repr__(self) -> str:
        return (
            f"ClosedFormController(level={self.level!r}, damping={self.damping}, "
            f"alpha_s_max={self.alpha_s_max})"
        )
