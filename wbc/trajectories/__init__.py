"""wbc.trajectories: references for tasks, pre-planned or online, with a slowable clock.

A pre-planned :class:`Trajectory` is sampled by its path parameter ``s`` (a
nominal time [s]); a :class:`TimeScaling` runs it with a rate ``r = ds/dt`` in
(0, 1] that a :class:`~wbc.mission.TrajectoryAdaptation` lowers when the
actuators saturate (paper §IV.C). Online targets come from a
:class:`MovingTarget`, smoothed and slowed by a :class:`LowPassFilter`.

Example:
    >>> import numpy as np
    >>> from wbc.trajectories import CircleTrajectory, TimeScaling
    >>> circle = CircleTrajectory(center=[1.0, 0.0, 0.8], radius=0.2, time_law=4.0)
    >>> clock = TimeScaling(circle)
    >>> ref = clock.sample()          # pose, velocity, acceleration (world)
    >>> clock.set_rate(0.5, dt=0.01)  # half speed from now on
    >>> clock.advance(0.01)
"""

from wbc.trajectories.circle_trajectory import CircleTrajectory
from wbc.trajectories.line_trajectory import LineTrajectory, MinimumJerkTrajectory
from wbc.trajectories.low_pass_filter import LowPassFilter
from wbc.trajectories.moving_target import MovingTarget
from wbc.trajectories.path import ArcPath, CompositePath, LinePath, Path
from wbc.trajectories.path_trajectory import PathTrajectory
from wbc.trajectories.piecewise_trajectory import (
    PiecewiseTrajectory,
    WaypointTrajectory,
)
from wbc.trajectories.polyline_path import PolylinePath
from wbc.trajectories.smooth_waypoint_trajectory import SmoothWaypointTrajectory
from wbc.trajectories.time_law import (
    ConstantSpeedTimeLaw,
    MinimumJerkTimeLaw,
    SmoothConstantSpeedTimeLaw,
    TimeLaw,
)
from wbc.trajectories.time_scaling import TimeScaling
from wbc.trajectories.trajectory import Trajectory
from wbc.trajectories.trajectory_sample import TrajectorySample

__all__ = [
    "ArcPath",
    "CircleTrajectory",
    "CompositePath",
    "ConstantSpeedTimeLaw",
    "LinePath",
    "LineTrajectory",
    "LowPassFilter",
    "MinimumJerkTimeLaw",
    "MinimumJerkTrajectory",
    "MovingTarget",
    "Path",
    "PathTrajectory",
    "PiecewiseTrajectory",
    "PolylinePath",
    "SmoothConstantSpeedTimeLaw",
    "SmoothWaypointTrajectory",
    "TimeLaw",
    "TimeScaling",
    "Trajectory",
    "TrajectorySample",
    "WaypointTrajectory",
]
