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

Where eq. 27 fails (the task term alone breaks a motor limit), the task term
is scaled down first, :math:`c_{op} \leftarrow v_s + s\,(c_{op} - v_s)` with
the largest :math:`s\in[0,1]` that keeps the motor velocity and torque rows
(:class:`~wbc.constraints.MotorVelocityLimit`,
:class:`~wbc.constraints.MotorTorqueLimit`), and :math:`\alpha_s = 0`: the
robot slows down along the task direction instead of breaking a motor rating.
:math:`v_s` is rest (:math:`u = 0`) at velocity level and, at torque level,
the acceleration that brings u back within the motor velocity limits (they
depend on q through the steering). Within that room :math:`\alpha_s` is also
bounded by those rows. Last, at velocity level, each arm joint rate is
clamped into its :class:`~wbc.constraints.JointPositionLimit` damper and its
motor limit (a box, so the other joints keep the task going; at torque level
the clamp would need torque the fixed structure of eq. 26 cannot find, so
the dampers are only reported there). The closed form cannot enforce the
other constraints (obstacle dampers, acceleration limits, joint dampers at
torque level, torque limits broken by gravity alone): it reports any it
violates (``ok=False``, named in the message). ``scale_task_term=False``
gives the closed form as written.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.constraints.constraint import Constraint
from wbc.constraints.joint_position_limit import JointPositionLimit
from wbc.constraints.motor_torque_limit import MotorTorqueLimit
from wbc.constraints.motor_velocity_limit import MotorVelocityLimit
from wbc.controllers.command import Command, Level, Status
from wbc.controllers.controller import Controller, torque_weight_of
from wbc.controllers.formulation import Formulation
from wbc.controllers.least_squares import (
    adaptive_damping,
    largest_feasible_fraction,
)
from wbc.controllers.safe_command import (
    BRAKING_TIME,
    torque_limits,
    velocity_limits,
)
from wbc.exceptions import ControllerDefinitionError
from wbc.model.robot_state import RobotState
from wbc.tasks.potential import Potential
from wbc.tasks.task import Task

VIOLATION_TOLERANCE = 1e-7  # [unit of the constraint] reported above this
HOLD_TOLERANCE = 1e-9  # [unit of the constraint] a row within this of h holds


def redundancy_scaling(
    c_op: np.ndarray, c_red: np.ndarray, c_max: np.ndarray, alpha_s_max: float
) -> float:
    r"""§IV.B: the largest :math:`\alpha\in[0,\alpha_{s,max}]` keeping the limits.

    The limits are :math:`|c_{op}+\alpha c_{red}|\le c_{max}` row by row.

    Rows where :math:`|c_{op}| > c_{max}` already give :math:`\alpha_s = 0`
    (the paper assumes eq. 27 holds).
    """
    moving = (np.abs(c_red) > 1e-15) & np.isfinite(c_max)
    if not np.any(moving):
        return float(alpha_s_max)
    ratios = (c_max[moving] * np.sign(c_red[moving]) - c_op[moving]) / c_red[moving]
    return float(np.clip(np.min(ratios), 0.0, alpha_s_max))


def _motor_rows(f: Formulation) -> tuple[np.ndarray, np.ndarray]:
    r"""Rows :math:`Gx \le h` of the motor velocity and torque limits."""
    motor = [
        rows
        for rows in f.inequalities
        if isinstance(rows.constraint, (MotorVelocityLimit, MotorTorqueLimit))
    ]
    if not motor:
        return np.zeros((0, f.nx)), np.zeros(0)
    return (
        np.vstack([rows.G for rows in motor]),
        np.concatenate([rows.h for rows in motor]),
    )


