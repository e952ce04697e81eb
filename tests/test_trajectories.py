"""Trajectories: derivatives, end conditions, SO(3), time scaling, online targets."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from wbc.exceptions import TaskDefinitionError
from wbc.trajectories import (
    CircleTrajectory,
    ConstantSpeedTimeLaw,
    LineTrajectory,
    LowPassFilter,
    MinimumJerkTimeLaw,
    MinimumJerkTrajectory,
    MovingTarget,
    PiecewiseTrajectory,
    PolylinePath,
    SmoothConstantSpeedTimeLaw,
    SmoothWaypointTrajectory,
    TimeScaling,
    Trajectory,
    TrajectorySample,
    WaypointTrajectory,
)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(42)


def random_pose(rng: np.random.Generator) -> pin.SE3:
    rotation = pin.exp3(rng.uniform(-2.0, 2.0, 3))
    return pin.SE3(rotation, rng.uniform(-1.0, 1.0, 3))


def make_trajectories() -> dict[str, Trajectory]:
    rng = np.random.default_rng(42)
    a, b, c = (random_pose(rng) for _ in range(3))
    return {
        "minimum_jerk": MinimumJerkTrajectory(a, b, 2.0),
        "line_smooth_speed": LineTrajectory(
            a, b, SmoothConstantSpeedTimeLaw(3.0, ramp_time=0.8)
        ),
        "circle": CircleTrajectory([0.5, 0.0, 1.0], 0.3, 4.0, normal=[0.2, 0.1, 1.0]),
        "circle_turning": CircleTrajectory(
            [0.0, 0.5, 0.7],
            0.25,
            SmoothConstantSpeedTimeLaw(5.0, 1.0),
            sweep=-1.5 * math.pi,
            rotation=a.rotation,
            rotate_with_path=True,
        ),
        "waypoints": WaypointTrajectory([a, b, c, a], [1.0, 1.5, 2.0]),
        "smooth_waypoints": SmoothWaypointTrajectory(
            [[0, 0, 0.5], [1.0, 0, 0.5], [1.0, 1.0, 0.8], [0.0, 1.2, 0.8]],
            speed=0.4,
            corner_radius=0.2,
            ramp_time=0.5,
            rotation=b.rotation,
        ),
    }


TRAJECTORIES = make_trajectories()


def angular_difference(R1: np.ndarray, R0: np.ndarray) -> np.ndarray:
    """World rotation vector taking R0 to R1."""
    return pin.log3(R1 @ R0.T)


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_velocity_and_acceleration_match_finite_differences(name, rng):
    trajectory = TRAJECTORIES[name]
    h = 1e-5
    for s in rng.uniform(0.02, trajectory.duration - 0.02, 40):
        before, now, after = (trajectory.sample(s + k * h) for k in (-1, 0, 1))
        v_fd = (after.position - before.position) / (2 * h)
        w_fd = angular_difference(after.rotation, before.rotation) / (2 * h)
        a_fd = (after.linear_velocity - before.linear_velocity) / (2 * h)
        alpha_fd = (after.angular_velocity - before.angular_velocity) / (2 * h)
        np.testing.assert_allclose(now.linear_velocity, v_fd, atol=1e-7)
        np.testing.assert_allclose(now.angular_velocity, w_fd, atol=1e-7)
        np.testing.assert_allclose(now.linear_acceleration, a_fd, atol=1e-5)
        np.testing.assert_allclose(now.angular_acceleration, alpha_fd, atol=1e-5)


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_rotation_stays_on_so3(name, rng):
    trajectory = TRAJECTORIES[name]
    for s in rng.uniform(-0.5, trajectory.duration + 0.5, 50):
        R = trajectory.sample(s).rotation
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_trajectory_holds_its_ends_at_rest(name):
    trajectory = TRAJECTORIES[name]
    for s in (-1.0, 0.0, trajectory.duration, trajectory.duration + 1.0):
        sample = trajectory.sample(s)
        np.testing.assert_allclose(sample.velocity, 0.0, atol=1e-12)
        np.testing.assert_allclose(sample.acceleration, 0.0, atol=1e-12)


def test_minimum_jerk_starts_and_ends_at_the_given_poses_at_rest(rng):
    a, b = random_pose(rng), random_pose(rng)
    trajectory = MinimumJerkTrajectory(a, b, 2.5)
    for s, pose in ((0.0, a), (2.5, b)):
        sample = trajectory.sample(s)
        np.testing.assert_allclose(sample.position, pose.translation, atol=1e-12)
        np.testing.assert_allclose(sample.rotation, pose.rotation, atol=1e-12)
    # just inside the ends: velocity O(eps^2), acceleration O(eps)
    eps = 1e-4
    for s in (eps, 2.5 - eps):
        sample = trajectory.sample(s)
        assert np.linalg.norm(sample.velocity) < 1e-6
        assert np.linalg.norm(sample.acceleration) < 1e-2


def test_minimum_jerk_midpoint_and_peak_speed_match_the_quintic(rng):
    a, b = random_pose(rng), random_pose(rng)
    T = 2.0
    trajectory = MinimumJerkTrajectory(a, b, T)
    middle = trajectory.sample(T / 2)
    np.testing.assert_allclose(
        middle.position, 0.5 * (a.translation + b.translation), atol=1e-12
    )
    distance = np.linalg.norm(b.translation - a.translation)
    # peak of 30 tau^2 (1 - tau)^2 / T is 1.875 / T at tau = 1/2
    assert np.linalg.norm(middle.linear_velocity) == pytest.approx(1.875 * distance / T)
    np.testing.assert_allclose(middle.linear_acceleration, 0.0, atol=1e-12)


def test_orientation_follows_the_geodesic_with_the_position_time_law(rng):
    a, b = random_pose(rng), random_pose(rng)
    trajectory = MinimumJerkTrajectory(a, b, 3.0)
    total = pin.log3(a.rotation.T @ b.rotation)  # body-frame rotation vector
    for s in rng.uniform(0.0, 3.0, 20):
        sample = trajectory.sample(s)
        fraction = np.linalg.norm(sample.position - a.translation) / np.linalg.norm(
            b.translation - a.translation
        )
        expected = a.rotation @ pin.exp3(fraction * total)  # SLERP
        np.testing.assert_allclose(sample.rotation, expected, atol=1e-9)


def test_time_laws_are_continuous_and_end_at_one():
    laws = [
        MinimumJerkTimeLaw(2.0),
        ConstantSpeedTimeLaw(2.0),
        SmoothConstantSpeedTimeLaw(2.0, 0.5),
        SmoothConstantSpeedTimeLaw(2.0, 1.0),
    ]
    for law in laws:
        grid = np.linspace(0.0, 2.0, 4001)
        values = np.array([law.evaluate(s) for s in grid])
        assert values[0, 0] == 0.0 and values[-1, 0] == 1.0
        assert np.all(np.diff(values[:, 0]) >= 0.0)  # never goes back
        assert np.max(np.abs(np.diff(values[:, 0]))) < 1e-3
        if not isinstance(law, ConstantSpeedTimeLaw):
            assert np.max(np.abs(np.diff(values[1:-1, 1]))) < 5e-3  # smooth speed
            # sigma integrates sigma'
            integral = np.trapezoid(values[:, 1], grid)
            assert integral == pytest.approx(1.0, abs=1e-6)


def test_smooth_constant_speed_cruises_at_the_requested_speed():
    points = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 1.5, 0.0]]
    trajectory = SmoothWaypointTrajectory(points, speed=0.5, corner_radius=0.3)
    law = trajectory.time_law
    assert isinstance(law, SmoothConstantSpeedTimeLaw)
    for s in np.linspace(law.ramp_time + 0.01, trajectory.duration - law.ramp_time, 50):
        speed = np.linalg.norm(trajectory.sample(s).linear_velocity)
        assert speed == pytest.approx(0.5, rel=1e-9)


def test_polyline_corner_is_a_tangent_arc_of_the_given_radius():
    rho = 0.3
    path = PolylinePath([[0, 0, 0], [2, 0, 0], [2, 2, 0]], corner_radius=rho)
    # length: two straight parts shortened by rho each, plus a quarter circle
    assert path.length == pytest.approx(4.0 - 2 * rho + 0.5 * math.pi * rho)
    sigmas = np.linspace(0.0, 1.0, 20001)
    points = np.array([path.evaluate(s)[0] for s in sigmas])
    tangents = np.array([path.evaluate(s)[1] for s in sigmas])
    unit = tangents / np.linalg.norm(tangents, axis=1, keepdims=True)
    assert np.max(np.linalg.norm(np.diff(unit, axis=0), axis=1)) < 1e-3  # C1
    np.testing.assert_allclose(np.linalg.norm(tangents, axis=1), path.length)
    corner_gap = np.min(np.linalg.norm(points - [2, 0, 0], axis=1))
    assert corner_gap == pytest.approx(rho * (math.sqrt(2) - 1), rel=1e-4)
    np.testing.assert_allclose(points[0], [0, 0, 0])
    np.testing.assert_allclose(points[-1], [2, 2, 0], atol=1e-12)


def test_circle_stays_on_its_circle_and_closes():
    center, radius, normal = np.array([0.5, 0.0, 1.0]), 0.3, np.array([0.0, 0.6, 0.8])
    trajectory = CircleTrajectory(center, radius, ConstantSpeedTimeLaw(4.0), normal)
    for s in np.linspace(0.0, 4.0, 101):
        sample = trajectory.sample(s)
        offset = sample.position - center
        assert np.linalg.norm(offset) == pytest.approx(radius)
        assert offset @ normal == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(
        trajectory.start.position, trajectory.end.position, atol=1e-12
    )
    speed = np.linalg.norm(trajectory.sample(1.3).linear_velocity)
    assert speed == pytest.approx(2 * math.pi * radius / 4.0)


def test_waypoint_trajectory_stops_at_every_waypoint(rng):
    poses = [random_pose(rng) for _ in range(4)]
    trajectory = WaypointTrajectory(poses, [1.0, 2.0, 0.5])
    assert trajectory.duration == pytest.approx(3.5)
    for s, pose in zip([0.0, 1.0, 3.0, 3.5], poses, strict=True):
        sample = trajectory.sample(s)
        np.testing.assert_allclose(sample.position, pose.translation, atol=1e-12)
        np.testing.assert_allclose(sample.rotation, pose.rotation, atol=1e-12)
        np.testing.assert_allclose(sample.velocity, 0.0, atol=1e-12)


def test_piecewise_rejects_segments_that_do_not_meet():
    first = LineTrajectory([0, 0, 0], [1, 0, 0], 1.0)
    second = LineTrajectory([1, 0.1, 0], [1, 1, 0], 1.0)
    with pytest.raises(TaskDefinitionError, match="must meet"):
        PiecewiseTrajectory([first, second])


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: MinimumJerkTrajectory([0, 0], [1, 0, 0], 1.0), "shape"),
        (lambda: MinimumJerkTrajectory([0, 0, 0], [1, 0, 0], -1.0), "duration"),
        (lambda: SmoothConstantSpeedTimeLaw(1.0, 0.6), "half the duration"),
        (lambda: PolylinePath([[0, 0, 0], [1, 0, 0], [0, 0, 0]], 0.1), "turns back"),
        (lambda: CircleTrajectory([0, 0, 0], 0.0, 1.0), "radius"),
        (lambda: TimeScaling(LineTrajectory([0, 0, 0], [1, 0, 0], 1.0), 1.5), "rate"),
        (lambda: LowPassFilter(-0.1), "time_constant"),
    ],
)
def test_bad_definitions_raise_with_a_message(build, message):
    with pytest.raises(TaskDefinitionError, match=message):
        build()


def test_time_scaled_derivatives_match_finite_differences_in_time():
    """x(t) = x(s(t)) with s' = r(t) = 0.6 + 0.3 sin t, s(t) in closed form."""
    trajectory = TRAJECTORIES["circle_turning"]

    def s_of(t: float) -> float:
        return 0.6 * t + 0.3 * (1.0 - math.cos(t))

    h = 1e-5
    for t in np.linspace(0.3, 5.0, 15):
        r, r_dot = 0.6 + 0.3 * math.sin(t), 0.3 * math.cos(t)
        now = trajectory.sample(s_of(t)).time_scaled(r, r_dot)
        before, after = (trajectory.sample(s_of(t + k * h)) for k in (-1, 1))
        np.testing.assert_allclose(
            now.linear_velocity, (after.position - before.position) / (2 * h), atol=1e-7
        )
        np.testing.assert_allclose(
            now.angular_velocity,
            angular_difference(after.rotation, before.rotation) / (2 * h),
            atol=1e-7,
        )
        r_b, r_a = (0.6 + 0.3 * math.sin(t + k * h) for k in (-1, 1))
        a_fd = (
            after.time_scaled(r_a).linear_velocity
            - before.time_scaled(r_b).linear_velocity
        ) / (2 * h)
        np.testing.assert_allclose(now.linear_acceleration, a_fd, atol=1e-5)


