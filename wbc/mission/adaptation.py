r"""TrajectoryAdaptation: slow the references down when the actuators saturate (§IV.C).

The controller reports a margin :math:`m \in [0, 1]`: :math:`\alpha_s` for
the closed form (1: the redundancy term fits in the motor limits, 0: nothing
is left), or a saturation measure of a QP on the same scale. When the
filtered margin stays under ``threshold`` the rate :math:`r = ds/dt` of the
references decreases towards ``min_rate``; when it is back over
``recovery_threshold`` the rate returns to 1; in between it holds:

.. math::

    \tau_m \dot{\bar m} = m - \bar m, \qquad
    \dot r = \begin{cases}
        (r_{min} - r) / \tau_{down} & \bar m < m_{low} \\
        0 & m_{low} \le \bar m < m_{high} \\
        (1 - r) / \tau_{up} & \bar m \ge m_{high}
    \end{cases}

The rate is applied to every attached clock (a
:class:`~wbc.trajectories.TimeScaling` for a pre-planned trajectory, a
:class:`~wbc.trajectories.LowPassFilter` for an online target), which only
rescale the progress along the path: the direction of motion is kept.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from wbc._validation import as_positive
from wbc.exceptions import MissionDefinitionError
from wbc.mission.protocols import RateControlled, SaturationStatus


class TrajectoryAdaptation:
    r"""Lower the speed of execution of the references while :math:`\alpha_s` is low.

    Args:
        threshold: :math:`m_{low}` in (0, 1]: slow down under it.
        recovery_threshold: :math:`m_{high}` in [threshold, 1]: speed back up
            at or over it; default ``min(1, threshold + 0.2)``.
        min_rate: :math:`r_{min}` in (0, 1].
        slow_down_time: :math:`\tau_{down}` [s] > 0.
        recovery_time: :math:`\tau_{up}` [s] > 0.
        measure_time_constant: :math:`\tau_m` [s] >= 0, filter on the margin
            (0: no filter), so that one low tick does not slow the motion.
        clocks: Objects with ``set_rate(rate, dt)`` to drive.

    Attributes:
        rate: :math:`r` now.
        filtered_measure: :math:`\bar m` now.
        phase: ``"nominal"``, ``"slowing"``, ``"holding"`` or ``"recovering"``.
    """

    def __init__(
        self,
        threshold: float = 0.3,
        recovery_threshold: float | None = None,
        min_rate: float = 0.1,
        slow_down_time: float = 0.2,
        recovery_time: float = 1.0,
        measure_time_constant: float = 0.05,
        clocks: Iterable[RateControlled] = (),
    ) -> None:
        err = MissionDefinitionError
        self.threshold = as_positive(threshold, "threshold", err)
        if self.threshold > 1.0:
            raise err(f"threshold is a margin in (0, 1], got {threshold}")
        high = (
            min(1.0, self.threshold + 0.2)
            if recovery_threshold is None
            else float(recovery_threshold)
        )
        if not (self.threshold <= high <= 1.0):
            raise err(
                f"recovery_threshold must be in [threshold={self.threshold:g}, 1], "
                f"got {recovery_threshold}"
            )
        self.recovery_threshold = high
        self.min_rate = as_positive(min_rate, "min_rate", err)
        if self.min_rate > 1.0:
            raise err(f"min_rate must be in (0, 1], got {min_rate}")
        self.slow_down_time = as_positive(slow_down_time, "slow_down_time [s]", err)
        self.recovery_time = as_positive(recovery_time, "recovery_time [s]", err)
        self.measure_time_constant = as_positive(
            measure_time_constant, "measure_time_constant [s]", err, strict=False
        )
        self.clocks: list[RateControlled] = list(clocks)
        self.reset()

    def attach(self, clock: RateControlled) -> None:
        """Drive one more clock or filter (it gets the current rate at once)."""
        self.clocks.append(clock)
        clock.set_rate(self.rate, None)

    def reset(self) -> None:
        """Nominal speed, full margin."""
        self.rate = 1.0
        self.filtered_measure = 1.0
        self.phase = "nominal"

    def update(self, measure: float | SaturationStatus, dt: float) -> float:
        r"""Read the margin of this tick, update the rate and the attached clocks.

        Args:
            measure: :math:`\alpha_s` or a saturation margin in [0, 1] (clipped;
                NaN counts as 0, saturated), or a controller status with an
                ``alpha_s`` attribute.
            dt: Tick [s].

        Returns:
            The new rate :math:`r`.
        """
        value = float(
            measure.alpha_s if isinstance(measure, SaturationStatus) else measure
        )
        value = 0.0 if not math.isfinite(value) else min(max(value, 0.0), 1.0)
        dt = max(float(dt), 0.0)
        if self.measure_time_constant > 0.0:
            a = 1.0 - math.exp(-dt / self.measure_time_constant)
            self.filtered_measure += a * (value - self.filtered_measure)
        else:
            self.filtered_measure = value
        m = self.filtered_measure
        if m < self.threshold:
            a = 1.0 - math.exp(-dt / self.slow_down_time)
            self.rate += a * (self.min_rate - self.rate)
            self.phase = "slowing"
        elif m >= self.recovery_threshold:
            a = 1.0 - math.exp(-dt / self.recovery_time)
            self.rate += a * (1.0 - self.rate)
            self.phase = "recovering" if self.rate < 1.0 - 1e-9 else "nominal"
        else:
            self.phase = "holding"
        self.rate = min(max(self.rate, self.min_rate), 1.0)
        for clock in self.clocks:
            clock.set_rate(self.rate, dt)
        return self.rate

    def __repr__(self) -> str:
        return (
            f"TrajectoryAdaptation(threshold={self.threshold:g}, "
            f"recovery_threshold={self.recovery_threshold:g}, "
            f"min_rate={self.min_rate:g}, rate={self.rate:.3g})"
        )
