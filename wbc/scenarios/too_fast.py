r"""too_fast: a car-like (1,1) base asked to move its gripper faster than it can.

The gripper of ``car_panda`` follows a 4 m straight line (with a sideways
offset, so the car must steer) at a cruise speed of 2 m/s, while the rear
wheels top out at 12 rad/s × 0.1 m = 1.2 m/s and the arm can only help for a
moment. The simulated motors saturate (the command is scaled into the rated
speeds), so a controller that asks for too much falls behind its reference.

The redundancy pulls the arm back to its start posture (a posture potential),
so the base carries the gripper; the closed form's :math:`\alpha_s` (§IV.B)
is the fraction of that redundancy term the motors can still afford. With
trajectory adaptation on (§IV.C), an :math:`\alpha_s` under 0.3 slows the line's clock,
:math:`\dot s = r \in [0.05, 1]`, so the reference stays where the robot can
follow, on the same path: the run takes longer than the nominal 2.5 s but the
motors stay within their limits. With it off the reference runs away,
:math:`\alpha_s` falls to 0 and the tracking error grows.

Modes: ``follow`` (the line) then ``arrived`` once the line is covered and the
error is under 2 cm. Quick version: a 2.4 m line.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.mission import (
    FromCallable,
    Mission,
    Mode,
    TaskErrorBelow,
    TrajectoryAdaptation,
    Transition,
)
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.robots.presets import PRESETS, home_configuration
from wbc.scenarios.building_blocks import frame_pose, motor_limits
from wbc.scenarios.hooks import TrajectoryFollower
from wbc.scenarios.posture_potential import PosturePotential
from wbc.scenarios.scenario import Scenario
from wbc.simulation.runner import Episode
from wbc.tasks import FrameTask
from wbc.trajectories import LineTrajectory, SmoothConstantSpeedTimeLaw

LINE = np.array([4.0, 0.6, 0.0])  # [m] from the gripper's start, world axes
QUICK_LINE = np.array([2.4, 0.36, 0.0])  # [m]
SPEED = 2.0  # [m/s] nominal cruise speed of the gripper
RAMP_TIME = 0.5  # [s] smooth start and stop of the line's time law
EE_GAIN = 5.0  # [1/s]
POSTURE_GAIN = 4.0  # [1/s] pulls the arm back to its start posture
TOLERANCE = 0.02  # [m]
SPEED_MARGIN = 0.9  # [] controllers keep the motors under 90 % of their rated speed
ADAPTATION = dict(  # paper §IV.C: slow down while alpha_s < 0.3
    threshold=0.3,
    recovery_threshold=0.6,
    min_rate=0.05,
    slow_down_time=0.05,
    recovery_time=0.5,
    measure_time_constant=0.0,
)


def nominal_duration(length: float, speed: float = SPEED) -> float:
    """Duration [s] of a line of ``length`` [m] at cruise ``speed`` [m/s]."""
    return length / speed + RAMP_TIME


def build(
    robot: MobileManipulator,
    level: str = "velocity",
    quick: bool = False,
    adaptation: bool = True,
    speed: float = SPEED,
    ee_gain: float = EE_GAIN,
    posture_gain: float = POSTURE_GAIN,
    **_: Any,
) -> Episode:
    r"""The episode (see the module docstring).

    Args:
        robot: The car_panda preset.
        level: ``"velocity"`` or ``"torque"``.
        quick: The 2.4 m line.
        adaptation: Slow the line down while :math:`\alpha_s` is low.
        speed: Nominal cruise speed of the gripper [m/s].
        ee_gain: Gripper task gain [1/s].
        posture_gain: Gain of the posture potential [1/s].
    """
    frame = PRESETS[robot.name].end_effector
    q0 = home_configuration(robot)
    start = frame_pose(robot, q0, frame)
    offset = QUICK_LINE if quick else LINE
    length = float(np.linalg.norm(offset))
    duration = nominal_duration(length, speed)
    line = LineTrajectory(
        pin.SE3(np.eye(3), start.translation),
        pin.SE3(np.eye(3), start.translation + offset),
        SmoothConstantSpeedTimeLaw(duration, RAMP_TIME),
    )
    adapt = TrajectoryAdaptation(**ADAPTATION) if adaptation else None  # type: ignore[arg-type]
    task = FrameTask(robot, frame, axes="position", gain=ee_gain, name="gripper")
    potential = PosturePotential(
        robot,
        robot.arm_positions(q0),
        gain=posture_gain,
        weight=1e-2,
        priority=1,
    )
    follower = TrajectoryFollower(
        task, line, adaptation=adapt, label="gripper", final_marker=True
    )
    limits = motor_limits(robot, level, velocity_scale=SPEED_MARGIN)
    mission = Mission(
        [
            Mode("follow", [task, potential], limits),
            Mode("arrived", [task, potential], limits),
        ],
        [
            Transition(
                "follow",
                "arrived",
                when=FromCallable(_finished(follower), name="line covered")
                & TaskErrorBelow(task, TOLERANCE),
            )
        ],
        initial="follow",
        blend_time=0.2,
    )
    return Episode(
        robot=robot,
        q0=q0,
        mission=mission,
        hook=follower,
        adaptation=adapt,
        tracked_tasks=("gripper",),
        success_modes=("arrived",),
        actuator_saturation=True,
        metadata={
            "nominal_duration": duration,
            "line_direction": (offset / length).tolist(),
            "adaptation": adaptation,
        },
    )


def _finished(follower: TrajectoryFollower) -> Callable[[Any], bool]:
    def finished(context: Any) -> bool:
        return follower.finished

    return finished


def path_direction_error(
    positions: np.ndarray, direction: np.ndarray, dt: float, min_speed: float
) -> np.ndarray:
    """Angle [rad] between the gripper's velocity and the path, where it moves.

    Args:
        positions: Gripper positions (T, 3) [m].
        direction: Unit direction of the path (3,).
        dt: Sampling period [s].
        min_speed: Samples slower than this [m/s] are left out.
    """
    v = np.diff(positions, axis=0) / dt
    speed = np.linalg.norm(v, axis=1)
    moving = speed > min_speed
    cos = (v[moving] @ direction) / speed[moving]
    return np.arccos(np.clip(cos, -1.0, 1.0))


def gripper_positions(robot: MobileManipulator, qs: np.ndarray) -> np.ndarray:
    """Gripper positions (T, 3) [m] along a run's configurations."""
    frame = PRESETS[robot.name].end_effector
    return np.array(
        [
            RobotState(robot, q, np.zeros(robot.nu)).frame_placement(frame).translation
            for q in qs
        ]
    )


SCENARIO = Scenario(
    name="too_fast",
    summary=(
        "car_panda (1,1): gripper line at 2 m/s, wheels top out at 1.2 m/s; "
        "alpha_s and trajectory slow-down"
    ),
    robot="car_panda",
    build=build,
    duration=15.0,
    quick_duration=10.0,
    levels=("velocity",),
    params={
        "adaptation": True,
        "speed": SPEED,
        "ee_gain": EE_GAIN,
        "posture_gain": POSTURE_GAIN,
    },
)
