"""Errors at construction (issue 7, item 1): one WbcError subclass per kind, and a
message that names the offending input. Extends tests/test_model_errors.py and
tests/test_mission.py (which cover the model and mission names)."""

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import make_arm, make_platform, make_test_robot

from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
    ObstacleAvoidance,
)
from wbc.controllers import (
    ClosedFormController,
    HierarchicalQPController,
    WeightedQPController,
    available_solvers,
)
from wbc.exceptions import (
    ConstraintDefinitionError,
    ControllerDefinitionError,
    FrameNotFound,
    JointNotFound,
    MissionDefinitionError,
    ModelDefinitionError,
    TaskDefinitionError,
    UnsupportedWheelSet,
    WbcError,
)
from wbc.mission import ElapsedTime, Mission, Mode, TaskErrorBelow, Transition
from wbc.mission.arbitration import ArbitratedPotential
from wbc.model import (
    CenteredWheel,
    FixedWheel,
    MobileManipulator,
    OffCenteredWheel,
    Platform,
)
from wbc.simulation.kinematic_simulator import KinematicSimulator
from wbc.tasks import (
    FrameTask,
    JointLimitPotential,
    Obstacle,
    PlatformTask,
    PostureTask,
    RobotBody,
    SteeringTask,
)

R20 = make_test_robot(2, 0)
R12 = make_test_robot(1, 2)
HALF = math.pi / 2
SPHERE = Obstacle.sphere(0.1, [1.0, 0.0, 0.5])


def check(error, needles, build):
    """``build()`` raises ``error`` (a WbcError) naming every needle."""
    assert issubclass(error, WbcError)
    with pytest.raises(error) as info:
        build()
    for needle in needles:
        assert needle in str(info.value), (needle, str(info.value))


# ------------------------------------------------------------ unknown names
NAMES = {
    "frame task": (FrameNotFound, ["'eef'", "ee"], lambda: FrameTask(R20, "eef")),
    "robot body": (
        FrameNotFound,
        ["'arm_lnk2'", "arm_link2"],
        lambda: ObstacleAvoidance(R20, [RobotBody("arm_lnk2")], [SPHERE]),
    ),
    "posture joint": (
        JointNotFound,
        ["'arm_jiont2'", "arm_joint2"],
        lambda: PostureTask(R20, joints=["arm_jiont2"]),
    ),
    "damper joint": (
        JointNotFound,
        ["'arm_joint4'", "arm_joint3"],
        lambda: JointPositionLimit(R20, joints=["arm_joint4"]),
    ),
    "potential joint": (
        JointNotFound,
        ["'armjoint1'", "arm_joint1"],
        lambda: JointLimitPotential(R20, joints=["armjoint1"]),
    ),
    "posture mapping": (
        TaskDefinitionError,
        ["'arm_jiont1'", "arm_joint1"],
        lambda: PostureTask(R20, target={"arm_jiont1": 0.1}),
    ),
}


@pytest.mark.parametrize("case", NAMES, ids=str)
def test_unknown_frames_and_joints_list_close_names(case):
    check(*NAMES[case])


# ------------------------------------------------------------ wheel sets
def axle():
    return [
        FixedWheel("left", alpha=HALF, ell=0.2),
        FixedWheel("right", alpha=-HALF, ell=0.2, beta=math.pi),
    ]


WHEEL_SETS = {
    "no wheel": ([], ["no"]),
    "two axles": (
        [FixedWheel("a", alpha=0.0, ell=0.3), FixedWheel("b", alpha=1.0, ell=0.3)],
        ["'a'", "'b'", "rank C1f = 2", "one axle"],
    ),
    "three steered": (
        [CenteredWheel(f"c{i}", alpha=2.0 * i, ell=0.3) for i in range(3)],
        ["3 centred", "delta_st <= 2"],
    ),
    "steered wheel on the axle": (
        [*axle(), CenteredWheel("c", alpha=HALF, ell=0.4)],
        ["'c'", "axle"],
    ),
    "steered wheels at one point": (
        [
            CenteredWheel("a", alpha=0.0, ell=0.3),
            CenteredWheel("b", alpha=0.0, ell=0.3),
        ],
        ["'a'", "'b'", "share one point"],
    ),
    "no mobility left": (
        [
            *axle(),
            CenteredWheel("c", alpha=0.0, ell=0.4),
            CenteredWheel("d", alpha=math.pi, ell=0.4),
        ],
        ["rank C1fc = 3", "no mobility"],
    ),
}


