"""Blending: beta^2 weights, continuity across (nested) switches, command blending."""

from __future__ import annotations

import numpy as np
import pytest
from mission_fakes import FakeTask, flag

from wbc.mission import (
    Blend,
    CommandBlender,
    ElapsedTime,
    Mission,
    MissionContext,
    Mode,
    Transition,
    blend_factor,
)


def test_blend_factor_is_linear_and_clipped():
    assert blend_factor(-0.1, 0.5) == 0.0
    assert blend_factor(0.125, 0.5) == pytest.approx(0.25)
    assert blend_factor(0.7, 0.5) == 1.0
    assert blend_factor(0.0, 0.0) == 1.0  # immediate switch


def test_blend_weights_sum_to_one_and_their_steps_are_at_most_twice_beta_steps():
    dt, blend_time = 0.01, 0.5
    blend: Blend[str] = Blend("a", blend_time)
    switch_ticks = {100: "b", 130: "c", 300: "a", 320: "b"}  # nested switches
    history: list[dict[str, float]] = []
    for k in range(500):
        t = k * dt
        if k in switch_ticks:
            blend.switch(switch_ticks[k], t)
        weights = blend.weights(t)
        assert sum(weights.values()) == pytest.approx(1.0, abs=1e-12)
        assert all(0.0 <= w <= 1.0 + 1e-12 for w in weights.values())
        history.append(weights)
    beta_step = dt / blend_time  # the ordinary step of beta itself
    for before, after in zip(history, history[1:], strict=False):
        for key in set(before) | set(after):
            jump = abs(after.get(key, 0.0) - before.get(key, 0.0))
            assert jump <= 2.0 * beta_step + 1e-12


def test_mission_task_weights_follow_beta_squared():
    shared, old, new = FakeTask("posture"), FakeTask("platform"), FakeTask("ee")
    mission = Mission(
        [Mode("a", [old, shared]), Mode("b", [new, shared])],
        [Transition("a", "b", when=ElapsedTime(1.0))],
        initial="a",
        blend_time=0.4,
    )
    dt = 0.01
    for k in range(200):
        t = k * dt
        out = mission.step(MissionContext(t=t))
        beta = float(np.clip((t - 1.0) / 0.4, 0.0, 1.0)) if t >= 1.0 - 1e-12 else 0.0
        weights = out.weights
        assert weights["posture"] == pytest.approx(1.0)
        if t < 1.0 - 1e-12:
            assert weights == {"platform": 1.0, "posture": 1.0}
            continue
        assert weights["ee"] == pytest.approx(beta**2)
        if beta < 1.0:
            assert weights["platform"] == pytest.approx(1.0 - beta**2)
            assert out.blending and out.beta == pytest.approx(beta)
        else:
            assert "platform" not in weights and not out.blending
    assert list(weights) == ["ee", "posture"]  # the active mode's tasks first


def test_switching_again_during_a_blend_keeps_weights_continuous():
    tasks = {name: FakeTask(name) for name in "abc"}
    mission = Mission(
        [Mode(name, [task]) for name, task in tasks.items()],
        [
            Transition("a", "b", when=ElapsedTime(1.0)),
            Transition("b", "c", when=ElapsedTime(0.2)),  # mid-blend
        ],
        initial="a",
        blend_time=0.5,
    )
    dt = 0.01
    previous = None
    for k in range(250):
        out = mission.step(MissionContext(t=k * dt))
        weights = {name: out.weights.get(name, 0.0) for name in "abc"}
        assert sum(weights.values()) == pytest.approx(1.0)
        if previous is not None:
            for name in "abc":
                assert abs(weights[name] - previous[name]) <= 2 * dt / 0.5 + 1e-12
        previous = weights
    assert [e.target for e in mission.events] == ["b", "c"]
    assert previous == {"a": 0.0, "b": 0.0, "c": 1.0}


