"""Playback HTML (meshcat) and run figures (matplotlib) from robots and fake logs."""

from __future__ import annotations

import base64
import math
import os
import re
import subprocess
import sys
import warnings

import coal
import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from wbc import FixedWheel, MobileManipulator, OffCenteredWheel, Platform
from wbc.exceptions import WbcWarning
from wbc.simulation.log import SimulationLog
from wbc.visualization import (
    ForceArrow,
    LiveView,
    MeshcatPlayer,
    ObstacleShape,
    plot_comparison,
    plot_run,
    write_playback_html,
)
from wbc.visualization.plots import (
    alpha_s_figure,
    comparison_error_figure,
    comparison_path_figure,
    mode_constraint_figure,
    motor_limit_figure,
    normalised_motor_rates,
    normalised_motor_torques,
    segments,
)

DT = 0.01  # [s]
STEPS = 150


# ------------------------------------------------------------ robots and runs
def diff_drive_platform() -> Platform:
    wheels = [
        FixedWheel("left", alpha=math.pi / 2, ell=0.25, beta=0.0, radius=0.1),
        FixedWheel("right", alpha=-math.pi / 2, ell=0.25, beta=math.pi, radius=0.1),
        OffCenteredWheel(
            "castor",
            alpha=math.pi,
            ell=0.3,
            radius=0.05,
            d=0.04,
            driven=False,
            steering_motor=False,
        ),
    ]
    return Platform(wheels, name="base")


@pytest.fixture(scope="module")
def panda_robot() -> MobileManipulator:
    """Differential-drive base carrying a Panda (fingers locked): meshes, primitives."""
    import example_robot_data as erd

    panda = erd.load("panda")
    fingers = [panda.model.getJointId(f"panda_finger_joint{i}") for i in (1, 2)]
    arm, (visual,) = pin.buildReducedModel(
        panda.model, [panda.visual_model], fingers, pin.neutral(panda.model)
    )
    return MobileManipulator.from_arm(
        diff_drive_platform(), arm, arm_visual_model=visual, name="diff_panda"
    )


def make_run(robot: MobileManipulator, rng: np.random.Generator, steps: int = STEPS):
    """A smooth run: constant platform velocity, sinusoidal arm rates."""
    q = robot.neutral()
    u_platform = np.array([0.4, 0.3])  # [m/s], [rad/s]
    phase = rng.uniform(0, 2 * np.pi, robot.n_arm)
    times, qs, us = [], [], []
    for k in range(steps):
        u = np.zeros(robot.nu)
        u[robot.idx_u_arm] = 0.5 * np.sin(2.0 * k * DT + phase)
        u[robot.idx_u_mobp] = u_platform
        times.append(k * DT)
        qs.append(q.copy())
        us.append(u)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * DT)
    return np.array(times), np.array(qs), np.array(us)


def fake_log(robot: MobileManipulator, rng: np.random.Generator) -> SimulationLog:
    times, qs, us = make_run(robot, rng)
    log = SimulationLog(robot_name=robot.name, dt=DT, metadata={"controller": "fake"})
    goal = np.array([1.0, 0.5, 0.9])
    for k, (t, q, u) in enumerate(zip(times, qs, us, strict=True)):
        rate = robot.motor_rate_map(q) @ u
        force = np.array([0.0, 0.0, -15.0]) if k > STEPS // 2 else np.zeros(3)
        log.record(
            t=t,
            q=q,
            u=u,
            motor_rate=rate,
            motor_torque=robot.motor_torque_limit
            * 0.5
            * np.sin(3 * t + np.arange(robot.n_motors)),
            alpha_s=float(np.clip(1.2 - t, 0.0, 1.0)),
            **{
                "task_error/ee": 0.5 * np.exp(-2 * t),
                "task_error/posture": 0.1 + 0.0 * t,
            },
            mode="approach" if t < 0.7 else "reach",
            active_constraints=("motor_velocity",) if 0.3 < t < 0.9 else (),
            contact_force=force,
            contact_point=np.array([0.8 + 0.4 * t, 0.3, 0.4]),
            **{"target/goal": goal},
        )
    log.events.append((0.7, "approach", "reach", "error below 5 cm"))
    return log


