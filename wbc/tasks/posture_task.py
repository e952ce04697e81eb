r"""PostureTask: drive arm joints to reference positions, :math:`e = q_m - q_{m,d}`.

The Jacobian is a selection of rows of the identity on :math:`u_m`
(:math:`\dot q_m = u_m`, eq. 13), so the drift is zero.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from wbc._compiled import entry_point
from wbc.exceptions import JointNotFound, TaskDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task

if TYPE_CHECKING:
    from wbc.tasks.task import RowWriter


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi) [rad]."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


class PostureTask(Task):
    """Keep (some) arm joints at reference positions.

    Args:
        robot: The robot.
        target: Reference positions [rad or m]: shape (n_joints,) in the order
            of ``joints``, or a mapping joint name -> value; default: the arm
            part of ``robot.neutral()``.
        joints: Arm joint names to control; default all arm joints.
        weight: Weight per joint [1/rad].
        gain: :math:`K` [1/s].
        priority: Hierarchy level (0 highest).
        name: Status name; default ``"posture"``.
        kp: Torque-level stiffness [1/s²].
        kd: Torque-level damping [1/s].

    Raises:
        JointNotFound: for a joint that is not an arm joint.
        TaskDefinitionError: for a target of the wrong size or not finite.
    """

    error_unit = "rad"

    def __init__(
        self,
        robot: MobileManipulator,
        target: npt.ArrayLike | Mapping[str, float] | None = None,
        joints: Sequence[str] | None = None,
        weight: npt.ArrayLike = 1.0,
        gain: float = 1.0,
        priority: int = 0,
        name: str | None = None,
        kp: float | None = None,
        kd: float | None = None,
    ) -> None:
        self.robot = robot
        arm = list(robot.arm_joint_names)
        self.joints = tuple(arm if joints is None else joints)
        for joint in self.joints:
            if joint not in arm:
                raise JointNotFound(joint, arm)
        self._index = np.array([arm.index(j) for j in self.joints], dtype=int)
        if len(self._index) == 0:
            raise TaskDefinitionError("a posture task needs at least one arm joint")
        lo, hi = robot.arm_position_limits
        self._continuous = ~(
            np.isfinite(lo[self._index]) & np.isfinite(hi[self._index])
        )
        self._any_continuous = bool(self._continuous.any())
        self._jacobian = np.zeros((len(self._index), robot.nu))
        self._u_columns = robot.idx_u_arm[self._index]  # the entries of u it reads
        self._jacobian[np.arange(len(self._index)), self._u_columns] = 1.0
        first = int(self._u_columns[0])
        consecutive = self._u_columns.tolist() == list(
            range(first, first + len(self._u_columns))
        )  # then u is read through a slice (a view, no fancy-index copy)
        self._u_slice: slice | np.ndarray = (
            slice(first, first + len(self._u_columns))
            if consecutive
            else self._u_columns
        )
        self._jacobian.setflags(write=False)
        # every arm joint in order: read q_m without a fancy-index copy
        self._all_joints = self._index.tolist() == list(range(robot.n_arm))
        super().__init__(len(self._index), weight, gain, priority, name, kp, kd)
        self.target = np.zeros(self.dimension)
        self.set_target(
            robot.arm_positions(robot.neutral())[self._index]
            if target is None
            else target
        )

    def _default_name(self) -> str:
        return "posture"

    def set_target(self, target: npt.ArrayLike | Mapping[str, float]) -> None:
        """Set reference positions (array in ``joints`` order, or name -> value).

        Raises:
            TaskDefinitionError: for a wrong size, an unknown joint or NaN.
        """
        if isinstance(target, Mapping):
            values = self.target.copy()
            for joint, value in target.items():
                if joint not in self.joints:
                    raise TaskDefinitionError(
                        f"{self.name}: joint {joint!r} is not controlled; known: "
                        f"{list(self.joints)}"
                    )
                values[self.joints.index(joint)] = value
            target = values
        try:
            t = np.array(target, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TaskDefinitionError(
                f"{self.name}: target must be numeric, {self.dimension} entries "
                f"[rad or m], got {target!r}"
            ) from exc
        if t.shape != (self.dimension,) or not np.all(np.isfinite(t)):
            raise TaskDefinitionError(
                f"{self.name}: target must be finite with {self.dimension} entries "
                f"[rad or m], got {target!r}"
            )
        self.target = t
        self._target_made = t  # a float64 (k,) C array (see _certain)

    def compute_error(self, state: RobotState) -> np.ndarray:
        """:math:`q_m - q_{m,d}` [rad or m] (wrapped for continuous joints), (k,)."""
        q_m = state.arm_positions
        e = (q_m if self._all_joints else q_m[self._index]) - self.target
        if not self._any_continuous:
            return e
        return np.where(self._continuous, wrap_angle(e), e)

    def compute_jacobian(self, state: RobotState) -> np.ndarray:
        """Rows of the identity on :math:`u_m`, shape (k, nu)."""
        return self._jacobian

    def compute_desired_velocity(self, state: RobotState) -> np.ndarray:
        r""":math:`-K e` [rad/s or m/s], shape (k,) (no feed-forward)."""
        if type(self).compute_reference_velocity is not Task.compute_reference_velocity:
            return super().compute_desired_velocity(state)
        return -self.gain * self.compute_error(state)

    def _compiled_rows(self) -> Any:
        """:mod:`wbc.tasks._rows_kernel` (None for a subclass), its arrays set.

        Joints read straight from q (nq = 1, limited) take ``posture_rows``;
        a task with a continuous joint (read from (cos, sin), or without
        limits) takes ``posture_wrapped_rows`` on the arm's positions
        (``_angles``).
        """
        if type(self) is not PostureTask:
            return None
        from wbc.tasks import _rows_kernel  # numba: loaded with the first workspace

        model, arm = self.robot.model, self.robot.arm_joint_ids
        joints = [model.joints[arm[i]] for i in self._index]
        self._angles = self._any_continuous or any(joint.nq != 1 for joint in joints)
        self._q_index = np.array([joint.idx_q for joint in joints], dtype=np.int64)
        self._m_index = np.array(self._index, dtype=np.int64)
        self._wrap = self._continuous.astype(np.int64)
        self._u_index = np.array(self._u_columns, dtype=np.int64)
        for index in (self._q_index, self._m_index, self._wrap, self._u_index):
            index.setflags(write=False)
        self._b_checked: object = None  # the b_out last checked (see _certain)
        return _rows_kernel

    def _velocity_row_writer(self) -> RowWriter | None:
        """:meth:`_write_rows` (see Task): J is constant, b in one compiled call."""
        rows = self._compiled_rows()
        if rows is None:
            return None
        if self._angles:
            kernel = rows.posture_wrapped_rows
            self._posture_wrapped_checked = kernel
            self._posture_wrapped = entry_point(kernel)  # (see _certain)
            return self._write_wrapped_rows
        self._posture_rows_checked = rows.posture_rows
        self._posture_rows = entry_point(rows.posture_rows)  # (see _certain)
        return self._write_rows

    def _write_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        r""":math:`-K (q_m - q_{m,d})` into ``b_out``; ``J_out`` is left as it is.

        The same operations as :meth:`compute_desired_velocity`
        (:func:`wbc.tasks._rows_kernel.posture_rows`).
        """
        run = self._posture_rows
        if not (
            b_out is self._b_checked
            and self.target is self._target_made
            and type(state) is RobotState
        ) and not self._certain(state, b_out):
            run = self._posture_rows_checked
        run(state.q, self._q_index, self.target, self.gain, b_out)

    def _write_wrapped_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        """:meth:`_write_rows` for a task with continuous joints.

        The arm's positions by the numpy methods' call (``arctan2`` of (sin,
        cos): the same floats), the rest compiled
        (:func:`wbc.tasks._rows_kernel.posture_wrapped_rows`).
        """
        run = self._posture_wrapped
        if not (
            b_out is self._b_checked
            and self.target is self._target_made
            and type(state) is RobotState
        ) and not self._certain(state, b_out):
            run = self._posture_wrapped_checked
        q_m = self.robot.arm_positions(state.q)
        run(q_m, self._m_index, self._wrap, self.target, self.gain, b_out)

    def _torque_row_writer(self) -> RowWriter | None:
        """:meth:`_write_torque_rows` (see Task): J is constant, no drift."""
        rows = self._compiled_rows()
        if rows is None:
            return None
        if self._angles:
            kernel = rows.posture_wrapped_torque_rows
            self._posture_wrapped_torque_checked = kernel
            self._posture_wrapped_torque = entry_point(kernel)
            return self._write_wrapped_torque_rows
        self._posture_torque_rows_checked = rows.posture_torque_rows
        self._posture_torque_rows = entry_point(rows.posture_torque_rows)
        return self._write_torque_rows

    def _certain(self, state: RobotState, b_out: np.ndarray) -> bool:
        """True if the writers' arguments have their kernels' types.

        Then the kernels' compiled entry points (:mod:`wbc._compiled`) are
        called, else numba's dispatch: a RobotState's q and u are float64 C
        arrays by construction, the target by :meth:`set_target`; checked
        when the target or b_out is not the one checked last.
        """
        if type(state) is not RobotState:
            return False
        target = self.target
        if not (
            type(target) is np.ndarray
            and target.dtype == np.float64
            and target.shape == (self.dimension,)
            and target.flags.c_contiguous
        ):
            return False
        self._target_made = target
        if not (
            type(b_out) is np.ndarray
            and b_out.dtype == np.float64
            and b_out.shape == (self.dimension,)
            and b_out.flags.c_contiguous
            and b_out.flags.writeable
        ):
            return False
        self._b_checked = b_out
        return True

    def _write_torque_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        r""":math:`-K_p e - K_d \dot q_m` into ``b_out``; ``J_out`` is left as it is.

        As :meth:`compute_desired_acceleration` minus the zero drift (the
        same operations, the same bits;
        :func:`wbc.tasks._rows_kernel.posture_torque_rows`).
        """
        gains = self._gains_memo  # self._torque_gains(), inlined
        if gains[0] is self.gain and gains[1] is self._kp and gains[2] is self._kd:
            kp, kd = gains[3]
        else:
            kp, kd = self._torque_gains()
        run = self._posture_torque_rows
        if not (
            b_out is self._b_checked
            and self.target is self._target_made
            and type(state) is RobotState
        ) and not self._certain(state, b_out):
            run = self._posture_torque_rows_checked
        run(state.q, self._q_index, self.target, state.u, self._u_index, kp, kd, b_out)

    def _write_wrapped_torque_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        """:meth:`_write_torque_rows` for a task with continuous joints.

        As :meth:`_write_wrapped_rows`
        (:func:`wbc.tasks._rows_kernel.posture_wrapped_torque_rows`).
        """
        gains = self._gains_memo  # self._torque_gains(), inlined
        if gains[0] is self.gain and gains[1] is self._kp and gains[2] is self._kd:
            kp, kd = gains[3]
        else:
            kp, kd = self._torque_gains()
        run = self._posture_wrapped_torque
        if not (
            b_out is self._b_checked
            and self.target is self._target_made
            and type(state) is RobotState
        ) and not self._certain(state, b_out):
            run = self._posture_wrapped_torque_checked
        q_m = self.robot.arm_positions(state.q)
        m_index, wrap, u_index = self._m_index, self._wrap, self._u_index
        run(q_m, m_index, wrap, self.target, state.u, u_index, kp, kd, b_out)

    def compute_desired_acceleration(self, state: RobotState) -> np.ndarray:
        r""":math:`-K_p e - K_d \dot q_m` [rad/s² or m/s²], shape (k,).

        :math:`\dot e = \dot q_m`: the Jacobian selects entries of u.
        """
        cls = type(self)
        if (
            cls.compute_reference_velocity is not Task.compute_reference_velocity
            or cls.compute_reference_acceleration
            is not Task.compute_reference_acceleration
        ):
            return super().compute_desired_acceleration(state)
        e = self.compute_error(state)
        kp, kd = self._torque_gains()
        return -kp * e - kd * state.u[self._u_slice]

    def __repr__(self) -> str:
        return f"PostureTask(joints={list(self.joints)}, gain={self.gain})"
