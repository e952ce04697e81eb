r"""FrameTask: pose, position, orientation or any selected axes of a frame.

The error is decoupled into a position and an orientation part (pin.log3 on
SO(3)), in world axes or in the frame's own (local) axes:

.. math::

    \text{world:}\quad e = \begin{bmatrix} p - p_d \\ \log(R R_d^T) \end{bmatrix},
    \qquad
    \text{local:}\quad e = \begin{bmatrix} R^T(p - p_d) \\ \log(R_d^T R) \end{bmatrix}.

The Jacobian is the exact derivative of this error for a fixed target
(:math:`\dot e = J_e\,\bar J u` with :math:`\bar J = J S`, eq. 16–17):

.. math::

    \text{world:}\ J_e = \begin{bmatrix} I & 0 \\ 0 & J_l^{-1}(\varphi) \end{bmatrix}
    J^{LWA},\qquad
    \text{local:}\ J_e = \begin{bmatrix} I & [e_p]_\times \\ 0 & J_r^{-1}(\varphi)
    \end{bmatrix} J^{LOCAL},

so near the target :math:`J_e \to J`. A mask keeps any subset of the six
coordinates ``x, y, z, rx, ry, rz``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc._compiled import entry_point
from wbc.exceptions import TaskDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks._so3 import (
    jacobian_rate,
    skew,
)
from wbc.tasks.task import Task

if TYPE_CHECKING:
    from wbc.tasks.task import RowWriter

AXIS_NAMES = ("x", "y", "z", "rx", "ry", "rz")
_PRESETS = {
    "pose": (True,) * 6,
    "position": (True, True, True, False, False, False),
    "orientation": (False, False, False, True, True, True),
}


def parse_axes(axes: str | Sequence[bool] | Sequence[str]) -> np.ndarray:
    """Parse an axis selection into a boolean mask of shape (6,).

    Accepts ``"pose"``, ``"position"``, ``"orientation"``, 6 booleans or axis
    names (``"x"``, ..., ``"rz"``).

    Raises:
        TaskDefinitionError: for anything else or an empty selection.
    """
    if isinstance(axes, str):
        if axes in _PRESETS:
            mask = np.array(_PRESETS[axes])
        elif axes in AXIS_NAMES:
            mask = np.array([a == axes for a in AXIS_NAMES])
        else:
            raise TaskDefinitionError(
                f"axes {axes!r} unknown; use 'pose', 'position', 'orientation', "
                f"6 booleans or names among {AXIS_NAMES}"
            )
    else:
        items = list(axes)
        if items and all(isinstance(a, str) for a in items):
            unknown = [a for a in items if a not in AXIS_NAMES]
            if unknown:
                raise TaskDefinitionError(
                    f"unknown axes {unknown}; known: {AXIS_NAMES}"
                )
            mask = np.array([a in items for a in AXIS_NAMES])
        elif len(items) == 6:
            mask = np.array([bool(a) for a in items])
        else:
            raise TaskDefinitionError(
                "axes must be 6 booleans (x, y, z, rx, ry, rz) or axis names, "
                f"got {axes!r}"
            )
    if not mask.any():
        raise TaskDefinitionError("axes select no coordinate")
    return mask


_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


def _as_target(
    target: pin.SE3 | npt.ArrayLike, mask: np.ndarray, name: str
) -> tuple[pin.SE3, np.ndarray, np.ndarray]:
    """(a copy of the target as an SE3, its rotation R_d, its position p_d [m]).

    R_d and p_d hold the SE3's floats: views of it, or for a position target
    the shared identity and the (read-only) position the SE3 was made from.
    """
    if isinstance(target, pin.SE3):
        out = pin.SE3(target)
    else:
        try:
            p = np.array(target, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TaskDefinitionError(
                f"{name}: target must be a pin.SE3 or a position (3,) [m], "
                f"got {target!r}"
            ) from exc
        if p.shape != (3,):
            raise TaskDefinitionError(
                f"{name}: target must be a pin.SE3 or a position (3,) [m], got shape "
                f"{p.shape}"
            )
        if mask[3:].any():
            raise TaskDefinitionError(
                f"{name}: a position-only target cannot drive orientation axes; give a "
                "pin.SE3 or use axes='position'"
            )
        out = pin.SE3(_EYE3, p)  # SE3 copies the rotation and p
        if not np.isfinite(p).all():
            raise TaskDefinitionError(f"{name}: target must be finite, got {out}")
        p.setflags(write=False)  # p_d, our own copy: the SE3's floats
        return out, _EYE3, p
    R_d, p_d = out.rotation, out.translation  # views of out
    if not (np.isfinite(p_d).all() and np.isfinite(R_d).all()):
        raise TaskDefinitionError(f"{name}: target must be finite, got {out}")
    return out, R_d, p_d


def _as_twist(value: npt.ArrayLike | None, what: str, name: str) -> np.ndarray:
    if value is None:
        return np.zeros(6)
    v = np.array(value, dtype=float).ravel()
    if v.shape == (3,):
        linear = v
        v = np.zeros(6)
        v[:3] = linear
    if v.shape != (6,) or not np.isfinite(v).all():
        raise TaskDefinitionError(
            f"{name}: {what} must be finite, shape (6,) [linear; angular] or (3,) "
            f"linear, got {value!r}"
        )
    return v


_F64 = np.dtype(np.float64)


def _is_array(
    a: object, shape: tuple[int, ...], fortran: bool = False, write: bool = False
) -> bool:
    """a is a float64 ndarray of this shape, C (or column-major) contiguous.

    And writeable if ``write``: the types the compiled kernels' entry points
    read unchecked (see :mod:`wbc._compiled`).
    """
    if type(a) is not np.ndarray or a.dtype != _F64 or a.shape != shape:
        return False
    flags = a.flags
    return (flags.f_contiguous if fortran else flags.c_contiguous) and (
        flags.writeable or not write
    )


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors (np.cross costs ~10 µs on arrays this small)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_IDENTITY3 = np.eye(3)
_IDENTITY3.setflags(write=False)


class _FrameTerms:
    """Per-state terms of a frame task (see ``FrameTask._terms``)."""

    __slots__ = ("state", "target", "R", "R_d", "e_p", "phi", "J_inv", "jacobian")

    def __init__(
        self,
        state: RobotState,
        target: pin.SE3,
        R: np.ndarray,
        R_d: np.ndarray,
        e_p: np.ndarray,
    ) -> None:
        self.state = state
        self.target = target
        self.R = R  # (3, 3) frame orientation in the world
        self.R_d = R_d  # (3, 3) target orientation
        self.e_p = e_p  # (3,) position error, world or local axes [m]
        self.phi: np.ndarray | None = None  # (3,) rotation error [rad]
        self.J_inv: np.ndarray = _IDENTITY3  # J_l^-1 (world) or J_r^-1 (local) of phi
        self.jacobian: np.ndarray | None = None  # the task's rows (read-only)


# joints whose motion subspace is constant in their child frame (bias c_J = 0):
# the compiled drift holds for them (wbc.tasks._rows_kernel._classical_drift)
_PLAIN_JOINTS = frozenset(
    f"JointModel{name}"
    for name in (
        "RX", "RY", "RZ", "RevoluteUnaligned", "RUBX", "RUBY", "RUBZ",
        "RevoluteUnboundedUnaligned", "PX", "PY", "PZ", "PrismaticUnaligned",
        "Planar", "FreeFlyer", "Spherical", "Translation",
    )
)  # fmt: skip


def _support_columns(
    model: pin.Model, frame: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The v columns of a frame's supporting joints, in tree order, and their ends.

    ``ends[k]``: one past the last column (within the first array) of the
    joint that column k belongs to (see
    :func:`wbc.tasks._rows_kernel._classical_drift`); read-only int64 arrays.
    None if a supporting joint is not of :data:`_PLAIN_JOINTS`.
    """
    columns: list[int] = []
    ends: list[int] = []
    for joint_id in model.supports[model.frames[frame].parentJoint][1:]:
        joint = model.joints[joint_id]
        if joint.shortname() not in _PLAIN_JOINTS:
            return None
        columns.extend(range(joint.idx_v, joint.idx_v + joint.nv))
        ends.extend([len(columns)] * joint.nv)
    support = np.array(columns, dtype=np.int64)
    joint_ends = np.array(ends, dtype=np.int64)
    for array in (support, joint_ends):
        array.setflags(write=False)
    return support, joint_ends