def decoded_commands(html: str) -> list[dict]:
    block = re.search(r"var wbc_commands = \[(.*?)\];", html, re.S)
    assert block is not None, "the page embeds no command list"
    encoded = re.findall(r'"([A-Za-z0-9+/=]+)"', block.group(1))
    return [umsgpack.unpackb(base64.b64decode(e)) for e in encoded]


def child_pids() -> set[int]:
    """Live child processes of this test process (ps itself excluded)."""
    out = subprocess.run(
        ["ps", "-o", "pid=,stat=,comm=", "--ppid", str(os.getpid())],
        capture_output=True,
        text=True,
        check=False,
    ).stdout
    rows = [line.split(None, 2) for line in out.splitlines() if line.strip()]
    return {
        int(pid)
        for pid, stat, comm in rows
        if comm != "ps" and not stat.startswith("Z")
    }


def process_alive(pid: int) -> bool:
    out = subprocess.run(
        ["ps", "-o", "stat=", "-p", str(pid)],
        capture_output=True,
        text=True,
        check=False,
    ).stdout.strip()
    return bool(out) and not out.startswith("Z")


@pytest.fixture(scope="module")
def panda_html(panda_robot, tmp_path_factory):
    rng = np.random.default_rng(42)
    log = fake_log(panda_robot, rng)
    path = tmp_path_factory.mktemp("playback") / "run.html"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WbcWarning)
        write_playback_html(
            panda_robot,
            log,
            path,
            obstacles=[
                ObstacleShape(
                    "box", (0.3, 0.3, 0.6), pin.SE3(np.eye(3), np.array([1.5, 0, 0.3]))
                ),
                (
                    coal.Cylinder(0.1, 1.0),
                    pin.SE3(np.eye(3), np.array([0.5, -1.0, 0.5])),
                ),
            ],
            fps=30,
        )
    return log, path


# ------------------------------------------------------------ HTML playback
def test_playback_file_is_self_contained_html_of_sensible_size(panda_html):
    _, path = panda_html
    html = path.read_text(encoding="utf-8")
    assert html.lstrip().startswith("<!DOCTYPE html>")
    assert 1e6 < path.stat().st_size < 60e6  # viewer (~0.9 MB) + Panda meshes
    # nothing fetched from elsewhere: no external script/style/image, no socket
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:|ftp:|//)""", html, re.I)
    assert not re.search(r"<script[^>]+src", html, re.I)
    assert not re.search(r"<link[^>]+href", html, re.I)
    assert "viewer.connect(" not in html
    assert "new MeshCat.Viewer(" in html


def test_playback_holds_every_mesh_and_one_animation_over_the_whole_run(
    panda_robot, panda_html
):
    log, path = panda_html
    commands = decoded_commands(path.read_text(encoding="utf-8"))
    objects = [c for c in commands if c["type"] == "set_object"]
    meshes = [
        c for c in objects if c["object"]["object"].get("type") == "_meshfile_object"
    ]
    n_mesh_files = sum(
        g.meshPath.endswith(".dae") for g in panda_robot.visual_model.geometryObjects
    )
    assert len(meshes) == n_mesh_files == 11  # link0..link7, hand, 2 fingers
    assert all("<COLLADA" in m["object"]["object"]["data"] for m in meshes)
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1 and commands[-1]["type"] == "set_animation"
    clips = {a["path"]: a["clip"] for a in animations[0]["animations"]}
    robot_clips = [p for p in clips if p.startswith("/meshcat/wbc/robot/")]
    assert len(robot_clips) == panda_robot.visual_model.ngeoms
    # 30 fps over 1.49 s: frames 0..44 plus the final sample at 44.7 frames
    duration = log.array("t")[-1] - log.array("t")[0]
    expected_frames = math.floor(duration * 30) + 1 + (duration * 30 % 1 > 1e-6)
    clip = clips["/meshcat/wbc/robot/base_body"]
    assert clip["fps"] == 30
    times = [k["time"] for k in clip["tracks"][0]["keys"]]
    assert len(times) == expected_frames
    assert times[-1] == pytest.approx(duration * 30, rel=1e-6)


