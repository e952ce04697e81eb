"""S(q) and Ṡ in closed form (Platform.flat_rate_maps) against independent truths.

References: the numpy rows of eq. (5)–(6) (``Platform.wheel_rate_maps``, which
also takes complex angles, so its complex step is a second, independent Ṡ),
D S = 0 (eq. 7) and central finite differences of S along q̇ = S u.
"""

import numpy as np
import pinocchio as pin
import pytest
from conftest import CAMPION_TYPES, make_test_robot

import wbc.robots
from wbc.model.robot import MobileManipulator

ROBOTS = [*wbc.robots.names(), *[f"type{m}{s}" for m, s in CAMPION_TYPES]]


def load(name: str) -> MobileManipulator:
    if name.startswith("type"):
        return make_test_robot(int(name[4]), int(name[5]))
    return wbc.robots.load(name)


@pytest.fixture(params=ROBOTS)
def any_robot(request: pytest.FixtureRequest) -> MobileManipulator:
    return load(request.param)


def reference_S(robot: MobileManipulator, steering: np.ndarray) -> np.ndarray:
    """Eq. (13) from the numpy rows (real or complex steering angles)."""
    S = robot._S_template.astype(np.result_type(steering, float))
    Sigma, spin_map, castor_map = robot.platform.wheel_rate_maps(steering)
    S[np.ix_(robot.idx_v_platform, robot.idx_u_mobp)] = Sigma
    S[np.ix_(robot.idx_v_spin, robot.idx_u_mobp)] = spin_map
    castor_rows = robot.idx_v_steer[robot.platform.off_centered_in_steered]
    S[np.ix_(castor_rows, robot.idx_u_mobp)] = castor_map
    return S


def test_S_matches_the_numpy_rows(any_robot, rng):
    robot = any_robot
    for _ in range(200):
        q = robot.random_configuration(rng)
        S = robot.S(q)
        reference = reference_S(robot, robot.steering_angles(q))
        scale = 1.0 + np.abs(reference).max()
        np.testing.assert_allclose(S, reference, rtol=0, atol=1e-13 * scale)


def test_rolling_rows_annihilate_S(any_robot, rng):
    robot = any_robot
    for _ in range(200):
        q = robot.random_configuration(rng)
        S = robot.S(q)
        assert np.abs(robot.D(q) @ S).max() < 1e-12 * (1.0 + np.abs(S).max())


def test_S_dot_matches_complex_step_of_the_numpy_rows(any_robot, rng):
    robot = any_robot
    h = 1e-20
    for _ in range(100):
        q = robot.random_configuration(rng)
        u = rng.normal(size=robot.nu)
        steering = robot.steering_angles(q)
        rate = robot.S(q)[robot.idx_v_steer] @ u
        reference = reference_S(robot, steering + 1j * h * rate).imag / h
        S_dot = robot.S_dot(q, u)
        scale = 1.0 + np.abs(reference).max()
        np.testing.assert_allclose(S_dot, reference, rtol=0, atol=1e-13 * scale)


def test_S_dot_matches_central_differences_along_the_motion(any_robot, rng):
    """Ṡ = d/dt S(q(t)) with q(t) = q ⊕ t S(q) u (pin.integrate)."""
    robot = any_robot
    h = 1e-5
    for _ in range(20):
        q = robot.random_configuration(rng)
        u = rng.normal(size=robot.nu)
        v = robot.S(q) @ u
        plus = robot.S(pin.integrate(robot.model, q, v * h))
        minus = robot.S(pin.integrate(robot.model, q, -v * h))
        fd = (plus - minus) / (2 * h)
        S_dot = robot.S_dot(q, u)
        if robot.platform.n_steered == 0:
            assert not S_dot.any()
        # central difference error ~ h^2 |S'''| |rate|^3
        scale = 1.0 + np.abs(S_dot).max()
        np.testing.assert_allclose(S_dot, fd, rtol=0, atol=1e-5 * scale)


def test_S_dot_is_linear_in_u(any_robot, rng):
    robot = any_robot
    q = robot.random_configuration(rng)
    u1, u2 = rng.normal(size=robot.nu), rng.normal(size=robot.nu)
    total = robot.S_dot(q, u1 + 2.0 * u2)
    parts = robot.S_dot(q, u1) + 2.0 * robot.S_dot(q, u2)
    np.testing.assert_allclose(
        total, parts, rtol=0, atol=1e-12 * (1 + np.abs(total).max())
    )


def test_the_compiled_maps_are_the_scalar_ones_bit_for_bit(any_robot, rng):
    """S and Ṡ (compiled when steered) = Platform.flat_rate_maps's floats.

    Without steered wheels S is made once by flat_rate_maps itself and Ṡ = 0.
    """
    robot = any_robot
    for _ in range(100):
        q = robot.random_configuration(rng)
        u = rng.normal(size=robot.nu) * rng.choice([1e-3, 1.0, 30.0])
        steering = robot.steering_angles(q)
        S = robot.S(q)
        rates = S[robot.idx_v_steer] @ u
        values, derivatives = robot.platform.flat_rate_maps(
            steering.tolist(), rates.tolist()
        )
        expected_S = robot._S_template.copy()
        expected_S.reshape(-1)[robot._flat_maps] = values
        expected_S_dot = np.zeros_like(expected_S)
        expected_S_dot.reshape(-1)[robot._flat_maps] = derivatives
        np.testing.assert_array_equal(S, expected_S)
        np.testing.assert_array_equal(robot.S_dot(q, u), expected_S_dot)
