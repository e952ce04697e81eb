"""The closed form's compiled ticks reuse a plan (workspace) between ticks.

What the plan keeps from one tick to the next (the rows' layout, the
weights' square roots, the ratings, the parameters, M*) must follow every
change a caller can make: weights set or changed in place, a task whose row
count changes, the controller's parameters, a limit that gives no rows. The
truth is the numpy path of ``ClosedFormController._compute`` (the paper's
eq. 18 and 26 with the limits' stages, tested against independent truths
in test_controllers*.py and test_closed_form_limits.py), on the same states.
"""

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.constraints import JointPositionLimit, MotorTorqueLimit, MotorVelocityLimit
from wbc.controllers import ClosedFormController
from wbc.controllers import _closed_form_kernel as kernel
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics
from wbc.robots.presets import PRESETS, home_configuration
from wbc.tasks import FrameTask, PostureTask

DT = 0.01


class _Switching(PostureTask):
    """A posture task on all arm joints or on the first three (its row count changes).

    Its weight is a writeable array the test changes in place.
    """

    def __init__(self, robot, target) -> None:  # type: ignore[no-untyped-def]
        names = robot.arm_joint_names
        self.parts = (
            PostureTask(robot, target, gain=2.0),
            PostureTask(robot, target[:3], joints=names[:3], gain=2.0),
        )
        self.use = 0
        self.mutable_weights = (np.full(len(names), 0.1), np.full(3, 0.1))
        super().__init__(robot, target, gain=2.0)

    @property
    def weight(self) -> np.ndarray:
        """The same writeable array every tick (as many entries as rows)."""
        return self.mutable_weights[self.use]

    @weight.setter
    def weight(self, weight) -> None:  # type: ignore[no-untyped-def]
        self._weight = self._check_weight(weight)  # (the base class sets it)

    def compute_jacobian(self, state):  # type: ignore[no-untyped-def]
        return self.parts[self.use].compute_jacobian(state)

    def compute_desired_velocity(self, state):  # type: ignore[no-untyped-def]
        return self.parts[self.use].compute_desired_velocity(state)

    def compute_desired_acceleration(self, state):  # type: ignore[no-untyped-def]
        return self.parts[self.use].compute_desired_acceleration(state)

    def compute_drift(self, state):  # type: ignore[no-untyped-def]
        return self.parts[self.use].compute_drift(state)


