"""LowPassFilter: first-order filter of a pose, with a time constant set online."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from wbc._validation import as_positive
from wbc.exceptions import TaskDefinitionError
from wbc.trajectories._pose import as_pose
from wbc.trajectories.trajectory_sample import TrajectorySample


def _clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= limit else vector * (limit / norm)


class LowPassFilter:
    r"""First-order low-pass filter of an online target on SE(3), slowed online (§IV.C).

    .. math::

        \dot p_f = (p_t - p_f) / \tau, \qquad
        \omega_f = \log(R_t R_f^T) / \tau, \qquad
        \tau = \tau_0 / r + \tau_s (1 / r - 1)

    discretised exactly over a tick: :math:`p_f \leftarrow p_f + a (p_t - p_f)`,
    :math:`R_f \leftarrow \exp(a \log(R_t R_f^T)) R_f`, :math:`a = 1 - e^{-dt/\tau}`.
    The rate :math:`r \in (0, 1]` comes from :meth:`set_rate` (for instance
    from a :class:`~wbc.mission.TrajectoryAdaptation`); at :math:`r = 1`,
    :math:`\tau = \tau_0`.

    The filtered velocity always points from the filtered pose towards the
    target, whatever :math:`\tau`: a lower rate slows the motion and keeps its
    direction. A first-order filter only slows transients (a target that
    jumps); a target moving at a steady speed is followed at that speed with a
    lag. To slow those as well, give ``max_speed`` / ``max_angular_speed``: the
    filter's speed is then limited, by norm (so the direction is kept), to
    :math:`r\, v_{max}`.

    The reported acceleration is :math:`(v_t - v_f) / \tau`, with :math:`v_t`
    the target's velocity when the target is a sample (else zero).

    Args:
        time_constant: :math:`\tau_0` [s], >= 0 (0: pass-through at r = 1).
        initial: Initial filtered pose; the first target if None.
        slowdown_time_constant: :math:`\tau_s` [s], >= 0: extra lag per unit
            of :math:`1/r - 1`, so that a pass-through filter can be slowed.
        max_speed: :math:`v_{max}` [m/s] at :math:`r = 1`; None for no limit.
        max_angular_speed: [rad/s] at :math:`r = 1`; None for no limit.

    Attributes:
        rate: :math:`r`.
    """

    def __init__(
        self,
        time_constant: float,
        initial: Any = None,
        slowdown_time_constant: float = 0.1,
        max_speed: float | None = None,
        max_angular_speed: float | None = None,
    ) -> None:
        err = TaskDefinitionError
        self.nominal_time_constant = as_positive(
            time_constant, "time_constant [s]", err, strict=False
        )
        self.slowdown_time_constant = as_positive(
            slowdown_time_constant, "slowdown_time_constant [s]", err, strict=False
        )
        self.max_speed = (
            None
            if max_speed is None
            else as_positive(max_speed, "max_speed [m/s]", err)
        )
        self.max_angular_speed = (
            None
            if max_angular_speed is None
            else as_positive(max_angular_speed, "max_angular_speed [rad/s]", err)
        )
        self.rate = 1.0
        self._initial = None if initial is None else as_pose(initial, "initial")
        self.reset()

    def reset(self, initial: Any = None) -> None:
        """Restart from ``initial`` (or the constructor's, or the next target)."""
        start = as_pose(initial, "initial") if initial is not None else self._initial
        self._rotation: np.ndarray | None = None if start is None else start[0].copy()
        self._position: np.ndarray | None = None if start is None else start[1].copy()
        self.time = 0.0

    @property
    def time_constant(self) -> float:
        r""":math:`\tau = \tau_0 / r + \tau_s (1/r - 1)` [s] now."""
        inverse = 1.0 / self.rate
        return self.nominal_time_constant * inverse + self.slowdown_time_constant * (
            inverse - 1.0
        )

    def set_rate(self, rate: float, dt: float | None = None) -> None:
        """Set ``r``, clipped to [1e-3, 1] (NaN ignored); ``dt`` [s] is unused."""
        rate = float(rate)
        if math.isfinite(rate):
            self.rate = min(max(rate, 1e-3), 1.0)

    def update(self, target: Any, dt: float) -> TrajectorySample:
        """Filter one tick towards ``target`` and return the filtered reference.

        Args:
            target: ``pin.SE3``, (4, 4), position (3,) [m], or a
                :class:`~wbc.trajectories.TrajectorySample`.
            dt: Tick [s].

        Returns:
            The filtered pose with its velocity and acceleration (world axes).
        """
        R_t, p_t = as_pose(target, "target")
        v_t = np.asarray(getattr(target, "linear_velocity", np.zeros(3)))
        w_t = np.asarray(getattr(target, "angular_velocity", np.zeros(3)))
        if self._position is None or self._rotation is None:
            self._rotation, self._position = R_t.copy(), p_t.copy()
        dt = max(float(dt), 0.0)
        self.time += dt
        tau = self.time_constant
        speed = None if self.max_speed is None else self.rate * self.max_speed
        turn = (
            None
            if self.max_angular_speed is None
            else self.rate * self.max_angular_speed
        )
        if tau <= 0.0 and speed is None and turn is None:
            self._rotation, self._position = R_t.copy(), p_t.copy()
            return TrajectorySample(
                s=self.time,
                position=p_t,
                rotation=R_t,
                linear_velocity=v_t,
                angular_velocity=w_t,
            )
        a = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
        step = a * (p_t - self._position)  # (3,) [m]
        rot_step = a * pin.log3(R_t @ self._rotation.T)  # (3,) [rad]
        if speed is not None:
            step = _clip_norm(step, speed * dt)
        if turn is not None:
            rot_step = _clip_norm(rot_step, turn * dt)
        self._position = self._position + step
        self._rotation = pin.exp3(rot_step) @ self._rotation
        if tau > 0.0:
            v_f = (p_t - self._position) / tau
            w_f = pin.log3(R_t @ self._rotation.T) / tau
            acc, ang_acc = (v_t - v_f) / tau, (w_t - w_f) / tau
        else:
            v_f = step / dt if dt > 0.0 else np.zeros(3)
            w_f = rot_step / dt if dt > 0.0 else np.zeros(3)
            acc, ang_acc = np.zeros(3), np.zeros(3)
        if speed is not None:
            v_f = _clip_norm(v_f, speed)
        if turn is not None:
            w_f = _clip_norm(w_f, turn)
        return TrajectorySample(
            s=self.time,
            position=self._position,
            rotation=self._rotation,
            linear_velocity=v_f,
            angular_velocity=w_f,
            linear_acceleration=acc,
            angular_acceleration=ang_acc,
        )

    def __repr__(self) -> str:
        return f"LowPassFilter(time_constant={self.nominal_time_constant:g} s)"
