"""Constraints: their rows mean what they say (motor rates, dampers, distances)."""

import numpy as np
import pinocchio as pin
import pytest
from test_tasks_potentials import pr2_distance_cases, reference_pairs

from wbc.constraints import (
    Inequality,
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
    ObstacleAvoidance,
)
from wbc.exceptions import ConstraintDefinitionError, JointNotFound
from wbc.model import RobotState
from wbc.tasks import Obstacle, RobotBody

DT = 0.01  # [s]


def test_motor_velocity_rows_are_motor_rates(robot, rng):
    constraint = MotorVelocityLimit(robot, scale=0.5)
    np.testing.assert_allclose(constraint.rate_max, 0.5 * robot.motor_velocity_limit)
    for _ in range(20):
        q = robot.random_configuration(rng)
        u = rng.normal(size=robot.nu)
        state = RobotState(robot, q, u)
        ineq = constraint.compute_inequalities(RobotState(robot, q), DT)
        assert ineq.variable == "u"
        rates = state.v[robot.motor_v_index]  # motor joints' velocities in v = S u
        holds = bool(np.all(np.abs(rates) <= constraint.rate_max))
        assert holds == bool(np.all(ineq.G @ u <= ineq.h))


def test_motor_acceleration_rows_are_motor_accelerations(robot, rng):
    constraint = MotorAccelerationLimit(robot, acceleration_max=5.0)
    h = 1e-6
    for _ in range(5):
        q = robot.random_configuration(rng)
        u, u_dot = rng.normal(size=robot.nu), rng.normal(size=robot.nu)
        state = RobotState(robot, q, u)
        ineq = constraint.compute_inequalities(state, DT)
        assert ineq.variable == "u_dot"
        n = robot.n_motors
        acc_rows = ineq.G[:n] @ u_dot - (ineq.h[:n] - 5.0)  # = M u_dot + M_dot u

        def rates(t, q=q, v=state.v, u=u, u_dot=u_dot):
            q_t = pin.integrate(robot.model, q, v * t)
            return robot.motor_rate_map(q_t) @ (u + t * u_dot)

        fd = (rates(h) - rates(-h)) / (2 * h)
        np.testing.assert_allclose(acc_rows, fd, atol=1e-6)


def test_joint_position_damper_never_crosses_a_limit(robot, rng):
    constraint = JointPositionLimit(robot, gain=1e3)  # effective gain 1/dt
    lo, hi = robot.arm_position_limits
    worst = -np.inf
    for _ in range(200):
        q = robot.random_configuration(rng)
        ineq = constraint.compute_inequalities(RobotState(robot, q), DT)
        n = robot.n_arm
        upper, lower = ineq.h[:n], -ineq.h[n:]  # box bounds on u_m
        for u_m in (upper, lower, rng.uniform(lower, upper)):
            q_next = robot.arm_positions(q) + u_m * DT
            worst = max(worst, np.max(q_next - hi), np.max(lo - q_next))
    assert worst <= 1e-12


def test_joint_outside_its_limit_is_pushed_back(robot):
    constraint = JointPositionLimit(robot, gain=10.0)
    q = robot.neutral()
    lo, hi = robot.arm_position_limits
    joint = robot.model.joints[robot.arm_joint_ids[1]]
    q[joint.idx_q] = hi[1] + 0.1
    ineq = constraint.compute_inequalities(RobotState(robot, q), DT)
    assert ineq.h[1] == pytest.approx(-1.0)  # u <= 10 * (-0.1)


