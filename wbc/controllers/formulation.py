r"""The decision variables of one tick and the rows every controller reads.

Velocity level: :math:`x = u` (nu). Torque level: :math:`x = (\dot u, \Gamma)`
(nu + n_motors) with the reduced dynamics (eq. 25) as an equality,

.. math::

    \bar A\dot u + \bar n + \bar B^T f_c = \bar M\Gamma ,

eliminated once and for all: :math:`x = x_0 + Z z` with

.. math::

    x_0 = \begin{bmatrix} 0 \\ \bar M^\star(\bar n + \bar B^T f_c) \end{bmatrix},\quad
    Z = \begin{bmatrix} I & 0 \\ \bar M^\star\bar A & N \end{bmatrix},\quad
    z = (\dot u, \gamma),

where :math:`\bar M^\star = W^{-1}\bar M^T(\bar M W^{-1}\bar M^T)^{-1}` (the
torque-weighted inverse, :math:`W = \mathrm{diag}(1/\Gamma_{max}^2)`) and the
columns of N span :math:`\ker\bar M` (over-actuated bases: torque
distribution). When the base is not over-actuated, :math:`\bar M` is square,
:math:`\bar M^\star = \bar M^{-1}`, N is empty and z is just :math:`\dot u`.
At velocity level :math:`x_0 = 0, Z = I`.

Tasks become rows :math:`A x \approx b`: velocity level
:math:`\bar J u = \dot\xi_d`; torque level
:math:`\bar J\dot u = \ddot\xi_d - \dot{\bar J}u`. Constraints become
two-sided rows on z, :math:`l \le C z \le u` (see
:mod:`wbc.constraints.constraint` for the mapping of each variable), stacked
once per tick (:class:`ConstraintRows`).

Speed: what does not change between ticks is computed once (S,
:math:`\bar M`, :math:`\bar M^\star` and N of a robot without steered wheels),
and the reduced dynamics use a pinocchio ``Data`` of their own so the
kinematics the tasks read stay valid.
"""

from __future__ import annotations

import operator
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from wbc._compiled import entry_point
from wbc.constraints.constraint import Bounds, Constraint, is_identity_rows
from wbc.controllers.command import Level
from wbc.model.dynamics import (
    ExternalWrench,
    ReducedDynamics,
    generalized_wrench_force,
)
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.potential import Potential
from wbc.tasks.task import Task


class TaskRows:
    r"""A task as rows on x: :math:`A x \approx b`, weights per row.

    Attributes:
        task: The task.
        jacobian: :math:`\bar J` on u, shape (k, nu); A is it padded with zeros
            on the torques (torque level).
        b: Desired velocity (or acceleration minus drift), shape (k,).
        weight: Weight per row, shape (k,).
    """

    __slots__ = ("task", "jacobian", "b", "weight", "_nx")

    def __init__(
        self,
        task: Task,
        jacobian: np.ndarray,
        b: np.ndarray,
        weight: np.ndarray,
        nx: int,
    ) -> None:
        self.task = task
        self.jacobian = jacobian  # (k, nu)
        self.b = b  # (k,)
        self.weight = weight  # (k,)
        self._nx = nx

    @property
    def A(self) -> np.ndarray:
        """The rows on x, shape (k, nx)."""
        J = self.jacobian
        if J.shape[1] == self._nx:
            return J
        return np.hstack([J, np.zeros((J.shape[0], self._nx - J.shape[1]))])

    @property
    def is_potential(self) -> bool:
        """True for a :class:`~wbc.tasks.potential.Potential`."""
        return isinstance(self.task, Potential)


@dataclass
class InequalityRows:
    r"""A constraint as rows on x: :math:`G x \le h`."""

    constraint: Constraint
    G: np.ndarray  # (m, nx)
    h: np.ndarray  # (m,)


