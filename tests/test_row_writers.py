"""The in-place row writers of the steady ticks give the tasks' and limits' values.

A writer (``Task._velocity_row_writer``, ``Constraint._bounds_writer``)
replaces, on a controller's steady tick, the calls to ``compute_jacobian`` /
``compute_desired_velocity`` or ``compute_bounds``. Each is checked here
against those methods on random states of every preset and Campion type
(the methods are themselves checked against finite differences in
test_tasks.py and test_constraints.py), and against an independent
computation (pinocchio's frame Jacobian times S, the damper bound).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.constraints import JointPositionLimit, MotorVelocityLimit
from wbc.model import RobotState
from wbc.tasks import FrameTask, JointLimitPotential, PostureTask

PRESETS = sorted(wbc.robots.PRESETS)


@pytest.fixture(scope="module", params=PRESETS)
def preset(request: pytest.FixtureRequest):
    return wbc.robots.load(request.param)


def states(robot, rng, n=20):
    for _ in range(n):
        q = robot.random_configuration(rng)
        yield RobotState(robot, q, rng.normal(size=robot.nu))


def written(writer, state, k, nu, J0=None):
    J_out = np.full((k, nu), np.nan) if J0 is None else J0.copy()
    b_out = np.full(k, np.nan)
    writer(state, J_out, b_out)
    return J_out, b_out


def test_world_position_rows(preset, rng):
    frame = wbc.robots.PRESETS[preset.name].end_effector
    task = FrameTask(preset, frame, axes="position", gain=3.0)
    writer = task._velocity_row_writer()
    assert writer is not None
    for state in states(preset, rng):
        target = state.frame_placement(frame).translation + rng.normal(size=3)
        task.set_target(target, velocity=rng.normal(size=3))
        J_out, b_out = written(writer, state, 3, preset.nu)
        # independent: pinocchio's Jacobian (world axes) times S, the error
        J = pin.getFrameJacobian(
            preset.model, state.data, preset.frame_id(frame), pin.LOCAL_WORLD_ALIGNED
        )
        scale = 1.0 + np.abs(J).max()
        np.testing.assert_allclose(J_out, (J @ state.S)[:3], rtol=0, atol=1e-14 * scale)
        p = state.frame_placement(frame).translation
        np.testing.assert_allclose(
            b_out, task.target_velocity[:3] - 3.0 * (p - target), rtol=0, atol=1e-14
        )
        # and the task's own methods (the reference path's values)
        np.testing.assert_allclose(
            J_out, task.compute_jacobian(state), rtol=0, atol=1e-14 * scale
        )
        np.testing.assert_array_equal(b_out, task.compute_desired_velocity(state))


def test_only_plain_world_axes_tasks_write(preset):
    frame = wbc.robots.PRESETS[preset.name].end_effector

    class Mine(FrameTask):
        pass

    local = FrameTask(preset, frame, axes="position", local=True)
    assert local._velocity_row_writer() is None
    assert Mine(preset, frame, axes="position")._velocity_row_writer() is None
    assert Mine(preset, frame, axes="pose")._velocity_row_writer() is None


@pytest.mark.parametrize(
    "axes", ["pose", "orientation", "x", ("x", "rz"), ("ry",), ("y", "z", "rx")]
)
def test_world_frame_rows(preset, rng, axes):
    frame = wbc.robots.PRESETS[preset.name].end_effector
    task = FrameTask(preset, frame, axes=axes, gain=2.0)
    writer = task._velocity_row_writer()
    assert writer is not None
    k = task.dimension
    for n, state in enumerate(states(preset, rng, n=8)):
        here = state.frame_placement(frame)
        turn = pin.exp3(rng.normal(size=3) * 0.5)
        target = pin.SE3(turn @ here.rotation, here.translation + rng.normal(size=3))
        twist = None if n % 2 else rng.normal(size=6)  # with and without feed-forward
        task.set_target(target, velocity=twist)
        J_out, b_out = written(writer, state, k, preset.nu)
        J = task.compute_jacobian(state)
        scale = 1.0 + np.abs(J).max()
        np.testing.assert_allclose(J_out, J, rtol=0, atol=1e-13 * scale)
        b = task.compute_desired_velocity(state)
        np.testing.assert_allclose(b_out, b, rtol=0, atol=1e-13 * (1 + np.abs(b).max()))
        # independent: the rows are the error's rate (central differences)
        u, h = rng.normal(size=preset.nu), 1e-6
        moved = [
            pin.integrate(preset.model, state.q, preset.S(state.q) @ u * step)
            for step in (h, -h)
        ]
        ahead, behind = (task.compute_error(RobotState(preset, q)) for q in moved)
        rate = (ahead - behind) / (2 * h)
        np.testing.assert_allclose(J_out @ u, rate, rtol=1e-5, atol=1e-6 * scale)


def posture_error(task, state, index):
    """q_m - q_m,d, continuous joints' wrapped by complex numbers (independent)."""
    e = state.arm_positions[index] - task.target
    turned = np.angle(np.exp(1j * e))  # in (-pi, pi]: the same angle
    return np.where(task._continuous, turned, e)


