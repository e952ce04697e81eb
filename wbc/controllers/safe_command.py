r"""The command a controller returns when it cannot solve its problem.

Velocity level: brake. The previous command is scaled down,
:math:`u = s\,u_{prev}`, as fast as the motor acceleration limits allow
(if a :class:`~wbc.constraints.MotorAccelerationLimit` is given; otherwise
:math:`s = 0`), and further until every motor is within its velocity limit.
With a non-finite state the command is zero.

Torque level: brake and compensate gravity,
:math:`\Gamma = \bar M^\star(\bar A\dot u_b + \bar n)` with
:math:`\dot u_b = -u/T_b`, clipped to the torque limits; zero if the state is
not finite.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.constraints.constraint import Constraint
from wbc.constraints.motor_acceleration_limit import MotorAccelerationLimit
from wbc.constraints.motor_torque_limit import MotorTorqueLimit
from wbc.constraints.motor_velocity_limit import MotorVelocityLimit
from wbc.controllers.command import Command, Level, Status
from wbc.controllers.formulation import weighted_inverse
from wbc.model.dynamics import reduced_dynamics
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState

BRAKING_TIME = 0.2  # [s] T_b of the torque-level braking acceleration


def _limit(
    constraints: Sequence[Constraint], kind: type, attr: str
) -> np.ndarray | None:
    values = [getattr(c, attr) for c in constraints if isinstance(c, kind)]
    return np.min(values, axis=0) if values else None


def velocity_limits(
    robot: MobileManipulator, constraints: Sequence[Constraint], default: bool = True
) -> np.ndarray:
    """The tightest MotorVelocityLimit's rates, else the robot's (or inf)."""
    found = _limit(constraints, MotorVelocityLimit, "rate_max")
    if found is None:
        return (
            robot.motor_velocity_limit if default else np.full(robot.n_motors, np.inf)
        )
    return found


def torque_limits(
    robot: MobileManipulator, constraints: Sequence[Constraint], default: bool = True
) -> np.ndarray:
    """The tightest MotorTorqueLimit's torques, else the robot's (or inf)."""
    found = _limit(constraints, MotorTorqueLimit, "torque_max")
    if found is None:
        return robot.motor_torque_limit if default else np.full(robot.n_motors, np.inf)
    return found


def _tick_length(dt: object) -> float:
    """``dt`` [s] as a float, 0 if it is not a finite positive number."""
    try:
        tick = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return 0.0
    return tick if np.isfinite(tick) and tick > 0.0 else 0.0


def safe_command(
    robot: MobileManipulator,
    state: RobotState | None,
    constraints: Sequence[Constraint],
    level: Level,
    dt: float,
    message: str,
) -> tuple[Command, Status]:
    """A braking command within the motor limits, and a status with ok=False."""
    dt = _tick_length(dt)
    zeros = np.zeros(robot.nu)
    finite_q = state is not None and bool(np.all(np.isfinite(state.q)))
    u_prev = state.u if state is not None and np.all(np.isfinite(state.u)) else zeros
    if level == "velocity":
        u = zeros
        if finite_q and state is not None and np.any(u_prev):
            M = robot.motor_rate_map(state.q)  # (n_motors, nu)
            rates = np.abs(M @ u_prev)
            a_max = _limit(constraints, MotorAccelerationLimit, "acceleration_max")
            scale = 0.0
            if a_max is not None and dt > 0:
                with np.errstate(divide="ignore"):
                    step = np.where(rates > 0, a_max * dt / rates, np.inf)
                scale = max(0.0, 1.0 - float(np.min(step)))
            c_max = velocity_limits(robot, constraints)
            with np.errstate(divide="ignore"):
                fit = np.where(rates > 0, c_max / rates, np.inf)
            scale = min(scale, float(np.min(fit)))
            u = scale * u_prev
        command = Command(u=u, level="velocity")
    else:
        torque = np.zeros(robot.n_motors)
        u_dot = zeros
        if finite_q and state is not None:
            try:
                braking = RobotState(robot, state.q, u_prev)
                dyn = reduced_dynamics(braking)
                u_dot = -u_prev / max(BRAKING_TIME, dt)
                tau_max = torque_limits(robot, constraints)
                M_star = weighted_inverse(dyn.M_bar, 1.0 / tau_max**2)
                torque = np.clip(
                    M_star @ (dyn.A_bar @ u_dot + dyn.n_bar), -tau_max, tau_max
                )
                if not np.all(np.isfinite(torque)):
                    torque, u_dot = np.zeros(robot.n_motors), zeros
            except Exception:  # the fallback must not fail
                torque, u_dot = np.zeros(robot.n_motors), zeros
        command = Command(
            u=u_prev + dt * u_dot, level="torque", u_dot=u_dot, torque=torque
        )
    return command, Status(ok=False, message=message, alpha_s=0.0)
