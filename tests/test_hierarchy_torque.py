"""The hierarchy at torque level: the torque distribution copied only when built.

At torque level the levels are the tasks', the torque distribution and the
minimum-norm level; when the tasks leave no freedom neither of the last two
is built, and the plan copies the torque distribution's rows only on a tick
that builds it (a tick that finds it needed after all makes its levels
again with them). Commands must be those of the plan that copies them every
tick, bit for bit, also when the tasks' rank changes from tick to tick, and
agree with the frozen reference controller (``hierarchy_reference_impl``).
"""

import numpy as np
import pinocchio as pin
import pytest
from hierarchy_reference_impl import ReferenceHierarchicalQPController
from test_hierarchy_reference import close, tiago_problem

import wbc.robots
from wbc.controllers import HierarchicalQPController
from wbc.model import RobotState
from wbc.model.dynamics import forward_dynamics
from wbc.tasks.task import Task


class JointRows(Task):
    """Rows J u (J set by the test, shape (k, nu)), error zero: u_dot-rows -kd J u."""

    def __init__(self, J: np.ndarray, priority: int) -> None:
        super().__init__(J.shape[0], weight=1.0, gain=1.0, priority=priority)
        self.J = J

    def compute_error(self, state: RobotState) -> np.ndarray:
        return np.zeros(self.dimension)

    def compute_jacobian(self, state: RobotState) -> np.ndarray:
        return self.J


@pytest.fixture(scope="module")
def tiago():
    return wbc.robots.load("tiago")


def test_torque_distribution_copied_when_built_gives_the_eager_plan(tiago):
    """A full-rank last task (no freedom left) and one with zero rows (freedom
    left) in turn, with the same structure: the lazy plan skips the torque
    distribution on the first kind of tick and must find it needed on the
    second."""
    robot = tiago
    q0, center, frame, tasks, constraints = tiago_problem(robot, 2, "torque")
    full = np.eye(robot.nu)
    short = full.copy()
    short[:4] = 0.0  # 4 directions fewer than the frame task's 3 rows restore
    last = JointRows(full, priority=1)
    tasks = [frame, last]
    lazy = HierarchicalQPController(level="torque")
    eager = HierarchicalQPController(level="torque")
    reference = ReferenceHierarchicalQPController(level="torque")
    q, u = q0.copy(), 0.1 * np.ones(robot.nu)
    dt = 1e-3
    built = []
    for k in range(120):
        last.J = short if (k // 3) % 2 else full
        frame.set_target(center + 0.1 * np.array([0.0, np.sin(0.2 * k), 0.0]))
        state = RobotState(robot, q, u)
        command, status = lazy.compute_command(state, tasks, constraints, dt)
        expected, expected_status = eager.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        plan = eager._plan
        assert plan is not None
        plan.torque_wanted = True  # the previous behaviour: copied every tick
        assert command.torque is not None and expected.torque is not None
        np.testing.assert_array_equal(command.torque, expected.torque)
        np.testing.assert_array_equal(command.u, expected.u)
        assert status.ok == expected_status.ok
        assert status.active_constraints == expected_status.active_constraints
        frozen, _ = reference.compute_command(
            RobotState(robot, q, u), tasks, constraints, dt
        )
        assert close(command.torque, frozen.torque)
        lazy_plan = lazy._plan
        assert lazy_plan is not None
        built.append(lazy_plan.torque_wanted)
        u = u + dt * forward_dynamics(state, command.torque)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * dt)
    # both kinds of tick, and the lazy plan went from skipping to needing it
    assert any(built) and not all(built)
    assert any(not a and b for a, b in zip(built, built[1:], strict=False))