def test_scaled_tasks_are_copies_with_scaled_weights():
    old, new = FakeTask("old", weight=2.0), FakeTask("new", weight=4.0)
    mission = Mission(
        [Mode("a", [old]), Mode("b", [new])],
        [Transition("a", "b", when=flag("go"))],
        initial="a",
        blend_time=1.0,
    )
    mission.step(MissionContext(t=0.0, extras={"go": True}))  # switch at t = 0
    out = mission.step(MissionContext(t=0.5))  # beta = 0.5
    scaled = {task.name: task for task in out.scaled_tasks()}
    assert scaled["new"].weight == pytest.approx(4.0 * 0.25)
    assert scaled["old"].weight == pytest.approx(2.0 * 0.75)
    assert scaled["new"] is not new and new.weight == 4.0  # originals untouched
    at_switch = mission.step(MissionContext(t=0.0))
    assert [t.name for t in at_switch.scaled_tasks()] == ["old"]  # zero weight left out


def test_constraints_are_the_union_while_blending():
    c_old, c_new, c_both = "joint limits", "obstacle", "motor rates"
    mission = Mission(
        [
            Mode("a", constraints=[c_both, c_old]),
            Mode("b", constraints=[c_both, c_new]),
        ],
        [Transition("a", "b", when=flag("go"))],
        initial="a",
        blend_time=0.5,
    )
    mission.step(MissionContext(t=0.0, extras={"go": True}))
    assert set(mission.step(MissionContext(t=0.2)).constraints) == {
        c_old,
        c_new,
        c_both,
    }
    assert mission.step(MissionContext(t=0.6)).constraints == (c_both, c_new)


def test_command_blender_mixes_with_beta_squared():
    blender = CommandBlender(0.5)
    old, new = np.array([1.0, 0.0]), np.array([0.0, 2.0])
    np.testing.assert_allclose(blender(0.0, old, new), new)  # never started
    blender.start(2.0)
    for t, beta in [(1.9, 0.0), (2.0, 0.0), (2.25, 0.5), (2.5, 1.0), (3.0, 1.0)]:
        expected = beta**2 * new + (1 - beta**2) * old
        np.testing.assert_allclose(blender(t, old, new), expected)
    assert blender.blending(2.25) and not blender.blending(2.5)
    combined = CommandBlender.combine(
        [("x", 0.25), ("y", 0.75), ("z", 0.0)],
        {"x": np.ones(2), "y": np.zeros(2), "z": np.full(2, np.nan)}.__getitem__,
    )
    np.testing.assert_allclose(combined, [0.25, 0.25])  # zero weight never computed


def run_point_robot(blend_time: float, gain: float = 2.0, dt: float = 0.01):
    """A 1-D point x' = u tracks a moving target in mode A, a fixed one in B.

    The fake controller of a mode is u = sum over its tasks of (ff - K e).
    Returns the commands and a mask of the ticks inside a switch.
    """

    class Tracking(FakeTask):
        def __init__(self, name, target, feedforward):
            super().__init__(name)
            self.target, self.feedforward = target, feedforward

        def compute_error(self, state):
            x, t = state
            return np.array([x - self.target(t)])

    follow = Tracking("follow", lambda t: 0.3 * np.sin(t), lambda t: 0.3 * np.cos(t))
    hold = Tracking("hold", lambda t: 1.0, lambda t: 0.0)
    mission = Mission(
        [Mode("A", [follow]), Mode("B", [hold])],
        [Transition("A", "B", when=ElapsedTime(3.0))],
        initial="A",
        blend_time=blend_time,
    )
    x, commands, switching = 0.0, [], []
    for k in range(int(8.0 / dt)):
        t = k * dt
        out = mission.step(MissionContext(t=t, state=(x, t)))

        def command(mode: Mode, x: float = x, t: float = t) -> float:
            return sum(
                task.feedforward(t) - gain * task.compute_error((x, t))[0]
                for task in mode.tasks
            )

        u = float(out.blend_commands(command))
        commands.append(u)
        switching.append(out.blending or out.event is not None)
        x += u * dt
    return np.array(commands), np.array(switching)


def test_blended_switch_jumps_no_more_than_twice_an_ordinary_tick():
    commands, switching = run_point_robot(blend_time=0.5)
    jumps = np.abs(np.diff(commands))
    in_switch = switching[1:]
    ordinary = jumps[~in_switch][5:].max()  # after the initial transient
    assert switching.sum() == 50
    assert jumps[in_switch].max() <= 2.0 * ordinary


def test_an_unblended_switch_jumps_far_more():
    commands, switching = run_point_robot(blend_time=0.0)
    jumps = np.abs(np.diff(commands))
    in_switch = switching[1:]
    assert jumps[in_switch].max() > 10.0 * jumps[~in_switch][5:].max()
