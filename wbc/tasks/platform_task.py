r"""PlatformTask: the platform pose :math:`\xi_p = (x, y, \theta)` or its velocity.

Pose mode (world axes), with :math:`S_p` the platform rows of S (eq. 13,
:math:`v_p = \Sigma u_{mobp}` in the platform frame):

.. math::

    e = \begin{bmatrix} x - x_d \\ y - y_d \\ \theta - \theta_d \end{bmatrix},\qquad
    \dot\xi_p = R(\theta) S_p u,\qquad
    \text{drift} = \dot R(\theta) S_p u + R(\theta)\dot S_p u.

Velocity mode (no pose target; platform-frame axes :math:`v_x, v_y, \omega`):
the error is zero and the task asks for :math:`S_p u = v_{ref}`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from wbc.exceptions import TaskDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.posture_task import wrap_angle
from wbc.tasks.task import Task


def _rotation(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _vector3(value: npt.ArrayLike | None, what: str) -> np.ndarray:
    if value is None:
        return np.zeros(3)
    v = np.array(value, dtype=float).ravel()
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise TaskDefinitionError(
            f"platform task: {what} must be 3 finite values, got {value!r}"
        )
    return v


class PlatformTask(Task):
    """Drive the platform to a pose (world) or at a velocity (platform frame).

    Args:
        robot: The robot.
        target: Pose (x [m], y [m], theta [rad]) in the world; None selects
            velocity mode.
        velocity: Pose mode: feed-forward (xdot, ydot, thetadot) in the world
            [m/s, rad/s]. Velocity mode: the platform velocity (vx, vy, omega)
            in the platform frame to track.
        axes: Three booleans selecting (x, y, theta) or (vx, vy, omega).
        weight: Weight per selected coordinate.
        gain: :math:`K` [1/s] (pose mode).
        priority: Hierarchy level (0 highest).
        name: Status name; default ``"platform"``.
        kp: Torque-level stiffness [1/s²].
        kd: Torque-level damping [1/s]; in velocity mode the acceleration
            asked is ``-kd (S_p u - velocity)``.

    Raises:
        TaskDefinitionError: for bad targets, axes, gains or weights.
    """

    error_unit = "m|rad"

    def __init__(
        self,
        robot: MobileManipulator,
        target: npt.ArrayLike | None = None,
        velocity: npt.ArrayLike | None = None,
        axes: Sequence[bool] = (True, True, True),
        weight: npt.ArrayLike = 1.0,
        gain: float = 1.0,
        priority: int = 0,
        name: str | None = None,
        kp: float | None = None,
        kd: float | None = None,
    ) -> None:
        self.robot = robot
        self.mask = np.array([bool(a) for a in axes])
        if self.mask.shape != (3,) or not self.mask.any():
            raise TaskDefinitionError(
                f"axes must be 3 booleans, not all False, got {axes!r}"
            )
        self._rows = robot.idx_v_platform
        super().__init__(int(self.mask.sum()), weight, gain, priority, name, kp, kd)
        self.target: np.ndarray | None = None
        self.velocity = np.zeros(3)
        if target is None:
            self.set_velocity(velocity)
        else:
            self.set_target(target, velocity)

    def _default_name(self) -> str:
        return "platform"

    @property
    def mode(self) -> str:
        """``"pose"`` or ``"velocity"``."""
        return "velocity" if self.target is None else "pose"

    def set_target(
        self, target: npt.ArrayLike, velocity: npt.ArrayLike | None = None
    ) -> None:
        """Pose mode: target (x, y, theta) [m, m, rad], feed-forward world velocity.

        Raises:
            TaskDefinitionError: for non-finite or ill-shaped values.
        """
        self.target = _vector3(target, "target")
        self.velocity = _vector3(velocity, "velocity")

    def set_velocity(self, velocity: npt.ArrayLike | None) -> None:
        """Velocity mode: track (vx, vy, omega) [m/s, rad/s] in the platform frame.

        Raises:
            TaskDefinitionError: for non-finite or ill-shaped values.
        """
        self.target = None
        self.velocity = _vector3(velocity, "velocity")

    def compute_error(self, state: RobotState) -> np.ndarray:
        """Pose error (theta wrapped) [m, rad]; zeros in velocity mode, (k,)."""
        if self.target is None:
            return np.zeros(self.dimension)
        e = state.platform_pose - self.target
        e[2] = wrap_angle(e[2])
        return e[self.mask]

    def compute_jacobian(self, state: RobotState) -> np.ndarray:
        r""":math:`R(\theta) S_p` (pose) or :math:`S_p` (velocity), shape (k, nu)."""
        S_p = state.S[self._rows]  # (3, nu)
        if self.target is None:
            return S_p[self.mask]
        return (_rotation(state.platform_pose[2]) @ S_p)[self.mask]

    def compute_reference_velocity(self, state: RobotState) -> np.ndarray:
        """The feed-forward or tracked velocity, selected rows, (k,)."""
        return self.velocity[self.mask].copy()

    def compute_drift(self, state: RobotState) -> np.ndarray:
        r""":math:`\dot R S_p u + R \dot S_p u` (pose) or :math:`\dot S_p u`, (k,)."""
        S_dot_u = state.S_dot[self._rows] @ state.u  # (3,)
        if self.target is None:
            return S_dot_u[self.mask]
        v_p = state.S[self._rows] @ state.u
        theta = state.platform_pose[2]
        c, s = np.cos(theta), np.sin(theta)
        R_dot = v_p[2] * np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]])
        return (R_dot @ v_p + _rotation(theta) @ S_dot_u)[self.mask]

    def __repr__(self) -> str:
        target = None if self.target is None else np.round(self.target, 4)
        return (
            f"PlatformTask(mode={self.mode!r}, target={target}, "
            f"velocity={np.round(self.velocity, 4)}, gain={self.gain})"
        )
