r"""Figures of a run (and of several controllers' runs) from their logs.

Each ``*_figure`` function returns a ``matplotlib.figure.Figure`` (no pyplot,
no global state, no display: the Agg renderer writes the PNG), so tests can read
the plotted data back; :func:`plot_run` and :func:`plot_comparison` write them
as PNG files. matplotlib is imported inside the functions only.

What is drawn, per run:

- ``task_errors.png``: each ``task_error/<name>`` over time, mode switches
  marked;
- ``alpha_s.png``: the redundancy scaling :math:`\alpha_s \in [0, 1]` (§IV.B)
  and the motor saturation :math:`\max_i |\dot q_{mot,i}| / \dot q_{max,i}`;
- ``modes_constraints.png``: the active mode as coloured bands and each
  constraint's active intervals;
- ``motor_limits.png``: each motor's :math:`|\dot q_{mot,i}|/\dot q_{max,i}`
  and :math:`|\Gamma_i|/\Gamma_{max,i}` against the limit 1;
- ``platform_path.png``: the platform path seen from above, with heading
  arrows, targets and obstacle footprints.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wbc.exceptions import VisualizationError

if TYPE_CHECKING:
    from wbc.model.robot import MobileManipulator
    from wbc.simulation.log import SimulationLog

DPI = 110  # [dots per inch] of the PNG files
HEADING_ARROWS = 12  # heading arrows along a platform path
_WIDE = (9.0, 4.0)  # [inch]
_TALL = (9.0, 6.0)  # [inch]


def _figure(size: tuple[float, float]) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=size, layout="constrained")


def _times(log: SimulationLog) -> np.ndarray:
    return np.asarray(log.array("t"), dtype=float).reshape(-1)


def _task_names(log: SimulationLog) -> list[str]:
    return [k.split("/", 1)[1] for k in log.keys() if k.startswith("task_error/")]


def _mark_events(ax: Any, log: SimulationLog) -> None:
    for t, _, to_mode, _ in log.events:
        ax.axvline(t, color="0.5", linestyle="--", linewidth=0.8)
        ax.annotate(
            to_mode,
            (t, 1.0),
            xycoords=("data", "axes fraction"),
            rotation=90,
            va="top",
            ha="right",
            fontsize=7,
            color="0.35",
        )


def segments(values: Sequence[Any]) -> list[tuple[int, int, Any]]:
    """Runs of equal consecutive values: ``(first index, end index, value)``.

    The end index is exclusive, so ``values[first:end]`` are all ``value``.
    """
    out: list[tuple[int, int, Any]] = []
    start = 0
    for i in range(1, len(values) + 1):
        if i == len(values) or values[i] != values[start]:
            out.append((start, i, values[start]))
            start = i
    return out


def _span(t: np.ndarray, first: int, end: int) -> tuple[float, float]:
    """Time interval [s] covered by samples first..end-1 (each lasts one step)."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    t_end = t[end] if end < len(t) else t[-1] + dt
    return float(t[first]), float(t_end)


# ------------------------------------------------------------ normalised motors
def normalised_motor_rates(log: SimulationLog, robot: MobileManipulator) -> np.ndarray:
    r"""Each motor's :math:`|\dot q_{mot,i}| / \dot q_{max,i}`, shape (T, n_motors).

    Uses the log's ``motor_rate`` [rad/s or m/s]; without it, the rates are
    rebuilt as :math:`M^T S(q) u` from ``q`` and ``u``.
    """
    if "motor_rate" in log:
        rate = np.asarray(log.array("motor_rate"), dtype=float)
    else:
        rate = np.array(
            [
                robot.motor_rate_map(q) @ u
                for q, u in zip(log.array("q"), log.array("u"), strict=True)
            ]
        )
    return np.abs(rate) / robot.motor_velocity_limit


