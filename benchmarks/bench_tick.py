"""Control-tick benchmark: medians and p95 in µs per tick, single thread.

Run with ``make bench``. Prints a markdown table and writes
``results/bench.json``. It asserts nothing about time: it measures. Every
row runs ``--rounds`` times (5), the rows in turn, and shows its round of
least median: a shared machine's tenants slow whole seconds by up to 70 %.

Besides every preset x controller x level, it measures the floor (pinocchio
kinematics alone; the raw warm-started ``proxsuite.proxqp.dense`` solve of
the very QPs the weighted controller builds on TIAGo, replayed tick by tick;
at torque level, the pinocchio calls a torque tick needs and the torque
QPs' raw solve),
Pink 4.x (``pin-pink``, the ``bench`` extra) on the same TIAGo model and task
with the same solver, and prints the tick as a ratio to both. Scaling rows:
tick against the number of tasks and against the robot's size.
"""

from __future__ import annotations

import argparse
import collections
import fnmatch
import functools
import json
import math
import os
import platform
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import wbc.robots  # noqa: E402
from wbc.model import RobotState  # noqa: E402
from wbc.model.dynamics import reduced_dynamics  # noqa: E402
from wbc.robots.presets import home_configuration  # noqa: E402

# "wall": time.perf_counter_ns (the default); "cpu": the thread's CPU time,
# time.thread_time_ns, steadier on a shared machine (it leaves out the time
# the thread waits for a core, not the cache misses other processes cause)
CLOCKS: dict[str, Callable[[], int]] = {
    "wall": time.perf_counter_ns,
    "cpu": time.thread_time_ns,
}
CLOCK = "wall"


def measure(fn: Callable[[int], object], ticks: int, warmup: int = 200) -> dict:
    """Median and p95 of fn(k) in µs over ``ticks`` calls after ``warmup``."""
    for k in range(warmup):
        fn(k)
    samples = np.empty(ticks)
    clock = CLOCKS[CLOCK]
    for k in range(ticks):
        t0 = clock()
        fn(k)
        samples[k] = (clock() - t0) * 1e-3
    return {
        "median_us": float(np.median(samples)),
        "p95_us": float(np.percentile(samples, 95)),
        "ticks": ticks,
    }


def pin_to_cpu(cpu: int | None) -> int | None:
    """Pin this process to ``cpu`` (None: the last allowed one; -1: no pinning)."""
    if cpu == -1 or not hasattr(os, "sched_setaffinity"):
        return None
    chosen = max(os.sched_getaffinity(0)) if cpu is None else cpu
    os.sched_setaffinity(0, {chosen})
    return chosen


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


VELOCITY_QP_FLOOR = "raw warm-started proxqp update+solve of the weighted QP (floor)"
TORQUE_QP_FLOOR = (
    "raw warm-started proxqp update+solve of the weighted QP, torque (floor)"
)
TORQUE_FLOOR = "pinocchio kinematics, 1 frame Jacobian and drift, CRBA, RNEA (floor)"


