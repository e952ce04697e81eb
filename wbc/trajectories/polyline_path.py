"""PolylinePath: straight segments through waypoints, corners rounded by arcs."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.exceptions import TaskDefinitionError
from wbc.trajectories.path import ArcPath, CompositePath, LinePath, Path


class PolylinePath(CompositePath):
    r"""Lines between waypoints, each corner replaced by a tangent circular arc.

    At an inner waypoint :math:`P_i` with incoming direction :math:`d_-` and
    outgoing direction :math:`d_+`, turning by :math:`\theta = \angle(d_-, d_+)`,
    the arc of radius :math:`\rho` touches both lines at a distance
    :math:`t = \rho \tan(\theta / 2)` from :math:`P_i`. The radius is reduced
    where needed so that :math:`t` never exceeds half of either adjacent
    segment. The path is C1 (continuous tangent); its curvature jumps from 0
    to :math:`1/\rho` where an arc starts. It passes through the first and last
    waypoints, and within :math:`\rho (1/\cos(\theta/2) - 1)` of inner ones.

    Args:
        points: Waypoints, shape (N, 3) [m], N >= 2; consecutive duplicates are
            dropped.
        corner_radius: :math:`\rho` [m], >= 0 (0: sharp corners, where the
            velocity direction jumps).

    Raises:
        TaskDefinitionError: if fewer than two distinct points are given, or the
            path turns back on itself (a corner of more than 179 degrees), which
            no arc can round: use a :class:`~wbc.trajectories.WaypointTrajectory`
            that stops at each waypoint instead.
    """

    def __init__(self, points: npt.ArrayLike, corner_radius: float = 0.0) -> None:
        array = np.array(points, dtype=float)
        if array.ndim != 2 or array.shape[1] != 3 or not np.all(np.isfinite(array)):
            raise TaskDefinitionError(
                f"points must be a finite array of shape (N, 3) [m], got {array.shape}"
            )
        keep = [0] + [
            i
            for i in range(1, len(array))
            if np.linalg.norm(array[i] - array[i - 1]) > 1e-12
        ]
        array = array[keep]
        if len(array) < 2:
            raise TaskDefinitionError("a polyline needs at least two distinct points")
        self.points = array
        self.corner_radius = as_positive(
            corner_radius, "corner_radius [m]", TaskDefinitionError, strict=False
        )
        super().__init__(self._build_segments())

    def _build_segments(self) -> list[Path]:
        P = self.points
        lengths = np.linalg.norm(np.diff(P, axis=0), axis=1)  # (N - 1,)
        # Each inner corner i gets (arc start, arc end) points; ends are the points.
        entries: list[np.ndarray] = [P[0]]
        arcs: list[Path | None] = []
        exits: list[np.ndarray] = []
        for i in range(1, len(P) - 1):
            d_in = (P[i] - P[i - 1]) / lengths[i - 1]
            d_out = (P[i + 1] - P[i]) / lengths[i]
            cos_theta = float(np.clip(d_in @ d_out, -1.0, 1.0))
            theta = math.acos(cos_theta)
            if theta > math.radians(179.0):
                raise TaskDefinitionError(
                    f"the path turns back at waypoint {i} ({math.degrees(theta):.1f} "
                    "deg): no arc can round it; use WaypointTrajectory, which stops"
                )
            if theta < 1e-9 or self.corner_radius == 0.0:
                exits.append(P[i])
                arcs.append(None)
                entries.append(P[i])
                continue
            tangent = min(
                self.corner_radius * math.tan(0.5 * theta),
                0.5 * lengths[i - 1],
                0.5 * lengths[i],
            )
            radius = tangent / math.tan(0.5 * theta)
            start, end = P[i] - tangent * d_in, P[i] + tangent * d_out
            inward = d_out - cos_theta * d_in
            inward /= np.linalg.norm(inward)
            center = start + radius * inward
            axis = np.cross(d_in, d_out)
            exits.append(start)
            arcs.append(ArcPath(center, radius, axis, start - center, theta))
            entries.append(end)
        exits.append(P[-1])
        segments: list[Path] = []
        for k, (entry, exit_) in enumerate(zip(entries, exits, strict=True)):
            segments.append(LinePath(entry, exit_))
            if k < len(arcs) and arcs[k] is not None:
                arc = arcs[k]
                assert arc is not None
                segments.append(arc)
        return segments

    def __repr__(self) -> str:
        return (
            f"PolylinePath({len(self.points)} points, "
            f"corner_radius={self.corner_radius:g} m, length={self.length:g} m)"
        )