def test_obstacle_damper_rows_bound_the_distance_rate(robot, rng):
    state0 = RobotState(robot, robot.neutral())
    p = state0.frame_placement("ee").translation
    ball = Obstacle.sphere(0.1, p + np.array([0.25, 0.0, 0.0]), name="ball")
    constraint = ObstacleAvoidance(
        robot,
        [RobotBody("ee", 0.05)],
        [ball],
        safety_distance=0.02,
        influence_distance=0.3,
        gain=5.0,
    )
    u = rng.normal(size=robot.nu)
    state = RobotState(robot, robot.neutral(), u)
    ineq = constraint.compute_inequalities(state, DT)
    (pair,) = constraint.distances.compute(state)
    assert ineq.h[0] == pytest.approx(5.0 * (pair.distance - 0.02))

    def distance(t):
        q = pin.integrate(robot.model, state.q, state.v * t)
        return constraint.distances.compute(RobotState(robot, q))[0].distance

    d_dot = (distance(1e-6) - distance(-1e-6)) / 2e-6
    assert -(ineq.G[0] @ u) == pytest.approx(d_dot, abs=1e-6)
    far = Obstacle.sphere(0.1, p + np.array([3.0, 0.0, 0.0]))
    assert (
        ObstacleAvoidance(robot, [RobotBody("ee")], [far]).compute_inequalities(
            state, DT
        )
        is None
    )


def test_torque_limit_is_a_box_and_not_relaxable(robot):
    constraint = MotorTorqueLimit(robot, scale=0.8)
    ineq = constraint.compute_inequalities(RobotState(robot, robot.neutral()), DT)
    assert ineq.variable == "torque" and not constraint.relaxable
    np.testing.assert_allclose(ineq.h[: robot.n_motors], 0.8 * robot.motor_torque_limit)


def test_constraint_parameter_errors(robot):
    with pytest.raises(ConstraintDefinitionError, match="one limit per motor"):
        MotorVelocityLimit(robot, rate_max=[1.0, 2.0])
    with pytest.raises(ConstraintDefinitionError, match="> 0"):
        MotorVelocityLimit(robot, rate_max=-1.0)
    with pytest.raises(ConstraintDefinitionError, match="scale"):
        MotorTorqueLimit(robot, scale=np.nan)
    with pytest.raises(JointNotFound):
        JointPositionLimit(robot, joints=["nope"])
    with pytest.raises(ConstraintDefinitionError):
        ObstacleAvoidance(
            robot,
            [RobotBody("ee")],
            [Obstacle.sphere(0.1, np.zeros(3))],
            safety_distance=0.5,
            influence_distance=0.3,
        )
    with pytest.raises(ConstraintDefinitionError, match="priority"):
        MotorVelocityLimit(robot, priority=-1)
    with pytest.raises(ConstraintDefinitionError, match="variable"):
        Inequality(np.eye(2), np.ones(2), variable="v")


def test_obstacle_damper_rows_are_the_pre_kernel_rows_byte_for_byte():
    robot, model, states = pr2_distance_cases()
    constraint = ObstacleAvoidance(
        robot,
        model.bodies,
        model.obstacles,
        safety_distance=0.02,
        influence_distance=0.35,
        gain=5.0,
    )
    k = min(5.0, 1.0 / DT)
    rows_seen = 0
    for state in states:
        pairs = reference_pairs(model, state)
        close = [(d, g) for d, _, _, _, g in pairs if d < 0.35]
        ineq = constraint.compute_inequalities(state, DT)
        if not close:
            assert ineq is None
            continue
        G = np.array([-(g @ state.S) for _, g in close])
        h = np.array([k * (d - 0.02) for d, _ in close])
        assert ineq.G.tobytes() == G.tobytes() and ineq.h.tobytes() == h.tobytes()
        rows_seen += len(close)
        # each row is the distance rate along a motion: central differences
        u = np.random.default_rng(rows_seen).standard_normal(robot.nu)
        v = state.S @ u
        for row, (pair_index, _) in zip(
            ineq.G, [(i, p) for i, p in enumerate(pairs) if p[0] < 0.35], strict=True
        ):

            def distance(t, i=pair_index, q0=state.q, v=v):
                q = pin.integrate(robot.model, q0, v * t)
                return reference_pairs(model, RobotState(robot, q))[i][0]

            d_dot = (distance(1e-6) - distance(-1e-6)) / 2e-6
            assert -(row @ u) == pytest.approx(d_dot, abs=1e-5)
    assert rows_seen >= 2 * len(states)
