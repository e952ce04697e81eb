"""Bad model input raises a WbcError that names the wrong thing (issue 7, item 1)."""

import math

import numpy as np
import pytest

import wbc.robots
from wbc.exceptions import (
    FrameNotFound,
    JointNotFound,
    ModelDefinitionError,
    PresetNotFound,
    UnsupportedWheelSet,
    WbcError,
)
from wbc.model import FixedWheel, Platform, RobotState
from wbc.model.urdf_import import UrdfWheel, load_urdf_robot


@pytest.fixture(scope="module")
def tiago():
    return wbc.robots.load("tiago")


def test_unknown_frame_lists_close_names(tiago):
    with pytest.raises(FrameNotFound) as info:
        tiago.frame_id("arm_tool_lnk")
    assert "'arm_tool_lnk'" in str(info.value) and "arm_tool_link" in str(info.value)
    assert isinstance(info.value, WbcError)


def test_unknown_joint_lists_close_names(tiago):
    with pytest.raises(JointNotFound, match="arm_1_joint"):
        tiago.joint_id("arm_1_joit")


def test_unknown_wheel_joint_in_a_urdf_spec_is_named():
    import example_robot_data as erd

    urdf = erd.load("tiago").urdf
    with pytest.raises(JointNotFound, match="wheel_lft_joint.*wheel_left_joint"):
        load_urdf_robot(urdf, {"l": UrdfWheel("fixed", "wheel_lft_joint")})


def test_state_sizes_are_checked(tiago):
    with pytest.raises(
        ModelDefinitionError, match=rf"q must have shape \({tiago.nq},\)"
    ):
        RobotState(tiago, np.zeros(3))
    with pytest.raises(
        ModelDefinitionError, match=rf"u must have shape \({tiago.nu},\)"
    ):
        RobotState(tiago, tiago.neutral(), np.zeros(tiago.nu + 1))


def test_wrong_arm_limit_sizes_are_named(tiago):
    from wbc.model import MobileManipulator

    with pytest.raises(ModelDefinitionError, match="arm_velocity_limit"):
        MobileManipulator(
            tiago.model,
            tiago.platform,
            arm_velocity_limit=[1.0, 2.0],
            platform_frame=tiago.platform_frame,
        )
    with pytest.raises(ModelDefinitionError, match="arm_torque_limit"):
        MobileManipulator(
            tiago.model,
            tiago.platform,
            arm_torque_limit=[np.nan] * tiago.n_arm,
            platform_frame=tiago.platform_frame,
        )


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        (dict(radius=0.0), "radius"),
        (dict(mass=-1.0), "mass"),
        (dict(ell=-0.1), "ell"),
        (dict(beta=math.inf), "beta"),
        (dict(spin_velocity_limit=0.0), "spin_velocity_limit"),
    ],
)
def test_bad_wheel_parameters_name_the_parameter(kwargs, needle):
    with pytest.raises(ModelDefinitionError, match=needle):
        FixedWheel("w", **kwargs)


def test_bad_platform_parameters_are_named():
    wheels = [
        FixedWheel("l", alpha=math.pi / 2, ell=0.2),
        FixedWheel("r", alpha=-math.pi / 2, ell=0.2, beta=math.pi),
    ]
    with pytest.raises(ModelDefinitionError, match="mass"):
        Platform(wheels, mass=0.0)
    with pytest.raises(ModelDefinitionError, match="inertia"):
        Platform(wheels, inertia=-np.eye(3))
    with pytest.raises(ModelDefinitionError, match="com"):
        Platform(wheels, com=(0.0, np.nan, 0.0))
    with pytest.raises(ModelDefinitionError, match="unique"):
        Platform([FixedWheel("a"), FixedWheel("a")])
    with pytest.raises(UnsupportedWheelSet):
        Platform(
            [FixedWheel("a", alpha=0.0, ell=0.3), FixedWheel("b", alpha=1.0, ell=0.3)]
        )


def test_unknown_preset_is_named():
    with pytest.raises(PresetNotFound, match="'pr3'.*closest: pr2"):
        wbc.robots.load("pr3")


def test_a_non_numeric_posture_target_is_a_task_error(tiago):
    from wbc.exceptions import TaskDefinitionError
    from wbc.tasks import PostureTask

    with pytest.raises(TaskDefinitionError, match="target must be numeric"):
        PostureTask(tiago, target=["up"] * tiago.n_arm)