@pytest.mark.parametrize("case", WHEEL_SETS, ids=str)
def test_an_infeasible_wheel_set_says_why(case):
    wheels, needles = WHEEL_SETS[case]
    check(UnsupportedWheelSet, needles, lambda: Platform(wheels))


# ------------------------------------------------------------ sizes
SIZES = {
    "task weight": (
        TaskDefinitionError,
        ["weight", "3 entries", "(2,)"],
        lambda: FrameTask(R20, "ee", axes="position", weight=[1.0, 2.0]),
    ),
    "motor limits": (
        ConstraintDefinitionError,
        ["motor_velocity_limit", f"({R20.n_motors})", "(2,)"],
        lambda: MotorVelocityLimit(R20, rate_max=[1.0, 2.0]),
    ),
    "acceleration limits": (
        ConstraintDefinitionError,
        ["motor_acceleration_limit", "(4,)"],
        lambda: MotorAccelerationLimit(R20, np.ones(4)),
    ),
    "posture target": (
        TaskDefinitionError,
        ["posture", "target", "3 entries"],
        lambda: PostureTask(R20, target=[0.1]),
    ),
    "frame target": (
        TaskDefinitionError,
        ["frame:ee", "target", "(2,)"],
        lambda: FrameTask(R20, "ee", [1.0, 2.0], axes="position"),
    ),
    "steering target": (
        TaskDefinitionError,
        ["steering", "2 finite angles"],
        lambda: SteeringTask(R12, target=[0.1]),
    ),
    "platform target": (
        TaskDefinitionError,
        ["platform", "target", "3 finite"],
        lambda: PlatformTask(R20, target=[1.0, 2.0]),
    ),
    "simulator q0": (
        ModelDefinitionError,
        ["q0", f"({R20.nq},)"],
        lambda: KinematicSimulator(R20, np.zeros(3)),
    ),
    "metric": (
        ControllerDefinitionError,
        ["metric", "(2, 3)"],
        lambda: ClosedFormController(metric=np.ones((2, 3))),
    ),
}


@pytest.mark.parametrize("case", SIZES, ids=str)
def test_wrong_sizes_name_the_input_and_the_size_expected(case):
    check(*SIZES[case])


def test_wrong_state_sizes_name_q_and_u():
    from wbc.model import RobotState

    check(
        ModelDefinitionError, ["q must", f"({R20.nq},)"], lambda: RobotState(R20, [0])
    )
    check(
        ModelDefinitionError,
        ["u must", f"({R20.nu},)"],
        lambda: RobotState(R20, R20.neutral(), np.zeros(2)),
    )


