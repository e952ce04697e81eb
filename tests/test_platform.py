"""Wheels, platform types and Σ: Campion's classification and the rolling rows."""

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wbc.exceptions import ModelDefinitionError, UnsupportedWheelSet
from wbc.model import (
    CenteredWheel,
    FixedWheel,
    MobileManipulator,
    OffCenteredWheel,
    Platform,
    RobotState,
    SwedishWheel,
)
from wbc.model.builder import add_wheels, build_platform_model


def bare_robot(platform: Platform) -> MobileManipulator:
    model, visual = build_platform_model(platform)
    add_wheels(model, platform, visual)
    return MobileManipulator(model, platform, visual_model=visual, name="bare")


def differential_drive(half_track=0.2, radius=0.1) -> Platform:
    return Platform(
        [
            FixedWheel(
                "left", alpha=math.pi / 2, ell=half_track, beta=0.0, radius=radius
            ),
            FixedWheel(
                "right", alpha=-math.pi / 2, ell=half_track, beta=math.pi, radius=radius
            ),
        ]
    )


def test_differential_drive_by_hand():
    r, b = 0.1, 0.2
    robot = bare_robot(differential_drive(b, r))
    assert robot.platform.type == (2, 0)
    state = RobotState(robot, robot.neutral())
    spin_map = state.S[robot.idx_v_spin][:, robot.idx_u_mobp]  # phi_dot = spin_map u
    # equal spin rates: straight along the rolling direction at v = r phi_dot
    u = np.linalg.solve(spin_map, [3.0, 3.0])
    np.testing.assert_allclose(u, [r * 3.0, 0.0], atol=1e-12)
    # opposite rates: turn in place at omega = r phi_dot / b
    u = np.linalg.solve(spin_map, [-3.0, 3.0])
    np.testing.assert_allclose(u, [0.0, r * 3.0 / b], atol=1e-12)
    v_platform = state.S[robot.idx_v_platform] @ np.r_[u]
    np.testing.assert_allclose(v_platform[:2], 0.0, atol=1e-12)


def contact_point_velocity(robot, state, wheel_index):
    """Velocity [m/s] of the wheel's material point touching the ground (pinocchio)."""
    wheel = robot.platform.wheels[wheel_index]
    fid = robot.frame_id(f"{wheel.name}_wheel")
    placement = state.frame_placement(fid)
    twist = state.frame_velocity(fid)  # at the wheel centre, world axes
    contact = np.array([0.0, 0.0, -wheel.radius])  # from the centre, world axes
    return twist[:3] + np.cross(twist[3:], contact), placement


ALL_KINDS = [
    ("dd", differential_drive()),
    (
        "omni",
        Platform(
            [
                SwedishWheel(f"w{i}", alpha=a, ell=0.3, beta=0.0, roller_angle=g)
                for i, (a, g) in enumerate(
                    [(0.5, 0.6), (2.6, -0.6), (-2.6, 0.6), (-0.5, -0.6)]
                )
            ]
        ),
    ),
    (
        "castors",
        Platform(
            [
                OffCenteredWheel(f"c{i}", alpha=a, ell=0.3, d=0.05)
                for i, a in enumerate([0.7, 2.4, -2.4, -0.7])
            ]
        ),
    ),
    (
        "car",
        Platform(
            [
                FixedWheel("rl", alpha=math.pi / 2, ell=0.2),
                FixedWheel("rr", alpha=-math.pi / 2, ell=0.2, beta=math.pi),
                CenteredWheel("f", alpha=0.0, ell=0.5, beta=math.pi / 2, driven=False),
            ]
        ),
    ),
    (
        "trike",
        Platform(
            [
                CenteredWheel("f", alpha=0.0, ell=0.4, beta=math.pi / 2),
                OffCenteredWheel("l", alpha=2.5, ell=0.3, d=0.04),
                OffCenteredWheel("r", alpha=-2.5, ell=0.3, d=0.04),
            ]
        ),
    ),
    (
        "twin",
        Platform(
            [
                CenteredWheel("f", alpha=0.0, ell=0.4, beta=math.pi / 2),
                CenteredWheel("b", alpha=math.pi, ell=0.4, beta=-math.pi / 2),
                OffCenteredWheel(
                    "l",
                    alpha=math.pi / 2,
                    ell=0.3,
                    d=0.04,
                    driven=False,
                    steering_motor=False,
                ),
            ]
        ),
    ),
]


