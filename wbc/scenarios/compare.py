r"""Run one scenario under several controllers and tabulate the logs.

Every number of the table is computed here from the runs' logs (and the
robot's rated motor limits); nothing is typed in. Per run:

- **completed**: the mission reached its success mode (``metadata``);
- **tracking RMS / max** [mm]: of ``tracking_error`` (the position error of
  the active mode's tracked task against its moving reference), over the
  ticks where a tracked task is active;
- **completion** [s]: time of the last transition, when completed;
- **motor excess** [%]: :math:`100\max(0, \max_{t,i} \max(|\dot q_i|/\dot
  q_{max,i}, |\Gamma_i|/\Gamma_{max,i}) - 1)` over the rated limits, with the
  commanded rates (velocity level) or commanded torques and measured rates
  (torque level): 0 when the controller never asked for more than a motor
  can give;
- **joint margin** [%]: the smallest distance of an arm joint to one of its
  limits, in percent of its range (negative: a limit was crossed);
- **obstacle distance** [m]: the smallest robot–obstacle distance (``—``
  without obstacles);
- **max jump** [% of limit]: the largest change of a motor command between
  two ticks, :math:`100\max_{t,i}|c_i(t) - c_i(t - \Delta t)|/c_{max,i}`
  (motor rates at velocity level, torques at torque level);
- **min** :math:`\alpha_s`: the smallest redundancy scaling (closed form) or
  feasible fraction (QPs);
- **solve median / p95** [ms]: of the controller's wall time per tick.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wbc.model.robot import MobileManipulator
from wbc.scenarios.scenario import Scenario, ScenarioRun
from wbc.simulation.log import SimulationLog
from wbc.simulation.runner import ProgressCallback

logger = logging.getLogger(__name__)

COLUMNS = (
    "controller",
    "level",
    "completed",
    "tracking RMS [mm]",
    "tracking max [mm]",
    "completion [s]",
    "motor excess [%]",
    "joint margin [%]",
    "obstacle distance [m]",
    "max jump [% of limit]",
    "min α_s",
    "solve median [ms]",
    "solve p95 [ms]",
)


@dataclass(frozen=True)
class RunMetrics:
    """The numbers of one table row (see the module docstring for definitions).

    Attributes:
        controller: Controller name.
        level: ``"velocity"`` or ``"torque"``.
        completed: The mission reached its success mode.
        tracking_rms: [m] (NaN if no tracked task was active).
        tracking_max: [m].
        completion_time: [s] (NaN if not completed).
        motor_excess: Worst excess over a rated motor limit, as a fraction [].
        joint_margin: Smallest joint-limit margin as a fraction of the range [].
        min_obstacle_distance: [m] (NaN without obstacles).
        max_command_jump: Largest motor-command change per tick / limit [].
        min_alpha_s: [].
        solve_median: [s].
        solve_p95: [s].
        not_ok: Fraction of ticks whose status was not ok [].
    """

    controller: str
    level: str
    completed: bool
    tracking_rms: float
    tracking_max: float
    completion_time: float
    motor_excess: float
    joint_margin: float
    min_obstacle_distance: float
    max_command_jump: float
    min_alpha_s: float
    solve_median: float
    solve_p95: float
    not_ok: float = 0.0

    @property
    def label(self) -> str:
        """``"<controller>/<level>"``."""
        return f"{self.controller}/{self.level}"


def _nan_stat(values: np.ndarray, fn: Any) -> float:
    finite = values[np.isfinite(values)]
    return float(fn(finite)) if finite.size else math.nan


def motor_usage(log: SimulationLog, robot: MobileManipulator) -> np.ndarray:
    """Per tick, the largest motor demand over its rated limit, (T,).

    Velocity level: the commanded motor rates (``motor_command``) over the
    rated speeds. Torque level: the commanded torques over the rated torques,
    and the motors' rates (``motor_rate``) over the rated speeds. Commands are
    what the controller asked for, before any actuator saturation.
    """
    if log.metadata.get("level") == "torque":
        usage = np.maximum(
            np.abs(log.array("motor_command")) / robot.motor_torque_limit,
            np.abs(log.array("motor_rate")) / robot.motor_velocity_limit,
        )
    else:
        usage = np.abs(log.array("motor_command")) / robot.motor_velocity_limit
    return np.max(usage, axis=1)


def joint_margins(log: SimulationLog, robot: MobileManipulator) -> np.ndarray:
    """Per tick, the smallest arm-joint margin to a limit / the joint's range, (T,)."""
    lo, hi = robot.arm_position_limits
    finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    if not np.any(finite):
        return np.full(len(log), math.nan)
    q = np.array([robot.arm_positions(x) for x in log.array("q")])[:, finite]
    span = (hi - lo)[finite]
    return np.min(np.minimum(q - lo[finite], hi[finite] - q) / span, axis=1)


