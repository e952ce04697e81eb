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
from wbc.robots.presets import home_configuration  # noqa: E402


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


def circle_target(center: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """A 10 cm circle at 0.5 Hz in the world y-z plane: position, velocity."""
    w = np.pi
    p = center + 0.1 * np.array([0.0, np.cos(w * t) - 1.0, np.sin(w * t)])
    v = 0.1 * w * np.array([0.0, -np.sin(w * t), np.cos(w * t)])
    return p, v


def make_controller(kind: str, level: str):  # type: ignore[no-untyped-def]
    from wbc.controllers import (
        ClosedFormController,
        HierarchicalQPController,
        WeightedQPController,
    )

    if kind == "closed_form":
        return ClosedFormController(level=level)
    if kind == "weighted_qp":
        return WeightedQPController(level=level)
    return HierarchicalQPController(level=level)


def controller_problem(robot, kind: str, level: str, n_tasks: int = 2):  # type: ignore[no-untyped-def]
    """Tool frame on a circle + posture (+ more frame tasks), with limits."""
    from wbc.constraints import JointPositionLimit, MotorTorqueLimit, MotorVelocityLimit
    from wbc.tasks import FrameTask, PostureTask

    ee = wbc.robots.PRESETS[robot.name].end_effector
    q0 = home_configuration(robot)
    center = RobotState(robot, q0).frame_placement(ee).translation.copy()
    levels = {"hqp3": (0, 1, 2)}.get(kind, (0, 1, 1))
    frame = FrameTask(robot, ee, center, axes="position", gain=10.0, priority=levels[0])
    tasks = [frame]
    if kind == "hqp3":
        tasks.append(
            FrameTask(
                robot,
                robot.platform_frame,
                RobotState(robot, q0).frame_placement(robot.platform_frame),
                axes="orientation",
                gain=1.0,
                weight=0.1,
                priority=levels[1],
            )
        )
    tasks.append(
        PostureTask(
            robot, robot.arm_positions(q0), gain=1.0, weight=1e-2, priority=levels[2]
        )
    )
    arm_frames = [
        f.name
        for f in robot.model.frames
        if f.type == pin.FrameType.BODY and f.parentJoint in robot.arm_joint_ids
    ]
    for k in range(max(0, n_tasks - 2)):
        name = arm_frames[(3 * k) % len(arm_frames)]
        tasks.append(
            FrameTask(
                robot,
                name,
                RobotState(robot, q0).frame_placement(name),
                axes="position",
                gain=1.0,
                weight=1e-3,
                priority=levels[2],
            )
        )
    constraints = [MotorVelocityLimit(robot)]
    if level == "velocity":
        constraints.append(JointPositionLimit(robot))
    else:
        constraints.append(MotorTorqueLimit(robot))
    return q0, center, frame, tasks, constraints


def controller_row(
    name: str, kind: str, level: str, ticks: int, n_tasks: int = 2, dt: float = 1e-3
) -> dict:
    """Median/p95 of compute_command (RobotState included) in closed loop."""
    from wbc.model.dynamics import forward_dynamics

    robot = wbc.robots.load(name)
    controller = make_controller(kind, level)
    q0, center, frame, tasks, constraints = controller_problem(
        robot, kind, level, n_tasks
    )
    q, u = q0.copy(), np.zeros(robot.nu)
    samples, oks = [], 0
    clock = time.perf_counter_ns
    for k in range(ticks + 200):
        p, v = circle_target(center, k * dt)
        frame.set_target(p, velocity=v)
        t0 = clock()
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, constraints, dt)
        elapsed = (clock() - t0) * 1e-3
        if k >= 200:
            samples.append(elapsed)
            oks += bool(status.ok)
        if level == "velocity":
            u = np.asarray(command.u)
        else:
            u = u + dt * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    arr = np.asarray(samples)
    return {
        "robot": name,
        "what": f"{kind} {level}" + (f" ({n_tasks} tasks)" if n_tasks != 2 else ""),
        "median_us": float(np.median(arr)),
        "p95_us": float(np.percentile(arr, 95)),
        "ticks": ticks,
        "ok_fraction": oks / ticks,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--robots", default="tiago,tiago_pro,pr2")
    parser.add_argument("--out", default="results/bench.json")
    args = parser.parse_args()
    info = machine()
    names = args.robots.split(",")
    rows = model_rows(names, args.ticks)
    for name in names:
        for level in ("velocity", "torque"):
            for kind in ("closed_form", "weighted_qp", "hqp2", "hqp3"):
                rows.append(controller_row(name, kind, level, args.ticks))
    for n_tasks in (1, 2, 5, 10, 20):
        rows.append(
            controller_row("tiago", "weighted_qp", "velocity", args.ticks, n_tasks)
        )
    print(
        f"machine: {info['cpu']}, {info['cores']} cores, python {info['python']}, "
        f"{info['versions']}, {info['date']}\n"
    )
    print("| robot | what | median [µs] | p95 [µs] | ticks ok |\n|---|---|---|---|---|")
    for row in rows:
        ok = f"{row['ok_fraction']:.0%}" if "ok_fraction" in row else ""
        print(
            f"| {row['robot']} | {row['what']} | {row['median_us']:.1f} | "
            f"{row['p95_us']:.1f} | {ok} |"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": info, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
