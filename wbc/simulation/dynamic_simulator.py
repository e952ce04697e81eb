r"""DynamicSimulator: integrates the reduced dynamics (eq. 25) with contacts.

RK4 on the configuration manifold, 1 kHz by default, with the torque held
over each control period (optionally split into ``substeps``). Contact
surfaces of the :class:`~wbc.simulation.environment.Environment` act on their
robot frames; the force the robot applies on them is what
:meth:`DynamicSimulator.measured_force` returns.

Model mismatch: ``mass_scale`` multiplies every simulated body's mass and
inertia (the controller keeps the nominal model). Sensor noise: Gaussian noise
of ``noise_std`` on the q (tangent) and u the controller reads. Both off by
default.
"""

from __future__ import annotations

import copy

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc._validation import as_finite_array, as_positive
from wbc.exceptions import ModelDefinitionError
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.simulation.environment import Environment
from wbc.simulation.integrators import rk4_step

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class DynamicSimulator:
    """Reduced-dynamics simulation with spring–damper contact surfaces.

    Args:
        robot: The controller's robot model.
        q0: Initial configuration, shape (nq,).
        dt: Control period [s].
        environment: Obstacles and contact surfaces.
        substeps: RK4 steps per control period.
        mass_scale: Simulated masses / nominal masses (model mismatch).
        noise_std: Std of the noise on measured v and u (0: off).
        seed: Seed of the noise generator.
    """

    level = "torque"

    def __init__(
        self,
        robot: MobileManipulator,
        q0: npt.ArrayLike,
        dt: float = 1e-3,
        environment: Environment | None = None,
        substeps: int = 1,
        mass_scale: float = 1.0,
        noise_std: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.robot = robot
        self.dt = as_positive(dt, "dt [s]", ModelDefinitionError)
        self.substeps = int(as_positive(substeps, "substeps", ModelDefinitionError))
        self.environment = environment or Environment()
        self.q = as_finite_array(q0, "q0", (robot.nq,), ModelDefinitionError)
        self.u = np.zeros(robot.nu)
        self.t = 0.0
        self.noise_std = as_positive(
            noise_std, "noise_std", ModelDefinitionError, strict=False
        )
        self._rng = np.random.default_rng(seed)
        scale = as_positive(mass_scale, "mass_scale", ModelDefinitionError)
        self.plant = robot if scale == 1.0 else self._scaled_copy(robot, scale)
        self._contact_frames = sorted(
            {f for s in self.environment.surfaces for f in s.frames}
        )
        self._frame_ids = {f: self.plant.frame_id(f) for f in self._contact_frames}
        self._last_force = np.zeros(3)
        self._last_forces: dict[str, np.ndarray] = {}

    @staticmethod
    def _scaled_copy(robot: MobileManipulator, scale: float) -> MobileManipulator:
        model = copy.deepcopy(robot.model)
        for i in range(1, model.njoints):
            inertia = model.inertias[i]
            model.inertias[i] = pin.Inertia(
                inertia.mass * scale, inertia.lever, inertia.inertia * scale
            )
        plant = copy.copy(robot)
        plant.model = model
        plant.data = model.createData()
        plant._owner = None
        return plant

    # ------------------------------------------------------------ contacts
    def _contact_forces(self, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
        """Force each surface applies on each touching frame [N], world frame."""
        plant = self.plant
        model, data = plant.model, plant.data
        pin.forwardKinematics(model, data, q, v)
        plant._owner = None
        forces: dict[str, np.ndarray] = {}
        for surface in self.environment.surfaces:
            for frame in surface.frames:
                fid = self._frame_ids[frame]
                p = pin.updateFramePlacement(model, data, fid).translation
                vel = pin.getFrameVelocity(model, data, fid, _LWA).linear
                f = surface.force_on_robot(p, vel)
                if np.any(f):
                    forces[frame] = forces.get(frame, np.zeros(3)) + f
        return forces

    def _load(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Σ J_cᵀ f_c on v, f_c = −(force on robot): the robot's loads on the world."""
        forces = self._contact_forces(q, v)
        if not forces:
            return np.zeros(self.plant.nv)
        plant = self.plant
        model, data = plant.model, plant.data
        pin.computeJointJacobians(model, data, q)
        total = np.zeros(plant.nv)
        for frame, f in forces.items():
            J = pin.getFrameJacobian(model, data, self._frame_ids[frame], _LWA)[:3]
            total -= J.T @ f
        return total

    # ------------------------------------------------------------ stepping
    def state(self) -> RobotState:
        """The state the controller reads (with sensor noise if enabled)."""
        q, u = self.q, self.u
        if self.noise_std > 0.0:
            q = pin.integrate(
                self.robot.model,
                q,
                self._rng.normal(0.0, self.noise_std, self.robot.nv),
            )
            u = u + self._rng.normal(0.0, self.noise_std, self.robot.nu)
        return RobotState(self.robot, q, u)

    def step(self, torque: np.ndarray) -> None:
        """Advance one control period with motor torques Γ held [N·m or N].

        Non-finite torques are replaced by zeros (the simulator never raises).
        """
        torque = np.asarray(torque, dtype=float)
        if torque.shape != (self.robot.n_motors,) or not np.all(np.isfinite(torque)):
            torque = np.zeros(self.robot.n_motors)
        h = self.dt / self.substeps
        load = self._load if self._contact_frames else None
        for _ in range(self.substeps):
            self.q, self.u = rk4_step(self.plant, self.q, self.u, torque, h, load)
        self.t += self.dt
        if self._contact_frames:
            v = self.plant.S(self.q) @ self.u
            self._last_forces = self._contact_forces(self.q, v)
            total = sum(self._last_forces.values(), np.zeros(3))
            self._last_force = -np.asarray(total)

    def measured_force(self) -> np.ndarray:
        """Force the robot applies on the contact surfaces [N], world frame, (3,)."""
        return self._last_force.copy()

    def contact_forces_on_robot(self) -> dict[str, np.ndarray]:
        """Force on each touching robot frame [N], world frame, at the last step."""
        return {k: v.copy() for k, v in self._last_forces.items()}