@pytest.mark.parametrize("name,platform", ALL_KINDS, ids=[k for k, _ in ALL_KINDS])
def test_rolling_rows_match_pinocchio_contact_point_velocity(name, platform, rng):
    """D q̇ = 0 means what it should: no wheel slips in pinocchio's geometry."""
    robot = bare_robot(platform)
    for _ in range(20):
        state = RobotState(
            robot, robot.random_configuration(rng), rng.normal(size=robot.nu)
        )
        for i, wheel in enumerate(platform.wheels):
            velocity, placement = contact_point_velocity(robot, state, i)
            if wheel.kind.value == "swedish":
                # the contact may slide only along the free roller direction
                axle = placement.rotation[:, 0]
                psi_g = math.atan2(axle[1], axle[0]) + wheel.gamma
                free = np.array([math.cos(psi_g), math.sin(psi_g), 0.0])
                velocity = velocity - (velocity @ free) * free
            np.testing.assert_allclose(velocity, 0.0, atol=1e-12)


def test_expected_types():
    types = {name: p.type for name, p in ALL_KINDS}
    assert types == {
        "dd": (2, 0),
        "omni": (3, 0),
        "castors": (3, 0),
        "car": (1, 1),
        "trike": (2, 1),
        "twin": (1, 2),
    }


def test_car_mobility_is_front_wheel_speed():
    car = dict(ALL_KINDS)["car"]
    delta = 0.4
    Sigma = car.mobility_basis(np.array([delta]))
    vx, vy, omega = Sigma[:, 0]
    # front wheel centre at (0.5, 0): velocity (vx, vy + 0.5 omega) has unit speed
    assert math.hypot(vx, vy + 0.5 * omega) == pytest.approx(1.0)
    assert vx == pytest.approx(math.cos(delta))  # rear-axle midpoint speed
    assert omega == pytest.approx(math.sin(delta) / 0.5)  # bicycle model


@pytest.mark.parametrize(
    "wheels,message",
    [
        (
            [
                FixedWheel("a", alpha=0.0, ell=0.3, beta=0.0),
                FixedWheel("b", alpha=math.pi / 2, ell=0.3, beta=0.0),
            ],
            "not on one common axle",
        ),
        (
            [
                FixedWheel("a", alpha=0.0, ell=0.3, beta=0.0),
                FixedWheel("b", alpha=math.pi / 2, ell=0.3, beta=0.0),
                FixedWheel("c", alpha=math.pi, ell=0.3, beta=0.5),
            ],
            "no motion at all",
        ),
        (
            [CenteredWheel(f"c{i}", alpha=a, ell=0.3) for i, a in enumerate([0, 2, 4])],
            "at most two",
        ),
        (
            [
                FixedWheel("l", alpha=math.pi / 2, ell=0.2),
                FixedWheel("r", alpha=-math.pi / 2, ell=0.2, beta=math.pi),
                CenteredWheel("f", alpha=0.0, ell=0.5),
                CenteredWheel("b", alpha=math.pi, ell=0.5),
            ],
            "no mobility",
        ),
        (
            [
                FixedWheel("l", alpha=math.pi / 2, ell=0.2),
                CenteredWheel("f", alpha=-math.pi / 2, ell=0.5),
            ],
            "axle line",
        ),
        ([], "at least one wheel"),
    ],
)
def test_infeasible_wheel_sets_are_rejected_with_a_reason(wheels, message):
    with pytest.raises(UnsupportedWheelSet, match=message):
        Platform(wheels)


