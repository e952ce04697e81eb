r"""reach_on_the_move: TIAGo (2,0) reaches a series of targets beyond its arm's reach.

Each target is a point 1–2 m away from where the gripper is, so the
differential-drive base has to drive and turn while the arm reaches: one mode
per target, whose end-effector task follows a minimum-jerk line from the
gripper's position at the mode's entry to the target. The redundancy keeps the
arm joints away from their limits (joint-limit potential, paper §III.B; a hard
velocity damper in the QPs), within the motor speeds.

Modes: ``reach_1`` … ``reach_N`` then ``done``; a switch fires when the
line has been covered and the position error has stayed under
``tolerance`` for 0.2 s (full mission: 4 targets; quick: 2).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.constraints import JointPositionLimit
from wbc.mission import FromCallable, Mission, Mode, TaskErrorBelow, Transition
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.robots.presets import PRESETS, home_configuration
from wbc.scenarios.building_blocks import motor_limits
from wbc.scenarios.hooks import HookGroup, TrajectoryFollower
from wbc.scenarios.scenario import Scenario
from wbc.simulation.runner import Episode
from wbc.tasks import FrameTask, JointLimitPotential
from wbc.trajectories import MinimumJerkTrajectory

TARGETS = (  # [m] world positions of the targets, in order
    (1.5, -0.4, 0.9),
    (2.3, 0.7, 0.6),
    (1.4, 1.6, 1.0),
    (0.4, 0.9, 0.7),
)
QUICK_TARGETS = TARGETS[:2]
SPEED = 0.3  # [m/s] mean speed of the gripper along each line
MIN_LEG_TIME = 2.0  # [s] shortest line
TOLERANCE = 0.02  # [m] position error that ends a reach
HOLD_TIME = 0.2  # [s] the error must stay under the tolerance this long
EE_GAIN = 4.0  # [1/s] end-effector task gain
JOINT_LIMIT_GAIN = 2.0  # [1/s] gain of the joint-limit potential
JOINT_MARGIN = 0.05  # [rad, m] distance kept from each joint limit (QPs)
BLEND_TIME = 0.5  # [s] beta^2 switch between modes


def build(
    robot: MobileManipulator,
    level: str = "velocity",
    quick: bool = False,
    ee_gain: float = EE_GAIN,
    joint_limit_gain: float = JOINT_LIMIT_GAIN,
    speed: float = SPEED,
    tolerance: float = TOLERANCE,
    **_: Any,
) -> Episode:
    """The episode: tasks, modes, trajectories (see the module docstring).

    Args:
        robot: The TIAGo preset.
        level: ``"velocity"`` or ``"torque"``.
        quick: Two targets instead of four.
        ee_gain: End-effector task gain [1/s].
        joint_limit_gain: Joint-limit potential gain [1/s].
        speed: Mean gripper speed along each line [m/s].
        tolerance: Position error that ends a reach [m].
    """
    frame = PRESETS[robot.name].end_effector if robot.name in PRESETS else "ee"
    q0 = home_configuration(robot)
    targets = QUICK_TARGETS if quick else TARGETS
    limits = [
        *motor_limits(robot, level),
        JointPositionLimit(robot, margin=JOINT_MARGIN),
    ]
    potential = JointLimitPotential(
        robot, gain=joint_limit_gain, weight=1e-2, priority=1
    )
    modes, transitions, followers = [], [], []
    for k, target in enumerate(targets, start=1):
        task = FrameTask(
            robot,
            frame,
            axes="position",
            gain=ee_gain,
            name=f"ee_{k}",
            priority=0,
        )
        goal = np.asarray(target, dtype=float)

        def line(state: RobotState, goal: np.ndarray = goal) -> MinimumJerkTrajectory:
            start = state.frame_placement(frame).translation
            duration = max(MIN_LEG_TIME, float(np.linalg.norm(goal - start)) / speed)
            return MinimumJerkTrajectory(
                pin.SE3(np.eye(3), start), pin.SE3(np.eye(3), goal), duration
            )

        follower = TrajectoryFollower(task, line, label=f"reach_{k}")
        followers.append(follower)
        modes.append(Mode(f"reach_{k}", tasks=[task, potential], constraints=limits))
        done = FromCallable(_finished(follower), name=f"line {k} covered")
        nxt = f"reach_{k + 1}" if k < len(targets) else "done"
        transitions.append(
            Transition(
                f"reach_{k}",
                nxt,
                when=done & TaskErrorBelow(task, tolerance).held_for(HOLD_TIME),
            )
        )
    modes.append(
        Mode("done", tasks=[modes[-1].tasks[0], potential], constraints=limits)
    )
    mission = Mission(modes, transitions, initial="reach_1", blend_time=BLEND_TIME)
    return Episode(
        robot=robot,
        q0=q0,
        mission=mission,
        hook=HookGroup(followers),
        tracked_tasks=tuple(f"ee_{k}" for k in range(1, len(targets) + 1)),
        success_modes=("done",),
        metadata={"targets": [list(t) for t in targets]},
    )


def _finished(follower: TrajectoryFollower) -> Callable[[Any], bool]:
    """A condition callable: the follower's line has been covered."""

    def finished(context: Any) -> bool:
        return follower.finished

    return finished


SCENARIO = Scenario(
    name="reach_on_the_move",
    summary="tiago (2,0): 4 targets beyond arm reach while driving, joint limits kept",
    robot="tiago",
    build=build,
    duration=40.0,
    quick_duration=20.0,
    levels=("velocity",),
    params={
        "ee_gain": EE_GAIN,
        "joint_limit_gain": JOINT_LIMIT_GAIN,
        "speed": SPEED,
        "tolerance": TOLERANCE,
    },
)
