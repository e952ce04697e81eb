"""The ``wbc`` command line: presets, scenarios, runs, comparisons, the demo."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np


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


def _drive_demo(out: Path) -> str:
    """Drive each preset's base along a short arc (kinematic simulation)."""
    import wbc.robots
    from wbc.model import RobotState
    from wbc.simulation.kinematic_simulator import KinematicSimulator

    rows = [
        "| preset | distance [m] | max |D q̇| | max motor rate / limit |",
        "|---|---|---|---|",
    ]
    for name in wbc.robots.names():
        robot = wbc.robots.load(name)
        sim = KinematicSimulator(
            robot, wbc.robots.presets.home_configuration(robot), dt=0.01
        )
        u = np.zeros(robot.nu)
        u[robot.idx_u_mobp[0]] = 0.3
        if robot.delta_st:
            u[robot.idx_u_st[0]] = 0.1
        elif robot.delta_mob > 1:
            u[robot.idx_u_mobp[-1]] = 0.2
        start = sim.state().platform_pose[:2]
        worst_rolling, worst_rate = 0.0, 0.0
        for _ in range(200):
            sim.step(u)
            state = RobotState(robot, sim.q, sim.u)
            worst_rolling = max(worst_rolling, float(np.abs(state.D @ state.v).max()))
            worst_rate = max(
                worst_rate,
                float(np.max(np.abs(state.motor_rates) / robot.motor_velocity_limit)),
            )
        dist = float(np.linalg.norm(sim.state().platform_pose[:2] - start))
        rows.append(f"| {name} | {dist:.3f} | {worst_rolling:.1e} | {worst_rate:.2f} |")
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script; returns the exit code."""
    parser = argparse.ArgumentParser(prog="wbc", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("robots", help="list the robot presets")
    demo = sub.add_parser("demo", help="the main job: scenario comparisons")
    demo.add_argument("--out", default="results", help="output directory")
    args = parser.parse_args(argv)
    if args.command == "robots":
        print(_robots_table())
        return 0
    if args.command == "demo":
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        print("## Presets\n")
        print(_robots_table())
        print("\n## Driving each base along an arc (kinematic simulation, 2 s)\n")
        print(_drive_demo(out))
        return 0
    return 2  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":
    sys.exit(main())
