r"""past_the_pole: PR2 (3,0, powered castors) carries its gripper past a pole.

The right gripper follows a path that runs beside a vertical pole; the
omnidirectional base has to drive along it and sideways around the pole
while the arm keeps the gripper on the path. Two potentials compete for the
redundancy (paper §III.B), chosen by an :class:`~wbc.mission.Arbitrator`
with hysteresis and :math:`\beta^2` switches (§IV.C):

- obstacle repulsion (FIRAS, :class:`~wbc.tasks.ObstacleDistancePotential`)
  between the pole and the base, elbow, forearm and gripper; criticality
  :math:`c_o = (d_0 - d_{min}) / d_0` (0 beyond the influence distance
  :math:`d_0`, 1 in contact), active from 0.35, released under 0.2;
- joint-limit avoidance (:class:`~wbc.tasks.JointLimitPotential`);
  criticality :math:`c_j = \max_i |q_i - \bar q_i| / (\tfrac12 \Delta q_i)`
  (0 at the middle of every range, 1 at a limit), active from 0.72,
  released under 0.62.

The QPs also hold an obstacle velocity damper and joint-limit dampers as hard
constraints (2 cm safety distance); the closed form only has the potentials.
Modes: ``follow`` then ``arrived`` when the path is covered and the gripper
within 2 cm of its end. Quick version: the path ends just past the pole.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from wbc.constraints import JointPositionLimit, ObstacleAvoidance
from wbc.mission import (
    ArbitratedPotential,
    Arbitrator,
    FromCallable,
    Mission,
    Mode,
    TaskErrorBelow,
    Transition,
)
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.robots.presets import PRESETS, home_configuration
from wbc.scenarios.arbitrated_potential import ArbitrationHook, BlendedPotential
from wbc.scenarios.building_blocks import frame_pose, motor_limits, task_obstacles
from wbc.scenarios.hooks import HookGroup, TrajectoryFollower
from wbc.scenarios.scenario import Scenario
from wbc.simulation.environment import Environment, Obstacle
from wbc.simulation.runner import Episode
from wbc.tasks import (
    FrameTask,
    JointLimitPotential,
    ObstacleDistancePotential,
    RobotBody,
)
from wbc.tasks.obstacle import DistanceModel
from wbc.trajectories import SmoothWaypointTrajectory

POLE = Obstacle("pole", "cylinder", (0.06, 2.0), (1.6, -0.55, 1.0))  # [m]
WAYPOINTS = (  # [m] from the gripper's start, world axes
    (0.0, 0.0, 0.0),
    (0.9, -0.15, -0.1),
    (1.9, -0.2, -0.15),
    (2.6, 0.0, -0.15),
)
QUICK_WAYPOINTS = WAYPOINTS[:3]
SPEED = 0.25  # [m/s] mean gripper speed along the path
EE_GAIN = 4.0  # [1/s]
OBSTACLE_GAIN = 0.02  # [1/s per 1/m^3] of the FIRAS potential
JOINT_LIMIT_GAIN = 2.0  # [1/s]
INFLUENCE = 0.35  # [m] d_0 of the obstacle potential and damper
SAFETY = 0.02  # [m] of the obstacle damper (QPs)
TOLERANCE = 0.02  # [m]


def bodies() -> list[RobotBody]:
    """PR2's bodies that can meet the pole: base box, elbow, forearm, gripper."""
    return [
        RobotBody(
            "base_link",
            shape=coal.Box(0.67, 0.67, 0.3),
            placement=pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])),
        ),
        RobotBody("r_elbow_flex_link", radius=0.09),
        RobotBody(
            "r_forearm_link",
            radius=0.07,
            placement=pin.SE3(np.eye(3), np.array([0.15, 0.0, 0.0])),
        ),
        RobotBody("r_gripper_palm_link", radius=0.07),
    ]


def obstacle_criticality(distances: DistanceModel) -> Callable[[RobotState], float]:
    """:math:`c_o = (d_0 - d_{min}) / d_0`, clipped to [0, 1]."""

    def criticality(state: RobotState) -> float:
        d = min(p.distance for p in distances.compute(state))
        return float(np.clip((INFLUENCE - d) / INFLUENCE, 0.0, 1.0))

    return criticality


