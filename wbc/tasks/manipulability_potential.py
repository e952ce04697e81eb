r"""ManipulabilityPotential: keep the arm away from singular configurations.

Yoshikawa's manipulability of the arm part of a frame Jacobian,
:math:`w = \sqrt{\det(J_a J_a^T)} = \prod_i \sigma_i(J_a)` (the product of
the min(rows, n_arm) singular values), with :math:`J_a` the arm columns of
the frame Jacobian (world-aligned rows: position, orientation or both). The
potential is :math:`\mathcal P = -w`, so decreasing it moves away from
singularities. :math:`w` does not depend on the platform pose (a rotation of
the rows keeps the determinant).

Gradient, exact and stable through singular values
(:math:`J_a = U\Sigma V^T`, :math:`\partial\sigma_i = u_i^T\,\partial J_a\,v_i`):

.. math::

    \frac{\partial w}{\partial q_k} = \sum_i \Big(\prod_{l\ne i}\sigma_l\Big)
    u_i^T \frac{\partial J_a}{\partial q_k} v_i ,

with the Jacobian derivative of a serial chain in world-aligned axes at the
frame origin (columns :math:`(v_j, \omega_j)`):

.. math::

    \frac{\partial J_j}{\partial q_k} =
    \begin{cases} (\omega_k\times v_j,\ \omega_k\times\omega_j) &
    k \text{ an ancestor of } j \\ (\omega_j\times v_k,\ 0) & \text{otherwise.}
    \end{cases}
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.exceptions import TaskDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.potential import Potential

_ROWS = {"position": slice(0, 3), "orientation": slice(3, 6), "pose": slice(0, 6)}


class ManipulabilityPotential(Potential):
    r"""Negative manipulability :math:`-w` of the arm at a frame.

    Args:
        robot: The robot.
        frame: End-effector frame.
        rows: ``"position"`` (translational manipulability), ``"orientation"``
            or ``"pose"``.
        gain: :math:`K` of :math:`u_0 = -K S^T \nabla P`.
        weight: Weight per coordinate of u in the QP cost.
        priority: Hierarchy level (0 highest).
        name: Status name; default ``"manipulability:<frame>"``.
        kp: Torque-level gain.
        kd: Torque-level damping [1/s].

    Raises:
        FrameNotFound: for an unknown frame.
        TaskDefinitionError: for unknown rows.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        frame: str | int,
        rows: str = "position",
        gain: float = 1.0,
        weight: npt.ArrayLike = 1.0,
        priority: int = 1,
        name: str | None = None,
        kp: float | None = None,
        kd: float | None = None,
    ) -> None:
        if rows not in _ROWS:
            raise TaskDefinitionError(
                f"rows must be one of {list(_ROWS)}, got {rows!r}"
            )
        self.frame_index = robot.frame_id(frame)
        self._frame_name = robot.model.frames[self.frame_index].name
        self.rows = rows
        self._rows = _ROWS[rows]
        model = robot.model
        ids = robot.arm_joint_ids
        # ancestor[k, j]: arm joint k strictly supports arm joint j
        self._ancestor = np.array(
            [[k != j and k in list(model.supports[j]) for j in ids] for k in ids],
            dtype=bool,
        )
        self._v_index = robot.idx_v_arm
        super().__init__(robot, gain, weight, priority, name, kp, kd)

    def _default_name(self) -> str:
        return f"manipulability:{self._frame_name}"

    def _arm_jacobian(self, state: RobotState) -> np.ndarray:
        return state.frame_jacobian(self.frame_index)[:, self._v_index]  # (6, n_arm)

    def compute_manipulability(self, state: RobotState) -> float:
        """:math:`w` (product of the singular values of the selected arm rows)."""
        sigma = np.linalg.svd(self._arm_jacobian(state)[self._rows], compute_uv=False)
        return float(np.prod(sigma))

    def compute_value(self, state: RobotState) -> float:
        """:math:`P = -w`."""
        return -self.compute_manipulability(state)

    def jacobian_derivative(self, state: RobotState) -> np.ndarray:
        r""":math:`\partial J_j/\partial q_k` of the arm columns, (n_k, n_j, 6)."""
        J = self._arm_jacobian(state)
        V, W = J[:3].T, J[3:].T  # (n, 3) linear and angular columns
        anc = self._ancestor[:, :, None]
        lin = np.where(
            anc,
            np.cross(W[:, None, :], V[None, :, :]),
            np.cross(W[None, :, :], V[:, None, :]),
        )
        ang = np.where(anc, np.cross(W[:, None, :], W[None, :, :]), 0.0)
        return np.concatenate([lin, ang], axis=2)

    def compute_gradient(self, state: RobotState) -> np.ndarray:
        r""":math:`\nabla P = -\nabla w` on v, shape (nv,)."""
        J = self._arm_jacobian(state)[self._rows]  # (r, n)
        U, sigma, Vt = np.linalg.svd(J, full_matrices=False)
        m = len(sigma)
        others = np.array([np.prod(np.delete(sigma, i)) for i in range(m)])
        weights = (U * others) @ Vt  # (r, n): sum_i c_i u_i v_i^T
        dJ = self.jacobian_derivative(state)[:, :, self._rows]  # (k, j, r)
        grad_w = np.einsum("aj,kja->k", weights, dJ)
        grad = np.zeros(self.robot.nv)
        grad[self._v_index] = -grad_w
        return grad

    def __repr__(self) -> str:
        return (
            f"ManipulabilityPotential({self._frame_name!r}, rows={self.rows!r}, "
            f"gain={self.gain})"
        )
