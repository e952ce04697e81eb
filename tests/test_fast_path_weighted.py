"""The weighted QP's fast steady tick against its reference path.

Two controllers see the same states, tasks and constraints every tick: one
with the fast tick, one with ``fast_path = False``. The commands must agree
to rounding and the statuses in meaning, on random walks with jumps (rows
that become active and inactive), joints past their limits (relaxations),
near-singular rows (damping), structure changes and faults. Both controllers'
backends must stay in step too (the hot start reads the last active set).
"""

import math

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.constraints import (
    JointPositionLimit,
    MotorAccelerationLimit,
    MotorTorqueLimit,
    MotorVelocityLimit,
)
from wbc.constraints.constraint import Bounds, Constraint
from wbc.controllers import WeightedQPController, weighted_qp
from wbc.controllers import _fast_kernel as kernel
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics
from wbc.robots.presets import home_configuration
from wbc.tasks import FrameTask, PostureTask

DT = 0.01  # [s]


def pair(level, **options):
    fast = WeightedQPController(level=level, **options)
    reference = WeightedQPController(level=level, **options)
    reference.fast_path = False
    return fast, reference


def assert_same(fast_out, reference_out, context=""):
    (c1, s1), (c2, s2) = fast_out, reference_out
    scale = 1.0 + float(np.max(np.abs(c2.u)))
    np.testing.assert_allclose(c1.u, c2.u, rtol=0, atol=1e-9 * scale, err_msg=context)
    assert c1.level == c2.level
    for a, b in ((c1.u_dot, c2.u_dot), (c1.torque, c2.torque)):
        assert (a is None) == (b is None), context
        if a is not None:
            tol = 1e-9 * (1.0 + float(np.max(np.abs(b)))) / DT
            np.testing.assert_allclose(a, b, rtol=0, atol=tol, err_msg=context)
    assert s1.ok == s2.ok, (context, s1.message, s2.message)
    assert s1.message == s2.message, context
    assert s1.relaxed == s2.relaxed, context
    assert s1.active_constraints == s2.active_constraints, context
    assert math.isclose(s1.alpha_s, s2.alpha_s, rel_tol=1e-7, abs_tol=1e-9), context
    r1, r2 = dict(s1.task_residuals), dict(s2.task_residuals)
    assert r1.keys() == r2.keys(), context
    for name in r1:
        assert math.isclose(r1[name], r2[name], rel_tol=1e-7, abs_tol=1e-9), context


def sync(fast, reference):
    """Give the fast controller the reference's last active sets.

    At a degenerate vertex several active sets give the same optimum, and
    which one proxqp's point suggests varies with its rounding (which
    varies with the heap layout): the two backends may keep different
    ones. Each tick then starts both from the same one.
    """
    fast.backend._active_sets = dict(reference.backend._active_sets)


def searched(fast):
    """Ticks the fast kernel solved by its own working-set changes."""
    workspace = fast.__dict__.get("_fast")
    return workspace.solved[kernel.SEARCHED] if workspace is not None else 0


def step(fast, reference, state, tasks, constraints, dt=DT):
    """Both controllers on one tick; the fast one hot-starts when the reference does.

    It may hot-start more often: its test of dependent active rows is
    independent of the rows' scales (the reference's compares the largest and
    smallest pivots, and then solves a QP). On a tick the fast tick solved
    otherwise than the reference (that, or by working-set changes where the
    reference's solver may keep its active set under another key), only the
    commands and statuses are compared (by the caller).
    """
    sync(fast, reference)
    hot = fast.backend.hot_starts, reference.backend.hot_starts
    before = searched(fast)
    out = fast.compute_command(state, tasks, constraints, dt)
    ref = reference.compute_command(state, tasks, constraints, dt)
    fast_hot = fast.backend.hot_starts - hot[0]
    reference_hot = reference.backend.hot_starts - hot[1]
    assert fast_hot >= reference_hot
    if searched(fast) == before and fast_hot == reference_hot:
        keys = fast.backend._active_sets.keys()
        assert keys == reference.backend._active_sets.keys()
    return out, ref


