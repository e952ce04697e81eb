"""Scenarios: each completes under every controller it lists; tables come from logs."""

from __future__ import annotations

import functools
import math
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

from wbc.exceptions import ControllerNotFound, LevelNotFound
from wbc.scenarios import ScenarioNotFound, get, names
from wbc.scenarios.compare import (
    COLUMNS,
    compare,
    comparison_table,
    parse_runs,
    run_metrics,
)
from wbc.scenarios.scenario import ScenarioRun
from wbc.simulation.log import SimulationLog

SCRIPTS = Path(__file__).parents[1] / "scenarios"
RUNS = [
    (name, controller, level)
    for name in names()
    for controller, level in parse_runs(get(name))
]


@functools.cache
def quick_run(name: str, controller: str, level: str) -> ScenarioRun:
    """The reduced mission of a scenario under one controller (cached per worker)."""
    return get(name).simulate(controller, level, quick=True)


def test_the_registry_has_the_five_scenarios_and_rejects_unknown_names():
    assert names() == [
        "reach_on_the_move",
        "wipe_the_wall",
        "past_the_pole",
        "too_fast",
        "steer_and_reach",
    ]
    types = {get(n).load_robot().platform.type for n in names()}
    assert {(2, 0), (3, 0), (1, 1), (1, 2)} <= types
    with pytest.raises(ScenarioNotFound, match="reach_on_the_move"):
        get("reach_on_the_mov")
    with pytest.raises(ControllerNotFound, match="closed_form"):
        parse_runs(get("too_fast"), ["closed_from"])
    with pytest.raises(LevelNotFound, match="does not support"):
        parse_runs(get("too_fast"), ["closed_form/torque"])


@pytest.mark.slow
@pytest.mark.parametrize(("name", "controller", "level"), RUNS, ids=str)
def test_each_scenario_completes_its_reduced_mission(name, controller, level):
    run = quick_run(name, controller, level)
    log = run.log
    assert log.metadata["completed"], (log.metadata["final_mode"], log.events[-1:])
    assert not log.metadata["diverged"]
    # reduced, not truncated: it visits every mode of its mission and ends in the
    # success mode before its time is up
    assert set(log.values("mode")) == set(run.episode.mission.modes)
    assert log.values("mode")[-1] in run.episode.success_modes
    assert log.metadata["completion_time"] < get(name).quick_duration
    # the table says so, from this log
    row = run_metrics(log, run.episode.robot)
    assert row.completed
    table = comparison_table([row])
    assert f"| {controller} | {level} | yes |" in table
    # every transition is in the event log, with what fired it
    switches = [
        (a, b)
        for a, b in zip(log.values("mode")[:-1], log.values("mode")[1:], strict=True)
        if a != b
    ]
    assert switches == [(e[1], e[2]) for e in log.events]
    assert all(e[3] for e in log.events)


def fake_log() -> tuple[SimulationLog, object]:
    """A hand-made log whose table entries are known in closed form."""
    robot = get("too_fast").load_robot()
    lo, hi = robot.arm_position_limits
    q = robot.neutral()
    log = SimulationLog(robot_name=robot.name, dt=0.1)
    log.metadata.update(
        level="velocity", controller_name="fake", completed=True, completion_time=0.3
    )
    limit = robot.motor_velocity_limit
    commands = [0.5 * limit, 0.5 * limit, 1.2 * limit, 0.2 * limit]  # [rad/s]
    for k, command in enumerate(commands):
        log.record(
            t=0.1 * k,
            q=q,
            u=np.zeros(robot.nu),
            motor_command=command,
            motor_rate=command,
            tracking_error=[math.nan, 0.001, 0.002, 0.002][k],
            min_obstacle_distance=[0.5, 0.2, 0.3, math.nan][k],
            solve_time=[1e-3, 2e-3, 3e-3, 4e-3][k],
            alpha_s=[1.0, 0.5, 0.25, 1.0][k],
            ok=True,
        )
    return log, robot


def test_the_table_is_computed_from_the_log():
    log, robot = fake_log()
    m = run_metrics(log, robot)
    assert m.completed and m.completion_time == 0.3
    assert m.tracking_rms == pytest.approx(math.sqrt((1 + 4 + 4) / 3) * 1e-3)
    assert m.tracking_max == pytest.approx(0.002)
    assert m.motor_excess == pytest.approx(0.2)  # 1.2 x the rated speed
    assert m.min_obstacle_distance == pytest.approx(0.2)
    assert m.max_command_jump == pytest.approx(1.0)  # 1.2 -> 0.2 of the limit
    assert m.min_alpha_s == 0.25
    assert m.solve_median == pytest.approx(2.5e-3)
    assert m.solve_p95 == pytest.approx(np.percentile([1, 2, 3, 4], 95) * 1e-3)
    lo, hi = robot.arm_position_limits
    q = robot.arm_positions(robot.neutral())
    finite = np.isfinite(lo) & np.isfinite(hi)
    margin = np.min(np.minimum(q - lo, hi - q)[finite] / (hi - lo)[finite])
    assert m.joint_margin == pytest.approx(margin)
    table = comparison_table([m])
    header, rule, row = table.split("\n")
    assert header.count("|") == len(COLUMNS) + 1
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:3] == ["fake", "velocity", "yes"]
    assert cells[3] == f"{m.tracking_rms * 1e3:.1f}"
    assert cells[6] == "20.0"  # motor excess [%]
    assert cells[9] == "100.00"  # max jump [% of limit]


