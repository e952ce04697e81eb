"""Trajectory: a reference pose as a function of a path parameter s [s]."""

from __future__ import annotations

import abc

from wbc.trajectories.trajectory_sample import TrajectorySample


class Trajectory(abc.ABC):
    """A pre-planned reference, sampled by its path parameter ``s``.

    ``s`` is a nominal time [s] running from 0 to :attr:`duration`; when the
    clock is not slowed down, ``s`` is the time since the start. Samples give
    pose, velocity and acceleration with respect to ``s`` (see
    :class:`~wbc.trajectories.TimeScaling` for the time derivatives of a slowed
    clock). Before 0 and after ``duration`` the trajectory holds its end poses
    at rest.
    """

    @property
    @abc.abstractmethod
    def duration(self) -> float:
        """Nominal duration [s]."""

    @abc.abstractmethod
    def sample(self, s: float) -> TrajectorySample:
        """Pose, velocity and acceleration at path parameter ``s`` [s]."""

    def __call__(self, s: float) -> TrajectorySample:
        """Same as :meth:`sample`."""
        return self.sample(s)

    @property
    def start(self) -> TrajectorySample:
        """The sample at ``s = 0``."""
        return self.sample(0.0)

    @property
    def end(self) -> TrajectorySample:
        """The sample at ``s = duration``."""
        return self.sample(self.duration)
