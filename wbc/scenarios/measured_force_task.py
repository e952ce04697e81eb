r"""MeasuredForceTask: a ForceTask whose contact wrench is the full measured force.

:class:`~wbc.tasks.ForceTask` puts :math:`f_c = [f n; 0]` (the normal
component only) into the dynamics :math:`\bar A\dot u + \bar n + \bar B^T f_c
= \bar M\Gamma` (eq. 25). When the gripper slides on a surface, the friction
force :math:`F_t` (here :math:`\mu |F_n|` against the sliding) is then a
disturbance the controller does not see, and through the coupling of the
operational-space inertia it biases the normal acceleration, so the normal
force settles off its target. This task regulates the same normal force but
puts the whole measured force into :math:`f_c`,

.. math::

    f_c = [F_{meas}; 0] \quad [N],

which is what eq. (25) asks for. The regulated quantity, error and Jacobian
are those of :class:`~wbc.tasks.ForceTask`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc.model.dynamics import ExternalWrench
from wbc.model.robot_state import RobotState
from wbc.tasks import ForceTask


class MeasuredForceTask(ForceTask):
    """A :class:`~wbc.tasks.ForceTask` fed with the measured force vector.

    Call :meth:`set_measured_wrench` each tick with the force the robot
    applies on the environment (world frame); the runner does it.
    """

    def set_measured_wrench(self, force: npt.ArrayLike) -> None:
        """Measured force the robot applies on the environment [N], (3,), world."""
        f = np.asarray(force, dtype=float).reshape(3)
        self._measured_vector = f.copy()
        self.set_measured_force(float(f @ self.normal))

    def external_wrenches(self, state: RobotState) -> tuple[ExternalWrench, ...]:
        """The measured force at the frame origin, :math:`[F_{meas}; 0]`."""
        f = getattr(self, "_measured_vector", None)
        if f is None or self.surface_point is not None:
            return super().external_wrenches(state)
        if not np.any(f):
            return ()
        return (ExternalWrench(self.frame_index, np.concatenate([f, np.zeros(3)])),)
