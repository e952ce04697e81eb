"""Soak: N ticks per preset and controller under random targets, obstacles and modes.

For each preset robot and each controller (closed form, weighted QP,
hierarchical QP; velocity and torque level) the robot runs ``--ticks`` control
ticks (default 10^5) in closed loop. Every 50 to 250 ticks the mode switches
at random (reach, pose, drive, steer: the task set changes, with random gains,
weights and priorities), with a reachable or unreachable target and, half of
the time, a sphere obstacle near the hand. The simulation is cheap on purpose:
a kinematic step of q̇ = S(q) u at velocity level, one semi-implicit Euler
step of :func:`wbc.model.dynamics.forward_dynamics` at torque level.

The constraints are a user's (``constraints_for``): motor velocity limits
(at torque level at 90 % of the ratings, with castor pivot rows, and for the
closed form the wheel rates at the end of the tick), joint
dampers braking within the acceleration limits and, at torque level, within
half of what the torque ratings give (``torque_braking_deceleration``),
torque limits, a mobility bound on (1,2) bases, the obstacle damper and the
acceleration limits.

Counted per run: ticks whose command exceeds a motor velocity or torque
limit (the robot's full ratings) by more than 1e-7, ticks that end with an
arm joint beyond its limit (by more than 1e-7), NaN or inf in any output,
exceptions (controller or simulator), ticks with ``ok=False`` and their
causes. One table is printed; the exit code is 1 if any excess, crossing,
NaN or exception was seen.

Usage: ``python benchmarks/soak.py --ticks 100000 [--presets tiago,pr2]
[--controllers closed_form/velocity,hierarchical_qp/torque] [--seed 42]
[--digest]``. A run depends on its seed only: the same seed gives the same
table (ms/tick aside) and, with ``--digest``, the same SHA-1 of every command
in any process, whatever ``PYTHONHASHSEED`` or the heap layout.
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core per run, no thread contention

import argparse  # noqa: E402
import collections  # noqa: E402
import functools  # noqa: E402
import hashlib  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import wbc.robots  # noqa: E402
from wbc.constraints import (  # noqa: E402
    Constraint,
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
    ObstacleAvoidance,
    PlatformVelocityLimit,
    torque_braking_deceleration,
)
from wbc.controllers import (  # noqa: E402
    ClosedFormController,
    Command,
    Controller,
    HierarchicalQPController,
    Status,
    WeightedQPController,
)
from wbc.model import MobileManipulator, RobotState  # noqa: E402
from wbc.model.dynamics import forward_dynamics  # noqa: E402
from wbc.robots.presets import PRESETS, home_configuration  # noqa: E402
from wbc.simulation.integrators import kinematic_step  # noqa: E402
from wbc.tasks import (  # noqa: E402
    FrameTask,
    JointLimitPotential,
    Obstacle,
    PlatformTask,
    PostureTask,
    RobotBody,
    SteeringTask,
    Task,
)

DT = 0.01  # [s] control tick
TICKS = 100_000  # per preset and controller
SWITCH_EVERY = (50, 250)  # [ticks] between random mode switches
LIMIT_TOLERANCE = 1e-7  # [rad/s, m/s, N m, rad] counted as an excess above this
DAMPER_GAIN = 10.0  # [1/s] joint position damper K
# [1/s] a_max = factor * K * c_max: a damper never asks for more deceleration
# than K * c_max, so the acceleration limit never fights the position limit
ACCELERATION_FACTOR = 1.5
# share of the torques' worst-case braking (torque_braking_deceleration) the
# dampers plan with at torque level: the rest covers joints braking together
# and the velocity terms of a fast arm
BRAKING_FRACTION = 0.5
# |u_mobp| bound of a (1,2) base (two steered wheels) [units of u_mobp]: near
# its steering singularity u_mobp grows without bound and the torques cannot
# hold it (about a wheel's r c_max over sin 0.2)
STEERED_SPEED_LIMIT = 6.0
# share of the motor velocity ratings the rows keep at torque level: a motor
# at its rating cannot always be held there by its torque (TIAGo, hierarchy:
# arm and base at their rated speeds, a wheel needing 7.1 N m of its 6 to
# hold its speed against the arm's reaction; 13 ticks over a rating at 100 %,
# none at 90 %); the soak counts excess against the full ratings
TORQUE_LEVEL_RATE_SHARE = 0.9
OBSTACLE_PROBABILITY = 0.5  # of an obstacle in a new mode
OBSTACLE_RADIUS = (0.05, 0.2)  # [m]
HAND_RADIUS = 0.06  # [m] sphere around the end-effector frame
UNREACHABLE_PROBABILITY = 0.4  # of a target out of reach
CONTROLLERS: dict[str, type[Controller]] = {
    "closed_form": ClosedFormController,
    "weighted_qp": WeightedQPController,
    "hierarchical_qp": HierarchicalQPController,
}
LEVELS = ("velocity", "torque")


@dataclass
class SoakResult:
    """What one run saw.

    Attributes:
        preset: Robot preset.
        controller: Controller name.
        level: ``"velocity"`` or ``"torque"``.
        ticks: Ticks run.
        motor_excess: Ticks whose command broke a motor velocity or torque limit.
        worst_excess: Largest excess [rad/s, m/s or N m].
        joint_crossings: Ticks that ended with an arm joint past its limit.
        silent: Ticks with an excess or a crossing whose status said ok.
        non_finite: Ticks with NaN or inf in the command or the status.
        exceptions: Exceptions raised by the controller or the simulator.
        not_ok: Ticks with ``status.ok == False``.
        causes: Cause (message without numbers) -> ticks.
        switches: Mode switches.
        seconds: Wall time of the run [s].
        digest: SHA-1 of every command and state of the run (bit for bit):
            two runs with the same seed must give the same digest.
    """

    preset: str
    controller: str
    level: str
    ticks: int = 0
    motor_excess: int = 0
    worst_excess: float = 0.0
    joint_crossings: int = 0
    silent: int = 0
    non_finite: int = 0
    exceptions: int = 0
    not_ok: int = 0
    causes: collections.Counter[str] = field(default_factory=collections.Counter)
    switches: int = 0
    seconds: float = 0.0
    digest: str = ""

    @property
    def failed(self) -> bool:
        """True on any excess, crossing, NaN/inf or exception."""
        return bool(
            self.motor_excess or self.joint_crossings or self.non_finite
        ) or bool(self.exceptions)


_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def causes_of(message: str) -> list[str]:
    """The causes named in a status message, numbers and values stripped."""
    out = []
    for part in message.split("; "):
        part = re.sub(r"\bby \S+", "", part)  # "relaxed 'x' by 0.3" -> "relaxed 'x'"
        part = _NUMBER.sub("#", part).strip(" ;")
        if part and part != "braking":
            out.append(part[:90])
    return out or ["(no message)"]


class RandomMission:
    """Random modes (task sets), targets and obstacles for one robot.

    Args:
        robot: The robot.
        frame: End-effector frame.
        rng: Random generator.
    """

    def __init__(
        self, robot: MobileManipulator, frame: str, rng: np.random.Generator
    ) -> None:
        self.robot, self.frame, self.rng = robot, frame, rng
        self.modes = ["reach", "pose", "drive"] + (["steer"] if robot.delta_st else [])
        lo, hi = robot.arm_position_limits
        self.lo, self.hi = lo, hi
        self.limited = np.isfinite(lo) & np.isfinite(hi)
        self.tasks: list[Task] = []
        self.obstacle: Obstacle | None = None
        self.mode = ""

    def _target_point(self, state: RobotState) -> np.ndarray:
        rng = self.rng
        hand = state.frame_placement(self.frame).translation
        if rng.random() < UNREACHABLE_PROBABILITY:
            x, y, _ = state.platform_pose
            angle = rng.uniform(-math.pi, math.pi)
            far = rng.uniform(3.0, 6.0)
            return np.array(
                [
                    x + far * math.cos(angle),
                    y + far * math.sin(angle),
                    rng.uniform(-1.0, 3.0),
                ]
            )
        point = hand + rng.uniform(-0.4, 0.4, 3)
        point[2] = float(np.clip(point[2], 0.2, 1.6))
        return point

    def _posture(self, state: RobotState, priority: int) -> PostureTask:
        rng = self.rng
        q_m = state.arm_positions.copy()
        # a random posture inside the limits (continuous joints: any angle)
        span = np.where(self.limited, self.hi - self.lo, 2 * math.pi)
        low = np.where(self.limited, self.lo, -math.pi)
        target = np.where(
            rng.random(len(q_m)) < 0.5, q_m, low + span * rng.uniform(0.1, 0.9)
        )
        return PostureTask(
            self.robot,
            target=target,
            gain=rng.uniform(0.3, 2.0),
            weight=rng.uniform(0.01, 1.0),
            priority=priority,
        )

    def switch(self, state: RobotState) -> None:
        """A new random mode: tasks, target and maybe an obstacle."""
        rng, robot = self.rng, self.robot
        self.mode = str(rng.choice(self.modes))
        top = int(rng.integers(0, 2))  # priorities 0/1 (hierarchy levels)
        point = self._target_point(state)
        gain = rng.uniform(0.5, 5.0)
        weight = rng.uniform(0.1, 10.0)
        tasks: list[Task] = []
        if self.mode in ("reach", "steer"):
            tasks.append(
                FrameTask(
                    robot,
                    self.frame,
                    point,
                    axes="position",
                    gain=gain,
                    weight=weight,
                    priority=top,
                )
            )
        elif self.mode == "pose":
            rotation = pin.Quaternion(rng.normal(size=4)).normalized().matrix()
            tasks.append(
                FrameTask(
                    robot,
                    self.frame,
                    pin.SE3(rotation, point),
                    gain=gain,
                    weight=weight,
                    priority=top,
                )
            )
        if self.mode in ("drive", "pose"):
            x, y, theta = state.platform_pose
            target = [
                x + rng.uniform(-2.0, 2.0),
                y + rng.uniform(-2.0, 2.0),
                theta + rng.uniform(-math.pi, math.pi),
            ]
            tasks.append(
                PlatformTask(
                    robot,
                    target,
                    gain=rng.uniform(0.3, 2.0),
                    weight=rng.uniform(0.1, 10.0),
                    priority=top + (self.mode == "pose"),
                )
            )
        if self.mode == "steer":
            tasks.append(
                SteeringTask(
                    robot,
                    rng.uniform(-math.pi, math.pi, robot.delta_st),
                    gain=rng.uniform(0.5, 3.0),
                    priority=top,
                )
            )
        tasks.append(self._posture(state, priority=2))
        if rng.random() < 0.5 and self.limited.any():
            tasks.append(JointLimitPotential(robot, gain=rng.uniform(0.5, 5.0)))
        self.tasks = tasks
        self.obstacle = None
        if rng.random() < OBSTACLE_PROBABILITY:
            hand = state.frame_placement(self.frame).translation
            radius = rng.uniform(*OBSTACLE_RADIUS)
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            gap = rng.uniform(0.05, 0.4)  # [m] surface to surface
            centre = hand + direction * (radius + HAND_RADIUS + gap)
            self.obstacle = Obstacle.sphere(radius, centre, name="sphere")


@functools.cache
def _torque_deceleration(robot: MobileManipulator) -> np.ndarray:
    """Half the torques' worst-case braking per arm joint (computed once)."""
    return BRAKING_FRACTION * torque_braking_deceleration(robot)


