"""Control-tick benchmark: medians and p95 in µs per tick, single thread.

Run with ``make bench``. Prints a markdown table and writes
``results/bench.json``. It asserts nothing about time: it measures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import wbc.robots  # noqa: E402
from wbc.model import RobotState  # noqa: E402
from wbc.model.dynamics import reduced_dynamics  # noqa: E402


def measure(fn: Callable[[int], object], ticks: int, warmup: int = 200) -> dict:
    """Median and p95 of fn(k) in µs over ``ticks`` calls after ``warmup``."""
    for k in range(warmup):
        fn(k)
    samples = np.empty(ticks)
    clock = time.perf_counter_ns
    for k in range(ticks):
        t0 = clock()
        fn(k)
        samples[k] = (clock() - t0) * 1e-3
    return {
        "median_us": float(np.median(samples)),
        "p95_us": float(np.percentile(samples, 95)),
        "ticks": ticks,
    }


def machine() -> dict:
    versions = {}
    for package in (
        "pin",
        "numpy",
        "proxsuite",
        "qpsolvers",
        "osqp",
        "daqp",
        "pin-pink",
    ):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "versions": versions,
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }


def model_rows(names: list[str], ticks: int) -> list[dict]:
    return [row for name in names for row in robot_model_rows(name, ticks)]


def robot_model_rows(name: str, ticks: int) -> list[dict]:
    rows = []
    if True:
        robot = wbc.robots.load(name)
        ee = wbc.robots.PRESETS[name].end_effector
        fid = robot.frame_id(ee)
        model, data = robot.model, robot.model.createData()
        rng = np.random.default_rng(0)
        qs = [robot.random_configuration(rng) for _ in range(64)]
        u = 0.1 * rng.normal(size=robot.nu)

        def floor(k: int) -> None:
            q = qs[k % 64]
            pin.forwardKinematics(model, data, q)
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

        def state_and_jacobian(k: int) -> None:
            RobotState(robot, qs[k % 64], u).frame_jacobian_u(fid)

        def dynamics(k: int) -> None:
            reduced_dynamics(RobotState(robot, qs[k % 64], u))

        for label, fn in [
            ("pinocchio kinematics + 1 frame Jacobian (floor)", floor),
            ("RobotState + reduced Jacobian J S", state_and_jacobian),
            ("RobotState + reduced dynamics", dynamics),
        ]:
            rows.append({"robot": name, "what": label, **measure(fn, ticks)})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--robots", default=",".join(wbc.robots.names()))
    parser.add_argument("--out", default="results/bench.json")
    args = parser.parse_args()
    info = machine()
    rows = model_rows(args.robots.split(","), args.ticks)
    print(
        f"machine: {info['cpu']}, {info['cores']} cores, python {info['python']}, "
        f"{info['versions']}, {info['date']}\n"
    )
    print("| robot | what | median [µs] | p95 [µs] |\n|---|---|---|---|")
    for row in rows:
        print(
            f"| {row['robot']} | {row['what']} | {row['median_us']:.1f} | "
            f"{row['p95_us']:.1f} |"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": info, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
