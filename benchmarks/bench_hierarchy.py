"""Hierarchical QP tick against the weighted QP on the same TIAGo problem.

A short driver around :func:`bench_tick.controller_row` (same closed loop,
same tasks): medians and p95 in µs of the thread's CPU time (``--clock
wall`` for wall time) for the weighted QP, hqp2 and hqp3 at velocity and
torque level, and the ratio hqp / weighted QP. It asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_tick  # noqa: E402  (sets the BLAS thread variables first)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--robot", default="tiago")
    parser.add_argument("--levels", default="velocity,torque")
    parser.add_argument("--kinds", default="weighted_qp,hqp2,hqp3")
    parser.add_argument("--clock", choices=sorted(bench_tick.CLOCKS), default="cpu")
    args = parser.parse_args()
    bench_tick.CLOCK = args.clock
    print(f"| {args.robot} ({args.clock}) | median [µs] | p95 [µs] | / weighted |")
    print("|---|---|---|---|")
    for level in args.levels.split(","):
        weighted = None
        for kind in args.kinds.split(","):
            row = bench_tick.controller_row(args.robot, kind, level, args.ticks)
            if kind == "weighted_qp":
                weighted = row["median_us"]
            ratio = f"{row['median_us'] / weighted:.2f}" if weighted else "-"
            print(
                f"| {row['what']} | {row['median_us']:.1f} | {row['p95_us']:.1f} "
                f"| {ratio} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
