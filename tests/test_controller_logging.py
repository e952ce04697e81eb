"""The fallback warning of Controller.compute_command is rate-limited (issue 4)."""

import logging

import numpy as np
from conftest import make_test_robot

from wbc.controllers import controller as controller_module
from wbc.controllers.controller import Controller, failure_cause
from wbc.model import RobotState


class Failing(Controller):
    """Raises the error it is given on every tick."""

    def __init__(self) -> None:
        super().__init__("velocity")
        self.error: Exception = RuntimeError("solver failed by 0.5")

    def _compute(self, state, tasks, constraints, dt):
        raise self.error


def fallback_records(caplog):
    return [
        r
        for r in caplog.records
        if r.name == controller_module.__name__ and r.levelno >= logging.WARNING
    ]


def test_first_failure_of_a_cause_has_a_traceback_then_a_count_every_n(caplog):
    robot = make_test_robot(2, 0)
    state = RobotState(robot, robot.neutral(), np.zeros(robot.nu))
    controller = Failing()
    every = controller_module.WARNING_EVERY
    caplog.set_level(logging.DEBUG, logger=controller_module.__name__)
    for k in range(2 * every + 1):
        # the numbers change every tick: still one cause
        controller.error = RuntimeError(f"solver failed by {k * 0.1:.3g}")
        command, status = controller.compute_command(state, [], [], 0.01)
        assert not status.ok and "RuntimeError" in status.message
        assert np.all(np.isfinite(command.u))
    warnings = fallback_records(caplog)
    assert len(warnings) == 3  # the first, the every-th and the 2 every-th
    assert warnings[0].exc_info is not None
    assert all(r.exc_info is None for r in warnings[1:])
    assert f"{every} times" in warnings[1].getMessage()
    assert f"{2 * every} times" in warnings[2].getMessage()
    # every other failure is still logged, at DEBUG
    debug = [
        r
        for r in caplog.records
        if r.name == controller_module.__name__ and r.levelno == logging.DEBUG
    ]
    assert len(debug) == 2 * every + 1 - 3
    # a new cause gets its own first warning, with traceback
    caplog.clear()
    controller.error = ValueError("another cause")
    controller.compute_command(state, [], [], 0.01)
    warnings = fallback_records(caplog)
    assert len(warnings) == 1 and warnings[0].exc_info is not None


def test_the_count_is_per_controller():
    robot = make_test_robot(2, 0)
    state = RobotState(robot, robot.neutral(), np.zeros(robot.nu))
    first, second = Failing(), Failing()
    first.compute_command(state, [], [], 0.01)
    second.compute_command(state, [], [], 0.01)
    cause = failure_cause(first.error)
    assert first._failures == {cause: 1} and second._failures == {cause: 1}


def test_failure_cause_strips_numbers_only():
    a = failure_cause(RuntimeError("violating 'x' by 1.5e-07 at tick 3"))
    b = failure_cause(RuntimeError("violating 'x' by 2 at tick 40"))
    c = failure_cause(RuntimeError("violating 'y' by 2 at tick 40"))
    assert a == b != c
    assert a.startswith("RuntimeError: violating 'x'")
