"""Issue 4 acceptance on presets: missions, blended switches, contact, slow-down."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from test_scenarios import quick_run  # one cached run per worker

from wbc.mission import ElapsedTime, Mission, Mode, Transition
from wbc.model import RobotState
from wbc.robots import PRESETS
from wbc.scenarios import get, make_controller
from wbc.scenarios.building_blocks import frame_pose, motor_limits, with_platform_pose
from wbc.scenarios.compare import command_jumps
from wbc.scenarios.scenario import ScenarioRun
from wbc.scenarios.too_fast import (
    SPEED_MARGIN,
    gripper_positions,
    path_direction_error,
)
from wbc.scenarios.wipe_the_wall import WALL_X, ready_configuration
from wbc.simulation.environment import ContactSurface, Environment
from wbc.simulation.runner import Episode, run_episode
from wbc.tasks import (
    ForceTask,
    FrameTask,
    JointLimitPotential,
    PlatformTask,
    PostureTask,
)

pytestmark = pytest.mark.slow


def wipe_run() -> ScenarioRun:
    """The reduced wipe_the_wall mission, torque level, strict hierarchy."""
    return quick_run("wipe_the_wall", "hierarchical_qp", "torque")


def blended_ticks(log, blend_time: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Mask over the tick-to-tick jumps that end inside a blend window."""
    t = log.array("t")[1:]
    mask = np.zeros(len(t), dtype=bool)
    for event in log.events:
        mask |= (t >= event[0] - 1e-9) & (t <= event[0] + blend_time + 1e-9)
    return mask


def test_a_multi_mode_contact_mission_runs_to_its_end_at_torque_level():
    run = wipe_run()
    log = run.log
    assert log.metadata["level"] == "torque" and "motor_torque" in log
    assert log.metadata["completed"]
    assert len(run.episode.mission.modes) >= 4
    chain = [(e[1], e[2]) for e in log.events]
    assert chain == [
        ("approach", "contact"),
        ("contact", "press"),
        ("press", "wipe"),
        ("wipe", "release"),
        ("release", "retreat"),
        ("retreat", "done"),
    ]
    # each transition says what fired it, with the measured value
    reasons = {(e[1], e[2]): e[3] for e in log.events}
    assert "approach line covered" in reasons["approach", "contact"]
    assert "TaskErrorBelow(gripper" in reasons["approach", "contact"]
    assert "ForceAbove(2 N" in reasons["contact", "press"]
    assert "f = " in reasons["contact", "press"]
    assert "ForceBelow(11 N" in reasons["press", "wipe"]
    assert "wipe line covered" in reasons["wipe", "release"]
    assert "ForceBelow(0.2 N" in reasons["release", "retreat"]
    assert "TaskErrorBelow(retreat" in reasons["retreat", "done"]
    # the mode column of the log switches exactly at the logged times
    t = log.array("t")
    modes = np.asarray(log.values("mode"))
    for time_, source, target, _ in log.events:
        assert modes[np.searchsorted(t, time_ - 1e-9) - 1] == source
        assert modes[np.searchsorted(t, time_ - 1e-9)] == target
    # while wiping (after its blend), the normal force is held at 10 N
    force = log.array("contact_force")[:, 0]
    t_wipe = next(e[0] for e in log.events if e[2] == "wipe")
    wiping = (modes == "wipe") & (t > t_wipe + run.episode.mission.blend_time)
    assert np.all(np.abs(force[wiping] - 10.0) < 1.0)
    # and the gripper moved along the wall meanwhile
    y = log.array("contact_point")[wiping, 1]
    assert y.max() - y.min() > 0.1


@pytest.mark.parametrize("source", ["wipe_torque", "reach_velocity"])
def test_blended_switches_jump_at_most_twice_as_much_as_ordinary_ticks(source):
    if source == "wipe_torque":
        run = wipe_run()
    else:
        run = quick_run("reach_on_the_move", "closed_form", "velocity")
    log, robot = run.log, run.episode.robot
    jumps = command_jumps(log, robot)  # per motor, relative to its rated limit
    blended = blended_ticks(log, run.episode.mission.blend_time)
    assert np.count_nonzero(blended) > 10 and len(log.events) >= 2
    assert np.max(jumps[blended]) <= 2.0 * np.max(jumps[~blended])
    # also on the raw command vector (Γ [N m] or u [rad/s, m/s])
    raw = np.max(np.abs(np.diff(log.array("command"), axis=0)), axis=1)
    assert np.max(raw[blended]) <= 2.0 * np.max(raw[~blended])


