"""The fast tick against independent truths: same rows, same dynamics, same optimum."""

import numpy as np
import pytest
from qpsolvers import solve_qp

from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.controllers.formulation import fast_reduced_dynamics
from wbc.controllers.qp_backend import QPBackend, kkt_point
from wbc.model import RobotState
from wbc.model.dynamics import reduced_dynamics

DT = 0.01  # [s]


def random_state(robot, rng):
    return RobotState(
        robot, robot.random_configuration(rng), 0.3 * rng.normal(size=robot.nu)
    )


@pytest.mark.parametrize(
    "make",
    [
        lambda r: MotorVelocityLimit(r, scale=0.5),
        lambda r: JointPositionLimit(r),
        lambda r: MotorAccelerationLimit(r, 5.0),
        lambda r: MotorTorqueLimit(r),
    ],
)
def test_two_sided_bounds_are_the_inequality_rows(robot, rng, make):
    """compute_bounds and compute_inequalities accept exactly the same points."""
    constraint = make(robot)
    for _ in range(10):
        state = random_state(robot, rng)
        ineq = constraint.compute_inequalities(state, DT)
        bounds = constraint.compute_bounds(state, DT)
        assert bounds.variable == ineq.variable
        for _ in range(20):
            x = rng.normal(size=bounds.C.shape[1]) * rng.choice([0.1, 1.0, 10.0])
            value = bounds.C @ x
            two_sided = bool(np.all((value <= bounds.upper) & (value >= bounds.lower)))
            assert two_sided == bool(np.all(ineq.G @ x <= ineq.h))
            excess = np.max(np.maximum(value - bounds.upper, bounds.lower - value))
            np.testing.assert_allclose(excess, np.max(ineq.G @ x - ineq.h), atol=1e-12)


def test_fast_reduced_dynamics_equals_the_model(robot, rng):
    for _ in range(10):
        state = random_state(robot, rng)
        fast = fast_reduced_dynamics(state)
        J = state.frame_jacobian("ee")  # kinematics still valid after it
        model = reduced_dynamics(state)
        for name in ("A", "A_bar", "n_bar", "M_bar"):
            np.testing.assert_allclose(
                getattr(fast, name), getattr(model, name), atol=1e-10
            )
        np.testing.assert_allclose(J, state.frame_jacobian("ee"))


def random_qp(rng, n=6, m=10):
    A = rng.normal(size=(n + 2, n))
    P = A.T @ A + 0.1 * np.eye(n)
    q = rng.normal(size=n)
    C = rng.normal(size=(m, n))
    lower = -rng.uniform(0.1, 1.0, m)
    upper = rng.uniform(0.1, 1.0, m)
    lower[::3] = -np.inf
    return P, q, C, lower, upper


def reference(P, q, C, lower, upper):
    up, low = np.isfinite(upper), np.isfinite(lower)
    G = np.vstack([C[up], -C[low]])
    h = np.concatenate([upper[up], -lower[low]])
    return solve_qp(P, q, G, h, solver="daqp")


def test_hot_started_solves_equal_fresh_solves(rng):
    """Every answer of solve_bounds (hot start or not) is the QP's optimum."""
    backend = QPBackend("proxqp")
    P, q, C, lower, upper = random_qp(rng)
    for _ in range(60):
        q = q + 0.02 * rng.normal(size=q.shape)  # a slowly moving problem
        z = backend.solve_bounds(P, q, C, lower, upper, key="k")
        np.testing.assert_allclose(z, reference(P, q, C, lower, upper), atol=1e-7)
    assert backend.hot_starts > 10  # the active set was reused


def test_kkt_point_rejects_a_wrong_active_set(rng):
    P, q, C, lower, upper = random_qp(rng)
    z = reference(P, q, C, lower, upper)
    value = C @ z
    at_upper = np.isclose(value, upper, atol=1e-8)
    at_lower = np.isclose(value, lower, atol=1e-8)
    active = np.flatnonzero(at_upper | at_lower)
    exact = kkt_point(P, q, C, lower, upper, active, at_upper[active])
    assert exact is not None
    np.testing.assert_allclose(exact, z, atol=1e-8)
    wrong = np.array([i for i in range(C.shape[0]) if i not in active][:1])
    assert kkt_point(P, q, C, lower, upper, wrong, np.array([True])) is None
