"""A driven castor's spin stays within its rating however the castor swivels.

An off-centred wheel (castor) swivels by itself: its steering rate is fixed by
the platform motion (eq. 11), and a trailing castor turns until it rolls
along the velocity of its pivot :math:`v_P`. Its spin rate is then
:math:`|v_P|/r` (eq. 1 with :math:`\\gamma = 0`), whatever it was before. So
a command whose spin rate is within the rating now, but whose pivot moves
faster than :math:`r c_{max}`, drives the spin motor past its rating a few
ticks later, when the castor has turned: no tick-by-tick bound on the spin
rate can catch this once it happens (in the soak, trike castors swivelled at
40 rad/s with :math:`|v_P| = 1.8\\,r c_{max}`).

Independent truth: the command is held and the platform integrated exactly
(``pin.integrate`` in small steps, q̇ = S(q)u), and the spin rates are read
from S(q) along the way.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.constraints import MotorVelocityLimit
from wbc.model import RobotState

DT = 0.01  # [s] control tick of the rows
STEP = 2e-3  # [s] rollout step
HORIZON = 1.0  # [s] a castor turns into its pivot velocity well within this


@pytest.fixture(scope="module")
def trike():
    return wbc.robots.load("trike_panda")


def _castor_spin_rows(robot) -> list[int]:
    platform = robot.platform
    rows = []
    for i in platform.off_centered_index:
        found = np.flatnonzero(robot.motor_v_index == robot.idx_v_spin[i])
        rows += found.tolist()
    return rows


def _random_state(robot, rng) -> RobotState:
    """Random steering angles and a command that moves the platform fast."""
    v = np.zeros(robot.nv)
    v[robot.idx_v_steer] = rng.uniform(-math.pi, math.pi, len(robot.idx_v_steer))
    q = pin.integrate(robot.model, pin.neutral(robot.model), v)
    u = np.zeros(robot.nu)
    u[robot.idx_u_mobp] = rng.uniform(-2.0, 2.0, robot.delta_mob)
    return RobotState(robot, q, u)


def _worst_spin_held(robot, state: RobotState, rows: list[int]) -> float:
    """Largest |spin rate| / rating of the castors while ``state.u`` is held."""
    q, u = state.q.copy(), state.u
    rating = robot.motor_velocity_limit[rows]
    worst = 0.0
    for _ in range(int(HORIZON / STEP)):
        S = robot.S(q)
        rates = (S @ u)[robot.motor_v_index[rows]]
        worst = max(worst, float(np.max(np.abs(rates) / rating)))
        q = pin.integrate(robot.model, q, S @ u * STEP)
    return worst


def test_a_command_within_the_rows_never_spins_a_castor_past_its_rating(trike):
    robot = trike
    rows = _castor_spin_rows(robot)
    assert rows, "trike_panda has driven castors"
    limit = MotorVelocityLimit(robot, pivot_rows=True)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(400):
        state = _random_state(robot, rng)
        M, lower, upper, _ = limit.compute_bounds(state, DT)
        rates = M @ state.u
        if np.any(rates < lower - 1e-9) or np.any(rates > upper + 1e-9):
            continue  # the rows refuse to hold this command
        checked += 1
        assert _worst_spin_held(robot, state, rows) <= 1.0 + 1e-9
        if checked == 25:
            break
    assert checked >= 10  # enough commands held by the rows to mean something


def test_the_pivot_rows_are_the_pivot_speeds(trike):
    r"""Row n_motors + k at u is :math:`|v_P|/r` of driven castor k.

    :math:`|v_P|` from pinocchio (the velocity of the castor's steering joint
    origin); the motor rows and their bounds are those without pivot rows.
    """
    robot = trike
    plain = MotorVelocityLimit(robot)
    limit = MotorVelocityLimit(robot, pivot_rows=True)
    rows = _castor_spin_rows(robot)
    n = robot.n_motors
    rng = np.random.default_rng(5)
    data = robot.model.createData()
    castors = [
        robot.platform.wheels[i]
        for i in robot.platform.off_centered_index
        if np.any(robot.motor_v_index == robot.idx_v_spin[i])
    ]
    assert len(castors) == len(rows) == 2
    for _ in range(20):
        state = _random_state(robot, rng)
        state = RobotState(robot, state.q, rng.normal(size=robot.nu))
        b, b0 = limit.compute_bounds(state, DT), plain.compute_bounds(state, DT)
        assert b.C.shape == (n + len(castors), robot.nu)
        np.testing.assert_array_equal(b.C[:n], b0.C)
        np.testing.assert_array_equal(b.lower[:n], b0.lower)
        np.testing.assert_array_equal(b.upper[:n], b0.upper)
        pin.forwardKinematics(robot.model, data, state.q, state.v)
        for k, wheel in enumerate(castors):
            joint = robot.model.getJointId(wheel.steering_joint)
            pivot = float(np.linalg.norm(data.v[joint].linear))  # [m/s]
            assert b.C[n + k] @ state.u == pytest.approx(pivot / wheel.radius)
            # held to the rating, less the drift over the tick
            c = robot.motor_velocity_limit[rows[k]]
            assert b.lower[n + k] <= 0.0 <= b.upper[n + k] <= c
            assert -c <= b.lower[n + k]
