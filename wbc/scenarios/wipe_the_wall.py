r"""wipe_the_wall: TIAGo Pro (3,0, mecanum) wipes a wall with a regulated normal force.

Torque level, on the dynamic simulator with a spring–damper wall
(:class:`~wbc.simulation.environment.ContactSurface`, k = 5000 N/m). Seven
modes, each switch logged with its reason:

1. ``approach``: the base drives to the wall while the gripper, pointing at the
   wall, moves to a point 3 cm in front of it (two minimum-jerk lines);
2. ``contact``: the gripper moves slowly into the wall until the measured
   force exceeds 2 N;
3. ``press``: a force task (:class:`MeasuredForceTask`) drives the normal
   force to 10 N while the gripper holds its other five coordinates, until
   the force has stayed within 1 N of its target for 0.3 s;
4. ``wipe``: the force task holds 10 N along the wall's normal while the
   gripper's other five coordinates follow a horizontal line on the wall
   (paper eq. 25 with :math:`\bar B^T f_c`, the measured force, friction
   included);
5. ``release``: the gripper pulls back 8 cm; the mode ends once the force has
   stayed under 0.2 N for 0.3 s;
6. ``retreat``: the base drives back to its start, the arm holds the posture
   it has when the mode starts;
7. ``done``.

The left arm holds its posture throughout; a joint-limit potential with
damping takes the rest of the redundancy. Quick version: a 15 cm wipe in 2 s
instead of 30 cm in 4 s, and shorter approach, pull-back and retreat lines.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from wbc.constraints import JointPositionLimit
from wbc.mission import (
    ElapsedTime,
    ForceAbove,
    ForceBelow,
    FromCallable,
    Mission,
    Mode,
    TaskErrorBelow,
    Transition,
)
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.robots.presets import PRESETS, home_configuration
from wbc.scenarios.building_blocks import frame_pose, motor_limits
from wbc.scenarios.hooks import (
    HookGroup,
    TargetOnEntry,
    TrajectoryFollower,
    platform_target,
)
from wbc.scenarios.measured_force_task import MeasuredForceTask
from wbc.scenarios.scenario import Scenario, Timing
from wbc.simulation.environment import ContactSurface, Environment
from wbc.simulation.runner import Episode
from wbc.tasks import (
    FrameTask,
    JointLimitPotential,
    PlatformTask,
    PostureTask,
)
from wbc.trajectories import MinimumJerkTrajectory

WALL_X = 1.5  # [m] the wall is the plane x = WALL_X, facing the robot
WALL_STIFFNESS = 5000.0  # [N/m]
WALL_DAMPING = 50.0  # [N s/m]
WALL_FRICTION = 0.3  # [] Coulomb
BASE_STANDOFF = 0.62  # [m] base origin to wall while wiping
PRE_CONTACT_GAP = 0.03  # [m] gripper to wall at the end of the approach
PUSH_DEPTH = 0.01  # [m] how far behind the wall the contact line aims
PUSH_TIME = 2.0  # [s] duration of the contact line
TARGET_FORCE = 10.0  # [N]
CONTACT_FORCE = 2.0  # [N] measured force that ends the contact mode
FORCE_TOLERANCE = 1.0  # [N] press until the force is this close to its target
RELEASE_FORCE = 0.2  # [N] force under which the gripper is free
WIPE_LENGTH = 0.30  # [m] along -y
WIPE_TIME = 4.0  # [s]
QUICK_WIPE = (0.15, 2.0)  # [m], [s]
APPROACH_TIME = 4.0  # [s]
RETREAT_TIME = 3.0  # [s]
PULL_TIME = 1.5  # [s]
QUICK_TIMES = (3.0, 2.0, 1.0)  # [s] approach, retreat, pull back (quick version)
PULL_BACK = 0.08  # [m]
EE_GAIN = 6.0  # [1/s] (torque level: kp = 36 1/s^2, kd = 12 1/s)
FORCE_GAIN = 8.0  # [1/s] of the force task (kp = 64 1/s^2)
PLATFORM_GAIN = 3.0  # [1/s]
POSTURE_GAIN = 3.0  # [1/s]
BLEND_TIME = 0.3  # [s]
# arm posture with the gripper pointing forward (x) at about 0.8 m height
READY_POSTURE = {
    "torso_lift_joint": 0.2,
    "arm_left_2_joint": -0.3,
    "arm_left_4_joint": -1.5,
    "arm_right_1_joint": -1.268,
    "arm_right_2_joint": -1.106,
    "arm_right_3_joint": 0.089,
    "arm_right_4_joint": -2.076,
    "arm_right_5_joint": -0.503,
    "arm_right_6_joint": 0.519,
    "arm_right_7_joint": -1.597,
}
TOOL_ROTATION = pin.exp3(np.array([0.0, np.pi / 2, 0.0]))  # tool z along +x


def ready_configuration(robot: MobileManipulator) -> np.ndarray:
    """Home configuration with the arms in :data:`READY_POSTURE`."""
    q = home_configuration(robot)
    for joint, value in READY_POSTURE.items():
        if robot.model.existJointName(joint):
            q[robot.model.joints[robot.model.getJointId(joint)].idx_q] = value
    return q


def build(
    robot: MobileManipulator,
    level: str = "torque",
    quick: bool = False,
    target_force: float = TARGET_FORCE,
    ee_gain: float = EE_GAIN,
    force_gain: float = FORCE_GAIN,
    **_: Any,
) -> Episode:
    """The episode (see the module docstring).

    Args:
        robot: The TIAGo Pro preset.
        level: ``"torque"`` (the only level with contact dynamics) or
            ``"velocity"`` (force measured from the wall's spring at the
            gripper's position, no dynamics).
        quick: The short wipe.
        target_force: Normal force to hold while wiping [N].
        ee_gain: Gain of the gripper pose task [1/s].
        force_gain: Gain of the force task [1/s].
    """
    frame = PRESETS[robot.name].end_effector
    q0 = ready_configuration(robot)
    start = frame_pose(robot, q0, frame)
    wipe_length, wipe_time = QUICK_WIPE if quick else (WIPE_LENGTH, WIPE_TIME)
    approach_time, retreat_time, pull_time = (
        QUICK_TIMES if quick else (APPROACH_TIME, RETREAT_TIME, PULL_TIME)
    )
    normal = np.array([1.0, 0.0, 0.0])  # direction the gripper pushes
    wall = ContactSurface(
        "wall",
        point=[WALL_X, 0.0, 0.0],
        normal=-normal,
        frames=(frame,),
        stiffness=WALL_STIFFNESS,
        damping=WALL_DAMPING,
        friction=WALL_FRICTION,
    )
    environment = Environment(surfaces=(wall,))
    height = float(start.translation[2])
    y0 = float(start.translation[1])
    pre_contact = np.array([WALL_X - PRE_CONTACT_GAP, y0, height])
    base_goal = np.array([WALL_X - BASE_STANDOFF, 0.0, 0.0])

    limits = [*motor_limits(robot, level), JointPositionLimit(robot, margin=0.03)]
    left = [j for j in robot.arm_joint_names if "left" in j]
    q_arm = robot.arm_positions(q0)
    names = list(robot.arm_joint_names)
    left_posture = PostureTask(
        robot,
        target=[q_arm[names.index(j)] for j in left],
        joints=left,
        gain=POSTURE_GAIN,
        priority=1,
        name="left_arm",
    )
    arm_posture = PostureTask(
        robot, target=q_arm, gain=POSTURE_GAIN, priority=1, name="arm_posture"
    )
    potential = JointLimitPotential(robot, gain=1.0, weight=1e-2, priority=2)
    platform = PlatformTask(
        robot, target=[0.0, 0.0, 0.0], gain=PLATFORM_GAIN, priority=1
    )
    reach = FrameTask(robot, frame, target=start, gain=ee_gain, name="gripper")
    slide = FrameTask(
        robot,
        frame,
        axes=("y", "z", "rx", "ry", "rz"),
        gain=ee_gain,
        name="gripper_on_wall",
    )
    force = MeasuredForceTask(
        robot,
        frame,
        normal=normal,
        target_force=target_force,
        stiffness=WALL_STIFFNESS,
        gain=force_gain,
        name="normal_force",
    )

    def pose(p: np.ndarray) -> pin.SE3:
        return pin.SE3(TOOL_ROTATION, np.asarray(p, dtype=float))

    def current(state: RobotState) -> np.ndarray:
        return np.array(state.frame_placement(frame).translation)

    approach_ee = TrajectoryFollower(
        reach,
        lambda s: MinimumJerkTrajectory(
            pin.SE3(s.frame_placement(frame)), pose(pre_contact), approach_time
        ),
        label="gripper",
    )
    approach_base = TrajectoryFollower(
        platform,
        lambda s: MinimumJerkTrajectory(
            pin.SE3(np.eye(3), np.array([*s.platform_pose[:2], 0.0])),
            pin.SE3(np.eye(3), base_goal),
            approach_time,
        ),
        apply=platform_target(platform),
        label="base",
    )
    push = FrameTask(robot, frame, gain=ee_gain, name="gripper_push")
    push_line = TrajectoryFollower(
        push,
        lambda s: MinimumJerkTrajectory(
            pose(current(s)),
            pose(current(s) + (PRE_CONTACT_GAP + PUSH_DEPTH) * normal),
            PUSH_TIME,
        ),
        label="push",
        delay=BLEND_TIME,
    )
    hold = FrameTask(
        robot,
        frame,
        axes=("y", "z", "rx", "ry", "rz"),
        gain=ee_gain,
        name="gripper_hold",
    )
    hold_point = TrajectoryFollower(
        hold,
        lambda s: MinimumJerkTrajectory(pose(current(s)), pose(current(s)), 0.1),
        label="press",
    )
    wipe_line = TrajectoryFollower(
        slide,
        lambda s: MinimumJerkTrajectory(
            pose(current(s)),
            pose(current(s) - np.array([0.0, wipe_length, 0.0])),
            wipe_time,
        ),
        label="wipe",
        delay=BLEND_TIME,
        final_marker=True,
    )
    pull = FrameTask(robot, frame, gain=ee_gain, name="gripper_pull")
    pull_line = TrajectoryFollower(
        pull,
        lambda s: MinimumJerkTrajectory(
            pose(current(s)), pose(current(s) - PULL_BACK * normal), pull_time
        ),
        label="pull",
        delay=BLEND_TIME,
    )
    retreat_base = PlatformTask(
        robot, target=[0.0, 0.0, 0.0], gain=PLATFORM_GAIN, priority=1, name="retreat"
    )
    retreat_line = TrajectoryFollower(
        retreat_base,
        lambda s: MinimumJerkTrajectory(
            pin.SE3(np.eye(3), np.array([*s.platform_pose[:2], 0.0])),
            pin.SE3(np.eye(3), np.zeros(3)),
            retreat_time,
        ),
        apply=platform_target(retreat_base),
        label="retreat",
        delay=BLEND_TIME,
    )

    def covered(follower: TrajectoryFollower, name: str) -> FromCallable:
        return FromCallable(lambda ctx: follower.finished, name=f"{name} covered")

    common = [left_posture, potential]
    modes = [
        Mode("approach", [reach, platform, *common], limits),
        Mode("contact", [push, platform, *common], limits),
        Mode("press", [force, hold, platform, *common], limits),
        Mode("wipe", [force, slide, platform, *common], limits),
        Mode("release", [pull, platform, *common], limits),
        Mode("retreat", [retreat_base, arm_posture, potential], limits),
        Mode("done", [retreat_base, arm_posture, potential], limits),
    ]
    transitions = [
        Transition(
            "approach",
            "contact",
            when=covered(approach_ee, "approach line")
            & TaskErrorBelow(reach, 0.01).held_for(0.2),
        ),
        Transition("contact", "press", when=ForceAbove(CONTACT_FORCE, normal)),
        Transition(
            "press",
            "wipe",
            when=(
                ForceAbove(target_force - FORCE_TOLERANCE, normal)
                & ForceBelow(target_force + FORCE_TOLERANCE, normal)
            ).held_for(0.3),
        ),
        Transition(
            "wipe", "release", when=covered(wipe_line, "wipe line") & ElapsedTime(0.1)
        ),
        Transition(
            "release",
            "retreat",
            when=ForceBelow(RELEASE_FORCE, normal).held_for(0.3)
            & covered(pull_line, "pull-back line"),
        ),
        Transition(
            "retreat",
            "done",
            when=covered(retreat_line, "retreat line")
            & TaskErrorBelow(retreat_base, 0.02),
        ),
    ]
    mission = Mission(modes, transitions, initial="approach", blend_time=BLEND_TIME)
    return Episode(
        robot=robot,
        q0=q0,
        mission=mission,
        environment=environment,
        hook=HookGroup(
            [
                TargetOnEntry(arm_posture, lambda s: s.arm_positions),
                approach_ee,
                approach_base,
                push_line,
                hold_point,
                wipe_line,
                pull_line,
                retreat_line,
            ]
        ),
        tracked_tasks=(
            "gripper",
            "gripper_push",
            "gripper_hold",
            "gripper_on_wall",
            "gripper_pull",
        ),
        success_modes=("done",),
        contact_frame=frame,
        metadata={"target_force": target_force, "force_task": force.name},
    )


SCENARIO = Scenario(
    name="wipe_the_wall",
    summary=(
        "tiago_pro (3,0) at torque level: approach, contact, press, 10 N wipe, "
        "release, retreat"
    ),
    robot="tiago_pro",
    build=build,
    duration=25.0,
    quick_duration=20.0,
    levels=("torque",),
    timing={"torque": Timing(0.002, 2), "velocity": Timing(0.01)},
    params={"target_force": TARGET_FORCE, "ee_gain": EE_GAIN, "force_gain": FORCE_GAIN},
)
