"""Conditions: algebra, readable reprs and reasons, measurements (fake contexts)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from mission_fakes import FakeTask

from wbc.exceptions import MissionDefinitionError
from wbc.mission import (
    Condition,
    DistanceAbove,
    DistanceBelow,
    ElapsedTime,
    ForceAbove,
    ForceBelow,
    MissionContext,
    TaskErrorAbove,
    TaskErrorBelow,
)


def fake(name: str) -> Condition:
    return Condition.from_callable(lambda ctx: bool(ctx.extras[name]), name)


def ctx(**flags: bool) -> MissionContext:
    return MissionContext(t=0.0, extras=flags)


def test_and_or_not_follow_the_truth_tables():
    a, b, c = fake("a"), fake("b"), fake("c")
    combos = {
        "a & b": (a & b, lambda x, y, z: x and y),
        "a | b": (a | b, lambda x, y, z: x or y),
        "~a": (~a, lambda x, y, z: not x),
        "a & (b | c)": (a & (b | c), lambda x, y, z: x and (y or z)),
        "(a & b) | ~c": ((a & b) | ~c, lambda x, y, z: (x and y) or not z),
    }
    for x, y, z in itertools.product([False, True], repeat=3):
        context = ctx(a=x, b=y, c=z)
        for label, (condition, truth) in combos.items():
            assert condition(context) == truth(x, y, z), (label, x, y, z)


def test_reprs_are_readable_and_flatten_chains():
    a, b, c = fake("a"), fake("b"), fake("c")
    assert repr(a & b) == "(a & b)"
    assert repr(a | b | c) == "(a | b | c)"
    assert repr(a & (b | c)) == "(a & (b | c))"
    assert repr(~a) == "~a"
    task = FakeTask("ee")
    either = TaskErrorBelow(task, 2e-3) | ElapsedTime(8.0)
    assert repr(either) == "(TaskErrorBelow(ee, 0.002 m) | ElapsedTime(8 s))"
    assert (
        repr(ForceAbove(5.0, direction=[0, 0, 2])) == "ForceAbove(5 N along [0. 0. 1.])"
    )
    assert repr(fake("a").held_for(0.5)) == "a.held_for(0.5 s)"


def test_every_part_is_evaluated_no_short_circuit():
    calls = []

    def counted(name: str, value: bool) -> Condition:
        def function(context: MissionContext) -> bool:
            calls.append(name)
            return value

        return Condition.from_callable(function, name)

    (counted("t1", True) | counted("t2", True))(ctx())
    (counted("f1", False) & counted("f2", False))(ctx())
    assert calls == ["t1", "t2", "f1", "f2"]


def test_or_reason_names_only_the_parts_that_held():
    task = FakeTask("ee")
    condition = TaskErrorBelow(task, 0.01) | ElapsedTime(8.0)
    context = MissionContext(t=9.0, state={"ee": [0.5]}, time_in_mode=9.0)
    result = condition.check(context)
    assert result.satisfied
    assert result.reason == "ElapsedTime(8 s): 9 s in mode"


def test_and_reason_lists_every_measurement():
    task = FakeTask("ee")
    condition = TaskErrorBelow(task, 0.01) & ForceAbove(2.0)
    context = MissionContext(
        t=0.0, state={"ee": [0.003, 0.004]}, measured_force=[0, 3, 0]
    )
    result = condition.check(context)
    assert result.satisfied
    assert "|e| = 0.005 m < 0.01 m" in result.reason
    assert "f = 3 N > 2 N" in result.reason


def test_callables_combine_with_conditions():
    condition = fake("a") & (lambda context: context.extras["b"])
    assert condition(ctx(a=True, b=True)) and not condition(ctx(a=True, b=False))
    with pytest.raises(MissionDefinitionError):
        fake("a") & 3.0  # type: ignore[operator]


def test_task_error_uses_the_norm_and_the_task_unit():
    task = FakeTask("ee")
    below, above = TaskErrorBelow(task, 0.05), TaskErrorAbove(task, 0.05)
    inside = MissionContext(t=0.0, state={"ee": [0.03, -0.03]})  # |e| = 0.0424
    outside = MissionContext(t=0.0, state={"ee": [0.03, -0.05]})  # |e| = 0.0583
    assert below(inside) and not below(outside)
    assert above(outside) and not above(inside)
    nan = MissionContext(t=0.0, state={"ee": [np.nan]})
    assert not below(nan) and not above(nan)


def test_task_without_error_unit_has_a_bare_tolerance():
    class Unitless:
        name, weight, priority = "posture", 1.0, 1

        def compute_error(self, state):
            return np.zeros(2)

    assert repr(TaskErrorBelow(Unitless(), 0.1)) == "TaskErrorBelow(posture, 0.1)"


def test_force_reads_the_norm_or_a_component():
    context = MissionContext(t=0.0, measured_force=[3.0, 0.0, -4.0])  # |f| = 5 N
    assert ForceAbove(4.9)(context) and not ForceAbove(5.1)(context)
    assert ForceBelow(5.1)(context) and not ForceBelow(4.9)(context)
    assert ForceAbove(3.9, direction=[0, 0, -1])(context)
    assert not ForceAbove(0.0, direction=[0, 0, 1])(context)  # pulling, not pushing
    assert ForceBelow(0.0, direction=[0, 0, 1])(context)


def test_elapsed_time_reads_the_time_in_mode():
    condition = ElapsedTime(2.0)
    assert not condition(MissionContext(t=100.0, time_in_mode=1.99))
    assert condition(MissionContext(t=100.0, time_in_mode=2.0))


def test_distance_conditions_call_the_function_with_the_context():
    def gap(context: MissionContext) -> float:
        return context.extras["gap"]

    near, far = DistanceBelow(gap, 0.1), DistanceAbove(gap, 0.5)
    assert repr(near) == "DistanceBelow(gap, 0.1 m)"
    assert near(MissionContext(t=0, extras={"gap": 0.05}))
    assert not near(MissionContext(t=0, extras={"gap": 0.2}))
    assert far(MissionContext(t=0, extras={"gap": 0.6}))
    result = near.check(MissionContext(t=0, extras={"gap": 0.05}))
    assert result.reason == "DistanceBelow(gap, 0.1 m): d = 0.05 m < 0.1 m"


def test_sustained_needs_an_unbroken_hold_and_restarts_on_reset():
    condition = fake("a").held_for(0.3)
    values = [True] * 20 + [False] + [True] * 40  # ticks of 0.01 s
    fired = [
        condition(MissionContext(t=0.01 * k, extras={"a": v}))
        for k, v in enumerate(values)
    ]
    assert not any(fired[:21])  # 0.19 s, then the break
    assert fired.index(True) == 21 + 30  # 0.3 s after the hold started again
    condition.reset(MissionContext(t=1.0))
    assert not condition(MissionContext(t=1.0, extras={"a": True}))


@pytest.mark.parametrize(
    "build",
    [
        lambda: TaskErrorBelow(FakeTask("ee"), 0.0),
        lambda: TaskErrorBelow(object(), 0.1),  # type: ignore[arg-type]
        lambda: ForceAbove(float("nan")),
        lambda: ForceAbove(1.0, direction=[0, 0, 0]),
        lambda: ElapsedTime(-1.0),
        lambda: DistanceBelow(0.3, 0.1),  # type: ignore[arg-type]
        lambda: fake("a").held_for(-0.1),
        lambda: Condition.from_callable(3.0),  # type: ignore[arg-type]
    ],
)
def test_bad_conditions_are_rejected_when_built(build):
    with pytest.raises(MissionDefinitionError):
        build()