# ------------------------------------------------------------ signs and finiteness
BAD_NUMBERS = {
    "weight 0": (TaskDefinitionError, ["weight"], lambda: PostureTask(R20, weight=0.0)),
    "weight nan": (
        TaskDefinitionError,
        ["weight", "nan"],
        lambda: PostureTask(R20, weight=np.nan),
    ),
    "gain < 0": (
        TaskDefinitionError,
        ["gain", "-1"],
        lambda: PostureTask(R20, gain=-1),
    ),
    "gain inf": (
        TaskDefinitionError,
        ["gain", "inf"],
        lambda: PostureTask(R20, gain=np.inf),
    ),
    "kd nan": (TaskDefinitionError, ["kd"], lambda: FrameTask(R20, "ee", kd=np.nan)),
    "velocity limit 0": (
        ConstraintDefinitionError,
        ["motor_velocity_limit", "> 0"],
        lambda: MotorVelocityLimit(R20, rate_max=0.0),
    ),
    "torque limit inf": (
        ConstraintDefinitionError,
        ["motor_torque_limit", "inf"],
        lambda: MotorTorqueLimit(R20, torque_max=np.inf),
    ),
    "acceleration limit < 0": (
        ConstraintDefinitionError,
        ["motor_acceleration_limit"],
        lambda: MotorAccelerationLimit(R20, -1.0),
    ),
    "damper gain nan": (
        ConstraintDefinitionError,
        ["gain", "nan"],
        lambda: JointPositionLimit(R20, gain=np.nan),
    ),
    "scale < 0": (
        ConstraintDefinitionError,
        ["scale", "-1"],
        lambda: MotorVelocityLimit(R20, scale=-1),
    ),
    "damping nan": (
        ControllerDefinitionError,
        ["damping", "nan"],
        lambda: WeightedQPController(damping=np.nan),
    ),
    "damping text": (
        ControllerDefinitionError,
        ["damping", "'x'"],
        lambda: HierarchicalQPController(damping="x"),
    ),
    "alpha_s_max 0": (
        ControllerDefinitionError,
        ["alpha_s_max"],
        lambda: ClosedFormController(alpha_s_max=0.0),
    ),
    "torque weight < 0": (
        ControllerDefinitionError,
        ["torque_weight"],
        lambda: ClosedFormController(torque_weight=[-1.0]),
    ),
    "torque weight nan": (
        ControllerDefinitionError,
        ["torque_weight"],
        lambda: WeightedQPController(torque_weight=[np.nan]),
    ),
    "metric not positive": (
        ControllerDefinitionError,
        ["metric", "positive definite"],
        lambda: ClosedFormController(metric=-np.eye(3)),
    ),
    "time step 0": (
        ModelDefinitionError,
        ["dt", "0.0"],
        lambda: KinematicSimulator(R20, R20.neutral(), dt=0.0),
    ),
    "time step nan": (
        ModelDefinitionError,
        ["dt", "nan"],
        lambda: KinematicSimulator(R20, R20.neutral(), dt=np.nan),
    ),
    "blend time nan": (
        MissionDefinitionError,
        ["blend_time"],
        lambda: Mission([Mode("a")], [], "a", blend_time=np.nan),
    ),
    "elapsed time < 0": (
        MissionDefinitionError,
        ["seconds", "-1"],
        lambda: ElapsedTime(-1.0),
    ),
    "tolerance nan": (
        MissionDefinitionError,
        ["tolerance", "nan"],
        lambda: TaskErrorBelow(PostureTask(R20), np.nan),
    ),
    "wheel radius 0": (
        ModelDefinitionError,
        ["'w'", "radius"],
        lambda: FixedWheel("w", radius=0.0),
    ),
    "castor offset nan": (
        ModelDefinitionError,
        ["'w'", "offset d"],
        lambda: OffCenteredWheel("w", d=np.nan),
    ),
    "obstacle radius 0": (
        TaskDefinitionError,
        ["radius", "0.0"],
        lambda: Obstacle.sphere(0.0, [1.0, 0.0, 0.0]),
    ),
}


@pytest.mark.parametrize("case", BAD_NUMBERS, ids=str)
def test_non_positive_or_non_finite_parameters_are_named(case):
    check(*BAD_NUMBERS[case])


# ------------------------------------------------------------ lower above upper
def robot_with_inverted_limits():
    """A fresh robot whose arm_joint2 limits are swapped after it was built."""
    placement = pin.SE3(np.eye(3), np.array([0.05, 0.0, 0.35]))
    robot = MobileManipulator.from_arm(make_platform(2, 0), make_arm(), placement)
    index = robot.model.joints[robot.model.getJointId("arm_joint2")].idx_q
    robot.model.lowerPositionLimit[index] = 1.0
    robot.model.upperPositionLimit[index] = -1.0
    return robot


def test_a_robot_model_with_a_lower_limit_above_the_upper_one_is_named():
    arm = make_arm()
    index = arm.joints[arm.getJointId("arm_joint2")].idx_q
    arm.lowerPositionLimit[index], arm.upperPositionLimit[index] = 1.0, -1.0
    placement = pin.SE3(np.eye(3), np.array([0.05, 0.0, 0.35]))
    check(
        ModelDefinitionError,
        ["arm_joint2"],
        lambda: MobileManipulator.from_arm(make_platform(2, 0), arm, placement),
    )


