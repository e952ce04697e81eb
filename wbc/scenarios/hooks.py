r"""Per-tick scenario code: targets that move along trajectories.

A :class:`TrajectoryFollower` binds a task (anything with
``set_target(pose, velocity, acceleration)``, e.g. a
:class:`~wbc.tasks.FrameTask`) to a trajectory played by a
:class:`~wbc.trajectories.TimeScaling` clock. The trajectory is built when
the task first gets a blend weight (so it can start from the pose the robot
has then), its clock advances only while the task is weighted, and a
:class:`~wbc.mission.TrajectoryAdaptation` may slow it down (paper §IV.C):

.. math::

    x_d(t) = x(s(t)), \qquad \dot s = r(t) \in (0, 1].
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.controllers.command import Status
from wbc.mission.adaptation import TrajectoryAdaptation
from wbc.model.robot_state import RobotState
from wbc.simulation.log import SimulationLog
from wbc.simulation.runner import EpisodeHook, Tick
from wbc.trajectories import TimeScaling, Trajectory, TrajectorySample

TrajectorySource = Trajectory | Callable[[RobotState], Trajectory]


class TrajectoryFollower(EpisodeHook):
    r"""Set a task's target from a trajectory while the task is weighted.

    Args:
        task: The task (``name``, ``set_target(pose, velocity, acceleration)``).
        trajectory: A trajectory, or ``state -> trajectory`` built when the
            task is first weighted.
        adaptation: Slows the clock while :math:`\alpha_s` is low (optional).
        label: Name of the drawn target (``target/<label>``); default the
            task's name.
        final_marker: Also draw the trajectory's end point as
            ``target/<label>_goal``.
        delay: Time [s] the target holds the trajectory's start before the
            clock runs (e.g. the mission's blend time, so that a motion starts
            once the switch into its mode is complete).
        apply: ``apply(sample)`` sets the task's target from a
            :class:`~wbc.trajectories.TrajectorySample`; default
            ``task.set_target(sample.pose, sample.velocity, sample.acceleration)``
            (see :func:`platform_target` for a platform task).

    Attributes:
        clock: The running clock, None before the task is first weighted.
    """

    def __init__(
        self,
        task: Any,
        trajectory: TrajectorySource,
        adaptation: TrajectoryAdaptation | None = None,
        label: str | None = None,
        final_marker: bool = False,
        apply: Callable[[TrajectorySample], None] | None = None,
        delay: float = 0.0,
    ) -> None:
        self.task = task
        self.delay = max(float(delay), 0.0)
        self.apply = apply or self._set_frame_target
        self.source = trajectory
        self.adaptation = adaptation
        self.label = label or str(task.name)
        self.final_marker = final_marker
        self.reset(None)

    def _set_frame_target(self, sample: TrajectorySample) -> None:
        self.task.set_target(sample.pose, sample.velocity, sample.acceleration)

    def reset(self, state: RobotState | None) -> None:
        """Forget the clock (the trajectory is rebuilt on first use).

        A frame task's target is set to the frame's pose in ``state`` (hold
        still) until its trajectory starts, so that its error is defined.
        """
        self.clock: TimeScaling | None = None
        self._point = np.full(3, np.nan)
        self._goal = np.full(3, np.nan)
        self._weighted = False
        self._waited = 0.0
        frame = getattr(self.task, "frame_index", None)
        if state is not None and frame is not None and apply_is_default(self):
            pose = state.frame_placement(frame)
            self.task.set_target(pin.SE3(pose))
            self._point = np.array(pose.translation)

    @property
    def started(self) -> bool:
        """True once the trajectory runs."""
        return self.clock is not None

    @property
    def finished(self) -> bool:
        """True once the clock has reached the end of the trajectory."""
        return self.clock is not None and self.clock.finished

    @property
    def progress(self) -> float:
        """Fraction of the trajectory covered, in [0, 1]."""
        return 0.0 if self.clock is None else self.clock.progress

    def _is_weighted(self, tick: Tick) -> bool:
        """The task is in the active mode (even at beta = 0) or still weighted."""
        if any(task is self.task for task in tick.output.mode.tasks):
            return True
        return any(wt.task is self.task and wt.weight > 0.0 for wt in tick.output.tasks)

    def before_control(self, tick: Tick) -> None:
        """Start the clock on first use; set the task's target from the sample."""
        self._weighted = self._is_weighted(tick)
        if self._weighted and self.clock is None:
            trajectory = (
                self.source
                if isinstance(self.source, Trajectory)
                else self.source(tick.state)
            )
            self.clock = TimeScaling(trajectory)
            self._goal = np.array(trajectory.end.position)
            if self.adaptation is not None:
                self.adaptation.attach(self.clock)
        if self.clock is None:
            return
        sample = self.clock.sample()
        self.apply(sample)
        self._point = np.array(sample.position)

    def after_control(self, tick: Tick, status: Status) -> None:
        """Advance the clock by ``r dt`` while the task is weighted, after the delay."""
        if self._weighted and self.clock is not None:
            if self._waited < self.delay - 1e-12:
                self._waited += tick.dt
                return
            self.clock.advance(tick.dt)

    def targets(self) -> Mapping[str, np.ndarray]:
        """The reference point now (and the goal if asked) [m]."""
        out = {self.label: self._point}
        if self.final_marker:
            out[f"{self.label}_goal"] = self._goal
        return out

    def __repr__(self) -> str:
        return f"TrajectoryFollower({self.label!r}, clock={self.clock!r})"


