r"""PosturePotential: keep the arm near a reference posture, through the redundancy.

.. math::

    \mathcal P(q) = \frac12\sum_i
        \left(\frac{q_i - q_{ref,i}}{q_{max,i} - q_{min,i}}\right)^2,
    \qquad \frac{\partial\mathcal P}{\partial q_i}
    = \frac{q_i - q_{ref,i}}{(q_{max,i} - q_{min,i})^2}

(joints without finite limits are scaled by :math:`2\pi`). It is
:class:`~wbc.tasks.JointLimitPotential` with the reference posture in place
of the middle of the ranges: the redundancy term :math:`u_0 = -K S^T\nabla
\mathcal P` (paper §III.B) brings the arm back to where it started, so that
the base, not the arm, carries the end effector over long distances.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.potential import Potential


class PosturePotential(Potential):
    r"""Quadratic distance of the arm joints to a reference posture.

    Args:
        robot: The robot.
        reference: Arm joint positions (n_arm,) [rad or m].
        gain: :math:`K` of :math:`u_0 = -K S^T \nabla P`.
        weight: Weight per coordinate of u in the QP cost.
        priority: Hierarchy level (0 highest).
        name: Status name.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        reference: npt.ArrayLike,
        gain: float = 1.0,
        weight: npt.ArrayLike = 1.0,
        priority: int = 1,
        name: str = "posture_potential",
    ) -> None:
        lo, hi = robot.arm_position_limits
        span = np.where(np.isfinite(lo) & np.isfinite(hi), hi - lo, 2.0 * np.pi)
        self._span = np.where(span > 0.0, span, 2.0 * np.pi)
        self.reference = np.array(reference, dtype=float).reshape(robot.n_arm)
        super().__init__(robot, gain, weight, priority, name)

    def compute_value(self, state: RobotState) -> float:
        """:math:`P(q)` (dimensionless)."""
        x = (state.arm_positions - self.reference) / self._span
        return 0.5 * float(x @ x)

    def compute_gradient(self, state: RobotState) -> np.ndarray:
        r""":math:`\nabla P` on v, shape (nv,) [1/rad]."""
        grad = np.zeros(self.robot.nv)
        grad[self.robot.idx_v_arm] = (
            state.arm_positions - self.reference
        ) / self._span**2
        return grad

    def __repr__(self) -> str:
        return f"PosturePotential(gain={self.gain})"
