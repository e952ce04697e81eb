"""Hierarchical QP tick against the weighted QP on the same TIAGo problem.

The closed loop of :func:`bench_tick.controller_row` (same problem, same
tasks): p10, medians and p95 in µs of the thread's CPU time (``--clock
wall`` for wall time) for the weighted QP, hqp2 and hqp3 at velocity and
torque level, and the ratio hqp / weighted QP. It asserts nothing.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_tick  # noqa: E402  (sets the BLAS thread variables first)
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import wbc.robots  # noqa: E402
from wbc.model import RobotState  # noqa: E402
from wbc.model.dynamics import forward_dynamics  # noqa: E402


def run(robot_name: str, kind: str, level: str, ticks: int) -> dict:
    """p10 / median / p95 [µs] of compute_command, as bench_tick.controller_row."""
    robot = wbc.robots.load(robot_name)
    if kind.endswith("_ref"):  # the frozen pre-session-5 copy (tests/)
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from hierarchy_reference_impl import ReferenceHierarchicalQPController

        controller = ReferenceHierarchicalQPController(level=level)
        kind = kind[: -len("_ref")]
    else:
        controller = bench_tick.make_controller(kind, level)
    q0, center, frame, tasks, constraints = bench_tick.controller_problem(
        robot, kind, level
    )
    q, u = q0.copy(), np.zeros(robot.nu)
    dt = 1e-3
    clock = bench_tick.CLOCKS[bench_tick.CLOCK]
    samples = []
    for k in range(ticks + 200):
        p, v = bench_tick.circle_target(center, k * dt)
        frame.set_target(p, velocity=v)
        t0 = clock()
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, constraints, dt)
        elapsed = (clock() - t0) * 1e-3
        if k >= 200:
            samples.append(elapsed)
        if level == "velocity":
            u = np.asarray(command.u)
        else:
            u = u + dt * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    arr = np.asarray(samples)
    return {
        "what": f"{kind} {level}"
        + (" (reference)" if controller.__class__.__name__.startswith("Ref") else ""),
        "p10_us": float(np.percentile(arr, 10)),
        "median_us": float(np.median(arr)),
        "p95_us": float(np.percentile(arr, 95)),
    }


def checkout_controller(root: str, level: str) -> Any:
    """The HierarchicalQPController of another checkout (e.g. a worktree of an
    older commit): its ``hierarchical_qp`` and ``_hierarchy_kernel`` modules,
    the rest of ``wbc`` this one's."""
    controllers = Path(root) / "wbc" / "controllers"
    modules = []
    for name in ("_hierarchy_kernel", "hierarchical_qp"):
        spec = importlib.util.spec_from_file_location(
            f"_checkout_{name}", controllers / f"{name}.py"
        )
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        # (registered: numba's cache imports a kernel's module by its name)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
        modules.append(module)
    kernel, hierarchy = modules
    hierarchy._hierarchy_kernel = kernel  # (it imported this checkout's)
    return hierarchy.HierarchicalQPController(level=level)


def ab(
    robot_name: str, kind: str, level: str, ticks: int, against: str | None = None
) -> list[dict]:
    """The present hierarchy and the frozen reference, tick by tick on one state.

    Both see the same states (the loop follows the present controller); the
    order alternates each tick, so the machine's load hits both alike.
    ``against``: another checkout's hierarchy instead of the reference
    (:func:`checkout_controller`), or ``"weighted"``: the weighted QP on the
    same tasks (the ratio the issue asks for, measured tick by tick).
    """
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from hierarchy_reference_impl import ReferenceHierarchicalQPController

    robot = wbc.robots.load(robot_name)
    controllers = [
        bench_tick.make_controller(kind, level),
        ReferenceHierarchicalQPController(level=level)
        if against is None
        else bench_tick.make_controller("weighted_qp", level)
        if against == "weighted"
        else checkout_controller(against, level),
    ]
    q0, center, frame, tasks, constraints = bench_tick.controller_problem(
        robot, kind, level
    )
    q, u = q0.copy(), np.zeros(robot.nu)
    dt = 1e-3
    clock = bench_tick.CLOCKS[bench_tick.CLOCK]
    samples: list[list[float]] = [[], []]
    for k in range(ticks + 200):
        p, v = bench_tick.circle_target(center, k * dt)
        frame.set_target(p, velocity=v)
        command = None
        for i in (0, 1) if k % 2 else (1, 0):
            t0 = clock()
            state = RobotState(robot, q, u)
            out, _ = controllers[i].compute_command(state, tasks, constraints, dt)
            elapsed = (clock() - t0) * 1e-3
            if k >= 200:
                samples[i].append(elapsed)
            if i == 0:
                command = out
        assert command is not None
        if level == "velocity":
            u = np.asarray(command.u)
        else:
            u = u + dt * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    return [
        {
            "what": f"{kind} {level}"
            + (
                (
                    " (reference)"
                    if against is None
                    else " (weighted QP, same tasks)"
                    if against == "weighted"
                    else " (checkout)"
                )
                if i
                else ""
            ),
            "p10_us": float(np.percentile(samples[i], 10)),
            "median_us": float(np.median(samples[i])),
            "p95_us": float(np.percentile(samples[i], 95)),
        }
        for i in (0, 1)
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--robot", default="tiago")
    parser.add_argument("--levels", default="velocity,torque")
    parser.add_argument("--kinds", default="weighted_qp,hqp2,hqp3")
    parser.add_argument("--clock", choices=sorted(bench_tick.CLOCKS), default="cpu")
    parser.add_argument(
        "--ab", action="store_true", help="present vs reference, tick by tick"
    )
    parser.add_argument(
        "--against",
        help="with --ab: the hierarchy of this checkout instead of the reference, "
        "or 'weighted': the weighted QP on the same tasks",
    )
    args = parser.parse_args()
    bench_tick.CLOCK = args.clock
    if args.ab:
        print(f"| {args.robot} ({args.clock}) | p10 | median | p95 | / reference |")
        print("|---|---|---|---|---|")
        for level in args.levels.split(","):
            for kind in ("hqp2", "hqp3"):
                new, old = ab(args.robot, kind, level, args.ticks, args.against)
                for row in (old, new):
                    print(
                        f"| {row['what']} | {row['p10_us']:.1f} "
                        f"| {row['median_us']:.1f} | {row['p95_us']:.1f} "
                        f"| {row['median_us'] / old['median_us']:.2f} |",
                        flush=True,
                    )
        return
    print(
        f"| {args.robot} ({args.clock}) | p10 [µs] | median [µs] | p95 [µs] "
        "| median / weighted |"
    )
    print("|---|---|---|---|---|")
    for level in args.levels.split(","):
        weighted = None
        for kind in args.kinds.split(","):
            row = run(args.robot, kind, level, args.ticks)
            if kind == "weighted_qp":
                weighted = row["median_us"]
            ratio = f"{row['median_us'] / weighted:.2f}" if weighted else "-"
            print(
                f"| {row['what']} | {row['p10_us']:.1f} | {row['median_us']:.1f} "
                f"| {row['p95_us']:.1f} | {ratio} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