class TargetOnEntry(EpisodeHook):
    """Set a task's target from the state when the task enters the active mode.

    For example, hold the arm where it is when a mode starts:
    ``TargetOnEntry(posture, lambda s: s.arm_positions)``.

    Args:
        task: Any task with ``set_target``.
        capture: ``state -> target`` evaluated on entry.
    """

    def __init__(self, task: Any, capture: Callable[[RobotState], Any]) -> None:
        self.task = task
        self.capture = capture
        self._active = False

    def reset(self, state: RobotState) -> None:
        """Not entered yet."""
        self._active = False

    def before_control(self, tick: Tick) -> None:
        """Capture the target on the first tick of the task in the active mode."""
        active = any(task is self.task for task in tick.output.mode.tasks)
        if active and not self._active:
            self.task.set_target(self.capture(tick.state))
        self._active = active


def apply_is_default(follower: TrajectoryFollower) -> bool:
    """True if the follower sets a frame task's target (no custom ``apply``)."""
    return getattr(follower.apply, "__func__", None) is (
        TrajectoryFollower._set_frame_target
    )


def platform_target(task: Any) -> Callable[[TrajectorySample], None]:
    r"""``apply`` for a :class:`~wbc.tasks.PlatformTask` following a trajectory.

    The sample's position gives (x, y), its rotation the heading
    :math:`\theta = \mathrm{atan2}(R_{10}, R_{00})`, its linear and angular
    velocity the feed-forward :math:`(\dot x, \dot y, \dot\theta)`.
    """

    def apply(sample: TrajectorySample) -> None:
        R = sample.rotation
        theta = float(np.arctan2(R[1, 0], R[0, 0]))
        v, w = sample.linear_velocity, sample.angular_velocity
        task.set_target(
            [sample.position[0], sample.position[1], theta], [v[0], v[1], w[2]]
        )

    return apply


class HookGroup(EpisodeHook):
    """Several hooks run in order (targets merged).

    Args:
        hooks: The hooks.
    """

    def __init__(self, hooks: Sequence[EpisodeHook]) -> None:
        self.hooks = list(hooks)

    def reset(self, state: RobotState) -> None:
        """Reset every hook."""
        for hook in self.hooks:
            hook.reset(state)

    def before_control(self, tick: Tick) -> None:
        """Run every hook's :meth:`before_control`."""
        for hook in self.hooks:
            hook.before_control(tick)

    def after_control(self, tick: Tick, status: Status) -> None:
        """Run every hook's :meth:`after_control`."""
        for hook in self.hooks:
            hook.after_control(tick, status)

    def targets(self) -> Mapping[str, np.ndarray]:
        """Every hook's targets."""
        out: dict[str, np.ndarray] = {}
        for hook in self.hooks:
            out.update(hook.targets())
        return out

    def extras(self) -> Mapping[str, Any]:
        """Every hook's extra values."""
        out: dict[str, Any] = {}
        for hook in self.hooks:
            out.update(hook.extras())
        return out

    def finish(self, log: SimulationLog) -> None:
        """Every hook's :meth:`finish`."""
        for hook in self.hooks:
            hook.finish(log)