def constraints_for(
    robot: MobileManipulator,
    level: str,
    obstacle: Obstacle | None,
    frame: str,
    end_of_tick: bool = False,
) -> list[Constraint]:
    """Motor, joint and obstacle limits; relaxed last-first at equal priority.

    ``end_of_tick``: the wheel rates at the end of the tick too
    (``MotorVelocityLimit(end_of_tick=True)``), which the soak gives the
    closed form at torque level: it cannot re-plan a tick as the QPs do
    (car_panda: steering at its rated rate while the drive wheels sped up
    ended ticks 0.02 rad/s past the bound, and no torque took that back; 81
    crossing ticks in 10⁵ without the rows, none with them). The QPs keep
    their ratings without them, and the nearly parallel rows make their
    active sets degenerate (proxqp's result then depends on memory layout).
    """
    a_max = ACCELERATION_FACTOR * DAMPER_GAIN * robot.motor_velocity_limit
    # the dampers brake within the arm motors' acceleration limits (below) and,
    # at torque level, within what the torque ratings give in the worst case
    deceleration = a_max[: robot.n_arm]
    if level == "torque":
        deceleration = np.minimum(deceleration, _torque_deceleration(robot))
    constraints: list[Constraint] = [
        # at torque level the castors' pivots too: a castor that turns into a
        # fast pivot velocity spins past its rating faster than torques brake
        MotorVelocityLimit(
            robot,
            pivot_rows=level == "torque",
            end_of_tick=end_of_tick,
            scale=TORQUE_LEVEL_RATE_SHARE if level == "torque" else 1.0,
        ),
        JointPositionLimit(robot, gain=DAMPER_GAIN, deceleration=deceleration),
    ]
    if level == "torque":
        constraints.append(MotorTorqueLimit(robot))
    if robot.platform.type == (1, 2):  # away from the steering singularity
        constraints.append(PlatformVelocityLimit(robot, STEERED_SPEED_LIMIT))
    if obstacle is not None:
        constraints.append(
            ObstacleAvoidance(
                robot,
                [RobotBody(frame, HAND_RADIUS)],
                [obstacle],
                safety_distance=0.02,
                influence_distance=0.3,
            )
        )
    constraints.append(MotorAccelerationLimit(robot, a_max))
    return constraints