def test_changing_a_gain_changes_the_table():
    scenario = get("too_fast")
    stiff = compare(scenario, ["closed_form"], quick=True, figures=False)
    soft = compare(
        scenario,
        ["closed_form"],
        quick=True,
        figures=False,
        ee_gain=0.5,  # [1/s] instead of 5
        controller_options={"closed_form": {"alpha_s_max": 0.5}},
    )
    assert stiff.table != soft.table
    a, b = stiff.metrics[0], soft.metrics[0]
    assert b.tracking_rms > 1.5 * a.tracking_rms  # a lower feedback gain lags more
    rms = COLUMNS.index("tracking RMS [mm]")
    cell = [
        t.split("\n")[2].split("|")[rms + 1].strip() for t in (stiff.table, soft.table)
    ]
    assert cell[0] != cell[1]
    alphas = soft.runs[0].log.array("alpha_s")
    assert np.max(alphas) == pytest.approx(0.5)  # alpha_s capped by the controller
    assert np.max(stiff.runs[0].log.array("alpha_s")) == pytest.approx(1.0)


def test_compare_writes_figures_a_playback_per_run_and_the_table(tmp_path):
    result = compare(
        get("too_fast"),
        ["closed_form", "hierarchical_qp"],
        quick=True,
        out_dir=tmp_path,
    )
    assert len(result.playbacks) == 2
    for page in result.playbacks:
        text = page.read_text(encoding="utf-8")
        assert page.suffix == ".html" and "<html" in text.lower()
    assert len(result.figures) == 2 * 5 + 3
    for png in result.figures:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert result.table_file is not None
    assert result.table in result.table_file.read_text(encoding="utf-8")


@pytest.mark.parametrize("script", sorted(SCRIPTS.glob("*.py")), ids=lambda p: p.stem)
def test_each_script_runs_headless_for_a_few_steps(script, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", [str(script), "--steps", "3", "--no-viz"])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_path(str(script), run_name="__main__")
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert script.read_text().startswith('"""')  # one-line docstring first
    for controller, level in parse_runs(get(script.stem)):
        assert f"### {controller}/{level}" in out
    for quantity in ("final tracking error", "worst motor-limit excess", "alpha_s"):
        assert quantity in out
    assert "mean solve time" in out


@pytest.mark.slow
def test_past_the_pole_arbitrates_between_obstacle_and_joint_limits():
    run = quick_run("past_the_pole", "hierarchical_qp", "velocity")
    switches = run.log.metadata["arbitration_switches"]
    selected = {s[2] for s in switches} | {s[1] for s in switches}
    assert {"obstacle", "joint_limits"} <= selected
    assert all(s[3] for s in switches)  # each switch says why
    # hysteresis: a handful of switches, not chattering
    assert len(switches) <= 6
    # the QPs hold the obstacle damper: never closer than the safety distance
    distance = run.log.array("min_obstacle_distance")
    assert np.min(distance) > 0.02 - 1e-3


@pytest.mark.slow
def test_steer_and_reach_translates_along_the_steered_bearing():
    run = quick_run("steer_and_reach", "closed_form", "velocity")
    robot = run.episode.robot
    poses = np.array([robot.platform_pose(q) for q in run.log.array("q")])
    moved = poses[-1, :2] - poses[0, :2]
    bearing = run.log.metadata["bearing"]
    assert np.linalg.norm(moved) > 0.5
    # (1,2) kinematics, eq. (13): both steered wheels at psi -> translation at psi
    assert math.atan2(moved[1], moved[0]) == pytest.approx(bearing, abs=math.radians(2))
    assert abs(poses[-1, 2]) < math.radians(1)  # no rotation
    # the base did not move before the wheels were steered
    t_steered = run.log.events[0][0]
    before = run.log.array("t") < t_steered
    assert np.max(np.abs(poses[before, :2])) < 1e-3


NEW_SCENARIO = """
import numpy as np
import pinocchio as pin

from wbc.mission import FromCallable, Mission, Mode, TaskErrorBelow, Transition
from wbc.robots.presets import home_configuration
from wbc.scenarios import Scenario
from wbc.scenarios.building_blocks import frame_pose, motor_limits
from wbc.scenarios.hooks import TrajectoryFollower
from wbc.simulation.runner import Episode
from wbc.tasks import FrameTask, JointLimitPotential
from wbc.trajectories import MinimumJerkTrajectory


def build(robot, level="velocity", quick=False, **params):
    q0 = home_configuration(robot)
    start = frame_pose(robot, q0, "panda_hand")
    goal = pin.SE3(start.rotation, start.translation + np.array([1.0, 0.4, 0.0]))
    hand = FrameTask(robot, "panda_hand", gain=4.0, name="hand")
    line = TrajectoryFollower(hand, MinimumJerkTrajectory(start, goal, 4.0))
    limits = motor_limits(robot, level)
    tasks = [hand, JointLimitPotential(robot, weight=1e-2, priority=1)]
    arrived = FromCallable(lambda c: line.finished) & TaskErrorBelow(hand, 0.01)
    mission = Mission(
        [Mode("reach", tasks, limits), Mode("done", tasks, limits)],
        [Transition("reach", "done", when=arrived)],
        initial="reach",
    )
    return Episode(robot, q0, mission, hook=line, tracked_tasks=("hand",))


reach = Scenario("reach", "trike_panda: 1 m ahead", "trike_panda", build, 10.0, 10.0)
"""


def test_a_new_scenario_takes_under_30_lines_and_runs_under_every_controller():
    code = [line for line in NEW_SCENARIO.split("\n") if line.strip()]
    assert len(code) <= 30
    namespace: dict = {}
    exec(compile(NEW_SCENARIO, "new_scenario", "exec"), namespace)
    scenario = namespace["reach"]
    result = compare(scenario, figures=False, playback=False)
    assert [m.completed for m in result.metrics] == [True, True, True]
    assert all(m.tracking_max < 0.01 for m in result.metrics)
