r"""The body of the thin scripts in ``scenarios/``: run, print, optionally draw.

``python scenarios/<name>.py [--steps N] [--no-viz] [--quick] [--controllers
a,b] [--out DIR]`` runs the scenario under each controller (and each level it
supports) and prints one table per run (final error, worst limit violation,
minimum :math:`\alpha_s`, mean solve time), then the comparison table.
Without ``--no-viz`` it writes the figures and HTML playbacks too.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from wbc.exceptions import NameNotFound
from wbc.scenarios.compare import (
    RunMetrics,
    compare,
    joint_margins,
    run_metrics,
)
from wbc.simulation.log import SimulationLog


def _final(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite[-1]) if finite.size else math.nan


def run_table(log: SimulationLog, metrics: RunMetrics, robot: Any) -> str:
    """The per-run table of STYLE §11: final error, worst violation, alpha_s, time."""
    lo, hi = robot.arm_position_limits
    crossing = 0.0
    finite = np.isfinite(lo) & np.isfinite(hi)
    if np.any(finite):
        q = np.array([robot.arm_positions(x) for x in log.array("q")])[:, finite]
        crossing = float(max(0.0, np.max(lo[finite] - q), np.max(q - hi[finite])))
    final_error = 1e3 * _final(log.array("tracking_error"))
    mean_solve = 1e3 * float(np.mean(log.array("solve_time")))
    rows = [
        ("final tracking error [mm]", f"{final_error:.2f}"),
        ("worst motor-limit excess [%]", f"{100 * metrics.motor_excess:.1f}"),
        ("worst joint-limit crossing [rad or m]", f"{crossing:.3g}"),
        (
            "smallest joint margin [% of range]",
            f"{100 * float(np.nanmin(joint_margins(log, robot))):.1f}",
        ),
        ("minimum alpha_s", f"{metrics.min_alpha_s:.3f}"),
        ("mean solve time [ms]", f"{mean_solve:.3f}"),
        ("completed", "yes" if metrics.completed else "no"),
    ]
    lines = [f"### {metrics.label}", "", "| quantity | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(lines)


def main(name: str, argv: Sequence[str] | None = None, **params: Any) -> int:
    """Parse the script's arguments, run, print; returns the exit code.

    Args:
        name: Scenario name.
        argv: Arguments (default: ``sys.argv[1:]``).
        **params: Scenario tunables from the script.
    """
    from wbc.scenarios import get

    parser = argparse.ArgumentParser(description=f"Run the {name} scenario.")
    parser.add_argument("--steps", type=int, default=None, help="control ticks")
    parser.add_argument("--no-viz", action="store_true", help="no figures/playback")
    parser.add_argument("--quick", action="store_true", help="the reduced mission")
    parser.add_argument("--controllers", default=None, help="comma-separated names")
    parser.add_argument("--out", default="results", help="output directory")
    args = parser.parse_args(argv)
    try:
        scenario = get(name)
        controllers = (
            [c for c in args.controllers.split(",") if c] if args.controllers else None
        )
        result = compare(
            scenario,
            controllers,
            quick=args.quick,
            steps=args.steps,
            out_dir=None if args.no_viz else args.out,
            **params,
        )
    except NameNotFound as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    robot = scenario.load_robot()
    for run in result.runs:
        print(run_table(run.log, run_metrics(run.log, robot), robot))
        print()
    print(f"## {name}: comparison\n")
    print(result.table)
    for path in [*result.figures, *result.playbacks]:
        print(f"- {path}")
    return 0