def robot_model_rows(name: str, ticks: int) -> list[dict]:
    rows = []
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

    v = 0.1 * rng.normal(size=model.nv)
    zero = np.zeros(model.nv)

    def torque_floor(k: int) -> None:  # what the torque tick asks of pinocchio
        q = qs[k % 64]
        pin.computeJointJacobians(model, data, q)
        pin.forwardKinematics(model, data, q, v, zero)  # the frame's drift
        pin.updateFramePlacement(model, data, fid)
        pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        pin.crba(model, data, q)
        pin.rnea(model, data, q, v, zero)

    for label, fn in [
        ("pinocchio kinematics + 1 frame Jacobian (floor)", floor),
        (TORQUE_FLOOR, torque_floor),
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


def make_controller(kind: str, level: str, solver: str = "proxqp", metric=None):  # type: ignore[no-untyped-def]
    from wbc.controllers import (
        ClosedFormController,
        HierarchicalQPController,
        WeightedQPController,
    )

    if kind == "closed_form":
        return ClosedFormController(level=level, metric=metric)
    if kind == "weighted_qp":
        return WeightedQPController(level=level, solver=solver)
    return HierarchicalQPController(level=level)


def controller_problem(  # type: ignore[no-untyped-def]
    robot, kind: str, level: str, n_tasks: int = 2, task_set: str | None = None
):
    """Tool frame on a circle + posture (+ more frame tasks), with limits.

    ``task_set``: build the tasks of that kind instead (``"hqp3"``: + the base
    yaw; a weighted QP ignores their priorities).
    """
    from wbc.constraints import JointPositionLimit, MotorTorqueLimit, MotorVelocityLimit
    from wbc.tasks import FrameTask, PostureTask

    ee = wbc.robots.PRESETS[robot.name].end_effector
    q0 = home_configuration(robot)
    center = RobotState(robot, q0).frame_placement(ee).translation.copy()
    kind = task_set or kind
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
    name: str,
    kind: str,
    level: str,
    ticks: int,
    n_tasks: int = 2,
    dt: float = 1e-3,
    solver: str = "proxqp",
    read_status: bool = False,
    task_set: str | None = None,
    motor_metric: bool = False,
) -> dict:
    """Median/p95 of compute_command (RobotState included) in closed loop.

    ``read_status``: also read ``status.alpha_s`` and ``status.task_residuals``
    within the timed region (they are computed when first read).
    ``task_set``: the tasks of another kind (see :func:`controller_problem`).
    """
    from wbc.model.dynamics import forward_dynamics

    robot = wbc.robots.load(name)
    q0, center, frame, tasks, constraints = controller_problem(
        robot, kind, level, n_tasks, task_set
    )
    metric = None
    if motor_metric:  # the scenarios' closed form (building_blocks)
        from wbc.scenarios.building_blocks import motor_rate_metric

        metric = motor_rate_metric(robot, q0)
    controller = make_controller(kind, level, solver, metric)
    q, u = q0.copy(), np.zeros(robot.nu)
    samples, oks = [], 0
    clock = CLOCKS[CLOCK]
    for k in range(ticks + 200):
        p, v = circle_target(center, k * dt)
        frame.set_target(p, velocity=v)
        t0 = clock()
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, constraints, dt)
        if read_status:
            _ = status.alpha_s, status.task_residuals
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
        "what": f"{kind} {level}"
        + (f" ({n_tasks} tasks)" if n_tasks != 2 else "")
        + (f" ({solver})" if solver != "proxqp" else "")
        + (" + status read" if read_status else "")
        + (f" ({task_set} tasks)" if task_set else "")
        + (" (motor-rate metric)" if motor_metric else ""),
        "median_us": float(np.median(arr)),
        "p95_us": float(np.percentile(arr, 95)),
        "ticks": ticks,
        "ok_fraction": oks / ticks,
    }


