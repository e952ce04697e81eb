"""The steady ticks' constructors give the same Command and Status as the classes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wbc.controllers.command import (
    Command,
    Status,
    _set_time,
    steady_command,
    steady_result,
    steady_status,
)


def test_steady_command_is_the_dataclass():
    u, u_dot, torque = np.arange(3.0), np.ones(3), np.full(2, 4.0)
    for args in ((u,), (u, "velocity"), (u, "torque", u_dot, torque)):
        fast, plain = steady_command(*args), Command(*args)
        assert type(fast) is Command
        assert dataclasses.asdict(fast).keys() == dataclasses.asdict(plain).keys()
        for field in dataclasses.fields(Command):
            assert getattr(fast, field.name) is getattr(plain, field.name)
        assert fast.is_finite()
        with pytest.raises(dataclasses.FrozenInstanceError):
            fast.u = u  # type: ignore[misc]


def test_steady_status_is_the_class():
    def residuals():
        return {"frame": 0.5, "posture": 1e-3}

    for alpha in (0.25, lambda: 0.75):
        fast = steady_status(False, "why", alpha, ("limit",), residuals)
        plain = Status(False, "why", alpha, ("limit",), residuals)
        assert fast == plain
        assert fast.solve_time == 0.0 and fast.relaxed == ()
        assert dict(fast.task_residuals) == residuals()
        fast._with_solve_time(1e-5)
        assert fast.solve_time == 1e-5
        with pytest.raises(AttributeError):
            fast.ok = True  # type: ignore[misc]


def test_steady_result_is_both():
    def residuals():
        return {"frame": 0.5}

    u, u_dot, torque = np.arange(3.0), np.ones(3), np.full(2, 4.0)
    for level, rates, torques in (("velocity", None, None), ("torque", u_dot, torque)):
        command, status = steady_result(
            u, level, rates, torques, True, "", 0.5, ("limit",), residuals
        )
        plain = Command(u, level, rates, torques)
        assert type(command) is Command
        for field in dataclasses.fields(Command):
            assert getattr(command, field.name) is getattr(plain, field.name)
        assert status == Status(True, "", 0.5, ("limit",), residuals)
        assert status.solve_time == 0.0 and status.relaxed == ()
        _set_time(status, 2e-5)  # (what the controllers' steady ticks call)
        assert status.solve_time == 2e-5


@pytest.mark.parametrize(
    "names", [("a", "b", "c"), ("a", "b", "a"), ("x", "x", "y", "x", "z")]
)
def test_active_names_from_the_kernels_bits(names):
    from types import SimpleNamespace

    from wbc.controllers._weighted_fast import FastTick

    tick = FastTick.__new__(FastTick)
    tick.owners = [SimpleNamespace(name=n) for n in names]
    tick.unique_names = len(set(names)) == len(names)
    tick.active_names = {}
    for key in range(1, 2 ** len(names)):
        excess = np.array([0.0 if key >> i & 1 else -1.0 for i in range(len(names))])
        assert tick._active_from(key) == tick._active(excess), key
        assert tick.active_names[key] == tick._active(excess)
