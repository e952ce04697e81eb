"""Things drawn around the robot: obstacles and contact-force arrows.

Both are plain descriptions (no meshcat import), so a scenario can build them on
a headless machine and hand them to :func:`write_playback_html` or
:class:`LiveView`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc.exceptions import VisualizationError

ObstacleKind = Literal["box", "cylinder", "sphere"]
_SIZE_LENGTH = {"box": 3, "cylinder": 2, "sphere": 1}
_OBSTACLE_COLOR = (0.85, 0.35, 0.25, 0.7)
FORCE_COLOR = (0.95, 0.75, 0.1, 1.0)


@dataclass(frozen=True)
class ObstacleShape:
    """A static obstacle: a box, an upright cylinder or a sphere in the world.

    Attributes:
        kind: ``"box"``, ``"cylinder"`` or ``"sphere"``.
        size: ``box``: full side lengths (lx, ly, lz) [m]; ``cylinder``:
            (radius, length) [m], axis along the local z axis; ``sphere``:
            (radius,) [m].
        pose: Placement of the shape's centre in the world frame.
        color: RGBA in [0, 1].
        name: Node name in the viewer (defaults to ``obstacle_<index>``).

    Raises:
        ValueError: for an unknown kind or a size of the wrong length or sign.
    """

    kind: ObstacleKind
    size: tuple[float, ...]
    pose: pin.SE3 = field(default_factory=pin.SE3.Identity)
    color: tuple[float, float, float, float] = _OBSTACLE_COLOR
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _SIZE_LENGTH:
            raise VisualizationError(
                f"obstacle kind must be one of {sorted(_SIZE_LENGTH)}, "
                f"got {self.kind!r}"
            )
        size = tuple(float(s) for s in np.atleast_1d(self.size))
        if len(size) != _SIZE_LENGTH[self.kind] or not all(
            np.isfinite(s) and s > 0.0 for s in size
        ):
            raise VisualizationError(
                f"a {self.kind} needs {_SIZE_LENGTH[self.kind]} positive size(s) [m], "
                f"got {self.size!r}"
            )
        object.__setattr__(self, "size", size)
        if len(self.color) != 4:
            raise VisualizationError(f"color must be RGBA, got {self.color!r}")

    @classmethod
    def from_coal(
        cls,
        shape: Any,
        pose: pin.SE3 | None = None,
        color: tuple[float, float, float, float] = _OBSTACLE_COLOR,
        name: str = "",
    ) -> ObstacleShape:
        """Describe a ``coal.Box``, ``coal.Cylinder`` or ``coal.Sphere``.

        Args:
            shape: The coal shape (its half-sizes are converted to full sizes).
            pose: Placement in the world frame (identity if omitted).
            color: RGBA in [0, 1].
            name: Node name in the viewer.

        Raises:
            ValueError: for any other coal shape.
        """
        import coal

        pose = pin.SE3.Identity() if pose is None else pose
        if isinstance(shape, coal.Box):
            size: tuple[float, ...] = tuple(2.0 * np.asarray(shape.halfSide))
            return cls("box", size, pose, color, name)
        if isinstance(shape, coal.Cylinder):
            size = (shape.radius, 2.0 * shape.halfLength)
            return cls("cylinder", size, pose, color, name)
        if isinstance(shape, coal.Sphere):
            return cls("sphere", (shape.radius,), pose, color, name)
        raise VisualizationError(
            f"only coal Box, Cylinder and Sphere obstacles are drawn, got "
            f"{type(shape).__name__}"
        )


@dataclass(frozen=True)
class ForceArrow:
    """A force drawn as an arrow from its point of application, over a run.

    The arrow's length is ``scale * |f|``; it points along ``f``.

    Attributes:
        force: Force per sample [N], world frame, shape (T, 3): the force the
            robot applies on the environment (log key ``contact_force``).
        point: Point of application per sample [m], world frame, shape (T, 3);
            if None, the origin of ``frame`` is used.
        frame: Robot frame whose origin is the point of application (used when
            ``point`` is None).
        scale: Arrow length per newton [m/N].
        color: RGBA in [0, 1].

    Raises:
        ValueError: if neither ``point`` nor ``frame`` is given, or for arrays
            of the wrong shape.
    """

    force: np.ndarray
    point: np.ndarray | None = None
    frame: str | None = None
    scale: float = 0.01
    color: tuple[float, float, float, float] = FORCE_COLOR

    def __post_init__(self) -> None:
        force = _as_track(self.force, "force")
        object.__setattr__(self, "force", force)
        if self.point is None and self.frame is None:
            raise VisualizationError(
                "a ForceArrow needs a point (T, 3) [m] or a frame name"
            )
        if self.point is not None:
            point = _as_track(self.point, "point")
            if point.shape != force.shape:
                raise VisualizationError(
                    f"point and force need the same shape, got {point.shape} and "
                    f"{force.shape}"
                )
            object.__setattr__(self, "point", point)
        if not (np.isfinite(self.scale) and self.scale > 0.0):
            raise VisualizationError(f"scale must be > 0 [m/N], got {self.scale!r}")


def _as_track(values: npt.ArrayLike, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3:
        raise VisualizationError(f"{name} must have shape (T, 3), got {array.shape}")
    return array


SURFACE_COLOR = (0.55, 0.65, 0.8, 0.45)


def as_obstacle_shape(obstacle: Any, index: int = 0) -> ObstacleShape:
    """Any supported obstacle description as an :class:`ObstacleShape`.

    Accepted: an :class:`ObstacleShape`; a ``(coal shape, pin.SE3)`` pair; or an
    object with ``kind``, ``size`` and a ``placement()`` method returning a
    ``pin.SE3`` (such as :class:`wbc.simulation.environment.Obstacle`).

    Args:
        obstacle: The description.
        index: Used for the default name ``obstacle_<index>``.

    Raises:
        TypeError: for anything else.
    """
    if isinstance(obstacle, ObstacleShape):
        shape = obstacle
    elif isinstance(obstacle, tuple) and len(obstacle) == 2:
        shape = ObstacleShape.from_coal(obstacle[0], obstacle[1])
    elif hasattr(obstacle, "kind") and callable(getattr(obstacle, "placement", None)):
        shape = ObstacleShape(
            obstacle.kind,
            tuple(obstacle.size),
            obstacle.placement(),
            name=str(getattr(obstacle, "name", "")),
        )
    else:
        raise VisualizationError(
            "an obstacle must be an ObstacleShape, a (coal shape, pin.SE3) pair or "
            f"have kind, size and placement(), got {type(obstacle).__name__}"
        )
    if not shape.name:
        shape = ObstacleShape(
            shape.kind, shape.size, shape.pose, shape.color, f"obstacle_{index}"
        )
    return shape


def surface_plate(
    surface: Any, extent: float = 2.0, thickness: float = 0.01
) -> ObstacleShape:
    """A contact plane (``point``, ``normal``) drawn as a thin square plate.

    The plate's face lies in the plane, centred on the point, its thickness
    behind the plane (on the side opposite the normal).

    Args:
        surface: An object with ``point`` (3,) [m] and ``normal`` (3,), such as
            :class:`wbc.simulation.environment.ContactSurface`.
        extent: Side of the plate [m].
        thickness: Thickness of the plate [m].
    """
    point = np.asarray(surface.point, dtype=float)
    normal = np.asarray(surface.normal, dtype=float)
    normal = normal / np.linalg.norm(normal)
    rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), normal)
    centre = point - 0.5 * thickness * normal
    return ObstacleShape(
        "box",
        (extent, extent, thickness),
        pin.SE3(rotation.toRotationMatrix(), centre),
        SURFACE_COLOR,
        str(getattr(surface, "name", "")) or "surface",
    )