def make_controller(name: str, level: str) -> Controller:
    """A controller by name at the given level (library defaults)."""
    return CONTROLLERS[name](level=level)  # type: ignore[call-arg]


def _excess(robot: MobileManipulator, state: RobotState, command: Command) -> float:
    """Largest excess of the command over the motor velocity and torque limits."""
    rates = state.motor_rate_map @ command.u
    worst = float(np.max(np.abs(rates) - robot.motor_velocity_limit))
    if command.torque is not None:
        worst = max(
            worst, float(np.max(np.abs(command.torque) - robot.motor_torque_limit))
        )
    return worst


def _status_finite(status: Status) -> bool:
    values = [status.alpha_s, *status.task_residuals.values()]
    return bool(np.all(np.isfinite(values)))


def soak(
    preset: str,
    controller_name: str,
    level: str,
    ticks: int,
    seed: int = 42,
    dt: float = DT,
) -> SoakResult:
    """Run one preset under one controller for ``ticks`` ticks and count faults."""
    robot = wbc.robots.load(preset)
    frame = PRESETS[preset].end_effector
    rng = np.random.default_rng(seed)
    controller = make_controller(controller_name, level)
    result = SoakResult(preset, controller_name, level)
    lo, hi = robot.arm_position_limits
    limited = np.isfinite(lo) & np.isfinite(hi)
    q0 = home_configuration(robot, preset)
    q, u = q0.copy(), np.zeros(robot.nu)
    mission = RandomMission(robot, frame, rng)
    next_switch = 0
    constraints: list[Constraint] = []
    start = time.perf_counter()
    digest = hashlib.sha1()
    for tick in range(ticks):
        state = RobotState(robot, q, u)
        if tick == next_switch:
            mission.switch(state)
            constraints = constraints_for(
                robot,
                level,
                mission.obstacle,
                frame,
                end_of_tick=level == "torque" and controller_name == "closed_form",
            )
            next_switch = tick + int(rng.integers(*SWITCH_EVERY))
            result.switches += 1
        result.ticks += 1
        try:
            command, status = controller.compute_command(
                state, mission.tasks, constraints, dt
            )
        except Exception as exc:  # counted: a controller must never raise
            result.exceptions += 1
            result.causes[f"raised {type(exc).__name__}"] += 1
            u = np.zeros(robot.nu)
            continue
        if not status.ok:
            result.not_ok += 1
            for cause in causes_of(status.message):
                result.causes[cause] += 1
        if not (command.is_finite() and _status_finite(status)):
            result.non_finite += 1
            u = np.zeros(robot.nu)
            continue
        digest.update(command.u.tobytes())
        if command.torque is not None:
            digest.update(command.torque.tobytes())
        excess = _excess(robot, state, command)
        result.worst_excess = max(result.worst_excess, excess)
        if excess > LIMIT_TOLERANCE:
            result.motor_excess += 1
            result.silent += status.ok
        try:
            if level == "velocity":
                u = command.u
                q = kinematic_step(robot, q, u, dt)
            else:
                assert command.torque is not None
                u = u + dt * forward_dynamics(state, command.torque)
                q = pin.integrate(robot.model, q, state.S @ u * dt)
        except Exception as exc:  # the simulator failed: count it, start again
            result.exceptions += 1
            result.causes[f"simulator raised {type(exc).__name__}"] += 1
            q, u = q0.copy(), np.zeros(robot.nu)
            continue
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(u))):
            result.non_finite += 1
            q, u = q0.copy(), np.zeros(robot.nu)
            continue
        q_m = robot.arm_positions(q)[limited]
        if np.any(q_m < lo[limited] - LIMIT_TOLERANCE) or np.any(
            q_m > hi[limited] + LIMIT_TOLERANCE
        ):
            result.joint_crossings += 1
            result.silent += status.ok and excess <= LIMIT_TOLERANCE
    result.seconds = time.perf_counter() - start
    digest.update(q.tobytes() + u.tobytes())
    result.digest = digest.hexdigest()
    return result