def command_jumps(log: SimulationLog, robot: MobileManipulator) -> np.ndarray:
    r"""Per tick k >= 1, :math:`\max_i |c_i(k) - c_i(k-1)| / c_{max,i}`, (T - 1,).

    :math:`c` is the log's ``motor_command`` (motor rates at velocity level,
    torques at torque level) and :math:`c_{max}` the matching rated limits.
    """
    command = log.array("motor_command")
    if len(command) < 2:
        return np.zeros(0)
    torque_level = log.metadata.get("level") == "torque"
    limit = robot.motor_torque_limit if torque_level else robot.motor_velocity_limit
    return np.max(np.abs(np.diff(command, axis=0)) / limit, axis=1)


def run_metrics(log: SimulationLog, robot: MobileManipulator) -> RunMetrics:
    """Compute a table row from one run's log.

    Args:
        log: A log written by :func:`wbc.simulation.runner.run_episode`.
        robot: The robot of the run (its rated limits).
    """
    meta = log.metadata
    tracking = np.asarray(log.array("tracking_error"), dtype=float)
    distance = np.asarray(log.array("min_obstacle_distance"), dtype=float)
    solve = np.asarray(log.array("solve_time"), dtype=float)
    jumps = command_jumps(log, robot)
    return RunMetrics(
        controller=str(meta.get("controller_name", meta.get("controller", ""))),
        level=str(meta.get("level", "")),
        completed=bool(meta.get("completed", False)),
        tracking_rms=_nan_stat(tracking, lambda x: np.sqrt(np.mean(x**2))),
        tracking_max=_nan_stat(tracking, np.max),
        completion_time=float(meta.get("completion_time", math.nan)),
        motor_excess=max(0.0, float(np.max(motor_usage(log, robot))) - 1.0),
        joint_margin=_nan_stat(joint_margins(log, robot), np.min),
        min_obstacle_distance=_nan_stat(distance, np.min),
        max_command_jump=float(np.max(jumps)) if jumps.size else 0.0,
        min_alpha_s=float(np.min(log.array("alpha_s"))),
        solve_median=float(np.median(solve)),
        solve_p95=float(np.percentile(solve, 95)),
        not_ok=float(1.0 - np.mean(log.array("ok"))),
    )


def _cell(value: float, digits: int, scale: float = 1.0) -> str:
    if not math.isfinite(value):
        return "—"
    return f"{value * scale:.{digits}f}"