def test_bad_wheel_parameters_are_named():
    with pytest.raises(ModelDefinitionError, match="gamma"):
        SwedishWheel("s", roller_angle=math.pi / 2)
    with pytest.raises(ModelDefinitionError, match="offset d"):
        OffCenteredWheel("c", d=0.0)
    with pytest.raises(ModelDefinitionError, match="radius"):
        FixedWheel("f", radius=-0.1)
    with pytest.raises(ModelDefinitionError, match="alpha"):
        FixedWheel("f", alpha=float("nan"))


def test_under_actuated_robot_is_rejected():
    passive = Platform(
        [
            OffCenteredWheel(
                f"c{i}", alpha=a, ell=0.3, d=0.05, driven=False, steering_motor=False
            )
            for i, a in enumerate([0.7, 2.4, -2.4])
        ]
    )
    with pytest.raises(ModelDefinitionError, match="under-actuated"):
        bare_robot(passive)


KINDS = st.sampled_from(["fixed", "centered", "off", "swedish"])
WHEEL = st.tuples(
    KINDS,
    st.floats(-math.pi, math.pi),  # alpha
    st.floats(0.05, 0.6),  # ell
    st.floats(-math.pi, math.pi),  # beta
    st.floats(0.03, 0.3),  # radius
    st.floats(0.01, 0.1),  # castor offset
    st.floats(-1.3, 1.3),  # roller angle
)


def make_wheel(i, spec):
    kind, alpha, ell, beta, radius, d, gamma = spec
    common = dict(alpha=alpha, ell=ell, beta=beta, radius=radius)
    if kind == "fixed":
        return FixedWheel(f"w{i}", **common)
    if kind == "centered":
        return CenteredWheel(f"w{i}", **common)
    if kind == "off":
        return OffCenteredWheel(f"w{i}", d=d, **common)
    return SwedishWheel(f"w{i}", roller_angle=gamma, **common)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(WHEEL, min_size=1, max_size=5), st.integers(0, 2**31 - 1))
def test_random_wheel_sets_are_feasible_with_DS_zero_or_explained(specs, seed):
    wheels = [make_wheel(i, s) for i, s in enumerate(specs)]
    try:
        platform = Platform(wheels)
        robot = bare_robot(platform)
    except ModelDefinitionError as error:  # UnsupportedWheelSet or under-actuated
        assert str(error)
        return
    assert platform.type in [(3, 0), (2, 0), (2, 1), (1, 1), (1, 2)]
    rng = np.random.default_rng(seed)
    for _ in range(3):
        state = RobotState(robot, robot.random_configuration(rng))
        D, S = state.D, state.S
        # relative to the products' size: near-degenerate random wheel sets
        # give S entries of 1e3 and more (a wrong S gives |D S| ~ |D| |S|)
        scale = max(1.0, np.abs(D).max() * np.abs(S).max() * D.shape[1])
        assert np.abs(D @ S).max() < 1e-12 * scale


def test_wheel_visuals_follow_their_wheel_joints():
    """Each wheel cylinder hangs on its spin joint, at the wheel centre."""
    robot = bare_robot(dict(ALL_KINDS)["trike"])
    data, geom_data = robot.model.createData(), robot.visual_model.createData()
    q = robot.random_configuration(np.random.default_rng(3))
    pin.forwardKinematics(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, geom_data)
    for wheel in robot.platform.wheels:
        gid = robot.visual_model.getGeometryId(f"{wheel.name}_wheel_visual")
        geometry = robot.visual_model.geometryObjects[gid]
        assert geometry.parentJoint == robot.joint_id(wheel.spin_joint)
        centre = data.oMf[robot.frame_id(f"{wheel.name}_wheel")].translation
        np.testing.assert_allclose(geom_data.oMg[gid].translation, centre, atol=1e-12)
