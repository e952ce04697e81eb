"""RobotState: q, u and everything computed from them once per control tick."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc.exceptions import ModelDefinitionError
from wbc.model.robot import MobileManipulator

if TYPE_CHECKING:
    from wbc.model.dynamics import ReducedDynamics

_T = TypeVar("_T")


class cached_property(Generic[_T]):  # noqa: N801 - named like functools'
    """functools.cached_property without its lock (Python 3.11 takes one per read).

    A non-data descriptor: the first read stores the value in the instance's
    ``__dict__``, which then shadows the descriptor.
    """

    def __init__(self, function: Callable[[Any], _T]) -> None:
        self.function = function
        self.name = function.__name__
        self.__doc__ = function.__doc__

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, instance: Any, owner: type | None = None) -> _T:
        if instance is None:
            return self  # type: ignore[return-value]
        value = self.function(instance)
        instance.__dict__[self.name] = value
        return value


class _JointVelocity:
    """Joint velocity v = S u, shape (nv,) (read-only; computed on first read).

    :class:`cached_property` with the body inlined: one Python call less on
    each state's first read (~0.1 µs).
    """

    def __get__(self, instance: Any, owner: type | None = None) -> np.ndarray:
        if instance is None:
            return self  # type: ignore[return-value]
        v = instance.S.dot(instance.u)
        v.setflags(write=False)
        instance.__dict__["v"] = v
        return v


_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_LOCAL = pin.ReferenceFrame.LOCAL


class RobotState:
    r"""A read-only snapshot of the robot at (q, u), with its kinematics.

    On construction it computes S(q), joint placements and joint Jacobians
    (one ``computeJointJacobians`` pass). v = S u and frame quantities are
    computed on first use and cached; :attr:`data` completes the rest of
    pinocchio's kinematics (joint velocities, every frame placement) when it
    is first read.

    Frames: Jacobians and velocities are in ``LOCAL_WORLD_ALIGNED`` (origin at
    the frame, axes of the world) unless ``local=True``; rows are
    [linear (m/s), angular (rad/s)].

    Args:
        robot: The robot.
        q: Configuration, shape (nq,).
        u: Reduced velocity, shape (nu,); zeros if omitted.
    """

    def __init__(
        self, robot: MobileManipulator, q: npt.ArrayLike, u: npt.ArrayLike | None = None
    ) -> None:
        self.robot = robot
        q_arr = np.array(q, dtype=float)
        u_arr = np.zeros(robot.nu) if u is None else np.array(u, dtype=float)
        if q_arr.shape != (robot.nq,):
            raise ModelDefinitionError(
                f"q must have shape ({robot.nq},) for {robot.name!r}, got {q_arr.shape}"
            )
        if u_arr.shape != (robot.nu,):
            raise ModelDefinitionError(
                f"u must have shape ({robot.nu},) for {robot.name!r}, got {u_arr.shape}"
            )
        q_arr.setflags(write=False)
        u_arr.setflags(write=False)
        self.q, self.u = q_arr, u_arr
        S = robot._S_constant  # (nv, nu), read-only
        if S is None:  # the steering angles once per state (S, S_dot, drift_jacobian)
            steering = robot.steering_angles(q_arr)
            steering.setflags(write=False)
            self.__dict__["steering_angles"] = steering  # the cached property's
            S = robot.shared_S(q_arr, steering)
        self.S = S
        # (_second_order, _complete, _dynamics and the memos: the class's
        # defaults until set; a control tick reads them, most never set them)
        # _compute_kinematics, inlined: joint placements and Jacobians, one pass
        pin.computeJointJacobians(robot.model, robot.data, q_arr)
        robot._owner = self

    v = _JointVelocity()  # v = S u, (nv,), read-only, on first read
    _second_order = False  # data holds this state's second-order kinematics
    _complete = False  # data holds every frame placement and joint velocity
    _dynamics: ReducedDynamics | None = None  # (fast_reduced_dynamics')
    # the lean torque tick's (A, [A_bar; n_bar], M_bar), writeable, not yet
    # made the read-only ReducedDynamics above (see computed_dynamics)
    _raw_dynamics: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # memos per frame, made on first use
    @cached_property
    def _frame_jacobians(self) -> dict[tuple[str | int, bool], np.ndarray]:
        """(frame, local) -> J on v."""
        return {}

    @cached_property
    def _frame_jacobians_u(self) -> dict[tuple[str | int, bool], np.ndarray]:
        """(frame, local) -> J S."""
        return {}

    @cached_property
    def _frame_poses(self) -> dict[str | int, np.ndarray]:
        """frame -> its pose."""
        return {}

    # ------------------------------------------------------------ pinocchio data
    def _compute_kinematics(self) -> None:
        robot = self.robot
        # joint placements (forward kinematics) and joint Jacobians in one pass
        pin.computeJointJacobians(robot.model, robot.data, self.q)
        robot._owner = self
        self._second_order = False
        self._complete = False

    def _kinematics(self) -> pin.Data:
        """The shared data with this state's joint placements and Jacobians."""
        if self.robot._owner is not self:
            self._compute_kinematics()
        return self.robot.data

    @property
    def data(self) -> pin.Data:
        """Pinocchio data holding this state's kinematics (shared buffer).

        Joint placements and Jacobians, joint velocities (``data.v``) and every
        frame placement (``data.oMf``) are those of this state.
        """
        data = self._kinematics()
        if not self._complete:
            model = self.robot.model
            if not self._second_order:  # the second-order pass set data.v too
                pin.forwardKinematics(model, data, self.q, self.v)
            pin.updateFramePlacements(model, data)
            self._complete = True
        return data

    def with_q(self, q: npt.ArrayLike) -> RobotState:
        """A new state at configuration q with the same u."""
        return RobotState(self.robot, q, self.u)

    def with_u(self, u: npt.ArrayLike) -> RobotState:
        """A new state at the same q with reduced velocity u."""
        return RobotState(self.robot, self.q, u)

    # ------------------------------------------------------------ model terms
    @property
    def computed_dynamics(self) -> ReducedDynamics | None:
        r"""The reduced dynamics (eq. 25) if they were computed for this state.

        :func:`wbc.controllers.formulation.fast_reduced_dynamics` stores
        them here (the torque-level controllers call it before they read
        the constraints), read-only; None until then (velocity level).
        Never computes them.

        The weighted QP's lean torque tick keeps its terms unwrapped
        (``_raw_dynamics``: about 0.7 µs a tick): they are wrapped, made
        read-only and stored in ``_dynamics`` on the first read here.
        """
        dynamics = self._dynamics
        if dynamics is None and self._raw_dynamics is not None:
            dynamics = self._wrap_raw_dynamics()
        return dynamics

    def _wrap_raw_dynamics(self) -> ReducedDynamics:
        """``_raw_dynamics`` as :func:`fast_reduced_dynamics` stores them."""
        from wbc.model.dynamics import ReducedDynamics

        raw = self._raw_dynamics
        assert raw is not None
        A, reduced, M_bar = raw
        A.setflags(write=False)
        reduced.setflags(write=False)
        nu = reduced.shape[1]
        dynamics = self._dynamics = ReducedDynamics(A, reduced[:nu], reduced[nu], M_bar)
        self._raw_dynamics = None
        return dynamics

    @cached_property
    def D(self) -> np.ndarray:
        """Rolling rows of eq. (7), shape (n_constraints, nv); D S = 0."""
        return self.robot.D(self.q)

    @cached_property
    def drift_joint_acceleration(self) -> np.ndarray:
        r""":math:`\dot S u`, the joint acceleration at :math:`\dot u = 0`, (nv,).

        Zero without steered wheels (S constant). Read-only.
        """
        robot = self.robot
        if robot._S_constant is not None:
            zeros = robot._zero_velocity
        else:
            zeros = self.S_dot.dot(self.u)
            zeros.setflags(write=False)
        return zeros

    @cached_property
    def S_dot(self) -> np.ndarray:
        """Ṡ(q, u), shape (nv, nu)."""
        robot = self.robot
        if robot._S_constant is not None:
            return np.zeros((robot.nv, robot.nu))
        return robot.S_dot(self.q, self.u, self.S, self.steering_angles)

    @cached_property
    def drift_jacobian(self) -> np.ndarray:
        """Jacobian in u of Ṡ(q, u) u, shape (nv, nu) (see MobileManipulator)."""
        robot = self.robot
        if robot._S_constant is not None:
            return np.zeros((robot.nv, robot.nu))
        return robot.drift_jacobian(
            self.q, self.u, self.S, self.steering_angles, self.S_dot
        )

    @cached_property
    def motor_rate_map(self) -> np.ndarray:
        """Motor rates as a linear map of u, shape (n_motors, nu) (read-only)."""
        return self.robot.shared_motor_rate_map(self.q, self.S)

    @property
    def motor_rates(self) -> np.ndarray:
        """Current motor rates [rad/s or m/s], shape (n_motors,)."""
        return self.v[self.robot.motor_v_index]

    @cached_property
    def steering_angles(self) -> np.ndarray:
        """Steering joint angles [rad], shape (N_st,) (read-only)."""
        angles = self.robot.steering_angles(self.q)
        angles.setflags(write=False)
        return angles

    @cached_property
    def platform_pose(self) -> np.ndarray:
        """(x, y, θ) of the platform in the world [m, m, rad]."""
        return self.robot.platform_pose(self.q)

    @cached_property
    def arm_positions(self) -> np.ndarray:
        """Arm joint positions [rad or m], shape (n_arm,)."""
        return self.robot.arm_positions(self.q)

    # ------------------------------------------------------------ frames
    def frame_placement(self, frame: str | int) -> pin.SE3:
        """Pose of a frame in the world (a copy)."""
        fid = self.robot.frame_id(frame)
        return pin.SE3(
            pin.updateFramePlacement(self.robot.model, self._kinematics(), fid)
        )

    def frame_pose_matrix(self, frame: str | int) -> np.ndarray:
        r"""Pose of a frame in the world as a homogeneous matrix, shape (4, 4).

        ``H[:3, :3]`` is the rotation R, ``H[:3, 3]`` the position [m]. Cached
        and read-only: the cheap way to read a pose in the control loop.
        """
        H = self._frame_poses.get(frame)
        if H is None:
            fid = self.robot.frame_id(frame)
            H = pin.updateFramePlacement(
                self.robot.model, self._kinematics(), fid
            ).homogeneous
            H.setflags(write=False)
            self._frame_poses[frame] = H
        return H

    def frame_jacobian(self, frame: str | int, local: bool = False) -> np.ndarray:
        """Frame Jacobian J(q) on v, shape (6, nv), LOCAL_WORLD_ALIGNED or LOCAL.

        Cached and read-only.
        """
        key = (frame, local)
        J = self._frame_jacobians.get(key)
        if J is None:
            fid = self.robot.frame_id(frame)
            J = pin.getFrameJacobian(
                self.robot.model, self._kinematics(), fid, _LOCAL if local else _LWA
            )
            J.setflags(write=False)
            self._frame_jacobians[key] = J
        return J

    def frame_jacobian_u(self, frame: str | int, local: bool = False) -> np.ndarray:
        r"""Reduced Jacobian :math:`\bar J = J S` on u, shape (6, nu) (eq. 16–17).

        Cached and read-only.
        """
        key = (frame, local)
        J_bar = self._frame_jacobians_u.get(key)
        if J_bar is None:
            J = self._frame_jacobians.get(key)
            if J is None:
                J = self.frame_jacobian(frame, local)
            J_bar = J.dot(self.S)  # (6, nu)
            J_bar.setflags(write=False)
            self._frame_jacobians_u[key] = J_bar
        return J_bar

    def operational_jacobian(
        self,
        frame: str | int,
        axes: npt.ArrayLike | None = None,
        local: bool = False,
        with_steering: bool = False,
    ) -> np.ndarray:
        r"""B̄ = B S on u for selected operational axes (eq. 14–17).

        Args:
            frame: The operational frame.
            axes: Boolean mask over (x, y, z, rx, ry, rz), or row indices;
                default all six.
            local: Axes of the frame instead of the world's.
            with_steering: Append the rows of the steering commands
                :math:`\doteta_c = u_{st}` (z = [ξ; β_c] of eq. 14).

        Returns:
            B̄, shape (k [+ δ_st], nu).
        """
        J_bar = self.frame_jacobian_u(frame, local)
        if axes is not None:
            J_bar = J_bar[np.asarray(axes)]
        if not with_steering:
            return J_bar
        robot = self.robot
        steering_rows = np.zeros((robot.delta_st, robot.nu))
        steering_rows[np.arange(robot.delta_st), robot.idx_u_st] = 1.0
        return np.vstack([J_bar, steering_rows])

    def frame_velocity(self, frame: str | int, local: bool = False) -> np.ndarray:
        """Frame twist [linear m/s, angular rad/s], shape (6,)."""
        return self.frame_jacobian(frame, local).dot(self.v)

    def frame_drift_acceleration(
        self, frame: str | int, local: bool = False
    ) -> np.ndarray:
        r"""Frame acceleration at :math:`\dot u = 0`: :math:`J\dot S u + \dot J v`.

        Classical (not spatial) linear acceleration of the frame origin
        [m/s²] and angular acceleration [rad/s²], shape (6,), a new array,
        ``LOCAL_WORLD_ALIGNED`` unless ``local=True``. The frame's
        acceleration is ``frame_jacobian_u(frame) @ u_dot + drift``
        (eq. 16–17 differentiated). The first call of a state runs
        pinocchio's second-order kinematics with :math:`\ddot q = \dot S u`
        on the shared data; later calls read it.
        """
        robot = self.robot
        data = robot.data
        if robot._owner is not self:  # another state's kinematics: recomputed
            data = self._kinematics()
        if not self._second_order:
            if robot._S_constant is not None:  # S_dot u = 0
                a = robot._zero_velocity
            else:
                a = self.drift_joint_acceleration
            pin.forwardKinematics(robot.model, data, self.q, self.v, a)
            self._second_order = True
        try:
            fid = robot._frame_ids[frame]  # a name or index already checked
        except (KeyError, TypeError):
            fid = robot.frame_id(frame)  # checks it (FrameNotFound)
        acc = pin.getFrameClassicalAcceleration(
            robot.model, data, fid, _LOCAL if local else _LWA
        )
        return acc.vector.copy()  # (the view's Motion is freed with acc)

    def __repr__(self) -> str:
        return (
            f"RobotState({self.robot.name!r}, pose={np.round(self.platform_pose, 3)})"
        )