def comparison_table(metrics: Sequence[RunMetrics]) -> str:
    """The markdown table of the module docstring, one row per run."""
    lines = [
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "|".join("---" for _ in COLUMNS) + "|",
    ]
    for m in metrics:
        cells = [
            m.controller,
            m.level,
            "yes" if m.completed else "no",
            _cell(m.tracking_rms, 1, 1e3),
            _cell(m.tracking_max, 1, 1e3),
            _cell(m.completion_time, 2),
            _cell(m.motor_excess, 1, 100.0),
            _cell(m.joint_margin, 1, 100.0),
            _cell(m.min_obstacle_distance, 3),
            _cell(m.max_command_jump, 2, 100.0),
            _cell(m.min_alpha_s, 2),
            _cell(m.solve_median, 2, 1e3),
            _cell(m.solve_p95, 2, 1e3),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def parse_runs(
    scenario: Scenario,
    controllers: Sequence[str] | None = None,
    levels: Sequence[str] | None = None,
) -> list[tuple[str, str]]:
    """The (controller, level) pairs to run, checked against the scenario.

    Args:
        scenario: The scenario.
        controllers: Names, each optionally ``"name/level"``; default every
            controller the scenario lists.
        levels: Levels for names given without one; default every level the
            scenario supports.

    Raises:
        ControllerNotFound: for a controller the scenario does not list.
        LevelNotFound: for a level it does not support.
    """
    names = list(controllers) if controllers else list(scenario.controllers)
    default_levels = list(levels) if levels else list(scenario.levels)
    runs: list[tuple[str, str]] = []
    for entry in names:
        name, _, level = entry.partition("/")
        scenario.check(controller=name)
        for lvl in [level] if level else default_levels:
            scenario.check(level=lvl)
            if (name, lvl) not in runs:
                runs.append((name, lvl))
    return runs


@dataclass
class Comparison:
    """The runs of one scenario, their table and the files written.

    Attributes:
        scenario: The scenario.
        runs: The runs, in order.
        metrics: One row per run.
        table: The markdown table.
        figures: PNG files written (per run and overlaid).
        playbacks: HTML playback files written (one per run).
        table_file: The markdown file holding the table (None if not written).
    """

    scenario: Scenario
    runs: list[ScenarioRun]
    metrics: list[RunMetrics]
    table: str
    figures: list[Path] = field(default_factory=list)
    playbacks: list[Path] = field(default_factory=list)
    table_file: Path | None = None

    @property
    def logs(self) -> dict[str, SimulationLog]:
        """Logs by ``"<controller>/<level>"``."""
        return {run.label: run.log for run in self.runs}


def write_run_files(
    run: ScenarioRun,
    out_dir: str | Path,
    figures: bool = True,
    playback: bool = True,
) -> tuple[list[Path], list[Path]]:
    """Figures (PNG) and HTML playback of one run, under ``out_dir``.

    Returns:
        ``(figures, playbacks)`` paths.
    """
    from wbc.visualization import plot_run, write_playback_html

    out = Path(out_dir)
    label = run.label.replace("/", "_")
    robot = run.episode.robot
    environment = run.episode.environment
    pngs: list[Path] = []
    pages: list[Path] = []
    if figures:
        pngs = plot_run(run.log, robot, out / label, prefix="", environment=environment)
    if playback:
        pages.append(
            write_playback_html(
                robot,
                run.log,
                out / f"{run.scenario.name}_{label}.html",
                environment=environment,
            )
        )
    return pngs, pages


def compare(
    scenario: Scenario,
    controllers: Sequence[str] | None = None,
    levels: Sequence[str] | None = None,
    quick: bool = False,
    duration: float | None = None,
    out_dir: str | Path | None = None,
    figures: bool = True,
    playback: bool = True,
    controller_options: Mapping[str, Mapping[str, Any]] | None = None,
    progress: ProgressCallback | None = None,
    on_run: Any = None,
    steps: int | None = None,
    **params: Any,
) -> Comparison:
    """Run ``scenario`` under several controllers, tabulate, write the files.

    Args:
        scenario: The scenario.
        controllers: Names (optionally ``"name/level"``); default all it lists.
        levels: Levels for names without one; default all it supports.
        quick: The reduced missions.
        duration: Longest run [s] (default: the scenario's).
        out_dir: Where figures, playbacks and ``comparison.md`` go (nothing
            written if None).
        figures: Write the PNG figures.
        playback: Write an HTML playback per run.
        controller_options: Options per controller name.
        progress: ``progress(t, t_end)`` for each run.
        on_run: Called as ``on_run(index, count, controller, level)`` before
            each run (for a progress display).
        steps: Run at most this many control ticks (overrides ``duration``).
        **params: Scenario tunables.

    Raises:
        ControllerNotFound: for a controller the scenario does not list.
        LevelNotFound: for a level it does not support.
    """
    pairs = parse_runs(scenario, controllers, levels)
    options = controller_options or {}
    runs: list[ScenarioRun] = []
    for index, (name, level) in enumerate(pairs):
        if on_run is not None:
            on_run(index, len(pairs), name, level)
        runs.append(
            scenario.simulate(
                name,
                level,
                quick=quick,
                duration=duration,
                controller_options=options.get(name),
                progress=progress,
                steps=steps,
                **params,
            )
        )
    robot = scenario.load_robot()
    metrics = [run_metrics(run.log, robot) for run in runs]
    table = comparison_table(metrics)
    result = Comparison(scenario, runs, metrics, table)
    if out_dir is None:
        return result
    out = Path(out_dir) / scenario.name
    out.mkdir(parents=True, exist_ok=True)
    for run in runs:
        pngs, pages = write_run_files(run, out, figures, playback)
        result.figures += pngs
        result.playbacks += pages
    if figures and runs:
        from wbc.visualization import plot_comparison

        result.figures += plot_comparison(
            result.logs,
            robot,
            out,
            prefix="comparison_",
            environment=runs[0].episode.environment,
        )
    result.table_file = out / "comparison.md"
    result.table_file.write_text(
        f"# {scenario.name}\n\n{scenario.summary}\n\n{table}\n", encoding="utf-8"
    )
    return result
