r"""Time laws: how fast a path is covered, :math:`\sigma(s) \in [0, 1]`.

A time law maps the path parameter ``s`` (a nominal time in [s], from 0 to
``duration``) to the normalised progress :math:`\sigma` along a geometric
path, with its first two derivatives. Outside ``[0, duration]`` the progress
is clamped and its derivatives are zero: a trajectory holds its end points.
"""

from __future__ import annotations

import abc

from wbc._validation import as_positive
from wbc.exceptions import TaskDefinitionError


class TimeLaw(abc.ABC):
    r"""Progress :math:`\sigma(s)` from 0 at ``s = 0`` to 1 at ``s = duration``.

    Attributes:
        duration: Nominal duration :math:`T` [s].
    """

    def __init__(self, duration: float) -> None:
        self.duration = as_positive(duration, "duration [s]", TaskDefinitionError)

    def evaluate(self, s: float) -> tuple[float, float, float]:
        r"""Progress and its derivatives at path parameter ``s``.

        Args:
            s: Path parameter [s].

        Returns:
            :math:`(\sigma, d\sigma/ds\ [1/s], d^2\sigma/ds^2\ [1/s^2])`.
        """
        s = float(s)
        if s <= 0.0:
            return 0.0, 0.0, 0.0
        if s >= self.duration:
            return 1.0, 0.0, 0.0
        return self._evaluate_inside(s)

    @abc.abstractmethod
    def _evaluate_inside(self, s: float) -> tuple[float, float, float]:
        """Evaluate for 0 < s < duration."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(duration={self.duration:g} s)"


class MinimumJerkTimeLaw(TimeLaw):
    r"""The quintic of minimum jerk, at rest at both ends.

    .. math::

        \tau = s / T, \qquad \sigma = 10\tau^3 - 15\tau^4 + 6\tau^5

    so that :math:`\sigma' = \sigma'' = 0` at :math:`\tau = 0` and
    :math:`\tau = 1`. Peak speed :math:`1.875/T`, peak acceleration
    :math:`5.774/T^2`.
    """

    def _evaluate_inside(self, s: float) -> tuple[float, float, float]:
        T = self.duration
        tau = s / T
        sigma = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        d_sigma = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        dd_sigma = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau * tau) / T**2
        return sigma, d_sigma, dd_sigma


class ConstantSpeedTimeLaw(TimeLaw):
    r"""Constant speed :math:`\sigma = s / T`; the speed jumps at both ends."""

    def _evaluate_inside(self, s: float) -> tuple[float, float, float]:
        T = self.duration
        return s / T, 1.0 / T, 0.0


class SmoothConstantSpeedTimeLaw(TimeLaw):
    r"""Constant speed between two smooth ramps of length ``ramp_time``.

    The speed follows the smoothstep :math:`h(x) = 3x^2 - 2x^3` over each ramp
    (:math:`x = s / T_a` at the start, :math:`x = (T - s) / T_a` at the end),
    so the speed and the acceleration are continuous and zero at both ends:

    .. math::

        \sigma' = V h(x), \qquad V = \frac{1}{T - T_a}

    With ``ramp_time = 0`` this is :class:`ConstantSpeedTimeLaw`.

    Attributes:
        duration: :math:`T` [s].
        ramp_time: :math:`T_a` [s], with :math:`2 T_a \le T`.
        speed: Cruise rate :math:`V` [1/s].
    """

    def __init__(self, duration: float, ramp_time: float) -> None:
        super().__init__(duration)
        self.ramp_time = as_positive(
            ramp_time, "ramp_time [s]", TaskDefinitionError, strict=False
        )
        if 2.0 * self.ramp_time > self.duration:
            raise TaskDefinitionError(
                f"ramp_time {self.ramp_time:g} s must be at most half the duration "
                f"{self.duration:g} s (one ramp to start, one to stop)"
            )
        self.speed = 1.0 / (self.duration - self.ramp_time)

    def _evaluate_inside(self, s: float) -> tuple[float, float, float]:
        T, Ta, V = self.duration, self.ramp_time, self.speed
        if s < Ta:
            x = s / Ta
            return (
                V * Ta * (x**3 - 0.5 * x**4),
                V * (3 - 2 * x) * x * x,
                (6.0 * V / Ta * x * (1.0 - x)),
            )
        if s > T - Ta:
            y = (T - s) / Ta
            return (
                1.0 - V * Ta * (y**3 - 0.5 * y**4),
                V * (3 - 2 * y) * y * y,
                (-6.0 * V / Ta * y * (1.0 - y)),
            )
        return V * (s - 0.5 * Ta), V, 0.0

    def __repr__(self) -> str:
        return (
            f"SmoothConstantSpeedTimeLaw(duration={self.duration:g} s, "
            f"ramp_time={self.ramp_time:g} s)"
        )
