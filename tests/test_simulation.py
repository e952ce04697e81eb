"""Simulators keep the rolling constraints and model what they say."""

import numpy as np
import pinocchio as pin
import pytest

import wbc.robots
from wbc.exceptions import ModelDefinitionError
from wbc.model import RobotState
from wbc.model.dynamics import mechanical_energy, reduced_dynamics
from wbc.robots.presets import home_configuration
from wbc.simulation.dynamic_simulator import DynamicSimulator
from wbc.simulation.environment import ContactSurface, Environment, Obstacle
from wbc.simulation.kinematic_simulator import KinematicSimulator

PRESETS = wbc.robots.names()


@pytest.mark.parametrize("name", PRESETS)
def test_kinematic_simulation_rolls_without_slipping_for_10_s(name, rng):
    robot = wbc.robots.load(name)
    sim = KinematicSimulator(robot, home_configuration(robot), dt=0.01)
    worst = 0.0
    for k in range(1000):
        u = np.sin(0.01 * k * np.arange(1, robot.nu + 1)) * 0.5
        sim.step(u)
        state = sim.state()
        worst = max(worst, np.linalg.norm(state.D @ state.v))
    assert worst < 1e-10
    assert sim.t == pytest.approx(10.0)


@pytest.mark.parametrize("name", PRESETS)
def test_dynamic_simulation_rolls_without_slipping_for_10_s(name, rng):
    robot = wbc.robots.load(name)
    sim = DynamicSimulator(robot, home_configuration(robot), dt=5e-3)
    sim.u = 0.2 * rng.normal(size=robot.nu)
    torque = np.zeros(robot.n_motors)  # the arm swings under gravity, wheels driven
    spin = {robot.platform.wheels[i].spin_joint for i in range(robot.platform.n_wheels)}
    wheels = np.array([k for k, m in enumerate(robot.motor_names) if m in spin])
    torque[wheels] = (
        0.05 * robot.motor_torque_limit[wheels] * rng.uniform(-1, 1, len(wheels))
    )
    worst = 0.0
    for _ in range(2000):
        sim.step(torque)
        state = sim.state()
        worst = max(worst, np.linalg.norm(state.D @ state.v))
    assert worst < 1e-10
    assert np.all(np.isfinite(sim.q))


def test_work_of_motor_torques_equals_energy_change(rng):
    """Energy balance with torques: ΔE = ∫ Γ·(motor rates) dt (trapezoid, 1 kHz)."""
    robot = wbc.robots.load("car_panda")
    sim = DynamicSimulator(robot, home_configuration(robot), dt=1e-3)
    torque = 0.02 * robot.motor_torque_limit * rng.uniform(-1, 1, robot.n_motors)
    energy0 = mechanical_energy(sim.state())
    work = 0.0
    power = float(torque @ sim.state().motor_rates)
    for _ in range(500):
        sim.step(torque)
        new_power = float(torque @ sim.state().motor_rates)
        work += 0.5 * (power + new_power) * sim.dt
        power = new_power
    energy = mechanical_energy(sim.state())
    assert energy - energy0 == pytest.approx(work, rel=1e-4, abs=1e-6)


def test_a_point_resting_on_a_wall_feels_the_spring_force():
    wall = ContactSurface(
        "wall",
        point=(1.0, 0, 0),
        normal=(-1, 0, 0),
        frames=("x",),
        stiffness=2000.0,
        damping=10.0,
        friction=0.5,
    )
    force = wall.force_on_robot(np.array([1.01, 0.2, 0.3]), np.zeros(3))
    np.testing.assert_allclose(force, [-20.0, 0.0, 0.0])
    assert wall.predicted_normal_force(np.array([1.01, 0.2, 0.3])) == pytest.approx(
        20.0
    )
    assert not np.any(wall.force_on_robot(np.array([0.99, 0, 0]), np.zeros(3)))
    sliding = wall.force_on_robot(np.array([1.01, 0, 0]), np.array([0.0, 1.0, 0.0]))
    assert sliding[1] == pytest.approx(-0.5 * 20.0, rel=1e-6)  # Coulomb, opposes motion


def test_contact_pushes_the_robot_back(rng):
    """A frame driven into a wall is pushed out: the measured force points into it."""
    robot = wbc.robots.load("tiago")
    q0 = home_configuration(robot)
    frame = "arm_tool_link"
    x = RobotState(robot, q0).frame_placement(frame).translation
    wall = ContactSurface(
        "wall",
        point=x + [0.005, 0, 0],
        normal=(-1, 0, 0),
        frames=(frame,),
        stiffness=5000.0,
        damping=20.0,
    )
    sim = DynamicSimulator(robot, q0, dt=1e-3, environment=Environment(surfaces=[wall]))
    sim.u[robot.idx_u_mobp[0]] = 0.2  # roll forward into the wall
    dyn = reduced_dynamics(RobotState(robot, q0))
    hold = np.linalg.lstsq(dyn.M_bar, dyn.n_bar, rcond=None)[0]  # gravity compensation
    pushed = 0.0
    for _ in range(100):
        sim.step(hold)
        pushed = max(pushed, sim.measured_force()[0])
    assert pushed > 5.0  # the robot pushes along +x [N]
    assert sim.u[robot.idx_u_mobp[0]] < 0.2  # and is slowed by the wall


def test_mass_mismatch_changes_the_plant_only():
    robot = wbc.robots.load("tiago")
    q0 = home_configuration(robot)
    heavy = DynamicSimulator(robot, q0, mass_scale=1.5)
    assert heavy.plant is not robot
    assert pin.computeTotalMass(heavy.plant.model) == pytest.approx(
        1.5 * pin.computeTotalMass(robot.model)
    )
    assert DynamicSimulator(robot, q0).plant is robot


def test_bad_simulator_inputs_are_named():
    robot = wbc.robots.load("tiago")
    with pytest.raises(ModelDefinitionError, match="dt"):
        KinematicSimulator(robot, home_configuration(robot), dt=0.0)
    with pytest.raises(ModelDefinitionError, match="q0"):
        DynamicSimulator(robot, np.zeros(3))
    with pytest.raises(ModelDefinitionError, match="kind"):
        Obstacle("o", "cone", (1.0,), (0, 0, 0))
    with pytest.raises(ModelDefinitionError, match="normal"):
        ContactSurface("w", (0, 0, 0), (0, 0, 0), frames=("f",))
