r"""JointPositionLimit: a velocity damper that never lets an arm joint cross a limit.

With :math:`k = \min(K, 1/\Delta t)`,

.. math::

    -k\,(q - q_{min} - m) \le u_m \le k\,(q_{max} - m - q),

so after the tick :math:`q^+ = q + u_m\Delta t` stays in
:math:`[q_{min} + m, q_{max} - m]` whenever q is (:math:`k\Delta t \le 1`);
a joint already outside is brought back at rate k.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc._validation import as_positive
from wbc.constraints.constraint import Bounds, Constraint, Inequality
from wbc.exceptions import ConstraintDefinitionError, JointNotFound
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState


class JointPositionLimit(Constraint):
    r"""Keep arm joints inside their position limits (minus a margin).

    Args:
        robot: The robot.
        joints: Arm joints; default every arm joint with finite limits.
        gain: Damper gain :math:`K` [1/s]; the effective gain is
            :math:`\min(K, 1/\Delta t)`.
        margin: Distance kept from each limit [rad or m] (>= 0).
        name: Status name.
        priority: 0 is the most important (default 1).

    Raises:
        JointNotFound: for a joint that is not an arm joint.
        ConstraintDefinitionError: for bad gains or margins, or no finite limit.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        joints: Sequence[str] | None = None,
        gain: float = 20.0,
        margin: float = 0.0,
        name: str = "joint_position_limit",
        priority: int = 1,
    ) -> None:
        super().__init__(name, priority)
        arm = list(robot.arm_joint_names)
        chosen = arm if joints is None else list(joints)
        for joint in chosen:
            if joint not in arm:
                raise JointNotFound(joint, arm)
        lo, hi = robot.arm_position_limits
        index = np.array([arm.index(j) for j in chosen], dtype=int)
        inverted = {
            arm[i]: (float(lo[i]), float(hi[i])) for i in index if lo[i] > hi[i]
        }
        if inverted:
            raise ConstraintDefinitionError(
                f"arm joints with a lower position limit above the upper one, "
                f"(lower, upper) [rad or m]: {inverted}; fix the robot model's limits"
            )
        finite = np.isfinite(lo[index]) & np.isfinite(hi[index])
        if not finite.any():
            raise ConstraintDefinitionError("no selected arm joint has finite limits")
        self.gain = as_positive(gain, "gain [1/s]", ConstraintDefinitionError)
        self.margin = as_positive(
            margin, "margin", ConstraintDefinitionError, strict=False
        )
        self._index = index[finite]
        self.joints = tuple(arm[i] for i in self._index)
        self.lower = lo[self._index] + self.margin
        self.upper = hi[self._index] - self.margin
        if np.any(self.upper <= self.lower):
            narrow = [self.joints[i] for i in np.flatnonzero(self.upper <= self.lower)]
            raise ConstraintDefinitionError(
                f"margin {margin} leaves an empty range for {narrow}"
            )
        n = len(self._index)
        E = np.zeros((n, robot.nu))
        E[np.arange(n), robot.idx_u_arm[self._index]] = 1.0
        self._G = np.vstack([E, -E])
        self._E = E
        self._E.setflags(write=False)

    def compute_inequalities(self, state: RobotState, dt: float) -> Inequality:
        """Damper rows on ``u`` for this tick."""
        k = min(self.gain, 1.0 / dt) if dt > 0 else self.gain
        q = state.arm_positions[self._index]
        h = np.concatenate([k * (self.upper - q), k * (q - self.lower)])
        return Inequality(G=self._G, h=h, variable="u")

    def compute_bounds(self, state: RobotState, dt: float) -> Bounds:
        r""":math:`-k(q - q_{min} - m) \le u_m \le k(q_{max} - m - q)`."""
        k = min(self.gain, 1.0 / dt) if dt > 0 else self.gain
        q = state.arm_positions[self._index]
        return Bounds(self._E, k * (self.lower - q), k * (self.upper - q), "u")

    def __repr__(self) -> str:
        return f"JointPositionLimit(joints={list(self.joints)}, gain={self.gain})"
