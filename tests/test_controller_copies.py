"""A controller copied mid-run (copy.deepcopy, pickle) and both used on.

The QP backend keeps proxsuite's solver objects for warm starts; a copied
one crashed the process on its first solve (found comparing controllers
mid-soak on pr2's hierarchy at torque level; the backend test below crashes
without the fix). The copies now make their own solvers: a copy and its
original run on and give the same commands, to the solver's tolerance.
"""

import copy
import gc
import pickle

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.constraints import JointPositionLimit, MotorTorqueLimit, MotorVelocityLimit
from wbc.controllers import HierarchicalQPController, QPBackend
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics
from wbc.robots.presets import home_configuration
from wbc.tasks import FrameTask, PostureTask

DT = 0.01


def problem(robot):
    ee = wbc.robots.PRESETS[robot.name].end_effector
    q0 = home_configuration(robot)
    frame = FrameTask(robot, ee, axes="position", gain=4.0)
    here = RobotState(robot, q0).frame_placement(ee).translation
    frame.set_target(here + np.array([0.3, -0.2, 0.1]))
    posture = PostureTask(robot, robot.arm_positions(q0), weight=1e-2)
    limits = [
        MotorVelocityLimit(robot),
        JointPositionLimit(robot),
        MotorTorqueLimit(robot),
    ]
    return q0, [frame, posture], limits


def run(controller, robot, tasks, limits, q, u, ticks):
    commands = []
    for _ in range(ticks):
        state = RobotState(robot, q, u)
        command, status = controller.compute_command(state, tasks, limits, DT)
        assert command.is_finite()
        commands.append(command.torque)
        u = u + DT * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * DT)
    return commands, q, u


@pytest.mark.parametrize("make", ["deepcopy", "pickle"])
def test_a_copy_and_its_original_run_on(make):
    """The hierarchy (proxqp solves its levels): copy, run the copy, drop it, run on."""
    robot = wbc.robots.load("pr2")
    q, tasks, limits = problem(robot)
    original = HierarchicalQPController(level="torque")
    _, q, u = run(original, robot, tasks, limits, q, np.zeros(robot.nu), 30)
    assert original.backend._proxqp  # proxsuite's solvers kept: the case
    for _ in range(3):
        twin = (
            copy.deepcopy(original)
            if make == "deepcopy"
            else pickle.loads(pickle.dumps(original))
        )
        theirs, _, _ = run(twin, robot, tasks, limits, q, u, 5)
        del twin  # freed: the original's solvers must not depend on it
        gc.collect()
        ours, q_next, u_next = run(original, robot, tasks, limits, q, u, 5)
        for a, b in zip(ours, theirs, strict=True):
            np.testing.assert_allclose(
                a, b, rtol=0, atol=1e-6 * (1.0 + np.abs(a).max())
            )
        q, u = q_next, u_next


@pytest.mark.parametrize("make", ["deepcopy", "pickle"])
def test_a_copied_backend_solves_its_own_problems(make, rng):
    """The backend alone: a cached proxsuite solver, copied, then both solve on."""
    n, m = 6, 4
    A = rng.normal(size=(n, n))
    P = A @ A.T + np.eye(n)
    C = rng.normal(size=(m, n))
    lower, upper = -0.1 * np.ones(m), 0.1 * np.ones(m)
    backend = QPBackend()
    first = backend.solve_bounds(P, rng.normal(size=n), C, lower, upper, key="k")
    assert backend._proxqp  # the solver object the copy must not share
    twin = (
        copy.deepcopy(backend)
        if make == "deepcopy"
        else pickle.loads(pickle.dumps(backend))
    )
    for _ in range(3):
        q = rng.normal(size=n)
        theirs = twin.solve_bounds(P, q, C, lower, upper, key="k", hot_start=False)
        ours = backend.solve_bounds(P, q, C, lower, upper, key="k", hot_start=False)
        np.testing.assert_allclose(theirs, ours, atol=1e-6)
    del twin
    gc.collect()
    again = backend.solve_bounds(P, -first, C, lower, upper, key="k", hot_start=False)
    assert np.all(np.isfinite(again))