def normalised_motor_torques(
    log: SimulationLog, robot: MobileManipulator
) -> np.ndarray | None:
    r"""Each motor's :math:`|\Gamma_i| / \Gamma_{max,i}`, (T, n_motors), or None.

    None when the run was at velocity level (no ``motor_torque`` key).
    """
    if "motor_torque" not in log:
        return None
    torque = np.asarray(log.array("motor_torque"), dtype=float)
    return np.abs(torque) / robot.motor_torque_limit


def saturation(log: SimulationLog, robot: MobileManipulator) -> np.ndarray:
    """Worst motor usage per tick: max over motors of rate (or torque) / limit, (T,)."""
    usage = normalised_motor_rates(log, robot)
    torques = normalised_motor_torques(log, robot)
    if torques is not None:
        usage = np.maximum(usage, torques)
    return np.max(usage, axis=1) if usage.shape[1] else np.zeros(len(usage))


# ------------------------------------------------------------ one run
def task_error_figure(log: SimulationLog) -> Any:
    """Each task's error norm over time (log scale when all positive)."""
    t = _times(log)
    fig = _figure(_WIDE)
    ax = fig.add_subplot()
    names = _task_names(log)
    positive = True
    for name in names:
        error = np.asarray(log.array(f"task_error/{name}"), dtype=float).reshape(
            len(t), -1
        )
        error = np.linalg.norm(error, axis=1) if error.shape[1] > 1 else error[:, 0]
        positive &= bool(np.all(error > 0.0))
        ax.plot(t, error, label=name)
    if names and positive:
        ax.set_yscale("log")
    if not names:
        ax.text(
            0.5,
            0.5,
            "no task_error/<name> in the log",
            ha="center",
            transform=ax.transAxes,
        )
    _mark_events(ax, log)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("task error [task unit]")
    ax.set_title("Task errors")
    if names:
        ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


def alpha_s_figure(log: SimulationLog, robot: MobileManipulator) -> Any:
    r"""Redundancy scaling :math:`\alpha_s` and motor saturation over time."""
    t = _times(log)
    fig = _figure(_TALL)
    ax_alpha, ax_sat = fig.subplots(2, 1, sharex=True)
    if "alpha_s" in log:
        alpha = np.asarray(log.array("alpha_s"), dtype=float).reshape(-1)
        ax_alpha.step(t, alpha, where="post", color="C0", label=r"$\alpha_s$")
        ax_alpha.fill_between(
            t,
            alpha,
            1.0,
            step="post",
            color="C0",
            alpha=0.15,
            label="redundancy scaled down",
        )
        ax_alpha.legend(fontsize=8, loc="lower left")
    else:
        ax_alpha.text(
            0.5, 0.5, "no alpha_s in the log", ha="center", transform=ax_alpha.transAxes
        )
    ax_alpha.set_ylim(-0.05, 1.05)
    ax_alpha.set_ylabel(r"$\alpha_s$ []")
    ax_alpha.set_title(r"Redundancy scaling $\alpha_s$ and motor saturation")
    ax_alpha.grid(True, alpha=0.3)
    sat = saturation(log, robot)
    ax_sat.plot(t, sat, color="C3", label="max motor usage (rate, torque) / limit")
    ax_sat.axhline(1.0, color="k", linestyle=":", linewidth=1.0, label="limit")
    ax_sat.set_ylabel("saturation []")
    ax_sat.set_xlabel("time [s]")
    ax_sat.legend(fontsize=8, loc="upper left")
    ax_sat.grid(True, alpha=0.3)
    _mark_events(ax_alpha, log)
    return fig