def joint_limit_criticality(
    robot: MobileManipulator, joints: list[str]
) -> Callable[[RobotState], float]:
    r""":math:`c_j = \max_i |q_i - \bar q_i| / (\Delta q_i / 2)` over ``joints``."""
    lo, hi = robot.arm_position_limits
    names = list(robot.arm_joint_names)
    index = np.array([names.index(j) for j in joints])
    finite = np.isfinite(lo[index]) & np.isfinite(hi[index]) & (hi[index] > lo[index])
    index = index[finite]
    middle = 0.5 * (lo[index] + hi[index])
    half = 0.5 * (hi[index] - lo[index])

    def criticality(state: RobotState) -> float:
        return float(np.max(np.abs(state.arm_positions[index] - middle) / half))

    return criticality


def build(
    robot: MobileManipulator,
    level: str = "velocity",
    quick: bool = False,
    ee_gain: float = EE_GAIN,
    obstacle_gain: float = OBSTACLE_GAIN,
    joint_limit_gain: float = JOINT_LIMIT_GAIN,
    **_: Any,
) -> Episode:
    """The episode (see the module docstring).

    Args:
        robot: The PR2 preset.
        level: ``"velocity"``.
        quick: The path ends just past the pole.
        ee_gain: Gripper task gain [1/s].
        obstacle_gain: Gain of the obstacle potential.
        joint_limit_gain: Gain of the joint-limit potential [1/s].
    """
    frame = PRESETS[robot.name].end_effector
    q0 = home_configuration(robot)
    start = frame_pose(robot, q0, frame).translation
    environment = Environment(obstacles=(POLE,))
    obstacles = task_obstacles(environment)
    points = [start + np.asarray(w) for w in (QUICK_WAYPOINTS if quick else WAYPOINTS)]
    path = SmoothWaypointTrajectory(
        np.array(points), SPEED, corner_radius=0.3, ramp_time=1.0
    )
    right = [j for j in robot.arm_joint_names if j.startswith("r_")]
    obstacle_potential = ObstacleDistancePotential(
        robot,
        bodies(),
        obstacles,
        influence_distance=INFLUENCE,
        gain=obstacle_gain,
        name="obstacle",
    )
    joint_potential = JointLimitPotential(
        robot, joints=right, gain=joint_limit_gain, name="joint_limits"
    )
    blended = BlendedPotential(robot, [obstacle_potential, joint_potential], 1e-2)
    distances = DistanceModel(robot, bodies(), obstacles)
    arbitrator = Arbitrator(
        [
            ArbitratedPotential(
                obstacle_potential,
                obstacle_criticality(distances),
                activate_at=0.35,
                release_at=0.2,
            ),
            ArbitratedPotential(
                joint_potential,
                joint_limit_criticality(robot, right),
                activate_at=0.72,
                release_at=0.62,
            ),
        ],
        blend_time=0.5,
    )
    task = FrameTask(robot, frame, axes="position", gain=ee_gain, name="gripper")
    follower = TrajectoryFollower(task, path, label="gripper", final_marker=True)
    limits = [
        *motor_limits(robot, level),
        JointPositionLimit(robot, margin=0.02),
        ObstacleAvoidance(
            robot,
            bodies(),
            obstacles,
            safety_distance=SAFETY,
            influence_distance=INFLUENCE,
        ),
    ]
    mission = Mission(
        [
            Mode("follow", [task, blended], limits),
            Mode("arrived", [task, blended], limits),
        ],
        [
            Transition(
                "follow",
                "arrived",
                when=FromCallable(_finished(follower), name="path covered")
                & TaskErrorBelow(task, TOLERANCE),
            )
        ],
        initial="follow",
        blend_time=0.3,
    )
    return Episode(
        robot=robot,
        q0=q0,
        mission=mission,
        environment=environment,
        hook=HookGroup([ArbitrationHook(arbitrator, blended), follower]),
        tracked_tasks=("gripper",),
        success_modes=("arrived",),
        distances=distances,
    )


def _finished(follower: TrajectoryFollower) -> Callable[[Any], bool]:
    def finished(context: Any) -> bool:
        return follower.finished

    return finished


SCENARIO = Scenario(
    name="past_the_pole",
    summary=(
        "pr2 (3,0): gripper path past a pole, arbitration between obstacle and "
        "joint-limit potentials"
    ),
    robot="pr2",
    build=build,
    duration=25.0,
    quick_duration=18.0,
    levels=("velocity",),
    params={
        "ee_gain": EE_GAIN,
        "obstacle_gain": OBSTACLE_GAIN,
        "joint_limit_gain": JOINT_LIMIT_GAIN,
    },
)
