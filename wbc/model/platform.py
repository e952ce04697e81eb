r"""A wheeled platform: its type (δ_mob, δ_st), Σ(β_c) and the rolling rows of D.

Paper §III.A (eq. 5–11), with Campion's classification. All velocities are
expressed in the platform frame, :math:`v_p = R(\theta)^T \dot\xi_p`, which is
also pinocchio's planar-joint velocity, so nothing here depends on θ.

The reduced platform command :math:`u_{mobp}` is chosen to read as users think
of it (:meth:`Platform.mobility_basis`):

====== ===========================================================================
type   :math:`u_{mobp}`
====== ===========================================================================
(3,0)  :math:`(v_x, v_y, \omega)` of the platform origin, platform frame [m/s, rad/s]
(2,0)  :math:`(v, \omega)`: speed of the origin along the fixed wheels' forward
       direction [m/s] and yaw rate [rad/s]
(2,1)  :math:`(v, \omega)`: translation speed along the steered wheel's forward
       direction [m/s] and yaw rate about the steered wheel's centre [rad/s]
(1,1)  :math:`v`: speed of the steered wheel's centre along its forward direction
       [m/s] (a car: the front wheel's speed; the rear-axle midpoint moves at
       :math:`v\cos\delta`). Never singular.
(1,2)  :math:`v` [m/s]: the one motion the two steered wheels allow,
       :math:`\Sigma = (c_a \times c_b)/\ell_{ab}` with :math:`c_a, c_b` their
       no-skid rows and :math:`\ell_{ab}` their distance. At :math:`v = 1` the
       centre of each wheel moves at the sine of the angle between the other
       wheel's axle and the line joining the two wheels. Σ vanishes when both
       axles lie on that line (the steering singularity of this type).
====== ===========================================================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from wbc._validation import as_finite_array, as_positive
from wbc.exceptions import ModelDefinitionError, UnsupportedWheelSet
from wbc.model.wheel import Wheel, WheelKind

FEASIBLE_TYPES = ((3, 0), (2, 0), (2, 1), (1, 1), (1, 2))  # (delta_mob, delta_st)
_RANK_TOL = 1e-9


@dataclass(frozen=True)
class ConstraintRows:
    r"""Rolling-without-slipping rows of all wheels at one steering state.

    Attributes:
        J1: Rolling rows on :math:`v_p`, shape (N, 3).
        J2: Diagonal of :math:`J_2`, :math:`r\cos\gamma`, shape (N,) [m].
        C1: No-skid rows of non-Swedish wheels on :math:`v_p`, shape (N - N_s, 3).
        C2: Castor offsets :math:`d` of those rows (0 unless off-centred) [m].
    """

    J1: np.ndarray
    J2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray


class Platform:
    r"""A rigid base on wheels, with its Campion type and mobility basis.

    Args:
        wheels: The wheels; their names must be unique.
        mass: Body mass without wheels [kg].
        com: Body centre of mass in the platform frame [m], shape (3,).
        inertia: Body inertia about its centre of mass [kg·m²], shape (3, 3).
        name: Name of the platform body (and of its pinocchio frame).

    Raises:
        UnsupportedWheelSet: if the wheels match none of the five feasible types
            (the message says why).
        ModelDefinitionError: for bad masses, inertias or duplicate names.
    """

    def __init__(
        self,
        wheels: Sequence[Wheel],
        mass: float = 20.0,
        com: npt.ArrayLike = (0.0, 0.0, 0.15),
        inertia: npt.ArrayLike | None = None,
        name: str = "platform",
    ) -> None:
        self.wheels = tuple(wheels)
        if not self.wheels:
            raise UnsupportedWheelSet("a platform needs at least one wheel, got none")
        names = [w.name for w in self.wheels]
        if len(set(names)) != len(names):
            raise ModelDefinitionError(f"wheel names must be unique, got {names}")
        self.name = name
        self.mass = as_positive(mass, "platform mass [kg]", ModelDefinitionError)
        self.com = as_finite_array(com, "platform com [m]", (3,), ModelDefinitionError)
        if inertia is None:
            inertia = np.diag([0.3, 0.3, 0.5]) * self.mass / 20.0
        self.inertia = as_finite_array(
            inertia, "platform inertia [kg m^2]", (3, 3), ModelDefinitionError
        )
        if not np.allclose(self.inertia, self.inertia.T) or np.any(
            np.linalg.eigvalsh(self.inertia) <= 0.0
        ):
            raise ModelDefinitionError(
                "platform inertia must be symmetric positive definite, got "
                f"{self.inertia}"
            )

        kinds = [w.kind for w in self.wheels]
        self._alpha = np.array([w.alpha for w in self.wheels])
        self._ell = np.array([w.ell for w in self.wheels])
        self._beta0 = np.array([w.beta for w in self.wheels])
        self._radius = np.array([w.radius for w in self.wheels])
        self._gamma = np.array([w.gamma for w in self.wheels])
        self._offset = np.array([w.offset for w in self.wheels])
        self.steered_index = np.array(
            [i for i, w in enumerate(self.wheels) if w.steered], dtype=int
        )  # wheels with a steering joint
        self.centered_index = np.array(
            [i for i, k in enumerate(kinds) if k is WheelKind.CENTERED], dtype=int
        )
        self.off_centered_index = np.array(
            [i for i, k in enumerate(kinds) if k is WheelKind.OFF_CENTERED], dtype=int
        )
        self.fixed_index = np.array(
            [i for i, k in enumerate(kinds) if k is WheelKind.FIXED], dtype=int
        )
        self.skid_index = np.array(
            [i for i, k in enumerate(kinds) if k is not WheelKind.SWEDISH], dtype=int
        )
        # positions of centred / off-centred wheels inside the steered list
        steered = list(self.steered_index)
        self._centered_in_steered = np.array(
            [steered.index(i) for i in self.centered_index], dtype=int
        )
        self._off_centered_in_steered = np.array(
            [steered.index(i) for i in self.off_centered_index], dtype=int
        )
        self._skid_in_off = np.array(
            [list(self.skid_index).index(i) for i in self.off_centered_index], dtype=int
        )
        self._J2 = self._radius * np.cos(self._gamma)  # (N,) [m]
        self.delta_mob, self.delta_st = self._classify()
        self._setup_mobility_basis()
        self._setup_flat_maps()

    # ------------------------------------------------------------------ sizes
    @property
    def n_wheels(self) -> int:
        """Number of wheels N."""
        return len(self.wheels)

    @property
    def n_steered(self) -> int:
        """Number of steering joints N_c + N_oc."""
        return len(self.steered_index)

    @property
    def type(self) -> tuple[int, int]:
        """Campion type (δ_mob, δ_st)."""
        return (self.delta_mob, self.delta_st)

    @property
    def n_constraints(self) -> int:
        """Rows of D contributed by the wheels: N rolling + (N - N_s) no-skid."""
        return self.n_wheels + len(self.skid_index)

    # ------------------------------------------------------------------ rows
    def wheel_orientations(self, steering: np.ndarray) -> np.ndarray:
        """Campion β of every wheel from the steering-joint angles [rad], shape (N,)."""
        beta = self._beta0.astype(np.result_type(steering, float))
        if self.n_steered:
            beta[self.steered_index] = self._beta0[self.steered_index] + steering
        return beta

    def constraint_rows(self, steering: npt.ArrayLike) -> ConstraintRows:
        r"""Rows of eq. (5)–(6) for the steering-joint angles ``steering`` [rad].

        Works for complex ``steering`` too (complex-step derivatives of S).
        """
        steering = np.asarray(steering)
        beta = self.wheel_orientations(steering)
        psi = self._alpha + beta
        g = self._gamma
        J1 = np.empty((self.n_wheels, 3), dtype=beta.dtype)  # (N, 3)
        J1[:, 0] = -np.sin(psi + g)
        J1[:, 1] = np.cos(psi + g)
        J1[:, 2] = self._ell * np.cos(beta + g)
        k = self.skid_index
        C1 = np.empty((len(k), 3), dtype=beta.dtype)  # (N - N_s, 3)
        C1[:, 0] = np.cos(psi[k])
        C1[:, 1] = np.sin(psi[k])
        C1[:, 2] = self._offset[k] + self._ell[k] * np.sin(beta[k])
        return ConstraintRows(J1=J1, J2=self._J2, C1=C1, C2=self._offset[k])

    # ------------------------------------------------------------------ Σ
    def mobility_basis(self, steering: npt.ArrayLike) -> np.ndarray:
        r"""Σ(β_c): a smooth basis of ker C1fc(β_c), shape (3, δ_mob) (eq. 9).

        Columns map :math:`u_{mobp}` to the platform-frame velocity
        :math:`(v_x, v_y, \omega)`; their meaning per type is in the module
        docstring.
        """
        steering = np.asarray(steering)
        return self._mobility_basis(steering, None)

    def _mobility_basis(
        self, steering: np.ndarray, C1: np.ndarray | None
    ) -> np.ndarray:
        kind = self.type
        if kind == (3, 0):
            return np.eye(3, dtype=np.result_type(steering, float))
        if kind == (2, 0):
            return self._sigma_constant
        if kind == (2, 1):
            b = self.centered_index[0]
            psi_b = self._alpha[b] + self._beta0[b] + steering[self._b_in_steered]
            px, py = self._centres[b]
            Sigma = np.zeros((3, 2), dtype=np.result_type(steering, float))
            Sigma[0, 0] = np.sin(psi_b)
            Sigma[1, 0] = -np.cos(psi_b)
            Sigma[:, 1] = (py, -px, 1.0)
            return Sigma
        rows = self.constraint_rows(steering).C1 if C1 is None else C1
        c_a = rows[self._skid_a]
        c_b = rows[self._skid_b]
        k = np.array(  # c_a x c_b, written out: np.cross costs ~20 us
            [
                c_a[1] * c_b[2] - c_a[2] * c_b[1],
                c_a[2] * c_b[0] - c_a[0] * c_b[2],
                c_a[0] * c_b[1] - c_a[1] * c_b[0],
            ]
        )
        return (k / self._sigma_scale).reshape(3, 1)

    def _setup_mobility_basis(self) -> None:
        self._centres = np.stack(
            [self._ell * np.cos(self._alpha), self._ell * np.sin(self._alpha)], axis=1
        )  # (N, 2)
        kind = self.type
        if kind == (2, 0):
            i = self.fixed_index[0]
            psi = self._alpha[i] + self._beta0[i]
            a = np.array([math.cos(psi), math.sin(psi)])
            forward = np.array([math.sin(psi), -math.cos(psi)])
            if forward[0] < -1e-12 or (abs(forward[0]) <= 1e-12 and forward[1] < 0):
                forward = -forward
            w = -self._ell[i] * math.sin(self._beta0[i]) * a
            self._sigma_constant = np.array(
                [[forward[0], w[0]], [forward[1], w[1]], [0.0, 1.0]]
            )
        elif kind == (2, 1):
            self._b_in_steered = int(self._centered_in_steered[0])
        elif kind == (1, 1):
            self._row_a = int(self.fixed_index[0])
            self._row_b = int(self.centered_index[0])
            # f_b . v_Pb = -c_a . (P_by, -P_bx, 1) is constant (c_a fixed)
            rows = self.constraint_rows(np.zeros(self.n_steered)).C1
            c_a = rows[list(self.skid_index).index(self._row_a)]
            px, py = self._centres[self._row_b]
            scale = -float(c_a @ np.array([py, -px, 1.0]))
            if abs(scale) < 1e-9:
                raise UnsupportedWheelSet(
                    f"the steered wheel {self.wheels[self._row_b].name!r} sits on the "
                    "fixed wheels' axle line: it cannot drive the platform (type (1,1) "
                    "needs it off that line)"
                )
            self._sigma_scale = scale
            self._skid_a = list(self.skid_index).index(self._row_a)
            self._skid_b = list(self.skid_index).index(self._row_b)
        elif kind == (1, 2):
            self._row_a, self._row_b = (int(i) for i in self.centered_index[:2])
            distance = float(
                np.linalg.norm(self._centres[self._row_a] - self._centres[self._row_b])
            )
            if distance < 1e-6:
                names = [self.wheels[i].name for i in (self._row_a, self._row_b)]
                raise UnsupportedWheelSet(
                    f"centred wheels {names} share one point: the platform could only "
                    "spin about it; place the two steered wheels apart"
                )
            self._sigma_scale = distance
            self._skid_a = list(self.skid_index).index(self._row_a)
            self._skid_b = list(self.skid_index).index(self._row_b)

    # ------------------------------------------------------------------ fast S
    def _setup_flat_maps(self) -> None:
        """Python-float constants of :meth:`flat_rate_maps` (no numpy per tick)."""
        n = self.n_wheels
        steer_of = [-1] * n
        for k, i in enumerate(self.steered_index.tolist()):
            steer_of[i] = k
        self._flat_steered = [
            (float(self._alpha[i]), float(self._beta0[i]))
            for i in self.steered_index.tolist()
        ]
        rows0 = self.constraint_rows(np.zeros(self.n_steered))
        self._flat_wheels = [
            (
                steer_of[i],
                float(self._ell[i]),
                float(self._J2[i]),
                tuple(rows0.J1[i].tolist()) if steer_of[i] < 0 else None,
            )
            for i in range(n)
        ]
        self._flat_castors = [
            (steer_of[i], float(self._ell[i]), float(self._offset[i]))
            for i in self.off_centered_index.tolist()
        ]
        kind = self.type
        self._flat_sigma: tuple[tuple[float, ...], ...] | None = None
        self._flat_b: tuple[int, float, tuple[float, float, float]] | None = None
        self._flat_pair: tuple[tuple[int, float, tuple[float, ...]], ...] | None = None
        self._flat_identity = kind == (3, 0)  # J1 Sigma = J1 exactly
        if kind in ((3, 0), (2, 0)):
            sigma = np.eye(3) if kind == (3, 0) else self._sigma_constant
            self._flat_sigma = tuple(tuple(c) for c in sigma.T.tolist())  # columns
        elif kind == (2, 1):
            b = int(self.centered_index[0])
            px, py = self._centres[b].tolist()
            self._flat_b = (
                self._b_in_steered,
                float(self._alpha[b] + self._beta0[b]),
                (py, -px, 1.0),
            )
        else:
            skid = self.skid_index.tolist()
            self._flat_pair = tuple(
                (
                    steer_of[i],
                    float(self._ell[i]),
                    tuple(rows0.C1[skid.index(i)].tolist()),
                )
                for i in (self._row_a, self._row_b)
            )

    def flat_rate_maps(
        self, steering: Sequence[float], rates: Sequence[float] | None = None
    ) -> tuple[list[float], list[float] | None]:
        r"""Σ, spin map and castor map of :meth:`wheel_rate_maps`, flattened.

        Eq. (9)–(11) in scalar math (a few µs, no numpy call): the entries of
        Σ (3, δ_mob), :math:`-J_2^{-1}J_1\Sigma` (N, δ_mob) and
        :math:`-C_{2oc}^{-1}C_{1oc}\Sigma` (N_oc, δ_mob), each row-major,
        concatenated. With ``rates`` (:math:`\dot\beta` of the steering
        joints [rad/s]) it also returns their time derivatives, in the same
        order: the entries of Ṡ (eq. 13 differentiated,
        :math:`\sum_k \partial S/\partial\beta_k\,\dot\beta_k`), exact.

        Args:
            steering: Steering-joint angles [rad], length N_st (floats).
            rates: Steering-joint rates [rad/s], length N_st, or None.

        Returns:
            ``(values, derivatives)``; ``derivatives`` is None without rates.
        """
        sin, cos = math.sin, math.cos
        trig = []  # per steering joint: cos psi, sin psi, cos beta, sin beta
        for k, (alpha, beta0) in enumerate(self._flat_steered):
            beta = beta0 + steering[k]
            psi = alpha + beta
            trig.append((cos(psi), sin(psi), cos(beta), sin(beta)))
        cols, dcols = self._sigma_columns(steering, trig, rates)
        identity = self._flat_identity
        values = [col[r] for r in range(3) for col in cols]  # Sigma, row-major
        derive = rates is not None
        if not derive:
            dvalues = []
        elif dcols is None:
            dvalues = [0.0] * len(values)
        else:
            dvalues = [dcol[r] for r in range(3) for dcol in dcols]
        append, dappend = values.append, dvalues.append
        for k, ell, J2, j1 in self._flat_wheels:  # spin map: -J1 Sigma / J2
            if j1 is None:
                c, s, cb, sb = trig[k]
                x, y, z = -s, c, ell * cb
            else:
                x, y, z = j1
            if identity:
                values += (-x / J2, -y / J2, -z / J2)
            else:
                for col in cols:
                    append(-(x * col[0] + y * col[1] + z * col[2]) / J2)
            if derive:
                if j1 is None:
                    rho = rates[k]  # type: ignore[index]
                    dx, dy, dz = -rho * c, -rho * s, -rho * (ell * sb)
                else:
                    dx = dy = dz = 0.0
                if identity:  # Sigma = I, constant
                    dvalues += (-dx / J2, -dy / J2, -dz / J2)
                elif dcols is None:
                    for col in cols:
                        dappend(-(dx * col[0] + dy * col[1] + dz * col[2]) / J2)
                else:
                    for col, dcol in zip(cols, dcols, strict=True):
                        dappend(
                            -(
                                (dx * col[0] + dy * col[1] + dz * col[2])
                                + (x * dcol[0] + y * dcol[1] + z * dcol[2])
                            )
                            / J2
                        )
        for k, ell, d in self._flat_castors:  # castor map: -C1oc Sigma / C2oc
            c, s, cb, sb = trig[k]
            x, y, z = c, s, d + ell * sb
            if identity:
                values += (-x / d, -y / d, -z / d)
            else:
                for col in cols:
                    append(-(x * col[0] + y * col[1] + z * col[2]) / d)
            if derive:
                rho = rates[k]  # type: ignore[index]
                dx, dy, dz = -rho * s, rho * c, rho * (ell * cb)
                if identity:  # Sigma = I, constant
                    dvalues += (-dx / d, -dy / d, -dz / d)
                elif dcols is None:
                    for col in cols:
                        dappend(-(dx * col[0] + dy * col[1] + dz * col[2]) / d)
                else:
                    for col, dcol in zip(cols, dcols, strict=True):
                        dappend(
                            -(
                                (dx * col[0] + dy * col[1] + dz * col[2])
                                + (x * dcol[0] + y * dcol[1] + z * dcol[2])
                            )
                            / d
                        )
        return values, (dvalues if derive else None)

    def _sigma_columns(
        self,
        steering: Sequence[float],
        trig: list[tuple[float, float, float, float]],
        rates: Sequence[float] | None,
    ) -> tuple[tuple[tuple[float, ...], ...], tuple[tuple[float, ...], ...] | None]:
        r"""Columns of Σ (eq. 9) and of :math:`\dot\Sigma` (None if Σ is constant)."""
        if self._flat_sigma is not None:
            return self._flat_sigma, None
        if (
            self._flat_b is not None
        ):  # (2,1): (sin psi_b, -cos psi_b, 0), (p_y, -p_x, 1)
            k, psi0, col1 = self._flat_b
            psi_b = psi0 + steering[k]
            s, c = math.sin(psi_b), math.cos(psi_b)
            cols = ((s, -c, 0.0), col1)
            if rates is None:
                return cols, None
            rho = rates[k]
            return cols, ((rho * c, rho * s, 0.0), (0.0, 0.0, 0.0))
        # (1,1), (1,2): (c_a x c_b) / scale
        rows = []
        for k, ell, constant in self._flat_pair:  # type: ignore[union-attr]
            if k < 0:
                rows.append((constant, (0.0, 0.0, 0.0)))
                continue
            c, s, cb, sb = trig[k]
            if rates is None:
                rows.append(((c, s, ell * sb), (0.0, 0.0, 0.0)))
            else:
                rho = rates[k]
                rows.append(((c, s, ell * sb), (-rho * s, rho * c, rho * (ell * cb))))
        (a0, a1, a2), (da0, da1, da2) = rows[0]
        (b0, b1, b2), (db0, db1, db2) = rows[1]
        scale = self._sigma_scale
        col = (
            (a1 * b2 - a2 * b1) / scale,
            (a2 * b0 - a0 * b2) / scale,
            (a0 * b1 - a1 * b0) / scale,
        )
        if rates is None:
            return (col,), None
        dcol = (
            ((da1 * b2 + a1 * db2) - (da2 * b1 + a2 * db1)) / scale,
            ((da2 * b0 + a2 * db0) - (da0 * b2 + a0 * db2)) / scale,
            ((da0 * b1 + a0 * db1) - (da1 * b0 + a1 * db0)) / scale,
        )
        return (col,), (dcol,)

    # ------------------------------------------------------------------ type
    def _generic_rank(self, rows_of: str) -> int:
        rng = np.random.default_rng(1234)
        ranks = []
        for _ in range(3):
            steering = rng.uniform(-math.pi, math.pi, self.n_steered)
            rows = self.constraint_rows(steering)
            C1 = rows.C1
            skid = list(self.skid_index)
            if rows_of == "f":
                sel = [skid.index(i) for i in self.fixed_index]
            else:
                sel = [skid.index(i) for i in (*self.fixed_index, *self.centered_index)]
            if not sel:
                ranks.append(0)
                continue
            ranks.append(int(np.linalg.matrix_rank(C1[sel], tol=_RANK_TOL)))
        return max(ranks)

    def _classify(self) -> tuple[int, int]:
        n_f, n_c = len(self.fixed_index), len(self.centered_index)
        fixed_names = [self.wheels[i].name for i in self.fixed_index]
        rank_f = self._generic_rank("f")
        if rank_f >= 2:
            motion = (
                "no motion at all"
                if rank_f == 3
                else "only a rotation about one fixed point"
            )
            raise UnsupportedWheelSet(
                f"fixed wheels {fixed_names} are not on one common axle: rank C1f = "
                f"{rank_f} leaves {motion}; put all fixed wheels on one axle"
            )
        if n_c > 2:
            raise UnsupportedWheelSet(
                f"{n_c} centred orientable wheels: at most two can be steered "
                "independently (delta_st <= 2); more would need coordinated steering, "
                "which wbc does not model (use one centred wheel per steering command)"
            )
        rank_fc = self._generic_rank("fc")
        delta_mob = 3 - rank_fc
        delta_st = n_c
        if rank_fc < rank_f + n_c:
            raise UnsupportedWheelSet(
                f"the no-skid rows of the centred wheels depend on the others (rank "
                f"C1fc = {rank_fc} < {rank_f + n_c}): a centred wheel sits on the "
                "fixed "
                "axle line or two centred wheels share one point"
            )
        if delta_mob == 0:
            raise UnsupportedWheelSet(
                "rank C1fc = 3 leaves no mobility: "
                f"{n_f} fixed wheel(s) on one axle and "
                f"{n_c} centred wheel(s) block every platform motion"
            )
        if (delta_mob, delta_st) not in FEASIBLE_TYPES:  # pragma: no cover - by algebra
            raise UnsupportedWheelSet(
                f"type ({delta_mob}, {delta_st}) is not one of {FEASIBLE_TYPES}"
            )
        return delta_mob, delta_st

    # ------------------------------------------------------------------ maps
    def wheel_rate_maps(
        self, steering: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""Σ and the maps from :math:`u_{mobp}` to wheel rates (eq. 9–11).

        Returns:
            ``(Sigma, spin_map, castor_map)``: Σ (3, δ_mob);
            :math:`-J_2^{-1} J_1 \Sigma` (N, δ_mob) [rad/s per unit u];
            :math:`-C_{2oc}^{-1} C_{1oc} \Sigma` (N_oc, δ_mob).
        """
        steering = np.asarray(steering)
        rows = self.constraint_rows(steering)
        Sigma = self._mobility_basis(steering, rows.C1)
        spin_map = -(rows.J1 @ Sigma) / rows.J2[:, None]
        off = self._skid_in_off
        castor_map = -(rows.C1[off] @ Sigma) / rows.C2[off][:, None]
        return Sigma, spin_map, castor_map

    @property
    def centered_in_steered(self) -> np.ndarray:
        """Indices of the centred wheels within the steering-joint list."""
        return self._centered_in_steered

    @property
    def off_centered_in_steered(self) -> np.ndarray:
        """Indices of the off-centred wheels within the steering-joint list."""
        return self._off_centered_in_steered

    def __repr__(self) -> str:
        kinds = ", ".join(f"{w.name}:{w.kind.value}" for w in self.wheels)
        return f"Platform(type={self.type}, wheels=[{kinds}])"
