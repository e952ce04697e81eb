"""PiecewiseTrajectory and WaypointTrajectory: trajectories played one after another."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from wbc.exceptions import TaskDefinitionError
from wbc.trajectories.line_trajectory import MinimumJerkTrajectory
from wbc.trajectories.trajectory import Trajectory
from wbc.trajectories.trajectory_sample import TrajectorySample


class PiecewiseTrajectory(Trajectory):
    """Trajectories played in sequence; ``s`` runs over the sum of their durations.

    Segment ``k`` covers ``[S_k, S_k + T_k)`` with ``S_k`` the sum of the
    previous durations; its sample at ``s - S_k`` is returned (with ``s``
    the global path parameter).

    Args:
        segments: At least one trajectory; each must start where the previous
            one ends (position within 1e-6 m, rotation within 1e-6 rad).

    Raises:
        TaskDefinitionError: if the list is empty or two segments do not meet.
    """

    def __init__(self, segments: Sequence[Trajectory]) -> None:
        self.segments = list(segments)
        if not self.segments:
            raise TaskDefinitionError(
                "a piecewise trajectory needs one segment or more"
            )
        for k in range(len(self.segments) - 1):
            a, b = self.segments[k].end, self.segments[k + 1].start
            gap = np.linalg.norm(a.position - b.position)
            turn = np.linalg.norm(a.rotation - b.rotation)
            if gap > 1e-6 or turn > 1e-6:
                raise TaskDefinitionError(
                    f"segment {k} ends at {a.position.tolist()} but segment {k + 1} "
                    f"starts at {b.position.tolist()} (gap {gap:.3g} m, rotation "
                    f"gap {turn:.3g}): the segments must meet"
                )
        durations = [seg.duration for seg in self.segments]
        self._starts = np.concatenate([[0.0], np.cumsum(durations)])  # (K + 1,)

    @property
    def duration(self) -> float:
        """Sum of the segment durations [s]."""
        return float(self._starts[-1])

    def sample(self, s: float) -> TrajectorySample:
        """Pose, velocity and acceleration at path parameter ``s`` [s]."""
        s = float(s)
        k = int(np.searchsorted(self._starts, s, side="right")) - 1
        k = min(max(k, 0), len(self.segments) - 1)
        local = self.segments[k].sample(s - self._starts[k])
        return TrajectorySample(
            s=s,
            position=local.position,
            rotation=local.rotation,
            linear_velocity=local.linear_velocity,
            angular_velocity=local.angular_velocity,
            linear_acceleration=local.linear_acceleration,
            angular_acceleration=local.angular_acceleration,
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({len(self.segments)} segments, "
            f"duration={self.duration:g} s)"
        )


class WaypointTrajectory(PiecewiseTrajectory):
    """Minimum-jerk motions from waypoint to waypoint, stopping at each one.

    Each leg is a :class:`~wbc.trajectories.MinimumJerkTrajectory` (position
    quintic, orientation SLERP), so the motion is C2 and at rest at every
    waypoint.

    Args:
        waypoints: Poses (``pin.SE3``, (4, 4) or positions (3,) [m]), at
            least two.
        durations: Duration of each leg [s]: one number for all, or N - 1.
    """

    def __init__(
        self, waypoints: Sequence[Any], durations: float | npt.ArrayLike
    ) -> None:
        points = list(waypoints)
        if len(points) < 2:
            raise TaskDefinitionError(f"need at least two waypoints, got {len(points)}")
        legs = np.broadcast_to(np.asarray(durations, dtype=float), (len(points) - 1,))
        super().__init__(
            [
                MinimumJerkTrajectory(points[k], points[k + 1], float(legs[k]))
                for k in range(len(points) - 1)
            ]
        )
