"""TrajectorySample: pose, velocity and acceleration of a reference at one instant."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.trajectories._pose import as_pose


def _frozen(array: Any, shape: tuple[int, ...]) -> np.ndarray:
    out = np.array(array, dtype=float).reshape(shape)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class TrajectorySample:
    r"""A reference pose with its first and second time derivatives.

    Velocities and accelerations are those of the frame origin and of the
    frame's orientation, expressed in world axes (pinocchio's
    ``LOCAL_WORLD_ALIGNED``, the convention of ``RobotState.frame_jacobian``):
    :math:`\dot R = [\omega]_\times R`.

    When the sample comes from a :class:`~wbc.trajectories.Trajectory`, the
    derivatives are with respect to the path parameter ``s`` (a nominal time,
    [s]); :meth:`time_scaled` turns them into derivatives with respect to time
    for a clock running at rate :math:`r = \dot s`.

    Attributes:
        s: Path parameter (nominal time) of the sample [s].
        position: Position (3,) [m], world frame.
        rotation: Rotation matrix (3, 3) from the frame to the world.
        linear_velocity: (3,) [m/s].
        angular_velocity: (3,) [rad/s], world axes.
        linear_acceleration: (3,) [m/s^2].
        angular_acceleration: (3,) [rad/s^2], world axes.
    """

    s: float
    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    linear_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "s", float(self.s))
        object.__setattr__(self, "position", _frozen(self.position, (3,)))
        object.__setattr__(self, "rotation", _frozen(self.rotation, (3, 3)))
        for name in (
            "linear_velocity",
            "angular_velocity",
            "linear_acceleration",
            "angular_acceleration",
        ):
            object.__setattr__(self, name, _frozen(getattr(self, name), (3,)))

    @classmethod
    def at_rest(cls, pose: Any, s: float = 0.0) -> TrajectorySample:
        """A sample at rest at ``pose`` (``pin.SE3``, (4, 4) or position (3,))."""
        rotation, position = as_pose(pose, "pose")
        return cls(s=s, position=position, rotation=rotation)

    @property
    def pose(self) -> pin.SE3:
        """The pose as a ``pin.SE3`` (frame to world)."""
        return pin.SE3(np.array(self.rotation), np.array(self.position))

    @property
    def velocity(self) -> np.ndarray:
        """Stacked velocity ``[linear (m/s); angular (rad/s)]``, shape (6,)."""
        return np.concatenate([self.linear_velocity, self.angular_velocity])

    @property
    def acceleration(self) -> np.ndarray:
        """Stacked acceleration ``[linear (m/s^2); angular (rad/s^2)]``, shape (6,)."""
        return np.concatenate([self.linear_acceleration, self.angular_acceleration])

    def time_scaled(
        self, rate: float, rate_derivative: float = 0.0
    ) -> TrajectorySample:
        r"""The same point of the path, reached by a clock running at rate ``r``.

        With :math:`\dot s = r(t)` the chain rule gives

        .. math::

            \dot x = r\, x'(s), \qquad
            \ddot x = r^2 x''(s) + \dot r\, x'(s)

        where :math:`x'` and :math:`x''` are this sample's derivatives with
        respect to ``s``. The direction of the velocity is unchanged for
        :math:`r > 0`.

        Args:
            rate: :math:`r = ds/dt` [-], usually in (0, 1].
            rate_derivative: :math:`\dot r` [1/s].

        Returns:
            A sample whose derivatives are with respect to time.
        """
        r, r_dot = float(rate), float(rate_derivative)
        return TrajectorySample(
            s=self.s,
            position=self.position,
            rotation=self.rotation,
            linear_velocity=r * self.linear_velocity,
            angular_velocity=r * self.angular_velocity,
            linear_acceleration=r * r * self.linear_acceleration
            + r_dot * self.linear_velocity,
            angular_acceleration=r * r * self.angular_acceleration
            + r_dot * self.angular_velocity,
        )

    def __repr__(self) -> str:
        p = np.array2string(self.position, precision=4)
        v = np.array2string(self.linear_velocity, precision=4)
        return f"TrajectorySample(s={self.s:.4g} s, position={p} m, velocity={v} m/s)"