def posture_targets(task, state, index, rng):
    """Random targets, and targets a few turns away from q_m on continuous joints."""
    k = task.dimension
    yield rng.normal(size=k)
    turns = np.where(task._continuous, 2.0 * np.pi * rng.integers(-3, 4, size=k), 0.0)
    yield state.arm_positions[index] + turns + 0.1 * rng.normal(size=k)


def test_posture_rows(preset, rng):
    joints = list(preset.arm_joint_names)
    for chosen in (None, joints[1::2]):
        task = PostureTask(preset, joints=chosen, gain=2.0)
        writer = task._velocity_row_writer()
        assert writer is not None  # continuous joints too (pr2's rolls)
        k = task.dimension
        J0 = task.compute_jacobian(RobotState(preset, preset.neutral()))
        index = [joints.index(j) for j in task.joints]
        for state in states(preset, rng):
            for target in posture_targets(task, state, index, rng):
                task.set_target(target)
                J_out, b_out = written(writer, state, k, preset.nu, J0)
                np.testing.assert_array_equal(J_out, J0)  # constant: left as it was
                b = task.compute_desired_velocity(state)
                np.testing.assert_array_equal(b_out, b)  # the same floats
                expected = -2.0 * posture_error(task, state, index)
                np.testing.assert_allclose(b_out, expected, rtol=0, atol=1e-13)


def test_presets_with_continuous_arm_joints_are_covered():
    """pr2's forearm and wrist rolls are continuous: the wrapped rows are tested."""
    task = PostureTask(wbc.robots.load("pr2"))
    assert task._any_continuous
    assert task._velocity_row_writer() == task._write_wrapped_rows
    assert task._torque_row_writer() == task._write_wrapped_torque_rows


def potential_gradient_by_differences(task, state, h=1e-6):
    """S^T grad P by central differences of P along pin.integrate(q, S e_j h)."""
    robot = state.robot
    S = state.S
    out = np.empty(robot.nu)
    for j in range(robot.nu):
        step = S[:, j] * h
        ahead = RobotState(robot, pin.integrate(robot.model, state.q, step))
        behind = RobotState(robot, pin.integrate(robot.model, state.q, -step))
        out[j] = (task.compute_value(ahead) - task.compute_value(behind)) / (2 * h)
    return out


def test_joint_limit_potential_rows(preset, rng):
    joints = list(preset.arm_joint_names)
    for chosen in (None, joints[::2]):
        task = JointLimitPotential(preset, joints=chosen, gain=3.0, kp=20.0, kd=4.0)
        velocity, torque = task._velocity_row_writer(), task._torque_row_writer()
        assert velocity is not None and torque is not None
        nu = preset.nu
        J0 = task.compute_jacobian(RobotState(preset, preset.neutral()))
        for state in states(preset, rng, n=8):
            J_out, b_out = written(velocity, state, nu, nu, J0)
            np.testing.assert_array_equal(J_out, J0)  # the identity, left as it was
            b = task.compute_desired_velocity(state)
            assert b_out.tobytes() == b.tobytes()  # the same floats, zeros' signs too
            gradient = potential_gradient_by_differences(task, state)
            np.testing.assert_allclose(b_out, -3.0 * gradient, rtol=1e-6, atol=1e-8)
            J_out, b_out = written(torque, state, nu, nu, J0)
            b = task.compute_desired_acceleration(state) - task.compute_drift(state)
            assert b_out.tobytes() == b.tobytes()
            expected = -20.0 * gradient - 4.0 * state.u
            np.testing.assert_allclose(b_out, expected, rtol=1e-6, atol=1e-7)


def test_a_joint_limit_potential_subclass_does_not_write(preset):
    class Shifted(JointLimitPotential):
        def compute_reference_velocity(self, state):
            return np.ones(self.dimension)

    task = Shifted(preset)
    assert task._velocity_row_writer() is None
    assert task._torque_row_writer() is None