def random_walk(robot, rng, ticks, jump=0.1, speed=0.5, home=False):
    """States along a random walk of q and u, with a jump now and then."""
    q = home_configuration(robot) if home else robot.random_configuration(rng)
    u = speed * rng.normal(size=robot.nu)
    for k in range(ticks):
        if rng.random() < jump:
            q = home_configuration(robot) if home else robot.random_configuration(rng)
            u = speed * rng.normal(size=robot.nu) * rng.choice([0.1, 1.0, 4.0])
        else:
            u = u + 0.05 * rng.normal(size=robot.nu)
            q = pin.integrate(robot.model, q, robot.S(q) @ u * DT)
        yield k, RobotState(robot, q, u)


def problem(
    robot, level, rng, posture_weight=1e-2, frame_axes="position", posture=None
):
    preset = wbc.robots.PRESETS.get(robot.name)
    ee = "ee" if preset is None else preset.end_effector
    frame = FrameTask(robot, ee, axes=frame_axes, gain=5.0)
    if posture is None:
        posture = robot.arm_positions(robot.neutral())
    posture = PostureTask(robot, posture, weight=posture_weight)
    constraints = [MotorVelocityLimit(robot, scale=0.8), JointPositionLimit(robot)]
    if level == "torque":
        constraints.append(MotorTorqueLimit(robot, scale=0.7))
        constraints.append(MotorAccelerationLimit(robot, 30.0))
    return frame, [frame, posture], constraints


def set_random_target(frame, state, rng, reach):
    p = state.frame_placement(frame.frame_index)
    target = pin.SE3(p.rotation, p.translation + reach * rng.normal(size=3))
    frame.set_target(target, velocity=reach * rng.normal(size=6))


def run_pair(
    robot, level, rng, ticks, fast, reference, frame, tasks, constraints, **walk
):
    for k, state in random_walk(robot, rng, ticks, **walk):
        if k % 7 == 0 or frame.target is None:  # far targets: rates saturate
            set_random_target(frame, state, rng, rng.choice([0.001, 0.3, 3.0]))
        out, ref = step(fast, reference, state, tasks, constraints)
        assert_same(out, ref, f"tick {k}")
        if k > 10 and not fast._fast.supported:
            break  # both take the reference path
    return fast._fast


@pytest.mark.parametrize("level", ["velocity", "torque"])
@pytest.mark.parametrize(
    "posture_weight,axes",
    [(1e-2, "position"), (1e-7, "position"), (1.0, "pose")],
    ids=["plain", "damped", "pose"],
)
def test_fast_tick_equals_the_reference(robot, rng, level, posture_weight, axes):
    fast, reference = pair(level)
    frame, tasks, constraints = problem(robot, level, rng, posture_weight, axes)
    workspace = run_pair(
        robot, level, rng, 100, fast, reference, frame, tasks, constraints
    )
    if workspace.supported:  # (writeable weights: not covered)
        # a share of these 100 ticks (far targets: many need relaxed rows)
        assert sum(workspace.solved) > 20
        assert workspace.solved[kernel.HOT] > 0 or workspace.solved[kernel.FREE] > 0


def test_fast_tick_covers_the_steady_cases(rng):
    """On a robot it covers, the fast tick solves with and without active rows."""
    robot = wbc.robots.load("tiago")
    for level in ("velocity", "torque"):
        fast, reference = pair(level)
        home = robot.arm_positions(home_configuration(robot))
        frame, tasks, constraints = problem(robot, level, rng, posture=home)
        workspace = run_pair(
            robot,
            level,
            rng,
            200,
            fast,
            reference,
            frame,
            tasks,
            constraints,
            home=True,
            speed=0.01,
        )
        assert workspace.supported
        assert workspace.solved[kernel.HOT] > 10  # active rows, hot start
        assert workspace.solved[kernel.FREE] + workspace.solved[kernel.FREE_FORGET] > 5
        # QPs: solved by working-set changes in the kernel, or the reference path
        assert workspace.solved[kernel.SEARCHED] + workspace.handed_over > 0


