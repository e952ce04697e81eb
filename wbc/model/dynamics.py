r"""Reduced (constraint-consistent) dynamics of a wheeled mobile manipulator.

Paper §III.C. The full model (eq. 23), on pinocchio's tangent coordinates,

.. math::

    A(q)\ddot q + C(q,\dot q)\dot q + g(q) + \sum_c J_c^T f_c = M\Gamma + D(q)^T\lambda

is projected by :math:`S^T` (eq. 24) with :math:`\dot q = S u`,
:math:`\ddot q = \dot S u + S\dot u`, giving eq. (25):

.. math::

    \bar A \dot u + \bar n + \sum_c \bar J_c^T f_c = \bar M \Gamma, \quad
    \bar A = S^T A S,\ \bar n = S^T(A\dot S u + C\dot q + g),\ \bar M = S^T M.

``f_c`` is the wrench the robot applies *on* the environment at a frame
(``ExternalWrench``), so the environment pushes the robot with :math:`-f_c`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc.model.robot_state import RobotState

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_strictly_lower: dict[int, np.ndarray] = {}  # nv -> mask below the diagonal


@dataclass(frozen=True)
class ExternalWrench:
    """A wrench the robot applies on its environment at a frame's origin.

    Attributes:
        frame: Frame name or index.
        wrench: [force (N); torque (N·m)] in world-aligned axes, shape (6,);
            a 3-vector is a pure force.
    """

    frame: str | int
    wrench: npt.ArrayLike

    def as_vector(self) -> np.ndarray:
        """The wrench as a (6,) array."""
        w = np.asarray(self.wrench, dtype=float).ravel()
        return np.concatenate([w, np.zeros(3)]) if w.shape == (3,) else w


class ReducedDynamics(NamedTuple):
    r"""Terms of eq. (25) at one state (a named tuple: made once per torque tick).

    Attributes:
        A: Full inertia matrix, shape (nv, nv) [kg, kg·m, kg·m²].
        A_bar: :math:`S^T A S`, symmetric positive definite, shape (nu, nu).
        n_bar: :math:`S^T (A\dot S u + C v + g)`, shape (nu,).
        M_bar: :math:`S^T M`, shape (nu, n_motors).
    """

    A: np.ndarray
    A_bar: np.ndarray
    n_bar: np.ndarray
    M_bar: np.ndarray


def reduced_dynamics(state: RobotState) -> ReducedDynamics:
    r"""Ā, n̄ and M̄ of eq. (25) from pinocchio's CRBA and RNEA on the full model.

    :math:`A\dot S u + C v + g` is one RNEA call with :math:`\ddot q = \dot S u`.
    """
    robot = state.robot
    model, data = robot.model, robot.data  # CRBA and RNEA need no kinematics
    A = pin.crba(model, data, state.q)
    nv = A.shape[0]
    lower = _strictly_lower.get(nv)
    if lower is None:
        lower = _strictly_lower[nv] = np.tri(nv, nv, -1, dtype=bool)
    A = np.where(lower, A.T, A)  # pinocchio fills the upper triangle
    S = state.S
    bias = pin.rnea(model, data, state.q, state.v, state.drift_joint_acceleration)
    robot._owner = None  # rnea overwrote the kinematics of data
    A_bar = S.T @ A @ S
    A_bar = 0.5 * (A_bar + A_bar.T)
    return ReducedDynamics(
        A=A, A_bar=A_bar, n_bar=S.T @ bias, M_bar=state.motor_rate_map.T
    )


def generalized_wrench_force(
    state: RobotState, wrenches: Sequence[ExternalWrench]
) -> np.ndarray:
    r""":math:`\sum_c J_c^T f_c` on v, shape (nv,)."""
    total = np.zeros(state.robot.nv)
    for w in wrenches:
        total += state.frame_jacobian(w.frame).T @ w.as_vector()
    return total


def forward_dynamics(
    state: RobotState,
    torque: npt.ArrayLike,
    wrenches: Sequence[ExternalWrench] = (),
    dynamics: ReducedDynamics | None = None,
) -> np.ndarray:
    r"""Reduced forward dynamics (eq. 25 solved for u̇).

    .. math::

        \dot u = \bar A^{-1}(\bar M\Gamma - \bar n - \bar J_c^T f_c)


    Args:
        state: Robot state (q, u).
        torque: Motor torques Γ [N·m or N], shape (n_motors,).
        wrenches: Wrenches the robot applies on the environment.
        dynamics: Precomputed terms at this state (optional).

    Returns:
        u̇, shape (nu,).
    """
    dyn = reduced_dynamics(state) if dynamics is None else dynamics
    rhs = dyn.M_bar @ np.asarray(torque, dtype=float) - dyn.n_bar
    if wrenches:
        rhs -= state.S.T @ generalized_wrench_force(state, wrenches)
    return np.linalg.solve(dyn.A_bar, rhs)


def wheel_ground_reactions(
    state: RobotState,
    torque: npt.ArrayLike,
    u_dot: npt.ArrayLike,
    wrenches: Sequence[ExternalWrench] = (),
) -> np.ndarray:
    r"""Multipliers λ of eq. (23): the tangential wheel–ground reactions.

    .. math::

        D^T\lambda = A\ddot q + C\dot q + g + J_c^T f_c - M\Gamma, \quad
        \ddot q = \dot S u + S\dot u

    Solved in the least-squares sense (λ is unique up to ker Dᵀ, for example
    the lateral forces of two wheels on one axle): the minimum-norm λ.

    Returns:
        λ, one per row of D [N], shape (n_constraints,).
    """
    robot = state.robot
    qdd = state.S_dot @ state.u + state.S @ np.asarray(u_dot, dtype=float)
    lhs = pin.rnea(robot.model, state.data, state.q, state.v, qdd)
    robot._owner = None
    lhs = lhs + generalized_wrench_force(state, wrenches)
    lhs = lhs - robot.actuation_matrix @ np.asarray(torque, dtype=float)
    lam, *_ = np.linalg.lstsq(state.D.T, lhs, rcond=None)
    return lam


def mechanical_energy(state: RobotState) -> float:
    """Kinetic plus gravitational potential energy of the whole robot [J]."""
    robot = state.robot
    model, data = robot.model, state.data
    kinetic = pin.computeKineticEnergy(model, data, state.q, state.v)
    potential = pin.computePotentialEnergy(model, data, state.q)
    robot._owner = None
    return float(kinetic + potential)