def test_last_keyframe_is_forward_kinematics_of_the_last_configuration(
    panda_robot, panda_html
):
    log, path = panda_html
    commands = decoded_commands(path.read_text(encoding="utf-8"))
    clips = {a["path"]: a["clip"] for a in commands[-1]["animations"]}
    q_last = log.array("q")[-1]
    model = panda_robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_last)
    # independent truth: hand frame and a wheel frame from the model's frames
    for node, frame, offset in [
        ("panda_hand_0", "panda_hand", pin.SE3.Identity()),
        (
            "left_wheel_visual",
            "left_wheel",
            pin.SE3(pin.utils.rotate("y", math.pi / 2), np.zeros(3)),
        ),
    ]:
        tracks = {t["name"]: t for t in clips[f"/meshcat/wbc/robot/{node}"]["tracks"]}
        position = tracks[".position"]["keys"][-1]["value"]
        x, y, z, w = tracks[".quaternion"]["keys"][-1]["value"]
        expected = data.oMf[model.getFrameId(frame)] * offset
        np.testing.assert_allclose(position, expected.translation, atol=1e-6)
        np.testing.assert_allclose(
            pin.Quaternion(w, x, y, z).toRotationMatrix(), expected.rotation, atol=1e-6
        )


def test_targets_obstacles_and_force_arrows_come_from_the_log(panda_html):
    log, path = panda_html
    commands = decoded_commands(path.read_text(encoding="utf-8"))
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    geometry = {
        p: o["geometries"][0]["type"] for p, o in objects.items() if o.get("geometries")
    }
    assert geometry["/meshcat/wbc/targets/goal/shape"] == "SphereGeometry"
    assert geometry["/meshcat/wbc/obstacles/obstacle_0/shape"] == "BoxGeometry"
    assert geometry["/meshcat/wbc/obstacles/obstacle_1/shape"] == "CylinderGeometry"
    assert "/meshcat/wbc/forces/contact_force/shaft" in objects
    clips = {a["path"]: a["clip"] for a in commands[-1]["animations"]}
    goal = clips["/meshcat/wbc/targets/goal"]["tracks"][0]["keys"]
    np.testing.assert_allclose(
        goal[-1]["value"], log.array("target/goal")[-1], rtol=1e-6
    )
    tracks = {
        t["name"]: t["keys"]
        for t in clips["/meshcat/wbc/forces/contact_force"]["tracks"]
    }
    force, point = log.array("contact_force")[-1], log.array("contact_point")[-1]
    x, y, z, w = tracks[".quaternion"][-1]["value"]
    axis = pin.Quaternion(w, x, y, z).toRotationMatrix()[:, 2]
    np.testing.assert_allclose(axis, force / np.linalg.norm(force), atol=1e-6)
    assert tracks[".scale"][-1]["value"][2] == pytest.approx(
        0.01 * np.linalg.norm(force), rel=1e-6
    )
    np.testing.assert_allclose(tracks[".position"][-1]["value"], point, rtol=1e-6)
    assert tracks[".scale"][0]["value"][2] < 1e-5  # no force yet: a vanishing arrow


def test_frame_k_shows_the_last_sample_at_or_before_its_time():
    rng = np.random.default_rng(42)
    times = np.cumsum(rng.uniform(0.001, 0.05, 200))
    for fps in (7.0, 30.0, 60.0):
        samples, frames = MeshcatPlayer.frame_samples(times, fps)
        assert samples[-1] == len(times) - 1
        assert frames[-1] == pytest.approx((times[-1] - times[0]) * fps)
        for sample, frame in zip(samples[:-1], frames[:-1], strict=True):
            t = times[0] + frame / fps
            brute = max(i for i in range(len(times)) if times[i] <= t + 1e-9)
            assert sample == brute


