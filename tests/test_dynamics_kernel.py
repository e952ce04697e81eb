"""The compiled projection of eq. (24)–(25) (wbc.model._dynamics_kernel).

Truths computed apart from the kernel: pinocchio's CRBA and RNEA with
numpy products, the kinetic energy, the generalized gravity, and the
entries a unit column of S copies exactly.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.controllers.formulation import fast_reduced_dynamics
from wbc.model import _dynamics_kernel
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState

PRESETS = sorted(wbc.robots.PRESETS)


@functools.cache
def _preset(name: str) -> MobileManipulator:
    return wbc.robots.load(name)


@pytest.fixture(params=PRESETS)
def preset(request: pytest.FixtureRequest) -> MobileManipulator:
    return _preset(request.param)


def _states(robot: MobileManipulator, seed: int, n: int = 8) -> list[RobotState]:
    rng = np.random.default_rng(seed)
    return [
        RobotState(
            robot, robot.random_configuration(rng), 2.0 * rng.standard_normal(robot.nu)
        )
        for _ in range(n)
    ]


def _full_inertia(robot: MobileManipulator, q: np.ndarray) -> np.ndarray:
    """CRBA's upper triangle mirrored (numpy), on a Data of its own."""
    M = pin.crba(robot.model, robot.model.createData(), q)
    return np.triu(M) + np.triu(M, 1).T


