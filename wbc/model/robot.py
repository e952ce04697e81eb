r"""MobileManipulator: one pinocchio model with wheels, and the map q̇ = S(q) u.

Paper §III.A–B. In pinocchio's tangent coordinates the planar root joint's
velocity is :math:`v_p = R(\theta)^T\dot\xi_p`, so

.. math::

    v = S(q)\,u, \qquad
    S = \begin{bmatrix} I & 0 & 0 \\ 0 & \Sigma(\beta_c) & 0 \\
        0 & -J_2^{-1}J_1\Sigma & 0 \\ 0 & -C_{2oc}^{-1}C_{1oc}\Sigma & 0 \\
        0 & 0 & I \end{bmatrix} \quad (13)

with the rows placed at the arm, platform, wheel-spin, castor-steering and
centred-steering coordinates of pinocchio's ``v``, and
:math:`u = [u_m, u_{mobp}, u_{st}]`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from wbc._validation import as_finite_array
from wbc.exceptions import FrameNotFound, JointNotFound, ModelDefinitionError
from wbc.model.builder import ROOT_JOINT
from wbc.model.platform import Platform

_NO_RATES = np.zeros(0)  # rate_maps.fill: S alone
_NO_RATES.setflags(write=False)
_NO_OUTPUT = np.zeros(0)  # rate_maps.fill: Ṡ alone (never written: no entries)


def _rate_maps() -> Any:
    """:mod:`wbc.model._rate_maps_kernel`, imported by the first steered robot.

    numba and the compiled kernel (from its on-disk cache) take ~0.3 s to
    load; a robot without steered wheels (S constant) never needs them.
    """
    global _KERNEL
    if _KERNEL is None:
        from wbc.model import _rate_maps_kernel

        _KERNEL = _rate_maps_kernel
    return _KERNEL


_KERNEL: Any = None


class _AngleReader:
    """Joint positions from q for joints with nq = 1 (q) or nq = 2 (cos, sin).

    Args:
        joints: ``(idx_q, nq)`` per joint, in output order.
    """

    def __init__(self, joints: Sequence[tuple[int, int]]) -> None:
        self.size = len(joints)
        plain = [(k, i) for k, (i, nq) in enumerate(joints) if nq == 1]
        angle = [(k, i) for k, (i, nq) in enumerate(joints) if nq != 1]
        self._plain_out = np.array([k for k, _ in plain], dtype=int)
        self._plain_q = np.array([i for _, i in plain], dtype=int)
        self._angle_out = np.array([k for k, _ in angle], dtype=int)
        self._angle_cos = np.array([i for _, i in angle], dtype=int)
        self._angle_sin = self._angle_cos + 1
        self._all_plain = not angle

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Positions [rad or m], shape (size,)."""
        if self._all_plain:
            return q[self._plain_q]
        out = np.empty(self.size)
        out[self._plain_out] = q[self._plain_q]
        out[self._angle_out] = np.arctan2(q[self._angle_sin], q[self._angle_cos])
        return out