def _same(a, b, torque: bool) -> None:  # type: ignore[no-untyped-def]
    (c1, s1), (c2, s2) = a, b
    if torque:
        scale = 1.0 + float(np.abs(c2.torque).max())
        np.testing.assert_allclose(c1.torque, c2.torque, rtol=0.0, atol=1e-9 * scale)
        np.testing.assert_allclose(c1.u_dot, c2.u_dot, rtol=0.0, atol=1e-7 * scale)
    else:
        scale = 1.0 + float(np.abs(c2.u).max())
        np.testing.assert_allclose(c1.u, c2.u, rtol=0.0, atol=1e-9 * scale)
    assert (s1.ok, s1.active_constraints) == (s2.ok, s2.active_constraints)
    assert s1.alpha_s == pytest.approx(s2.alpha_s, abs=1e-9)
    assert s1.task_residuals.keys() == s2.task_residuals.keys()
    for name, value in s1.task_residuals.items():
        assert value == pytest.approx(s2.task_residuals[name], rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("level", ("velocity", "torque"))
def test_the_plan_follows_weights_rows_parameters_and_limits(
    level: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """300 ticks; every 20 ticks one change; compiled == reference every tick.

    Changes: a weight changed in place (writeable), a weight set on the
    frame task (a new read-only array), the posture's row count, the
    damping / threshold / alpha_s_max, and the limits swapped for a list
    without them and back. The compiled tick must run on most ticks.
    """
    robot = wbc.robots.load("tiago")
    frame = PRESETS["tiago"].end_effector
    q = home_configuration(robot, "tiago")
    u = np.zeros(robot.nu)
    state = RobotState(robot, q, u)
    goal = state.frame_placement(frame).translation + np.array([0.3, -0.2, 0.1])
    hand = FrameTask(robot, frame, goal, axes="position", gain=3.0)
    posture = _Switching(robot, robot.arm_positions(q))
    tasks = [hand, posture]
    with_limits: list = [MotorVelocityLimit(robot, scale=0.3)]
    with_limits.append(
        JointPositionLimit(robot) if level == "velocity" else MotorTorqueLimit(robot)
    )
    constraints: list = with_limits
    fast = ClosedFormController(level=level)  # type: ignore[arg-type]
    reference = ClosedFormController(level=level)  # type: ignore[arg-type]
    reference._fast = reference._fast_torque = False
    # (at torque level the kernel that reduces the dynamics itself, these
    # constraints never reading them, or the other when they come first)
    names = (
        ["velocity_tick"]
        if level == "velocity"
        else ["torque_tick", "reduced_torque_tick"]
    )
    solved = []

    def counted(compiled):  # type: ignore[no-untyped-def]
        def run(*args):  # type: ignore[no-untyped-def]
            code = compiled(*args)
            solved.append(code == kernel.SOLVED)
            return code

        return run

    for name in names:
        monkeypatch.setattr(kernel, name, counted(getattr(kernel, name)))
    rng = np.random.default_rng(7)
    for tick in range(300):
        change = (tick // 20) % 6 if tick % 20 == 0 and tick else -1
        if change == 0:
            for w in posture.mutable_weights:
                w[:] = rng.uniform(0.01, 1.0, w.size)
        elif change == 1:
            hand.set_weight(rng.uniform(0.5, 5.0, 3))
        elif change == 2:
            posture.use = 1 - posture.use
        elif change == 3:
            for c in (fast, reference):
                c.damping, c.singular_threshold = 0.1, 0.05
                c.alpha_s_max = 0.5
        elif change == 4:
            constraints = [] if constraints else with_limits
        elif change == 5:
            posture.mutable_weights[posture.use][:3] *= 3.0
        state = RobotState(robot, q, u)
        a = fast.compute_command(state, tasks, constraints, DT)
        b = reference.compute_command(state, tasks, constraints, DT)
        _same(a, b, level == "torque")
        if level == "velocity":
            u = a[0].u
        else:
            torque = a[0].torque
            assert torque is not None
            u = u + DT * forward_dynamics(state, torque)
        q = pin.integrate(robot.model, q, state.S @ u * DT)
    assert sum(solved) >= 200, sum(solved)


@pytest.mark.parametrize("level", ("velocity", "torque"))
def test_a_copied_or_pickled_controller_gives_the_same_commands(level: str) -> None:
    """deepcopy and pickle after 20 ticks (plans made): the same commands after.

    The plans hold views of one workspace, which a copy would split; the
    copies make their own plan on their next tick.
    """
    import copy
    import pickle

    robot = wbc.robots.load("tiago")
    frame = PRESETS["tiago"].end_effector
    q = home_configuration(robot, "tiago")
    u = np.zeros(robot.nu)
    goal = RobotState(robot, q).frame_placement(frame).translation + [0.2, 0.1, 0.0]
    tasks = [
        FrameTask(robot, frame, goal, axes="position", gain=3.0),
        PostureTask(robot, robot.arm_positions(q), weight=0.1),
    ]
    constraints: list = [MotorVelocityLimit(robot, scale=0.3)]
    constraints.append(
        JointPositionLimit(robot) if level == "velocity" else MotorTorqueLimit(robot)
    )
    controller = ClosedFormController(level=level)  # type: ignore[arg-type]
    twins: list[ClosedFormController] = []
    for tick in range(40):
        state = RobotState(robot, q, u)
        if tick == 20:
            twins = [
                copy.deepcopy(controller),
                pickle.loads(pickle.dumps(controller)),
            ]
        command, _ = controller.compute_command(state, tasks, constraints, DT)
        for twin in twins:
            other, _ = twin.compute_command(state, tasks, constraints, DT)
            np.testing.assert_array_equal(other.u, command.u)
        if level == "velocity":
            u = command.u
        else:
            assert command.torque is not None
            u = u + DT * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, state.S @ u * DT)