def mode_constraint_figure(log: SimulationLog) -> Any:
    """Active mode (coloured bands) and active constraints (bars) over time."""
    t = _times(log)
    fig = _figure(_TALL)
    ax_mode, ax_con = fig.subplots(
        2, 1, sharex=True, gridspec_kw={"height_ratios": [1, 2]}
    )
    modes = [str(m) for m in log.values("mode")] if "mode" in log else []
    colors: dict[str, str] = {}
    for first, end, mode in segments(modes):
        color = colors.setdefault(mode, f"C{len(colors) % 10}")
        start, stop = _span(t, first, end)
        ax_mode.axvspan(start, stop, color=color, alpha=0.35, linewidth=0)
        ax_mode.text(
            (start + stop) / 2,
            0.5,
            mode,
            ha="center",
            va="center",
            fontsize=8,
            clip_on=True,
        )
    ax_mode.set_yticks([])
    ax_mode.set_ylabel("mode")
    ax_mode.set_title("Active mode and active constraints")
    if not modes:
        ax_mode.text(
            0.5, 0.5, "no mode in the log", ha="center", transform=ax_mode.transAxes
        )
    active = (
        [tuple(a) for a in log.values("active_constraints")]
        if "active_constraints" in log
        else []
    )
    names = sorted({name for row in active for name in row})
    for row, name in enumerate(names):
        flags = [name in a for a in active]
        bars = [_span(t, first, end) for first, end, on in segments(flags) if on]
        ax_con.broken_barh(
            [(start, stop - start) for start, stop in bars],
            (row - 0.4, 0.8),
            color=f"C{row % 10}",
            label=name,
        )
    ax_con.set_yticks(range(len(names)), names, fontsize=8)
    ax_con.set_ylim(-0.6, max(len(names), 1) - 0.4)
    if not names:
        ax_con.text(
            0.5, 0.5, "no constraint active", ha="center", transform=ax_con.transAxes
        )
    ax_con.set_xlabel("time [s]")
    ax_con.grid(True, axis="x", alpha=0.3)
    if len(t):
        ax_con.set_xlim(t[0], _span(t, len(t) - 1, len(t))[1])
    return fig


def motor_limit_figure(log: SimulationLog, robot: MobileManipulator) -> Any:
    r"""Each motor's rate (and torque) as a fraction of its limit.

    The first axes hold one line per motor, :math:`|\dot q_{mot,i}|/\dot
    q_{max,i}` in the order of ``robot.motor_names``, then the limit line at
    1; the second (torque level only) the same for :math:`|\Gamma_i|`.
    """
    t = _times(log)
    torques = normalised_motor_torques(log, robot)
    fig = _figure(_TALL if torques is not None else _WIDE)
    axes = fig.subplots(2 if torques is not None else 1, 1, sharex=True, squeeze=False)
    rates = normalised_motor_rates(log, robot)
    panels = [(axes[0, 0], rates, "|rate| / rated speed []")]
    if torques is not None:
        panels.append((axes[1, 0], torques, "|torque| / rated torque []"))
    for ax, usage, label in panels:
        for i, name in enumerate(robot.motor_names):
            ax.plot(t, usage[:, i], label=name, linewidth=1.0)
        ax.axhline(1.0, color="k", linestyle=":", linewidth=1.2, label="limit")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title("Motors against their limits")
    axes[0, 0].legend(fontsize=7, ncol=2, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1, 0].set_xlabel("time [s]")
    return fig


def _path_and_heading(log: SimulationLog, robot: MobileManipulator) -> np.ndarray:
    return np.array([robot.platform_pose(q) for q in log.array("q")])  # (T, 3)


def _draw_obstacles(ax: Any, obstacles: Sequence[Any], environment: Any) -> None:
    """Footprints of obstacles and traces of vertical contact planes, from above."""
    from matplotlib.patches import Circle, Polygon

    from wbc.visualization.scene_items import as_obstacle_shape

    for surface in getattr(environment, "surfaces", ()) if environment else ():
        normal = np.asarray(surface.normal, dtype=float)
        if np.linalg.norm(normal[:2]) < 0.5 * np.linalg.norm(normal):
            continue  # a floor or a table top: nothing to see from above
        along = np.array([-normal[1], normal[0]]) / np.linalg.norm(normal[:2])
        ends = np.asarray(surface.point, dtype=float)[:2] + np.outer([-1.0, 1.0], along)
        ax.plot(ends[:, 0], ends[:, 1], color="0.3", linewidth=3, label=surface.name)
    shapes = [
        *obstacles,
        *(getattr(environment, "obstacles", ()) if environment else ()),
    ]
    for k, item in enumerate(shapes):
        obstacle = as_obstacle_shape(item, k)
        x, y = obstacle.pose.translation[:2]
        if obstacle.kind == "box":
            lx, ly = obstacle.size[0] / 2, obstacle.size[1] / 2
            corners = np.array([[-lx, -ly, 0], [lx, -ly, 0], [lx, ly, 0], [-lx, ly, 0]])
            xy = (corners @ obstacle.pose.rotation.T)[:, :2] + [x, y]
            ax.add_patch(Polygon(xy, color=obstacle.color[:3], alpha=0.5))
        else:
            ax.add_patch(
                Circle((x, y), obstacle.size[0], color=obstacle.color[:3], alpha=0.5)
            )


