"""A steered base's torque distribution computed block by block.

:func:`formulation.blocked_actuation` must give the dense functions'
matrices: the same weighted inverse M* (eq. 25's distribution), a basis of
the same kernel of M_bar (orthonormal, the same projector), on random
configurations and weights of every steered preset; and hand back to the
dense functions what its blocks cannot decide.
"""

import numpy as np
import pytest

import wbc.robots
from wbc.controllers import _actuation_kernel
from wbc.controllers import formulation as fm
from wbc.model import RobotState

STEERED = ["pr2", "trike_panda", "car_panda", "twin_steer_ur5"]


@pytest.mark.parametrize("name", STEERED)
def test_blocks_give_the_dense_matrices(name, rng):
    robot = wbc.robots.load(name)
    terms = fm._robot_terms(robot)
    for _ in range(40):
        state = RobotState(robot, robot.random_configuration(rng))
        M_bar = state.motor_rate_map.T  # (nu, n_m)
        weight = terms.default_weight * rng.uniform(0.2, 5.0, robot.n_motors)
        found = fm.blocked_actuation(terms, robot, M_bar, weight)
        assert found is not None
        M_star, N = found
        dense = fm.weighted_inverse(M_bar, weight)
        np.testing.assert_allclose(M_star, dense, rtol=0, atol=1e-12 * abs(dense).max())
        np.testing.assert_allclose(M_bar @ M_star, np.eye(robot.nu), atol=1e-12)
        N0 = fm.null_space(M_bar)
        assert N.shape == N0.shape == (robot.n_motors, robot.n_motors - robot.nu)
        np.testing.assert_allclose(M_bar @ N, 0.0, atol=1e-12)
        np.testing.assert_allclose(N.T @ N, np.eye(N.shape[1]), atol=1e-12)
        np.testing.assert_allclose(N @ N.T, N0 @ N0.T, atol=1e-12)
        only, _ = fm.blocked_actuation(terms, robot, M_bar, weight, with_null=False)
        np.testing.assert_array_equal(only, M_star)


def test_the_blocks_follow_the_structure():
    robot = wbc.robots.load("pr2")
    blocks = fm.actuation_blocks(robot)
    # every coordinate and motor in exactly one block
    rows = np.concatenate([blocks.unit_rows, blocks.block_rows])
    columns = np.concatenate([blocks.unit_columns, blocks.block_columns])
    assert sorted(rows) == list(range(robot.nu))
    assert sorted(columns) == list(range(robot.n_motors))
    # no entry of M_bar outside the blocks, anywhere
    rng = np.random.default_rng(3)
    inside = np.zeros((robot.nu, robot.n_motors), dtype=bool)
    inside[blocks.unit_rows, blocks.unit_columns] = True
    for b in range(blocks.row_starts.size - 1):
        r = blocks.block_rows[blocks.row_starts[b] : blocks.row_starts[b + 1]]
        c = blocks.block_columns[blocks.column_starts[b] : blocks.column_starts[b + 1]]
        inside[np.ix_(r, c)] = True
    for _ in range(50):
        M_bar = RobotState(robot, robot.random_configuration(rng)).motor_rate_map.T
        assert not np.any(M_bar[~inside])


def test_what_the_blocks_cannot_decide_goes_to_the_dense_functions(rng):
    robot = wbc.robots.load("trike_panda")
    terms = fm._robot_terms(robot)
    M_bar = RobotState(robot, robot.random_configuration(rng)).motor_rate_map.T.copy()
    weight = terms.default_weight
    blocks = fm.actuation_blocks(robot)
    lost = M_bar.copy()
    lost[blocks.unit_rows[0], blocks.unit_columns[0]] = 0.0  # a joint's motor lost
    assert fm.blocked_actuation(terms, robot, lost, weight) is None
    flat = M_bar.copy()
    r = blocks.block_rows[blocks.row_starts[0] : blocks.row_starts[1]]
    flat[r[0]] = 0.0  # the platform block loses a row: rank deficient
    assert fm.blocked_actuation(terms, robot, flat, weight) is None
    # and the actuation the controllers call then matches the dense path
    M_star, N = fm.actuation(terms, robot, M_bar, weight)
    np.testing.assert_allclose(M_star, fm.weighted_inverse(M_bar, weight), atol=1e-12)


def test_kernel_tolerance_is_null_spaces():
    import inspect

    default = inspect.signature(fm.null_space).parameters["tolerance"].default
    assert _actuation_kernel.NULL_TOLERANCE == default