class FrameTask(Task):
    r"""Drive a robot frame to a target pose, on the selected axes.

    Args:
        robot: The robot.
        frame: Frame name (or index).
        target: Target pose (``pin.SE3``) or position (3,) [m]; can be set later
            with :meth:`set_target`.
        axes: ``"pose"``, ``"position"``, ``"orientation"``, 6 booleans or axis
            names among ``x, y, z, rx, ry, rz``.
        local: Express the error and the selected axes in the frame's own axes
            (True) or in world axes (False).
        weight: Weight per selected coordinate, in [1/m] or [1/rad].
        gain: :math:`K` [1/s].
        priority: Hierarchy level (0 highest).
        name: Status name; default ``"frame:<frame>"``.
        kp: Torque-level stiffness [1/s²] (default ``gain**2``).
        kd: Torque-level damping [1/s] (default ``2 sqrt(kp)``).

    Raises:
        FrameNotFound: if the frame is not in the model.
        TaskDefinitionError: for bad axes, gains, weights or targets.

    Change the target with :meth:`set_target` (or assign ``target`` a new
    ``pin.SE3``), not by editing ``task.target`` in place: the task keeps
    the arrays of the target it was given (a position target's are copies,
    so such an edit is not followed).
    """

    error_unit = "m|rad"

    def __init__(
        self,
        robot: MobileManipulator,
        frame: str | int,
        target: pin.SE3 | npt.ArrayLike | None = None,
        axes: str | Sequence[bool] | Sequence[str] = "pose",
        local: bool = False,
        weight: npt.ArrayLike = 1.0,
        gain: float = 1.0,
        priority: int = 0,
        name: str | None = None,
        kp: float | None = None,
        kd: float | None = None,
    ) -> None:
        self.robot = robot
        self.frame = frame
        self.frame_index = robot.frame_id(frame)
        self.mask = parse_axes(axes)
        self.local = bool(local)
        self._frame_name = robot.model.frames[self.frame_index].name
        super().__init__(int(self.mask.sum()), weight, gain, priority, name, kp, kd)
        self._linear = np.flatnonzero(self.mask[:3])  # selected rows of [e_p]
        self._angular = np.flatnonzero(self.mask[3:])  # selected rows of [phi]
        self._position_only = self._angular.size == 0
        self._all_position = self._position_only and self._linear.size == 3
        self._memo: _FrameTerms | None = None
        self._target_arrays: tuple[pin.SE3, np.ndarray, np.ndarray] | None = None
        self.target: pin.SE3 | None = None
        self.target_velocity = np.zeros(6)
        self.target_acceleration = np.zeros(6)
        # the twists made here or by set_target: float64 (6,) C arrays (the
        # writers' compiled entry points take them unchecked while they are set)
        self._twists = (self.target_velocity, self.target_acceleration)
        if target is not None:
            self.set_target(target)

    def _default_name(self) -> str:
        return f"frame:{self._frame_name}"

    def set_target(
        self,
        target: pin.SE3 | npt.ArrayLike,
        velocity: npt.ArrayLike | None = None,
        acceleration: npt.ArrayLike | None = None,
    ) -> None:
        """Set the target pose (a copy is stored) and its feed-forward motion.

        Args:
            target: ``pin.SE3`` or position (3,) [m] (position-only axes).
            velocity: Target twist [m/s; rad/s] in world axes, shape (6,) or (3,).
            acceleration: Target acceleration [m/s²; rad/s²], world axes.

        Raises:
            TaskDefinitionError: for a non-finite or ill-shaped target.
        """
        parts = _as_target(target, self.mask, self.name)
        self.target = parts[0]
        self._target_arrays = parts  # (see _target_parts)
        self.target_velocity = _as_twist(velocity, "velocity", self.name)
        self.target_acceleration = _as_twist(acceleration, "acceleration", self.name)
        self._twists = (self.target_velocity, self.target_acceleration)

    def _require_target(self) -> pin.SE3:
        if self.target is None:
            raise TaskDefinitionError(f"{self.name}: no target set (call set_target)")
        return self.target

    def _target_parts(self, target: pin.SE3) -> tuple[pin.SE3, np.ndarray, np.ndarray]:
        """(target, R_d, p_d), read from the SE3 once per target."""
        parts = self._target_arrays
        if parts is None or parts[0] is not target:
            p_d = target.translation  # pin.SE3: a float64 (3,) view
            if not _is_array(p_d, (3,)):  # (not an SE3: the writers' kernels' type)
                p_d = np.array(p_d, dtype=float)
            parts = self._target_arrays = (target, target.rotation, p_d)
        return parts

    def _current_target(self) -> tuple[pin.SE3, np.ndarray, np.ndarray]:
        """:meth:`_target_parts` of the target set now (raises if none)."""
        parts = self._target_arrays
        if parts is None or parts[0] is not self.target:
            parts = self._target_parts(self._require_target())
        return parts

    def _world_position_error(self, state: RobotState) -> np.ndarray:
        """:math:`p - p_d` in world axes [m], shape (3,)."""
        p_d = self._target_parts(self._require_target())[2]
        return state.frame_pose_matrix(self.frame_index)[:3, 3] - p_d

    # ------------------------------------------------------------ full 6-D terms
    def _terms(self, state: RobotState, rotation: bool = True) -> _FrameTerms:
        r"""Pose, errors and :math:`J_{l/r}^{-1}` at ``state``, once per state.

        ``rotation=False`` skips :math:`\log` and :math:`J^{-1}` (position rows).
        """
        target = self._require_target()
        terms = self._memo
        if terms is None or terms.state is not state or terms.target is not target:
            H = state.frame_pose_matrix(self.frame_index)
            _, R_d, p_d = self._target_parts(target)
            R = H[:3, :3]
            e_p = H[:3, 3] - p_d
            if self.local:
                e_p = R.T.dot(e_p)
            terms = self._memo = _FrameTerms(state, target, R, R_d, e_p)
        if rotation and terms.phi is None:
            # J_r^-1(log3 E) = pin.Jlog3(E); J_l^-1(phi) = J_r^-1(phi)^T
            if self.local:
                E = terms.R_d.T.dot(terms.R)
                terms.phi = pin.log3(E)
                terms.J_inv = pin.Jlog3(E)
            else:
                E = terms.R.dot(terms.R_d.T)
                terms.phi = pin.log3(E)
                terms.J_inv = pin.Jlog3(E).T
        return terms

    def compute_full_error(self, state: RobotState) -> np.ndarray:
        """The 6-D error [position m; rotation vector rad], unmasked, (6,)."""
        terms = self._terms(state)
        assert terms.phi is not None
        return np.concatenate([terms.e_p, terms.phi])

    def compute_error(self, state: RobotState) -> np.ndarray:
        """Selected coordinates of the decoupled SE(3) error [m, rad], shape (k,)."""
        if self._position_only:
            e_p = self._terms(state, rotation=False).e_p
            return e_p.copy() if self._all_position else e_p[self._linear]
        return self.compute_full_error(state)[self.mask]

    def compute_desired_velocity(self, state: RobotState) -> np.ndarray:
        r""":math:`\dot\xi_{ref} - K e` [m/s, rad/s], shape (k,)."""
        if not self._all_position or self.local:
            return super().compute_desired_velocity(state)
        # world position rows (the common case): the same terms, fewer calls
        parts = self._current_target()
        H = state.frame_pose_matrix(self.frame_index)
        return self.target_velocity[:3] - self.gain * (H[:3, 3] - parts[2])

    def _velocity_row_writer(self) -> RowWriter | None:
        """A writer of the rows in world axes (see Task); local axes: None.

        :meth:`_write_position_rows` for the three position rows,
        :meth:`_write_frame_rows` for any other selection.
        """
        return self._row_writer(torque=False)

    def _torque_row_writer(self) -> RowWriter | None:
        """As :meth:`_velocity_row_writer` at torque level.

        :meth:`_write_position_torque_rows` or :meth:`_write_frame_torque_rows`.
        """
        return self._row_writer(torque=True)

    def _row_writer(self, torque: bool) -> RowWriter | None:
        if type(self) is not FrameTask or self.local:
            return None
        from wbc.tasks import _rows_kernel  # numba: loaded with the first workspace

        self._rows_kernel = _rows_kernel
        found = _support_columns(self.robot.model, self.frame_index)
        if found is None:  # a joint whose bias c_J is not zero: the methods
            return None
        self._support, self._support_ends = found
        # the position kernels' compiled entry points (wbc._compiled), called
        # when every argument's type is certain (see _certain), else numba's
        # dispatch
        self._position_rows = entry_point(_rows_kernel.position_rows)
        self._position_torque_rows = entry_point(_rows_kernel.position_torque_rows)
        # the frame's placement, written by frame_placement (all its arguments'
        # types certain: ours, and pinocchio's views when kept[4])
        self._frame_placement = entry_point(_rows_kernel.frame_placement)
        self._frame_placement_checked = _rows_kernel.frame_placement
        self._frame_rows = entry_point(_rows_kernel.frame_rows)
        self._frame_torque_rows = entry_point(_rows_kernel.frame_torque_rows)
        self._R = np.empty((3, 3), order="F")  # orientation, as pin.SE3.rotation
        self._p = np.empty(3)  # position [m]
        self._outs: tuple[object, object] = (None, None)  # J_out, b_out checked
        # (data, data.J, oMi[parent].rotation, .translation, their types
        # certain): live views, kept per Data (see _keep_data)
        self._data_J: tuple[object, np.ndarray, np.ndarray, np.ndarray, bool] | None = (
            None
        )
        frame = self.robot.model.frames[self.frame_index]
        self._parent = frame.parentJoint
        # the frame's constant placement in its parent joint's frame
        self._t_p = np.array(frame.placement.translation)  # [m], (3,)
        self._R_p = np.ascontiguousarray(frame.placement.rotation)  # (3, 3)
        for array in (self._t_p, self._R_p):
            array.setflags(write=False)
        if self._all_position:
            if torque:
                return self._write_position_torque_rows
            return self._write_position_rows
        self._coordinates = np.flatnonzero(self.mask).astype(np.int64)
        return self._write_frame_torque_rows if torque else self._write_frame_rows

    def _write_frame_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        r"""The selected rows in world axes, in place (one compiled call).

        As :meth:`compute_jacobian` and :meth:`compute_desired_velocity` give
        them: :math:`\varphi = \log(R R_d^T)`, :math:`J_l^{-1}` from
        ``pin.Jlog3`` (:func:`wbc.tasks._rows_kernel.frame_rows`).
        """
        if self.local:  # set after the writer was made: the methods
            self._write_generic_velocity(state, J_out, b_out)
            return
        kept, parts = self._placement(state)
        R, p = self._R, self._p
        E = R.dot(parts[1].T)  # (numpy's new float64 C arrays, as log3's)
        run = self._frame_rows  # (see _write_position_rows)
        outs, twists = self._outs, self._twists
        if not (
            J_out is outs[0]
            and b_out is outs[1]
            and twists[0] is self.target_velocity
            and type(state) is RobotState
            and kept[4]
        ) and not self._certain(state, J_out, b_out):
            run = self._rows_kernel.frame_rows
        run(
            kept[1],
            self._support,
            state.S,
            p,
            parts[2],
            E,
            pin.log3(E),
            pin.Jlog3(E).T,
            self.target_velocity,
            self._coordinates,
            self.gain,
            J_out,
            b_out,
        )

    def _write_position_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        r"""World position rows in place: :math:`\bar J_{1:3}`, :math:`\dot p_d - Ke`.

        As :meth:`compute_jacobian` and :meth:`compute_desired_velocity` give
        them, e = p - p_d [m], in one compiled call
        (:func:`wbc.tasks._rows_kernel.position_rows`).
        """
        if self.local:  # set after the writer was made: the methods
            self._write_generic_velocity(state, J_out, b_out)
            return
        parts = self._target_arrays
        if parts is None or parts[0] is not self.target:
            parts = self._current_target()
        robot = self.robot
        if robot._owner is not state:  # state._kinematics(), inlined
            state._compute_kinematics()
        kept = self._data_J
        if kept is None or kept[0] is not robot.data:
            kept = self._keep_data(robot.data)
        run = self._position_rows  # the entry point if the arguments are certain
        outs, twists = self._outs, self._twists
        if not (
            J_out is outs[0]
            and b_out is outs[1]
            and twists[0] is self.target_velocity
            and type(state) is RobotState
            and kept[4]
        ) and not self._certain(state, J_out, b_out):
            run = self._rows_kernel.position_rows
        # the frame's position from data.oMi in the kernel (the floats of
        # pin.updateFramePlacement; data.oMf is not written)
        run(
            kept[1],
            self._support,
            state.S,
            kept[2],
            kept[3],
            self._t_p,
            parts[2],
            self.target_velocity,
            self.gain,
            J_out,
            b_out,
        )

    def _write_frame_torque_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        r"""The selected rows in world axes at torque level (one compiled call).

        :meth:`compute_jacobian` and :meth:`compute_desired_acceleration`
        minus :meth:`compute_drift`, as the controllers stack them
        (:func:`wbc.tasks._rows_kernel.frame_torque_rows`).
        """
        if self.local:  # set after the writer was made: the methods
            self._write_generic_torque(state, J_out, b_out)
            return
        kept, parts = self._placement(state)
        R, p = self._R, self._p
        E = R.dot(parts[1].T)
        gains = self._gains_memo  # self._torque_gains(), inlined
        if gains[0] is self.gain and gains[1] is self._kp and gains[2] is self._kd:
            kp, kd = gains[3]
        else:
            kp, kd = self._torque_gains()
        robot = self.robot
        run = self._frame_torque_rows  # (see _write_position_rows)
        outs, twists = self._outs, self._twists
        if not (
            J_out is outs[0]
            and b_out is outs[1]
            and twists[0] is self.target_velocity
            and twists[1] is self.target_acceleration
            and type(state) is RobotState
            and kept[4]
        ) and not self._certain(state, J_out, b_out):
            run = self._rows_kernel.frame_torque_rows
        run(  # the drift from data.J and v
            kept[1],
            self._support,
            self._support_ends,
            state.S,
            state.v,
            # state.drift_joint_acceleration (S constant: robot._zero_velocity)
            robot._zero_velocity
            if robot._S_constant is not None
            else state.drift_joint_acceleration,
            state.u,
            p,
            parts[2],
            E,
            pin.log3(E),
            pin.Jlog3(E).T,
            self.target_velocity,
            self.target_acceleration,
            self._coordinates,
            kp,
            kd,
            J_out,
            b_out,
        )

    def _write_position_torque_rows(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        r"""World position rows at torque level in place (one compiled call).

        :math:`\bar J_{1:3}` and :meth:`compute_desired_acceleration` minus
        :meth:`compute_drift`, as the controllers stack them
        (:func:`wbc.tasks._rows_kernel.position_torque_rows`).
        """
        if self.local:  # set after the writer was made: the methods
            self._write_generic_torque(state, J_out, b_out)
            return
        parts = self._target_arrays
        if parts is None or parts[0] is not self.target:
            parts = self._current_target()
        robot = self.robot
        if robot._owner is not state:  # state._kinematics(), inlined
            state._compute_kinematics()
        kept = self._data_J
        if kept is None or kept[0] is not robot.data:
            kept = self._keep_data(robot.data)
        gains = self._gains_memo  # self._torque_gains(), inlined
        if gains[0] is self.gain and gains[1] is self._kp and gains[2] is self._kd:
            kp, kd = gains[3]
        else:
            kp, kd = self._torque_gains()
        run = self._position_torque_rows  # (see _write_position_rows)
        outs, twists = self._outs, self._twists
        if not (
            J_out is outs[0]
            and b_out is outs[1]
            and twists[0] is self.target_velocity
            and twists[1] is self.target_acceleration
            and type(state) is RobotState
            and kept[4]
        ) and not self._certain(state, J_out, b_out):
            run = self._rows_kernel.position_torque_rows
        run(  # the drift from data.J and v
            kept[1],
            self._support,
            self._support_ends,
            state.S,
            kept[2],  # the frame's position from data.oMi (see _write_position_rows)
            kept[3],
            self._t_p,
            parts[2],
            self.target_velocity,
            self.target_acceleration,
            state.u,
            state.v,
            # state.drift_joint_acceleration (S constant: robot._zero_velocity)
            robot._zero_velocity
            if robot._S_constant is not None
            else state.drift_joint_acceleration,
            kp,
            kd,
            J_out,
            b_out,
        )

    def _placement(
        self, state: RobotState
    ) -> tuple[
        tuple[object, np.ndarray, np.ndarray, np.ndarray, bool],
        tuple[pin.SE3, np.ndarray, np.ndarray],
    ]:
        """The frame's placement at ``state`` into ``_R``, ``_p``; (kept, target).

        From the parent joint's live ``data.oMi`` views and the frame's
        constant placement (:func:`wbc.tasks._rows_kernel.frame_placement`:
        the floats of ``pin.updateFramePlacement``; ``data.oMf`` is not
        written), and the target's arrays (see :meth:`_current_target`).
        """
        parts = self._target_arrays
        if parts is None or parts[0] is not self.target:
            parts = self._current_target()
        robot = self.robot
        if robot._owner is not state:  # state._kinematics(), inlined
            state._compute_kinematics()
        kept = self._data_J
        if kept is None or kept[0] is not robot.data:
            kept = self._keep_data(robot.data)
        place = self._frame_placement if kept[4] else self._frame_placement_checked
        place(kept[2], kept[3], self._R_p, self._t_p, self._R, self._p)
        return kept, parts

    def _keep_data(
        self, data: pin.Data
    ) -> tuple[object, np.ndarray, np.ndarray, np.ndarray, bool]:
        """(data, data.J, R_i, t_i, certain): live views into ``data``, kept with it.

        ``data.J`` and the parent joint's placement ``data.oMi[parent]``
        (orientation R_i (3, 3), position t_i [m] (3,)) as views of pinocchio's
        buffers: they follow each ``computeJointJacobians`` on this Data.
        ``certain``: they have the kernels' types (float64, column-major).
        """
        placement = data.oMi[self._parent]
        J, R_i, t_i = data.J, placement.rotation, placement.translation
        certain = (  # pinocchio's column-major buffers: the kernels' types
            _is_array(R_i, (3, 3), fortran=True)
            and _is_array(t_i, (3,))
            and _is_array(J, J.shape, fortran=True)
        )
        kept = self._data_J = (data, J, R_i, t_i, certain)
        return kept

    def _certain(self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray) -> bool:
        """True if the writers' arguments have their kernel's types.

        Checked when the caller's (J_out, b_out) or the twists are not those
        checked last: a RobotState's S, u, v and S_dot u are float64 C
        arrays by construction, the target's p_d by :meth:`set_target` or
        :meth:`_target_parts`, pinocchio's views by :meth:`_keep_data`.
        """
        kept = self._data_J
        if type(state) is not RobotState or kept is None or not kept[4]:
            return False
        v_d, a_d = self.target_velocity, self.target_acceleration
        twists = self._twists
        if twists[0] is not v_d or twists[1] is not a_d:
            if not (_is_array(v_d, (6,)) and _is_array(a_d, (6,))):
                return False
            self._twists = (v_d, a_d)
        # _is_array(J_out, (k, nu), write=True) and (b_out, (k,)), inlined
        if not (
            type(J_out) is np.ndarray
            and type(b_out) is np.ndarray
            and J_out.dtype is _F64
            and b_out.dtype is _F64
            and J_out.shape == (self.dimension, self.robot.nu)
            and b_out.shape == (self.dimension,)
        ):
            return False
        J_flags, b_flags = J_out.flags, b_out.flags
        if not (
            J_flags.c_contiguous
            and J_flags.writeable
            and b_flags.c_contiguous
            and b_flags.writeable
        ):
            return False
        self._outs = (J_out, b_out)
        return True

    def _write_generic_velocity(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        np.copyto(J_out, self.compute_jacobian(state))
        np.copyto(b_out, self.compute_desired_velocity(state))

    def _write_generic_torque(
        self, state: RobotState, J_out: np.ndarray, b_out: np.ndarray
    ) -> None:
        np.copyto(J_out, self.compute_jacobian(state))
        acceleration = self.compute_desired_acceleration(state)
        np.copyto(b_out, acceleration - self.compute_drift(state))

    def compute_desired_acceleration(self, state: RobotState) -> np.ndarray:
        r""":math:`\ddot\xi_{ref} - K_p e - K_d \dot e` [m/s², rad/s²], shape (k,)."""
        if not self._all_position or self.local:
            return super().compute_desired_acceleration(state)
        e_p = self._world_position_error(state)
        J = state.frame_jacobian_u(self.frame_index)
        e_dot = J[:3].dot(state.u) - self.target_velocity[:3]
        kp, kd = self._torque_gains()
        return self.target_acceleration[:3] - kp * e_p - kd * e_dot

    def compute_jacobian(self, state: RobotState) -> np.ndarray:
        r""":math:`\dot e = J_e \bar J u` on the selected rows, shape (k, nu)."""
        J = state.frame_jacobian_u(self.frame_index, local=self.local)  # (6, nu)
        if self._position_only and not self.local:  # J_e = I on these rows
            return J[:3] if self._all_position else J[self._linear]
        terms = self._terms(state, rotation=not self._position_only)
        if terms.jacobian is not None:  # once per state and target
            return terms.jacobian
        rows = []
        if self._linear.size:
            linear = J[:3]
            if self.local:  # + [e_p]x on the angular rows
                linear = linear + skew(terms.e_p) @ J[3:]
            rows.append(linear[self._linear])
        if self._angular.size:
            rows.append(terms.J_inv.dot(J[3:])[self._angular])
        out = rows[0] if len(rows) == 1 else np.concatenate(rows)
        out.setflags(write=False)
        terms.jacobian = out
        return out

    def compute_reference_velocity(self, state: RobotState) -> np.ndarray:
        """Error rate that follows the target's twist, selected rows, shape (k,)."""
        return self._reference(state, self.target_velocity)

    def compute_reference_acceleration(self, state: RobotState) -> np.ndarray:
        """The target's acceleration mapped like its velocity (first order), (k,)."""
        return self._reference(state, self.target_acceleration)

    def _reference(self, state: RobotState, twist: np.ndarray) -> np.ndarray:
        """A target twist (or its rate) mapped to error coordinates, shape (k,)."""
        if not twist.any():
            return np.zeros(self.dimension)
        self._require_target()
        if self._position_only and not self.local:
            return twist[:3] if self._all_position else twist[self._linear]
        terms = self._terms(state, rotation=not self._position_only)
        lin, ang = twist[:3], twist[3:]
        if self.local:
            lin = terms.R.T @ lin
            if not self._position_only:
                ang = terms.J_inv @ (terms.R.T @ ang)
        elif not self._position_only:
            ang = terms.J_inv @ ((terms.R @ terms.R_d.T) @ ang)
        return np.concatenate([lin, ang])[self.mask]

    def compute_drift(self, state: RobotState) -> np.ndarray:
        r""":math:`\frac{d}{dt}(J_e \bar J)\,u` for a fixed target, selected rows, (k,).

        Built from the frame's classical drift acceleration (world axes) and the
        complex-step derivative of :math:`J_{l/r}^{-1}`.
        """
        drift = state.frame_drift_acceleration(self.frame_index)  # classical, world
        if self._position_only and not self.local:
            return drift[:3] if self._all_position else drift[self._linear]
        terms = self._terms(state, rotation=not self._position_only)
        R, e_p, phi = terms.R, terms.e_p, terms.phi
        twist = state.frame_velocity(self.frame_index)  # world axes
        v, w = twist[:3], twist[3:]
        a, alpha = drift[:3], drift[3:]
        if self.local:
            v_l, w_l = R.T @ v, R.T @ w
            a_l = R.T @ a - _cross(w_l, v_l)  # d/dt of the local linear velocity
            alpha_l = R.T @ alpha
            e_p_dot = v_l + _cross(e_p, w_l)
            lin = a_l + _cross(e_p_dot, w_l) + _cross(e_p, alpha_l)
            if self._position_only:
                return lin[self._linear]
            assert phi is not None
            phi_dot = terms.J_inv @ w_l
            ang = terms.J_inv @ alpha_l + jacobian_rate(phi, phi_dot, left=False) @ w_l
        else:
            assert phi is not None
            phi_dot = terms.J_inv @ w
            lin = a
            ang = terms.J_inv @ alpha + jacobian_rate(phi, phi_dot, left=True) @ w
        return np.concatenate([lin, ang])[self.mask]

    def __repr__(self) -> str:
        axes = [a for a, m in zip(AXIS_NAMES, self.mask, strict=True) if m]
        target = None if self.target is None else np.round(self.target.translation, 4)
        return (
            f"FrameTask({self._frame_name!r}, axes={axes}, local={self.local}, "
            f"gain={self.gain}, target={target})"
        )
