"""Arbitration on a real robot held near the boundary of two criticalities (§IV.C)."""

import math

import numpy as np
import pytest

import wbc.robots
from wbc.mission import ArbitratedPotential, Arbitrator
from wbc.model import RobotState
from wbc.robots.presets import home_configuration
from wbc.tasks import (
    DistanceModel,
    JointLimitPotential,
    Obstacle,
    ObstacleDistancePotential,
    RobotBody,
)

DT = 0.01
INFLUENCE = 0.4  # [m]


@pytest.fixture(scope="module")
def setup():
    return build_setup()


def build_setup():
    robot = wbc.robots.load("tiago")
    q0 = home_configuration(robot)
    joint = "arm_4_joint"
    j = robot.model.joints[robot.joint_id(joint)]
    lo, hi = (
        robot.model.lowerPositionLimit[j.idx_q],
        robot.model.upperPositionLimit[j.idx_q],
    )
    tool = RobotState(robot, q0).frame_placement("arm_tool_link").translation
    # an obstacle 0.16 m from the tool sphere: obstacle criticality about 0.6
    obstacle = Obstacle.sphere(0.05, tool + [0.0, 0.0, -0.16 - 0.05 - 0.03])
    body = RobotBody("arm_tool_link", radius=0.03)
    distances = DistanceModel(robot, [body], [obstacle])

    def joint_criticality(state):  # 0 mid-range, 1 at the upper limit
        x = state.q[j.idx_q]
        return float(np.clip((x - 0.5 * (lo + hi)) / (0.5 * (hi - lo)), 0.0, 1.0))

    def obstacle_criticality(state):  # 0 beyond the influence distance, 1 in contact
        d = min(x.distance for x in distances.compute(state))
        return float(np.clip(1.0 - d / INFLUENCE, 0.0, 1.0))

    potentials = dict(
        joint=JointLimitPotential(robot, joints=[joint]),
        obstacle=ObstacleDistancePotential(
            robot, [body], [obstacle], influence_distance=INFLUENCE
        ),
    )
    return (
        robot,
        q0,
        j.idx_q,
        lo,
        hi,
        joint_criticality,
        obstacle_criticality,
        potentials,
    )


def held_near_the_boundary(setup):
    """States where the elbow swings so that its criticality crosses the obstacle's."""
    robot, q0, iq, lo, hi, c_joint, c_obst, _ = setup

    def gap(x):
        q = q0.copy()
        q[iq] = x
        state = RobotState(robot, q)
        return c_joint(state) - c_obst(state)

    a, b = 0.5 * (lo + hi), hi  # gap(a) < 0 < gap(b): bisect the crossing
    assert gap(a) < 0 < gap(b)
    for _ in range(40):
        a, b = (a, 0.5 * (a + b)) if gap(0.5 * (a + b)) > 0 else (0.5 * (a + b), b)
    centre = 0.5 * (a + b)
    rng = np.random.default_rng(42)
    states = []
    for k in range(600):
        q = q0.copy()
        wobble = 0.04 * math.sin(2 * math.pi * 2.0 * k * DT) + rng.uniform(-0.01, 0.01)
        q[iq] = centre + wobble * 0.5 * (hi - lo)
        states.append(RobotState(robot, q))
    return states


def arbitrator(setup, activate_at, release_at):
    *_, c_joint, c_obst, potentials = setup
    return Arbitrator(
        [
            ArbitratedPotential(
                potentials["joint"],
                c_joint,
                activate_at,
                release_at,
                name="joint_limits",
            ),
            ArbitratedPotential(
                potentials["obstacle"], c_obst, activate_at, release_at, name="obstacle"
            ),
        ]
    )


def test_hysteresis_keeps_the_active_constraint_on_a_real_robot(setup):
    states = held_near_the_boundary(setup)
    crit = [(setup[5](s), setup[6](s)) for s in states]
    crossings = sum(
        (a[0] - a[1]) * (b[0] - b[1]) < 0 for a, b in zip(crit, crit[1:], strict=False)
    )
    assert crossings > 10  # the robot really sits on the boundary
    with_hysteresis = arbitrator(setup, activate_at=0.3, release_at=0.1)
    for k, s in enumerate(states):
        with_hysteresis.update(s, k * DT)
    assert len(with_hysteresis.switches) <= 2
    equal = arbitrator(setup, activate_at=0.3, release_at=0.3)
    for k, s in enumerate(states):
        equal.update(s, k * DT)
    assert len(equal.switches) > 10