def raw_proxsuite_floor(ticks: int, level: str = "velocity", dt: float = 1e-3) -> dict:
    """Warm-started proxqp update + solve of the QPs the weighted QP hands over.

    The TIAGo weighted QP at ``level`` is run in closed loop once on its
    reference path, recording (P, q, C, l, u) of every tick (the
    unconstrained optimum included: then no QP is needed, but the floor
    still solves it); the sequence is then replayed into one proxqp dense QP
    with the backend's settings. At torque level the QP's variables are the
    reference path's (u_dot and the torques not eliminated).
    """
    import proxsuite

    from wbc.controllers import weighted_qp
    from wbc.controllers.qp_backend import DEFAULT_OPTIONS
    from wbc.model.dynamics import forward_dynamics  # noqa: F401

    recorded: list[tuple[np.ndarray, ...]] = []
    original = weighted_qp.WeightedQPController._solve_z

    def spy(self, f, problem, C, lower, upper):  # type: ignore[no-untyped-def]
        recorded.append((problem.P, problem.q, C, lower, upper))
        return original(self, f, problem, C, lower, upper)

    weighted_qp.WeightedQPController._solve_z = spy  # type: ignore[method-assign]
    weighted_qp.WeightedQPController.fast_path = False  # every QP through _solve_z
    try:
        row = controller_row("tiago", "weighted_qp", level, ticks, dt=dt)
    finally:
        weighted_qp.WeightedQPController._solve_z = original  # type: ignore[method-assign]
        weighted_qp.WeightedQPController.fast_path = True
    sequence = recorded[200:]
    n, m = sequence[0][1].shape[0], sequence[0][2].shape[0]
    qp = proxsuite.proxqp.dense.QP(n, 0, m)
    for name, value in DEFAULT_OPTIONS["proxqp"].items():
        setattr(qp.settings, name, value)
    P, q, C, lower, upper = sequence[0]
    qp.init(P, q, None, None, C, np.maximum(lower, -1e20), np.minimum(upper, 1e20))
    qp.solve()
    qp.settings.initial_guess = (
        proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    )
    bounds = [(np.maximum(lo, -1e20), np.minimum(up, 1e20)) for *_, lo, up in sequence]
    samples = np.empty(len(sequence))
    clock = CLOCKS[CLOCK]
    for k, ((P, q, C, _, _), (lo, up)) in enumerate(zip(sequence, bounds, strict=True)):
        t0 = clock()
        qp.update(P, q, None, None, C, lo, up)
        qp.solve()
        samples[k] = (clock() - t0) * 1e-3
    return {
        "robot": "tiago",
        "what": VELOCITY_QP_FLOOR if level == "velocity" else TORQUE_QP_FLOOR,
        "median_us": float(np.median(samples)),
        "p95_us": float(np.percentile(samples, 95)),
        "ticks": len(sequence),
        "rows": m,
        "tick_median_us": row["median_us"],  # the reference path's tick
    }


def pink_model(robot):  # type: ignore[no-untyped-def]
    """A copy of the robot's model that Pink's limits can read.

    Pink knows no rolling constraint: its variables are all nv velocities, the
    planar base moving freely. Its VelocityLimit skips limits above 1e20, so
    the base (1.8e308 in pinocchio) would be unbounded: it gets 1 m/s and
    1 rad/s. The wheel spin joints are unbounded, but pinocchio stores
    their (cos, sin) limits as +-1.01, which Pink's ConfigurationLimit would
    enforce: they are widened to +-1e30 (Pink then skips them).
    """
    model = pin.Model(robot.model)
    model.velocityLimit[:3] = 1.0
    for joint in model.joints[1:]:
        if joint.shortname() == "JointModelRUBX":
            model.lowerPositionLimit[joint.idx_q : joint.idx_q + joint.nq] = -1e30
            model.upperPositionLimit[joint.idx_q : joint.idx_q + joint.nq] = 1e30
    return model