def test_joint_position_limit_bounds(preset, rng):
    for options in ({}, {"deceleration": 5.0}, {"gain": 2000.0}, {"margin": 0.05}):
        limit = JointPositionLimit(preset, **options)
        writer = limit._bounds_writer()
        assert writer is not None
        for state in states(preset, rng, n=10):
            for dt in (1e-3, 1e-2):
                bounds = limit.compute_bounds(state, dt)
                lower = np.full(bounds.lower.shape, np.nan)
                upper = np.full(bounds.upper.shape, np.nan)
                writer(state, dt, lower, upper)
                np.testing.assert_array_equal(lower, bounds.lower)
                np.testing.assert_array_equal(upper, bounds.upper)
                if options in ({}, {"margin": 0.05}):  # the damper alone
                    k = min(limit.gain, 1.0 / dt)
                    q = state.arm_positions[limit._index]
                    np.testing.assert_allclose(upper, k * (limit.upper - q), atol=1e-12)
                    np.testing.assert_allclose(lower, k * (limit.lower - q), atol=1e-12)


def test_other_constraints_do_not_write(preset):
    class Mine(JointPositionLimit):
        pass

    assert Mine(preset)._bounds_writer() is None
    assert MotorVelocityLimit(preset)._bounds_writer() is None


def test_world_position_rows_at_torque_level(preset, rng):
    frame = wbc.robots.PRESETS[preset.name].end_effector
    for options in ({"gain": 3.0}, {"kp": 40.0, "kd": 3.0}):
        task = FrameTask(preset, frame, axes="position", **options)
        writer = task._torque_row_writer()
        assert writer is not None
        for state in states(preset, rng, n=10):
            target = state.frame_placement(frame).translation + rng.normal(size=3)
            task.set_target(
                target, velocity=rng.normal(size=3), acceleration=rng.normal(size=3)
            )
            J_out, b_out = written(writer, state, 3, preset.nu)
            J = task.compute_jacobian(state)
            scale = 1.0 + np.abs(J).max()
            np.testing.assert_allclose(J_out, J, rtol=0, atol=1e-14 * scale)
            b = task.compute_desired_acceleration(state) - task.compute_drift(state)
            size = 1.0 + np.abs(b).max() + task.kd * np.abs(J @ state.u).max()
            np.testing.assert_allclose(b_out, b, rtol=0, atol=1e-14 * size)
            # independent: the frame's acceleration at u_dot = 0 by pinocchio
            p = state.frame_placement(frame).translation
            e_dot = J @ state.u - task.target_velocity[:3]
            drift = state.frame_drift_acceleration(frame)[:3]
            expected = (
                task.target_acceleration[:3]
                - task.kp * (p - target)
                - task.kd * e_dot
                - drift
            )
            np.testing.assert_allclose(b_out, expected, rtol=0, atol=1e-12 * size)


def test_posture_rows_at_torque_level(preset, rng):
    joints = list(preset.arm_joint_names)
    for chosen in (None, joints[1::2]):
        task = PostureTask(preset, joints=chosen, kp=30.0)
        writer = task._torque_row_writer()
        assert writer is not None
        J0 = task.compute_jacobian(RobotState(preset, preset.neutral()))
        index = [joints.index(j) for j in task.joints]
        for state in states(preset, rng):
            for target in posture_targets(task, state, index, rng):
                task.set_target(target)
                J_out, b_out = written(writer, state, task.dimension, preset.nu, J0)
                np.testing.assert_array_equal(J_out, J0)
                b = task.compute_desired_acceleration(state) - task.compute_drift(state)
                np.testing.assert_array_equal(b_out, b)
                e = posture_error(task, state, index)
                expected = -30.0 * e - task.kd * (J0 @ state.u)
                np.testing.assert_allclose(b_out, expected, rtol=0, atol=1e-11)


def test_a_writer_follows_local_set_later(preset, rng):
    frame = wbc.robots.PRESETS[preset.name].end_effector
    for axes in ("position", "pose"):
        task = FrameTask(preset, frame, axes=axes, gain=2.0)
        writers = [task._velocity_row_writer()]
        if axes == "position":
            writers.append(task._torque_row_writer())
        task.local = True  # after the writers were made
        state = next(states(preset, rng, n=1))
        task.set_target(state.frame_placement(frame), velocity=rng.normal(size=6))
        for level, writer in zip(("velocity", "torque"), writers, strict=False):
            J_out, b_out = written(writer, state, task.dimension, preset.nu)
            np.testing.assert_array_equal(J_out, task.compute_jacobian(state))
            if level == "velocity":
                b = task.compute_desired_velocity(state)
            else:
                b = task.compute_desired_acceleration(state) - task.compute_drift(state)
            np.testing.assert_array_equal(b_out, b)


