r"""wbc.mission: the reactive layer of paper §IV.

- A :class:`Mission` is a state machine of :class:`Mode` (tasks, constraints,
  settings) linked by :class:`Transition` guarded by conditions
  (:class:`TaskErrorBelow`, :class:`ForceAbove`, :class:`ElapsedTime`,
  :class:`DistanceBelow`, ... combined with ``&``, ``|``, ``~``). Each switch
  blends the outgoing and incoming task sets with :math:`\beta(t)^2`.
- An :class:`Arbitrator` picks, among :class:`ArbitratedPotential`, the one
  the redundancy optimises, with hysteresis, and blends its switches.
- A :class:`TrajectoryAdaptation` slows the references down while
  :math:`\alpha_s` is low.

Example:
    >>> from wbc.mission import ElapsedTime, Mission, MissionContext, Mode, Transition
    >>> mission = Mission(
    ...     modes=[Mode("wait"), Mode("go")],
    ...     transitions=[Transition("wait", "go", when=ElapsedTime(1.0))],
    ...     initial="wait",
    ...     blend_time=0.5,
    ... )
    >>> out = mission.step(MissionContext(t=0.0))
    >>> out = mission.step(MissionContext(t=1.0))
    >>> mission.events[0].reason
    'ElapsedTime(1 s): 1 s in mode'
"""

from wbc.mission.adaptation import TrajectoryAdaptation
from wbc.mission.arbitration import (
    ArbitratedPotential,
    ArbitrationOutput,
    ArbitrationSwitch,
    Arbitrator,
)
from wbc.mission.blending import Blend, CommandBlender, blend_factor
from wbc.mission.condition import (
    AllOf,
    AnyOf,
    Condition,
    ConditionResult,
    DistanceAbove,
    DistanceBelow,
    ElapsedTime,
    ForceAbove,
    ForceBelow,
    FromCallable,
    Not,
    Sustained,
    TaskErrorAbove,
    TaskErrorBelow,
)
from wbc.mission.context import MissionContext
from wbc.mission.mission import Mission, MissionOutput, WeightedTask
from wbc.mission.mode import Mode
from wbc.mission.protocols import RateControlled, SaturationStatus, TaskLike
from wbc.mission.transition import MissionEvent, Transition

__all__ = [
    "AllOf",
    "AnyOf",
    "ArbitratedPotential",
    "ArbitrationOutput",
    "ArbitrationSwitch",
    "Arbitrator",
    "Blend",
    "CommandBlender",
    "Condition",
    "ConditionResult",
    "DistanceAbove",
    "DistanceBelow",
    "ElapsedTime",
    "ForceAbove",
    "ForceBelow",
    "FromCallable",
    "Mission",
    "MissionContext",
    "MissionEvent",
    "MissionOutput",
    "Mode",
    "Not",
    "RateControlled",
    "SaturationStatus",
    "Sustained",
    "TaskErrorAbove",
    "TaskErrorBelow",
    "TaskLike",
    "Transition",
    "TrajectoryAdaptation",
    "WeightedTask",
    "blend_factor",
]
