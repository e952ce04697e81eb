"""Trajectory adaptation: slow down under saturation, keep the direction, recover."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from wbc.exceptions import MissionDefinitionError
from wbc.mission import TrajectoryAdaptation
from wbc.trajectories import (
    CircleTrajectory,
    LowPassFilter,
    MovingTarget,
    SmoothConstantSpeedTimeLaw,
    TimeScaling,
)

DT = 0.01
CENTER, RADIUS, NORMAL = np.array([0.0, 0.0, 0.8]), 0.5, np.array([0.0, 0.0, 1.0])
SPEED_LIMIT = 0.8  # [m/s] of the fake actuators; the plan cruises at 0.898 m/s


def circle() -> CircleTrajectory:
    return CircleTrajectory(
        CENTER, RADIUS, SmoothConstantSpeedTimeLaw(4.0, 0.5), NORMAL
    )


def fake_alpha_s(speed: float) -> float:
    """Margin of fake actuators: 1 up to half the limit, 0 at the limit."""
    return float(np.clip(2.0 * (1.0 - speed / SPEED_LIMIT), 0.0, 1.0))


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), a @ b))


def run_circle(adaptation: TrajectoryAdaptation | None):
    trajectory = circle()
    clock = TimeScaling(trajectory)
    if adaptation is not None:
        adaptation.attach(clock)
    speeds, rates, angles, positions = [], [], [], []
    while not clock.finished and clock.time < 30.0:
        reference = clock.sample()
        velocity = reference.linear_velocity
        speed = float(np.linalg.norm(velocity))
        if speed > 1e-6:
            # the circle's own tangent at the reference point: n x (p - c)
            tangent = np.cross(NORMAL, reference.position - CENTER)
            angles.append(angle_deg(velocity, tangent))
            nominal = trajectory.sample(clock.s).linear_velocity
            angles.append(angle_deg(velocity, nominal))
        speeds.append(speed)
        positions.append(reference.position)
        if adaptation is not None:
            adaptation.update(fake_alpha_s(speed), DT)
        rates.append(clock.rate)
        clock.advance(DT)
    return (
        clock,
        np.array(speeds),
        np.array(rates),
        np.array(angles),
        np.array(positions),
    )


def adaptation() -> TrajectoryAdaptation:
    return TrajectoryAdaptation(
        threshold=0.3,
        recovery_threshold=0.5,
        min_rate=0.2,
        slow_down_time=0.2,
        recovery_time=0.3,
        measure_time_constant=0.02,
    )


def test_nominal_circle_exceeds_the_fake_limit():
    clock, speeds, rates, _, _ = run_circle(None)
    assert speeds.max() > SPEED_LIMIT
    assert np.all(rates == 1.0)
    assert clock.time == pytest.approx(clock.trajectory.duration, abs=DT)


def test_saturation_slows_the_circle_down_and_keeps_its_direction():
    clock, speeds, rates, angles, positions = run_circle(adaptation())
    assert rates.min() < 0.9  # it slowed down
    assert speeds.max() < SPEED_LIMIT  # the fake actuators never saturate
    assert angles.max() < 1.0  # [deg] between adapted and nominal/tangent
    radial = np.linalg.norm(positions - CENTER, axis=1)
    np.testing.assert_allclose(radial, RADIUS, atol=1e-12)  # still on the circle
    assert clock.time > 1.2 * clock.trajectory.duration  # takes longer
    end = clock.sample().position  # the finished clock holds the end pose
    assert np.linalg.norm(end - positions[0]) < 1e-9  # and closes the loop


def test_rate_recovers_when_margin_returns():
    clock, _, rates, _, _ = run_circle(adaptation())
    slowest = int(np.argmin(rates))
    assert rates[-1] > rates[slowest] + 0.15  # on the final ramp the margin is back
    scripted = TrajectoryAdaptation(threshold=0.3, recovery_time=0.3)
    history = []
    for k in range(600):
        t = k * DT
        alpha = 0.1 if 1.0 <= t < 2.0 else 1.0  # one second of saturation
        history.append(scripted.update(alpha, DT))
    history = np.array(history)
    assert history[:100].min() == 1.0  # untouched before
    assert history[150:200].max() < 0.5  # slowed during
    assert history[-1] > 0.99 and scripted.phase in ("recovering", "nominal")


def test_rate_never_goes_under_min_rate_and_holds_between_thresholds():
    adapt = TrajectoryAdaptation(threshold=0.3, recovery_threshold=0.6, min_rate=0.25)
    for _ in range(500):
        adapt.update(0.0, DT)
    assert adapt.rate == pytest.approx(0.25)
    for _ in range(300):
        adapt.update(0.45, DT)  # inside the band: hold
    assert adapt.rate == pytest.approx(0.25) and adapt.phase == "holding"


def test_measure_filter_ignores_a_single_low_tick():
    adapt = TrajectoryAdaptation(threshold=0.3, measure_time_constant=0.05)
    adapt.update(0.0, DT)
    assert adapt.rate == 1.0 and adapt.filtered_measure > 0.3


def test_status_objects_and_nan_are_read_safely():
    @dataclass(frozen=True)
    class Status:
        alpha_s: float

    adapt = TrajectoryAdaptation(threshold=0.5, measure_time_constant=0.0)
    adapt.update(Status(alpha_s=1.0), DT)
    assert adapt.rate == 1.0
    adapt.update(Status(alpha_s=math.nan), DT)  # a failed solve counts as saturated
    assert adapt.rate < 1.0


def test_online_target_is_slowed_through_the_filter_time_constant():
    jump = np.array([0.4, -0.3, 0.0])  # the target jumps at t = 0
    target = MovingTarget(lambda t: jump)
    nominal, adapted = (
        LowPassFilter(0.1, initial=np.zeros(3)),
        LowPassFilter(0.1, initial=np.zeros(3)),
    )
    adapt = TrajectoryAdaptation(threshold=0.3, measure_time_constant=0.0)
    adapt.attach(adapted)
    for k in range(100):
        goal = target.sample(k * DT)
        a, b = nominal.update(goal, DT), adapted.update(goal, DT)
        adapt.update(fake_alpha_s(float(np.linalg.norm(b.linear_velocity))), DT)
        if np.linalg.norm(b.linear_velocity) > 1e-9:
            # filtered velocity points at the target: direction kept
            assert angle_deg(b.linear_velocity, jump - b.position) < 1e-6
            assert angle_deg(b.linear_velocity, a.linear_velocity) < 1e-6
    assert adapted.time_constant > nominal.time_constant
    assert np.linalg.norm(b.position) < np.linalg.norm(a.position)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"threshold": 0.0},
        {"threshold": 1.5},
        {"threshold": 0.5, "recovery_threshold": 0.4},
        {"min_rate": 0.0},
        {"min_rate": 1.2},
        {"slow_down_time": 0.0},
        {"recovery_time": -1.0},
        {"measure_time_constant": -0.1},
    ],
)
def test_bad_adaptation_parameters_are_rejected(kwargs):
    with pytest.raises(MissionDefinitionError):
        TrajectoryAdaptation(**kwargs)
