r"""Obstacles, robot collision bodies and their distances (through coal).

The distance :math:`d` between a robot body (a convex coal shape fixed to a
robot frame) and an obstacle (a convex coal shape fixed in the world) moves,
by the envelope theorem, as

.. math::

    \dot d = n^T J_{w}(q)\,\dot q, \qquad n = -n_{coal},

with :math:`J_w` the linear Jacobian of the robot's witness point (taken
fixed on the robot body) and :math:`n` the unit normal from the obstacle to
the robot. So :math:`\nabla d = J_w^T n` on pinocchio's tangent space.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc._compiled import entry_point
from wbc._validation import as_finite_array, as_positive
from wbc.exceptions import TaskDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks._obstacle_kernel import point_jacobian_rows


def _transform(pose: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(np.asarray(pose.rotation), np.asarray(pose.translation))


@dataclass(frozen=True)
class Obstacle:
    """A convex obstacle fixed in the world.

    Attributes:
        shape: A coal collision geometry (``coal.Sphere``, ``coal.Box``, ...).
        placement: Pose of the shape in the world.
        name: Name used in status reports.
    """

    shape: coal.CollisionGeometry
    placement: pin.SE3 = field(default_factory=pin.SE3.Identity)
    name: str = "obstacle"

    @classmethod
    def sphere(
        cls, radius: float, center: npt.ArrayLike, name: str = "sphere"
    ) -> Obstacle:
        """A sphere of ``radius`` [m] at ``center`` [m] (world)."""
        r = as_positive(radius, "sphere radius [m]", TaskDefinitionError)
        c = as_finite_array(center, "sphere center [m]", (3,), TaskDefinitionError)
        return cls(coal.Sphere(r), pin.SE3(np.eye(3), c), name)

    @classmethod
    def box(
        cls, size: npt.ArrayLike, placement: pin.SE3 | npt.ArrayLike, name: str = "box"
    ) -> Obstacle:
        """A box of side lengths ``size`` [m] centred at ``placement`` (SE3 or (3,))."""
        s = as_finite_array(size, "box size [m]", (3,), TaskDefinitionError)
        if np.any(s <= 0.0):
            raise TaskDefinitionError(f"box sides must be > 0 [m], got {s}")
        return cls(coal.Box(*s), _as_pose(placement), name)

    @classmethod
    def cylinder(
        cls,
        radius: float,
        length: float,
        placement: pin.SE3 | npt.ArrayLike,
        name: str = "cylinder",
    ) -> Obstacle:
        """A cylinder (axis z of ``placement``) of ``radius`` and ``length`` [m]."""
        r = as_positive(radius, "cylinder radius [m]", TaskDefinitionError)
        h = as_positive(length, "cylinder length [m]", TaskDefinitionError)
        return cls(coal.Cylinder(r, h), _as_pose(placement), name)


def _as_pose(placement: pin.SE3 | npt.ArrayLike) -> pin.SE3:
    if isinstance(placement, pin.SE3):
        pose = pin.SE3(placement)
        if not (
            np.all(np.isfinite(pose.translation)) and np.all(np.isfinite(pose.rotation))
        ):
            raise TaskDefinitionError(f"placement must be finite, got {pose}")
        return pose
    return pin.SE3(
        np.eye(3), as_finite_array(placement, "position [m]", (3,), TaskDefinitionError)
    )


@dataclass(frozen=True)
class RobotBody:
    """A convex shape fixed to a robot frame (default: a sphere at its origin).

    Attributes:
        frame: Robot frame name (or index).
        radius: Sphere radius [m], used when ``shape`` is None.
        shape: Any convex coal geometry instead of the sphere.
        placement: Pose of the shape in the frame.
    """

    frame: str | int
    radius: float = 0.05
    shape: coal.CollisionGeometry | None = None
    placement: pin.SE3 = field(default_factory=pin.SE3.Identity)

    def geometry(self) -> coal.CollisionGeometry:
        """The coal shape."""
        return coal.Sphere(float(self.radius)) if self.shape is None else self.shape


@dataclass(frozen=True)
class Distance:
    r"""Distance between one robot body and one obstacle.

    Attributes:
        distance: Signed distance [m] (< 0 in penetration).
        normal: Unit normal from the obstacle to the robot (world), shape (3,).
        robot_point: Witness point on the robot body (world) [m], shape (3,).
        obstacle_point: Witness point on the obstacle (world) [m], shape (3,).
        gradient: :math:`\nabla d` on v, shape (nv,).
        body: Index of the robot body.
        obstacle: Index of the obstacle.
    """

    distance: float
    normal: np.ndarray
    robot_point: np.ndarray
    obstacle_point: np.ndarray
    gradient: np.ndarray
    body: int
    obstacle: int


class DistanceModel:
    """Distances and their gradients between robot bodies and obstacles.

    Args:
        robot: The robot.
        bodies: Robot bodies.
        obstacles: World obstacles.

    Raises:
        FrameNotFound: for a body on an unknown frame.
        TaskDefinitionError: if bodies or obstacles are empty.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        bodies: list[RobotBody] | tuple[RobotBody, ...],
        obstacles: list[Obstacle] | tuple[Obstacle, ...],
    ) -> None:
        if not bodies or not obstacles:
            raise TaskDefinitionError("need at least one robot body and one obstacle")
        self.robot = robot
        self.bodies = tuple(bodies)
        self.obstacles = tuple(obstacles)
        self._frames = [robot.frame_id(b.frame) for b in self.bodies]
        self._shapes = [b.geometry() for b in self.bodies]
        for b in self.bodies:
            if b.shape is None:
                as_positive(b.radius, "robot body radius [m]", TaskDefinitionError)
        self._obstacle_transforms = [_transform(o.placement) for o in self.obstacles]
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._request.gjk_tolerance = 1e-9  # [m]: smooth distances for gradients
        self._request.epa_tolerance = 1e-9
        self._last_state: RobotState | None = None  # compute's memo
        self._last_pairs: tuple[Distance, ...] = ()

    def pair_name(self, body: int, obstacle: int) -> str:
        """``"<frame>-<obstacle>"`` for reports."""
        frame = self.robot.model.frames[self._frames[body]].name
        return f"{frame}-{self.obstacles[obstacle].name}"

    def compute(self, state: RobotState) -> list[Distance]:
        """Every (body, obstacle) distance with its gradient on v.

        Memoised on the last state (a read-only snapshot): a second call with
        the same state object (the runner's log, a criticality, a constraint)
        returns the same :class:`Distance` objects, whose arrays are read-only.
        """
        if state is self._last_state:
            return list(self._last_pairs)
        out = []
        for b, (fid, shape, body) in enumerate(
            zip(self._frames, self._shapes, self.bodies, strict=True)
        ):
            frame_pose = state.frame_placement(fid)
            tf = _transform(frame_pose * body.placement)
            # (6, nv) LOCAL_WORLD_ALIGNED at the frame, and its origin [m]
            J = np.ascontiguousarray(state.frame_jacobian(fid), dtype=float)
            origin = np.ascontiguousarray(frame_pose.translation, dtype=float)
            for o, (obstacle, otf) in enumerate(
                zip(self.obstacles, self._obstacle_transforms, strict=True)
            ):
                out.append(
                    self._pair(state, b, o, shape, tf, obstacle.shape, otf, J, origin)
                )
        self._last_state, self._last_pairs = state, tuple(out)
        return out

    def _pair(
        self,
        state: RobotState,
        b: int,
        o: int,
        shape: coal.CollisionGeometry,
        tf: coal.Transform3s,
        obstacle_shape: coal.CollisionGeometry,
        otf: coal.Transform3s,
        J: np.ndarray,
        origin: np.ndarray,
    ) -> Distance:
        """One pair's distance [m], normal, witness points (world) and gradient.

        ``J`` (6, nv) and ``origin`` (3,): the frame's, C-ordered float arrays.
        """
        result = coal.DistanceResult()
        d = coal.distance(shape, tf, obstacle_shape, otf, self._request, result)
        p_robot = np.array(result.getNearestPoint1())  # (copies: coal's own)
        p_obs = np.array(result.getNearestPoint2())
        n = -result.normal  # a new array (result.normal is a view)
        norm = math.sqrt(n.dot(n))  # np.linalg.norm's formula for a vector
        if norm < 1e-12:  # degenerate: fall back on the witness points
            n = p_robot - p_obs
            norm = max(math.sqrt(n.dot(n)), 1e-12)
        n = n / norm
        J_point = np.empty((3, J.shape[1]))
        _point_jacobian_rows(J, p_robot, origin, J_point)
        gradient = J_point.T @ n
        for a in (n, p_robot, p_obs, gradient):
            a.setflags(write=False)
        return Distance(float(d), n, p_robot, p_obs, gradient, b, o)


def point_jacobian(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    r"""Linear Jacobian of a point fixed on a frame, shape (3, nv), C order.

    :math:`J_p = J_v - [r]_\times J_\omega` (:math:`v_p = v + \omega \times r`),
    with ``J`` the frame's (6, nv) LOCAL_WORLD_ALIGNED Jacobian and ``r`` the
    point minus the frame origin [m] (world axes): the floats of
    ``J[:3] - np.cross(r, J[3:].T).T``, in one compiled call.
    """
    return _point_jacobian(J, np.asarray(r, dtype=float), _ORIGIN)


def _point_jacobian(J: np.ndarray, p: np.ndarray, o: np.ndarray) -> np.ndarray:
    """:func:`point_jacobian` of ``r = p - o`` [m] (the kernel's subtraction)."""
    J = np.ascontiguousarray(J, dtype=float)
    out = np.empty((3, J.shape[1]))
    point_jacobian_rows(J, np.ascontiguousarray(p), np.ascontiguousarray(o), out)
    return out


_ORIGIN = np.zeros(3)
_ORIGIN.setflags(write=False)
# the kernel without type dispatch: _pair passes C float64 arrays by construction
_point_jacobian_rows = entry_point(point_jacobian_rows)