def test_time_scaling_at_half_rate_takes_twice_as_long_on_the_same_path():
    trajectory = TRAJECTORIES["circle"]
    dt = 0.01
    clock = TimeScaling(trajectory, rate=0.5)
    positions, ticks = [], 0
    while not clock.finished:
        sample = clock.sample()
        nominal = trajectory.sample(clock.s)
        np.testing.assert_allclose(sample.position, nominal.position)
        np.testing.assert_allclose(
            sample.linear_velocity, 0.5 * nominal.linear_velocity
        )
        positions.append(sample.position)
        clock.advance(dt)
        ticks += 1
    assert ticks * dt == pytest.approx(2 * trajectory.duration, abs=dt)
    assert clock.time == pytest.approx(ticks * dt)


def test_time_scaling_rate_derivative_is_the_finite_difference_of_the_rate():
    clock = TimeScaling(TRAJECTORIES["circle"])
    clock.set_rate(0.8, dt=0.01)
    assert clock.rate_derivative == pytest.approx(-20.0)
    clock.set_rate(2.0)  # clipped, no dt: no derivative
    assert clock.rate == 1.0 and clock.rate_derivative == 0.0
    clock.set_rate(float("nan"), dt=0.01)  # ignored in the loop, never raises
    assert clock.rate == 1.0


