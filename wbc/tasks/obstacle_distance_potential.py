r"""ObstacleDistancePotential: a repulsive potential near obstacles (Khatib's FIRAS).

.. math::

    \mathcal P(q) = \sum_{pairs,\ d < d_0} \frac12\left(\frac1d - \frac1{d_0}\right)^2,
    \qquad \nabla\mathcal P = -\sum \left(\frac1d - \frac1{d_0}\right)
        \frac{1}{d^2}\,\nabla d,

:math:`C^1` at :math:`d = d_0`; :math:`\nabla d` comes from
:class:`wbc.tasks.obstacle.DistanceModel` (coal witness points and normal).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.exceptions import TaskDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.obstacle import DistanceModel, Obstacle, RobotBody
from wbc.tasks.potential import Potential


class ObstacleDistancePotential(Potential):
    r"""Repulsion of robot bodies from obstacles within an influence distance.

    Args:
        robot: The robot.
        bodies: Robot bodies (spheres or convex shapes on frames).
        obstacles: World obstacles.
        influence_distance: :math:`d_0` [m] (> 0): no effect beyond it.
        min_distance: Distances are clipped below this [m] (> 0), so the
            potential stays finite in contact.
        gain: :math:`K` of :math:`u_0 = -K S^T \nabla P`.
        weight: Weight per coordinate of u in the QP cost.
        priority: Hierarchy level (0 highest).
        name: Status name; default ``"obstacle_potential"``.
        kp: Torque-level gain.
        kd: Torque-level damping [1/s].

    Raises:
        TaskDefinitionError: for empty bodies/obstacles or bad distances.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        bodies: Sequence[RobotBody],
        obstacles: Sequence[Obstacle],
        influence_distance: float = 0.3,
        min_distance: float = 1e-3,
        gain: float = 1.0,
        weight: npt.ArrayLike = 1.0,
        priority: int = 1,
        name: str | None = None,
        kp: float | None = None,
        kd: float | None = None,
    ) -> None:
        self.distances = DistanceModel(robot, list(bodies), list(obstacles))
        self.influence_distance = as_positive(
            influence_distance, "influence_distance [m]", TaskDefinitionError
        )
        self.min_distance = as_positive(
            min_distance, "min_distance [m]", TaskDefinitionError
        )
        if self.min_distance >= self.influence_distance:
            raise TaskDefinitionError("min_distance must be below influence_distance")
        super().__init__(robot, gain, weight, priority, name, kp, kd)

    def _default_name(self) -> str:
        return "obstacle_potential"

    def compute_value(self, state: RobotState) -> float:
        """:math:`P(q)` [1/m²]."""
        d0 = self.influence_distance
        total = 0.0
        for pair in self.distances.compute(state):
            d = max(pair.distance, self.min_distance)
            if d < d0:
                total += 0.5 * (1.0 / d - 1.0 / d0) ** 2
        return total

    def compute_gradient(self, state: RobotState) -> np.ndarray:
        r""":math:`\nabla P` on v, shape (nv,) [1/m³]."""
        d0 = self.influence_distance
        grad = np.zeros(self.robot.nv)
        for pair in self.distances.compute(state):
            d = pair.distance
            if self.min_distance <= d < d0:
                grad -= (1.0 / d - 1.0 / d0) / d**2 * pair.gradient
        return grad

    def __repr__(self) -> str:
        return (
            f"ObstacleDistancePotential(pairs={len(self.distances.bodies)}x"
            f"{len(self.distances.obstacles)}, d0={self.influence_distance}, "
            f"gain={self.gain})"
        )