class MobileManipulator:
    """A wheeled platform carrying one or more arms, as one pinocchio model.

    Args:
        model: Pinocchio model: joint ``root_joint`` is planar, the platform's
            wheel joints are named as in ``platform``, every other joint is an
            arm joint with one degree of freedom.
        platform: The wheel set.
        visual_model: Visual geometry for playback (optional).
        collision_model: Collision geometry for distances (optional).
        name: Robot name.
        platform_frame: Name of the platform body frame.
        arm_velocity_limit: Rated speed per arm joint [rad/s or m/s]; defaults
            to the model's ``velocityLimit``.
        arm_torque_limit: Rated torque per arm joint [N·m or N]; defaults to the
            model's ``effortLimit``.

    Raises:
        JointNotFound: if a wheel joint is missing from the model.
        ModelDefinitionError: for a non-planar root, multi-DoF arm joints, wrong
            limit sizes, or an under-actuated robot.
    """

    def __init__(
        self,
        model: pin.Model,
        platform: Platform,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        name: str = "robot",
        platform_frame: str | None = None,
        arm_velocity_limit: npt.ArrayLike | None = None,
        arm_torque_limit: npt.ArrayLike | None = None,
    ) -> None:
        self._frame_ids: dict[str | int, int] = {}  # checked names/indices
        self.model = model
        self.data = model.createData()
        self.platform = platform
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.name = name
        self.platform_frame = platform_frame or platform.name
        if not model.existJointName(ROOT_JOINT):
            raise ModelDefinitionError(f"the model needs a planar joint {ROOT_JOINT!r}")
        root = model.joints[model.getJointId(ROOT_JOINT)]
        if root.shortname() != "JointModelPlanar":
            raise ModelDefinitionError(
                f"{ROOT_JOINT!r} must be planar, got {root.shortname()}"
            )
        self.frame_id(self.platform_frame)
        self._owner: object = None

        joint_names = list(model.names)
        spin_ids = [self._joint_id(w.spin_joint, joint_names) for w in platform.wheels]
        steer_ids = [
            self._joint_id(platform.wheels[i].steering_joint, joint_names)
            for i in platform.steered_index
        ]
        wheel_ids = set(spin_ids) | set(steer_ids)
        self.arm_joint_ids = [
            j
            for j in range(1, model.njoints)
            if j not in wheel_ids and model.names[j] != ROOT_JOINT
        ]
        for j in self.arm_joint_ids:
            if model.joints[j].nv != 1:
                raise ModelDefinitionError(
                    f"arm joint {model.names[j]!r} has {model.joints[j].nv} DoF; "
                    "arm joints must have one"
                )
            joint = model.joints[j]
            if joint.nq == 1:
                lo = model.lowerPositionLimit[joint.idx_q]
                hi = model.upperPositionLimit[joint.idx_q]
                if not lo <= hi:  # also catches NaN
                    raise ModelDefinitionError(
                        f"arm joint {model.names[j]!r}: lower position limit {lo} is "
                        f"above the upper {hi}; accepted: lower <= upper [rad or m]"
                    )
        self.arm_joint_names = [model.names[j] for j in self.arm_joint_ids]
        self.idx_v_arm = np.array(
            [model.joints[j].idx_v for j in self.arm_joint_ids], dtype=int
        )
        self.idx_v_platform = model.joints[
            model.getJointId(ROOT_JOINT)
        ].idx_v + np.arange(3)
        self.idx_v_spin = np.array([model.joints[j].idx_v for j in spin_ids], dtype=int)
        self.idx_v_steer = np.array(
            [model.joints[j].idx_v for j in steer_ids], dtype=int
        )
        self.idx_q_root = model.joints[model.getJointId(ROOT_JOINT)].idx_q
        self._steer_q = [(model.joints[j].idx_q, model.joints[j].nq) for j in steer_ids]
        self._steer_angles = _AngleReader(self._steer_q)
        self._arm_angles = _AngleReader(
            [(model.joints[j].idx_q, model.joints[j].nq) for j in self.arm_joint_ids]
        )

        self.n_arm = len(self.arm_joint_ids)
        self.delta_mob, self.delta_st = platform.type
        self.nu = self.n_arm + self.delta_mob + self.delta_st
        self.nq, self.nv = model.nq, model.nv
        self.idx_u_arm = np.arange(self.n_arm)
        self.idx_u_mobp = self.n_arm + np.arange(self.delta_mob)
        self.idx_u_st = self.n_arm + self.delta_mob + np.arange(self.delta_st)

        self._setup_motors(arm_velocity_limit, arm_torque_limit)
        self._S_template = np.zeros((self.nv, self.nu))
        self._S_template[self.idx_v_arm, self.idx_u_arm] = 1.0
        steer_c = self.idx_v_steer[platform.centered_in_steered]
        self._S_template[steer_c, self.idx_u_st] = 1.0
        self._steer_oc_v = self.idx_v_steer[platform.off_centered_in_steered]

        def flat(rows: np.ndarray) -> np.ndarray:
            return (rows[:, None] * self.nu + self.idx_u_mobp[None, :]).ravel()

        self._flat_platform = flat(self.idx_v_platform)
        self._flat_spin = flat(self.idx_v_spin)
        self._flat_castor = flat(self._steer_oc_v)
        # Sigma, spin map, castor map: the order of Platform.flat_rate_maps
        self._flat_maps = np.concatenate(
            [self._flat_platform, self._flat_spin, self._flat_castor]
        ).astype(np.intp)
        self._flat_maps.setflags(write=False)
        # the constants of the compiled S and Ṡ (steered wheels only)
        self._kernel_constants: tuple[np.ndarray, np.ndarray] | None = (
            _rate_maps().pack(platform) if platform.n_steered > 0 else None
        )
        self._S_constant: np.ndarray | None = None
        self._motor_rate_map_constant: np.ndarray | None = None
        self._zero_velocity = np.zeros(self.nv)  # S_dot u when S is constant
        self._zero_velocity.setflags(write=False)
        if platform.n_steered == 0:  # S does not depend on q
            self._S_constant = self._fill_S(np.zeros(0))
            self._S_constant.setflags(write=False)
            self._motor_rate_map_constant = self._S_constant[self.motor_v_index]
            self._motor_rate_map_constant.setflags(write=False)
        self._check_actuation()

    # ------------------------------------------------------------ names
    def _joint_id(self, name: str, joint_names: Sequence[str]) -> int:
        if name not in joint_names:
            raise JointNotFound(name, joint_names[1:])
        return int(self.model.getJointId(name))

    def frame_id(self, name: str | int) -> int:
        """Index of a frame by name (or pass an index through).

        Raises:
            FrameNotFound: listing the closest frame names.
        """
        try:
            known = self._frame_ids.get(name)
        except TypeError:  # unhashable: not a name
            names = [f.name for f in self.model.frames]
            raise FrameNotFound(repr(name), names) from None
        if known is not None:
            return known
        index = self._frame_index(name)
        self._frame_ids[name] = index
        return index

    def _frame_index(self, name: str | int) -> int:
        if isinstance(name, (int, np.integer)):
            if not 0 <= int(name) < self.model.nframes:
                raise FrameNotFound(str(name), [f.name for f in self.model.frames])
            return int(name)
        if not self.model.existFrame(name):
            raise FrameNotFound(name, [f.name for f in self.model.frames])
        return int(self.model.getFrameId(name))

    def joint_id(self, name: str) -> int:
        """Index of a joint by name.

        Raises:
            JointNotFound: listing the closest joint names.
        """
        return self._joint_id(name, list(self.model.names))

    # ------------------------------------------------------------ motors
    def _setup_motors(
        self,
        arm_velocity_limit: npt.ArrayLike | None,
        arm_torque_limit: npt.ArrayLike | None,
    ) -> None:
        model, platform = self.model, self.platform
        names, v_index, vel, tau = [], [], [], []
        vel_arm = (
            model.velocityLimit[self.idx_v_arm]
            if arm_velocity_limit is None
            else as_finite_array(
                arm_velocity_limit,
                "arm_velocity_limit",
                (self.n_arm,),
                ModelDefinitionError,
            )
        )
        tau_arm = (
            model.effortLimit[self.idx_v_arm]
            if arm_torque_limit is None
            else as_finite_array(
                arm_torque_limit,
                "arm_torque_limit",
                (self.n_arm,),
                ModelDefinitionError,
            )
        )
        for k, joint in enumerate(self.arm_joint_names):
            if not (
                np.isfinite(vel_arm[k])
                and vel_arm[k] > 0
                and np.isfinite(tau_arm[k])
                and tau_arm[k] > 0
            ):
                raise ModelDefinitionError(
                    f"arm joint {joint!r} needs finite positive velocity and torque "
                    f"limits, got {vel_arm[k]} and {tau_arm[k]}"
                )
            names.append(joint)
            v_index.append(self.idx_v_arm[k])
            vel.append(vel_arm[k])
            tau.append(tau_arm[k])
        for i, wheel in enumerate(platform.wheels):
            if wheel.driven:
                names.append(wheel.spin_joint)
                v_index.append(self.idx_v_spin[i])
                vel.append(wheel.spin_velocity_limit)
                tau.append(wheel.spin_torque_limit)
        for k, i in enumerate(platform.steered_index):
            wheel = platform.wheels[i]
            if wheel.steering_motor:  # type: ignore[attr-defined]
                names.append(wheel.steering_joint)  # type: ignore[attr-defined]
                v_index.append(self.idx_v_steer[k])
                vel.append(wheel.steering_velocity_limit)  # type: ignore[attr-defined]
                tau.append(wheel.steering_torque_limit)  # type: ignore[attr-defined]
        self.motor_names = tuple(names)
        self.motor_v_index = np.array(v_index, dtype=int)  # (n_motors,)
        self.n_motors = len(names)
        self.motor_velocity_limit = np.array(vel, dtype=float)  # [rad/s], [m/s]
        self.motor_torque_limit = np.array(tau, dtype=float)  # [N m], [N]
        self.actuation_matrix = np.zeros((self.nv, self.n_motors))  # M of eq. (22)
        self.actuation_matrix[self.motor_v_index, np.arange(self.n_motors)] = 1.0

    def _check_actuation(self) -> None:
        rng = np.random.default_rng(7)
        for _ in range(3):
            q = self.random_configuration(rng)
            rank = np.linalg.matrix_rank(self.motor_rate_map(q), tol=1e-9)
            if rank < self.nu:
                wheel_motors = ", ".join(self.motor_names[self.n_arm :])
                raise ModelDefinitionError(
                    f"robot {self.name!r} is under-actuated: its {self.n_motors} "
                    f"motors ({wheel_motors or 'none on wheels'}) "
                    f"control only {rank} of its {self.nu} degrees of freedom; drive "
                    "more wheels or steering joints"
                )

    # ------------------------------------------------------------ configuration
    def neutral(self) -> np.ndarray:
        """Neutral configuration: platform at the origin, arm at 0 within limits."""
        q = pin.neutral(self.model)
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        for j in self.arm_joint_ids:
            joint = self.model.joints[j]
            if joint.nq == 1:
                i = joint.idx_q
                if np.isfinite(lo[i]) and np.isfinite(hi[i]):
                    q[i] = np.clip(q[i], lo[i], hi[i])
        return q

    def random_configuration(
        self, rng: np.random.Generator, platform_extent: float = 2.0
    ) -> np.ndarray:
        """A random configuration with arm joints within their limits.

        Args:
            rng: Random generator.
            platform_extent: Platform x, y drawn in [-extent, extent] [m].
        """
        q = pin.neutral(self.model)
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        for j in range(1, self.model.njoints):
            joint = self.model.joints[j]
            i = joint.idx_q
            if self.model.names[j] == ROOT_JOINT:
                theta = rng.uniform(-np.pi, np.pi)
                q[i : i + 4] = [
                    *rng.uniform(-platform_extent, platform_extent, 2),
                    np.cos(theta),
                    np.sin(theta),
                ]
            elif joint.nq == 2:
                angle = rng.uniform(-np.pi, np.pi)
                q[i : i + 2] = [np.cos(angle), np.sin(angle)]
            elif joint.nq == 1:
                a, b = lo[i], hi[i]
                if not (np.isfinite(a) and np.isfinite(b)) or b - a > 2 * np.pi:
                    a, b = -np.pi, np.pi
                q[i] = rng.uniform(a, b)
        return q

    def steering_angles(self, q: np.ndarray) -> np.ndarray:
        """Steering-joint angles β − β0 of the orientable wheels [rad], (N_st,)."""
        return self._steer_angles(q)

    def platform_pose(self, q: np.ndarray) -> np.ndarray:
        """Platform pose ξ_p = (x, y, θ) in the world [m, m, rad]."""
        i = self.idx_q_root
        return np.array([q[i], q[i + 1], np.arctan2(q[i + 3], q[i + 2])])

    # ------------------------------------------------------------ S, D
    def _fill_S(self, steering: np.ndarray) -> np.ndarray:
        """S at these steering angles (Platform.flat_rate_maps; compiled if steered)."""
        S = self._S_template.copy()
        if self._kernel_constants is None:  # S constant: made once
            values, _ = self.platform.flat_rate_maps(steering.tolist())
            S.reshape(-1)[self._flat_maps] = values
            return S
        floats, header = self._kernel_constants
        _rate_maps().fill(
            np.asarray(steering, dtype=float),
            _NO_RATES,
            floats,
            header,
            self._flat_maps,
            S.reshape(-1),
            _NO_OUTPUT,
        )
        return S

    def S(self, q: np.ndarray) -> np.ndarray:
        """Map of eq. (13) from u to v = S u, shape (nv, nu)."""
        if self._S_constant is not None:
            return self._S_constant.copy()
        return self._fill_S(self.steering_angles(q))

    def shared_S(self, q: np.ndarray, steering: np.ndarray | None = None) -> np.ndarray:
        """S(q) read-only, without a copy when S is constant (no steered wheel).

        Args:
            q: Configuration, shape (nq,).
            steering: ``steering_angles(q)`` if already computed.
        """
        if self._S_constant is not None:
            return self._S_constant
        S = self._fill_S(self.steering_angles(q) if steering is None else steering)
        S.setflags(write=False)
        return S

    def shared_motor_rate_map(
        self, q: np.ndarray, S: np.ndarray | None = None
    ) -> np.ndarray:
        """:meth:`motor_rate_map` read-only, shared when S is constant.

        Args:
            q: Configuration, shape (nq,).
            S: S(q) if already computed.
        """
        if self._motor_rate_map_constant is not None:
            return self._motor_rate_map_constant
        M = (self.shared_S(q) if S is None else S)[self.motor_v_index]
        M.setflags(write=False)
        return M

    def S_dot(
        self,
        q: np.ndarray,
        u: np.ndarray,
        S: np.ndarray | None = None,
        steering: np.ndarray | None = None,
    ) -> np.ndarray:
        r"""Time derivative of S along v = S(q) u, shape (nv, nu).

        S depends on q only through the steering angles, so
        :math:`\dot S = \sum_k \partial S/\partial\beta_k\,\dot\beta_k`, in closed
        form (:meth:`Platform.flat_rate_maps`).

        Args:
            q: Configuration, shape (nq,).
            u: Reduced velocity, shape (nu,).
            S: S(q) if already computed.
            steering: ``steering_angles(q)`` if already computed.
        """
        S_dot = np.zeros((self.nv, self.nu))
        if self.platform.n_steered == 0:
            return S_dot
        if steering is None:
            steering = self.steering_angles(q)
        S = self._fill_S(steering) if S is None else S
        steering_rate = S[self.idx_v_steer].dot(u)  # (N_st,) [rad/s]
        assert self._kernel_constants is not None
        floats, header = self._kernel_constants
        _rate_maps().fill(
            steering,
            steering_rate,
            floats,
            header,
            self._flat_maps,
            _NO_OUTPUT,
            S_dot.reshape(-1),
        )
        return S_dot

    def drift_jacobian(
        self,
        q: np.ndarray,
        u: np.ndarray,
        S: np.ndarray | None = None,
        steering: np.ndarray | None = None,
        S_dot: np.ndarray | None = None,
    ) -> np.ndarray:
        r"""Jacobian in u of the drift :math:`\dot S(q,u)\,u`, shape (nv, nu).

        The drift is quadratic in u (Ṡ is linear in u, through
        :math:`\dot\beta = S_\beta u`), so its Jacobian is
        :math:`\dot S(q,u) + K` with :math:`K x = \dot S(q,x)\,u
        = \sum_k (\partial S/\partial\beta_k\,u)(S_\beta x)_k` (eq. 13
        differentiated once more), and :math:`J u = 2\dot S u`. It gives the
        first-order change of the joint rates over a tick when u itself
        changes: :math:`S(q^+)u^+ \approx S u^+ + \Delta t\,[\dot S u +
        J(u^+ - u)]`.

        Args:
            q: Configuration, shape (nq,).
            u: Reduced velocity, shape (nu,).
            S: S(q) if already computed.
            steering: ``steering_angles(q)`` if already computed.
            S_dot: ``S_dot(q, u)`` if already computed (read, not written).
        """
        n_steered = self.platform.n_steered
        if n_steered == 0:
            return np.zeros((self.nv, self.nu))  # S constant: Ṡ = 0
        if steering is None:
            steering = self.steering_angles(q)
        S = self._fill_S(steering) if S is None else S
        J = self.S_dot(q, u, S, steering) if S_dot is None else S_dot
        partials = np.zeros((n_steered, self.nv, self.nu))  # dS/d(beta_k) per k
        assert self._kernel_constants is not None
        floats, header = self._kernel_constants
        _rate_maps().fill_partials(
            steering, floats, header, self._flat_maps, partials.reshape(n_steered, -1)
        )
        columns = np.empty((self.nv, n_steered))  # dS/d(beta_k) u
        for k in range(n_steered):
            columns[:, k] = partials[k].dot(u)
        return J + columns.dot(S[self.idx_v_steer])

    def D(self, q: np.ndarray) -> np.ndarray:
        """Rows of eq. (7): no slipping is D v = 0, shape (2N - N_s, nv)."""
        platform = self.platform
        rows = platform.constraint_rows(self.steering_angles(q))
        n = platform.n_wheels
        D = np.zeros((platform.n_constraints, self.nv))
        D[:n, self.idx_v_platform] = rows.J1
        D[np.arange(n), self.idx_v_spin] = rows.J2
        D[n:, self.idx_v_platform] = rows.C1
        skid = list(platform.skid_index)
        for k, i in enumerate(platform.off_centered_index):
            steer_col = self._steer_oc_v[k]
            D[n + skid.index(i), steer_col] = platform.wheels[i].offset
        return D

    def motor_rate_map(self, q: np.ndarray) -> np.ndarray:
        """Motor rates as a linear map of u, Mᵀ S(q), shape (n_motors, nu)."""
        return self.S(q)[self.motor_v_index]

    # ------------------------------------------------------------ limits
    @property
    def arm_position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper position limits of the arm joints (inf if none)."""
        lo, hi = [], []
        for j in self.arm_joint_ids:
            joint = self.model.joints[j]
            if joint.nq == 1:
                lo.append(self.model.lowerPositionLimit[joint.idx_q])
                hi.append(self.model.upperPositionLimit[joint.idx_q])
            else:
                lo.append(-np.inf)
                hi.append(np.inf)
        return np.array(lo), np.array(hi)

    def arm_positions(self, q: np.ndarray) -> np.ndarray:
        """Arm joint positions q_m [rad or m], shape (n_arm,)."""
        return self._arm_angles(q)

    @classmethod
    def from_arm(
        cls,
        platform: Platform,
        arm_model: pin.Model | str | Path,
        placement: pin.SE3 | None = None,
        arm_visual_model: pin.GeometryModel | None = None,
        name: str = "robot",
        package_dirs: Sequence[str] = (),
        **kwargs: object,
    ) -> MobileManipulator:
        """Mount an arm (any pinocchio model with a fixed base) on a platform.

        Args:
            platform: The wheeled platform.
            arm_model: The arm: a pinocchio model with a fixed base, or the path
                of its URDF (meshes then resolve from the URDF's folder and
                ``package_dirs``).
            placement: Arm base in the platform frame; default 0.3 m above the
                body top.
            arm_visual_model: The arm's visual geometry (optional).
            name: Robot name.
            package_dirs: Where the arm URDF's ``package://`` meshes resolve.
            **kwargs: Passed to :class:`MobileManipulator`.
        """
        from wbc.model.builder import add_wheels, build_platform_model

        if isinstance(arm_model, (str, Path)):
            path = Path(arm_model)
            if not path.is_file():
                raise ModelDefinitionError(f"arm URDF {str(path)!r} does not exist")
            dirs = [str(path.parent), *package_dirs]
            arm_model = pin.buildModelFromUrdf(str(path))
            if arm_visual_model is None:
                arm_visual_model = pin.buildGeomFromUrdf(
                    arm_model, str(path), pin.GeometryType.VISUAL, package_dirs=dirs
                )

        base_model, base_visual = build_platform_model(platform)
        if placement is None:
            radius = max(w.radius for w in platform.wheels)
            placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, radius + 0.2]))
        frame = base_model.getFrameId(platform.name)
        if arm_visual_model is None:
            arm_visual_model = pin.GeometryModel()
        model, visual = pin.appendModel(
            base_model, arm_model, base_visual, arm_visual_model, frame, placement
        )
        add_wheels(model, platform, visual)
        return cls(model, platform, visual_model=visual, name=name, **kwargs)  # type: ignore[arg-type]

    def describe(self) -> dict[str, object]:
        """Type, sizes and motors, for tables."""
        return {
            "name": self.name,
            "type": self.platform.type,
            "wheels": len(self.platform.wheels),
            "n_arm": self.n_arm,
            "nu": self.nu,
            "n_motors": self.n_motors,
            "nq": self.nq,
            "nv": self.nv,
        }

    def __repr__(self) -> str:
        return (
            f"MobileManipulator({self.name!r}, type={self.platform.type}, "
            f"arm_dof={self.n_arm}, nu={self.nu}, motors={self.n_motors})"
        )
