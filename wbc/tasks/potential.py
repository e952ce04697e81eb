r"""Potential: a function :math:`\mathcal P(q)` to decrease with the redundancy.

Paper §III.B: with :math:`\dot{\mathcal P} = \nabla\mathcal P^T S u`, the
closed form uses

.. math::

    u_0 = -K\left(\nabla\mathcal P^T S (I - \bar B^\star\bar B)\right)^T .

A potential is also a task on all of u, so every controller can use it the
same way: its error is the reduced gradient :math:`g = S^T\nabla\mathcal P`
(shape (nu,)), its Jacobian the identity, and its desired velocity
:math:`-K g` (the gradient-descent :math:`u_0`). The QP controllers then
minimise :math:`\|u - u_0\|_W` at the potential's priority; the closed form
projects it into the null space of the other tasks as above.

``compute_gradient`` is with respect to pinocchio's tangent ``v`` (shape
(nv,)): the derivative of :math:`\mathcal P` along ``pin.integrate(q, v)``.
"""

from __future__ import annotations

import abc

import numpy as np
import numpy.typing as npt

from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task


class Potential(Task):
    r"""A scalar potential :math:`\mathcal P(q)` with an analytic gradient.

    Args:
        robot: The robot.
        gain: :math:`K` [1/s per unit of gradient].
        weight: Weight per coordinate of u in the QP cost.
        priority: Hierarchy level (0 highest); usually the lowest.
        name: Status name.
        kp: Torque-level gain on the gradient.
        kd: Torque-level damping [1/s] (default ``2 sqrt(kp)``).
    """

    error_unit = "grad"

    def __init__(
        self,
        robot: MobileManipulator,
        gain: float = 1.0,
        weight: npt.ArrayLike = 1.0,
        priority: int = 1,
        name: str | None = None,
        kp: float | None = None,
        kd: float | None = None,
    ) -> None:
        self.robot = robot
        self._identity = np.eye(robot.nu)
        self._identity.flags.writeable = False
        super().__init__(robot.nu, weight, gain, priority, name, kp, kd)

    @abc.abstractmethod
    def compute_value(self, state: RobotState) -> float:
        r""":math:`\mathcal P(q)`."""

    @abc.abstractmethod
    def compute_gradient(self, state: RobotState) -> np.ndarray:
        r""":math:`\nabla\mathcal P` on pinocchio's tangent space, shape (nv,)."""

    def compute_reduced_gradient(self, state: RobotState) -> np.ndarray:
        r""":math:`S^T\nabla\mathcal P`, shape (nu,)."""
        return state.S.T @ self.compute_gradient(state)

    def compute_error(self, state: RobotState) -> np.ndarray:
        r"""The reduced gradient :math:`S^T\nabla\mathcal P`, shape (nu,)."""
        return self.compute_reduced_gradient(state)

    def compute_jacobian(self, state: RobotState) -> np.ndarray:
        """The identity on u, shape (nu, nu)."""
        return self._identity

    def compute_error_rate(self, state: RobotState) -> np.ndarray:
        """Used for damping at torque level: the reduced velocity u, shape (nu,)."""
        return np.array(state.u, dtype=float)