def test_write_playback_html_starts_no_process(panda_robot, tmp_path):
    rng = np.random.default_rng(42)
    times, qs, _ = make_run(panda_robot, rng, steps=20)
    before = child_pids()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WbcWarning)
        path = write_playback_html(panda_robot, (times, qs), tmp_path / "a" / "b.html")
    assert path.exists()
    assert child_pids() - before == set()


def test_live_view_terminates_the_server_it_started(panda_robot):
    rng = np.random.default_rng(42)
    times, qs, _ = make_run(panda_robot, rng, steps=10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WbcWarning)
        with LiveView(panda_robot) as view:
            pid = view.server_pid
            assert pid is not None and process_alive(pid)
            view.update(
                qs[0],
                targets={"goal": [1.0, 0.0, 1.0]},
                forces={"push": ([1.0, 0.0, 1.0], [0.0, 0.0, -10.0])},
            )
            view.replay((times, qs), speed=np.inf)
    assert not process_alive(pid)


def test_obstacle_shapes_check_their_sizes_and_convert_coal_shapes():
    with pytest.raises(ValueError, match="kind"):
        ObstacleShape("cone", (1.0,))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="box needs 3"):
        ObstacleShape("box", (1.0, 2.0))
    with pytest.raises(ValueError, match="positive"):
        ObstacleShape("sphere", (-0.1,))
    assert ObstacleShape.from_coal(coal.Box(0.2, 0.4, 0.6)).size == pytest.approx(
        (0.2, 0.4, 0.6)
    )
    assert ObstacleShape.from_coal(coal.Cylinder(0.1, 0.8)).size == pytest.approx(
        (0.1, 0.8)
    )
    assert ObstacleShape.from_coal(coal.Sphere(0.3)).kind == "sphere"
    with pytest.raises(ValueError, match="Capsule"):
        ObstacleShape.from_coal(coal.Capsule(0.1, 0.5))
    with pytest.raises(ValueError, match="point"):
        ForceArrow(np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        ForceArrow(np.zeros(3), frame="tool")


def test_importing_wbc_visualization_loads_neither_meshcat_nor_matplotlib():
    code = (
        "import sys, wbc, wbc.visualization, wbc.visualization.plots\n"
        "heavy = ('meshcat', 'matplotlib')\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in heavy]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# ------------------------------------------------------------ figures
@pytest.fixture(scope="module")
def run_log(panda_robot) -> SimulationLog:
    return fake_log(panda_robot, np.random.default_rng(42))


def test_plot_run_writes_five_non_empty_pngs(panda_robot, run_log, tmp_path):
    import matplotlib.image

    paths = plot_run(run_log, panda_robot, tmp_path / "figs", prefix="demo_")
    assert [p.name for p in paths] == [
        "demo_task_errors.png",
        "demo_alpha_s.png",
        "demo_modes_constraints.png",
        "demo_motor_limits.png",
        "demo_platform_path.png",
    ]
    for path in paths:
        assert path.stat().st_size > 10_000
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 300 and image.shape[1] > 500
        assert image[..., :3].std() > 0.05  # something drawn, not a blank page


def test_normalised_motor_rate_curves_peak_at_max_rate_over_limit(panda_robot, run_log):
    rate = run_log.array("motor_rate")
    limit = panda_robot.motor_velocity_limit
    expected = np.max(np.abs(rate), axis=0) / limit  # (n_motors,)
    fig = motor_limit_figure(run_log, panda_robot)
    lines = fig.axes[0].get_lines()
    assert [line.get_label() for line in lines[: len(limit)]] == list(
        panda_robot.motor_names
    )
    plotted = np.array([np.max(line.get_ydata()) for line in lines[: len(limit)]])
    np.testing.assert_allclose(plotted, expected, rtol=1e-12)
    assert np.all(np.asarray(lines[len(limit)].get_ydata()) == 1.0)  # the limit line
    # the saturation curve is the worst of every rate and torque ratio
    torque_ratio = (
        np.abs(run_log.array("motor_torque")) / panda_robot.motor_torque_limit
    )
    worst = np.max(np.maximum(np.abs(rate) / limit, torque_ratio), axis=1)
    saturation_line = alpha_s_figure(run_log, panda_robot).axes[1].get_lines()[0]
    np.testing.assert_allclose(saturation_line.get_ydata(), worst, rtol=1e-12)


def test_motor_rates_are_rebuilt_from_q_and_u_when_not_logged(panda_robot, run_log):
    bare = SimulationLog()
    for q, u, t in zip(
        run_log.array("q"), run_log.array("u"), run_log.array("t"), strict=True
    ):
        bare.record(t=t, q=q, u=u)
    np.testing.assert_allclose(
        normalised_motor_rates(bare, panda_robot),
        np.abs(run_log.array("motor_rate")) / panda_robot.motor_velocity_limit,
        atol=1e-12,
    )
    assert normalised_motor_torques(bare, panda_robot) is None


def test_mode_bands_and_constraint_bars_cover_the_ticks_they_were_active(run_log):
    fig = mode_constraint_figure(run_log)
    ax_mode, ax_constraints = fig.axes
    t = run_log.array("t")
    bands = sorted((p.get_x(), p.get_x() + p.get_width()) for p in ax_mode.patches)
    switch = t[np.argmax(np.array(run_log.values("mode")) == "reach")]
    assert bands == [pytest.approx((0.0, switch)), pytest.approx((switch, t[-1] + DT))]
    active_ticks = sum(
        "motor_velocity" in a for a in run_log.values("active_constraints")
    )
    (bars,) = ax_constraints.collections
    widths = [np.ptp(path.vertices[:, 0]) for path in bars.get_paths()]
    assert sum(widths) == pytest.approx(active_ticks * DT)


def test_segments_split_runs_of_equal_values():
    assert segments(["a", "a", "b", "a"]) == [(0, 2, "a"), (2, 3, "b"), (3, 4, "a")]
    assert segments([]) == []


def test_plot_comparison_overlays_one_line_per_controller(panda_robot, tmp_path):
    logs = {
        name: fake_log(panda_robot, np.random.default_rng(seed))
        for seed, name in enumerate(["closed_form", "weighted_qp", "hierarchical_qp"])
    }
    paths = plot_comparison(logs, panda_robot, tmp_path)
    assert [p.name for p in paths] == [
        "comparison_tracking_error.png",
        "comparison_alpha_s.png",
        "comparison_platform_path.png",
    ]
    assert all(p.stat().st_size > 10_000 for p in paths)
    fig = comparison_error_figure(logs)
    for ax in fig.axes:  # one panel per task: ee, posture
        assert [line.get_label() for line in ax.get_lines()] == list(logs)
    final_x = [
        line.get_xdata()[-1]
        for line in comparison_path_figure(logs, panda_robot).axes[0].get_lines()[::2]
    ]
    expected = [
        panda_robot.platform_pose(log.array("q")[-1])[0] for log in logs.values()
    ]
    np.testing.assert_allclose(final_x, expected)
    with pytest.raises(ValueError, match="at least one"):
        plot_comparison({}, panda_robot, tmp_path)


# ------------------------------------------------------------ environments, types
def test_environment_obstacles_and_walls_are_drawn_where_they_are(
    panda_robot, tmp_path
):
    from wbc.simulation.environment import ContactSurface, Environment, Obstacle

    environment = Environment(
        obstacles=[
            Obstacle("pole", "cylinder", (0.05, 1.2), (1.0, -0.5, 0.6)),
            Obstacle("crate", "box", (0.4, 0.2, 0.3), (2.0, 0.5, 0.15), yaw=0.7),
        ],
        surfaces=[
            ContactSurface(
                "wall",
                point=(1.5, 0.0, 0.8),
                normal=(-1.0, 0.0, 0.0),
                frames=("panda_hand",),
            )
        ],
    )
    rng = np.random.default_rng(42)
    times, qs, _ = make_run(panda_robot, rng, steps=10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WbcWarning)
        path = write_playback_html(
            panda_robot, (times, qs), tmp_path / "env.html", environment=environment
        )
    commands = decoded_commands(path.read_text(encoding="utf-8"))
    transforms = {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }
    crate = environment.obstacles[1].placement().homogeneous
    np.testing.assert_allclose(
        transforms["/meshcat/wbc/obstacles/crate"], crate, atol=1e-6
    )
    wall = transforms["/meshcat/wbc/obstacles/wall"]
    np.testing.assert_allclose(wall[:3, 2], [-1.0, 0.0, 0.0], atol=1e-6)  # z = normal
    # the plate's front face (half a thickness along z) passes through the point
    front = wall[:3, 3] + 0.005 * wall[:3, 2]
    assert np.dot(front - [1.5, 0.0, 0.8], [-1.0, 0.0, 0.0]) == pytest.approx(
        0.0, abs=1e-6
    )
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert "/meshcat/wbc/obstacles/pole/shape" in objects
    log = fake_log(panda_robot, rng)
    figure = plot_run(log, panda_robot, tmp_path, environment=environment)[-1]
    assert figure.name == "platform_path.png" and figure.stat().st_size > 10_000


@pytest.mark.parametrize(
    "campion_type", [(3, 0), (2, 0), (2, 1), (1, 1), (1, 2)], ids=str
)
def test_wheels_are_animated_with_their_spin_and_steering_frames(
    campion_type, tmp_path
):
    from conftest import make_test_robot

    robot = make_test_robot(*campion_type)
    rng = np.random.default_rng(42)
    q, times, qs = robot.random_configuration(rng), [], []
    for k in range(25):
        times.append(k * 0.04)
        qs.append(q)
        u = rng.normal(0.0, 0.5, robot.nu)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * 0.04)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WbcWarning)
        path = write_playback_html(
            robot, (np.array(times), np.array(qs)), tmp_path / "w.html"
        )
    clips = {
        a["path"]: a["clip"]
        for a in decoded_commands(path.read_text())[-1]["animations"]
    }
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, qs[-1])
    axle = pin.SE3(
        pin.utils.rotate("y", math.pi / 2), np.zeros(3)
    )  # cylinder z -> axle x
    for wheel in robot.platform.wheels:
        tracks = {
            t["name"]: t["keys"]
            for t in clips[f"/meshcat/wbc/robot/{wheel.name}_wheel_visual"]["tracks"]
        }
        expected = data.oMf[robot.model.getFrameId(f"{wheel.name}_wheel")] * axle
        np.testing.assert_allclose(
            tracks[".position"][-1]["value"], expected.translation, atol=1e-6
        )
        x, y, z, w = tracks[".quaternion"][-1]["value"]
        np.testing.assert_allclose(
            pin.Quaternion(w, x, y, z).toRotationMatrix(), expected.rotation, atol=1e-6
        )


