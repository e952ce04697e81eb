r"""The episode loop: one mission, one controller, one simulator, one log.

Each control tick of length :math:`\Delta t` runs, in this order:

1. read the simulated state (q, u) and the measured contact force;
2. build the :class:`~wbc.mission.MissionContext` (time, state, force, the
   smallest obstacle distance in ``extras``) and step the mission (its
   transitions fire here and are logged with their reason);
3. let the scenario's :class:`EpisodeHook` set the task targets (from
   trajectories whose clocks the :class:`~wbc.mission.TrajectoryAdaptation`
   slows down);
4. compute the command of every mode still weighted and blend them,
   :math:`c = \sum_k w_k c(\text{mode}_k)` with the :math:`\beta^2` weights
   of paper §IV.C (:meth:`~wbc.mission.MissionOutput.blend_commands`), so the
   command stays continuous across a switch whatever the controller;
5. feed the controller's margin :math:`\alpha_s` to the adaptation, advance
   the trajectory clocks (hook), record the tick, and step the simulator
   (:math:`\dot q = S(q)u` at velocity level, the reduced dynamics eq. (25)
   with contacts at torque level).

The loop never raises on controller trouble: a controller that fails returns
its safe command (and ``ok=False``), an exception escaping it is turned into a
zero command, and a simulation that diverges (non-finite state) ends the run
early with ``metadata["diverged"] = True``.

Log keys, per tick (see :class:`~wbc.simulation.log.SimulationLog`): ``t``,
``q``, ``u``, ``command`` (u [rad/s, m/s] at velocity level, Γ [N·m, N] at
torque level, as the controller asked), ``motor_command`` (the motors'
share of it: :math:`M(q)u` or Γ), ``motor_rate`` (the rates the motors ran
at), ``motor_torque`` (torque level: the torques applied), ``alpha_s``, ``ok``,
``solve_time`` [s], ``message``, ``mode``, ``beta``, ``active_constraints``,
``task_error/<name>`` (error norm of each non-potential task while weighted,
NaN otherwise), ``tracking_error`` [m] (position error of the active mode's
tracked task), ``rate`` (trajectory speed ratio), ``contact_force`` (3,) [N] and
``contact_point`` (3,) [m] (when the environment has contact surfaces),
``min_obstacle_distance`` [m] (NaN without
obstacles), ``target/<name>`` (3,) [m].
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from wbc.constraints.constraint import Constraint
from wbc.controllers.command import LEVELS, Level, Status
from wbc.controllers.controller import Controller
from wbc.exceptions import ControllerDefinitionError, ModelDefinitionError
from wbc.mission.adaptation import TrajectoryAdaptation
from wbc.mission.context import MissionContext
from wbc.mission.mission import Mission, MissionOutput
from wbc.mission.mode import Mode
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.simulation.dynamic_simulator import DynamicSimulator
from wbc.simulation.environment import Environment
from wbc.simulation.kinematic_simulator import KinematicSimulator
from wbc.simulation.log import SimulationLog
from wbc.tasks.obstacle import DistanceModel
from wbc.tasks.potential import Potential

logger = logging.getLogger(__name__)

ProgressCallback = Callable[[float, float], None]  # (t [s], t_end [s])
ControllerSource = Controller | Callable[[], Controller]
LIVE_RATE = 25.0  # [1/s] of simulated time: live-view updates
PROGRESS_STEPS = 100  # progress callbacks per run


@dataclass(frozen=True)
class Tick:
    """What a hook sees at one control tick.

    Attributes:
        t: Time [s].
        dt: Control period [s].
        state: The measured robot state.
        output: The mission's output for this tick (mode, weights, event).
        measured_force: Force the robot applies on the environment [N], (3,).
    """

    t: float
    dt: float
    state: RobotState
    output: MissionOutput
    measured_force: np.ndarray


class EpisodeHook:
    """Scenario code run each tick around the controller (default: nothing).

    Subclass it to move targets along trajectories, switch references on mode
    entry, or draw extra targets. The runner calls :meth:`reset` once, then per
    tick :meth:`before_control` (set the task targets), and
    :meth:`after_control` (advance the trajectory clocks) after the
    adaptation has set their rate.
    """

    def reset(self, state: RobotState) -> None:  # noqa: B027 (optional hook)
        """Called once with the initial state."""

    def before_control(self, tick: Tick) -> None:  # noqa: B027 (optional hook)
        """Set the task targets for this tick."""

    def after_control(self, tick: Tick, status: Status) -> None:  # noqa: B027
        """Advance clocks once the command is known."""

    def targets(self) -> Mapping[str, np.ndarray]:
        """Points to log as ``target/<name>`` [m], (3,) each; same keys every tick."""
        return {}

    def extras(self) -> Mapping[str, Any]:
        """Other values to log this tick, by key; same keys every tick."""
        return {}

    def finish(self, log: SimulationLog) -> None:  # noqa: B027 (optional hook)
        """Called once at the end of the run with its log."""


@dataclass
class Episode:
    r"""Everything one run needs, except the controller.

    Attributes:
        robot: The robot (the controller's model and the simulated plant).
        q0: Initial configuration, shape (nq,).
        mission: The mission (reset at the start of the run).
        environment: Obstacles and contact surfaces.
        hook: Per-tick scenario code (targets from trajectories).
        adaptation: Trajectory adaptation fed with :math:`\alpha_s`, or None.
        tracked_tasks: Names of the tasks whose position error is the
            tracking error (the first one present in the active mode counts).
        success_modes: Terminal modes that mean the mission was completed;
            empty: any terminal mode.
        contact_frame: Robot frame whose contact force is drawn, or None.
        actuator_saturation: The simulated motors cannot exceed their rated
            limits: at velocity level the command is scaled down uniformly,
            :math:`u \leftarrow u / \max(1, \max_i |M_i u| / \dot q_{max,i})`
            (its direction kept), at torque level each torque is clipped to
            :math:`\pm\Gamma_{max,i}`. The log's ``command`` and
            ``motor_command`` keep what the controller asked for.
        distances: Robot bodies against the obstacles, for
            ``min_obstacle_distance``; None: no obstacle.
        metadata: Copied into the log's metadata.
    """

    robot: MobileManipulator
    q0: npt.ArrayLike
    mission: Mission
    environment: Environment = field(default_factory=Environment)
    hook: EpisodeHook = field(default_factory=EpisodeHook)
    adaptation: TrajectoryAdaptation | None = None
    tracked_tasks: tuple[str, ...] = ()
    success_modes: tuple[str, ...] = ()
    contact_frame: str | None = None
    actuator_saturation: bool = False
    distances: DistanceModel | None = None
    metadata: dict[str, Any] = field(default_factory=dict)


class _Controllers:
    """One controller per mode (QP warm starts stay with their task set)."""

    def __init__(self, source: ControllerSource) -> None:
        self._shared = source if isinstance(source, Controller) else None
        self._factory = None if isinstance(source, Controller) else source
        self._by_mode: dict[str, Controller] = {}

    def __call__(self, mode: Mode) -> Controller:
        if self._shared is not None:
            return self._shared
        if mode.name not in self._by_mode:
            assert self._factory is not None
            self._by_mode[mode.name] = self._factory()
        return self._by_mode[mode.name]

    def any(self) -> Controller | None:
        if self._shared is not None:
            return self._shared
        return next(iter(self._by_mode.values()), None)


def _merge_statuses(parts: Sequence[tuple[Status, float]]) -> Status:
    r"""One status for a blended tick: :math:`\alpha_s = \sum_k w_k \alpha_{s,k}`."""
    if len(parts) == 1:
        return parts[0][0]
    total = sum(w for _, w in parts) or 1.0
    active: dict[str, None] = {}
    residuals: dict[str, float] = {}
    for status, _ in parts:
        active.update(dict.fromkeys(status.active_constraints))
        residuals.update(status.task_residuals)
    return Status(
        ok=all(s.ok for s, _ in parts),
        message="; ".join(s.message for s, _ in parts if s.message),
        alpha_s=float(sum(s.alpha_s * w for s, w in parts) / total),
        active_constraints=tuple(active),
        task_residuals=residuals,
        solve_time=float(sum(s.solve_time for s, _ in parts)),
        relaxed=tuple(dict.fromkeys(r for s, _ in parts for r in s.relaxed)),
    )


def _tracking_error(state: RobotState, mode: Mode, tracked: Sequence[str]) -> float:
    """Position error [m] of the first tracked task of ``mode`` (NaN if none)."""
    for task in mode.tasks:
        if task.name in tracked:
            full = getattr(task, "compute_full_error", None)
            error = full(state)[:3] if callable(full) else task.compute_error(state)
            return float(np.linalg.norm(error))
    return math.nan


def _kinematic_contact_force(
    environment: Environment, state: RobotState
) -> tuple[np.ndarray, np.ndarray | None]:
    """Velocity level: the force the surfaces' springs would measure [N], and a point.

    The kinematic simulator has no contact dynamics; the spring–damper law of
    each :class:`~wbc.simulation.environment.ContactSurface` evaluated at the
    frame's position and velocity is what a wrist sensor would read against a
    compliant surface that the motion does not feel.
    """
    total = np.zeros(3)
    point = None
    for surface in environment.surfaces:
        for frame in surface.frames:
            p = state.frame_placement(frame).translation
            v = state.frame_velocity(frame)[:3]
            total -= surface.force_on_robot(p, v)
            point = p
    return total, point


def run_episode(
    episode: Episode,
    controller: ControllerSource,
    level: Level = "velocity",
    dt: float = 0.01,
    duration: float = 10.0,
    substeps: int = 1,
    progress: ProgressCallback | None = None,
    live: Any = None,
    linger: float | None = None,
) -> SimulationLog:
    """Run one episode and return its log (never raises on controller trouble).

    Args:
        episode: Robot, mission, environment, hook.
        controller: A controller used for every mode, or a zero-argument
            factory called once per mode (keeps QP warm starts per task set).
        level: ``"velocity"`` (kinematic simulator, command u) or
            ``"torque"`` (dynamic simulator, command Γ).
        dt: Control period [s].
        duration: Longest simulated time [s].
        substeps: Simulator steps per control period (torque level).
        progress: Called as ``progress(t, t_end)`` about 100 times, and
            once at the end as ``progress(t, t)`` with the time reached.
        live: An object with ``update(q, targets=...)`` (a
            :class:`~wbc.visualization.LiveView`), updated at 25 Hz of
            simulated time.
        linger: Time simulated after the mission finishes [s] (default: the
            mission's blend time, so the last switch completes).

    Returns:
        The log; ``log.metadata`` holds ``completed``, ``completion_time``
        [s], ``final_mode``, ``diverged``, ``ticks``, ``wall_time`` [s], the
        level, dt and the controller.

    Raises:
        ControllerDefinitionError: for an unknown level (before running).
        ModelDefinitionError: for a non-positive dt or duration.
    """
    if level not in LEVELS:
        raise ControllerDefinitionError(f"level must be one of {LEVELS}, got {level!r}")
    if not (math.isfinite(dt) and dt > 0.0):
        raise ModelDefinitionError(f"dt must be finite and > 0 [s], got {dt!r}")
    if not (math.isfinite(duration) and duration > 0.0):
        raise ModelDefinitionError(f"duration must be > 0 [s], got {duration!r}")
    robot, mission = episode.robot, episode.mission
    environment = episode.environment
    sim: KinematicSimulator | DynamicSimulator
    if level == "velocity":
        sim = KinematicSimulator(robot, episode.q0, dt=dt)
    else:
        sim = DynamicSimulator(
            robot, episode.q0, dt=dt, environment=environment, substeps=substeps
        )
    controllers = _Controllers(controller)
    mission.reset()
    if episode.adaptation is not None:
        episode.adaptation.reset()
    hook = episode.hook
    hook.reset(sim.state())
    linger = mission.blend_time if linger is None else max(float(linger), 0.0)

    tasks = list(
        {
            id(task): task
            for mode in mission.modes.values()
            for task in mode.tasks
            if not isinstance(task, Potential)
        }.values()
    )
    force_tasks: list[Any] = [
        task
        for mode in mission.modes.values()
        for task in mode.tasks
        if callable(getattr(task, "set_measured_force", None))
        and getattr(task, "surface_point", None) is None
    ]
    has_contact = bool(environment.surfaces) or episode.contact_frame is not None
    log = SimulationLog(robot_name=robot.name, dt=dt)
    log.metadata.update(episode.metadata)
    controller_label = repr(controller) if isinstance(controller, Controller) else ""
    n_ticks = int(math.ceil(duration / dt - 1e-9))
    progress_every = max(1, n_ticks // PROGRESS_STEPS)
    live_every = max(1, int(round(1.0 / (LIVE_RATE * dt))))
    finished_at: float | None = None
    diverged = False
    start_wall = time.perf_counter()
    k = 0
    for k in range(n_ticks):
        t = k * dt
        state = sim.state()
        if not (np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.u))):
            diverged = True
            logger.warning("simulation diverged at t = %.3f s; run stopped", t)
            break
        if level == "velocity":
            force, point = _kinematic_contact_force(environment, state)
        else:
            force, point = sim.measured_force(), None
        if episode.contact_frame is not None:
            point = state.frame_placement(episode.contact_frame).translation
        for task in force_tasks:
            if callable(getattr(task, "set_measured_wrench", None)):
                task.set_measured_wrench(force)
            else:
                task.set_measured_force(float(force @ task.normal))
        distance = math.nan
        if episode.distances is not None:
            pairs = episode.distances.compute(state)
            distance = min((p.distance for p in pairs), default=math.nan)
        context = MissionContext(
            t=t,
            state=state,
            measured_force=force,
            extras={"min_obstacle_distance": distance},
        )
        output = mission.step(context)
        tick = Tick(t, dt, state, output, force)
        hook.before_control(tick)
        constraints: list[Constraint] = list(output.constraints)
        parts: list[tuple[Status, float]] = []

        def compute(
            mode: Mode,
            state: RobotState = state,
            constraints: list[Constraint] = constraints,
            parts: list[tuple[Status, float]] = parts,
            output: MissionOutput = output,
        ) -> np.ndarray:
            weight = dict((m.name, w) for m, w in output.components)[mode.name]
            ctrl = controllers(mode)
            try:
                command, status = ctrl.compute_command(
                    state,
                    list(mode.tasks),  # type: ignore[arg-type]
                    constraints,
                    dt,
                )
            except Exception as exc:  # noqa: BLE001 - the loop never raises
                logger.warning("controller raised: %s", exc, exc_info=True)
                parts.append((Status(ok=False, message=str(exc), alpha_s=0.0), weight))
                return np.zeros(robot.nu + (robot.n_motors if level == "torque" else 0))
            parts.append((status, weight))
            if level == "velocity":
                return np.asarray(command.u, dtype=float)
            torque = (
                command.torque
                if command.torque is not None
                else np.zeros(robot.n_motors)
            )
            return np.concatenate([command.u, torque])

        blended = output.blend_commands(compute)
        status = _merge_statuses(parts)
        if not controller_label and controllers.any() is not None:
            controller_label = repr(controllers.any())
        if episode.adaptation is not None:
            episode.adaptation.update(status.alpha_s, dt)
        hook.after_control(tick, status)

        M = state.motor_rate_map  # (n_motors, nu)
        if level == "velocity":
            command_vector = blended
            motor_command = M @ blended
            applied = blended
            if episode.actuator_saturation:
                usage = np.max(np.abs(motor_command) / robot.motor_velocity_limit)
                if np.isfinite(usage) and usage > 1.0:
                    applied = blended / usage
            motor_rate = M @ applied
        else:
            command_vector = blended[robot.nu :]
            motor_command = command_vector
            applied = command_vector
            if episode.actuator_saturation:
                limit = robot.motor_torque_limit
                applied = np.clip(command_vector, -limit, limit)
            motor_rate = state.motor_rates
        row: dict[str, Any] = {
            "t": t,
            "q": state.q,
            "u": state.u,
            "command": command_vector,
            "motor_command": motor_command,
            "motor_rate": motor_rate,
            "alpha_s": float(status.alpha_s),
            "ok": bool(status.ok),
            "solve_time": float(status.solve_time),
            "message": status.message,
            "mode": output.mode_name,
            "beta": float(output.beta),
            "active_constraints": tuple(status.active_constraints),
            "tracking_error": _tracking_error(
                state, output.mode, episode.tracked_tasks
            ),
            "rate": (
                1.0 if episode.adaptation is None else float(episode.adaptation.rate)
            ),
            "min_obstacle_distance": distance,
        }
        if has_contact:
            row["contact_force"] = force
        if level == "torque":
            row["motor_torque"] = applied
        if has_contact:
            row["contact_point"] = (
                np.asarray(point, dtype=float) if point is not None else np.zeros(3)
            )
        weighted = {id(wt.task) for wt in output.tasks if wt.weight > 0.0}
        for task in tasks:
            row[f"task_error/{task.name}"] = (
                float(np.linalg.norm(task.compute_error(state)))
                if id(task) in weighted
                else math.nan
            )
        for name, position in hook.targets().items():
            row[f"target/{name}"] = np.asarray(position, dtype=float)
        row.update(hook.extras())
        log.record(**row)

        if live is not None and k % live_every == 0:
            try:
                live.update(state.q, targets=dict(hook.targets()))
            except Exception as exc:  # noqa: BLE001 - a closed window ends the view
                logger.warning("live view stopped: %s", exc)
                live = None
        if progress is not None and k % progress_every == 0:
            progress(t, duration)
        if level == "velocity":
            sim.step(applied)
        else:
            sim.step(applied)
        if output.finished and finished_at is None:
            finished_at = t
        if finished_at is not None and t - finished_at >= linger - 1e-12:
            break
    if progress is not None:  # the run is over: full bar at the time reached
        t_last = min((k + 1) * dt, duration)
        progress(t_last, t_last)

    log.events = [tuple(event) for event in mission.events]  # type: ignore[misc]
    success = set(episode.success_modes)
    final_mode = mission.mode.name
    completed = (
        mission.finished and not diverged and (not success or final_mode in success)
    )
    completion_time = math.nan
    if completed and mission.events:
        completion_time = float(mission.events[-1].t)
    log.metadata.update(
        level=level,
        dt=dt,
        duration=duration,
        controller=controller_label,
        completed=bool(completed),
        completion_time=completion_time,
        final_mode=final_mode,
        diverged=diverged,
        ticks=len(log),
        wall_time=time.perf_counter() - start_wall,
        tracked_tasks=list(episode.tracked_tasks),
    )
    if episode.contact_frame is not None:
        log.metadata.setdefault("contact_frame", episode.contact_frame)
    hook.finish(log)
    return log
