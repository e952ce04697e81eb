"""The ``wbc`` command line: presets, scenarios, runs, comparisons, the demo.

Commands::

    wbc robots                       # presets: type, DoF, motors
    wbc scenarios                    # scenarios: robot, levels, controllers
    wbc run SCENARIO [--controller NAME] [--level velocity|torque] [--out DIR]
                     [--live] [--duration S] [--quick]
    wbc compare SCENARIO [--controllers a,b,c] [--levels l1,l2] [--out DIR]
                         [--duration S] [--quick]
    wbc demo [--out results] [--quick]

Unknown scenario, controller or level names exit with code 2 and a message
listing the known ones. Long runs show a progress bar on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from wbc.exceptions import NameNotFound, WbcError

EXIT_USAGE = 2  # unknown names, bad arguments (as argparse)
DEMO_SCENARIOS = ("reach_on_the_move", "wipe_the_wall")


class ProgressBar:
    """A one-line progress bar on a stream (stderr), redrawn in place on a TTY.

    On a stream that is not a terminal, a line is written every 25 %.

    Args:
        label: Text before the bar.
        stream: Where to write (default: ``sys.stderr``).
        width: Bar width in characters.
    """

    def __init__(self, label: str, stream: TextIO | None = None, width: int = 30):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_quarter = -1
        self._start = time.perf_counter()
        self._done = False

    def __call__(self, t: float, t_end: float) -> None:
        """Show progress ``t`` of ``t_end`` [s] of simulated time."""
        fraction = 0.0 if t_end <= 0 else min(max(t / t_end, 0.0), 1.0)
        elapsed = time.perf_counter() - self._start
        filled = int(round(fraction * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        text = (
            f"{self.label} [{bar}] {100 * fraction:3.0f}% "
            f"t = {t:5.2f} / {t_end:g} s ({elapsed:.1f} s)"
        )
        if self.tty:
            self.stream.write("\r" + text)
            self.stream.flush()
        else:
            quarter = int(fraction * 4)
            if quarter > self._last_quarter:
                self._last_quarter = quarter
                self.stream.write(text + "\n")
                self.stream.flush()

    def close(self) -> None:
        """End the line."""
        if self.tty and not self._done:
            self.stream.write("\n")
            self.stream.flush()
        self._done = True


def _robots_table() -> str:
    import wbc.robots

    rows = [
        "| preset | type | arm DoF | nu | motors | description |",
        "|---|---|---|---|---|---|",
    ]
    for name in wbc.robots.names():
        robot = wbc.robots.load(name)
        info = wbc.robots.PRESETS[name]
        rows.append(
            f"| {name} | {robot.platform.type} | {robot.n_arm} | {robot.nu} | "
            f"{robot.n_motors} | {info.description} |"
        )
    return "\n".join(rows)


def _scenarios_table() -> str:
    from wbc.scenarios import get, names

    rows = [
        "| scenario | robot | levels | controllers | duration [s] | summary |",
        "|---|---|---|---|---|---|",
    ]
    for name in names():
        s = get(name)
        rows.append(
            f"| {name} | {s.robot} | {', '.join(s.levels)} | "
            f"{', '.join(s.controllers)} | {s.duration:g} | {s.summary} |"
        )
    return "\n".join(rows)


def _split(value: str | None) -> list[str] | None:
    if value is None:
        return None
    items = [v.strip() for v in value.split(",") if v.strip()]
    return items or None


def _events(log: Any) -> str:
    lines = [f"- t = {t:.2f} s: {a} -> {b} ({why})" for t, a, b, why in log.events]
    return "\n".join(lines) if lines else "- (no transition)"


def _progress_for(label: str, quiet: bool) -> ProgressBar | None:
    return None if quiet else ProgressBar(label)


def _run(args: argparse.Namespace) -> int:
    from wbc.scenarios import get, make_controller
    from wbc.scenarios.compare import comparison_table, run_metrics, write_run_files

    scenario = get(args.scenario)
    level = args.level or scenario.default_level
    scenario.check(args.controller, level)
    make_controller(args.controller, level)
    live = None
    if args.live:
        from wbc.visualization import LiveView
        from wbc.visualization.meshcat_player import environment_shapes

        episode = scenario.episode(level=level, quick=args.quick)
        live = LiveView(
            scenario.load_robot(),
            obstacles=environment_shapes(episode.environment),
            open_browser=True,
        )
        print(f"live view: {live.url}", file=sys.stderr)
    bar = _progress_for(f"{scenario.name} {args.controller}/{level}", args.quiet)
    try:
        run = scenario.simulate(
            args.controller,
            level,
            quick=args.quick,
            duration=args.duration,
            progress=bar,
            live=live,
        )
    finally:
        if bar is not None:
            bar.close()
        if live is not None:
            live.close()
    metrics = run_metrics(run.log, run.episode.robot)
    print(f"## {scenario.name}: {args.controller}/{level}\n")
    print(comparison_table([metrics]))
    print("\nMission events:\n")
    print(_events(run.log))
    if args.out:
        out = Path(args.out) / scenario.name
        out.mkdir(parents=True, exist_ok=True)
        pngs, pages = write_run_files(
            run, out, figures=not args.no_figures, playback=not args.no_playback
        )
        _print_files(pngs, pages)
    return 0


def _print_files(pngs: Sequence[Path], pages: Sequence[Path]) -> None:
    if pngs:
        print("\nFigures:")
        for p in pngs:
            print(f"- {p}")
    if pages:
        print("\nPlayback (open in a browser):")
        for p in pages:
            print(f"- {p}")


def _compare(
    name: str,
    controllers: list[str] | None,
    levels: list[str] | None,
    out: str | None,
    quick: bool,
    duration: float | None,
    quiet: bool,
    figures: bool = True,
    playback: bool = True,
) -> int:
    from wbc.scenarios import get
    from wbc.scenarios.compare import compare, parse_runs

    scenario = get(name)
    parse_runs(scenario, controllers, levels)  # unknown names fail before running
    bars: list[ProgressBar] = []

    def on_run(index: int, count: int, controller: str, level: str) -> None:
        for bar in bars:
            bar.close()
        bars.clear()
        if not quiet:
            bars.append(
                ProgressBar(f"[{index + 1}/{count}] {name} {controller}/{level}")
            )

    def progress(t: float, t_end: float) -> None:
        if bars:
            bars[-1](t, t_end)

    try:
        result = compare(
            scenario,
            controllers,
            levels,
            quick=quick,
            duration=duration,
            out_dir=out,
            figures=figures,
            playback=playback,
            progress=progress,
            on_run=on_run,
        )
    finally:
        for bar in bars:
            bar.close()
    print(f"## {scenario.name}\n\n{scenario.summary}\n")
    print(result.table)
    if result.table_file is not None:
        print(f"\nTable: {result.table_file}")
    _print_files(result.figures, result.playbacks)
    print()
    return 0


def _demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    print("# wbc demo\n")
    print("## Presets\n")
    print(_robots_table())
    print()
    for name in DEMO_SCENARIOS:
        _compare(name, None, None, str(out), args.quick, None, args.quiet)
    print(f"Demo done in {time.perf_counter() - start:.0f} s; results in {out}/")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wbc",
        description="Whole-body control of wheeled mobile manipulators: presets, "
        "scenarios, runs and controller comparisons.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("robots", help="list the robot presets")
    sub.add_parser("scenarios", help="list the scenarios")

    run = sub.add_parser("run", help="run one scenario under one controller")
    run.add_argument("scenario", help="scenario name (see `wbc scenarios`)")
    run.add_argument("--controller", default="closed_form", help="controller name")
    run.add_argument(
        "--level", default=None, help="velocity or torque (default: the scenario's)"
    )
    run.add_argument("--out", default=None, help="write figures and playback here")
    run.add_argument("--live", action="store_true", help="open a live meshcat view")
    run.add_argument("--duration", type=float, default=None, help="longest run [s]")
    run.add_argument("--quick", action="store_true", help="the reduced mission")
    run.add_argument("--no-figures", action="store_true", help="no PNG figures")
    run.add_argument("--no-playback", action="store_true", help="no HTML playback")
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    comp = sub.add_parser("compare", help="run one scenario under several controllers")
    comp.add_argument("scenario", help="scenario name (see `wbc scenarios`)")
    comp.add_argument(
        "--controllers",
        default=None,
        help="comma-separated names, each optionally name/level (default: all)",
    )
    comp.add_argument("--levels", default=None, help="comma-separated levels")
    comp.add_argument("--out", default="results", help="output directory")
    comp.add_argument("--duration", type=float, default=None, help="longest run [s]")
    comp.add_argument("--quick", action="store_true", help="the reduced missions")
    comp.add_argument("--no-figures", action="store_true", help="no PNG figures")
    comp.add_argument("--no-playback", action="store_true", help="no HTML playback")
    comp.add_argument("--quiet", action="store_true", help="no progress bar")

    demo = sub.add_parser("demo", help="the main job: two scenario comparisons")
    demo.add_argument("--out", default="results", help="output directory")
    demo.add_argument("--quick", action="store_true", help="the reduced missions")
    demo.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "robots":
            print(_robots_table())
            return 0
        if args.command == "scenarios":
            print(_scenarios_table())
            return 0
        if args.command == "run":
            return _run(args)
        if args.command == "compare":
            return _compare(
                args.scenario,
                _split(args.controllers),
                _split(args.levels),
                args.out,
                args.quick,
                args.duration,
                args.quiet,
                figures=not args.no_figures,
                playback=not args.no_playback,
            )
        if args.command == "demo":
            return _demo(args)
    except NameNotFound as exc:
        print(f"wbc: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except WbcError as exc:
        print(f"wbc: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_USAGE  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":
    sys.exit(main())
