r"""JointLimitPotential: keep arm joints near the middle of their range.

.. math::

    \mathcal P(q) = \frac12\sum_i
        \left(\frac{q_i - \bar q_i}{q_{max,i} - q_{min,i}}\right)^2,
    \qquad \frac{\partial\mathcal P}{\partial q_i}
    = \frac{q_i - \bar q_i}{(q_{max,i} - q_{min,i})^2}

with :math:`\bar q` the middle of the range; smooth (:math:`C^\infty`), as
§IV.B asks of potentials used with acceleration limits. Joints without
finite limits are ignored.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from wbc.exceptions import JointNotFound, TaskDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.potential import Potential

if TYPE_CHECKING:
    from wbc.tasks.task import RowWriter


class JointLimitPotential(Potential):
    r"""Quadratic distance of arm joints to the middle of their range.

    Args:
        robot: The robot.
        joints: Arm joints to include; default all arm joints with finite limits.
        gain: :math:`K` of :math:`u_0 = -K S^T \nabla P`.
        weight: Weight per coordinate of u in the QP cost.
        priority: Hierarchy level (0 highest).
        name: Status name; default ``"joint_limit_potential"``.
        kp: Torque-level gain.
        kd: Torque-level damping [1/s].

    Raises:
        JointNotFound: for a joint that is not an arm joint.
        TaskDefinitionError: if no selected joint has finite limits.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        joints: Sequence[str] | None = None,
        gain: float = 1.0,
        weight: npt.ArrayLike = 1.0,
        priority: int = 1,
        name: str | None = None,
        kp: float | None = None,
        kd: float | None = None,
    ) -> None:
        arm = list(robot.arm_joint_names)
        chosen = arm if joints is None else list(joints)
        for joint in chosen:
            if joint not in arm:
                raise JointNotFound(joint, arm)
        lo, hi = robot.arm_position_limits
        index = np.array([arm.index(j) for j in chosen], dtype=int)
        inverted = [arm[i] for i in index if lo[i] > hi[i]]
        if inverted:
            raise TaskDefinitionError(
                f"arm joints {inverted} have a lower position limit above the upper "
                "one; fix the robot model's limits"
            )
        finite = (
            np.isfinite(lo[index]) & np.isfinite(hi[index]) & (hi[index] > lo[index])
        )
        if not finite.any():
            raise TaskDefinitionError(
                "no selected arm joint has finite position limits"
            )
        self._index = index[finite]
        self._v_index = robot.idx_v_arm[self._index]
        self._middle = 0.5 * (lo[self._index] + hi[self._index])
        self._range = hi[self._index] - lo[self._index]
        self.joints = tuple(arm[i] for i in self._index)
        super().__init__(robot, gain, weight, priority, name, kp, kd)

    def _default_name(self) -> str:
        return "joint_limit_potential"

    def compute_value(self, state: RobotState) -> float:
        """:math:`P(q)` (dimensionless)."""
        x = (state.arm_positions[self._index] - self._middle) / self._range
        return 0.5 * float(x @ x)

    def compute_gradient(self, state: RobotState) -> np.ndarray:
        r""":math:`\nabla P` on v, shape (nv,) [1/rad]."""
        grad = np.zeros(self.robot.nv)
        q = state.arm_positions[self._index]
        grad[self._v_index] = (q - self._middle) / self._range**2
        return grad

    # ------------------------------------------------------------ fast path
    def _compiled_rows(self) -> bool:
        """Set the kernels' index arrays; False for a subclass (the methods)."""
        if type(self) is not JointLimitPotential:
            return False
        model, arm = self.robot.model, self.robot.arm_joint_ids
        q_index = [model.joints[arm[i]].idx_q for i in self._index]  # nq = 1
        self._q_index = np.array(q_index, dtype=np.int64)
        self._u_index = np.array(self.robot.idx_u_arm[self._index], dtype=np.int64)
        for array in (self._q_index, self._u_index, self._middle, self._range):
            array.setflags(write=False)
        from wbc.tasks import _rows_kernel  # numba: loaded by the first workspace

        # the kernels kept (not imported again on every tick)
        self._joint_limit_rows = _rows_kernel.joint_limit_rows
        self._joint_limit_torque_rows = _rows_kernel.joint_limit_torque_rows
        return True

    def _velocity_row_writer(self) -> RowWriter | None:
        """:meth:`_write_rows` (see Task): J is the identity, b compiled."""
        return self._write_rows if self._compiled_rows() else None

    def _torque_row_writer(self) -> RowWriter | None:
        """:meth:`_write_torque_rows` (see Task): J is the identity, no drift."""
        return self._write_torque_rows if self._compiled_rows() else None

    def _write_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        r""":math:`-K S^T\nabla\mathcal P` into ``b_out``; ``J_out`` left as it is.

        The floats of :meth:`compute_desired_velocity`
        (:func:`wbc.tasks._rows_kernel.joint_limit_rows`).
        """
        self._joint_limit_rows(
            state.q,
            self._q_index,
            self._u_index,
            self._middle,
            self._range,
            self.gain,
            b_out,
        )

    def _write_torque_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        r""":math:`-K_p S^T\nabla\mathcal P - K_d u` into ``b_out``.

        The floats of :meth:`compute_desired_acceleration` minus the zero
        drift (:func:`wbc.tasks._rows_kernel.joint_limit_torque_rows`);
        ``J_out`` is left as it is.
        """
        kp, kd = self._torque_gains()
        self._joint_limit_torque_rows(
            state.q,
            self._q_index,
            self._u_index,
            self._middle,
            self._range,
            state.u,
            kp,
            kd,
            b_out,
        )

    def __repr__(self) -> str:
        return f"JointLimitPotential(joints={list(self.joints)}, gain={self.gain})"
