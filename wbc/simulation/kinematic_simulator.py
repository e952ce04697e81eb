"""KinematicSimulator: integrates q̇ = S(q) u with the commanded u."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from wbc._validation import as_finite_array, as_positive
from wbc.exceptions import ModelDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.simulation.integrators import kinematic_step


class KinematicSimulator:
    """The robot follows the commanded reduced velocity u exactly.

    Args:
        robot: The robot.
        q0: Initial configuration, shape (nq,).
        dt: Time step [s].
    """

    level = "velocity"

    def __init__(
        self, robot: MobileManipulator, q0: npt.ArrayLike, dt: float = 0.01
    ) -> None:
        self.robot = robot
        self.dt = as_positive(dt, "dt [s]", ModelDefinitionError)
        self.q = as_finite_array(q0, "q0", (robot.nq,), ModelDefinitionError)
        self.u = np.zeros(robot.nu)
        self.t = 0.0

    def state(self) -> RobotState:
        """The current state, as a controller sees it."""
        return RobotState(self.robot, self.q, self.u)

    def step(self, u: np.ndarray) -> None:
        """Advance one step with reduced velocity u (non-finite u holds still)."""
        u = np.asarray(u, dtype=float)
        self.u = u.copy() if np.all(np.isfinite(u)) else np.zeros(self.robot.nu)
        self.q = kinematic_step(self.robot, self.q, self.u, self.dt)
        self.t += self.dt

    def measured_force(self) -> np.ndarray:
        """No contact model at kinematic level: zero force [N]."""
        return np.zeros(3)
