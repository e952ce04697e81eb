"""Shared fixtures: small synthetic robots of all five Campion types.

``make_test_robot(delta_mob, delta_st)`` mounts a 3-joint arm (yaw, pitch,
pitch; reach 0.65 m from the shoulder) built in code on a small platform of
the requested type. Everything is cheap to build and to evaluate, so tests
can afford hundreds of random states per robot.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pinocchio as pin
import pytest

from wbc.model import (
    CenteredWheel,
    FixedWheel,
    MobileManipulator,
    OffCenteredWheel,
    Platform,
    RobotState,
    SwedishWheel,
)
from wbc.model.dynamics import forward_dynamics

CAMPION_TYPES = [(3, 0), (2, 0), (2, 1), (1, 1), (1, 2)]  # (delta_mob, delta_st)

ARM_LINKS = (0.35, 0.30)  # [m] upper arm, forearm
ARM_TOOL = 0.05  # [m] wrist to end-effector frame "ee"
ARM_REACH = ARM_LINKS[1] + ARM_TOOL + ARM_LINKS[0]  # [m] from the shoulder
ARM_VELOCITY_LIMIT = np.array([2.0, 2.0, 2.5])  # [rad/s]
ARM_TORQUE_LIMIT = np.array([40.0, 60.0, 30.0])  # [N m]
ARM_POSITION_LIMIT = np.array([2.8, 1.8, 2.5])  # [rad] symmetric
ARM_BASE_HEIGHT = 0.15  # [m] from the arm mount to the shoulder axis

_SPIN = dict(radius=0.1, mass=1.0, spin_velocity_limit=12.0, spin_torque_limit=15.0)
_STEER = dict(
    steering_velocity_limit=4.0, steering_torque_limit=15.0, steering_mass=0.5
)


def make_arm() -> pin.Model:
    """A 3-joint arm: yaw about z, then two pitches about y; frame ``ee`` at the tip."""
    model = pin.Model()
    model.name = "arm3"
    axes = [pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRY()]
    offsets = [
        np.zeros(3),
        np.array([0.0, 0.0, ARM_BASE_HEIGHT]),
        np.array([0.0, 0.0, ARM_LINKS[0]]),
    ]
    masses = [2.0, 1.5, 1.0]
    lengths = [ARM_BASE_HEIGHT, ARM_LINKS[0], ARM_LINKS[1]]
    parent = 0
    for i, (joint, offset, mass, length) in enumerate(
        zip(axes, offsets, masses, lengths, strict=True)
    ):
        jid = model.addJoint(
            parent,
            joint,
            pin.SE3(np.eye(3), offset),
            f"arm_joint{i + 1}",
            max_effort=np.array([ARM_TORQUE_LIMIT[i]]),
            max_velocity=np.array([ARM_VELOCITY_LIMIT[i]]),
            min_config=np.array([-ARM_POSITION_LIMIT[i]]),
            max_config=np.array([ARM_POSITION_LIMIT[i]]),
        )
        com = np.array([0.0, 0.0, length / 2])
        inertia = pin.Inertia(
            mass, com, np.diag([1.0, 1.0, 0.2]) * mass * length**2 / 12
        )
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        joint_frame = model.addJointFrame(jid, -1)
        model.addBodyFrame(f"arm_link{i + 1}", jid, pin.SE3.Identity(), joint_frame)
        parent = jid
    tip = pin.SE3(np.eye(3), np.array([0.0, 0.0, ARM_LINKS[1] + ARM_TOOL]))
    model.addFrame(
        pin.Frame("ee", parent, model.nframes - 1, tip, pin.FrameType.OP_FRAME)
    )
    return model


def make_platform(delta_mob: int, delta_st: int) -> Platform:
    """A small platform of the given Campion type, every DoF actuated."""
    half = math.pi / 2
    if (delta_mob, delta_st) == (3, 0):  # four mecanum wheels, "X" rollers
        quarter = math.pi / 4
        wheels = [
            SwedishWheel(
                f"w{k}", alpha=a, ell=0.3, beta=half - a, roller_angle=g, **_SPIN
            )
            for k, (a, g) in enumerate(
                [
                    (quarter, -quarter),
                    (-quarter, quarter),
                    (3 * quarter, quarter),
                    (-3 * quarter, -quarter),
                ]
            )
        ]
    elif (delta_mob, delta_st) == (2, 0):  # differential drive + passive castor
        wheels = [
            FixedWheel("left", alpha=half, ell=0.2, beta=0.0, **_SPIN),
            FixedWheel("right", alpha=-half, ell=0.2, beta=math.pi, **_SPIN),
            OffCenteredWheel(
                "castor",
                alpha=math.pi,
                ell=0.25,
                beta=0.0,
                d=0.04,
                driven=False,
                steering_motor=False,
                **_SPIN,
                **_STEER,
            ),
        ]
    elif (delta_mob, delta_st) == (2, 1):  # tricycle: steered drive + driven castors
        wheels = [
            CenteredWheel("front", alpha=0.0, ell=0.3, beta=half, **_SPIN, **_STEER),
            OffCenteredWheel(
                "rear_left",
                alpha=math.radians(150),
                ell=0.25,
                beta=0.0,
                d=0.04,
                steering_motor=False,
                **_SPIN,
                **_STEER,
            ),
            OffCenteredWheel(
                "rear_right",
                alpha=math.radians(-150),
                ell=0.25,
                beta=0.0,
                d=0.04,
                steering_motor=False,
                **_SPIN,
                **_STEER,
            ),
        ]
    elif (delta_mob, delta_st) == (1, 1):  # car-like: driven rear axle, steered front
        wheels = [
            FixedWheel("rear_left", alpha=half, ell=0.2, beta=0.0, **_SPIN),
            FixedWheel("rear_right", alpha=-half, ell=0.2, beta=math.pi, **_SPIN),
            CenteredWheel(
                "front", alpha=0.0, ell=0.4, beta=half, driven=False, **_SPIN, **_STEER
            ),
        ]
    elif (delta_mob, delta_st) == (1, 2):  # two steered drive wheels + castors
        wheels = [
            CenteredWheel("front", alpha=0.0, ell=0.3, beta=half, **_SPIN, **_STEER),
            CenteredWheel(
                "rear", alpha=math.pi, ell=0.3, beta=-half, **_SPIN, **_STEER
            ),
            OffCenteredWheel(
                "left",
                alpha=half,
                ell=0.2,
                beta=0.0,
                d=0.04,
                driven=False,
                steering_motor=False,
                **_SPIN,
                **_STEER,
            ),
            OffCenteredWheel(
                "right",
                alpha=-half,
                ell=0.2,
                beta=0.0,
                d=0.04,
                driven=False,
                steering_motor=False,
                **_SPIN,
                **_STEER,
            ),
        ]
    else:
        raise ValueError(f"not a feasible type: {(delta_mob, delta_st)}")
    return Platform(wheels, mass=20.0, name="platform")


@functools.cache
def make_test_robot(delta_mob: int, delta_st: int) -> MobileManipulator:
    """A cached 3-joint-arm mobile manipulator of type (delta_mob, delta_st)."""
    platform = make_platform(delta_mob, delta_st)
    placement = pin.SE3(np.eye(3), np.array([0.05, 0.0, 0.35]))
    return MobileManipulator.from_arm(
        platform, make_arm(), placement, name=f"arm3_{delta_mob}{delta_st}"
    )


def arm_home(robot: MobileManipulator) -> np.ndarray:
    """A configuration with the test arm bent (away from singularities)."""
    q = robot.neutral()
    if robot.n_arm == 3 and robot.model.existJointName("arm_joint2"):
        for name, value in (("arm_joint2", 0.6), ("arm_joint3", 1.0)):
            q[robot.model.joints[robot.model.getJointId(name)].idx_q] = value
    return q


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(42)


@pytest.fixture(params=CAMPION_TYPES, ids=lambda t: f"type{t[0]}{t[1]}")
def robot(request: pytest.FixtureRequest) -> MobileManipulator:
    """Each of the five synthetic test robots in turn."""
    return make_test_robot(*request.param)


def torque_loop(robot, controller, tasks, constraints, q, ticks, dt, u=None):
    """Closed loop at torque level: semi-implicit Euler on the reduced dynamics.

    Yields ``(state, command, status)`` each tick, from q and u (default rest).
    """
    u = np.zeros(robot.nu) if u is None else np.array(u, dtype=float)
    for _ in range(ticks):
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, constraints, dt)
        yield state, command, status
        u = u + dt * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, state.S @ u * dt)
