"""Mission: definition checks, stepping, event log, terminal modes (fake tasks)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from mission_fakes import FakeTask, flag

from wbc.exceptions import MissionDefinitionError, WbcWarning
from wbc.mission import (
    Condition,
    ElapsedTime,
    ForceAbove,
    ForceBelow,
    Mission,
    MissionContext,
    MissionEvent,
    Mode,
    TaskErrorBelow,
    Transition,
)


def two_modes(**kwargs):
    return dict(
        modes=[Mode("a"), Mode("b")],
        transitions=[Transition("a", "b", when=flag("go"))],
        initial="a",
        **kwargs,
    )


# ------------------------------------------------------------------ definition
def test_duplicate_mode_names_are_rejected_by_name():
    with pytest.raises(MissionDefinitionError, match="duplicate mode name 'a'"):
        Mission([Mode("a"), Mode("a")], [], initial="a")


def test_unknown_transition_modes_are_named_with_a_suggestion():
    modes = [Mode("approach"), Mode("reach")]
    with pytest.raises(
        MissionDefinitionError, match="unknown target mode 'raech'"
    ) as e:
        Mission(modes, [Transition("approach", "raech", when=flag("x"))], "approach")
    assert "did you mean 'reach'" in str(e.value)
    with pytest.raises(MissionDefinitionError, match="unknown source mode 'aproach'"):
        Mission(modes, [Transition("aproach", "reach", when=flag("x"))], "approach")


def test_missing_initial_mode_is_named():
    with pytest.raises(MissionDefinitionError, match="unknown initial mode 'start'"):
        Mission([Mode("a"), Mode("b")], [], initial="start")


def test_empty_mission_and_self_loops_are_rejected():
    with pytest.raises(MissionDefinitionError, match="at least one mode"):
        Mission([], [], initial="a")
    with pytest.raises(MissionDefinitionError, match="loops on one mode"):
        Mission([Mode("a")], [Transition("a", "a", when=flag("x"))], "a")


def test_terminal_mode_with_outgoing_transitions_is_rejected():
    with pytest.raises(MissionDefinitionError, match="'b' is flagged terminal"):
        Mission(
            [Mode("a"), Mode("b", terminal=True)],
            [
                Transition("a", "b", when=flag("x")),
                Transition("b", "a", when=flag("y")),
            ],
            "a",
        )


def test_task_names_must_be_unique_in_a_mode_and_across_modes():
    with pytest.raises(MissionDefinitionError, match="two tasks named 'ee'"):
        Mode("a", tasks=[FakeTask("ee"), FakeTask("ee")])
    with pytest.raises(MissionDefinitionError, match="'ee' is used by two different"):
        Mission(
            [Mode("a", [FakeTask("ee")]), Mode("b", [FakeTask("ee")])],
            [Transition("a", "b", when=flag("x"))],
            "a",
        )
    shared = FakeTask("ee")  # the same object in two modes is fine
    Mission(
        [Mode("a", [shared]), Mode("b", [shared])],
        [Transition("a", "b", when=flag("x"))],
        "a",
    )


def test_bad_mode_transition_and_blend_arguments_are_rejected():
    with pytest.raises(MissionDefinitionError, match="non-empty name"):
        Mode("")
    with pytest.raises(MissionDefinitionError, match="is not a task"):
        Mode("a", tasks=[object()])
    with pytest.raises(MissionDefinitionError, match="`when` must be"):
        Transition("a", "b", when=3.0)
    with pytest.raises(MissionDefinitionError, match="blend_time"):
        Mission(**two_modes(blend_time=-1.0))


def test_unreachable_modes_warn():
    with pytest.warns(WbcWarning, match=r"\['c'\] cannot be reached"):
        Mission(
            [Mode("a"), Mode("b"), Mode("c")],
            [Transition("a", "b", when=flag("x"))],
            "a",
        )


def test_a_complete_mission_builds_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Mission(**two_modes())


# ------------------------------------------------------------------ stepping
def four_mode_mission():
    platform, ee, force = FakeTask("platform"), FakeTask("ee"), FakeTask("force")
    modes = [
        Mode("approach", [platform]),
        Mode("contact", [ee], settings={"gain": 2.0}),
        Mode("slide", [ee, force]),
        Mode("retreat", [ee]),
    ]
    transitions = [
        Transition("approach", "contact", when=TaskErrorBelow(platform, 0.05)),
        Transition("contact", "slide", when=ForceAbove(5.0)),
        Transition("slide", "retreat", when=ElapsedTime(2.0) | ForceBelow(1.0)),
    ]
    return Mission(modes, transitions, initial="approach", blend_time=0.2)


def scripted_context(t: float) -> MissionContext:
    """Platform error shrinks, force rises after contact, nothing fails."""
    platform_error = max(0.501 - 0.25 * t, 0.0)  # below 0.05 m for t > 1.804
    force = 0.0 if t < 3.0 else 8.0  # contact at t = 3
    state = {"platform": [platform_error, 0.0], "ee": [0.01], "force": [0.0]}
    return MissionContext(t=t, state=state, measured_force=[0.0, 0.0, force])


def test_mission_runs_through_every_mode_and_logs_reasons():
    mission = four_mode_mission()
    dt = 0.01
    modes = []
    for k in range(800):
        out = mission.step(scripted_context(k * dt))
        modes.append(out.mode_name)
    assert [e.target for e in mission.events] == ["contact", "slide", "retreat"]
    assert all(isinstance(e, MissionEvent) for e in mission.events)
    first, second, third = mission.events
    # the platform error goes under 0.05 m at the first tick after t = 1.804 s
    assert first.t == pytest.approx(1.81, abs=1e-9)
    assert first.source == "approach"
    assert "TaskErrorBelow(platform, 0.05 m)" in first.reason
    assert "< 0.05 m" in first.reason
    assert (
        second.t == pytest.approx(3.0) and "ForceAbove(5 N): f = 8 N" in second.reason
    )
    # ElapsedTime counts from entering "slide" (t = 3), not from the start
    assert third.t == pytest.approx(5.0) and third.reason.startswith("ElapsedTime(2 s)")
    assert mission.finished and out.finished
    assert modes.count("approach") == 181


def test_events_fit_the_simulation_log_format():
    mission = four_mode_mission()
    for k in range(600):
        mission.step(scripted_context(k * 0.01))
    for t, source, target, reason in mission.events:
        assert isinstance(t, float) and isinstance(source, str)
        assert isinstance(target, str) and isinstance(reason, str) and reason


def test_first_declared_transition_wins_and_one_fires_per_tick():
    mission = Mission(
        [Mode("a"), Mode("b"), Mode("c"), Mode("d")],
        [
            Transition("a", "c", when=flag("go")),
            Transition("a", "b", when=flag("go")),
            Transition("c", "d", when=flag("go")),
            Transition("b", "d", when=flag("go")),
        ],
        initial="a",
        blend_time=0.0,
    )
    out = mission.step(MissionContext(t=0.0, extras={"go": True}))
    assert out.mode_name == "c" and out.event is not None
    assert len(mission.events) == 1  # c -> d waits for the next tick
    out = mission.step(MissionContext(t=0.01, extras={"go": True}))
    assert out.mode_name == "d" and out.finished


def test_terminal_flag_stops_the_mission_even_without_being_last():
    mission = Mission(
        [Mode("a"), Mode("done", terminal=True)],
        [Transition("a", "done", when=flag("go"))],
        initial="a",
    )
    assert not mission.finished
    mission.step(MissionContext(t=0.0, extras={"go": True}))
    assert mission.finished and mission.is_terminal("done")


def test_reset_restarts_from_the_initial_mode_with_an_empty_log():
    mission = Mission(**two_modes(blend_time=0.0))
    mission.step(MissionContext(t=0.0, extras={"go": True}))
    assert mission.mode.name == "b"
    mission.reset()
    assert mission.mode.name == "a" and mission.events == []
    out = mission.step(MissionContext(t=10.0))
    assert out.mode_name == "a" and not out.blending


def test_context_seen_by_conditions_has_the_mode_and_time_in_mode():
    seen = []

    def spy(ctx: MissionContext) -> bool:
        seen.append((ctx.mode, ctx.time_in_mode))
        return ctx.time_in_mode >= 0.5

    mission = Mission(
        [Mode("a"), Mode("b"), Mode("c")],
        [
            Transition("a", "b", when=Condition.from_callable(spy, "spy")),
            Transition("b", "c", when=ElapsedTime(1.0)),
        ],
        initial="a",
    )
    for k in range(10):
        mission.step(MissionContext(t=2.0 + 0.1 * k))
    assert seen[0] == ("a", 0.0)
    assert [m for m, _ in seen] == ["a"] * 6
    assert seen[-1][1] == pytest.approx(0.5)
    assert mission.events[0].t == pytest.approx(2.5)


def test_nan_measurements_never_fire_and_never_raise():
    task = FakeTask("ee")
    mission = Mission(
        [Mode("a", [task]), Mode("b")],
        [Transition("a", "b", when=TaskErrorBelow(task, 0.1) | ForceAbove(1.0))],
        initial="a",
    )
    for k in range(5):
        ctx = MissionContext(
            t=0.1 * k, state={"ee": [np.nan]}, measured_force=[np.nan, 0, 0]
        )
        assert mission.step(ctx).mode_name == "a"
    assert mission.events == []


def test_settings_and_constraints_come_from_the_modes():
    limit_a, limit_b = object(), object()
    mission = Mission(
        [
            Mode("a", constraints=[limit_a], settings={"gain": 1.0}),
            Mode("b", constraints=[limit_a, limit_b], settings={"gain": 3.0}),
        ],
        [Transition("a", "b", when=flag("go"))],
        initial="a",
        blend_time=0.0,
    )
    out = mission.step(MissionContext(t=0.0))
    assert out.settings["gain"] == 1.0 and out.constraints == (limit_a,)
    out = mission.step(MissionContext(t=0.1, extras={"go": True}))
    assert out.settings["gain"] == 3.0 and out.constraints == (limit_a, limit_b)
    with pytest.raises(TypeError):
        out.settings["gain"] = 0.0  # read-only
