"""CircleTrajectory: a circle or an arc of circle, covered with a time law."""

from __future__ import annotations

import math
from typing import Any

import numpy.typing as npt

from wbc.trajectories.path import ArcPath
from wbc.trajectories.path_trajectory import PathTrajectory
from wbc.trajectories.time_law import MinimumJerkTimeLaw, TimeLaw


class CircleTrajectory(PathTrajectory):
    r"""Circle (or arc) of radius :math:`\rho` about axis :math:`n` through :math:`c`.

    .. math::

        \varphi = \sigma(s) \Delta\varphi, \qquad
        p = c + \rho (\cos\varphi\, e_1 + \sin\varphi\, e_2)

    The orientation is constant, or turns with the path
    (:math:`R = \exp([\varphi n]_\times) R_0`) when ``rotate_with_path``.

    Args:
        center: :math:`c` (3,) [m].
        radius: :math:`\rho` [m].
        time_law: A :class:`~wbc.trajectories.TimeLaw`, or a duration [s] for
            a minimum-jerk law (at rest at both ends).
        normal: Axis :math:`n` (3,); positive sweeps turn counter-clockwise
            about it.
        start_direction: From the centre towards the start point (3,).
        sweep: :math:`\Delta\varphi` [rad] (default a full turn).
        rotation: Orientation at the start (``pin.SE3``, (4, 4) or (3, 3));
            identity if None.
        rotate_with_path: Turn the orientation with the radius vector.
    """

    def __init__(
        self,
        center: npt.ArrayLike,
        radius: float,
        time_law: TimeLaw | float,
        normal: npt.ArrayLike = (0.0, 0.0, 1.0),
        start_direction: npt.ArrayLike | None = None,
        sweep: float = 2.0 * math.pi,
        rotation: Any = None,
        rotate_with_path: bool = False,
    ) -> None:
        arc = ArcPath(center, radius, normal, start_direction, sweep)
        law = (
            time_law if isinstance(time_law, TimeLaw) else MinimumJerkTimeLaw(time_law)
        )
        w = arc.sweep * arc.normal if rotate_with_path else None
        super().__init__(arc, law, rotation=rotation, rotation_vector=w)
