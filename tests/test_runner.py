"""The episode loop: logs, blending, fault tolerance, saturation, adaptation."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import arm_home, make_test_robot

from wbc.controllers import ClosedFormController, Command, Controller, Status
from wbc.exceptions import ControllerDefinitionError, ModelDefinitionError
from wbc.mission import ElapsedTime, Mission, Mode, TrajectoryAdaptation, Transition
from wbc.model import RobotState
from wbc.scenarios.hooks import TrajectoryFollower
from wbc.simulation.environment import ContactSurface, Environment
from wbc.simulation.runner import Episode, run_episode
from wbc.tasks import FrameTask, JointLimitPotential
from wbc.trajectories import MinimumJerkTrajectory

DT = 0.01  # [s]


class ValueTask:
    """A stand-in task: the fake controller commands u = value * ones."""

    error_unit = ""

    def __init__(self, name: str, value: float) -> None:
        self.name, self.value = name, value
        self.weight, self.priority = 1.0, 0

    def compute_error(self, state: object) -> np.ndarray:
        return np.zeros(1)


class ValueController(Controller):
    """Returns u = sum of the tasks' values, and a fixed alpha_s."""

    def __init__(self, alpha_s: float = 1.0) -> None:
        super().__init__("velocity")
        self.alpha_s = alpha_s

    def _compute(self, state, tasks, constraints, dt):  # type: ignore[no-untyped-def]
        value = sum(getattr(t, "value", 0.0) for t in tasks)
        u = np.full(state.robot.nu, value)
        return Command(u=u), Status(ok=True, alpha_s=self.alpha_s)


class RaisingController(Controller):
    """compute_command itself raises (a broken user controller)."""

    def compute_command(self, state, tasks, constraints, dt):  # type: ignore[no-untyped-def]
        raise RuntimeError("solver exploded")

    def _compute(self, state, tasks, constraints, dt):  # type: ignore[no-untyped-def]
        raise AssertionError("not called")


class ConstantController(Controller):
    """Returns a fixed reduced velocity u."""

    def __init__(self, u: np.ndarray) -> None:
        super().__init__("velocity")
        self.u = u

    def _compute(self, state, tasks, constraints, dt):  # type: ignore[no-untyped-def]
        return Command(u=self.u.copy()), Status(ok=True)


def two_mode_episode(blend_time: float = 0.1, switch_at: float = 0.2) -> Episode:
    robot = make_test_robot(3, 0)
    a, b = ValueTask("a", 1.0), ValueTask("b", 3.0)
    mission = Mission(
        [Mode("first", [a]), Mode("second", [b]), Mode("end")],
        [
            Transition("first", "second", when=ElapsedTime(switch_at)),
            Transition("second", "end", when=ElapsedTime(10.0)),
        ],
        initial="first",
        blend_time=blend_time,
    )
    return Episode(robot=robot, q0=arm_home(robot), mission=mission)


def test_log_has_every_standard_key_on_every_tick():
    robot = make_test_robot(3, 0)
    q0 = arm_home(robot)
    state = RobotState(robot, q0, np.zeros(robot.nu))
    ee = FrameTask(robot, "ee", target=state.frame_placement("ee"), name="ee")
    potential = JointLimitPotential(robot, priority=1)
    mission = Mission(
        [Mode("hold", [ee, potential]), Mode("rest", [ee])],
        [Transition("hold", "rest", when=ElapsedTime(0.2))],
        initial="hold",
        blend_time=0.1,
    )
    episode = Episode(robot=robot, q0=q0, mission=mission, tracked_tasks=("ee",))
    log = run_episode(episode, ClosedFormController(), dt=DT, duration=1.0)
    keys = [
        "t", "q", "u", "command", "motor_command", "motor_rate", "alpha_s", "ok",
        "solve_time", "message", "mode", "beta", "active_constraints",
        "tracking_error", "rate", "min_obstacle_distance", "task_error/ee",
    ]  # fmt: skip
    for key in keys:
        assert len(log.values(key)) == len(log), key
    assert "task_error/joint_limit_potential" not in log  # potentials are not tasks
    assert "motor_torque" not in log  # velocity level
    assert log.array("motor_rate").shape == (len(log), robot.n_motors)
    # the run stops once the terminal mode is reached and its blend is over
    assert log.metadata["completed"] and log.metadata["final_mode"] == "rest"
    assert math.isclose(log.metadata["completion_time"], 0.2, abs_tol=1e-9)
    # ticks at 0, 10, ..., 300 ms: the last one has the blend complete
    assert len(log) == 31 and log.array("t")[-1] == pytest.approx(0.3)
    assert log.array("beta")[-1] == pytest.approx(1.0)
    assert [e[:3] for e in log.events] == [(pytest.approx(0.2), "hold", "rest")]
    modes = log.values("mode")
    t = log.array("t")
    assert set(np.asarray(modes)[t < 0.2 - 1e-9]) == {"hold"}
    assert set(np.asarray(modes)[t >= 0.2 - 1e-9]) == {"rest"}