def test_joints_past_their_limits_relax_and_say_so(rng):
    """A joint far past its limit: the damper is relaxed, named, in both paths."""
    robot = wbc.robots.load("tiago")
    q0 = home_configuration(robot)
    _, hi = robot.arm_position_limits
    joints = [
        (i, robot.model.joints[j].idx_q)
        for i, j in enumerate(robot.arm_joint_ids)
        if robot.model.joints[j].nq == 1 and math.isfinite(hi[i])
    ]
    for level in ("velocity", "torque"):
        fast, reference = pair(level)
        frame, tasks, constraints = problem(robot, level, rng)
        frame.set_target(RobotState(robot, q0).frame_placement(frame.frame_index))
        messages = []
        for k in range(16):
            i, index = joints[(5 * k) % len(joints)]
            q = q0.copy()
            q[index] = hi[i] + (0.3 if k % 2 else 1e-3)  # far past, or a little
            state = RobotState(robot, q, 0.1 * rng.normal(size=robot.nu))
            out, ref = step(fast, reference, state, tasks, constraints)
            assert_same(out, ref, f"{level} tick {k}")
            messages.append(out[1].message)
        assert any("past their limits" in m for m in messages)
        assert any("relaxed" in m for m in messages)


class Flaky(PostureTask):
    """A posture task whose target velocity is NaN when ``broken`` is set."""

    broken = False

    def compute_desired_velocity(self, state):
        value = super().compute_desired_velocity(state)
        return value * np.nan if self.broken else value

    def compute_desired_acceleration(self, state):
        value = super().compute_desired_acceleration(state)
        return value * np.nan if self.broken else value


