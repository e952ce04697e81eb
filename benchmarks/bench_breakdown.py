"""Where the weighted QP's tick goes: its steps, cumulated, on TIAGo.

Run with ``.venv/bin/python benchmarks/bench_breakdown.py``; it prints a
table and asserts nothing about time. The problem is ``make bench``'s (tool
frame on a 10 cm circle + posture; motor velocity and joint position limits
at velocity level, motor velocity and torque limits at torque level). Each
row adds one step to the row above and is timed on the same state, built
afresh each call (so pinocchio's kinematics run every time), after the
controller has run 600 ticks of the benchmark's loop:

1. ``RobotState`` (``computeJointJacobians``, S(q));
2. + the torque level's reduced dynamics (CRBA, RNEA);
3. + every task's rows (J and b: frame Jacobian, pose, drift), written in
   place by the tasks that can (``FastTick.task_values``);
4. + every constraint's bounds (``FastTick.bounds``);
5. + the copy of the others into the workspace and the checks
   (``FastTick._pack``);
6. the whole fast tick (the above, the compiled kernel, Command, Status):
   ``FastTick.steady``, which at torque level is the lean tick (it reduces
   the dynamics in its kernel: rows 2–5 there are the steady tick's steps);
7. ``compute_command`` (the checks of dt, q and u, the solve time).

Figures: the smallest of 8 medians of 600 calls each (thread CPU time), so
a shared machine's bursts do not count. The steps run back to back here, so
their caches stay warm: ``make bench``'s closed loop (a simulation step
between two ticks) is slower by a few µs.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

import wbc.robots
from wbc.controllers import WeightedQPController
from wbc.controllers.formulation import fast_reduced_dynamics
from wbc.model.dynamics import forward_dynamics
from wbc.model.robot_state import RobotState

HERE = Path(__file__).resolve().parent
DT = 1e-3  # [s]


def _problem():  # type: ignore[no-untyped-def]
    import sys

    sys.path.insert(0, str(HERE))
    import bench_tick  # the benchmark's problem and target

    return bench_tick


def best_median(fn: Callable[[], object], rounds: int = 8, calls: int = 600) -> float:
    """Smallest median over ``rounds`` of ``calls`` calls [µs], thread CPU time."""
    clock = time.thread_time_ns
    best = np.inf
    for _ in range(rounds):
        samples = np.empty(calls)
        for i in range(calls):
            t0 = clock()
            fn()
            samples[i] = clock() - t0
        best = min(best, float(np.median(samples)) * 1e-3)
    return best


def breakdown(level: str) -> list[tuple[str, float]]:
    """The cumulated steps of the TIAGo tick at ``level``: (step, µs)."""
    bench = _problem()
    robot = wbc.robots.load("tiago")
    controller = WeightedQPController(level=level)
    q0, center, frame, tasks, constraints = bench.controller_problem(
        robot, "weighted_qp", level
    )
    q, u = q0.copy(), np.zeros(robot.nu)
    for k in range(600):  # the benchmark's loop: a steady state and a workspace
        p, v = bench.circle_target(center, k * DT)
        frame.set_target(p, velocity=v)
        now = RobotState(robot, q, u)
        command, _ = controller.compute_command(now, tasks, constraints, DT)
        if command.torque is None:
            u = np.asarray(command.u)
        else:
            u = u + DT * forward_dynamics(now, command.torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * DT)
    fast = controller._fast
    torque = level == "torque"

    def make_state() -> RobotState:
        s = RobotState(robot, q, u)
        if torque:
            fast_reduced_dynamics(s)
        return s

    def with_tasks() -> object:
        s = make_state()
        return fast.task_values(s, tasks)

    def with_bounds() -> object:
        s = make_state()
        return fast.task_values(s, tasks), fast.bounds(s, constraints, DT)

    def with_pack() -> object:
        s = make_state()
        values = fast.task_values(s, tasks)
        return fast._pack(tasks, values, fast.bounds(s, constraints, DT))

    steps: list[tuple[str, Callable[[], object]]] = [
        ("RobotState (kinematics, S)", lambda: RobotState(robot, q, u)),
    ]
    if torque:
        steps.append(("+ reduced dynamics (CRBA, RNEA)", make_state))
    steps += [
        ("+ the tasks' rows (J, b)", with_tasks),
        ("+ the constraints' bounds", with_bounds),
        ("+ their copy into the workspace", with_pack),
        (
            "the fast tick (+ kernel, Command, Status)",
            lambda: fast.steady(  # what compute_command calls (torque: the lean tick)
                controller, RobotState(robot, q, u), tasks, constraints, DT
            ),
        ),
        (
            "compute_command (+ checks, solve time)",
            lambda: controller.compute_command(
                RobotState(robot, q, u), tasks, constraints, DT
            ),
        ),
    ]
    return [(name, best_median(fn)) for name, fn in steps]


def main() -> None:
    bench = _problem()
    cpu = bench.pin_to_cpu(None)  # as make bench's rows
    print(
        f"TIAGo weighted QP, {time.strftime('%Y-%m-%d %H:%M')}, thread CPU time, "
        f"pinned to CPU {cpu}"
    )
    print("\n| level | step | µs (cumulated) | + µs |\n|---|---|---|---|")
    for level in ("velocity", "torque"):
        previous = 0.0
        for name, us in breakdown(level):
            print(f"| {level} | {name} | {us:.1f} | {us - previous:+.1f} |")
            previous = us


if __name__ == "__main__":
    main()