def pink_rows(ticks: int, dt: float = 1e-3) -> list[dict]:
    """Pink 4.x solve_ik on TIAGo: tool frame on the circle + posture, with limits.

    The same task, gains, posture weight and limit kinds as our velocity rows
    (configuration and velocity limits; see :func:`pink_model`), per solver.
    ``damping=1e-6``: with Pink's default (1e-12) its Hessian is singular
    along the free base and daqp reports no solution within 80 ticks. A
    solver failure ends the row; its median is over the ticks solved.
    """
    try:
        import pink
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask as PinkFrameTask
        from pink.tasks import PostureTask as PinkPostureTask
    except ImportError:  # pragma: no cover - the bench extra is optional
        return []
    robot = wbc.robots.load("tiago")
    ee = wbc.robots.PRESETS["tiago"].end_effector
    q0 = home_configuration(robot)
    center = RobotState(robot, q0).frame_placement(ee).translation.copy()
    model = pink_model(robot)
    rows = []
    for solver in ("daqp", "proxqp"):
        configuration = pink.Configuration(model, model.createData(), q0)
        limits = [ConfigurationLimit(model), VelocityLimit(model)]
        frame = PinkFrameTask(ee, position_cost=1.0, orientation_cost=0.0, gain=10.0)
        posture = PinkPostureTask(cost=1e-2, gain=1.0)
        posture.set_target(q0)
        samples = []
        failure = ""
        clock = CLOCKS[CLOCK]
        for k in range(ticks + 200):
            p, _ = circle_target(center, k * dt)
            frame.set_target(pin.SE3(np.eye(3), p))
            t0 = clock()
            try:
                configuration.update(configuration.q)
                velocity = pink.solve_ik(
                    configuration,
                    [frame, posture],
                    dt,
                    solver=solver,
                    limits=limits,
                    damping=1e-6,
                    safety_break=False,
                )
            except Exception as exc:  # report, do not fail the benchmark
                failure = f"; failed at tick {k}: {exc}"
                break
            elapsed = (clock() - t0) * 1e-3
            if k >= 200:
                samples.append(elapsed)
            configuration.integrate_inplace(velocity, dt)
        if len(samples) < 100:
            rows.append({"robot": "tiago", "what": f"pink {solver}{failure}"})
            continue
        arr = np.asarray(samples)
        rows.append(
            {
                "robot": "tiago",
                "what": f"pink {metadata.version('pin-pink')} solve_ik {solver} "
                f"velocity (frame + posture + limits){failure}",
                "median_us": float(np.median(arr)),
                "p95_us": float(np.percentile(arr, 95)),
                "ticks": len(samples),
            }
        )
    return rows


Job = tuple[str, Callable[[], list[dict]]]


def job_list(names: list[str], ticks: int, wanted: Callable[[str], bool]) -> list[Job]:
    """Every row (or group of rows) to measure, in table order, as thunks."""
    jobs: list[Job] = [
        (f"{name} model rows", functools.partial(robot_model_rows, name, ticks))
        for name in names
    ]

    def add(label: str, **kwargs: Any) -> None:
        jobs.append((label, lambda: [controller_row(ticks=ticks, **kwargs)]))

    for name in names:
        for level in ("velocity", "torque"):
            for kind in ("closed_form", "weighted_qp", "hqp2", "hqp3"):
                if wanted(f"{name} {kind} {level}"):
                    add(f"{name} {kind} {level}", name=name, kind=kind, level=level)
    main_row = {"name": "tiago", "kind": "weighted_qp"}
    for n_tasks in (1, 2, 5, 10, 20):  # 2: the main row again (scaling series)
        label = f"tiago weighted_qp velocity ({n_tasks} tasks)"
        if wanted(label):
            add(label, **main_row, level="velocity", n_tasks=n_tasks)
    if wanted("tiago closed_form velocity (motor-rate metric)"):
        add("motor metric", name="tiago", kind="closed_form", level="velocity",
            motor_metric=True)  # fmt: skip
    if wanted("tiago weighted_qp velocity (daqp)"):
        add("daqp", **main_row, level="velocity", solver="daqp")
    for level in ("velocity", "torque"):
        if wanted(f"tiago weighted_qp {level} (hqp3 tasks)"):
            add(f"hqp3 tasks {level}", **main_row, level=level, task_set="hqp3")
        if wanted(f"tiago weighted_qp {level} + status read"):
            add(f"status read {level}", **main_row, level=level, read_status=True)
    if wanted("tiago raw warm-started proxqp (floor)"):
        jobs.append(("qp floor", lambda: [raw_proxsuite_floor(ticks)]))
    if wanted("tiago raw warm-started proxqp torque (floor)"):
        jobs.append(("torque qp floor", lambda: [raw_proxsuite_floor(ticks, "torque")]))
    if wanted("tiago pink"):
        jobs.append(("pink", lambda: pink_rows(ticks)))
    return jobs


