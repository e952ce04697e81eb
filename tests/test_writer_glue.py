"""The row writers' Python glue gives the floats of the calls it replaces.

The world-axes FrameTask writers keep the target's arrays from
``set_target``, compute the frame's position from the parent joint's live
``data.oMi`` views in the kernel (instead of ``pin.updateFramePlacement``),
keep (kp, kd) while the gains are the same objects, and call the kernels'
compiled entry points when every argument's type is certain. Each of these
must leave J_out and b_out bit for bit as before: checked here against
pinocchio's frame placement and Jacobian and the tasks' methods, on random
states of several presets.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.model import RobotState
from wbc.tasks import FrameTask, PostureTask, _rows_kernel

PRESETS = ("tiago", "tiago_pro", "pr2", "trike_panda")


@pytest.fixture(scope="module", params=PRESETS)
def preset(request: pytest.FixtureRequest):
    return wbc.robots.load(request.param)


def states(robot, rng, n=10):
    for _ in range(n):
        q = robot.random_configuration(rng)
        yield RobotState(robot, q, rng.normal(size=robot.nu))


def plain_product(J: np.ndarray, S: np.ndarray) -> np.ndarray:
    """J S by left-to-right dot products (the kernels' order), in Python floats."""
    out = np.empty((J.shape[0], S.shape[1]))
    for i in range(J.shape[0]):
        for j in range(S.shape[1]):
            total = 0.0
            for c in range(S.shape[0]):
                total += float(J[i, c]) * float(S[c, j])
            out[i, j] = total
    return out


def pinocchio_position(state: RobotState, frame: str) -> np.ndarray:
    fid = state.robot.frame_id(frame)
    return pin.updateFramePlacement(
        state.robot.model, state._kinematics(), fid
    ).translation.copy()


def test_frame_placement_is_pinocchios(preset, rng):
    """oMf = oMi[parent] * placement in the kernel: pinocchio's floats, every frame."""
    model = preset.model
    data = model.createData()
    R_out, t_out = np.empty((3, 3), order="F"), np.empty(3)
    for _ in range(40):
        q = preset.random_configuration(rng)
        pin.computeJointJacobians(model, data, q)
        for fid in range(model.nframes):
            frame = model.frames[fid]
            oMi = data.oMi[frame.parentJoint]
            _rows_kernel.frame_placement(
                oMi.rotation,
                oMi.translation,
                np.ascontiguousarray(frame.placement.rotation),
                np.array(frame.placement.translation),
                R_out,
                t_out,
            )
            oMf = pin.updateFramePlacement(model, data, fid)
            assert np.array_equal(t_out, oMf.translation), (preset.name, fid)
            assert np.array_equal(R_out, oMf.rotation), (preset.name, fid)


def test_position_rows_are_bit_for_bit(preset, rng):
    """Velocity level: J_out = J S (plain order), b_out = compute_desired_velocity."""
    frame = wbc.robots.PRESETS[preset.name].end_effector
    task = FrameTask(preset, frame, axes="position", gain=3.0)
    writer = task._velocity_row_writer()
    assert writer is not None
    J_out, b_out = np.full((3, preset.nu), np.nan), np.full(3, np.nan)
    for i, state in enumerate(states(preset, rng)):
        p = pinocchio_position(state, frame)
        if i % 3 == 0:  # a position target
            task.set_target(p + rng.normal(size=3), velocity=rng.normal(size=3))
        elif i % 3 == 1:  # an SE3 target
            target = pin.SE3(pin.exp3(rng.normal(size=3)), p + rng.normal(size=3))
            task.set_target(target, velocity=rng.normal(size=6))
        else:  # assigned directly: the writer reads the new target
            task.target = pin.SE3(pin.exp3(rng.normal(size=3)), p + rng.normal(size=3))
        writer(state, J_out, b_out)
        p_d = task.target.translation
        # the frame's position: pinocchio's floats (through b_out), the target's
        expected = task.target_velocity[:3] - 3.0 * (p - p_d)
        assert np.array_equal(b_out, expected)
        assert np.array_equal(b_out, task.compute_desired_velocity(state))
        J = state.frame_jacobian(frame)  # pin.getFrameJacobian, LOCAL_WORLD_ALIGNED
        assert np.array_equal(J_out, plain_product(J[:3], state.S))


def test_position_torque_rows_are_bit_for_bit(preset, rng):
    """Torque level: b_out as the kernel's formula with pinocchio's position."""
    frame = wbc.robots.PRESETS[preset.name].end_effector
    fid = preset.frame_id(frame)
    task = FrameTask(preset, frame, axes="position", gain=3.0)
    writer = task._torque_row_writer()
    assert writer is not None
    J_out, b_out = np.full((3, preset.nu), np.nan), np.full(3, np.nan)
    for i, state in enumerate(states(preset, rng)):
        p = pinocchio_position(state, frame)
        if i % 2:
            task.set_target(
                p + rng.normal(size=3),
                velocity=rng.normal(size=3),
                acceleration=rng.normal(size=3),
            )
        else:
            task.target = pin.SE3(np.eye(3), p + rng.normal(size=3))
        # the gains change between calls: the kept (kp, kd) follow
        if i % 4 == 1:
            task.gain = float(rng.uniform(0.5, 5.0))
        elif i % 4 == 2:
            task._kp, task._kd = float(rng.uniform(1, 50)), None
        elif i % 4 == 3:
            task._kd = float(rng.uniform(1, 10))
        writer(state, J_out, b_out)
        J = state.frame_jacobian(frame)
        J_bar = plain_product(J[:3], state.S)
        assert np.array_equal(J_out, J_bar)
        drift = np.empty(6)  # the frame's classical drift, from pinocchio's position
        _rows_kernel._classical_drift(
            state.data.J,
            task._support,
            task._support_ends,
            p,
            state.v,
            state.drift_joint_acceleration,
            drift,
        )
        kp, kd = task.kp, task.kd  # the properties, not the kept pair
        v_d, a_d, p_d = (
            task.target_velocity,
            task.target_acceleration,
            task.target.translation,
        )
        for r in range(3):
            rate = 0.0
            for j in range(preset.nu):
                rate += float(J_bar[r, j]) * float(state.u[j])
            e_dot = rate - v_d[r]
            expected = a_d[r] - kp * (p[r] - p_d[r]) - kd * e_dot - drift[r]
            assert b_out[r] == expected, (preset.name, i, r)
        # and the methods, to rounding (their drift is pinocchio's)
        b = task.compute_desired_acceleration(state) - task.compute_drift(state)
        size = 1.0 + np.abs(b).max() + kd * np.abs(J_bar @ state.u).max()
        np.testing.assert_allclose(b_out, b, rtol=0, atol=1e-13 * size)
        assert fid == task.frame_index


@pytest.mark.parametrize("axes", ["pose", ("x", "rz")])
def test_frame_rows_follow_targets(preset, rng, axes):
    """The other world-axes writers: their kernels with pinocchio's arguments.

    The arguments read as the writers read them before (the frame's
    placement by ``pin.updateFramePlacement``, the target's arrays from the
    SE3 set or assigned last, the gains from the properties); and the
    methods, to rounding.
    """
    frame = wbc.robots.PRESETS[preset.name].end_effector
    fid = preset.frame_id(frame)
    task = FrameTask(preset, frame, axes=axes, gain=2.0)
    velocity_writer = task._velocity_row_writer()
    torque_writer = task._torque_row_writer()
    assert velocity_writer is not None and torque_writer is not None
    k, nu = task.dimension, preset.nu
    J_out, b_out = np.full((k, nu), np.nan), np.full(k, np.nan)
    J_ref, b_ref = np.full((k, nu), np.nan), np.full(k, np.nan)
    coordinates = np.flatnonzero(task.mask).astype(np.int64)
    for i, state in enumerate(states(preset, rng, n=6)):
        p = pinocchio_position(state, frame)
        target = pin.SE3(pin.exp3(rng.normal(size=3)), p + rng.normal(size=3))
        if i % 2:
            task.set_target(
                target, velocity=rng.normal(size=6), acceleration=rng.normal(size=6)
            )
        else:
            task.target = target
        data = state._kinematics()
        placement = pin.updateFramePlacement(preset.model, data, fid)
        E = placement.rotation.dot(task.target.rotation.T)
        common = (placement.translation, task.target.translation, E, pin.log3(E))
        velocity_writer(state, J_out, b_out)
        _rows_kernel.frame_rows(
            data.J, task._support, state.S, *common, pin.Jlog3(E).T,
            task.target_velocity, coordinates, task.gain, J_ref, b_ref,
        )  # fmt: skip
        assert np.array_equal(J_out, J_ref) and np.array_equal(b_out, b_ref)
        b = task.compute_desired_velocity(state)
        np.testing.assert_allclose(b_out, b, rtol=0, atol=1e-13 * (1 + abs(b).max()))
        task.gain = float(rng.uniform(0.5, 5.0))
        torque_writer(state, J_out, b_out)
        _rows_kernel.frame_torque_rows(
            data.J, task._support, task._support_ends, state.S, state.v,
            state.drift_joint_acceleration, state.u, *common, pin.Jlog3(E).T,
            task.target_velocity, task.target_acceleration, coordinates, task.kp,
            task.kd, J_ref, b_ref,
        )  # fmt: skip
        assert np.array_equal(J_out, J_ref) and np.array_equal(b_out, b_ref)
        b = task.compute_desired_acceleration(state) - task.compute_drift(state)
        J = task.compute_jacobian(state)
        size = 1.0 + np.abs(b).max() + task.kd * np.abs(J @ state.u).max()
        np.testing.assert_allclose(b_out, b, rtol=0, atol=1e-12 * size)


def test_posture_torque_rows_follow_gains(preset, rng):
    """Posture at torque level: compute_desired_acceleration bit for bit."""
    joints = [
        name
        for name, joint_id in zip(
            preset.arm_joint_names, preset.arm_joint_ids, strict=True
        )
        if preset.model.joints[joint_id].nq == 1
    ]
    task = PostureTask(preset, joints=joints, gain=2.0)
    writer = task._torque_row_writer()
    if writer is None:
        pytest.skip("a continuous joint: no writer")
    k = task.dimension
    J_out, b_out = np.zeros((k, preset.nu)), np.full(k, np.nan)
    for i, state in enumerate(states(preset, rng)):
        if i % 3 == 0:
            task.gain = float(rng.uniform(0.5, 5.0))
        elif i % 3 == 1:
            task._kp = float(rng.uniform(1, 50))
        else:
            task._kd = float(rng.uniform(1, 10))
        task.set_target(rng.normal(size=k) * 0.1)
        writer(state, J_out, b_out)
        assert np.array_equal(b_out, task.compute_desired_acceleration(state))


def test_kept_gains_are_the_properties():
    """(kp, kd) kept per (gain, kp, kd) objects: a new gain gives new values."""
    robot = wbc.robots.load("tiago")
    task = PostureTask(robot, gain=2.0)
    assert task._torque_gains() == (4.0, 4.0)
    task.gain = 3.0
    assert task._torque_gains() == (task.kp, task.kd) == (9.0, 6.0)
    task._kd = 1.0
    assert task._torque_gains() == (9.0, 1.0)
    task._kp = 16.0
    assert task._torque_gains() == (16.0, 1.0)
    task._kd = None
    assert task._torque_gains() == (16.0, 8.0)
    gain = np.array(1.0)  # not a float: never kept (it could change in place)
    task._kp = None
    task.gain = gain
    assert task._torque_gains() == (1.0, 2.0)
    gain[...] = 2.0
    assert task._torque_gains() == (4.0, 4.0)


def test_unchecked_entry_points_only_for_certain_types(rng):
    """The kernels' entry points read arrays unchecked: other types go to numba.

    A strided b_out or twist, a Fortran-ordered J_out are refused by numba's
    dispatch (TypeError, as before), never read as C arrays; a twist assigned
    directly, or two callers' output arrays in turn, give the same rows.
    """
    robot = wbc.robots.load("tiago")
    frame = wbc.robots.PRESETS["tiago"].end_effector
    task = FrameTask(robot, frame, np.ones(3), axes="position", gain=3.0)
    posture = PostureTask(robot, gain=2.0)
    pose = FrameTask(robot, frame, pin.SE3.Random(), gain=3.0)
    writers = (
        (task, task._velocity_row_writer(), task._torque_row_writer()),
        (posture, posture._velocity_row_writer(), posture._torque_row_writer()),
        (pose, pose._velocity_row_writer(), pose._torque_row_writer()),
    )
    state = next(states(robot, rng, n=1))
    for owner, velocity_writer, torque_writer in writers:
        k = owner.dimension
        J_a, b_a = np.zeros((k, robot.nu)), np.zeros(k)
        J_b, b_b = np.zeros((k, robot.nu)), np.zeros(k)
        for writer in (velocity_writer, torque_writer):
            writer(state, J_a, b_a)
            writer(state, J_b, b_b)  # another caller's arrays
            assert np.array_equal(J_a, J_b) and np.array_equal(b_a, b_b)
            writer(state, J_a, b_a)
            assert np.array_equal(b_a, b_b)
            with pytest.raises(TypeError):  # strided
                writer(state, J_a, np.zeros(2 * k)[::2])
            if owner is not posture:
                with pytest.raises(TypeError):  # column-major
                    writer(
                        state,
                        np.asfortranarray(np.zeros((k, 3 * robot.nu)))[:, ::3],
                        b_a,
                    )
    for writer, expected in (
        (writers[0][1], lambda: task.compute_desired_velocity(state)),
        (writers[0][2], None),
    ):
        J_out, b_out = np.zeros((3, robot.nu)), np.zeros(3)
        task.target_velocity = rng.normal(size=6)  # assigned: checked, then used
        writer(state, J_out, b_out)
        if expected is not None:
            assert np.array_equal(b_out, expected())
        task.target_velocity = np.arange(12.0)[::2]  # strided: numba refuses it
        with pytest.raises(TypeError):
            writer(state, J_out, b_out)
    posture.target = np.arange(2.0 * posture.dimension)[::2]  # assigned, strided
    with pytest.raises(TypeError):
        writers[1][2](
            state, np.zeros((posture.dimension, robot.nu)), np.zeros(posture.dimension)
        )
    posture.target = rng.normal(size=posture.dimension) * 0.1  # assigned, C
    b_out = np.zeros(posture.dimension)
    writers[1][2](state, np.zeros((posture.dimension, robot.nu)), b_out)
    assert np.array_equal(b_out, posture.compute_desired_acceleration(state))
