r"""MeshcatPlayer: the robot, its targets, obstacles and contact forces in meshcat.

One scene layout serves both the live view and the recorded playback::

    /meshcat/wbc/robot/<geometry>            pose oMg(q) of each visual geometry
    /meshcat/wbc/robot/<geometry>/scaled     its mesh scale (static)
    /meshcat/wbc/robot/<geometry>/scaled/shape   the mesh or primitive
    /meshcat/wbc/targets/<name>              target position (sphere)
    /meshcat/wbc/obstacles/<name>            static obstacle
    /meshcat/wbc/forces/<name>               force arrow: at the point, z along f,
                                             z scaled to scale * |f|
    /meshcat/wbc/platform_path               platform path on the ground

Only the group nodes (never the shapes) move, so an animation keeps working
whatever order the browser loads meshes in. meshcat and pinocchio's meshcat
loader are imported inside the functions: ``import wbc`` stays headless.

:func:`write_playback_html` is the one-call entry point: it builds the scene on
a :class:`~wbc.visualization.static_scene.StaticScene` (no server process at
all), records an animation subsampled to ``fps`` and writes one HTML file that
needs neither a server nor the network.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc.exceptions import VisualizationError, WbcWarning
from wbc.visualization.scene_items import (
    FORCE_COLOR,
    ForceArrow,
    ObstacleShape,
    as_obstacle_shape,
    surface_plate,
)

if TYPE_CHECKING:
    from wbc.model.robot import MobileManipulator
    from wbc.simulation.log import SimulationLog

Run = Union["SimulationLog", tuple[npt.ArrayLike, npt.ArrayLike]]
# ObstacleShape, (coal shape, pin.SE3), or any object with kind, size, placement()
ObstacleLike = Union[ObstacleShape, tuple[Any, pin.SE3], Any]  # noqa: UP007

ROOT = "wbc"
TARGET_RADIUS = 0.03  # [m]
ARROW_SHAFT_RADIUS = 0.008  # [m]
ARROW_HEAD_RADIUS = 0.02  # [m]
ARROW_HEAD_FRACTION = 0.2  # head length / arrow length
FOLLOW_EXTENT = 2.0  # [m] platform paths longer than this: the camera follows
_MIN_ARROW_SCALE = 1e-6  # arrow z scale for a zero force (three.js dislikes 0)
_TARGET_COLORS = (
    (0.12, 0.47, 0.71, 1.0),
    (0.17, 0.63, 0.17, 1.0),
    (0.58, 0.40, 0.74, 1.0),
    (0.84, 0.15, 0.16, 1.0),
    (0.55, 0.34, 0.29, 1.0),
)
_PATH_COLOR = (0.1, 0.3, 0.8, 1.0)
_R_Y_TO_Z = np.array(  # three.js cylinders lie along y; ours along z
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0, 0, 0, 1.0]]
)


def _node_key(name: str, taken: set[str]) -> str:
    key = re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "geometry"
    base, k = key, 1
    while key in taken:
        key, k = f"{base}_{k}", k + 1
    taken.add(key)
    return key


def _material(color: Sequence[float]) -> Any:
    import meshcat.geometry as mg

    rgba = [float(c) for c in color]
    material = mg.MeshPhongMaterial(
        color=int(rgba[0] * 255) * 65536 + int(rgba[1] * 255) * 256 + int(rgba[2] * 255)
    )
    if rgba[3] < 1.0:
        material.transparent = True
        material.opacity = rgba[3]
    return material


def _translation(p: npt.ArrayLike) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = np.asarray(p, dtype=float)
    return T


def _arrow_frame(point: np.ndarray, force: np.ndarray, scale: float) -> tuple:
    r"""Position, quaternion (x, y, z, w) and scale of a force arrow node.

    The node sits at the point, its z axis along :math:`f/|f|`, its z scaled to
    the arrow length :math:`\ell = s\,|f|` [m].
    """
    force = np.where(np.isfinite(force), force, 0.0)
    norm = float(np.linalg.norm(force))
    if norm < 1e-12 or not np.all(np.isfinite(point)):
        return (
            np.zeros(3) if not np.all(np.isfinite(point)) else point,
            np.array([0.0, 0.0, 0.0, 1.0]),
            np.array([1.0, 1.0, _MIN_ARROW_SCALE]),
        )
    rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), force / norm)
    length = max(scale * norm, _MIN_ARROW_SCALE)
    return point, rotation.coeffs().copy(), np.array([1.0, 1.0, length])


def _compose(
    position: np.ndarray, quaternion: np.ndarray, scale: np.ndarray
) -> np.ndarray:
    T = np.eye(4)
    x, y, z, w = quaternion
    T[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix() @ np.diag(scale)
    T[:3, 3] = position
    return T


def run_arrays(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """Sample times [s] (T,) and configurations (T, nq) of a log or a pair."""
    if isinstance(run, tuple):
        times, qs = run
        return np.asarray(times, dtype=float).reshape(-1), np.asarray(qs, dtype=float)
    return run.array("t").astype(float).reshape(-1), run.array("q").astype(float)


class MeshcatPlayer:
    """A robot and its surroundings in a meshcat scene; shows a q or records a run.

    Args:
        robot: The robot; its ``visual_model`` (meshes from URDF files and coal
            primitives) is drawn.
        visualizer: A ``meshcat.Visualizer``; by default one on a
            :class:`~wbc.visualization.static_scene.StaticScene` (no server).
        obstacles: Static obstacles, as :class:`ObstacleShape` or
            ``(coal shape, pin.SE3)`` pairs.
        background: Background (top, bottom) RGB colours in [0, 1]; meshcat's
            default if None.
        show_grid: Show meshcat's ground grid.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        visualizer: Any = None,
        obstacles: Sequence[ObstacleLike] = (),
        background: tuple[Sequence[float], Sequence[float]] | None = None,
        show_grid: bool = True,
    ) -> None:
        from wbc.visualization.static_scene import StaticScene, import_meshcat

        meshcat = import_meshcat()

        self.robot = robot
        self.visualizer = (
            meshcat.Visualizer(window=StaticScene())
            if visualizer is None
            else visualizer
        )
        self._data = robot.model.createData()
        self._geometry = robot.visual_model
        self._geometry_data = (
            pin.GeometryData(self._geometry) if self._geometry is not None else None
        )
        self._geometry_nodes: list[str] = []
        self._targets: dict[str, str] = {}
        self._forces: dict[str, str] = {}
        self._obstacle_keys: set[str] = set()
        self._load_robot()
        for obstacle in obstacles:
            self.add_obstacle(obstacle)
        if background is not None:
            top, bottom = background
            self.visualizer["/Background"].set_property("top_color", [*map(float, top)])
            self.visualizer["/Background"].set_property(
                "bottom_color", [*map(float, bottom)]
            )
        if not show_grid:
            self.visualizer["/Grid"].set_property("visible", False)

    # ------------------------------------------------------------ scene
    def _load_robot(self) -> None:
        if self._geometry is None or self._geometry.ngeoms == 0:
            warnings.warn(
                f"robot {self.robot.name!r} has no visual model: only targets, "
                "obstacles and forces are drawn",
                WbcWarning,
                stacklevel=3,
            )
            return
        from pinocchio.visualize import MeshcatVisualizer

        taken: set[str] = set()
        shape_paths: dict[str, str] = {}
        for geometry_object in self._geometry.geometryObjects:
            node = f"{ROOT}/robot/{_node_key(geometry_object.name, taken)}"
            self._geometry_nodes.append(node)
            shape_paths[geometry_object.name] = f"{node}/scaled/shape"

        class _Loader(MeshcatVisualizer):  # type: ignore[misc]
            """Pinocchio's loader (meshes, textures, primitives) at our paths."""

            def getViewerNodeName(
                self, geometry_object: Any, geometry_type: Any
            ) -> str:  # noqa: N802
                return shape_paths[geometry_object.name]

        loader = _Loader(self.robot.model, visual_model=self._geometry)
        loader.initViewer(viewer=self.visualizer)
        loader.viewerRootNodeName = f"{ROOT}/robot"
        loader.viewerVisualGroupName = f"{ROOT}/robot"
        for node, geometry_object in zip(
            self._geometry_nodes, self._geometry.geometryObjects, strict=True
        ):
            loader.loadViewerGeometryObject(geometry_object, pin.GeometryType.VISUAL)
            scale = np.asarray(geometry_object.meshScale, dtype=float)
            if not np.allclose(scale, 1.0):
                self.visualizer[f"{node}/scaled"].set_transform(np.diag([*scale, 1.0]))
        self.display(self.robot.neutral())

    def add_obstacle(self, obstacle: ObstacleLike, index: int | None = None) -> str:
        """Draw a static obstacle; returns its node path.

        Args:
            obstacle: An :class:`ObstacleShape`, a ``(coal shape, pin.SE3)`` pair,
                or an object with ``kind``, ``size`` and ``placement()`` (such as
                :class:`wbc.simulation.environment.Obstacle`).
            index: Used for the default name ``obstacle_<index>`` (default: the
                number of obstacles drawn so far).
        """
        import meshcat.geometry as mg

        index = len(self._obstacle_keys) if index is None else index
        obstacle = as_obstacle_shape(obstacle, index)
        node = f"{ROOT}/obstacles/{_node_key(obstacle.name, self._obstacle_keys)}"
        material = _material(obstacle.color)
        shape_node = self.visualizer[f"{node}/shape"]
        if obstacle.kind == "box":
            shape_node.set_object(mg.Box(list(obstacle.size)), material)
        elif obstacle.kind == "sphere":
            shape_node.set_object(mg.Sphere(obstacle.size[0]), material)
        else:
            radius, length = obstacle.size
            shape_node.set_object(mg.Cylinder(length, radius), material)
            shape_node.set_transform(_R_Y_TO_Z)
        self.visualizer[node].set_transform(obstacle.pose.homogeneous)
        return node

    def _target_node(self, name: str) -> str:
        if name not in self._targets:
            import meshcat.geometry as mg

            node = f"{ROOT}/targets/{_node_key(name, set(self._targets.values()))}"
            color = _TARGET_COLORS[len(self._targets) % len(_TARGET_COLORS)]
            self.visualizer[f"{node}/shape"].set_object(
                mg.Sphere(TARGET_RADIUS), _material(color)
            )
            self._targets[name] = node
        return self._targets[name]

    def _force_node(self, name: str, color: Sequence[float]) -> str:
        if name not in self._forces:
            import meshcat.geometry as mg

            node = f"{ROOT}/forces/{_node_key(name, set(self._forces.values()))}"
            material = _material(color)
            shaft = 1.0 - ARROW_HEAD_FRACTION
            self.visualizer[f"{node}/shaft"].set_object(
                mg.Cylinder(shaft, ARROW_SHAFT_RADIUS), material
            )
            self.visualizer[f"{node}/shaft"].set_transform(
                _translation([0.0, 0.0, shaft / 2]) @ _R_Y_TO_Z
            )
            self.visualizer[f"{node}/head"].set_object(
                mg.Cylinder(
                    ARROW_HEAD_FRACTION, radiusTop=0.0, radiusBottom=ARROW_HEAD_RADIUS
                ),
                material,
            )
            self.visualizer[f"{node}/head"].set_transform(
                _translation([0.0, 0.0, shaft + ARROW_HEAD_FRACTION / 2]) @ _R_Y_TO_Z
            )
            self._forces[name] = node
        return self._forces[name]

    def add_platform_path(self, qs: npt.ArrayLike, height: float = 0.005) -> None:
        """Draw the platform's path on the ground as a line.

        Args:
            qs: Configurations, shape (T, nq).
            height: Height of the line above the ground [m].
        """
        import meshcat.geometry as mg

        xy = np.array([self.robot.platform_pose(q)[:2] for q in np.asarray(qs)])
        if len(xy) < 2:
            return
        points = np.column_stack([xy, np.full(len(xy), height)]).T.astype(np.float32)
        self.visualizer[f"{ROOT}/platform_path"].set_object(
            mg.Line(
                mg.PointsGeometry(points),
                mg.LineBasicMaterial(color=_material(_PATH_COLOR).color, linewidth=2),
            )
        )

    def set_camera(self, center: npt.ArrayLike, distance: float = 3.0) -> None:
        """Orbit the camera around a point, looking from the front-right, above.

        meshcat 0.3's orbit controls always aim at the viewer's origin, so the
        whole scene (robot, grid, axes) is shifted by ``-center`` instead of
        moving the camera: the view is the same, and the user orbits around
        ``center``.

        Args:
            center: Point the camera looks at, world frame [m].
            distance: Distance from the camera to the point [m].
        """
        shift = _translation(-np.asarray(center, dtype=float))
        self.visualizer[ROOT].set_transform(shift)
        self.visualizer["/Grid"].set_transform(shift)  # composes with its own tilt
        self.visualizer["/Axes"].set_transform(shift)
        # camera position in the y-up frame of three.js: (x, z, -y) of the world
        direction = np.array([0.62, 0.42, 0.66])  # from front-right, 25 deg above
        self.visualizer["/Cameras/default/rotated/<object>"].set_property(
            "position", (distance * direction / np.linalg.norm(direction)).tolist()
        )

    # ------------------------------------------------------------ show one q
    def geometry_placements(self, q: np.ndarray) -> list[np.ndarray]:
        """World placement oMg of every visual geometry at q, each (4, 4)."""
        if self._geometry is None or self._geometry_data is None:
            return []
        pin.forwardKinematics(self.robot.model, self._data, q)
        pin.updateGeometryPlacements(
            self.robot.model, self._data, self._geometry, self._geometry_data
        )
        return [
            self._geometry_data.oMg[i].homogeneous for i in range(self._geometry.ngeoms)
        ]

    def display(
        self,
        q: npt.ArrayLike,
        targets: Mapping[str, npt.ArrayLike] | None = None,
        forces: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]] | None = None,
        force_scale: float = 0.01,
    ) -> None:
        """Show the robot at q, with targets and forces (one tick of a live view).

        Args:
            q: Configuration, shape (nq,).
            targets: Target positions [m] by name, each (3,).
            forces: ``(point [m], force [N])`` by name, world frame, each (3,).
            force_scale: Arrow length per newton [m/N].
        """
        q = np.asarray(q, dtype=float)
        for node, T in zip(
            self._geometry_nodes, self.geometry_placements(q), strict=True
        ):
            self.visualizer[node].set_transform(T)
        for name, position in (targets or {}).items():
            self.visualizer[self._target_node(name)].set_transform(
                _translation(position)
            )
        for name, (point, force) in (forces or {}).items():
            node = self._force_node(name, FORCE_COLOR)
            frame = _arrow_frame(
                np.asarray(point, float), np.asarray(force, float), force_scale
            )
            self.visualizer[node].set_transform(_compose(*frame))

    # ------------------------------------------------------------ record a run
    def animate(
        self,
        times: npt.ArrayLike,
        qs: npt.ArrayLike,
        targets: Mapping[str, npt.ArrayLike] | None = None,
        forces: Mapping[str, ForceArrow] | None = None,
        fps: float = 30.0,
        play: bool = True,
        repetitions: int = 1,
        follow_height: float | None = None,
    ) -> Any:
        r"""Record a run as a meshcat animation, subsampled to ``fps``.

        Frame k shows the last sample at or before :math:`t_0 + k/\mathrm{fps}`;
        the final sample is always the last frame.

        Args:
            times: Sample times [s], shape (T,), non-decreasing.
            qs: Configurations, shape (T, nq).
            targets: Target positions [m] by name, each (3,) (fixed) or (T, 3).
            forces: Force arrows by name, sampled like ``times``.
            fps: Frames per second of the playback [1/s].
            play: Start playing when the page opens.
            repetitions: Number of times the animation plays.
            follow_height: If given, the camera follows the platform, aiming
                this high above its origin [m] (the scene, grid and axes are
                shifted by :math:`-(x_p, y_p, h)` at every frame, see
                :meth:`set_camera`).

        Returns:
            The ``meshcat.animation.Animation`` (already sent to the visualizer).

        Raises:
            ValueError: for inconsistent shapes or a non-positive fps.
        """
        from meshcat.animation import Animation, AnimationClip, AnimationTrack

        times = np.asarray(times, dtype=float).reshape(-1)
        qs = np.asarray(qs, dtype=float)
        if qs.ndim != 2 or qs.shape != (len(times), self.robot.nq) or len(times) == 0:
            raise VisualizationError(
                f"need times (T,) and qs (T, {self.robot.nq}) with T >= 1, got "
                f"{times.shape} and {qs.shape}"
            )
        if not (np.isfinite(fps) and fps > 0.0):
            raise VisualizationError(f"fps must be > 0 [1/s], got {fps!r}")
        samples, frames = self.frame_samples(times, fps)
        animation = Animation(default_framerate=fps)
        frame_list = frames.tolist()

        def add_clip(node: str, tracks: dict[str, tuple[str, list]]) -> None:
            clip = AnimationClip(
                tracks={
                    name: AnimationTrack(name, jstype, list(frame_list), values)
                    for name, (jstype, values) in tracks.items()
                },
                fps=fps,
            )
            animation.clips[self.visualizer[node].path] = clip

        # robot
        placements = [self.geometry_placements(qs[i]) for i in samples]
        for g, node in enumerate(self._geometry_nodes):
            positions, quaternions = [], []
            for frame_placements in placements:
                T = frame_placements[g]
                positions.append(T[:3, 3].tolist())
                quaternions.append(pin.Quaternion(T[:3, :3]).coeffs().tolist())
            add_clip(
                node,
                {
                    "position": ("vector3", positions),
                    "quaternion": ("quaternion", quaternions),
                },
            )
        if self._geometry_nodes:
            for node, T in zip(self._geometry_nodes, placements[0], strict=True):
                self.visualizer[node].set_transform(T)
        # targets
        for name, value in (targets or {}).items():
            track = np.asarray(value, dtype=float)
            node = self._target_node(name)
            if track.shape == (3,):
                self.visualizer[node].set_transform(_translation(track))
                continue
            if track.shape != (len(times), 3):
                raise VisualizationError(
                    f"target {name!r} must have shape (3,) or ({len(times)}, 3), got "
                    f"{track.shape}"
                )
            finite = np.all(np.isfinite(track), axis=1)
            if not np.any(finite):
                continue
            track = np.where(finite[:, None], track, track[np.argmax(finite)])
            self.visualizer[node].set_transform(_translation(track[samples[0]]))
            add_clip(node, {"position": ("vector3", track[samples].tolist())})
        # forces
        for name, arrow in (forces or {}).items():
            if len(arrow.force) != len(times):
                raise VisualizationError(
                    f"force {name!r} has {len(arrow.force)} samples, the run "
                    f"{len(times)}"
                )
            node = self._force_node(name, arrow.color)
            points = (
                arrow.point
                if arrow.point is not None
                else self._frame_positions(qs, samples, arrow.frame)
            )
            positions, quaternions, scales = [], [], []
            for k, i in enumerate(samples):
                point = points[i] if arrow.point is not None else points[k]
                p, quat, s = _arrow_frame(point, arrow.force[i], arrow.scale)
                positions.append(p.tolist())
                quaternions.append(quat.tolist())
                scales.append(s.tolist())
            self.visualizer[node].set_transform(
                _compose(
                    np.array(positions[0]),
                    np.array(quaternions[0]),
                    np.array(scales[0]),
                )
            )
            add_clip(
                node,
                {
                    "position": ("vector3", positions),
                    "quaternion": ("quaternion", quaternions),
                    "scale": ("vector3", scales),
                },
            )
        # camera following the platform
        if follow_height is not None:
            shift = [
                [-x, -y, -float(follow_height)]
                for x, y, _ in (self.robot.platform_pose(qs[i]) for i in samples)
            ]
            for node in (ROOT, "/Grid", "/Axes"):
                self.visualizer[node].set_transform(_translation(shift[0]))
                add_clip(node, {"position": ("vector3", shift)})
        self.visualizer.set_animation(animation, play=play, repetitions=repetitions)
        return animation

    @staticmethod
    def frame_samples(times: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
        """Sample index and frame number of each animation frame.

        Args:
            times: Sample times [s], shape (T,).
            fps: Frames per second [1/s].

        Returns:
            ``(samples, frames)``: the sample shown at each frame (the last one
            at or before the frame's time) and the frame times in frames (the
            last one fractional if the run does not end on a frame).
        """
        duration = float(times[-1] - times[0])
        n = int(math.floor(duration * fps + 1e-9)) + 1
        frames = np.arange(n, dtype=float)
        samples = (
            np.searchsorted(times, times[0] + frames / fps + 1e-9, side="right") - 1
        )
        samples = np.clip(samples, 0, len(times) - 1)
        if duration * fps - frames[-1] > 1e-6:
            frames = np.append(frames, duration * fps)
            samples = np.append(samples, len(times) - 1)
        else:
            samples[-1] = len(times) - 1
        return samples, frames

    def _frame_positions(
        self, qs: np.ndarray, samples: np.ndarray, frame: str | None
    ) -> np.ndarray:
        fid = self.robot.frame_id(str(frame))
        out = np.empty((len(samples), 3))
        for k, i in enumerate(samples):
            pin.framesForwardKinematics(self.robot.model, self._data, qs[i])
            out[k] = self._data.oMf[fid].translation
        return out

    # ------------------------------------------------------------ output
    def static_html(self) -> str:
        """The scene (with its animation) as one self-contained HTML page."""
        return str(self.visualizer.static_html())

    def save_html(self, path: str | Path) -> Path:
        """Write :meth:`static_html` to ``path`` (parents created); returns it."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.static_html(), encoding="utf-8")
        return path


def log_targets(log: SimulationLog) -> dict[str, np.ndarray]:
    """Target tracks [m] by name from the log's ``target/<name>`` keys, (T, 3)."""
    return {
        key.split("/", 1)[1]: log.array(key)
        for key in log.keys()
        if key.startswith("target/")
    }


def log_forces(log: SimulationLog) -> dict[str, ForceArrow]:
    """The log's ``contact_force`` as an arrow, if its point is known.

    The point comes from the ``contact_point`` key (T, 3) [m] or else from the
    frame named by ``log.metadata["contact_frame"]``; without either the arrow
    is skipped with a :class:`~wbc.exceptions.WbcWarning`.
    """
    if "contact_force" not in log:
        return {}
    force = log.array("contact_force").astype(float)
    if "contact_point" in log:
        return {"contact_force": ForceArrow(force, point=log.array("contact_point"))}
    frame = log.metadata.get("contact_frame")
    if frame:
        return {"contact_force": ForceArrow(force, frame=str(frame))}
    warnings.warn(
        "the log has contact_force but neither contact_point nor "
        "metadata['contact_frame']: the force arrow is not drawn",
        WbcWarning,
        stacklevel=3,
    )
    return {}


def environment_shapes(environment: Any) -> list[ObstacleShape]:
    """An environment's obstacles and contact planes (as plates), or [] for None."""
    if environment is None:
        return []
    shapes = [
        as_obstacle_shape(o, k)
        for k, o in enumerate(getattr(environment, "obstacles", ()))
    ]
    return shapes + [surface_plate(s) for s in getattr(environment, "surfaces", ())]


def write_playback_html(
    robot: MobileManipulator,
    run: Run,
    path: str | Path,
    targets: Mapping[str, npt.ArrayLike] | None = None,
    obstacles: Sequence[ObstacleLike] | None = None,
    forces: Mapping[str, ForceArrow] | None = None,
    fps: float = 30.0,
    background: tuple[Sequence[float], Sequence[float]] | None = None,
    show_grid: bool = True,
    show_path: bool = True,
    environment: Any = None,
    camera: str = "auto",
) -> Path:
    """Write a self-contained HTML file that plays a run back in a browser.

    The page holds meshcat's viewer, the robot's meshes and primitives, the
    targets (spheres), obstacles, contact-force arrows and the platform path,
    and an animation of the run at ``fps``; it opens from disk with no server
    and no network. No meshcat server process is started.

    Args:
        robot: The simulated robot.
        run: A :class:`~wbc.simulation.log.SimulationLog` (keys ``t``, ``q``;
            ``target/<name>``, ``contact_force`` with ``contact_point`` or
            ``metadata["contact_frame"]`` are drawn if present), or a pair
            ``(times [s] (T,), qs (T, nq))``.
        path: Output file (``.html``); parent directories are created.
        targets: Target positions [m] by name, (3,) or (T, 3); default: the
            log's ``target/<name>`` keys.
        obstacles: Static obstacles (:class:`ObstacleShape` or
            ``(coal shape, pin.SE3)``).
        forces: Force arrows by name; default: the log's contact force.
        fps: Playback frame rate [1/s].
        background: Background (top, bottom) RGB in [0, 1]; meshcat's default
            if None.
        show_grid: Show the ground grid.
        show_path: Draw the platform path on the ground.
        environment: A :class:`wbc.simulation.environment.Environment` (or any
            object with ``obstacles`` and ``surfaces``): its obstacles are drawn
            and its contact planes as thin plates.
        camera: ``"overview"`` (fixed, the whole platform path in view),
            ``"follow"`` (moves with the platform) or ``"auto"`` (follow when
            the path spans more than ``FOLLOW_EXTENT``).

    Returns:
        The path written.
    """
    times, qs = run_arrays(run)
    if not isinstance(run, tuple):
        targets = log_targets(run) if targets is None else targets
        forces = log_forces(run) if forces is None else forces
    shapes = [*(obstacles or ()), *environment_shapes(environment)]
    player = MeshcatPlayer(
        robot, obstacles=shapes, background=background, show_grid=show_grid
    )
    if len(qs) and show_path:
        player.add_platform_path(qs)
    xy = (
        np.array([robot.platform_pose(q)[:2] for q in qs])
        if len(qs)
        else np.zeros((1, 2))
    )
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    extent = float(np.max(hi - lo))
    tops = [T[2, 3] for T in player.geometry_placements(qs[0])] if len(qs) else []
    height = max([*tops, 0.5])  # [m] highest geometry origin at the start
    if camera not in ("auto", "overview", "follow"):
        raise VisualizationError(
            f"camera must be auto, overview or follow, got {camera!r}"
        )
    follow = camera == "follow" or (camera == "auto" and extent > FOLLOW_EXTENT)
    if follow:
        player.set_camera([*xy[0], 0.5 * height], distance=1.3 * height + 0.8)
    else:
        player.set_camera(
            [*(lo + hi) / 2, 0.5 * height], distance=1.3 * height + 0.9 * extent + 0.3
        )
    player.animate(
        times,
        qs,
        targets=targets,
        forces=forces,
        fps=fps,
        follow_height=0.5 * height if follow else None,
    )
    return player.save_html(path)
