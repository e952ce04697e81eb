"""LineTrajectory, MinimumJerkTrajectory: straight point-to-point motions in SE(3)."""

from __future__ import annotations

from typing import Any

from wbc.trajectories._pose import as_pose
from wbc.trajectories.path import LinePath
from wbc.trajectories.path_trajectory import PathTrajectory
from wbc.trajectories.time_law import MinimumJerkTimeLaw, TimeLaw


class LineTrajectory(PathTrajectory):
    r"""From one pose to another on a straight line, orientation by SLERP.

    .. math::

        p = p_0 + \sigma(s) (p_1 - p_0), \qquad
        R = R_0 \exp([\sigma(s) \log(R_0^T R_1)]_\times)

    with one time law :math:`\sigma(s)` for both.

    Args:
        start: Start pose: ``pin.SE3``, (4, 4) matrix or position (3,) [m]
            (identity orientation).
        end: End pose, same forms.
        time_law: A :class:`~wbc.trajectories.TimeLaw`, or a duration [s] for
            a :class:`~wbc.trajectories.MinimumJerkTimeLaw`.
    """

    def __init__(self, start: Any, end: Any, time_law: TimeLaw | float) -> None:
        R0, p0 = as_pose(start, "start")
        R1, p1 = as_pose(end, "end")
        law = (
            time_law if isinstance(time_law, TimeLaw) else MinimumJerkTimeLaw(time_law)
        )
        super().__init__(LinePath(p0, p1), law, rotation=R0, rotation_end=R1)


class MinimumJerkTrajectory(LineTrajectory):
    r"""Point-to-point motion of minimum jerk in SE(3), at rest at both ends.

    Position by the quintic :math:`\sigma = 10\tau^3 - 15\tau^4 + 6\tau^5`,
    :math:`\tau = s/T`; orientation by :math:`\log`/:math:`\exp` with the same
    :math:`\sigma`, so position and orientation start and stop together with
    zero velocity and acceleration.

    Args:
        start: Start pose (``pin.SE3``, (4, 4) or position (3,) [m]).
        end: End pose.
        duration: :math:`T` [s].
    """

    def __init__(self, start: Any, end: Any, duration: float) -> None:
        super().__init__(start, end, MinimumJerkTimeLaw(duration))