class ConstraintRows:
    r"""Every constraint of a tick as stacked two-sided rows on z.

    :math:`l \le C z \le u`; rows ``starts[i]:starts[i + 1]`` belong to
    ``owners[i]``.
    """

    __slots__ = ("C", "lower", "upper", "owners", "starts")

    def __init__(
        self,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        owners: list[Constraint],
        starts: list[int],
    ) -> None:
        self.C = C  # (m, nz)
        self.lower = lower  # (m,)
        self.upper = upper  # (m,)
        self.owners = owners
        self.starts = starts  # len(owners) + 1 entries

    @property
    def count(self) -> int:
        """Number of rows m."""
        return self.C.shape[0]

    def one_sided_blocks(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        r"""Per owner, the rows as :math:`G z \le h` (finite bounds only)."""
        G_blocks, h_blocks = [], []
        for i in range(len(self.owners)):
            rows = slice(self.starts[i], self.starts[i + 1])
            C, lower, upper = self.C[rows], self.lower[rows], self.upper[rows]
            up, low = np.isfinite(upper), np.isfinite(lower)
            G_blocks.append(np.vstack([C[up], -C[low]]))
            h_blocks.append(np.concatenate([upper[up], -lower[low]]))
        return G_blocks, h_blocks

    def one_sided(self) -> tuple[np.ndarray, np.ndarray]:
        r"""All rows as :math:`G z \le h`."""
        up, low = np.isfinite(self.upper), np.isfinite(self.lower)
        G = np.vstack([self.C[up], -self.C[low]])
        return G, np.concatenate([self.upper[up], -self.lower[low]])

    def excess(self, z: np.ndarray) -> np.ndarray:
        r""":math:`\max(Cz - u, l - Cz)` per row (<= 0 where a row holds)."""
        value = self.C.dot(z)
        return np.maximum(value - self.upper, self.lower - value)

    def violations(self, z: np.ndarray) -> dict[str, float]:
        """Constraint name -> largest excess of its rows at z."""
        out: dict[str, float] = {}
        owners = self.owners
        if not owners:
            return out
        Cz = self.C.dot(z)
        excess = np.maximum(Cz - self.upper, self.lower - Cz)  # self.excess(z)
        if len(owners) == 1:
            per_owner = [float(excess.max())]  # the one block: reduceat's value
        else:
            per_owner = np.maximum.reduceat(excess, self.starts[:-1]).tolist()
        for owner, value in zip(owners, per_owner, strict=True):
            name = owner.name
            previous = out.get(name)
            out[name] = value if previous is None or value > previous else previous
        return out


def same_objects(given: Sequence[object], kept: Sequence[object]) -> bool:
    """The same objects in the same order (identity, not equality)."""
    return len(given) == len(kept) and all(map(operator.is_, given, kept))


def same_problem(
    kept: Any,
    state: RobotState,
    tasks: Sequence[Task],
    constraints: Sequence[Constraint],
) -> bool:
    """The tick's robot, tasks and constraints are a workspace's (same objects).

    ``kept`` has ``robot``, ``tasks`` and ``constraints``; order matters.
    """
    return (
        state.robot is kept.robot
        and same_objects(tasks, kept.tasks)
        and same_objects(constraints, kept.constraints)
    )


def wrench_tasks(tasks: Sequence[Task]) -> tuple[Task, ...]:
    """The tasks that may model contact wrenches (Task's own method gives none)."""
    return tuple(
        task
        for task in tasks
        if type(task).external_wrenches is not Task.external_wrenches
        or "external_wrenches" in getattr(task, "__dict__", {})
    )


def gathered_wrenches(
    tasks: Sequence[Task], state: RobotState
) -> tuple[ExternalWrench, ...]:
    """Every wrench the tasks model at ``state``, in task order."""
    found: list[ExternalWrench] = []
    for task in tasks:
        more = task.external_wrenches(state)
        if more:
            found.extend(more)
    return tuple(found)


def residual_mapping(tasks: Sequence[Task], norms: Sequence[float]) -> dict[str, float]:
    """Task name -> residual norm; a repeated name gets ``#2``, ``#3``, ..."""
    out: dict[str, float] = {}
    for task, value in zip(tasks, norms, strict=True):
        name = task.name
        if name in out:
            k = 2
            while f"{name}#{k}" in out:
                k += 1
            name = f"{name}#{k}"
        out[name] = value
    return out


def residual_norms(r: np.ndarray, starts: Sequence[int]) -> list[float]:
    r"""Per task :math:`\|r_t\|`, task t the rows ``starts[t]:starts[t + 1]`` of r."""
    if len(set(starts)) == len(starts):  # no task without rows
        return np.sqrt(np.add.reduceat(r * r, starts[:-1])).tolist()  # type: ignore[no-any-return]
    return [
        float(np.sqrt(r[i:j] @ r[i:j]))
        for i, j in zip(starts[:-1], starts[1:], strict=True)
    ]


_SCALED_IDENTITIES: dict[tuple[int, float], np.ndarray] = {}


def scaled_identity(n: int, value: float) -> np.ndarray:
    """``value * I``, shape (n, n), read-only, made once per size and value."""
    found = _SCALED_IDENTITIES.get((n, value))
    if found is None:
        if len(_SCALED_IDENTITIES) > 64:
            _SCALED_IDENTITIES.clear()
        found = value * np.eye(n)
        found.setflags(write=False)
        _SCALED_IDENTITIES[(n, value)] = found
    return found


def weighted_inverse(M: np.ndarray, weight: np.ndarray) -> np.ndarray:
    r""":math:`W^{-1}M^T(MW^{-1}M^T)^{-1}` for a full-row-rank M, diagonal W."""
    W_inv_MT = M.T / weight[:, None]  # (n, m)
    return W_inv_MT @ np.linalg.inv(M @ W_inv_MT)


def null_space(M: np.ndarray, tolerance: float = 1e-10) -> np.ndarray:
    """Orthonormal basis of ker M, shape (n, n - rank)."""
    n = M.shape[1]
    if M.shape[0] == 0:
        return np.eye(n)
    _, sigma, Vt = np.linalg.svd(M, full_matrices=True)
    rank = int(np.sum(sigma > tolerance * max(1.0, sigma[0] if len(sigma) else 0.0)))
    return Vt[rank:].T


class ActuationBlocks(NamedTuple):
    r"""The independent blocks of :math:`\bar M` (nu, n_m), from its structure.

    :math:`\bar M` maps motor torques to the reduced forces (eq. 25). Its
    entries that may be non-zero (S's structure, the steering-dependent
    entries included, at the motors' rows) split the u coordinates and the
    motors into connected blocks: one coordinate and one motor each for the
    arm and steering joints, the platform's coordinates and drive motors
    together. The arrays are those
    :func:`wbc.controllers._actuation_kernel.blocked_actuation` reads.

    Attributes:
        unit_rows: u coordinate of each single-entry block, shape (n1,).
        unit_columns: Its motor, shape (n1,).
        block_rows: The larger blocks' u coordinates, block after block.
        row_starts: Where each block's start in block_rows, (n_blocks + 1,).
        block_columns: Their motors, likewise.
        column_starts: (n_blocks + 1,).
    """

    unit_rows: np.ndarray
    unit_columns: np.ndarray
    block_rows: np.ndarray
    row_starts: np.ndarray
    block_columns: np.ndarray
    column_starts: np.ndarray


def actuation_blocks(robot: MobileManipulator) -> ActuationBlocks | None:
    r""":class:`ActuationBlocks` of ``robot``'s :math:`\bar M` (its structure only).

    None if a motor moves no coordinate or a coordinate has no motor (then
    the dense :func:`weighted_inverse` and :func:`null_space` say what they
    say).
    """
    steered = np.zeros(robot.nv * robot.nu, dtype=bool)
    steered[np.asarray(robot._flat_maps, dtype=np.intp)] = True
    mask = (robot._S_template != 0.0) | steered.reshape(robot.nv, robot.nu)
    pattern = mask[robot.motor_v_index].T  # M_bar = (M^T S)^T: (nu, n_m)
    nu, n_m = pattern.shape
    row_block, column_block = np.full(nu, -1), np.full(n_m, -1)
    count = 0
    for start in range(nu):  # connected components: coordinates and motors
        if row_block[start] >= 0:
            continue
        row_block[start] = count
        stack = [start]
        while stack:
            r = stack.pop()
            for c in np.flatnonzero(pattern[r] & (column_block < 0)):
                column_block[c] = count
                for r2 in np.flatnonzero(pattern[:, c] & (row_block < 0)):
                    row_block[r2] = count
                    stack.append(int(r2))
        count += 1
    if np.any(column_block < 0) or not pattern.any(axis=1).all():
        return None
    units: tuple[list[int], list[int]] = ([], [])
    blocks: tuple[list[int], list[int], list[int], list[int]] = ([], [0], [], [0])
    for b in range(count):
        rows = np.flatnonzero(row_block == b).tolist()
        columns = np.flatnonzero(column_block == b).tolist()
        if len(rows) == len(columns) == 1:
            units[0].extend(rows)
            units[1].extend(columns)
        else:
            blocks[0].extend(rows)
            blocks[1].append(len(blocks[0]))
            blocks[2].extend(columns)
            blocks[3].append(len(blocks[2]))
    arrays = [np.array(a, dtype=np.int64) for a in (*units, *blocks)]
    for a in arrays:
        a.setflags(write=False)
    return ActuationBlocks(*arrays)


def blocked_actuation(
    terms: _RobotTerms,
    robot: MobileManipulator,
    M_bar: np.ndarray,
    weight: np.ndarray,
    with_null: bool = True,
) -> tuple[np.ndarray, np.ndarray] | None:
    r""":func:`weighted_inverse`, :func:`null_space` of a steered :math:`\bar M`.

    The same matrices (a block-diagonal :math:`\bar M`'s weighted inverse
    is block-diagonal, its kernel the sum of the blocks'), on the blocks
    (:func:`wbc.controllers._actuation_kernel.blocked_actuation`; pr2: 3 × 8
    instead of 20 × 25). N is an orthonormal basis of the kernel, maybe
    another one than the whole matrix's SVD gives. None when the blocks do
    not apply (see :func:`actuation_blocks`) or a block is (near) singular,
    or the rank is not full: the dense functions then decide. ``with_null``
    False: M* only (N then is not filled).
    """
    if not terms.actuation_blocks_found:
        terms.actuation_blocks = actuation_blocks(robot)
        terms.actuation_blocks_found = True
    blocks = terms.actuation_blocks
    if blocks is None:
        return None
    from wbc.controllers import _actuation_kernel as kernel  # numba

    nu, n_m = M_bar.shape
    M_star = np.empty((n_m, nu))
    N = np.empty((n_m, n_m - nu) if with_null else (0, 0))
    found = kernel.blocked_actuation(
        np.ascontiguousarray(M_bar, dtype=float),
        np.ascontiguousarray(weight, dtype=float),
        *blocks,
        with_null,
        M_star,
        N,
    )
    return (M_star, N) if found == n_m - nu else None


# ---------------------------------------------------------------- per-robot caches
# (ids of the task weight arrays, the arrays, stacked, square roots, as a column)
_WeightCache = tuple[
    tuple[int, ...], tuple[np.ndarray, ...], np.ndarray, np.ndarray, np.ndarray
]


def _dynamics_kernel() -> Any:
    """:mod:`wbc.model._dynamics_kernel` (numba), imported by the first torque level.

    numba and the compiled kernel (from its on-disk cache) take ~0.3 s to
    load; a velocity-level controller never needs them.
    """
    global _KERNEL
    if _KERNEL is None:
        from wbc.model import _dynamics_kernel

        _KERNEL = _dynamics_kernel
    return _KERNEL


_KERNEL: Any = None


class _RobotTerms:
    """What the torque level reuses between ticks for one robot."""

    def __init__(self, robot: MobileManipulator) -> None:
        self.data = robot.model.createData()  # for CRBA/RNEA only
        self.default_weight = 1.0 / robot.motor_torque_limit**2
        self.default_weight.setflags(write=False)  # shared: reused as it is
        self.nu = robot.nu
        # (W's bytes, M*, N, W if read-only) while M_bar is constant
        self.actuation: (
            tuple[bytes, np.ndarray, np.ndarray, np.ndarray | None] | None
        ) = None
        self.weights: _WeightCache | None = None
        # S constant (no steered wheel): M_bar = S^T M is too, and S_dot u = 0
        constant = robot._motor_rate_map_constant
        self.constant_M_bar = None if constant is None else constant.T  # read-only
        self.zero_drift = robot._zero_velocity
        # S's possibly non-zero entries (_dynamics_kernel.pattern), on first use
        self.columns: np.ndarray | None = None
        # _dynamics_kernel.reduce_terms (S constant), on first use
        self.reduce_terms: Any = None
        # M_bar's independent blocks (steered bases; actuation_blocks), on first use
        self.actuation_blocks: ActuationBlocks | None = None
        self.actuation_blocks_found = False  # (None found: the dense functions)
        # dt C of read-only rows on u (the same each tick): id -> (C, dt, dt C)
        self.scaled_rows: dict[int, tuple[np.ndarray, float, np.ndarray]] = {}


_ROBOT_TERMS: weakref.WeakKeyDictionary[MobileManipulator, _RobotTerms] = (
    weakref.WeakKeyDictionary()
)


_last_terms: tuple[weakref.ref[MobileManipulator], _RobotTerms] | None = None


def _robot_terms(robot: MobileManipulator) -> _RobotTerms:
    global _last_terms
    last = _last_terms
    if last is not None and last[0]() is robot:  # the common case: one robot
        return last[1]
    terms = _ROBOT_TERMS.get(robot)
    if terms is None:
        terms = _ROBOT_TERMS[robot] = _RobotTerms(robot)
    _last_terms = (weakref.ref(robot), terms)
    return terms


def actuation(
    terms: _RobotTerms, robot: MobileManipulator, M_bar: np.ndarray, weight: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    r""":math:`\bar M^\star` and N, reused while :math:`\bar M` is constant."""
    constant = robot.platform.n_steered == 0  # then S, hence M_bar, are constant
    cached = terms.actuation
    if constant and cached is not None and cached[3] is weight:  # read-only: same
        return cached[1], cached[2]
    key = weight.tobytes()
    if constant and cached is not None and cached[0] == key:
        return cached[1], cached[2]
    if M_bar.shape[0] == M_bar.shape[1]:  # not over-actuated: M* = M_bar^-1
        M_star = np.linalg.inv(M_bar)
        N = np.zeros((M_bar.shape[1], 0))
    else:
        found = None if constant else blocked_actuation(terms, robot, M_bar, weight)
        if found is None:
            M_star = weighted_inverse(M_bar, weight)
            N = null_space(M_bar)
        else:
            M_star, N = found
    if constant:
        terms.actuation = (key, M_star, N, None if weight.flags.writeable else weight)
    return M_star, N


def fast_reduced_dynamics(state: RobotState) -> ReducedDynamics:
    r""":func:`wbc.model.dynamics.reduced_dynamics`, on a pinocchio Data of its own.

    The same terms (CRBA and one RNEA with :math:`\ddot q = \dot S u`); the
    robot's shared Data, and so the state's kinematics, are left untouched.
    Computed once per state: the terms (read-only) are stored as
    :attr:`RobotState.computed_dynamics` and returned from there on later
    calls, so a torque-level tick has one CRBA and one RNEA, shared with the
    constraints that read them (:class:`~wbc.constraints.JointPositionLimit`).

    With S constant, A, Ā and n̄ are one compiled call
    (:func:`wbc.model._dynamics_kernel.reduce_terms`; TIAGo: 7.7 -> 6.4 µs
    above the state, of which CRBA and RNEA ~3.3, v = S u ~0.9): Ā the same
    floats as numpy's there, n̄ summed in S's pattern order (BLAS's order may
    give other last bits, ≤ 1e-16 relative). With steered wheels numpy's
    products are kept: there the kernel's order gives other last bits of Ā
    and n̄ (≤ 2e-15 relative on the steered presets), which ill-conditioned
    ticks amplify (trike_panda's closed form: commands up to 5e-11 relative).
    """
    cached = getattr(state, "_dynamics", None)
    if cached is not None:
        return cached
    if getattr(state, "_raw_dynamics", None) is not None:  # the lean tick's
        return state._wrap_raw_dynamics()
    robot = state.robot
    last = _last_terms  # _robot_terms(robot), its common case inlined
    terms = last[1] if last is not None and last[0]() is robot else _robot_terms(robot)
    q = state.q
    A = pin.crba(robot.model, terms.data, q)  # a copy; its upper triangle is valid
    M_bar = terms.constant_M_bar
    if M_bar is not None:  # S constant: S_dot u = 0; the products compiled
        reduce_terms = terms.reduce_terms
        if reduce_terms is None:
            reduce_terms = _reduce_terms(terms, robot)
        bias = pin.rnea(robot.model, terms.data, q, state.v, terms.zero_drift)
        nu = terms.nu
        out = np.empty((nu + 1, nu))  # [A_bar; n_bar]: one array, made read-only
        reduce_terms(A, bias, state.S, terms.columns, out)  # A made symmetric
        A.setflags(write=False)
        out.setflags(write=False)
        A_bar = out[:nu]  # (views of a read-only array: read-only)
        n_bar = out[nu]
    else:  # steered: numpy's products, whose order the kernel does not follow
        # everywhere (BLAS adds some columns of A S in 8 lanes: other last bits)
        model, data, S = robot.model, terms.data, state.S
        bias = pin.rnea(model, data, q, state.v, state.drift_joint_acceleration)
        kernel = _dynamics_kernel()
        kernel.mirror_upper(A)  # symmetric
        A_bar = S.T.dot(A.dot(S))
        kernel.symmetrise(A_bar)  # (A_bar + A_bar^T) / 2
        n_bar = S.T.dot(bias)
        M_bar = state.motor_rate_map.T
        A.setflags(write=False)
        A_bar.setflags(write=False)
        n_bar.setflags(write=False)
    dyn = state._dynamics = _new_tuple(ReducedDynamics, (A, A_bar, n_bar, M_bar))
    return dyn


def _reduce_terms(terms: _RobotTerms, robot: MobileManipulator) -> Any:
    """The compiled Ā, n̄ (S constant) and S's pattern, kept on ``terms``.

    The kernel's one compiled signature is called without numba's dispatch
    (its type checks, ~0.2 µs): the arrays fast_reduced_dynamics passes are
    of those types by construction (CRBA's and RNEA's float64 C arrays, the
    robot's read-only S, the pattern, a new float64 array).
    """
    kernel = _dynamics_kernel()
    terms.columns = kernel.pattern(robot._S_template, robot._flat_maps)
    function = terms.reduce_terms = entry_point(kernel.reduce_terms)
    return function


_new_tuple: Any = tuple.__new__  # ReducedDynamics(...) without its __new__'s frame


class Evaluated(NamedTuple):
    """What the tasks and constraints returned for a tick, already called.

    A caller that has evaluated them (the weighted QP's fast tick, when it
    hands the tick over to the reference path) passes them on so that no
    task or constraint is called twice in a tick.
    """

    wrenches: tuple[ExternalWrench, ...] | None  # torque level, else None
    task_values: list[tuple[np.ndarray, np.ndarray]]  # (J, b) per task
    bounds: list[Bounds | None]  # compute_bounds per constraint


class Formulation:
    r"""Rows and parametrisation of one tick (see module docstring).

    Args:
        state: The robot state.
        tasks: Tasks (and potentials).
        constraints: Hard constraints.
        dt: Tick length [s].
        level: ``"velocity"`` or ``"torque"``.
        torque_weight: W of the torque distribution, shape (n_motors,);
            default :math:`1/\Gamma_{max}^2`.
        evaluated: The tasks' and constraints' values of this tick when the
            caller already has them (:class:`Evaluated`); computed if None.
    """

    def __init__(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
        level: Level,
        torque_weight: np.ndarray | None = None,
        *,
        evaluated: Evaluated | None = None,
    ) -> None:
        robot = state.robot
        self._evaluated = evaluated
        self.state, self.level, self.dt = state, level, dt
        self.nu, self.n_motors = robot.nu, robot.n_motors
        self._robot_terms = terms = _robot_terms(robot)
        self._terms = terms if level == "torque" else None
        self.torque_weight = (
            terms.default_weight if torque_weight is None else torque_weight
        )
        self.dynamics: ReducedDynamics | None = None
        self.wrenches: tuple[ExternalWrench, ...] = ()
        self.n_null = 0  # columns of N (torque distribution)
        self._Z: np.ndarray | None = None
        self._weights: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._stacked: tuple[np.ndarray, np.ndarray, np.ndarray, list[int]] | None = (
            None
        )
        if level == "velocity":
            self.nx = self.nz = self.nu
            self._contact_force: np.ndarray | None = None
        else:
            self._setup_torque(state, tasks)
        self.tasks = self._all_task_rows(tasks)
        self._blocks: list[tuple[Constraint, Bounds]] = []
        self.all_bounds: list[Bounds | None] = []  # compute_bounds per constraint
        self.rows = self._constraint_rows(constraints)
        self._inequalities: list[InequalityRows] | None = None

    @property
    def Z(self) -> np.ndarray:
        """The map x = x0 + Z z, shape (nx, nz) (identity at velocity level)."""
        if self._Z is None:
            if self.level == "velocity":
                self._Z = np.eye(self.nx)
            else:
                Z = np.zeros((self.nx, self.nz))
                Z[: self.nu, : self.nu] = np.eye(self.nu)
                Z[self.nu :] = self.torque_map
                self._Z = Z
        return self._Z

    @property
    def x0(self) -> np.ndarray:
        """The offset of x = x0 + Z z, shape (nx,) (zero at velocity level)."""
        if self.level == "velocity":
            return np.zeros(self.nx)
        return np.concatenate([np.zeros(self.nu), self.torque_offset])

    @property
    def stacked_tasks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
        r"""Every task's rows stacked: :math:`\bar J` (k, nu), b (k,), weights (k,).

        The last item holds the first row of each task (``len(tasks) + 1``
        entries). Computed once per tick and read-only.
        """
        stacked = self._stacked
        if stacked is None:
            tasks = self.tasks
            starts = [0]
            if not tasks:
                J, b, w = np.zeros((0, self.nu)), np.zeros(0), np.zeros(0)
            elif len(tasks) == 1:
                J, b = tasks[0].jacobian, tasks[0].b
                starts.append(b.shape[0])
                w = self._stacked_weights()[0]
            else:
                jacobians, targets = [], []
                total = 0
                for rows in tasks:
                    jacobians.append(rows.jacobian)
                    targets.append(rows.b)
                    total += rows.b.shape[0]
                    starts.append(total)
                J = np.concatenate(jacobians)
                b = np.concatenate(targets)
                w = self._stacked_weights()[0]
            stacked = self._stacked = (J, b, w, starts)
        return stacked

    @property
    def sqrt_weights(self) -> np.ndarray:
        """Square roots of the stacked task weights, shape (k,) (read-only)."""
        return self._stacked_weights()[1]

    @property
    def sqrt_weight_column(self) -> np.ndarray:
        """:attr:`sqrt_weights` as a column, shape (k, 1) (read-only)."""
        return self._stacked_weights()[2]

    def _stacked_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stacked weights and their square roots, reused while the tasks keep theirs.

        Task weights are read-only arrays (:attr:`wbc.tasks.Task.weight`), so
        the same array objects mean the same values; a writeable one (a task
        not derived from Task) is never reused.
        """
        if self._weights is not None:
            return self._weights
        weights = tuple([rows.weight for rows in self.tasks])
        key = tuple(map(id, weights))  # valid while the cache holds the arrays
        terms = self._robot_terms
        cached = terms.weights
        if cached is not None and cached[0] == key:
            self._weights = (cached[2], cached[3], cached[4])
            return self._weights
        w = np.concatenate(weights) if weights else np.zeros(0)
        root = np.sqrt(w)
        w.setflags(write=False)
        root.setflags(write=False)
        column = root[:, None]
        if not any(weight.flags.writeable for weight in weights):
            terms.weights = (key, weights, w, root, column)
        self._weights = (w, root, column)
        return w, root, column

    @property
    def contact_force(self) -> np.ndarray:
        r""":math:`\bar B^T f_c` on u, shape (nu,)."""
        if self._contact_force is None:
            self._contact_force = np.zeros(self.nu)
        return self._contact_force

    # ------------------------------------------------------------ torque level
    def _setup_torque(self, state: RobotState, tasks: Sequence[Task]) -> None:
        nu, n_m = self.nu, self.n_motors
        robot = state.robot
        dyn = fast_reduced_dynamics(state)
        self.dynamics = dyn
        evaluated = self._evaluated
        if evaluated is not None and evaluated.wrenches is not None:
            self.wrenches = evaluated.wrenches
        else:
            self.wrenches = gathered_wrenches(tasks, state)
        self._contact_force = None
        if self.wrenches:
            self._contact_force = state.S.T @ generalized_wrench_force(
                state, self.wrenches
            )
        self.M_star, N = self._actuation(robot, dyn.M_bar)  # (n_m, nu), (n_m, n_null)
        self.n_null = N.shape[1]
        self.nx = nu + n_m
        self.nz = nu + self.n_null
        n_bar = (
            dyn.n_bar
            if self._contact_force is None
            else dyn.n_bar + (self._contact_force)
        )
        self.torque_offset = self.M_star.dot(n_bar)  # Γ at u_dot = 0, (n_m,)
        self.torque_map = self.M_star.dot(dyn.A_bar)  # (n_m, nu)
        if self.n_null:
            self.torque_map = np.hstack([self.torque_map, N])  # (n_m, nz)

    def _actuation(
        self, robot: MobileManipulator, M_bar: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        r""":math:`\bar M^\star` and N, reused while :math:`\bar M` is constant."""
        terms = self._terms
        assert terms is not None
        return actuation(terms, robot, M_bar, self.torque_weight)

    # ------------------------------------------------------------ rows
    def _all_task_rows(self, tasks: Sequence[Task]) -> list[TaskRows]:
        """:meth:`_task_rows` of every task, in one loop (the hot path)."""
        state, nx = self.state, self.nx
        velocity = self.level == "velocity"
        out = []
        if self._evaluated is not None:
            for task, (J, b) in zip(tasks, self._evaluated.task_values, strict=True):
                if type(J) is not np.ndarray or J.dtype != np.float64:
                    J = np.asarray(J, dtype=float)
                if type(b) is not np.ndarray or b.dtype != np.float64:
                    b = np.asarray(b, dtype=float)
                out.append(TaskRows(task, J, b, task.weight, nx))
            return out
        for task in tasks:
            J = task.compute_jacobian(state)  # (k, nu)
            if type(J) is not np.ndarray or J.dtype != np.float64:
                J = np.asarray(J, dtype=float)
            if velocity:
                b = task.compute_desired_velocity(state)
            else:
                b = task.compute_desired_acceleration(state) - task.compute_drift(state)
            if type(b) is not np.ndarray or b.dtype != np.float64:
                b = np.asarray(b, dtype=float)
            out.append(TaskRows(task, J, b, task.weight, nx))
        return out

    def _task_rows(self, task: Task) -> TaskRows:
        state = self.state
        J = task.compute_jacobian(state)  # (k, nu)
        if type(J) is not np.ndarray or J.dtype != np.float64:
            J = np.asarray(J, dtype=float)
        if self.level == "velocity":
            b = task.compute_desired_velocity(state)
        else:
            b = task.compute_desired_acceleration(state) - task.compute_drift(state)
        if type(b) is not np.ndarray or b.dtype != np.float64:
            b = np.asarray(b, dtype=float)
        return TaskRows(task, J, b, task.weight, self.nx)

    def _constraint_rows(self, constraints: Sequence[Constraint]) -> ConstraintRows:
        state, dt = self.state, self.dt
        velocity = self.level == "velocity"
        C_list, lower_list, upper_list = [], [], []
        owners: list[Constraint] = []
        starts = [0]
        given = None if self._evaluated is None else self._evaluated.bounds
        self.all_bounds = every = [] if given is None else given
        for i, constraint in enumerate(constraints):
            if given is None:
                bounds = constraint.compute_bounds(state, dt)
                every.append(bounds)
            else:
                bounds = given[i]
            if bounds is None or bounds.C.shape[0] == 0:
                continue
            C, lower, upper, var = bounds
            if velocity:
                if var == "torque":
                    continue  # torque rows do not apply at velocity level
                if var == "u_dot":  # u_dot = (u - u_prev) / dt
                    shift = C.dot(state.u) / dt
                    C, lower, upper = C / dt, lower + shift, upper + shift
            elif var == "torque":  # Γ = Γ_0 + torque_map z
                if is_identity_rows(C):  # every torque (MotorTorqueLimit)
                    shift, C = self.torque_offset, self.torque_map
                else:
                    shift, C = C.dot(self.torque_offset), C.dot(self.torque_map)
                lower, upper = lower - shift, upper - shift
            else:
                if var == "u":  # u = u_prev + dt u_dot
                    shift = C.dot(state.u)
                    C, lower, upper = self._scaled(C, dt), lower - shift, upper - shift
                if self.n_null:
                    C = np.hstack([C, np.zeros((C.shape[0], self.n_null))])
            self._blocks.append((constraint, bounds))
            owners.append(constraint)
            C_list.append(C)
            lower_list.append(lower)
            upper_list.append(upper)
            starts.append(starts[-1] + C.shape[0])
        if not owners:
            empty = np.zeros(0)
            return ConstraintRows(np.zeros((0, self.nz)), empty, empty, [], starts)
        if len(owners) == 1:
            return ConstraintRows(
                C_list[0], lower_list[0], upper_list[0], owners, starts
            )
        return ConstraintRows(
            np.concatenate(C_list),
            np.concatenate(lower_list),
            np.concatenate(upper_list),
            owners,
            starts,
        )

    def _scaled(self, C: np.ndarray, dt: float) -> np.ndarray:
        """``dt * C``, made once for read-only rows (a constraint's constant C)."""
        cache = self._robot_terms.scaled_rows
        found = cache.get(id(C))
        if found is not None and found[0] is C and found[1] == dt:
            return found[2]
        scaled = dt * C
        if not C.flags.writeable:  # the same values while the cache holds C
            scaled.setflags(write=False)
            if len(cache) > 16:
                cache.clear()
            cache[id(C)] = (C, dt, scaled)
        return scaled

    @property
    def inequalities(self) -> list[InequalityRows]:
        r"""Each constraint as one-sided rows on x, :math:`G x \le h`."""
        if self._inequalities is None:
            self._inequalities = [self._x_rows(c, b) for c, b in self._blocks]
        return self._inequalities

    def _x_rows(self, constraint: Constraint, bounds: Bounds) -> InequalityRows:
        C, lower, upper, var = bounds
        u_prev = self.state.u
        if self.level == "velocity":
            if var == "u_dot":
                shift = (C @ u_prev) / self.dt
                C, lower, upper = C / self.dt, lower + shift, upper + shift
            G_x = C
        else:
            G_x = np.zeros((C.shape[0], self.nx))
            if var == "u":
                G_x[:, : self.nu] = self.dt * C
                shift = C @ u_prev
                lower, upper = lower - shift, upper - shift
            elif var == "u_dot":
                G_x[:, : self.nu] = C
            else:
                G_x[:, self.nu :] = C
        up, low = np.isfinite(upper), np.isfinite(lower)
        return InequalityRows(
            constraint,
            np.vstack([G_x[up], -G_x[low]]),
            np.concatenate([upper[up], -lower[low]]),
        )

    # ------------------------------------------------------------ results
    def x_of(self, z: np.ndarray) -> np.ndarray:
        """x = x0 + Z z."""
        if self.level == "velocity":
            return z
        torque = self.torque_offset + self.torque_map.dot(z)
        return np.concatenate([z[: self.nu], torque])

    def z_of(self, x: np.ndarray) -> np.ndarray:
        r"""z with x = x0 + Z z, for an x that satisfies eq. (25).

        γ is read off the torques: :math:`N^T(\Gamma - \bar M^\star\bar A\dot u -
        \Gamma_0)` (N orthonormal).
        """
        if self.level == "velocity":
            return x
        u_dot = x[: self.nu]
        if not self.n_null:
            return u_dot
        N = self.torque_map[:, self.nu :]
        rest = x[self.nu :] - self.torque_offset - self.torque_map[:, : self.nu] @ u_dot
        return np.concatenate([u_dot, N.T @ rest])

    def split(
        self, x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(u, u_dot, torque)`` from x (u_dot, torque None at velocity level)."""
        if self.level == "velocity":
            return x, None, None
        u_dot, torque = x[: self.nu], x[self.nu :]
        return self.state.u + self.dt * u_dot, u_dot, torque

    def residuals(self, x: np.ndarray) -> dict[str, float]:
        r"""Task name -> :math:`\|A x - b\|` (unweighted)."""
        if not self.tasks:
            return {}
        J, b, _, starts = self.stacked_tasks
        norms = residual_norms(J.dot(x[: self.nu]) - b, starts)
        return residual_mapping([rows.task for rows in self.tasks], norms)

    def violations(self, x: np.ndarray) -> dict[str, float]:
        """Constraint name -> largest :math:`(Gx - h)_i`."""
        out: dict[str, float] = {}
        for rows in self.inequalities:
            value = float(np.max(rows.G @ x - rows.h, initial=-np.inf))
            name = rows.constraint.name
            out[name] = max(value, out.get(name, -np.inf))
        return out

    def active(self, x: np.ndarray, tolerance: float = 1e-7) -> tuple[str, ...]:
        """Names of constraints with a row within ``tolerance`` of its bound."""
        return tuple(name for name, v in self.violations(x).items() if v > -tolerance)

    def active_z(self, z: np.ndarray, tolerance: float = 1e-7) -> tuple[str, ...]:
        """:meth:`active` at the point x0 + Z z, from the rows on z."""
        return tuple(n for n, v in self.rows.violations(z).items() if v > -tolerance)