def test_a_lower_limit_above_the_upper_one_is_named():
    robot = robot_with_inverted_limits()
    check(
        ConstraintDefinitionError,
        ["arm_joint2", "lower position limit above the upper"],
        lambda: JointPositionLimit(robot),
    )
    check(
        TaskDefinitionError,
        ["arm_joint2", "lower position limit above the upper"],
        lambda: JointLimitPotential(robot),
    )
    check(
        MissionDefinitionError,
        ["release_at=0.8", "activate_at=0.5"],
        lambda: ArbitratedPotential(
            PostureTask(R20), lambda s: 0.0, activate_at=0.5, release_at=0.8
        ),
    )
    check(
        ConstraintDefinitionError,
        ["influence_distance", "0.1 <= 0.5"],
        lambda: ObstacleAvoidance(
            R20,
            [RobotBody("ee")],
            [SPHERE],
            safety_distance=0.5,
            influence_distance=0.1,
        ),
    )
    check(
        ConstraintDefinitionError,
        ["margin 10.0", "empty range"],
        lambda: JointPositionLimit(R20, margin=10.0),
    )


# ------------------------------------------------------------ NaN or inf anywhere
NON_FINITE = {
    "frame target": lambda v: FrameTask(R20, "ee", [1.0, v, 0.5], axes="position"),
    "frame pose": lambda v: FrameTask(
        R20, "ee", pin.SE3(np.eye(3), np.array([v, 0, 0]))
    ),
    "frame velocity": lambda v: FrameTask(
        R20, "ee", [1.0, 0.0, 0.5], axes="position"
    ).set_target([1.0, 0.0, 0.5], velocity=[v, 0.0, 0.0]),
    "posture target": lambda v: PostureTask(R20, target=[0.0, v, 0.0]),
    "steering target": lambda v: SteeringTask(R12, target=[0.0, v]),
    "platform target": lambda v: PlatformTask(R20, target=[0.0, v, 0.0]),
    "wheel beta": lambda v: FixedWheel("w", beta=v),
    "platform com": lambda v: Platform(axle(), com=(0.0, v, 0.1)),
    "obstacle centre": lambda v: Obstacle.sphere(0.1, [v, 0.0, 0.0]),
    "arm torque limit": lambda v: MobileManipulator(
        R20.model,
        R20.platform,
        arm_torque_limit=[v] * R20.n_arm,
        platform_frame=R20.platform_frame,
    ),
    "simulator q0": lambda v: KinematicSimulator(R20, np.full(R20.nq, v)),
    "damper margin": lambda v: JointPositionLimit(R20, margin=v),
    "singular threshold": lambda v: ClosedFormController(singular_threshold=v),
    "regularization": lambda v: WeightedQPController(regularization=v),
}


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf], ids=str)
@pytest.mark.parametrize("case", NON_FINITE, ids=str)
def test_nan_or_inf_in_any_target_or_parameter_is_rejected(case, value):
    with pytest.raises(WbcError) as info:
        NON_FINITE[case](value)
    text = str(info.value).lower()
    assert any(word in text for word in ("finite", "nan", "inf", "> 0", ">= 0"))


# ------------------------------------------------------------ solvers
@pytest.mark.parametrize(
    "controller_class", [WeightedQPController, HierarchicalQPController]
)
def test_an_unknown_solver_lists_the_installed_ones(controller_class):
    check(
        ControllerDefinitionError,
        ["'quadprogg'", *available_solvers()],
        lambda: controller_class(solver="quadprogg"),
    )


# ------------------------------------------------------------ missions
def test_mission_errors_are_wbc_errors_naming_the_mode():
    check(
        MissionDefinitionError,
        ["'reech'", "'reach'"],
        lambda: Mission(
            [Mode("reach"), Mode("done")],
            [Transition("reach", "reech", when=ElapsedTime(1.0))],
            "reach",
        ),
    )
    check(
        MissionDefinitionError,
        ["initial mode 'start'", "'reach'"],
        lambda: Mission([Mode("reach")], [], initial="start"),
    )