def _arm_boxes(
    f: Formulation, constraints: list[Constraint]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Bounds on v from the one-joint rows of the joint dampers and motor limits.

    Returns ``(lower, upper)`` of the :class:`~wbc.constraints.JointPositionLimit`
    rows and ``(lower, upper)`` of the one-coordinate
    :class:`~wbc.constraints.MotorVelocityLimit` rows (the arm motors), each
    shape (nu,), on u (velocity level) or on :math:`\dot u` with
    :math:`u = u_{prev} + \Delta t\,\dot u` (torque level).
    """
    nu = f.nu
    boxes = []
    for kind in (JointPositionLimit, MotorVelocityLimit):
        lower, upper = np.full(nu, -np.inf), np.full(nu, np.inf)
        for c in constraints:
            if not isinstance(c, kind):
                continue
            rows = c.compute_inequalities(f.state, f.dt)
            single = np.count_nonzero(rows.G, axis=1) == 1
            for g, b in zip(rows.G[single], rows.h[single], strict=True):
                j = int(np.flatnonzero(g)[0])
                bound = b / g[j]
                if g[j] > 0:
                    upper[j] = min(upper[j], bound)
                else:
                    lower[j] = max(lower[j], bound)
        if f.level == "torque":  # bounds on u after the tick -> on u_dot
            lower = (lower - f.state.u) / f.dt
            upper = (upper - f.state.u) / f.dt
        boxes += [lower, np.maximum(upper, lower)]
    return boxes[0], boxes[1], boxes[2], boxes[3]


def _into_velocity_limits(f: Formulation, constraints: list[Constraint]) -> np.ndarray:
    r""":math:`\dot u` that scales u into the motor velocity limits in one tick.

    And brakes on top, :math:`u^+ = s\,(1 - \Delta t/T_b)\,u`, so that the
    task term, scaled from there, never finds a motor row already tight.
    """
    u = f.state.u
    rates = np.abs(f.state.motor_rate_map @ u)
    c_max = velocity_limits(f.state.robot, constraints, default=False)
    with np.errstate(divide="ignore", invalid="ignore"):
        fit = np.where(rates > c_max, c_max / rates, 1.0)
    brake = max(0.0, 1.0 - f.dt / BRAKING_TIME)
    return (float(np.min(fit, initial=1.0)) * brake - 1.0) * u / f.dt


def _largest_step(
    G: np.ndarray, h: np.ndarray, x: np.ndarray, dx: np.ndarray, alpha_max: float
) -> float:
    r"""Largest :math:`\alpha\in[0,\alpha_{max}]` with :math:`G(x+\alpha dx)\le h`."""
    if alpha_max <= 0.0:
        return 0.0
    return alpha_max * largest_feasible_fraction(G, h, x, x + alpha_max * dx)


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
        scale_task_term: Where eq. 27 fails, scale the task term into the
            motor limits (default); False gives the closed form as written,
            whose command then exceeds them (reported, ``ok=False``).

    Raises:
        ControllerDefinitionError: for bad parameters.
    """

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

    # ------------------------------------------------------------ pieces
    def _metric_inverse_factor(self, state: RobotState, f: Formulation) -> np.ndarray:
        """:math:`L^{-T}` with :math:`W = LL^T`, shape (nu, nu)."""
        nu = state.robot.nu
        spec = self._metric_spec
        if spec is None:
            spec = "identity" if self.level == "velocity" else "inertia"
        metric = _metric(spec, nu)
        if isinstance(metric, str):
            if metric == "identity":
                return np.eye(nu)
            if f.dynamics is None:
                from wbc.model.dynamics import reduced_dynamics

                W = reduced_dynamics(state).A_bar
            else:
                W = f.dynamics.A_bar
        else:
            W = metric
        L = np.linalg.cholesky(W)
        return np.linalg.inv(L.T)

    def _pseudo_inverse(
        self, B: np.ndarray, L_inv_T: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""The damped inverse :math:`\bar B^\star` (nu, m) and its projector."""
        nu = L_inv_T.shape[0]
        if B.shape[0] == 0:
            return np.zeros((nu, 0)), np.eye(nu)
        C = B @ L_inv_T
        U, sigma, Vt = np.linalg.svd(C, full_matrices=False)
        lam2 = adaptive_damping(float(sigma[-1]), self.damping, self.singular_threshold)
        tol = max(C.shape) * np.finfo(float).eps * sigma[0]
        inv = np.where(sigma > tol, sigma / (sigma**2 + lam2), 0.0)
        B_star = L_inv_T @ (Vt.T * inv) @ U.T
        return B_star, np.eye(nu) - B_star @ B

    # ------------------------------------------------------------ limits
    def _within_limits(
        self,
        f: Formulation,
        constraints: list[Constraint],
        c_op: np.ndarray,
        c_red: np.ndarray,
        paper_alpha: Callable[[np.ndarray], float],
    ) -> tuple[np.ndarray, float]:
        r"""Combine the terms, :math:`v = c_{op} + \alpha_s c_{red}`, within the limits.

        v is u (velocity level) or :math:`\dot u` (torque level), with
        :math:`x = x_0 + Z_1 v` (:mod:`~wbc.controllers.formulation`). With
        ``scale_task_term``: motor rows that hold at the start point
        :math:`v_s` (rest; torque level: the acceleration that brings u within
        the motor velocity limits) are kept, rows broken there get no worse;
        the task term is scaled from :math:`v_s` if it breaks one (then
        :math:`\alpha_s = 0`); finally (velocity level) the arm joints are
        clamped into the joint-position dampers and their motor limits (a box
        on u).
        """
        alpha = paper_alpha(c_op)
        if not self.scale_task_term:
            return c_op + alpha * c_red, alpha
        nu = f.nu
        Z1, x0 = f.Z[:, :nu], f.x0
        G_x, h_x = _motor_rows(f)
        G, h = G_x @ Z1, h_x - G_x @ x0  # rows on v
        lower, upper, motor_lower, motor_upper = _arm_boxes(f, constraints)

        def clamp(v: np.ndarray) -> np.ndarray:
            return np.clip(np.clip(v, lower, upper), motor_lower, motor_upper)

        v_s = np.zeros(nu)
        if f.level == "torque":
            v_s = _into_velocity_limits(f, constraints)
        h = np.maximum(h, G @ v_s)  # rows broken at the start: no worse
        fit = largest_feasible_fraction(G, h, v_s, c_op)
        if fit < 1.0:  # eq. 27 fails: the task term slows down, no redundancy
            v, alpha = v_s + fit * (c_op - v_s), 0.0
        else:
            alpha = min(alpha, _largest_step(G, h, c_op, c_red, alpha))
            v = c_op + alpha * c_red
        if f.level == "velocity":  # the arm motor rows are in the box: they hold
            v = clamp(v)
        return v, alpha

    # ------------------------------------------------------------ main
    def _compute(
        self,
        state: RobotState,
        tasks: list[Task],
        constraints: list[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        f = Formulation(state, tasks, constraints, dt, self.level, self.torque_weight)
        L_inv_T = self._metric_inverse_factor(state, f)
        ops = [r for r in f.tasks if not r.is_potential]
        sqrt_w = [np.sqrt(r.weight) for r in ops]
        nu = state.robot.nu
        B = np.vstack(
            [s[:, None] * r.jacobian for s, r in zip(sqrt_w, ops, strict=True)]
            + [np.zeros((0, nu))]
        )
        z_d = np.concatenate(
            [s * r.b for s, r in zip(sqrt_w, ops, strict=True)] + [np.zeros(0)]
        )
        B_star, projector = self._pseudo_inverse(B, L_inv_T)
        c_op = B_star @ z_d
        potentials = [t for t in tasks if isinstance(t, Potential)]
        if self.level == "velocity":
            u0 = np.zeros(nu)
            for p in potentials:
                g = p.compute_reduced_gradient(state)
                u0 -= p.gain * (projector.T @ g if self.project_gradient else g)
            c_red = projector @ u0
            M = state.motor_rate_map

            def paper_alpha(c_op: np.ndarray) -> float:
                return redundancy_scaling(
                    M @ c_op,
                    M @ c_red,
                    velocity_limits(state.robot, constraints, default=False),
                    self.alpha_s_max,
                )

            u, alpha = self._within_limits(f, constraints, c_op, c_red, paper_alpha)
            x = u
            command = Command(u=u, level="velocity")
        else:
            assert f.dynamics is not None
            dyn = f.dynamics
            u_dot0 = np.zeros(nu)
            for p in potentials:
                u_dot0 += p.compute_desired_acceleration(state)
            u_dot_red = projector @ u_dot0
            torque_red = f.M_star @ (dyn.A_bar @ u_dot_red)

            def paper_alpha(c_op: np.ndarray) -> float:
                torque_op = f.M_star @ (dyn.A_bar @ c_op + dyn.n_bar + f.contact_force)
                return redundancy_scaling(
                    torque_op,
                    torque_red,
                    torque_limits(state.robot, constraints, default=False),
                    self.alpha_s_max,
                )

            u_dot, alpha = self._within_limits(
                f, constraints, c_op, u_dot_red, paper_alpha
            )
            x = f.x0 + f.Z[:, :nu] @ u_dot  # (u_dot, torque): eq. 25 holds
            command = Command(
                u=state.u + dt * u_dot, level="torque", u_dot=u_dot, torque=x[nu:]
            )
        violations = f.violations(x)
        broken = {n: v for n, v in violations.items() if v > VIOLATION_TOLERANCE}
        message = "; ".join(
            f"closed form violates {n!r} by {v:.3g}" for n, v in broken.items()
        )
        status = Status(
            ok=not broken,
            message=message,
            alpha_s=alpha,
            active_constraints=f.active(x),
            task_residuals=f.residuals(x),
        )
        return command, status

    def __repr__(self) -> str:
        return (
            f"ClosedFormController(level={self.level!r}, damping={self.damping}, "
            f"alpha_s_max={self.alpha_s_max})"
        )
