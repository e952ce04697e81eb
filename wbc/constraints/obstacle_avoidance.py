r"""ObstacleAvoidance: a velocity damper on robot–obstacle distances.

For each pair closer than the influence distance :math:`d_i`,

.. math::

    \dot d = \nabla d^T S u \ge -k\,(d - d_s), \qquad k = \min(K, 1/\Delta t),

so the distance decays at most exponentially towards the safety distance
:math:`d_s` and (to first order in :math:`\Delta t`) never goes below it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc._validation import as_positive
from wbc.constraints.constraint import Constraint, Inequality
from wbc.exceptions import ConstraintDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.obstacle import DistanceModel, Obstacle, RobotBody


class ObstacleAvoidance(Constraint):
    """Keep robot bodies at least ``safety_distance`` from obstacles.

    Args:
        robot: The robot.
        bodies: Robot bodies (spheres or convex shapes on frames).
        obstacles: World obstacles.
        safety_distance: :math:`d_s` [m] (>= 0).
        influence_distance: :math:`d_i` [m] (> d_s): pairs farther are ignored.
        gain: Damper gain :math:`K` [1/s].
        name: Status name.
        priority: 0 is the most important (default 1).

    Raises:
        ConstraintDefinitionError: for bad distances or gain.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        bodies: Sequence[RobotBody],
        obstacles: Sequence[Obstacle],
        safety_distance: float = 0.02,
        influence_distance: float = 0.3,
        gain: float = 5.0,
        name: str = "obstacle_avoidance",
        priority: int = 1,
    ) -> None:
        super().__init__(name, priority)
        self.distances = DistanceModel(robot, list(bodies), list(obstacles))
        self.safety_distance = as_positive(
            safety_distance,
            "safety_distance [m]",
            ConstraintDefinitionError,
            strict=False,
        )
        self.influence_distance = as_positive(
            influence_distance, "influence_distance [m]", ConstraintDefinitionError
        )
        if self.influence_distance <= self.safety_distance:
            raise ConstraintDefinitionError(
                f"influence_distance [m] must exceed safety_distance, got "
                f"{influence_distance} <= {safety_distance}"
            )
        self.gain = as_positive(gain, "gain [1/s]", ConstraintDefinitionError)

    def compute_inequalities(self, state: RobotState, dt: float) -> Inequality | None:
        r"""One row per close pair on ``u``: :math:`-\nabla d^T S u \le k(d - d_s)`."""
        k = min(self.gain, 1.0 / dt) if dt > 0 else self.gain
        rows, bounds = [], []
        for pair in self.distances.compute(state):
            if pair.distance < self.influence_distance:
                rows.append(-(pair.gradient @ state.S))
                bounds.append(k * (pair.distance - self.safety_distance))
        if not rows:
            return None
        return Inequality(G=np.array(rows), h=np.array(bounds), variable="u")

    def __repr__(self) -> str:
        return (
            f"ObstacleAvoidance(d_s={self.safety_distance}, "
            f"d_i={self.influence_distance}, gain={self.gain})"
        )
