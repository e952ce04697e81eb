"""SmoothWaypointTrajectory: constant speed through waypoints with rounded corners."""

from __future__ import annotations

from typing import Any

import numpy.typing as npt

from wbc._validation import as_positive
from wbc.exceptions import TaskDefinitionError
from wbc.trajectories.path_trajectory import PathTrajectory
from wbc.trajectories.polyline_path import PolylinePath
from wbc.trajectories.time_law import SmoothConstantSpeedTimeLaw


class SmoothWaypointTrajectory(PathTrajectory):
    r"""Cruise through waypoints at a constant speed, corners rounded by arcs.

    The path is a :class:`~wbc.trajectories.PolylinePath`; the time law is a
    :class:`~wbc.trajectories.SmoothConstantSpeedTimeLaw` of duration
    :math:`T = L / v + T_a`, so the cruise speed along the path is :math:`v`.
    The orientation is constant. In an arc of radius :math:`\rho` the
    centripetal acceleration is :math:`v^2 / \rho`.

    Args:
        points: Positions (N, 3) [m].
        speed: Cruise speed :math:`v` [m/s].
        corner_radius: Arc radius :math:`\rho` [m] at the corners.
        ramp_time: :math:`T_a` [s], to start from and stop at rest.
        rotation: Constant orientation (``pin.SE3``, (4, 4), (3, 3)); identity
            if None.
    """

    def __init__(
        self,
        points: npt.ArrayLike,
        speed: float,
        corner_radius: float = 0.0,
        ramp_time: float = 0.5,
        rotation: Any = None,
    ) -> None:
        path = PolylinePath(points, corner_radius)
        speed = as_positive(speed, "speed [m/s]", TaskDefinitionError)
        ramp = as_positive(
            ramp_time, "ramp_time [s]", TaskDefinitionError, strict=False
        )
        law = SmoothConstantSpeedTimeLaw(path.length / speed + ramp, ramp)
        super().__init__(path, law, rotation=rotation)
        self.speed = speed
