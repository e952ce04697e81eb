"""MovingTarget: an online reference, asked for afresh at every tick."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.trajectories._pose import as_pose
from wbc.trajectories.trajectory_sample import TrajectorySample


class MovingTarget:
    r"""A target generated online by a function of time (a tracked object, a joystick).

    The function returns either a :class:`~wbc.trajectories.TrajectorySample`
    (used as given) or a pose (``pin.SE3``, (4, 4), position (3,) [m]); for a
    pose the velocity is the backward difference from the previous call,

    .. math::

        v_k = (p_k - p_{k-1}) / (t_k - t_{k-1}), \qquad
        \omega_k = \log(R_k R_{k-1}^T) / (t_k - t_{k-1})

    (zero at the first call) and the acceleration is zero. Combine with a
    :class:`~wbc.trajectories.LowPassFilter` to smooth it and to slow it down.

    Args:
        function: ``t [s] -> pose or TrajectorySample``.
        name: Label used in logs.
    """

    def __init__(self, function: Callable[[float], Any], name: str = "target") -> None:
        self.function = function
        self.name = name
        self._previous: tuple[float, np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the previous sample (the next velocity is zero)."""
        self._previous = None

    def sample(self, t: float) -> TrajectorySample:
        """The target at time ``t`` [s], with its velocity."""
        value = self.function(t)
        if isinstance(value, TrajectorySample):
            self._previous = (t, value.rotation, value.position)
            return value
        rotation, position = as_pose(value, f"{self.name}({t})")
        linear, angular = np.zeros(3), np.zeros(3)
        if self._previous is not None and t > self._previous[0]:
            t0, R0, p0 = self._previous
            linear = (position - p0) / (t - t0)
            angular = pin.log3(rotation @ R0.T) / (t - t0)
        self._previous = (t, rotation, position)
        return TrajectorySample(
            s=t,
            position=position,
            rotation=rotation,
            linear_velocity=linear,
            angular_velocity=angular,
        )

    def __call__(self, t: float) -> TrajectorySample:
        """Same as :meth:`sample`."""
        return self.sample(t)

    def __repr__(self) -> str:
        return f"MovingTarget({self.name!r})"
