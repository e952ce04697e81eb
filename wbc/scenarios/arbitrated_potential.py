r"""BlendedPotential and ArbitrationHook: the redundancy follows the arbitrator (§IV.C).

The :class:`~wbc.mission.Arbitrator` selects, tick by tick and with
hysteresis, which potential the redundancy optimises, and blends a switch
with :math:`\beta^2`. :class:`BlendedPotential` is the one potential the
controllers see:

.. math::

    \nabla\mathcal P = \sum_k w_k K_k \nabla\mathcal P_k, \qquad
    u_0 = -S^T\nabla\mathcal P,

with the arbitrator's weights :math:`w_k` (:math:`\beta^2` and
:math:`1 - \beta^2` during a switch) and each potential's own gain
:math:`K_k`. The closed form projects :math:`u_0` into the tasks' null space
(eq. 18); the QPs minimise :math:`\|u - u_0\|` at the potential's priority.
:class:`ArbitrationHook` updates the weights before each control tick and
logs the selection.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wbc.mission.arbitration import ArbitrationOutput, Arbitrator
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.simulation.log import SimulationLog
from wbc.simulation.runner import EpisodeHook, Tick
from wbc.tasks.potential import Potential


class BlendedPotential(Potential):
    """The arbitrator-weighted sum of potentials, as one potential.

    Args:
        robot: The robot.
        potentials: The potentials the arbitrator chooses among.
        weight: Weight per coordinate of u in the QP cost.
        priority: Hierarchy level (0 highest).
        name: Status name.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        potentials: Sequence[Potential],
        weight: Any = 1.0,
        priority: int = 1,
        name: str = "arbitrated_potential",
    ) -> None:
        self.potentials = tuple(potentials)
        self.weights: dict[int, float] = {}
        super().__init__(robot, gain=1.0, weight=weight, priority=priority, name=name)

    def set_weights(self, output: ArbitrationOutput) -> None:
        """Take the arbitrator's weights for this tick."""
        self.weights = {id(p): float(w) for p, w in output.potentials}

    def compute_value(self, state: RobotState) -> float:
        r""":math:`\sum_k w_k K_k \mathcal P_k`."""
        return float(
            sum(
                self.weights.get(id(p), 0.0) * p.gain * p.compute_value(state)
                for p in self.potentials
            )
        )

    def compute_gradient(self, state: RobotState) -> np.ndarray:
        r""":math:`\sum_k w_k K_k \nabla\mathcal P_k` on v, shape (nv,)."""
        grad = np.zeros(self.robot.nv)
        for p in self.potentials:
            w = self.weights.get(id(p), 0.0)
            if w > 0.0:
                grad += w * p.gain * p.compute_gradient(state)
        return grad

    def __repr__(self) -> str:
        names = [p.name for p in self.potentials]
        return f"BlendedPotential({names})"


class ArbitrationHook(EpisodeHook):
    """Run the arbitrator each tick and give its weights to a blended potential.

    Logs ``arbitration/selected`` (name or ``"none"``) and
    ``criticality/<name>`` per tick; the switches (with their reasons) go to
    ``log.metadata["arbitration_switches"]``.

    Args:
        arbitrator: The arbitrator.
        blended: The potential the controllers see.
    """

    def __init__(self, arbitrator: Arbitrator, blended: BlendedPotential) -> None:
        self.arbitrator = arbitrator
        self.blended = blended
        self.output: ArbitrationOutput | None = None

    def reset(self, state: RobotState) -> None:
        """Nothing selected."""
        self.arbitrator.reset()
        self.output = None

    def before_control(self, tick: Tick) -> None:
        """Update the selection and the weights."""
        self.output = self.arbitrator.update(tick.state, tick.t)
        self.blended.set_weights(self.output)

    def extras(self) -> Mapping[str, Any]:
        """The selection and the criticalities of this tick."""
        if self.output is None:
            return {}
        out: dict[str, Any] = {"arbitration/selected": self.output.selected or "none"}
        for name, value in self.output.criticalities.items():
            out[f"criticality/{name}"] = float(value)
        return out

    def finish(self, log: SimulationLog) -> None:
        """Store the switches in the log's metadata."""
        log.metadata["arbitration_switches"] = [
            tuple(s) for s in self.arbitrator.switches
        ]