def test_moving_target_velocity_is_exact_for_a_uniform_motion():
    velocity = np.array([0.1, -0.2, 0.05])
    omega = np.array([0.0, 0.0, 0.3])

    def pose(t: float) -> pin.SE3:
        return pin.SE3(pin.exp3(omega * t), velocity * t)

    target = MovingTarget(pose, name="object")
    first = target.sample(0.0)
    np.testing.assert_allclose(first.linear_velocity, 0.0)
    for t in (0.01, 0.02, 0.05):
        sample = target.sample(t)
        np.testing.assert_allclose(sample.linear_velocity, velocity, atol=1e-12)
        np.testing.assert_allclose(sample.angular_velocity, omega, atol=1e-12)


def test_low_pass_filter_step_response_is_first_order():
    tau, dt = 0.2, 0.01
    lpf = LowPassFilter(tau, initial=np.zeros(3))
    goal = np.array([1.0, 2.0, -1.0])
    for k in range(1, 101):
        out = lpf.update(goal, dt)
        expected = goal * (1.0 - math.exp(-k * dt / tau))
        np.testing.assert_allclose(out.position, expected, atol=1e-12)
        np.testing.assert_allclose(out.linear_velocity, (goal - expected) / tau)


def test_low_pass_filter_slowed_keeps_direction_and_moves_less():
    goal = pin.SE3(pin.exp3(np.array([0.3, -0.2, 0.9])), np.array([1.0, 0.5, 0.0]))
    nominal = LowPassFilter(0.1, initial=pin.SE3.Identity())
    slowed = LowPassFilter(0.1, initial=pin.SE3.Identity())
    slowed.set_rate(0.25)
    assert slowed.time_constant == pytest.approx(0.1 / 0.25 + 0.1 * 3.0)
    for _ in range(20):
        a, b = nominal.update(goal, 0.01), slowed.update(goal, 0.01)
        cos = (a.linear_velocity @ b.linear_velocity) / (
            np.linalg.norm(a.linear_velocity) * np.linalg.norm(b.linear_velocity)
        )
        assert cos == pytest.approx(1.0, abs=1e-12)  # straight at the goal
        np.testing.assert_allclose(b.rotation.T @ b.rotation, np.eye(3), atol=1e-12)
    assert np.linalg.norm(b.position) < np.linalg.norm(a.position)


def test_low_pass_filter_speed_limit_slows_a_steadily_moving_target():
    speed = 0.5  # [m/s] of the target
    target = MovingTarget(lambda t: np.array([speed * t, 0.0, 0.0]))
    lpf = LowPassFilter(0.05, max_speed=0.4)
    dt = 0.01
    lpf.update(target.sample(0.0), dt)
    lpf.set_rate(0.5)
    positions = []
    for k in range(1, 200):
        out = lpf.update(target.sample(k * dt), dt)
        assert np.linalg.norm(out.linear_velocity) <= 0.2 + 1e-12
        positions.append(out.position)
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    assert np.max(steps) <= 0.2 * dt + 1e-12
    assert abs(positions[-1][1]) < 1e-12 and abs(positions[-1][2]) < 1e-12


def test_sample_helpers_stack_and_convert():
    pose = pin.SE3(pin.exp3(np.array([0.1, 0.2, 0.3])), np.array([1.0, 2.0, 3.0]))
    sample = TrajectorySample.at_rest(pose, s=1.0)
    assert sample.pose.isApprox(pose)
    assert sample.velocity.shape == (6,) and sample.acceleration.shape == (6,)
    with pytest.raises(ValueError):
        sample.position[0] = 5.0  # read-only