def table(results: Sequence[SoakResult], top: int = 3) -> str:
    """One markdown table, a row per run, with the most frequent ok=False causes."""
    header = (
        "| preset | controller | level | ticks | motor excess | worst excess | "
        "joint crossings | silent | NaN/inf | exceptions | ok=False | ms/tick | "
        "top ok=False causes (ticks) |"
    )
    lines = [header, "|" + "|".join(["---"] * (header.count("|") - 1)) + "|"]
    for r in results:
        causes = ", ".join(f"{c} ({n})" for c, n in r.causes.most_common(top))
        lines.append(
            f"| {r.preset} | {r.controller} | {r.level} | {r.ticks} | "
            f"{r.motor_excess} | {r.worst_excess:.2e} | {r.joint_crossings} | "
            f"{r.silent} | "
            f"{r.non_finite} | {r.exceptions} | {r.not_ok} | "
            f"{1e3 * r.seconds / max(r.ticks, 1):.2f} | {causes or '-'} |"
        )
    return "\n".join(lines)


def _runs(text: str | None) -> list[tuple[str, str]]:
    if not text:
        return [(c, level) for c in CONTROLLERS for level in LEVELS]
    runs = []
    for item in text.split(","):
        name, _, level = item.partition("/")
        if name not in CONTROLLERS or (level and level not in LEVELS):
            raise SystemExit(
                f"unknown controller {item!r}; use name[/level] with names "
                f"{list(CONTROLLERS)} and levels {list(LEVELS)}"
            )
        runs += [(name, lv) for lv in ([level] if level else LEVELS)]
    return runs