def run_rounds(jobs: list[Job], rounds: int) -> list[dict]:
    """Each job ``rounds`` times, round robin; per row, its round of least median.

    On a shared machine another tenant's load slows every row it overlaps
    by up to ~70 %; running the rows in turn and keeping each row's quietest
    round (its median and p95 from the same 3000 ticks) reports the machine
    unloaded. Every round's median is kept in the row (``round_medians_us``).
    """
    best: dict[tuple[str, int], dict] = {}
    medians: dict[tuple[str, int], list[float]] = collections.defaultdict(list)
    for _ in range(rounds):
        for label, job in jobs:
            for index, row in enumerate(job()):
                key = (label, index)
                if "median_us" in row:
                    medians[key].append(row["median_us"])
                kept = best.get(key)
                if kept is None or (
                    "median_us" in row
                    and row["median_us"] < kept.get("median_us", math.inf)
                ):
                    best[key] = row
    rows = []
    for key, row in best.items():  # (insertion order: the table's)
        if rounds > 1 and medians[key]:
            row = {**row, "round_medians_us": medians[key]}
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument(
        "--rounds",
        type=int,
        default=5,
        help="measure every row this many times, in turn, and keep each row's "
        "round of least median (a shared machine's load bursts); 1: once",
    )
    parser.add_argument("--robots", default="tiago,tiago_pro,pr2")
    parser.add_argument("--out", default="results/bench.json")
    parser.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default="wall",
        help="wall time (default) or the thread's CPU time (a shared machine)",
    )
    parser.add_argument(
        "--only",
        default="",
        help="comma-separated shell patterns (fnmatch): run only the rows whose "
        "label matches one, e.g. 'tiago weighted_qp velocity', 'tiago weighted_qp "
        "*', '*floor*', '*pink*'; the model rows (kinematics floor) always run",
    )
    parser.add_argument(
        "--cpu",
        type=int,
        default=None,
        help="pin the process to this CPU, as a control loop would be (default: "
        "the last one it may run on; -1: not pinned). Unpinned, the scheduler "
        "moves it between cores now and then, and a run's medians can be "
        "40%% higher with cold caches",
    )
    args = parser.parse_args()
    global CLOCK
    CLOCK = args.clock
    pinned = pin_to_cpu(args.cpu)
    info = machine()
    info["clock"] = args.clock
    info["cpu_pinned"] = pinned
    info["rounds"] = args.rounds
    names = args.robots.split(",")
    only = [part for part in args.only.split(",") if part]

    def wanted(label: str) -> bool:
        return not only or any(fnmatch.fnmatchcase(label, part) for part in only)

    jobs = job_list(names, args.ticks, wanted)
    rows = run_rounds(jobs, args.rounds)
    floor_qp = next((row for row in rows if row["what"] == VELOCITY_QP_FLOOR), {})
    print(
        f"machine: {info['cpu']}, {info['cores']} cores, python {info['python']}, "
        f"{info['versions']}, {info['date']}, clock {info['clock']}, "
        f"pinned to CPU {info['cpu_pinned']}, each row the least-median of "
        f"{info['rounds']} rounds\n"
    )
    print("| robot | what | median [µs] | p95 [µs] | ticks ok |\n|---|---|---|---|---|")
    for row in rows:
        if "median_us" not in row:  # a comparison that could not run
            print(f"| {row['robot']} | {row['what']} | - | - | |")
            continue
        ok = f"{row['ok_fraction']:.0%}" if "ok_fraction" in row else ""
        print(
            f"| {row['robot']} | {row['what']} | {row['median_us']:.1f} | "
            f"{row['p95_us']:.1f} | {ok} |"
        )
    ratios = summary(rows, floor_qp)
    print("\n" + "\n".join(f"- {line}" for line in ratios))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps({"machine": info, "rows": rows, "summary": ratios}, indent=1)
    )