class Sometimes(Constraint):
    """Rows on u that come and go, and change their count, with ``mode``."""

    def __init__(self, robot):
        super().__init__("sometimes", priority=2)
        self.robot = robot
        self.mode = 0

    def compute_inequalities(self, state, dt):  # pragma: no cover - bounds used
        raise NotImplementedError

    def compute_bounds(self, state, dt):
        nu = self.robot.nu
        if self.mode == 0:
            return None
        rows = 1 if self.mode == 1 else 2
        C = np.zeros((rows, nu))
        C[:, -rows:] = np.eye(rows)
        bound = np.full(rows, 0.05)
        return Bounds(C, -bound, bound, "u")


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_structure_changes_and_faults(rng, level):
    """Tasks and constraints that change, weights, NaN rows: as the reference."""
    robot = wbc.robots.load("tiago")
    fast, reference = pair(level)
    home = robot.arm_positions(home_configuration(robot))
    frame, tasks, constraints = problem(robot, level, rng, posture=home)
    flaky = Flaky(robot, home, weight=0.1)
    sometimes = Sometimes(robot)
    constraints = constraints + [sometimes]
    states = random_walk(robot, rng, 240, jump=0.05, speed=0.05, home=True)
    workspaces = {}
    for k, state in states:
        if k % 9 == 0 or frame.target is None:
            set_random_target(frame, state, rng, rng.choice([0.001, 0.2]))
        phase = (k // 20) % 6
        sometimes.mode = phase % 3
        current = tasks + ([flaky] if phase >= 3 else [])
        flaky.broken = phase == 4 and k % 5 == 0
        if k % 37 == 0:
            tasks[1].set_weight(rng.choice([1e-3, 1e-2]))
        if k == 120:
            fast.damping, reference.damping = 0.1, 0.1
        out, ref = step(fast, reference, state, current, constraints)
        assert_same(out, ref, f"tick {k}")
        workspaces[id(fast._fast)] = fast._fast
        if flaky.broken:
            assert not out[1].ok and "NaN" in out[1].message
    assert len(workspaces) > 5  # made again when the structure changed
    assert sum(sum(w.solved) for w in workspaces.values()) > 30


def test_a_closed_loop_runs_the_same(rng):
    """The TIAGo benchmark loop: the same trajectory, tick by tick, at torque level."""
    robot = wbc.robots.load("tiago")
    fast, reference = pair("torque")
    q0 = home_configuration(robot)
    ee = wbc.robots.PRESETS["tiago"].end_effector
    center = RobotState(robot, q0).frame_placement(ee).translation.copy()
    frame = FrameTask(robot, ee, center, axes="position", gain=10.0)
    tasks = [frame, PostureTask(robot, robot.arm_positions(q0), weight=1e-2)]
    constraints = [MotorVelocityLimit(robot), MotorTorqueLimit(robot)]
    q, u = q0.copy(), np.zeros(robot.nu)
    dt = 1e-3
    for k in range(300):
        t = k * dt
        frame.set_target(
            center + 0.1 * np.array([0.0, np.cos(np.pi * t) - 1.0, np.sin(np.pi * t)]),
            velocity=0.1
            * np.pi
            * np.array([0.0, -np.sin(np.pi * t), np.cos(np.pi * t)]),
        )
        state = RobotState(robot, q, u)
        out, ref = step(fast, reference, state, tasks, constraints, dt)
        assert_same(out, ref, f"tick {k}")
        u = u + dt * forward_dynamics(state, out[0].torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    assert sum(fast._fast.solved) > 150  # (the others: a QP solved)


class Alternating(Constraint):
    """Two read-only Bounds objects on the last joints' rates, in turn by ``pick``."""

    def __init__(self, robot, limits):
        super().__init__("alternating", priority=2)
        self.pick = 0
        self.choices = []
        for limit in limits:
            C = np.zeros((2, robot.nu))
            C[:, -2:] = np.eye(2)
            upper = np.full(2, limit)
            lower = -upper
            for array in (C, lower, upper):
                array.setflags(write=False)
            self.choices.append(Bounds(C, lower, upper, "u"))

    def compute_inequalities(self, state, dt):  # pragma: no cover - bounds used
        raise NotImplementedError

    def compute_bounds(self, state, dt):
        return self.choices[self.pick]


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_read_only_rows_and_weights_that_alternate(rng, level):
    """The same read-only Bounds (or torque weight) coming back after another one.

    The workspace skips the copy of a Bounds it has already copied while it
    is the one it holds; after another one, the first must be copied again
    (the commands would follow the other's limits otherwise).
    """
    # torque level: tiago_pro's base is over-actuated, M* depends on the weight
    robot = wbc.robots.load("tiago" if level == "velocity" else "tiago_pro")
    fast, reference = pair(level, torque_regularization=1e-2)  # the weight shows
    home = robot.arm_positions(home_configuration(robot))
    frame, tasks, constraints = problem(robot, level, rng, posture=home)
    alternating = Alternating(robot, [0.02, 0.3])
    constraints = constraints + [alternating]
    weights = [np.ones(robot.n_motors), np.linspace(0.5, 3.0, robot.n_motors)]
    for w in weights:
        w.setflags(write=False)
    speed = 0.5 if level == "velocity" else 0.05  # (torque limits: slower)
    states = random_walk(robot, rng, 160, jump=0.05, speed=speed, home=True)
    narrow, workspaces = 0, {}
    for k, state in states:
        if k % 9 == 0 or frame.target is None:
            set_random_target(frame, state, rng, rng.choice([0.05, 0.3]))
        alternating.pick = [0, 0, 1, 0, 1, 1][k % 6]
        if level == "torque":
            fast.torque_weight = reference.torque_weight = weights[(k // 4) % 2]
        out, ref = step(fast, reference, state, tasks, constraints)
        assert_same(out, ref, f"tick {k}")
        workspaces[id(fast._fast)] = fast._fast
        if alternating.pick == 0 and "alternating" in out[1].active_constraints:
            narrow += 1
    assert narrow > 10  # the narrow limit is met: its rows shape the commands
    assert sum(sum(w.solved) for w in workspaces.values()) > 30


class MyState(RobotState):
    """A subclass: the fast tick calls its kernel through numba's type checks."""


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_a_robot_state_subclass_gets_the_same_commands(rng, level):
    robot = wbc.robots.load("tiago")
    fast, reference = pair(level)
    home = robot.arm_positions(home_configuration(robot))
    frame, tasks, constraints = problem(robot, level, rng, posture=home)
    for k, state in random_walk(robot, rng, 40, jump=0.0, speed=0.05, home=True):
        if k == 0:
            set_random_target(frame, state, rng, 0.05)
        if k % 2:
            state = MyState(robot, state.q, state.u)
        out, ref = step(fast, reference, state, tasks, constraints)
        assert_same(out, ref, f"tick {k}")
    assert sum(fast._fast.solved) > 20


def test_kernel_constants_are_the_controllers():
    assert kernel.CONDITION_LIMIT == weighted_qp.CONDITION_LIMIT
    assert kernel.PROBE_THRESHOLD == weighted_qp._PROBE_THRESHOLD


def tiago_at_home(rng):
    """TIAGo at home, its tool's target where it is: (state, tasks, constraints)."""
    robot = wbc.robots.load("tiago")
    home = robot.arm_positions(home_configuration(robot))
    frame, tasks, constraints = problem(robot, "velocity", rng, posture=home)
    state = RobotState(robot, home_configuration(robot))
    frame.set_target(state.frame_placement(frame.frame_index))
    return state, tasks, constraints


def test_a_controller_with_a_workspace_copies_and_pickles(rng):
    """deepcopy and pickle drop the workspace; the copy makes its own, same commands."""
    import copy
    import pickle

    controller = WeightedQPController()
    state, tasks, constraints = tiago_at_home(rng)
    for _ in range(3):
        first, _ = controller.compute_command(state, tasks, constraints, DT)
    assert controller._fast is not None
    for twin in (copy.deepcopy(controller), pickle.loads(pickle.dumps(controller))):
        assert twin._fast is None
        command, status = twin.compute_command(state, tasks, constraints, DT)
        assert status.ok
        np.testing.assert_allclose(command.u, first.u, rtol=0, atol=1e-12)


def test_working_set_changes_find_the_qp_optimum(rng):
    """The kernel's search gives daqp's optimum of random strictly convex QPs.

    From an empty or a random (mostly wrong) working set; when it stops it
    must be at the optimum, and it should stop on most of these small QPs
    (random wrong working sets of up to n rows are harder than the one-row
    changes of a control loop).
    """
    import qpsolvers

    found_optimum = 0
    trials = 300
    for _ in range(trials):
        n, m = int(rng.integers(2, 9)), int(rng.integers(1, 13))
        A = rng.normal(size=(n + 2, n))
        P = A.T @ A + 0.1 * np.eye(n)
        q = 3.0 * rng.normal(size=n)
        C = rng.normal(size=(m, n)) * rng.choice([1e-3, 1.0, 1e2], size=(m, 1))
        lower = -rng.uniform(0.05, 1.0, m)  # z = 0 inside: feasible
        upper = rng.uniform(0.05, 1.0, m)
        lower[rng.random(m) < 0.2] = -np.inf
        finite_up, finite_low = np.isfinite(upper), np.isfinite(lower)
        expected = qpsolvers.solve_qp(
            P,
            q,
            G=np.vstack([C[finite_up], -C[finite_low]]),
            h=np.concatenate([upper[finite_up], -lower[finite_low]]),
            solver="daqp",
        )
        L = np.linalg.cholesky(P)
        z_free = -np.linalg.solve(P, q)
        guess = rng.random() < 0.5
        rows = (
            rng.permutation(m)[: int(rng.integers(1, min(m, n) + 1))] if guess else []
        )
        active = np.array(rows if guess else [-1], dtype=np.int64)
        side = (rng.random(active.shape[0]) < 0.5).astype(np.int64)
        z = np.empty(n)
        found = np.empty(m, dtype=np.int64)
        found_side = np.empty(m, dtype=np.int64)
        a = kernel._search(
            L, z_free, C, lower, upper, active, side, guess, z, found, found_side
        )
        if a < 0:
            continue
        found_optimum += 1
        np.testing.assert_allclose(z, expected, rtol=0, atol=1e-7)
        value = C[found[:a]] @ z  # the rows said active are at their bounds
        bound = np.where(found_side[:a] != 0, upper[found[:a]], lower[found[:a]])
        np.testing.assert_allclose(value, bound, rtol=0, atol=1e-9)
    assert found_optimum > 0.6 * trials  # (224 of 300 with the seed of conftest)


def test_a_subclass_that_overrides_compute_is_called_every_tick(rng):
    """The steady path skips _compute: not for a subclass that overrides it."""
    calls = []

    class Counting(WeightedQPController):
        def _compute(self, state, tasks, constraints, dt):
            calls.append(dt)
            return super()._compute(state, tasks, constraints, dt)

    controller, plain = Counting(), WeightedQPController()
    state, tasks, constraints = tiago_at_home(rng)
    for _ in range(5):
        command, _ = controller.compute_command(state, tasks, constraints, DT)
        expected, _ = plain.compute_command(state, tasks, constraints, DT)
        np.testing.assert_allclose(command.u, expected.u, rtol=0, atol=1e-12)
    assert len(calls) == 5
    assert plain._fast is not None and sum(plain._fast.solved) >= 3  # steady ticks
