r"""ForceTask: regulate the contact force a frame applies along a normal.

The environment is a spring of stiffness :math:`k` [N/m] (the simulator's
contact model): the robot pushing along the unit normal :math:`n` (world
axes) into a surface through point :math:`p_s` feels

.. math::

    f = k \max(0, n^T(p - p_s)) \quad [N]

(modelled force), or a measured force given by :meth:`ForceTask.set_measured_force`.
The task is an admittance on the normal coordinate: its error is the force
error as an equivalent penetration, :math:`e = (f - f_d)/k` [m], with
:math:`\dot e = n^T J_{lin} S u` (eq. 16), and at torque level

.. math::

    n^T\ddot p = -K_p e - K_d \dot e, \qquad \text{drift} = n^T \dot J_{lin} v.

The torque-level controllers put the current contact wrench
:math:`[f n; 0]` (applied *on* the environment) into the dynamics
:math:`\bar A\dot u + \bar n + \bar B^T f_c = \bar M\Gamma` (eq. 25) through
:meth:`ForceTask.external_wrenches`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc._validation import as_finite_array, as_positive
from wbc.exceptions import TaskDefinitionError
from wbc.model.dynamics import ExternalWrench
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task


class ForceTask(Task):
    """Push with a given force along a normal at a frame's origin.

    Args:
        robot: The robot.
        frame: Contact frame name (or index).
        normal: Direction the robot pushes along (world axes), shape (3,).
        target_force: Desired force :math:`f_d` [N] (>= 0).
        stiffness: Contact stiffness :math:`k` [N/m] (> 0).
        surface_point: A point on the contact surface [m]; if given, the force
            is modelled from the penetration, otherwise measured
            (:meth:`set_measured_force`, 0 until set).
        weight: Weight [1/m].
        gain: :math:`K` [1/s].
        priority: Hierarchy level (0 highest).
        name: Status name; default ``"force:<frame>"``.
        kp: Torque-level stiffness [1/s²].
        kd: Torque-level damping [1/s].

    Raises:
        FrameNotFound: for an unknown frame.
        TaskDefinitionError: for a zero normal, negative force, bad stiffness.
    """

    error_unit = "m"

    def __init__(
        self,
        robot: MobileManipulator,
        frame: str | int,
        normal: npt.ArrayLike,
        target_force: float,
        stiffness: float,
        surface_point: npt.ArrayLike | None = None,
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
        self._frame_name = robot.model.frames[self.frame_index].name
        n = as_finite_array(normal, "normal", (3,), TaskDefinitionError)
        if np.linalg.norm(n) < 1e-9:
            raise TaskDefinitionError(
                f"normal must be a non-zero 3-vector, got {normal!r}"
            )
        self.normal = n / np.linalg.norm(n)
        self.stiffness = as_positive(stiffness, "stiffness [N/m]", TaskDefinitionError)
        self.surface_point = (
            None
            if surface_point is None
            else as_finite_array(
                surface_point, "surface_point", (3,), TaskDefinitionError
            )
        )
        super().__init__(1, weight, gain, priority, name, kp, kd)
        self.target_force = 0.0
        self.measured_force = 0.0
        self.set_target(target_force)

    def _default_name(self) -> str:
        return f"force:{self._frame_name}"

    def set_target(self, target_force: float) -> None:
        """Set :math:`f_d` [N] (finite, >= 0).

        Raises:
            TaskDefinitionError: otherwise.
        """
        self.target_force = as_positive(
            target_force,
            f"{self.name}: target force [N]",
            TaskDefinitionError,
            strict=False,
        )

    def set_measured_force(self, force: float) -> None:
        """Give the measured normal force [N] (used when no surface point is set)."""
        self.measured_force = float(force)

    def compute_force(self, state: RobotState) -> float:
        """Normal contact force [N]: modelled from the penetration, or measured."""
        if self.surface_point is None:
            return self.measured_force
        p = state.frame_placement(self.frame_index).translation
        return self.stiffness * max(0.0, float(self.normal @ (p - self.surface_point)))

    def compute_error(self, state: RobotState) -> np.ndarray:
        """:math:`(f - f_d)/k` [m], shape (1,)."""
        return np.array(
            [(self.compute_force(state) - self.target_force) / self.stiffness]
        )

    def compute_jacobian(self, state: RobotState) -> np.ndarray:
        """:math:`n^T J_{lin} S`, shape (1, nu)."""
        return (self.normal @ state.frame_jacobian_u(self.frame_index)[:3])[None, :]

    def compute_drift(self, state: RobotState) -> np.ndarray:
        """:math:`n^T` (classical drift acceleration of the frame), shape (1,)."""
        return np.array(
            [self.normal @ state.frame_drift_acceleration(self.frame_index)[:3]]
        )

    def external_wrenches(self, state: RobotState) -> tuple[ExternalWrench, ...]:
        """The wrench :math:`[f n; 0]` the robot applies on the environment."""
        f = self.compute_force(state)
        if f == 0.0:
            return ()
        return (
            ExternalWrench(
                self.frame_index, np.concatenate([f * self.normal, np.zeros(3)])
            ),
        )

    def __repr__(self) -> str:
        return (
            f"ForceTask({self._frame_name!r}, normal={np.round(self.normal, 3)}, "
            f"target_force={self.target_force}, stiffness={self.stiffness})"
        )