def test_blended_command_is_the_beta_squared_mix_of_the_two_modes():
    blend, switch = 0.1, 0.2
    log = run_episode(
        two_mode_episode(blend, switch), ValueController, dt=DT, duration=0.5
    )
    t = log.array("t")
    beta = np.clip((t - switch) / blend, 0.0, 1.0)
    expected = beta**2 * 3.0 + (1.0 - beta**2) * 1.0
    np.testing.assert_allclose(log.array("command")[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(log.array("beta"), np.where(t < switch, 1.0, beta))


def test_a_raising_controller_gives_a_zero_command_and_a_failed_status():
    episode = two_mode_episode()
    log = run_episode(episode, RaisingController(), dt=DT, duration=0.3)
    assert len(log) == 30
    assert not np.any(log.array("ok"))
    assert np.all(log.array("command") == 0.0)
    assert all("solver exploded" in m for m in log.values("message"))
    assert np.all(log.array("alpha_s") == 0.0)


def test_a_diverging_simulation_ends_the_run_and_is_flagged():
    robot = make_test_robot(3, 0)
    episode = two_mode_episode()
    zero = np.zeros(robot.nu)

    class HugeTorque(Controller):
        def __init__(self) -> None:
            super().__init__("torque")

        def _compute(self, state, tasks, constraints, dt):  # type: ignore[no-untyped-def]
            torque = np.full(robot.n_motors, 1e150)
            return Command(u=zero, level="torque", u_dot=zero, torque=torque), Status(
                ok=True
            )

    log = run_episode(episode, HugeTorque, level="torque", dt=0.002, duration=1.0)
    assert log.metadata["diverged"]
    assert not log.metadata["completed"]
    assert 0 < len(log) < 500


def test_actuator_saturation_scales_the_command_into_the_limits():
    robot = make_test_robot(3, 0)
    episode = two_mode_episode()
    episode.actuator_saturation = True
    state = RobotState(robot, episode.q0, np.zeros(robot.nu))
    u = np.linalg.lstsq(state.motor_rate_map, 5.0 * robot.motor_velocity_limit)[0]
    log = run_episode(episode, ConstantController(u), dt=DT, duration=0.2)
    asked = log.array("motor_command") / robot.motor_velocity_limit
    ran = log.array("motor_rate") / robot.motor_velocity_limit
    assert np.max(np.abs(asked)) > 4.0  # the controller asked for too much
    np.testing.assert_allclose(np.max(np.abs(ran), axis=1), 1.0, rtol=1e-9)
    cosine = np.sum(asked * ran, axis=1) / (
        np.linalg.norm(asked, axis=1) * np.linalg.norm(ran, axis=1)
    )
    np.testing.assert_allclose(cosine, 1.0, atol=1e-12)  # direction kept


def test_low_alpha_s_slows_the_trajectory_clock_down():
    robot = make_test_robot(3, 0)
    q0 = arm_home(robot)
    state = RobotState(robot, q0, np.zeros(robot.nu))
    start = pin.SE3(state.frame_placement("ee"))
    end = pin.SE3(start.rotation, start.translation + np.array([0.5, 0.0, 0.0]))
    ee = FrameTask(robot, "ee", name="ee")
    adaptation = TrajectoryAdaptation(
        threshold=0.3, min_rate=0.2, slow_down_time=0.05, measure_time_constant=0.0
    )
    follower = TrajectoryFollower(
        ee, MinimumJerkTrajectory(start, end, 2.0), adaptation=adaptation
    )
    mission = Mission(
        [Mode("go", [ee]), Mode("end")],
        [Transition("go", "end", when=ElapsedTime(5.0))],
        initial="go",
    )
    episode = Episode(
        robot=robot, q0=q0, mission=mission, hook=follower, adaptation=adaptation
    )
    log = run_episode(
        episode, lambda: ValueController(alpha_s=0.0), dt=DT, duration=1.0
    )
    rate = log.array("rate")
    assert rate[0] < 1.0 and rate[-1] == pytest.approx(0.2, abs=1e-3)
    assert np.all(np.diff(rate) <= 1e-12)  # slowing down only
    # the clock advanced by the sum of rate * dt (the last tick's advance included)
    assert follower.clock is not None
    assert follower.clock.s == pytest.approx(float(np.sum(rate) * DT), rel=1e-9)


def test_progress_is_reported_up_to_the_time_reached():
    calls: list[tuple[float, float]] = []
    log = run_episode(
        two_mode_episode(),
        ValueController,
        dt=DT,
        duration=0.5,
        progress=lambda t, end: calls.append((t, end)),
    )
    assert 10 <= len(calls) <= 110
    assert calls[0] == (0.0, 0.5)
    assert calls[-1] == (pytest.approx(len(log) * DT), pytest.approx(len(log) * DT))


def test_velocity_level_contact_force_is_the_spring_law():
    robot = make_test_robot(3, 0)
    q0 = arm_home(robot)
    p = RobotState(robot, q0, np.zeros(robot.nu)).frame_placement("ee").translation
    depth = 0.01  # [m] the gripper is 1 cm inside the wall
    wall = ContactSurface(
        "wall",
        point=p + np.array([-depth, 0.0, 0.0]),
        normal=[-1.0, 0.0, 0.0],
        frames=("ee",),
        stiffness=2000.0,
    )
    episode = two_mode_episode()
    episode.environment = Environment(surfaces=(wall,))
    log = run_episode(
        episode, ConstantController(np.zeros(robot.nu)), dt=DT, duration=0.1
    )
    # the robot pushes the wall along +x with k * depth
    np.testing.assert_allclose(
        log.array("contact_force"), np.tile([2000.0 * depth, 0, 0], (len(log), 1))
    )
    np.testing.assert_allclose(log.array("contact_point"), np.tile(p, (len(log), 1)))


def test_tracking_error_is_the_position_error_of_the_tracked_task():
    robot = make_test_robot(3, 0)
    q0 = arm_home(robot)
    pose = RobotState(robot, q0, np.zeros(robot.nu)).frame_placement("ee")
    target = pin.SE3(
        pose.rotation @ pin.exp3(np.array([0.0, 0.0, 0.4])),
        pose.translation + np.array([0.03, -0.04, 0.0]),
    )
    ee = FrameTask(robot, "ee", target=target, name="ee")
    mission = Mission(
        [Mode("hold", [ee]), Mode("end")],
        [Transition("hold", "end", when=ElapsedTime(1.0))],
        initial="hold",
    )
    episode = Episode(robot=robot, q0=q0, mission=mission, tracked_tasks=("ee",))
    log = run_episode(
        episode, ConstantController(np.zeros(robot.nu)), dt=DT, duration=0.05
    )
    np.testing.assert_allclose(log.array("tracking_error"), 0.05, rtol=1e-9)
    full = log.array("task_error/ee")  # pose error norm includes the rotation
    assert np.all(full > 0.05 + 0.3)


def test_torque_level_runs_the_dynamic_simulator_and_logs_torques():
    robot = make_test_robot(3, 0)
    episode = two_mode_episode()
    zero = np.zeros(robot.nu)

    class ZeroTorque(Controller):
        def __init__(self) -> None:
            super().__init__("torque")

        def _compute(self, state, tasks, constraints, dt):  # type: ignore[no-untyped-def]
            torque = np.zeros(robot.n_motors)
            return Command(u=zero, level="torque", u_dot=zero, torque=torque), Status(
                ok=True
            )

    log = run_episode(episode, ZeroTorque, level="torque", dt=0.002, duration=0.1)
    assert log.array("motor_torque").shape == (len(log), robot.n_motors)
    q = log.array("q")
    assert not np.allclose(q[0], q[-1])  # the unpowered arm falls


def test_bad_level_or_period_is_refused_before_running():
    episode = two_mode_episode()
    with pytest.raises(ControllerDefinitionError, match="level"):
        run_episode(episode, ValueController, level="force", dt=DT)  # type: ignore[arg-type]
    with pytest.raises(ModelDefinitionError, match="dt"):
        run_episode(episode, ValueController, dt=0.0)
