"""The motor rates after a tick on steered bases: drift Jacobian and end-of-tick rows.

Independent truths: finite differences of Ṡ(q, u) u, and the rates
M(q⁺) u⁺ after integrating the configuration with pinocchio.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.constraints import MotorVelocityLimit
from wbc.model import RobotState

DT = 0.01
STEERED = ("car_panda", "trike_panda", "twin_steer_ur5")


def _random_state(robot, rng: np.random.Generator) -> RobotState:
    lower = np.clip(robot.model.lowerPositionLimit, -3.0, 3.0)
    upper = np.clip(robot.model.upperPositionLimit, -3.0, 3.0)
    pin.seed(int(rng.integers(2**31)))  # pinocchio's own generator
    q = pin.randomConfiguration(robot.model, lower, upper)
    return RobotState(robot, q, rng.normal(size=robot.nu))


@pytest.mark.parametrize("preset", (*STEERED, "tiago"))
def test_drift_jacobian_is_the_derivative_of_the_drift(preset: str) -> None:
    """J = ∂(Ṡ(q,u)u)/∂u by central differences (exact for a quadratic), J u = 2Ṡu."""
    robot = wbc.robots.load(preset)
    rng = np.random.default_rng(3)
    for _ in range(5):
        state = _random_state(robot, rng)
        q, u = state.q, state.u
        J = state.drift_jacobian

        def drift(x: np.ndarray, q: np.ndarray = q) -> np.ndarray:
            return robot.S_dot(q, x) @ x

        h = 1e-4
        columns = [
            (drift(u + h * e) - drift(u - h * e)) / (2 * h) for e in np.eye(robot.nu)
        ]
        expected = np.column_stack(columns)
        scale = 1.0 + np.abs(expected).max()
        np.testing.assert_allclose(J, expected, atol=1e-8 * scale)
        np.testing.assert_allclose(J @ u, 2.0 * drift(u), atol=1e-10 * scale)


def _rates_after(
    robot, state: RobotState, u_next: np.ndarray, dt: float = DT
) -> np.ndarray:
    """M(q⁺) u⁺ with q⁺ = q ⊕ Δt S(q) u⁺ (the soak's torque-level step)."""
    q_next = pin.integrate(robot.model, state.q, state.S @ u_next * dt)
    return RobotState(robot, q_next, u_next).motor_rate_map @ u_next


@pytest.mark.parametrize("preset", STEERED)
def test_end_of_tick_rows_are_exact_to_first_order_in_the_change_of_u(
    preset: str,
) -> None:
    """The rows' error on M(q⁺)u⁺ is second order in u⁺ − u, the old rows' first.

    A short tick (Δt = 1e-5 s, so the O(Δt²) part is negligible) and
    u⁺ = u + ε a: halving ε divides the error of the end-of-tick rows by
    about 4; the tightened motor rows (the drift at the current u) miss
    Δt J (u⁺ − u), and their error halves (in most samples: where J (u⁺ − u)
    happens to be small, theirs is second order too).
    """
    robot = wbc.robots.load(preset)
    limit = MotorVelocityLimit(robot, end_of_tick=True)
    n, moving = robot.n_motors, limit._moving
    assert moving.size > 0
    rng = np.random.default_rng(11)
    dt = 1e-5
    first_order = better = 0
    for _ in range(10):
        state = _random_state(robot, rng)
        a = rng.normal(size=robot.nu)
        b = limit.compute_bounds(state, dt)
        delta = dt * state.drift_joint_acceleration[robot.motor_v_index[moving]]
        errors, old_errors = [], []
        for epsilon in (0.4, 0.2, 0.1):
            u_next = state.u + epsilon * a
            truth = _rates_after(robot, state, u_next, dt)[moving]
            errors.append(np.abs(b.C[n:] @ u_next - delta - truth).max())
            old = (state.motor_rate_map @ u_next)[moving] + delta
            old_errors.append(np.abs(old - truth).max())
        assert errors[1] / errors[0] < 0.3 and errors[2] / errors[1] < 0.3, errors
        first_order += old_errors[2] / old_errors[1] > 0.4
        better += errors[2] < 0.5 * old_errors[2]
    assert first_order >= 7 and better >= 7, (first_order, better)


def _furthest(C, lower, upper, u, d, cap: float) -> float:
    """The largest s in [0, cap] with lower <= C (u + s d) <= upper (u inside)."""
    base, slope = C @ u, C @ d
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(slope > 0, (upper - base) / slope, (lower - base) / slope)
    room = room[np.isfinite(room) & (slope != 0)]
    return float(min(cap, room.min())) if room.size else cap


@pytest.mark.parametrize("preset", STEERED)
def test_a_command_on_the_rows_ends_the_tick_within_the_ratings(preset: str) -> None:
    """u⁺ on the boundary of the rows ends the tick at most at the ratings.

    States whose fastest wheel motor turns at 90–100 % of its rating; u⁺ goes
    from u along a random acceleration (up to 30 (rad/s)/s) as far as the
    rows allow. With the end-of-tick rows the rates M(q⁺)u⁺ after the tick
    (pinocchio's integration) stay within the ratings up to the
    second-order error (0.5 %); the motor rows alone, tightened by the
    drift at the current u, let such commands end further past them.
    """
    robot = wbc.robots.load(preset)
    limit = MotorVelocityLimit(robot, end_of_tick=True)
    n, moving = robot.n_motors, limit._moving
    c = limit.rate_max[moving]
    rng = np.random.default_rng(7)
    worst = worst_old = 0.0
    for _ in range(300):
        state = _random_state(robot, rng)
        rates = (state.motor_rate_map @ state.u)[moving]
        u = state.u * rng.uniform(0.9, 1.0) / np.max(np.abs(rates) / c)
        state = RobotState(robot, state.q, u)
        b = limit.compute_bounds(state, DT)
        value = b.C @ u
        if np.any(value < b.lower) or np.any(value > b.upper):
            continue  # u itself outside: the brake's case, not this one
        d = DT * rng.uniform(-20.0, 20.0, robot.nu)
        s = _furthest(b.C, b.lower, b.upper, u, d, 1.5)
        after = np.abs(_rates_after(robot, state, u + s * d)[moving])
        worst = max(worst, float((after / c).max()))
        s = _furthest(b.C[:n], b.lower[:n], b.upper[:n], u, d, 1.5)
        after = np.abs(_rates_after(robot, state, u + s * d)[moving])
        worst_old = max(worst_old, float((after / c).max()))
    # measured: car 1 + 2.3e-4 against 1 + 4.9e-3, twin steer 1 + 4e-7 against
    # 1 + 1.1e-3, trike (castors swivel fast) 1 + 7.3e-4 against 1 + 1.5e-2
    assert worst <= 1.005, worst
    assert worst_old - 1.0 > 5.0 * max(worst - 1.0, 1e-4), (worst, worst_old)