def summary(rows: list[dict], floor_qp: dict) -> list[str]:
    """Our TIAGo ticks as ratios to Pink and to the floor."""

    def median(robot: str, what: str) -> float | None:
        for row in rows:
            if row["robot"] == robot and row["what"] == what and "median_us" in row:
                return float(row["median_us"])
        return None

    ours = median("tiago", "weighted_qp velocity")
    kinematics = median("tiago", "pinocchio kinematics + 1 frame Jacobian (floor)")
    lines = []
    if ours is not None and kinematics is not None and floor_qp:
        floor = kinematics + floor_qp["median_us"]
        lines.append(
            f"TIAGo weighted QP velocity tick {ours:.1f} us = {ours / floor:.2f} x "
            f"the floor (kinematics {kinematics:.1f} + raw proxqp "
            f"{floor_qp['median_us']:.1f} = {floor:.1f} us)"
        )
    for row in rows:
        if row["what"].startswith("pink") and "median_us" in row and ours:
            lines.append(
                f"TIAGo weighted QP velocity tick = {ours / row['median_us']:.2f} x "
                f"{row['what'].split(' velocity')[0]} ({row['median_us']:.1f} us)"
            )
    closed = median("tiago", "closed_form velocity")
    torque = median("tiago", "weighted_qp torque")
    for level in ("velocity", "torque"):
        weighted = median("tiago", f"weighted_qp {level}")
        same = median("tiago", f"weighted_qp {level} (hqp3 tasks)")
        hqp3 = median("tiago", f"hqp3 {level}")
        if same and hqp3:
            lines.append(
                f"TIAGo hqp3 {level} = {hqp3 / same:.2f} x weighted QP on the same "
                f"3 tasks ({same:.1f} us)"
                + (f", {hqp3 / weighted:.2f} x its 2-task row" if weighted else "")
            )
        elif weighted and hqp3:
            lines.append(f"TIAGo hqp3 {level} = {hqp3 / weighted:.2f} x weighted QP")
    counts, ticks = [], []
    for n_tasks in (1, 2, 5, 10, 20):
        value = median(
            "tiago",
            "weighted_qp velocity" + (f" ({n_tasks} tasks)" if n_tasks != 2 else ""),
        )
        if value is not None:
            counts.append(n_tasks)
            ticks.append(value)
    if len(counts) >= 2:
        slope, intercept = np.polyfit(counts, ticks, 1)
        shown = ", ".join(f"{n}: {t:.0f}" for n, t in zip(counts, ticks, strict=True))
        lines.append(
            f"task scaling (TIAGo weighted QP velocity, tasks: us) {shown}; "
            f"linear fit {intercept:.0f} + {slope:.1f} us per task"
        )
    for kind in ("weighted_qp", "hqp3"):
        sizes = []
        for name in ("tiago", "tiago_pro", "pr2"):
            value = median(name, f"{kind} velocity")
            if value is not None:
                sizes.append(f"{name} (nu {wbc.robots.load(name).nu}) {value:.0f}")
        if len(sizes) >= 2:
            lines.append(f"size scaling ({kind} velocity, us): " + ", ".join(sizes))
    if closed:
        lines.append(f"TIAGo closed form velocity {closed:.1f} us")
    if torque:
        lines.append(f"TIAGo weighted QP torque {torque:.1f} us")
    pinocchio = median("tiago", TORQUE_FLOOR)
    solve = median(
        "tiago",
        "raw warm-started proxqp update+solve of the weighted QP, torque (floor)",
    )
    if torque and pinocchio and solve:
        lines.append(
            f"TIAGo weighted QP torque tick {torque:.1f} us = "
            f"{torque / (pinocchio + solve):.2f} x the torque floor (pinocchio "
            f"{pinocchio:.1f} + raw proxqp {solve:.1f} = {pinocchio + solve:.1f} us)"
        )
    return lines


if __name__ == "__main__":
    main()
