r"""The world a simulated robot meets: obstacles and contact surfaces.

A :class:`ContactSurface` is a plane (a wall, a table top) with a spring–damper
normal force and regularised Coulomb friction acting on chosen robot frames:

.. math::

    \delta = \max(0, (p_0 - p)\cdot n), \quad
    F_n = \max(0, k\delta - c\,\dot p\cdot n)\, n, \quad
    F_t = -\mu |F_n| \tanh(|v_t|/v_\epsilon)\, v_t/|v_t|

:math:`F_n + F_t` is the force the surface applies on the robot at the frame's
origin; the robot applies the opposite on the surface, which is the ``f_c`` of
eq. (23) and what a force sensor at the wrist measures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from wbc._validation import as_finite_array, as_positive
from wbc.exceptions import ModelDefinitionError


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle shape in the world.

    Attributes:
        name: Unique name.
        kind: ``"sphere"`` (size = (radius,)), ``"box"`` (size = full extents
            (x, y, z)) or ``"cylinder"`` (size = (radius, height), axis z).
        size: Dimensions [m].
        position: Centre in the world [m], shape (3,).
        yaw: Rotation about the world z axis [rad].
    """

    name: str
    kind: str
    size: tuple[float, ...]
    position: tuple[float, float, float]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        sizes = {"sphere": 1, "box": 3, "cylinder": 2}
        if self.kind not in sizes:
            raise ModelDefinitionError(
                f"obstacle {self.name!r}: kind must be one of {sorted(sizes)}, got "
                f"{self.kind!r}"
            )
        size = as_finite_array(
            self.size,
            f"obstacle {self.name!r} size [m]",
            (sizes[self.kind],),
            ModelDefinitionError,
        )
        if np.any(size <= 0):
            raise ModelDefinitionError(
                f"obstacle {self.name!r}: sizes must be > 0 [m], got {self.size}"
            )
        as_finite_array(
            self.position,
            f"obstacle {self.name!r} position [m]",
            (3,),
            ModelDefinitionError,
        )

    def coal_shape(self):  # type: ignore[no-untyped-def]
        """The shape as a coal collision geometry."""
        import coal

        if self.kind == "sphere":
            return coal.Sphere(self.size[0])
        if self.kind == "box":
            return coal.Box(*self.size)
        return coal.Cylinder(self.size[0], self.size[1])

    def placement(self):  # type: ignore[no-untyped-def]
        """Pose in the world as a pin.SE3."""
        import pinocchio as pin

        c, s = np.cos(self.yaw), np.sin(self.yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return pin.SE3(R, np.asarray(self.position, dtype=float))


@dataclass(frozen=True)
class ContactSurface:
    """A plane that pushes back on robot frames that cross it.

    Attributes:
        name: Unique name.
        point: A point of the plane in the world [m].
        normal: Outward normal (towards the robot's free side), normalised here.
        stiffness: Normal stiffness k [N/m].
        damping: Normal damping c [N·s/m].
        friction: Coulomb coefficient μ [].
        frames: Robot frames that can touch it.
        smoothing_speed: Friction regularisation speed v_eps [m/s].
    """

    name: str
    point: npt.ArrayLike
    normal: npt.ArrayLike
    frames: tuple[str, ...]
    stiffness: float = 5000.0
    damping: float = 50.0
    friction: float = 0.3
    smoothing_speed: float = 1e-3

    def __post_init__(self) -> None:
        n = as_finite_array(
            self.normal, f"surface {self.name!r} normal", (3,), ModelDefinitionError
        )
        if np.linalg.norm(n) < 1e-9:
            raise ModelDefinitionError(
                f"surface {self.name!r}: normal must be non-zero"
            )
        object.__setattr__(self, "normal", n / np.linalg.norm(n))
        object.__setattr__(
            self,
            "point",
            as_finite_array(
                self.point,
                f"surface {self.name!r} point [m]",
                (3,),
                ModelDefinitionError,
            ),
        )
        as_positive(
            self.stiffness,
            f"surface {self.name!r} stiffness [N/m]",
            ModelDefinitionError,
        )
        as_positive(
            self.damping,
            f"surface {self.name!r} damping [N s/m]",
            ModelDefinitionError,
            strict=False,
        )
        as_positive(
            self.friction,
            f"surface {self.name!r} friction []",
            ModelDefinitionError,
            strict=False,
        )
        if not self.frames:
            raise ModelDefinitionError(
                f"surface {self.name!r}: give the robot frames that can touch it"
            )

    def force_on_robot(self, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Force the surface applies on a robot point [N], world frame, shape (3,).

        Args:
            position: Point position in the world [m].
            velocity: Point velocity in the world [m/s].
        """
        n = np.asarray(self.normal)
        depth = float((np.asarray(self.point) - position) @ n)
        if depth <= 0.0:
            return np.zeros(3)
        normal_speed = float(velocity @ n)
        magnitude = max(0.0, self.stiffness * depth - self.damping * normal_speed)
        v_t = velocity - normal_speed * n
        speed_t = float(np.linalg.norm(v_t))
        friction = np.zeros(3)
        if speed_t > 1e-12:
            friction = (
                -self.friction
                * magnitude
                * np.tanh(speed_t / self.smoothing_speed)
                * v_t
                / speed_t
            )
        return magnitude * n + friction

    def predicted_normal_force(self, position: np.ndarray) -> float:
        """Static spring force k·δ for a point at rest [N] (0 when not touching)."""
        depth = float((np.asarray(self.point) - position) @ np.asarray(self.normal))
        return self.stiffness * max(depth, 0.0)


@dataclass
class Environment:
    """Obstacles (for distances) and contact surfaces (for forces).

    Attributes:
        obstacles: Static shapes.
        surfaces: Contact planes.
    """

    obstacles: Sequence[Obstacle] = field(default_factory=tuple)
    surfaces: Sequence[ContactSurface] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        names = [o.name for o in self.obstacles] + [s.name for s in self.surfaces]
        if len(set(names)) != len(names):
            raise ModelDefinitionError(f"environment names must be unique, got {names}")
