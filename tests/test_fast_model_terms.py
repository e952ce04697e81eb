"""The torque level's per-tick model terms against independent truths.

:func:`wbc.controllers.formulation.fast_reduced_dynamics` (Ā, n̄ of eq. 25
in one compiled call, :func:`wbc.model._dynamics_kernel.reduce_terms`) and
:meth:`RobotState.frame_drift_acceleration` (the frame's classical
acceleration at u̇ = 0). Truths: pinocchio's CRBA and RNEA on a Data of
their own with numpy products, copies that must be exact, finite
differences of the frame velocity along the motion, and the rotation
between world-aligned and local axes.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.controllers.formulation import fast_reduced_dynamics
from wbc.exceptions import FrameNotFound
from wbc.model import _dynamics_kernel
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState

PRESETS = ["tiago", "tiago_pro", "pr2", "trike_panda", "car_panda", "twin_steer_ur5"]


@functools.cache
def _preset(name: str) -> MobileManipulator:
    return wbc.robots.load(name)


@pytest.fixture(params=PRESETS)
def robot(request: pytest.FixtureRequest) -> MobileManipulator:
    return _preset(request.param)


def _state(robot: MobileManipulator, rng: np.random.Generator) -> RobotState:
    return RobotState(
        robot, robot.random_configuration(rng), 1.5 * rng.standard_normal(robot.nu)
    )


def _end_effector(robot: MobileManipulator) -> str:
    return wbc.robots.PRESETS[robot.name].end_effector


# ------------------------------------------------------------ reduced dynamics
def test_the_reduced_terms_are_the_projection_of_crba_and_rnea(
    robot: MobileManipulator,
) -> None:
    """Ā = SᵀAS, n̄ = Sᵀ RNEA(q, Su, Ṡu) (eq. 24–25) to 1e-14 relative."""
    rng = np.random.default_rng(11)
    data = robot.model.createData()
    for _ in range(10):
        state = _state(robot, rng)
        dyn = fast_reduced_dynamics(state)
        q, u = state.q, state.u
        S = robot.S(q)
        M = pin.crba(robot.model, data, q)
        A = np.triu(M) + np.triu(M, 1).T
        v = S @ u
        bias = pin.rnea(robot.model, data, q, v, robot.S_dot(q, u) @ u)
        np.testing.assert_array_equal(dyn.A, A)  # CRBA's, mirrored: copies
        A_bar = S.T @ A @ S
        np.testing.assert_allclose(
            dyn.A_bar, A_bar, rtol=0, atol=1e-14 * np.abs(A_bar).max()
        )
        n_bar = S.T @ bias
        np.testing.assert_allclose(
            dyn.n_bar, n_bar, rtol=0, atol=1e-14 * max(1.0, np.abs(n_bar).max())
        )
        np.testing.assert_array_equal(dyn.A_bar, dyn.A_bar.T)


def test_the_bias_of_a_unit_column_is_rneas_entry_exactly(
    robot: MobileManipulator,
) -> None:
    """For a column e_k of S (an arm joint), n̄_j is RNEA's b_k bit for bit."""
    rng = np.random.default_rng(12)
    data = robot.model.createData()
    for _ in range(5):
        state = _state(robot, rng)
        dyn = fast_reduced_dynamics(state)
        q, u = state.q, state.u
        S = robot.S(q)
        bias = pin.rnea(robot.model, data, q, S @ u, robot.S_dot(q, u) @ u)
        units = [
            j
            for j in range(robot.nu)
            if np.count_nonzero(S[:, j]) == 1 and S[:, j].max() == 1.0
        ]
        assert len(units) >= robot.n_arm
        rows = [int(np.argmax(S[:, j])) for j in units]
        np.testing.assert_array_equal(dyn.n_bar[units], bias[rows] + 0.0)


def test_the_kernel_reduces_random_matrices_as_numpy() -> None:
    """reduce_terms on random A, b and an S of the pattern: SᵀAS, Sᵀb, A mirrored."""
    rng = np.random.default_rng(13)
    for _ in range(50):
        nv, nu = int(rng.integers(3, 12)), int(rng.integers(2, 9))
        template = np.zeros((nv, nu))
        for j in range(nu):  # a unit column or a few random rows
            rows = rng.choice(
                nv, size=int(rng.integers(1, min(nv, 4) + 1)), replace=False
            )
            template[rows, j] = (
                1.0 if rows.size == 1 else rng.standard_normal(rows.size)
            )
        columns = _dynamics_kernel.pattern(template, np.zeros(0, dtype=np.intp))
        S = template.copy()
        S.setflags(write=False)
        upper = rng.standard_normal((nv, nv))
        A = upper.copy()
        full = np.triu(upper) + np.triu(upper, 1).T
        bias = rng.standard_normal(nv)
        bias.setflags(write=False)
        out = np.full((nu + 1, nu), np.nan)
        _dynamics_kernel.reduce_terms(A, bias, S, columns, out)
        np.testing.assert_array_equal(A, full)
        expected = S.T @ full @ S
        expected = (expected + expected.T) / 2
        scale = np.abs(full).max() * np.abs(S).max() ** 2
        np.testing.assert_allclose(out[:nu], expected, rtol=0, atol=1e-14 * nv * scale)
        np.testing.assert_allclose(
            out[nu], S.T @ bias, rtol=0, atol=1e-14 * nv * np.abs(S).max()
        )


