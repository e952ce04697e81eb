"""LiveView: watch a run in a meshcat browser window while it happens (opt-in).

A live view needs meshcat's zmq/web server: ``LiveView`` starts one as a
subprocess (or connects to a running ``meshcat-server`` through ``zmq_url``)
and terminates the one it started on :meth:`LiveView.close` or at the end of a
``with`` block. The recorded playback (:func:`write_playback_html`) needs no
server at all.
"""

from __future__ import annotations

import contextlib
import io
import logging
import time
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from wbc.visualization.meshcat_player import (
    MeshcatPlayer,
    ObstacleLike,
    Run,
    log_targets,
    run_arrays,
)

if TYPE_CHECKING:
    from wbc.model.robot import MobileManipulator

logger = logging.getLogger(__name__)


class LiveView:
    """A meshcat window showing the robot live; one :meth:`update` per tick.

    Args:
        robot: The robot to show.
        obstacles: Static obstacles (:class:`ObstacleShape` or
            ``(coal shape, pin.SE3)``).
        zmq_url: URL of a running meshcat server (``meshcat-server``); if None
            a server subprocess is started and owned by this view.
        open_browser: Open the viewer's URL in the default web browser.
        background: Background (top, bottom) RGB in [0, 1], or None.
        show_grid: Show the ground grid.

    Example:
        >>> with LiveView(robot, open_browser=True) as view:  # doctest: +SKIP
        ...     for q in trajectory:
        ...         view.update(q)
    """

    def __init__(
        self,
        robot: MobileManipulator,
        obstacles: Sequence[ObstacleLike] = (),
        zmq_url: str | None = None,
        open_browser: bool = False,
        background: tuple[Sequence[float], Sequence[float]] | None = None,
        show_grid: bool = True,
    ) -> None:
        from wbc.visualization.static_scene import import_meshcat

        meshcat = import_meshcat()
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL
            self.visualizer: Any = meshcat.Visualizer(zmq_url=zmq_url)
        self._server = getattr(self.visualizer.window, "server_proc", None)
        self.url: str = self.visualizer.url()
        logger.info("meshcat live view at %s", self.url)
        try:
            self.player = MeshcatPlayer(
                robot,
                visualizer=self.visualizer,
                obstacles=obstacles,
                background=background,
                show_grid=show_grid,
            )
        except BaseException:
            self.close()
            raise
        if open_browser:
            self.visualizer.open()

    @property
    def server_pid(self) -> int | None:
        """Process id of the meshcat server this view started (None if external)."""
        return None if self._server is None else int(self._server.pid)

    def update(
        self,
        q: npt.ArrayLike,
        targets: Mapping[str, npt.ArrayLike] | None = None,
        forces: Mapping[str, tuple[npt.ArrayLike, npt.ArrayLike]] | None = None,
        force_scale: float = 0.01,
    ) -> None:
        """Show the robot at q.

        Each geometry costs one round trip to the server (about 0.1 ms), so
        call this at display rate (about 30 times per simulated second), not
        at every 1 kHz control tick.

        Args:
            q: Configuration, shape (nq,).
            targets: Target positions [m] by name, each (3,).
            forces: ``(point [m], force [N])`` by name, world frame, each (3,).
            force_scale: Arrow length per newton [m/N].
        """
        self.player.display(q, targets=targets, forces=forces, force_scale=force_scale)

    def replay(self, run: Run, speed: float = 1.0, fps: float = 30.0) -> None:
        """Stream a recorded run to the window at ``speed`` times real time.

        Args:
            run: A :class:`~wbc.simulation.log.SimulationLog` or ``(times, qs)``.
            speed: Playback speed relative to real time [] (inf: no waiting).
            fps: Frames sent per second of run time [1/s].
        """
        times, qs = run_arrays(run)
        targets = {} if isinstance(run, tuple) else log_targets(run)
        samples, frames = MeshcatPlayer.frame_samples(times, fps)
        start = time.monotonic()
        for frame, i in zip(frames, samples, strict=True):
            wait = frame / fps / speed - (time.monotonic() - start)
            if np.isfinite(wait) and wait > 0.0:
                time.sleep(wait)
            self.update(
                qs[i],
                targets={
                    name: track if track.ndim == 1 else track[i]
                    for name, track in targets.items()
                    if np.all(np.isfinite(track if track.ndim == 1 else track[i]))
                },
            )

    def close(self) -> None:
        """Terminate the server this view started and close the socket."""
        window = getattr(self.visualizer, "window", None)
        socket = getattr(window, "zmq_socket", None)
        if socket is not None:
            socket.close(linger=0)
        if self._server is not None and self._server.poll() is None:
            self._server.terminate()
            try:
                self._server.wait(timeout=5.0)
            except Exception:  # noqa: BLE001 - a stuck server is killed
                self._server.kill()
                self._server.wait()
        if self._server is not None:
            for stream in (self._server.stdout, self._server.stderr):
                if stream is not None:
                    stream.close()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


def play_live(
    robot: MobileManipulator,
    run: Run,
    obstacles: Sequence[ObstacleLike] = (),
    speed: float = 1.0,
    open_browser: bool = True,
    zmq_url: str | None = None,
) -> LiveView:
    """Open a live view and stream a recorded run to it.

    The view stays open (the browser keeps showing the last frame) until the
    caller closes it: ``play_live(...).close()``. With ``open_browser`` the
    call blocks until the page has connected, so that it sees the whole run.

    Args:
        robot: The robot.
        run: A :class:`~wbc.simulation.log.SimulationLog` or ``(times, qs)``.
        obstacles: Static obstacles.
        speed: Playback speed relative to real time [].
        open_browser: Open the viewer in the default web browser.
        zmq_url: URL of a running meshcat server, or None to start one.

    Returns:
        The open :class:`LiveView`.
    """
    view = LiveView(
        robot, obstacles=obstacles, zmq_url=zmq_url, open_browser=open_browser
    )
    try:
        if open_browser:
            view.visualizer.wait()  # until the page has connected
        view.replay(run, speed=speed)
    except BaseException:
        view.close()
        raise
    return view