def test_follow_camera_shifts_the_scene_by_the_platform_position(panda_robot, tmp_path):
    rng = np.random.default_rng(42)
    times, qs, _ = make_run(panda_robot, rng, steps=40)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WbcWarning)
        follow = write_playback_html(
            panda_robot, (times, qs), tmp_path / "f.html", camera="follow", fps=10
        )
        overview = write_playback_html(
            panda_robot, (times, qs), tmp_path / "o.html", camera="overview"
        )
        with pytest.raises(ValueError, match="camera"):
            write_playback_html(
                panda_robot, (times, qs), tmp_path / "x.html", camera="top"
            )
    clips = {
        a["path"]: a["clip"]
        for a in decoded_commands(follow.read_text())[-1]["animations"]
    }
    samples, _ = MeshcatPlayer.frame_samples(times, 10)
    for node in ("/meshcat/wbc", "/Grid", "/Axes"):
        keys = clips[node]["tracks"][0]["keys"]
        shift = np.array([k["value"] for k in keys])
        xy = np.array([panda_robot.platform_pose(qs[i])[:2] for i in samples])
        np.testing.assert_allclose(shift[:, :2], -xy, atol=1e-6)
        assert np.ptp(shift[:, 2]) == 0.0 and shift[0, 2] < 0.0  # aim above the ground
    overview_clips = decoded_commands(overview.read_text())[-1]["animations"]
    assert "/meshcat/wbc" not in {a["path"] for a in overview_clips}
