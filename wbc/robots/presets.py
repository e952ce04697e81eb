"""The preset robots and how each is built.

=============== ====== =====================================================
preset          type   platform (arm)
=============== ====== =====================================================
tiago           (2,0)  differential drive, 2 fixed driven wheels (torso + 7-DoF arm)
tiago_pro       (3,0)  4 mecanum wheels (torso + two 7-DoF arms)
pr2             (3,0)  4 powered castors (torso + two 7-DoF arms + head)
trike_panda     (2,1)  1 steered driven wheel, 2 rear castors with driven spins (Panda)
car_panda       (1,1)  car-like: driven rear axle, steered front wheel (Panda)
twin_steer_ur5  (1,2)  2 steered driven wheels, 2 passive castors (UR5)
=============== ====== =====================================================

Modelling decisions, stated:

- tiago: example-robot-data's TIAGo has no caster joints; the passive casters
  are ignored (they carry no constraint in the paper's model either when
  treated as free castors). Head and hand joints are locked. Wheel limits
  10.15 rad/s and 6 N·m from the URDF; arm limits from the URDF.
- tiago_pro: the URDF has no rollers; roller angles ±π/4 in the usual "X"
  pattern are assumed. Grippers and head locked. Wheel limits 13.12 rad/s and
  6 N·m from the URDF.
- pr2: the URDF marks casters fixed and puts the two wheels of each caster side
  by side on the steering axis. A caster with no trail steers like a centred
  wheel (making the base (1,2)); PR2's powered casters behave as
  omnidirectional, so each caster is modelled as one off-centred wheel with a
  trail d = 0.049 m (the URDF's wheel offset), its spin and steering both
  driven. Wheel limits are assumed: spin 12.7 rad/s (1 m/s at r = 0.079 m),
  steering 10 rad/s; torques from the URDF (100 N·m, marked "alpha tested").
  PR2's arms hang on a spring counterbalance that carries their weight; the
  URDF has none, and with its 30 N·m the shoulder-lift motors could not hold
  the arm (gravity reaches 52 N·m there). Until passive springs are modelled,
  the shoulder-lift joints are rated at PR2_COUNTERBALANCE_FACTOR = 2 times
  the URDF's effort (60 N·m), which covers the arm's weight everywhere in
  its range; every other arm joint keeps the URDF's rating.
- synthetic wheels (assumed): spin 12 rad/s and 20 N·m, steering 3 rad/s and
  15 N·m; Panda and UR5 joint limits from their URDFs (the Panda's fingers
  are locked).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.exceptions import PresetNotFound
from wbc.model.platform import Platform
from wbc.model.robot import MobileManipulator
from wbc.model.urdf_import import UrdfWheel, load_urdf_robot
from wbc.model.wheel import CenteredWheel, FixedWheel, OffCenteredWheel

_SPIN: dict[str, Any] = dict(
    spin_velocity_limit=12.0, spin_torque_limit=20.0, radius=0.1, mass=1.5
)
_STEER: dict[str, Any] = dict(
    steering_velocity_limit=3.0, steering_torque_limit=15.0, steering_mass=0.8
)


@dataclass(frozen=True)
class PresetInfo:
    """A preset: how to build it and what to call its main end effector.

    Attributes:
        name: Preset name.
        description: One line for tables.
        build: Function building the robot.
        end_effector: Main end-effector frame.
        arm_home: Arm joint name → home position [rad or m] (others at 0).
    """

    name: str
    description: str
    build: Callable[[], MobileManipulator]
    end_effector: str
    arm_home: dict[str, float]


def _erd(name: str):  # type: ignore[no-untyped-def]
    import example_robot_data as erd

    return erd.load(name)


def _package_dirs(robot) -> list[str]:  # type: ignore[no-untyped-def]
    urdf = Path(str(robot.urdf)).resolve()
    parts = urdf.parts
    if "example-robot-data" in parts:
        i = parts.index("example-robot-data")
        return [str(Path(*parts[:i]))]
    return [str(urdf.parent)]


def _urdf_of(robot) -> str:  # type: ignore[no-untyped-def]
    return str(robot.urdf)


def _lock(names: list[str], keep: Callable[[str], bool]) -> list[str]:
    return [n for n in names if not keep(n)]


def _build_tiago() -> MobileManipulator:
    robot = _erd("tiago")
    names = [n for n in robot.model.names[1:] if not n.startswith("wheel")]
    keep = {"torso_lift_joint"} | {f"arm_{i}_joint" for i in range(1, 8)}
    wheels = {
        "wheel_left": UrdfWheel("fixed", "wheel_left_joint"),
        "wheel_right": UrdfWheel("fixed", "wheel_right_joint"),
    }
    return load_urdf_robot(
        _urdf_of(robot),
        wheels,
        _package_dirs(robot),
        locked_joints=_lock(names, keep.__contains__),
        name="tiago",
    )


def _build_tiago_pro() -> MobileManipulator:
    robot = _erd("tiago_pro")
    names = [n for n in robot.model.names[1:] if not n.startswith("wheel")]

    def keep(n: str) -> bool:
        return n == "torso_lift_joint" or (
            n.startswith("arm_") and n.endswith("_joint")
        )

    quarter = math.pi / 4
    wheels = {
        f"wheel_{corner}": UrdfWheel("swedish", f"wheel_{corner}_joint", roller_angle=g)
        for corner, g in [
            ("front_left", -quarter),
            ("front_right", quarter),
            ("rear_left", quarter),
            ("rear_right", -quarter),
        ]
    }
    return load_urdf_robot(
        _urdf_of(robot),
        wheels,
        _package_dirs(robot),
        locked_joints=_lock(names, keep),
        name="tiago_pro",
    )


PR2_COUNTERBALANCE_FACTOR = 2.0  # shoulder-lift rating / URDF effort (see above)


def _build_pr2() -> MobileManipulator:
    robot = _erd("pr2")
    names = [n for n in robot.model.names[1:] if n != "root_joint"]
    arm = (
        "shoulder_pan",
        "shoulder_lift",
        "upper_arm_roll",
        "elbow_flex",
        "forearm_roll",
        "wrist_flex",
        "wrist_roll",
    )
    keep = {"torso_lift_joint", "head_pan_joint", "head_tilt_joint"} | {
        f"{side}_{j}_joint" for side in "lr" for j in arm
    }
    wheels = {
        f"{c}_caster": UrdfWheel(
            "off_centered",
            f"{c}_caster_l_wheel_joint",
            f"{c}_caster_rotation_joint",
            offset=0.049,
            spin_velocity_limit=12.7,
            steering_velocity_limit=10.0,
        )
        for c in ("fl", "fr", "bl", "br")
    }
    urdf, packages = _urdf_of(robot), _package_dirs(robot)
    locked = _lock(names, keep.__contains__)
    as_in_urdf = load_urdf_robot(urdf, wheels, packages, locked, name="pr2")
    torque = as_in_urdf.model.effortLimit[as_in_urdf.idx_v_arm].copy()
    for i, joint in enumerate(as_in_urdf.arm_joint_names):
        if joint.endswith("_shoulder_lift_joint"):  # the counterbalance's share
            torque[i] *= PR2_COUNTERBALANCE_FACTOR
    return load_urdf_robot(
        urdf, wheels, packages, locked, name="pr2", arm_torque_limit=torque
    )


def _panda_arm() -> tuple[pin.Model, pin.GeometryModel]:
    robot = _erd("panda")
    model = robot.model
    fingers = [model.getJointId(n) for n in model.names if "finger" in n]
    arm, (visual,) = pin.buildReducedModel(
        model, [robot.visual_model], fingers, pin.neutral(model)
    )
    return arm, visual


def _ur5_arm() -> tuple[pin.Model, pin.GeometryModel]:
    robot = _erd("ur5")
    return robot.model, robot.visual_model


def _mount(
    platform: Platform,
    arm: tuple[pin.Model, pin.GeometryModel],
    name: str,
    height: float = 0.35,
) -> MobileManipulator:
    placement = pin.SE3(np.eye(3), np.array([0.1, 0.0, height]))
    return MobileManipulator.from_arm(platform, arm[0], placement, arm[1], name=name)


def _build_trike_panda() -> MobileManipulator:
    wheels = [
        CenteredWheel(
            "front", alpha=0.0, ell=0.45, beta=math.pi / 2, **_SPIN, **_STEER
        ),
        OffCenteredWheel(
            "rear_left",
            alpha=math.radians(150),
            ell=0.35,
            beta=0.0,
            d=0.05,
            steering_motor=False,
            **_SPIN,
            **_STEER,
        ),
        OffCenteredWheel(
            "rear_right",
            alpha=math.radians(-150),
            ell=0.35,
            beta=0.0,
            d=0.05,
            steering_motor=False,
            **_SPIN,
            **_STEER,
        ),
    ]
    return _mount(
        Platform(wheels, mass=30.0, name="platform"), _panda_arm(), "trike_panda"
    )


def _build_car_panda() -> MobileManipulator:
    wheels = [
        FixedWheel("rear_left", alpha=math.pi / 2, ell=0.25, beta=0.0, **_SPIN),
        FixedWheel("rear_right", alpha=-math.pi / 2, ell=0.25, beta=math.pi, **_SPIN),
        CenteredWheel(
            "front",
            alpha=0.0,
            ell=0.6,
            beta=math.pi / 2,
            driven=False,
            **_SPIN,
            **_STEER,
        ),
    ]
    return _mount(
        Platform(wheels, mass=35.0, com=(0.3, 0.0, 0.15), name="platform"),
        _panda_arm(),
        "car_panda",
    )


def _build_twin_steer_ur5() -> MobileManipulator:
    wheels = [
        CenteredWheel("front", alpha=0.0, ell=0.4, beta=math.pi / 2, **_SPIN, **_STEER),
        CenteredWheel(
            "rear", alpha=math.pi, ell=0.4, beta=-math.pi / 2, **_SPIN, **_STEER
        ),
        OffCenteredWheel(
            "left",
            alpha=math.pi / 2,
            ell=0.3,
            beta=0.0,
            d=0.04,
            driven=False,
            steering_motor=False,
            **_SPIN,
            **_STEER,
        ),
        OffCenteredWheel(
            "right",
            alpha=-math.pi / 2,
            ell=0.3,
            beta=0.0,
            d=0.04,
            driven=False,
            steering_motor=False,
            **_SPIN,
            **_STEER,
        ),
    ]
    return _mount(
        Platform(wheels, mass=35.0, name="platform"),
        _ur5_arm(),
        "twin_steer_ur5",
        height=0.3,
    )


_PANDA_HOME = {
    "panda_joint2": -0.4,
    "panda_joint4": -2.0,
    "panda_joint6": 1.6,
    "panda_joint7": 0.8,
}
PRESETS: dict[str, PresetInfo] = {
    p.name: p
    for p in [
        PresetInfo(
            "tiago",
            "TIAGo: differential drive, torso + 7-DoF arm",
            _build_tiago,
            "arm_tool_link",
            {
                "torso_lift_joint": 0.15,
                "arm_1_joint": 0.2,
                "arm_2_joint": -0.3,
                "arm_4_joint": 1.5,
                "arm_6_joint": 0.5,
            },
        ),
        PresetInfo(
            "tiago_pro",
            "TIAGo Pro: 4 mecanum wheels, torso + two 7-DoF arms",
            _build_tiago_pro,
            "arm_right_tool_link",
            {
                "torso_lift_joint": 0.15,
                "arm_right_2_joint": 0.3,
                "arm_right_4_joint": 1.0,
                "arm_left_2_joint": 0.3,
                "arm_left_4_joint": 1.0,
            },
        ),
        PresetInfo(
            "pr2",
            "PR2: 4 powered castors, torso + two 7-DoF arms + head",
            _build_pr2,
            "r_gripper_tool_frame",
            {
                "torso_lift_joint": 0.1,
                "r_elbow_flex_joint": -1.0,
                "l_elbow_flex_joint": -1.0,
                "r_shoulder_lift_joint": 0.3,
                "l_shoulder_lift_joint": 0.3,
                "r_wrist_flex_joint": -0.5,
                "l_wrist_flex_joint": -0.5,
            },
        ),
        PresetInfo(
            "trike_panda",
            "tricycle (2,1): steered drive wheel + 2 castors, Panda",
            _build_trike_panda,
            "panda_hand",
            _PANDA_HOME,
        ),
        PresetInfo(
            "car_panda",
            "car-like (1,1): driven rear axle, steered front, Panda",
            _build_car_panda,
            "panda_hand",
            _PANDA_HOME,
        ),
        PresetInfo(
            "twin_steer_ur5",
            "(1,2): two steered drive wheels + 2 castors, UR5",
            _build_twin_steer_ur5,
            "tool0",
            {"shoulder_lift_joint": -1.2, "elbow_joint": 1.5, "wrist_1_joint": -1.8},
        ),
    ]
}


def names() -> list[str]:
    """Names of the presets."""
    return list(PRESETS)


@functools.cache
def _cached(name: str) -> MobileManipulator:
    return PRESETS[name].build()


def load(name: str, fresh: bool = False) -> MobileManipulator:
    """Build (or return the cached) preset robot.

    Args:
        name: One of :func:`names`.
        fresh: Build a new instance instead of the shared cached one.

    Raises:
        PresetNotFound: for an unknown name, listing the presets.
    """
    if name not in PRESETS:
        raise PresetNotFound(name, PRESETS)
    return PRESETS[name].build() if fresh else _cached(name)


def home_configuration(robot: MobileManipulator, name: str | None = None) -> np.ndarray:
    """The preset's home configuration: platform at the origin, arm ready."""
    q = robot.neutral()
    info = PRESETS.get(name or robot.name)
    if info is None:
        return q
    for joint, value in info.arm_home.items():
        if robot.model.existJointName(joint):
            j = robot.model.getJointId(joint)
            jm = robot.model.joints[j]
            if jm.nq == 1:
                q[jm.idx_q] = value
            else:
                q[jm.idx_q : jm.idx_q + 2] = [math.cos(value), math.sin(value)]
    return q