def test_the_terms_are_the_projection_of_the_full_model(
    preset: MobileManipulator,
) -> None:
    """A = CRBA, Ā = SᵀAS, n̄ = Sᵀ RNEA(q, v, Ṡu), M̄ = SᵀM (eq. 24–25)."""
    robot = preset
    for state in _states(robot, 1):
        dyn = fast_reduced_dynamics(state)
        A = _full_inertia(robot, state.q)
        S = robot.S(state.q)
        v = S @ state.u
        qdd = robot.S_dot(state.q, state.u) @ state.u
        bias = pin.rnea(robot.model, robot.model.createData(), state.q, v, qdd)
        np.testing.assert_array_equal(dyn.A, A)  # copies: exact
        scale = np.abs(A).max()
        np.testing.assert_allclose(dyn.A_bar, S.T @ A @ S, rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(
            dyn.n_bar, S.T @ bias, rtol=0, atol=1e-13 * max(1.0, np.abs(bias).max())
        )
        np.testing.assert_array_equal(dyn.M_bar, (S.T @ robot.actuation_matrix))


def test_the_inertia_gives_the_kinetic_energy_and_the_bias_gravity(
    preset: MobileManipulator,
) -> None:
    """uᵀĀu = 2T (pinocchio's energy) and, at u = 0, n̄ = Sᵀg(q)."""
    robot = preset
    for state in _states(robot, 2):
        dyn = fast_reduced_dynamics(state)
        v = robot.S(state.q) @ state.u
        data = robot.model.createData()
        energy = pin.computeKineticEnergy(robot.model, data, state.q, v)
        np.testing.assert_allclose(
            state.u @ dyn.A_bar @ state.u, 2.0 * energy, rtol=1e-12
        )
        at_rest = RobotState(robot, state.q)
        g = pin.computeGeneralizedGravity(robot.model, data, state.q)
        S = robot.S(state.q)
        np.testing.assert_allclose(
            fast_reduced_dynamics(at_rest).n_bar,
            S.T @ g,
            rtol=0,
            atol=1e-12 * max(1.0, np.abs(g).max()),
        )


def test_the_inertia_is_symmetric_positive_definite_and_copies_unit_columns(
    preset: MobileManipulator,
) -> None:
    """Ā = Āᵀ bit for bit; for unit columns e_k, e_l of S, Ā_ij = A_kl exactly."""
    robot = preset
    S0 = robot.S(robot.neutral())
    for state in _states(robot, 3):
        dyn = fast_reduced_dynamics(state)
        np.testing.assert_array_equal(dyn.A_bar, dyn.A_bar.T)
        np.testing.assert_array_equal(dyn.A, dyn.A.T)
        assert np.all(np.linalg.eigvalsh(dyn.A_bar) > 0.0)
        S = robot.S(state.q)
        unit = [
            j
            for j in range(robot.nu)
            if np.count_nonzero(S[:, j]) == 1
            and np.count_nonzero(S0[:, j]) == 1
            and S[:, j].max() == 1.0
        ]
        assert len(unit) >= robot.n_arm
        rows = [int(np.argmax(S[:, j])) for j in unit]
        np.testing.assert_array_equal(
            dyn.A_bar[np.ix_(unit, unit)], dyn.A[np.ix_(rows, rows)]
        )


def test_the_pattern_holds_every_entry_of_s(preset: MobileManipulator) -> None:
    """S(q) has no non-zero entry outside the kernel's pattern, at any state."""
    robot = preset
    columns = _dynamics_kernel.pattern(robot._S_template, robot._flat_maps)
    nu = robot.nu
    starts = columns[nu : 2 * nu + 1]
    rows = columns[2 * nu + 1 :]
    mask = np.zeros((robot.nv, nu), dtype=bool)
    for j in range(nu):
        found = rows[starts[j] : starts[j + 1]]
        assert np.all(np.diff(found) > 0)  # increasing: the sums' order
        mask[found, j] = True
        if columns[j] >= 0:  # a unit column: its one entry, a constant 1
            np.testing.assert_array_equal(found, [columns[j]])
    rng = np.random.default_rng(4)
    for _ in range(20):
        S = robot.S(robot.random_configuration(rng))
        assert not np.any(S[~mask])
        for j in range(nu):
            if columns[j] >= 0:
                assert S[columns[j], j] == 1.0


def test_the_terms_are_read_only_and_computed_once(preset: MobileManipulator) -> None:
    robot = preset
    state = _states(robot, 5, n=1)[0]
    dyn = fast_reduced_dynamics(state)
    assert fast_reduced_dynamics(state) is dyn
    for term in dyn:
        assert not term.flags.writeable
        with pytest.raises(ValueError):
            term[0] = 1.0


def test_the_kernel_projects_every_preset(preset: MobileManipulator) -> None:
    """project() itself on every S (steered ones too): Ā = SᵀAS."""
    robot = preset
    columns = _dynamics_kernel.pattern(robot._S_template, robot._flat_maps)
    rng = np.random.default_rng(6)
    data = robot.model.createData()
    for _ in range(8):
        q = robot.random_configuration(rng)
        S = robot.shared_S(q)
        A = pin.crba(robot.model, data, q)
        full = np.triu(A) + np.triu(A, 1).T
        A_bar = np.empty((robot.nu, robot.nu))
        _dynamics_kernel.project(A, S, columns, A_bar)
        np.testing.assert_array_equal(A, full)
        scale = np.abs(full).max()
        np.testing.assert_allclose(A_bar, S.T @ full @ S, rtol=0, atol=1e-13 * scale)
        np.testing.assert_array_equal(A_bar, A_bar.T)


def test_mirror_and_symmetrise_are_the_numpy_operations() -> None:
    """Bit for bit: the upper triangle mirrored; (X + Xᵀ)/2 (x + x = 2x exactly)."""
    rng = np.random.default_rng(18)
    for n in (1, 5, 16, 28):
        A = rng.standard_normal((n, n)) * 10.0 ** rng.integers(-3, 4, (n, n))
        mirrored = A.copy()
        _dynamics_kernel.mirror_upper(mirrored)
        np.testing.assert_array_equal(mirrored, np.triu(A) + np.triu(A, 1).T)
        X = A.copy()
        _dynamics_kernel.symmetrise(X)
        np.testing.assert_array_equal(X, (A + A.T) * 0.5)
