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
is scaled down first, :math:`c_{op} \leftarrow s\,c_{op}` with the largest
:math:`s\in[0,1]` that keeps every motor velocity and torque row
(:class:`~wbc.constraints.MotorVelocityLimit`,
:class:`~wbc.constraints.MotorTorqueLimit`) that holds at rest (:math:`u = 0`;
torque level :math:`\dot u = 0` with the gravity-compensating torque), and
:math:`\alpha_s = 0`: the robot slows down along the task direction instead
of breaking a motor rating. Within that room :math:`\alpha_s` is also bounded
by those rows. The closed form cannot enforce other constraints (joint and
obstacle dampers, acceleration limits) or motor rows already broken at rest:
it reports any it violates (``ok=False``, named in the message).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.constraints.constraint import Constraint
from wbc.constraints.motor_torque_limit import MotorTorqueLimit
from wbc.constraints.motor_velocity_limit import MotorVelocityLimit
from wbc.controllers.command import Command, Level, Status
from wbc.controllers.controller import Controller, torque_weight_of
from wbc.controllers.formulation import Formulation
from wbc.controllers.least_squares import (
    adaptive_damping,
    largest_feasible_fraction,
)
from wbc.controllers.safe_command import torque_limits, velocity_limits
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


def _motor_rows_holding_at(
    f: Formulation, x: np.ndarray, wanted: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    r"""Motor velocity and torque rows :math:`Gx \le h` that x satisfies (to 1e-9)."""
    if not wanted:
        return np.zeros((0, f.nx)), np.zeros(0)
    motor = [
        rows
        for rows in f.inequalities
        if isinstance(rows.constraint, (MotorVelocityLimit, MotorTorqueLimit))
    ]
    if not motor:
        return np.zeros((0, f.nx)), np.zeros(0)
    G = np.vstack([rows.G for rows in motor])
    h = np.concatenate([rows.h for rows in motor])
    holds = G @ x - h <= HOLD_TOLERANCE
    return G[holds], h[holds]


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
            G, h = _motor_rows_holding_at(f, f.x0, self.scale_task_term)
            fit = largest_feasible_fraction(G, h, f.x0, c_op) if G.size else 1.0
            c_op = fit * c_op  # eq. 27 restored: the task term slows down
            M = state.motor_rate_map
            alpha = 0.0
            if fit == 1.0:
                alpha = redundancy_scaling(
                    M @ c_op,
                    M @ c_red,
                    velocity_limits(state.robot, constraints, default=False),
                    self.alpha_s_max,
                )
                alpha = min(alpha, _largest_step(G, h, c_op, c_red, alpha))
            x = c_op + alpha * c_red
            command = Command(u=x, level="velocity")
        else:
            assert f.dynamics is not None
            dyn = f.dynamics
            u_dot0 = np.zeros(nu)
            for p in potentials:
                u_dot0 += p.compute_desired_acceleration(state)
            u_dot_red = projector @ u_dot0
            G, h = _motor_rows_holding_at(f, f.x0, self.scale_task_term)
            x_op = f.x0 + f.Z[:, :nu] @ c_op  # (u_dot, torque), eq. 25 holds
            fit = largest_feasible_fraction(G, h, f.x0, x_op) if G.size else 1.0
            c_op = fit * c_op  # eq. 27 restored: the task term slows down
            torque_op = f.M_star @ (dyn.A_bar @ c_op + dyn.n_bar + f.contact_force)
            torque_red = f.M_star @ (dyn.A_bar @ u_dot_red)
            alpha = 0.0
            if fit == 1.0:
                alpha = redundancy_scaling(
                    torque_op,
                    torque_red,
                    torque_limits(state.robot, constraints, default=False),
                    self.alpha_s_max,
                )
                alpha = min(
                    alpha,
                    _largest_step(
                        G,
                        h,
                        np.concatenate([c_op, torque_op]),
                        np.concatenate([u_dot_red, torque_red]),
                        alpha,
                    ),
                )
            u_dot = c_op + alpha * u_dot_red
            torque = torque_op + alpha * torque_red
            x = np.concatenate([u_dot, torque])
            command = Command(
                u=state.u + dt * u_dot, level="torque", u_dot=u_dot, torque=torque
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
