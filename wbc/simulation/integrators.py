r"""Integrators on the configuration manifold for q̇ = S(q) u and eq. (25).

The configuration is always updated with ``pin.integrate`` (continuous joints
have nq = 2), so the rolling constraints D q̇ = 0 hold by construction.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from wbc.model.robot import MobileManipulator

# (q, v) -> generalized force sum J_c^T f_c on v (the robot's loads on the world)
LoadFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]


def reduced_acceleration(
    robot: MobileManipulator,
    q: np.ndarray,
    u: np.ndarray,
    torque: np.ndarray,
    load: LoadFunction | None = None,
    S: np.ndarray | None = None,
) -> np.ndarray:
    r"""u̇ from eq. (25): :math:`\bar A^{-1}(\bar M\Gamma - \bar n - S^T J_c^T f_c)`.

    A lean version of :func:`wbc.model.dynamics.forward_dynamics` for the
    simulator's inner loop (no RobotState, no frame kinematics).
    """
    model, data = robot.model, robot.data
    S = robot.S(q) if S is None else S
    v = S @ u
    A = pin.crba(model, data, q)
    A = np.triu(A) + np.triu(A, 1).T
    bias = pin.rnea(model, data, q, v, robot.S_dot(q, u, S) @ u)
    robot._owner = None
    rhs = robot.actuation_matrix @ torque - bias
    if load is not None:
        rhs = rhs - load(q, v)
    return np.linalg.solve(S.T @ A @ S, S.T @ rhs)


def rk4_step(
    robot: MobileManipulator,
    q: np.ndarray,
    u: np.ndarray,
    torque: np.ndarray,
    dt: float,
    load: LoadFunction | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One Runge–Kutta 4 step of the reduced dynamics, torque held over dt [s].

    Stages are taken on the manifold (``pin.integrate`` from q).
    """
    model = robot.model

    def f(qs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        S = robot.S(qs)
        return S @ us, reduced_acceleration(robot, qs, us, torque, load, S)

    v1, a1 = f(q, u)
    v2, a2 = f(pin.integrate(model, q, v1 * dt / 2), u + a1 * dt / 2)
    v3, a3 = f(pin.integrate(model, q, v2 * dt / 2), u + a2 * dt / 2)
    v4, a4 = f(pin.integrate(model, q, v3 * dt), u + a3 * dt)
    q_next = pin.integrate(model, q, (v1 + 2 * v2 + 2 * v3 + v4) * dt / 6)
    u_next = u + (a1 + 2 * a2 + 2 * a3 + a4) * dt / 6
    return q_next, u_next


def kinematic_step(
    robot: MobileManipulator, q: np.ndarray, u: np.ndarray, dt: float
) -> np.ndarray:
    """q after dt [s] at constant u, with S(q) re-evaluated at mid-step (RK2)."""
    model = robot.model
    v1 = robot.S(q) @ u
    q_mid = pin.integrate(model, q, v1 * dt / 2)
    return pin.integrate(model, q, robot.S(q_mid) @ u * dt)