@pytest.mark.parametrize("axes", ["pose", "orientation", ("x", "rz"), ("ry",)])
def test_world_frame_rows_at_torque_level(preset, rng, axes):
    frame = wbc.robots.PRESETS[preset.name].end_effector
    task = FrameTask(preset, frame, axes=axes, gain=3.0)
    writer = task._torque_row_writer()
    assert writer is not None
    k = task.dimension
    for n, state in enumerate(states(preset, rng, n=8)):
        here = state.frame_placement(frame)
        turn = pin.exp3(rng.normal(size=3) * (1e-3 if n % 3 == 0 else 0.7))
        target = pin.SE3(turn @ here.rotation, here.translation + rng.normal(size=3))
        moving = n % 2 == 0  # with and without feed-forward
        task.set_target(
            target,
            velocity=rng.normal(size=6) if moving else None,
            acceleration=rng.normal(size=6) if moving else None,
        )
        J_out, b_out = written(writer, state, k, preset.nu)
        J = task.compute_jacobian(state)
        scale = 1.0 + np.abs(J).max()
        np.testing.assert_allclose(J_out, J, rtol=0, atol=1e-13 * scale)
        b = task.compute_desired_acceleration(state) - task.compute_drift(state)
        size = 1.0 + np.abs(b).max() + task.kd * np.abs(J @ state.u).max()
        np.testing.assert_allclose(b_out, b, rtol=0, atol=1e-12 * size)
        # independent: the drift is the error's second derivative at u_dot = 0,
        # by central differences of the error rate along the motion (a fixed,
        # still target: J_e u is then the error's rate)
        task.set_target(target)
        J_still, b_still = written(writer, state, k, preset.nu)
        h = 1e-6

        def error_rate(sign, state=state, h=h):
            q = pin.integrate(
                preset.model, state.q, preset.S(state.q) @ state.u * sign * h
            )
            moved = RobotState(preset, q, state.u)
            return task.compute_jacobian(moved) @ state.u

        second = (error_rate(1.0) - error_rate(-1.0)) / (2 * h)
        e = task.compute_error(state)
        e_dot = J_still @ state.u
        expected = -task.kp * e - task.kd * e_dot - second
        np.testing.assert_allclose(b_still, expected, rtol=1e-5, atol=1e-5 * size)


def test_support_columns_and_joints_with_a_bias():
    """The compiled drift needs joints whose bias c_J is zero; others: None."""
    from wbc.tasks.frame_task import _support_columns

    model = pin.Model()
    planar = model.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "base")
    arm = model.addJoint(planar, pin.JointModelRZ(), pin.SE3.Random(), "arm")
    odd = model.addJoint(arm, pin.JointModelSphericalZYX(), pin.SE3.Random(), "odd")
    tool = model.addFrame(
        pin.Frame("tool", arm, 0, pin.SE3.Random(), pin.FrameType.OP_FRAME)
    )
    wrist = model.addFrame(
        pin.Frame("wrist", odd, 0, pin.SE3.Random(), pin.FrameType.OP_FRAME)
    )
    support, ends = _support_columns(model, tool)
    np.testing.assert_array_equal(support, [0, 1, 2, 3])  # planar (3), then RZ
    np.testing.assert_array_equal(ends, [3, 3, 3, 4])
    assert _support_columns(model, wrist) is None  # SphericalZYX: c_J != 0


def test_world_rows_equal_pinocchios_jacobian_bit_for_bit(preset, rng):
    """J from data.J and the frame's position is pinocchio's LOCAL_WORLD_ALIGNED J."""
    frame = wbc.robots.PRESETS[preset.name].end_effector
    task = FrameTask(preset, frame, axes="position", gain=3.0)
    writer = task._velocity_row_writer()
    for state in states(preset, rng, n=5):
        task.set_target(state.frame_placement(frame).translation)
        J_out, _ = written(writer, state, 3, preset.nu)
        J = pin.getFrameJacobian(
            preset.model, state.data, preset.frame_id(frame), pin.LOCAL_WORLD_ALIGNED
        )
        # J S in plain order (as the kernel sums), from pinocchio's J: the same bits
        S = state.S
        plain = np.array(
            [
                [
                    sum((J[i, c] * S[c, j] for c in range(S.shape[0])), 0.0)
                    for j in range(S.shape[1])
                ]
                for i in range(3)
            ]
        )
        np.testing.assert_array_equal(J_out, plain)