def test_contact_force_matches_the_spring_and_a_force_task_holds_10_newtons():
    robot = get("wipe_the_wall").load_robot()
    frame = PRESETS["tiago_pro"].end_effector
    q = ready_configuration(robot)
    p = frame_pose(robot, q, frame).translation
    q = with_platform_pose(robot, q, WALL_X - p[0] - 0.002, 0.0, 0.0)  # 2 mm off
    wall = ContactSurface(
        "wall",
        point=[WALL_X, 0.0, 0.0],
        normal=[-1.0, 0.0, 0.0],
        frames=(frame,),
        stiffness=5000.0,
        damping=50.0,
        friction=0.0,  # ForceTask models the normal force only (see wipe_the_wall)
    )
    state = RobotState(robot, q, np.zeros(robot.nu))
    start = pin.SE3(state.frame_placement(frame))
    behind = pin.SE3(start.rotation, start.translation + np.array([0.05, 0.0, 0.0]))
    push = FrameTask(robot, frame, target=behind, gain=6.0, name="push")
    hold = FrameTask(
        robot,
        frame,
        target=start,
        axes=("y", "z", "rx", "ry", "rz"),
        gain=6.0,
        name="hold",
    )
    force = ForceTask(
        robot, frame, normal=[1.0, 0.0, 0.0], target_force=10.0, stiffness=5000.0,
        gain=8.0,
    )  # fmt: skip
    base = PlatformTask(robot, target=state.platform_pose, gain=3.0, priority=1)
    left = [j for j in robot.arm_joint_names if "left" in j]
    names = list(robot.arm_joint_names)
    posture = PostureTask(
        robot,
        target=[state.arm_positions[names.index(j)] for j in left],
        joints=left,
        gain=3.0,
        priority=1,
    )
    potential = JointLimitPotential(robot, weight=1e-2, priority=2)
    common = [base, posture, potential]
    limits = motor_limits(robot, "torque")
    mission = Mission(
        [
            Mode("push", [push, *common], limits),
            Mode("regulate", [force, hold, *common], limits),
            Mode("end", [force, hold, *common], limits),
        ],
        [
            Transition("push", "regulate", when=ElapsedTime(2.0)),
            Transition("regulate", "end", when=ElapsedTime(3.0)),
        ],
        initial="push",
        blend_time=0.3,
    )
    episode = Episode(
        robot=robot,
        q0=q,
        mission=mission,
        environment=Environment(surfaces=(wall,)),
        contact_frame=frame,
    )
    log = run_episode(
        episode,
        lambda: make_controller("hierarchical_qp", "torque"),
        level="torque",
        dt=0.002,
        duration=6.0,
        substeps=2,
    )
    assert log.metadata["completed"]
    t = log.array("t")
    measured = log.array("contact_force")
    points = log.array("contact_point")
    # 1. the frame task pushes the gripper into the wall: at equilibrium (the end
    #    of the push, at rest) the measured force is the spring's k * depth
    k = int(np.searchsorted(t, 2.0)) - 1
    velocity = np.linalg.norm(np.diff(points[k - 50 : k + 1], axis=0), axis=1) / 0.002
    assert np.max(velocity) < 1e-3  # [m/s]: at rest
    predicted = wall.predicted_normal_force(points[k])
    assert predicted > 2.0  # [N] in contact
    assert measured[k, 0] == pytest.approx(predicted, rel=1e-2)
    assert np.linalg.norm(measured[k, 1:]) < 1e-9  # frictionless: normal only
    # 2. the force task regulates it to 10 N in steady state
    steady = t > t[-1] - 0.5
    assert np.all(np.abs(measured[steady, 0] - 10.0) <= 0.5)


def test_trajectory_adaptation_keeps_limits_and_direction_and_without_it_error_grows():
    scenario = get("too_fast")
    runs = {
        on: scenario.simulate("closed_form", quick=True, adaptation=on)
        for on in (True, False)
    }
    robot = runs[True].episode.robot
    limit = robot.motor_velocity_limit
    nominal = runs[True].log.metadata["nominal_duration"]
    direction = np.array(runs[True].log.metadata["line_direction"])
    # with adaptation: within the motor limits, on the path's direction, slower
    adapted = runs[True].log
    assert adapted.metadata["completed"]
    assert np.max(np.abs(adapted.array("motor_command")) / limit) <= 1.0
    gripper = gripper_positions(robot, adapted.array("q"))
    angle = path_direction_error(gripper, direction, adapted.dt, min_speed=0.1)
    assert len(angle) > 50
    assert np.max(angle) < math.radians(1.0)
    assert adapted.metadata["completion_time"] > nominal
    assert np.min(adapted.array("rate")) < 0.8  # it did slow down
    # without: alpha_s falls to 0, the wheels run at the controllers' speed limit
    # (90 % of the rated speed) and the reference runs away: the error grows
    free = runs[False].log
    assert np.min(free.array("alpha_s")) == 0.0
    speed_limit = SPEED_MARGIN * limit
    assert np.max(np.abs(free.array("motor_command")) / speed_limit) >= 1.0 - 1e-6
    error = free.array("tracking_error")
    t = free.array("t")
    early = error[(t > 0.1 * nominal) & (t < 0.25 * nominal)]
    late = error[(t > 0.75 * nominal) & (t < nominal)]
    assert np.max(late) > 5.0 * np.max(early)
    assert np.max(error) > 0.1  # [m]
    assert np.max(error) > 20.0 * np.max(adapted.array("tracking_error"))
