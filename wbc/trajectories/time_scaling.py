r"""TimeScaling: a trajectory clock whose rate :math:`r = ds/dt` can be lowered."""

from __future__ import annotations

import math

from wbc._validation import as_positive
from wbc.exceptions import TaskDefinitionError
from wbc.trajectories.trajectory import Trajectory
from wbc.trajectories.trajectory_sample import TrajectorySample


class TimeScaling:
    r"""Run a pre-planned trajectory with an adjustable speed of execution (§IV.C).

    The path parameter advances as :math:`\dot s = r(t)` with
    :math:`r \in [0, 1]`; the reference keeps its path and only its speed of
    execution changes:

    .. math::

        x(t) = x(s(t)), \qquad \dot x = r x'(s), \qquad
        \ddot x = r^2 x''(s) + \dot r x'(s)

    so the direction of the reference velocity is that of the plan whenever
    :math:`r > 0` (``r = 0`` holds the reference where it is).

    One tick: :meth:`sample` (the reference for the controller), then
    :meth:`set_rate` (for instance from a
    :class:`~wbc.mission.TrajectoryAdaptation`), then :meth:`advance`.

    Args:
        trajectory: The plan, sampled by ``s`` [s].
        rate: Initial rate :math:`r` in (0, 1].

    Attributes:
        s: Path parameter [s].
        time: Time elapsed since the start (sum of ``dt``) [s].
        rate: :math:`r` [-].
        rate_derivative: :math:`\dot r` [1/s], from the last :meth:`set_rate`.
    """

    def __init__(self, trajectory: Trajectory, rate: float = 1.0) -> None:
        self.trajectory = trajectory
        rate = as_positive(rate, "rate", TaskDefinitionError)
        if rate > 1.0:
            raise TaskDefinitionError(f"rate must be in (0, 1], got {rate}")
        self._initial_rate = rate
        self.reset()

    def reset(self) -> None:
        """Back to ``s = 0`` at the initial rate."""
        self.s = 0.0
        self.time = 0.0
        self.rate = self._initial_rate
        self.rate_derivative = 0.0

    @property
    def finished(self) -> bool:
        """True once ``s`` has reached the trajectory's duration."""
        return self.s >= self.trajectory.duration

    @property
    def progress(self) -> float:
        """``s / duration`` in [0, 1]."""
        return min(self.s / self.trajectory.duration, 1.0)

    def set_rate(self, rate: float, dt: float | None = None) -> None:
        r"""Set :math:`r` (clipped to [0, 1]; NaN is ignored), and :math:`\dot r`.

        Args:
            rate: New rate [-].
            dt: Time since the previous rate [s]; :math:`\dot r` is the finite
                difference over it (0 if None or not positive).
        """
        rate = float(rate)
        if not math.isfinite(rate):
            return
        rate = min(max(rate, 0.0), 1.0)
        if dt is not None and dt > 0.0:
            self.rate_derivative = (rate - self.rate) / dt
        else:
            self.rate_derivative = 0.0
        self.rate = rate

    def advance(self, dt: float) -> None:
        """Advance the clock by ``dt`` [s]: ``s += r dt`` (``s`` stops at the end)."""
        if not dt > 0.0:
            return
        self.time += dt
        self.s = min(self.s + self.rate * dt, self.trajectory.duration)

    def sample(self) -> TrajectorySample:
        """The reference now, with time derivatives (see the class docstring)."""
        nominal = self.trajectory.sample(self.s)
        if self.finished:
            return nominal
        return nominal.time_scaled(self.rate, self.rate_derivative)

    def __repr__(self) -> str:
        return (
            f"TimeScaling(s={self.s:.4g} s of {self.trajectory.duration:g} s, "
            f"rate={self.rate:.3g})"
        )