def test_the_terms_of_one_state_are_its_own_and_read_only(
    robot: MobileManipulator,
) -> None:
    """A later state's terms do not overwrite an earlier one's; none is writable."""
    rng = np.random.default_rng(14)
    first = _state(robot, rng)
    dyn = fast_reduced_dynamics(first)
    copies = [np.array(term) for term in dyn]
    for _ in range(3):
        fast_reduced_dynamics(_state(robot, rng))
    for term, copy in zip(dyn, copies, strict=True):
        np.testing.assert_array_equal(term, copy)
        assert not term.flags.writeable
        with pytest.raises(ValueError):
            term.flat[0] = 1.0
    assert fast_reduced_dynamics(first) is dyn
    assert first.computed_dynamics is dyn


def test_the_dynamics_leave_the_states_kinematics() -> None:
    """The dynamics run on their own Data: the frame terms after them are the same."""
    robot = _preset("tiago")
    rng = np.random.default_rng(15)
    q, u = robot.random_configuration(rng), rng.standard_normal(robot.nu)
    frame = _end_effector(robot)
    alone = RobotState(robot, q, u)
    drift, J = alone.frame_drift_acceleration(frame), alone.frame_jacobian(frame)
    state = RobotState(robot, q, u)
    fast_reduced_dynamics(state)
    np.testing.assert_array_equal(state.frame_drift_acceleration(frame), drift)
    np.testing.assert_array_equal(state.frame_jacobian(frame), J)


# ------------------------------------------------------------ drift acceleration
def _moved_velocity(
    robot: MobileManipulator,
    frame: str,
    q: np.ndarray,
    u: np.ndarray,
    u_dot: np.ndarray,
    t: float,
) -> np.ndarray:
    """The frame's twist at q(t) = q ⊕ S(q)u t, u(t) = u + u̇ t (world-aligned)."""
    q_t = pin.integrate(robot.model, q, robot.S(q) @ u * t)
    return RobotState(robot, q_t, u + u_dot * t).frame_velocity(frame)


def test_the_drift_is_the_derivative_of_the_frame_velocity(
    robot: MobileManipulator,
) -> None:
    """J̄u̇ + drift = d/dt (J(q) S(q) u) along q̇ = S u, u̇ (central differences)."""
    rng = np.random.default_rng(16)
    frame = _end_effector(robot)
    h = 1e-6
    for _ in range(3):
        state = _state(robot, rng)
        q, u = state.q, state.u
        u_dot = rng.standard_normal(robot.nu)
        predicted = state.frame_jacobian_u(
            frame
        ) @ u_dot + state.frame_drift_acceleration(frame)

        fd = (
            _moved_velocity(robot, frame, q, u, u_dot, h)
            - _moved_velocity(robot, frame, q, u, u_dot, -h)
        ) / (2.0 * h)
        scale = max(1.0, np.abs(fd).max())
        np.testing.assert_allclose(predicted, fd, rtol=0, atol=2e-6 * scale)


def test_the_local_drift_is_the_world_one_in_frame_axes(
    robot: MobileManipulator,
) -> None:
    """local=True: [Rᵀ a; Rᵀ α] of the world-aligned drift (R the frame's rotation)."""
    rng = np.random.default_rng(17)
    frame = _end_effector(robot)
    for _ in range(3):
        state = _state(robot, rng)
        world = state.frame_drift_acceleration(frame)
        R = state.frame_pose_matrix(frame)[:3, :3]
        local = state.frame_drift_acceleration(frame, local=True)
        scale = max(1.0, np.abs(world).max())
        np.testing.assert_allclose(
            local[:3], R.T @ world[:3], rtol=0, atol=1e-13 * scale
        )
        np.testing.assert_allclose(
            local[3:], R.T @ world[3:], rtol=0, atol=1e-13 * scale
        )


def test_the_drift_is_zero_at_rest(robot: MobileManipulator) -> None:
    """u = 0: v = 0 and Ṡu = 0, so the frame does not accelerate at u̇ = 0."""
    state = RobotState(robot, robot.random_configuration(np.random.default_rng(18)))
    np.testing.assert_array_equal(
        state.frame_drift_acceleration(_end_effector(robot)), np.zeros(6)
    )


def test_the_drift_is_the_same_after_another_state_took_the_data(
    robot: MobileManipulator,
) -> None:
    """Recomputed on the shared Data for its own state, whatever ran in between."""
    rng = np.random.default_rng(19)
    frame = _end_effector(robot)
    first, second = _state(robot, rng), _state(robot, rng)
    alone = RobotState(robot, first.q, first.u).frame_drift_acceleration(frame)
    other = second.frame_drift_acceleration(frame)
    np.testing.assert_array_equal(first.frame_drift_acceleration(frame), alone)
    np.testing.assert_array_equal(second.frame_drift_acceleration(frame), other)
    RobotState(robot, second.q, second.u).frame_jacobian(frame)  # takes the data
    np.testing.assert_array_equal(first.frame_drift_acceleration(frame), alone)


def test_the_drift_takes_a_name_or_an_index_and_returns_new_arrays() -> None:
    robot = _preset("trike_panda")
    rng = np.random.default_rng(20)
    state = _state(robot, rng)
    name = _end_effector(robot)
    index = robot.frame_id(name)
    by_name = state.frame_drift_acceleration(name)
    assert by_name.shape == (6,)
    np.testing.assert_array_equal(state.frame_drift_acceleration(index), by_name)
    np.testing.assert_array_equal(
        state.frame_drift_acceleration(np.int64(index)),  # type: ignore[arg-type]
        by_name,
    )
    by_name[:] = 0.0  # a new array: the next call is not changed
    np.testing.assert_array_equal(
        state.frame_drift_acceleration(index), state.frame_drift_acceleration(name)
    )
    assert np.any(state.frame_drift_acceleration(name) != 0.0)
    for unknown in ("no_such_frame", robot.model.nframes, -1, [1]):
        with pytest.raises(FrameNotFound):
            state.frame_drift_acceleration(unknown)  # type: ignore[arg-type]