def main(argv: Sequence[str] | None = None) -> int:
    """Run the soak; print the table; 1 on any excess, crossing, NaN or exception."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=float, default=TICKS, help="per run")
    parser.add_argument("--presets", default=None, help="comma-separated presets")
    parser.add_argument(
        "--controllers", default=None, help="comma-separated name[/level]"
    )
    parser.add_argument("--seed", type=int, default=42)
    parser.add_argument(
        "--digest",
        action="store_true",
        help="also print a SHA-1 of each run's commands (reproducibility check)",
    )
    args = parser.parse_args(argv)
    presets = args.presets.split(",") if args.presets else wbc.robots.names()
    unknown = [p for p in presets if p not in PRESETS]
    if unknown:
        raise SystemExit(f"unknown presets {unknown}; known: {wbc.robots.names()}")
    logging.getLogger("wbc").setLevel(logging.ERROR)  # counted, not printed
    results = []
    for preset in presets:
        for name, level in _runs(args.controllers):
            results.append(soak(preset, name, level, int(args.ticks), args.seed))
    print(table(results))
    if args.digest:
        for r in results:
            print(f"digest {r.preset} {r.controller}/{r.level}: {r.digest}")
    failed = [r for r in results if r.failed]
    total = sum(r.ticks for r in results)
    print(
        f"\n{len(results)} runs, {total} ticks: "
        + (
            f"{len(failed)} FAILED"
            if failed
            else "no excess, crossing, NaN or exception"
        )
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
