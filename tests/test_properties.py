"""Property tests (issue 7, item 5), >= 200 examples each: random wheel
geometries, random task stacks, weights and limits (feasible or not), random
bad inputs. Properties: a named WbcError at construction, never an exception in
the loop, a finite command within the motor limits."""

import logging
import math

import numpy as np
import pytest
from conftest import CAMPION_TYPES, arm_home, make_test_robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wbc.constraints import (
    Constraint,
    Inequality,
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.controllers import (
    ClosedFormController,
    HierarchicalQPController,
    WeightedQPController,
)
from wbc.exceptions import WbcError
from wbc.model import (
    CenteredWheel,
    FixedWheel,
    OffCenteredWheel,
    Platform,
    RobotState,
    SwedishWheel,
)
from wbc.model.platform import FEASIBLE_TYPES
from wbc.tasks import FrameTask, JointLimitPotential, PlatformTask, PostureTask

EXAMPLES = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
DT = 0.01  # [s]
angle = st.floats(-math.pi, math.pi)


@pytest.fixture(autouse=True)
def quiet_fallbacks():
    """The controllers log each safe-command fallback; hundreds here."""
    logging.disable(logging.WARNING)
    yield
    logging.disable(logging.NOTSET)


# ------------------------------------------------------------ wheel geometries
@st.composite
def wheel(draw, index):
    kind = draw(st.sampled_from(["fixed", "centred", "castor", "swedish"]))
    common = dict(alpha=draw(angle), ell=draw(st.floats(0.0, 0.6)), beta=draw(angle))
    name = f"w{index}"
    if kind == "fixed":
        return FixedWheel(name, **common)
    if kind == "centred":
        return CenteredWheel(name, **common)
    if kind == "castor":
        return OffCenteredWheel(name, d=draw(st.floats(0.01, 0.1)), **common)
    return SwedishWheel(name, roller_angle=draw(st.floats(-1.3, 1.3)), **common)


@st.composite
def wheel_set(draw):
    count = draw(st.integers(1, 4))
    return [draw(wheel(i)) for i in range(count)]


@EXAMPLES
@given(wheel_set(), st.lists(angle, min_size=4, max_size=4))
def test_any_wheel_set_gives_a_feasible_type_or_says_why(wheels, steering):
    try:
        platform = Platform(wheels)
    except WbcError as error:
        assert str(error)  # named: UnsupportedWheelSet says why
        return
    assert platform.type in FEASIBLE_TYPES
    Sigma = platform.mobility_basis(np.array(steering[: platform.n_steered]))
    assert Sigma.shape == (3, platform.delta_mob) and np.all(np.isfinite(Sigma))


# ------------------------------------------------------------ bad inputs
BAD_NUMBER = [0.0, -1.0, -1e-9, math.nan, math.inf, -math.inf, "x"]
BAD_TARGET = [math.nan, math.inf, -math.inf, "x"]


def constructors(robot):
    """name -> (build(value), values it must reject)."""
    return {
        "task gain": (lambda v: PostureTask(robot, gain=v), BAD_NUMBER[1:]),
        "task weight": (lambda v: PostureTask(robot, weight=v), BAD_NUMBER),
        "frame target": (
            lambda v: FrameTask(robot, "ee", [v, 0.0, 0.5], axes="position"),
            BAD_TARGET,
        ),
        "velocity limit": (
            lambda v: MotorVelocityLimit(robot, rate_max=v),
            BAD_NUMBER,
        ),
        "torque limit": (lambda v: MotorTorqueLimit(robot, torque_max=v), BAD_NUMBER),
        "acceleration limit": (
            lambda v: MotorAccelerationLimit(robot, v),
            BAD_NUMBER,
        ),
        "damper gain": (lambda v: JointPositionLimit(robot, gain=v), BAD_NUMBER),
        "alpha_s_max": (lambda v: ClosedFormController(alpha_s_max=v), BAD_NUMBER),
        "torque weight": (
            lambda v: WeightedQPController(torque_weight=[v]),
            BAD_NUMBER,
        ),
        "platform mass": (
            lambda v: Platform(robot.platform.wheels, mass=v),
            BAD_NUMBER,
        ),
        "wheel radius": (lambda v: FixedWheel("w", radius=v), BAD_NUMBER),
    }


NAMES = sorted(constructors(make_test_robot(2, 0)))


@EXAMPLES
@given(st.sampled_from(CAMPION_TYPES), st.sampled_from(NAMES), st.data())
def test_bad_inputs_raise_a_named_wbc_error(kind, which, data):
    robot = make_test_robot(*kind)
    build, values = constructors(robot)[which]
    value = data.draw(st.sampled_from(values))
    with pytest.raises(WbcError) as info:
        build(value)
    assert str(info.value)


# ------------------------------------------------------------ the loop
class RandomRows(Constraint):
    """Random rows G u <= h, feasible or not (h may be negative)."""

    def __init__(self, G, h, relaxable):
        super().__init__("random_rows", priority=2, relaxable=relaxable)
        self.G, self.h = G, h

    def compute_inequalities(self, state, dt):
        return Inequality(self.G, self.h)


CONTROLLERS = [ClosedFormController, WeightedQPController, HierarchicalQPController]


@st.composite
def problem(draw):
    kind = draw(st.sampled_from(CAMPION_TYPES))
    robot = make_test_robot(*kind)
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    q = robot.random_configuration(rng) if draw(st.booleans()) else arm_home(robot)
    state0 = RobotState(robot, q)
    rates = np.abs(state0.motor_rate_map @ rng.normal(size=robot.nu)) + 1e-9
    u = (
        rng.normal(size=robot.nu)
        * draw(st.floats(0.0, 0.9))
        / np.max(rates / robot.motor_velocity_limit)
    )
    tasks = []
    for priority in range(draw(st.integers(1, 3))):
        hand = state0.frame_placement("ee").translation
        choice = draw(st.sampled_from(["frame", "posture", "platform", "potential"]))
        weight = draw(st.floats(1e-3, 1e3))
        gain = draw(st.floats(0.0, 50.0))
        if choice == "frame":
            target = hand + rng.normal(size=3) * draw(st.floats(0.0, 5.0))
            tasks.append(
                FrameTask(
                    robot,
                    "ee",
                    target,
                    axes="position",
                    weight=weight,
                    gain=gain,
                    priority=priority,
                    name=f"frame{priority}",
                )
            )
        elif choice == "posture":
            tasks.append(
                PostureTask(
                    robot,
                    target=rng.uniform(-3, 3, robot.n_arm),
                    weight=weight,
                    gain=gain,
                    priority=priority,
                    name=f"posture{priority}",
                )
            )
        elif choice == "platform":
            tasks.append(
                PlatformTask(
                    robot,
                    target=rng.uniform(-3, 3, 3),
                    weight=weight,
                    gain=gain,
                    priority=priority,
                    name=f"platform{priority}",
                )
            )
        else:
            tasks.append(
                JointLimitPotential(
                    robot, gain=gain, priority=priority, name=f"potential{priority}"
                )
            )
    velocity = MotorVelocityLimit(robot, scale=draw(st.floats(0.05, 1.0)))
    torque = MotorTorqueLimit(robot, scale=draw(st.floats(0.5, 1.0)))
    constraints = [
        velocity,
        torque,
        JointPositionLimit(robot, gain=draw(st.floats(1, 200))),
    ]
    if draw(st.booleans()):
        constraints.append(MotorAccelerationLimit(robot, draw(st.floats(0.5, 500.0))))
    if draw(st.booleans()):  # random rows, often infeasible, relaxed first
        # (a non-relaxable one may legitimately win over the relaxable motor
        # velocity limit: tests/test_reliability_loop.py covers that case)
        m = draw(st.integers(1, 4))
        constraints.append(
            RandomRows(
                rng.normal(size=(m, robot.nu)), rng.normal(size=m), relaxable=True
            )
        )
    return robot, RobotState(robot, q, u), tasks, constraints, velocity, torque


@EXAMPLES
@given(problem(), st.sampled_from(CONTROLLERS), st.sampled_from(["velocity", "torque"]))
def test_the_loop_never_raises_and_keeps_the_motor_limits(data, controller, level):
    robot, state, tasks, constraints, velocity, torque = data
    if level == "torque":  # from rest: a moving state may need more torque to
        state = state.with_u(np.zeros(robot.nu))  # stay within its speeds
    command, status = controller(level=level).compute_command(
        state, tasks, constraints, DT
    )
    assert command.is_finite()
    assert math.isfinite(status.alpha_s)
    if not status.ok:
        assert status.message
    rates = np.abs(state.motor_rate_map @ command.u)
    assert np.all(rates <= velocity.rate_max + 1e-7), status.message
    if command.torque is not None:
        assert np.all(np.abs(command.torque) <= torque.torque_max + 1e-7)
    if controller is ClosedFormController and not status.ok:
        assert any(
            word in status.message for word in ("violates", "braking", "saturates")
        ), status.message
