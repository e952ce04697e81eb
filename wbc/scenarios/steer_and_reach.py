r"""steer_and_reach: a (1,2) base must steer before its arm can reach the target.

``twin_steer_ur5`` has one mobility degree (u_mobp = v) and two independently
steered wheels: its platform can only move along the direction its wheels
set, :math:`\dot\xi_p = R(\theta)\Sigma(\beta_c) v` (eq. 13). The target lies
ahead and to the left, beyond the UR5's reach; with the wheels straight the
base can only drive forward, and the end-effector task cannot steer them by
itself (the steering angles do not move the gripper: their columns of
:math:`\bar J = JS` are zero). So the mission steers first, as the paper's
extended task vector :math:`z = [\xi; \beta_c]` allows (eq. 14–17):

1. ``steer``: a :class:`~wbc.tasks.SteeringTask` turns both steered wheels to
   the bearing of the target, :math:`\beta_{front} = \beta_{rear} = \psi`,
   which makes the base translate towards it; the arm holds its posture;
2. ``reach``: the gripper follows a minimum-jerk line to the target while
   the steering holds; a posture potential keeps the arm near its start, so
   the base carries the gripper;
3. ``done``.

Quick version: a target 1 m closer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.mission import FromCallable, Mission, Mode, TaskErrorBelow, Transition
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.robots.presets import PRESETS, home_configuration
from wbc.scenarios.building_blocks import frame_pose, motor_limits
from wbc.scenarios.hooks import TrajectoryFollower
from wbc.scenarios.posture_potential import PosturePotential
from wbc.scenarios.scenario import Scenario
from wbc.simulation.runner import Episode
from wbc.tasks import FrameTask, PostureTask, SteeringTask
from wbc.trajectories import MinimumJerkTrajectory

TARGET_OFFSET = np.array([1.7, 1.5, 0.1])  # [m] from the gripper's start
QUICK_TARGET_OFFSET = np.array([1.0, 0.85, 0.1])  # [m]
SPEED = 0.3  # [m/s] mean gripper speed along the line
STEERING_GAIN = 3.0  # [1/s]
STEERING_TOLERANCE = 0.02  # [rad]
EE_GAIN = 4.0  # [1/s]
POSTURE_GAIN = 2.0  # [1/s]
TOLERANCE = 0.02  # [m]


def build(
    robot: MobileManipulator,
    level: str = "velocity",
    quick: bool = False,
    ee_gain: float = EE_GAIN,
    steering_gain: float = STEERING_GAIN,
    **_: Any,
) -> Episode:
    """The episode (see the module docstring).

    Args:
        robot: The twin_steer_ur5 preset (any (1,2) or (2,1) robot works).
        level: ``"velocity"`` or ``"torque"``.
        quick: The closer target.
        ee_gain: Gripper task gain [1/s].
        steering_gain: Steering task gain [1/s].
    """
    frame = PRESETS[robot.name].end_effector
    q0 = home_configuration(robot)
    start = frame_pose(robot, q0, frame).translation
    goal = start + (QUICK_TARGET_OFFSET if quick else TARGET_OFFSET)
    bearing = float(np.arctan2(goal[1] - start[1], goal[0] - start[0]))
    limits = motor_limits(robot, level)
    steering = SteeringTask(
        robot, target=np.full(robot.delta_st, bearing), gain=steering_gain
    )
    q_arm = robot.arm_positions(q0)
    hold_arm = PostureTask(robot, target=q_arm, gain=POSTURE_GAIN, name="arm_hold")
    potential = PosturePotential(
        robot, q_arm, gain=POSTURE_GAIN, weight=1e-2, priority=1
    )
    task = FrameTask(robot, frame, axes="position", gain=ee_gain, name="gripper")

    def line(state: RobotState) -> MinimumJerkTrajectory:
        p = state.frame_placement(frame).translation
        duration = max(2.0, float(np.linalg.norm(goal - p)) / SPEED)
        return MinimumJerkTrajectory(
            pin.SE3(np.eye(3), p), pin.SE3(np.eye(3), goal), duration
        )

    follower = TrajectoryFollower(task, line, label="gripper", final_marker=True)
    mission = Mission(
        [
            Mode("steer", [steering, hold_arm], limits),
            Mode("reach", [task, steering, potential], limits),
            Mode("done", [task, steering, potential], limits),
        ],
        [
            Transition(
                "steer",
                "reach",
                when=TaskErrorBelow(steering, STEERING_TOLERANCE).held_for(0.2),
            ),
            Transition(
                "reach",
                "done",
                when=FromCallable(_finished(follower), name="line covered")
                & TaskErrorBelow(task, TOLERANCE),
            ),
        ],
        initial="steer",
        blend_time=0.4,
    )
    return Episode(
        robot=robot,
        q0=q0,
        mission=mission,
        hook=follower,
        tracked_tasks=("gripper",),
        success_modes=("done",),
        metadata={"bearing": bearing, "goal": goal.tolist()},
    )


def _finished(follower: TrajectoryFollower) -> Callable[[Any], bool]:
    def finished(context: Any) -> bool:
        return follower.finished

    return finished


SCENARIO = Scenario(
    name="steer_and_reach",
    summary="twin_steer_ur5 (1,2): steer both wheels to the target's bearing, reach",
    robot="twin_steer_ur5",
    build=build,
    duration=20.0,
    quick_duration=15.0,
    levels=("velocity", "torque"),
    params={"ee_gain": EE_GAIN, "steering_gain": STEERING_GAIN},
)