def platform_path_figure(
    log: SimulationLog,
    robot: MobileManipulator,
    obstacles: Sequence[Any] = (),
    environment: Any = None,
) -> Any:
    """Platform path (x, y) seen from above, with heading arrows and targets.

    Obstacles (any form :func:`~wbc.visualization.scene_items.as_obstacle_shape`
    takes, and an environment's) are drawn as footprints, vertical contact
    planes as thick lines.
    """
    pose = _path_and_heading(log, robot)
    fig = _figure((6.5, 6.0))
    ax = fig.add_subplot()
    _draw_obstacles(ax, obstacles, environment)
    ax.plot(pose[:, 0], pose[:, 1], color="C0", label="platform path")
    every = max(1, len(pose) // HEADING_ARROWS)
    marks = pose[::every]
    extent = float(np.ptp(pose[:, :2], axis=0).max()) if len(pose) else 0.0
    length = max(0.06 * extent, 0.05)  # [m] heading arrow length
    ax.quiver(
        marks[:, 0], marks[:, 1], length * np.cos(marks[:, 2]),
        length * np.sin(marks[:, 2]), angles="xy", scale_units="xy", scale=1.0,
        color="C0", width=0.004, label="heading",
    )  # fmt: skip
    ax.plot(*pose[0, :2], "o", color="C2", label="start")
    ax.plot(*pose[-1, :2], "s", color="C3", label="end")
    for k, key in enumerate(k for k in log.keys() if k.startswith("target/")):
        target = np.asarray(log.array(key), dtype=float).reshape(-1, 3)
        ax.plot(
            target[:, 0],
            target[:, 1],
            "x",
            color=f"C{(k + 4) % 10}",
            label=key.split("/", 1)[1],
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Platform path seen from above")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    return path


def plot_run(
    log: SimulationLog,
    robot: MobileManipulator,
    out_dir: str | Path,
    prefix: str = "",
    obstacles: Sequence[Any] = (),
    environment: Any = None,
) -> list[Path]:
    """Write the figures of one run as PNG files.

    Args:
        log: The run's log (keys ``t``, ``q``; ``u`` or ``motor_rate``; optional
            ``task_error/<name>``, ``alpha_s``, ``mode``, ``active_constraints``,
            ``motor_torque``, ``target/<name>``).
        robot: The simulated robot (motor limits, platform pose).
        out_dir: Output directory (created).
        prefix: File name prefix, e.g. ``"reach_qp_"``.
        obstacles: Obstacle footprints for the path figure.
        environment: Its obstacles and walls are drawn on the path figure.

    Returns:
        The PNG paths: ``task_errors``, ``alpha_s``, ``modes_constraints``,
        ``motor_limits``, ``platform_path`` (in that order).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = [
        ("task_errors", task_error_figure(log)),
        ("alpha_s", alpha_s_figure(log, robot)),
        ("modes_constraints", mode_constraint_figure(log)),
        ("motor_limits", motor_limit_figure(log, robot)),
        ("platform_path", platform_path_figure(log, robot, obstacles, environment)),
    ]
    return [_save(fig, out / f"{prefix}{name}.png") for name, fig in figures]


# ------------------------------------------------------------ several runs
def comparison_error_figure(logs: Mapping[str, SimulationLog]) -> Any:
    """One panel per task, one line per controller: the task error over time."""
    names = list(dict.fromkeys(n for log in logs.values() for n in _task_names(log)))
    fig = _figure((9.0, 2.2 + 2.0 * max(len(names), 1)))
    axes = fig.subplots(max(len(names), 1), 1, sharex=True, squeeze=False)[:, 0]
    for ax, name in zip(axes, names, strict=False):
        for k, (label, log) in enumerate(logs.items()):
            if f"task_error/{name}" not in log:
                continue
            error = np.asarray(log.array(f"task_error/{name}"), dtype=float)
            error = error.reshape(len(error), -1)
            error = np.linalg.norm(error, axis=1) if error.shape[1] > 1 else error[:, 0]
            ax.plot(_times(log), error, color=f"C{k % 10}", label=label)
            if np.all(error > 0.0):
                ax.set_yscale("log")
        ax.set_ylabel(f"{name} [task unit]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("Tracking error by controller")
    axes[-1].set_xlabel("time [s]")
    return fig


def comparison_alpha_s_figure(
    logs: Mapping[str, SimulationLog], robot: MobileManipulator
) -> Any:
    r""":math:`\alpha_s` and motor saturation over time, one line per controller."""
    fig = _figure(_TALL)
    ax_alpha, ax_sat = fig.subplots(2, 1, sharex=True)
    for k, (label, log) in enumerate(logs.items()):
        t = _times(log)
        if "alpha_s" in log:
            alpha = np.asarray(log.array("alpha_s"), dtype=float).reshape(-1)
            ax_alpha.step(t, alpha, where="post", color=f"C{k % 10}", label=label)
        ax_sat.plot(t, saturation(log, robot), color=f"C{k % 10}", label=label)
    ax_alpha.set_ylim(-0.05, 1.05)
    ax_alpha.set_ylabel(r"$\alpha_s$ []")
    ax_alpha.set_title(r"$\alpha_s$ and motor saturation by controller")
    ax_sat.axhline(1.0, color="k", linestyle=":", linewidth=1.0)
    ax_sat.set_ylabel("saturation []")
    ax_sat.set_xlabel("time [s]")
    for ax in (ax_alpha, ax_sat):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return fig


def comparison_path_figure(
    logs: Mapping[str, SimulationLog],
    robot: MobileManipulator,
    obstacles: Sequence[Any] = (),
    environment: Any = None,
) -> Any:
    """Platform paths seen from above, one per controller."""
    fig = _figure((6.5, 6.0))
    ax = fig.add_subplot()
    _draw_obstacles(ax, obstacles, environment)
    for k, (label, log) in enumerate(logs.items()):
        pose = _path_and_heading(log, robot)
        ax.plot(pose[:, 0], pose[:, 1], color=f"C{k % 10}", label=label)
        ax.plot(*pose[-1, :2], "s", color=f"C{k % 10}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Platform paths by controller (squares: end)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


def plot_comparison(
    logs: Mapping[str, SimulationLog],
    robot: MobileManipulator,
    out_dir: str | Path,
    prefix: str = "comparison_",
    obstacles: Sequence[Any] = (),
    environment: Any = None,
) -> list[Path]:
    """Write figures overlaying several controllers' runs of one scenario.

    Args:
        logs: Logs by controller label (the legend).
        robot: The robot all runs used.
        out_dir: Output directory (created).
        prefix: File name prefix.
        obstacles: Obstacle footprints for the path figure.
        environment: Its obstacles and walls are drawn on the path figure.

    Returns:
        The PNG paths: ``tracking_error``, ``alpha_s``, ``platform_path``.

    Raises:
        ValueError: if ``logs`` is empty.
    """
    if not logs:
        raise VisualizationError("plot_comparison needs at least one log, got none")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = [
        ("tracking_error", comparison_error_figure(logs)),
        ("alpha_s", comparison_alpha_s_figure(logs, robot)),
        (
            "platform_path",
            comparison_path_figure(logs, robot, obstacles, environment),
        ),
    ]
    return [_save(fig, out / f"{prefix}{name}.png") for name, fig in figures]
