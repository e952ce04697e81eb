r"""The weighted QP's fast steady tick: one workspace, one compiled call.

:class:`FastTick` holds what the ticks of one
:class:`~wbc.controllers.weighted_qp.WeightedQPController` share while its
problem keeps its structure: the same task and constraint objects, the same
task weights (read-only arrays), the same row counts and variables, the same
robot. A tick then

1. calls the tasks and constraints exactly as
   :class:`~wbc.controllers.formulation.Formulation` does (same calls, same
   order: dynamics and wrenches first at torque level);
2. copies their rows into preallocated arrays (a constraint's C only when it
   is another array than last tick, or a writeable one);
3. hands them to :func:`~wbc.controllers._fast_kernel.weighted_tick`, which
   forms and solves the problem and checks the answer in one call;
4. builds the Command and Status (messages only when a joint starts past
   its limit).

Whenever the kernel cannot finish the tick by itself (neither the last
active set, nor the unconstrained optimum, nor a few working-set changes
give the optimum, so a QP solver must take it; near-singular rows that need
the SVD; a row broken; NaN) or
the structure changed, the tick goes to the reference path
(:meth:`~wbc.controllers.qp_controller.QPController._compute_formulation`)
with the values already computed (:class:`~wbc.controllers.formulation.Evaluated`),
so no task is called twice. The reference path also keeps the backend's
active set up to date, which the next fast tick reads.

Over-actuated bases at torque level: z = (u_dot, gamma), the torques
:math:`\Gamma = \Gamma_0 + T\dot u + N\gamma` with N a basis of
:math:`\ker\bar M` (the torque distribution). Not covered (always the
reference path): writeable task weights.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from functools import partial
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import pinocchio as pin

from wbc._compiled import entry_point
from wbc.constraints._dynamics_free import DYNAMICS_FREE
from wbc.constraints.constraint import Bounds, Constraint, is_identity_rows
from wbc.constraints.joint_position_limit import JointPositionLimit
from wbc.controllers import _fast_kernel as kernel
from wbc.controllers.command import Command, Level, Status, steady_result
from wbc.controllers.formulation import (
    Evaluated,
    Formulation,
    _robot_terms,
    actuation,
    fast_reduced_dynamics,
    gathered_wrenches,
    residual_mapping,
    same_problem,
    wrench_tasks,
)
from wbc.controllers.qp_controller import ACTIVE_TOLERANCE as _ACTIVE_TOLERANCE
from wbc.controllers.qp_controller import SOLUTION_TOLERANCE as _SOLUTION_TOLERANCE
from wbc.model.dynamics import ExternalWrench, generalized_wrench_force
from wbc.model.robot import MobileManipulator
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task

if TYPE_CHECKING:
    from wbc.controllers.weighted_qp import WeightedQPController

KEY = "weighted"  # the backend key of the weighted QP (solve_bounded)
_EMPTY_1 = np.zeros(0)
_EMPTY_2 = np.zeros((0, 0))
_NO_GUESS_INTS = np.array([1, -1, -1], dtype=np.int64)  # a = 1, active = side = -1
_SKIP = -1  # a constraint block that does not apply (torque rows at velocity level)
_ABSENT = -2  # a constraint that gave no rows when the workspace was made
_WRITTEN = object()  # a task's rows or constraint's bounds written in place
_HOT, _SEARCHED = kernel.HOT, kernel.SEARCHED
_INF = math.inf
_NEVER = object()  # no Bounds is this: the lean tick's checks then go to _pack
# a task's weight as kept (a task that writes in place is of a type of ours: its
# _weight is what its weight property gives)
_weight_of = operator.attrgetter("_weight")
# the controller's settings the kernel reads (with dt: see FastTick._set_params)
_settings_of = operator.attrgetter(
    "damping", "singular_threshold", "regularization", "torque_regularization"
)


class FastTick:
    """Workspace of the steady tick, made from a tick's reference formulation.

    ``supported`` is False for a problem the fast tick does not cover (see
    the module docstring): the controller then keeps the reference path
    while the tasks and constraints stay the same (:meth:`matches`).
    ``stale`` becomes True when a tick finds another structure (rows,
    variables, weights): the controller makes a new workspace.
    """

    def __init__(
        self,
        f: Formulation,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
    ) -> None:
        robot = f.state.robot
        self.robot: MobileManipulator = robot
        self.tasks = tuple(tasks)
        self.constraints = tuple(constraints)
        self.stale = False
        self.solved = [0, 0, 0, 0]  # ticks solved here, by code (HOT ... SEARCHED)
        self.handed_over = 0  # ticks the kernel handed to the reference path
        self.weights = tuple(rows.weight for rows in f.tasks)
        self.terms = _robot_terms(robot)
        # the tasks that may model contact wrenches (Task's own method gives none)
        self.wrench_tasks = wrench_tasks(self.tasks)
        self.supported = not any(w.flags.writeable for w in self.weights)
        if self.supported:
            self._make(f)

    def _make(self, f: Formulation) -> None:
        self.level = f.level
        self.torque = f.level == "torque"
        self.weight_checked: object = None  # a read-only torque weight, checked
        # (weight, M*, N or (0, 0)) kept while M_bar is constant (no steering)
        self.acting: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.constant_actuation = self.robot.platform.n_steered == 0
        self.run_checked: Any = (
            kernel.weighted_tick if self.torque else kernel.weighted_velocity_tick
        )
        self.run: Any = entry_point(self.run_checked)  # (see tick)
        self.task_rows = tuple(rows.b.shape[0] for rows in f.tasks)
        nu = self.nu = f.nu
        self.nz = f.nz  # nu + the torque distribution (over-actuated, torque level)
        self.n_motors = f.n_motors
        k = sum(self.task_rows)
        self.J = np.zeros((k, nu))
        self.task_starts = np.cumsum((0,) + self.task_rows, dtype=np.int64)
        # per task: its weight, J's and b's shapes, its rows in J
        self.task_plan = tuple(
            (w, (k_i, nu), (k_i,), slice(int(a), int(a) + k_i))
            for w, k_i, a in zip(
                self.weights, self.task_rows, self.task_starts[:-1], strict=True
            )
        )
        self.J_sources: list[object] = [None] * len(self.task_rows)
        # constraint blocks: per constraint its kind (or _SKIP/_ABSENT), rows, var
        width = max(nu, f.n_motors)
        kinds: list[int] = []
        starts = [0]
        # per constraint: kind, rows, variable, (rows,)
        expected: list[tuple[int, int, str, tuple[int]]] = []
        self.jpl_blocks: list[int] = []
        self.owners: list[Constraint] = []
        for constraint, bounds in zip(self.constraints, f.all_bounds, strict=True):
            if bounds is None or bounds.C.shape[0] == 0:
                expected.append((_ABSENT, 0, "", (0,)))
                continue
            C, _, _, var = bounds
            kind = self._kind(var, C)
            expected.append((kind, C.shape[0], var, (C.shape[0],)))
            if kind == _SKIP:
                continue
            if isinstance(constraint, JointPositionLimit):
                self.jpl_blocks.append(len(kinds))
            kinds.append(kind)
            starts.append(starts[-1] + C.shape[0])
            self.owners.append(constraint)
        self.expected = tuple(expected)
        # per constraint: its block, or -1 (no rows on this level's variables)
        block_of: list[int] = []
        for kind, *_ in expected:
            block_of.append(len(block_of) - block_of.count(-1) if kind >= 0 else -1)
        self.block_of = tuple(block_of)
        m = starts[-1]
        self.m = m
        self.key = (KEY, self.nz, m)  # of the backend's active set
        nb = len(kinds)
        self.C_raw = np.zeros((m, width))
        # the kernel's packed arguments (see _fast_kernel.weighted_tick)
        self.floats = floats = np.zeros(2 * k + 2 * m + kernel.N_PARAMS)
        self.b = floats[:k]
        if k:
            floats[k : 2 * k] = np.sqrt(np.concatenate(self.weights))
        self.lower_raw = floats[2 * k : 2 * k + m]
        self.upper_raw = floats[2 * k + m : 2 * k + 2 * m]
        self.params = floats[2 * k + 2 * m :]
        self.ints_static = np.concatenate(
            [[nb, len(self.task_rows)], self.task_starts, kinds, starts]
        ).astype(np.int64)
        self.ints = np.concatenate([self.ints_static, _NO_GUESS_INTS])
        # excess, flags (nb each), residual norms, a, rows found, their sides
        self.norms_end = 2 * nb + len(self.task_rows)
        self.norms_span = slice(2 * nb, self.norms_end)
        self.out = np.zeros(self.norms_end + 1 + 2 * m)
        self.nb = nb
        self.block_slices = tuple(
            slice(a, b) for a, b in zip(starts[:-1], starts[1:], strict=True)
        )
        self.bound_sources: list[tuple[object, object, object]] = [
            (None, None, None)
        ] * len(kinds)
        # per block: a Bounds of read-only arrays checked and copied (see _pack)
        self.steady_bounds: list[object] = [None] * len(kinds)
        names = [owner.name for owner in self.owners]
        self.unique_names = len(set(names)) == len(names)
        self.settings: tuple[float, ...] = ()  # (_settings_of the controller)
        self.dt = math.nan
        self.guess: object = None
        self.active_names: dict[int, tuple[str, ...]] = {}  # see _active_from
        self._make_writers(f)
        # the steady tick compute_command calls: the lean torque tick if it applies
        self.steady = self.steady_tick
        self.expected_bounds: list[object] | None = None  # (the lean tick's)
        if self._lean_applies():
            self.steady = self.lean_torque_tick
            self.run_reduced: Any = entry_point(kernel.weighted_reduced_tick)
            self.task_rows_out = tuple(self.task_writers)
            self.n_tasks = len(self.tasks)
            self.n_constraints = len(self.constraints)
            self.model = self.robot.model
            self.default_weight = self.terms.default_weight
            self.written: list[Any] = [_WRITTEN] * self.n_tasks
            self.expected_bounds = [_NEVER] * self.n_constraints
            # the dynamics before the constraints (as the steady tick) unless
            # every one is of a type that never reads them (computed_dynamics)
            self.dynamics_first = not all(
                type(constraint) in DYNAMICS_FREE for constraint in self.constraints
            )

    def _make_writers(self, f: Formulation) -> None:
        """The tasks and constraints that write their rows in place (velocity level).

        Their constant parts (a constraint's C, a posture's J) are copied here
        once, from the reference tick; per tick only what changes is written.
        """
        # per task (writer, J rows, b rows) or None; per constraint
        # (writer, lower, upper, C) or None; () when none writes
        self.task_writers: tuple[Any, ...] = ()
        self.bound_writers: tuple[Any, ...] = ()
        task_writers: list[Any] = []
        for task, rows, (_, _, _, where) in zip(
            self.tasks, f.tasks, self.task_plan, strict=True
        ):
            writer = (
                task._torque_row_writer()
                if self.torque
                else task._velocity_row_writer()
            )
            if writer is not None:
                self.J[where] = rows.jacobian  # as the reference gave it (constant?)
                task_writers.append((writer, self.J[where], self.b[where]))
            else:
                task_writers.append(None)
        self.no_writers = (None,) * len(task_writers)
        if any(task_writers):
            self.task_writers = tuple(task_writers)
        if self.torque:  # the limits' rows on u or u_dot: no writers yet
            return
        bound_writers: list[Any] = []
        block = 0
        for constraint, bounds, (kind, *_) in zip(
            self.constraints, f.all_bounds, self.expected, strict=True
        ):
            if kind in (_SKIP, _ABSENT):
                bound_writers.append(None)
                continue
            bound_writer = constraint._bounds_writer() if kind == kernel.AS_IS else None
            where = self.block_slices[block]
            block += 1
            if bound_writer is None:
                bound_writers.append(None)
                continue
            assert bounds is not None
            self.C_raw[where, : self.nu] = bounds.C
            lower, upper = self.lower_raw[where], self.upper_raw[where]
            bound_writers.append((bound_writer, lower, upper, bounds.C))
        if any(bound_writers):
            self.bound_writers = tuple(bound_writers)

    def _lean_applies(self) -> bool:
        """The lean torque tick covers this problem (see :meth:`lean_torque_tick`)."""
        return (
            self.torque
            and self.constant_actuation
            and self.terms.constant_M_bar is not None
            and not self.wrench_tasks
            and bool(self.task_writers)
            and all(writer is not None for writer in self.task_writers)
            and self.terms.reduce_terms is not None  # (S's pattern found)
        )

    def _evaluated(
        self,
        wrenches: tuple[ExternalWrench, ...] | None,
        values: list[Any],
        bounds: list[Any],
    ) -> Evaluated:
        """What the tick evaluated, for the reference path (written rows copied)."""
        if self.task_writers:
            values = [
                (J.copy(), b.copy()) if value is _WRITTEN else value
                for value, (_, _, _, where) in zip(values, self.task_plan, strict=True)
                for J, b in [(self.J[where], self.b[where])]
            ]
        if self.bound_writers:
            bounds = [
                Bounds(writer[3], writer[1].copy(), writer[2].copy(), "u")
                if found is _WRITTEN
                else found
                for found, writer in zip(bounds, self.bound_writers, strict=True)
            ]
        return Evaluated(wrenches, values, bounds)

    def _kind(self, var: str, C: np.ndarray) -> int:
        if not self.torque:
            if var == "u":
                return kernel.AS_IS
            if var == "u_dot":
                return kernel.U_DOT_AT_VELOCITY
            return _SKIP  # torque rows do not apply at velocity level
        if var == "u":
            return kernel.U_AT_TORQUE
        if var == "u_dot":
            return kernel.AS_IS
        return kernel.TORQUE_ALL if is_identity_rows(C) else kernel.TORQUE_ROWS

    def matches(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
    ) -> bool:
        """The same robot, task and constraint objects as the workspace's."""
        return same_problem(self, state, tasks, constraints)

    def steady_tick(
        self,
        controller: WeightedQPController,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> tuple[Command, Status] | Evaluated | None:
        """:meth:`tick` if dt, q and u are finite and the problem matches, else None.

        The controller's ``compute_command`` calls it first; None sends the
        tick to the base class's checks and path (nothing evaluated yet), an
        Evaluated hands it over. A command returned is finite.
        """
        if type(dt) is not float or not 0.0 < dt < math.inf:
            return None
        q, u = state.q, state.u
        if not math.isfinite(q.dot(q) + u.dot(u)) or not self.matches(
            state, tasks, constraints
        ):
            return None
        return self.tick(controller, state, tasks, constraints, dt)

    def lean_torque_tick(
        self,
        controller: WeightedQPController,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> tuple[Command, Status] | Evaluated | None:
        """:meth:`steady_tick` at torque level with less Python in between.

        For an S-constant robot (no steered wheel: M* and N kept), no task
        modelling wrenches and every task writing its rows in place, on a
        :class:`RobotState`, with the torque weight M* was kept for, and
        constraints that give back the Bounds last checked. The same floats
        as :meth:`tick`: the writers, the constraints, then CRBA and RNEA and
        one compiled call that checks q and u, reduces the dynamics as
        :func:`fast_reduced_dynamics` does (kept on the state, wrapped when
        first read: :attr:`RobotState.computed_dynamics`) and solves
        (:func:`~wbc.controllers._fast_kernel.weighted_reduced_tick`). When a
        constraint may read the dynamics (``DYNAMICS_FREE``), they come
        first, from :func:`fast_reduced_dynamics`, as in :meth:`tick`.
        Anything else goes to :meth:`steady_tick` before anything is
        evaluated, or to the reference path after (handed over with what was
        evaluated). A state that is not finite is refused after the writers
        and constraints ran (the kernel checks it): None, and the
        controller's checks name it.
        """
        if (  # steady_tick's checks, same_problem's inlined (one call less)
            type(dt) is not float
            or not 0.0 < dt < _INF
            or state.robot is not self.robot
            or len(tasks) != self.n_tasks
            or len(constraints) != self.n_constraints
            or not all(map(operator.is_, tasks, self.tasks))
            or not all(map(operator.is_, constraints, self.constraints))
        ):
            return self.steady_tick(controller, state, tasks, constraints, dt)
        given = controller.torque_weight
        weight = self.default_weight if given is None else given
        acting = self.acting
        if (
            acting is None
            or acting[0] is not weight
            or not all(map(operator.is_, map(_weight_of, tasks), self.weights))
            or type(state) is not RobotState
            or state._dynamics is not None
            or state._raw_dynamics is not None
        ):
            return self.steady_tick(controller, state, tasks, constraints, dt)
        if self.dynamics_first:  # a constraint may read them (as the steady tick)
            fast_reduced_dynamics(state)
        for writer, J_rows, b_rows in self.task_rows_out:
            writer(state, J_rows, b_rows)
        bounds = []  # (a loop: a comprehension's frame costs ~0.1 us more)
        for constraint in constraints:
            bounds.append(constraint.compute_bounds(state, dt))
        expected = cast("list[object]", self.expected_bounds)  # (set: lean applies)
        if not all(map(operator.is_, bounds, expected)):
            values = self.written.copy()
            if not self._pack(tasks, values, bounds):
                self.stale = True
                return self._evaluated((), values, bounds)
        settings = _settings_of(controller)
        if settings != self.settings or dt != self.dt:
            self._set_params(settings, dt)
        backend = controller.backend
        guess = backend._active_sets.get(self.key)
        if guess is not self.guess:
            self._set_guess(guess)
        nu = self.nu
        z = np.empty(self.nz)
        torques = np.empty(self.n_motors)
        u_next = np.empty(nu)
        out = self.out
        q, u = state.q, state.u
        if state._dynamics is None:  # (no constraint read them)
            terms = self.terms
            model, data = self.model, terms.data
            A = pin.crba(model, data, q)  # a copy; its upper triangle is valid
            bias = pin.rnea(model, data, q, state.v, terms.zero_drift)
            reduced = np.empty((nu + 1, nu))  # [A_bar; n_bar]
            code, alpha, key = self.run_reduced(
                self.J, self.C_raw, self.floats, self.ints, q, u, acting[1], A, bias,
                state.S, terms.columns, reduced, weight, acting[2], z, torques, u_next,
                out,
            )  # fmt: skip
            if code == kernel.NOT_FINITE_STATE:
                return None  # (the controller's checks say which)
            # wrapped as fast_reduced_dynamics stores them when first read
            state._raw_dynamics = (A, reduced, terms.constant_M_bar)  # type: ignore[assignment]  # (M_bar set: lean applies)
        else:
            if not math.isfinite(q.dot(q) + u.dot(u)):
                return None
            dyn = state._dynamics
            code, alpha, key = self.run(
                self.J, self.C_raw, self.floats, self.ints, u, acting[1], dyn.A_bar,
                dyn.n_bar, weight, acting[2], z, torques, u_next, out,
            )  # fmt: skip
        if code < 0:  # (the kernel checked z, so u, and the torques)
            self.handed_over += 1
            return self._evaluated((), self.written.copy(), bounds)
        return self._finish(backend, state, code, alpha, key, z, u_next, torques)

    def tick(
        self,
        controller: WeightedQPController,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> tuple[Command, Status] | Evaluated | None:
        """The tick, or what was evaluated when the reference path must take it.

        Returns None (nothing evaluated yet) if the torque weight is not one the
        workspace covers.
        """
        torque = self.torque
        wrenches: tuple[ExternalWrench, ...] | None = None
        if torque:
            given = controller.torque_weight
            weight = self.terms.default_weight if given is None else given
            if weight is not self.weight_checked:  # (the kernel's entry point: float64)
                if (
                    weight.ndim != 1
                    or not weight.flags.c_contiguous
                    or weight.dtype != np.float64
                ):
                    return None
                if not weight.flags.writeable:  # read-only: checked once
                    self.weight_checked = weight
            dyn = fast_reduced_dynamics(state)
            wrenches = (
                gathered_wrenches(self.wrench_tasks, state) if self.wrench_tasks else ()
            )
        values = self.task_values(state, tasks)
        bounds = self.bounds(state, constraints, dt)
        if not self._pack(tasks, values, bounds):
            self.stale = True
            return self._evaluated(wrenches, values, bounds)
        u = state.u
        settings = _settings_of(controller)
        if settings != self.settings or dt != self.dt:
            self._set_params(settings, dt)
        if torque:
            acting = self.acting
            if acting is None or acting[0] is not weight:
                M_star, N = actuation(self.terms, self.robot, dyn.M_bar, weight)
                if N.shape[1] != self.nz - self.nu:  # M_bar's rank changed
                    self.stale = True
                    return self._evaluated(wrenches, values, bounds)
                M_star, N = np.ascontiguousarray(M_star), np.ascontiguousarray(N)
                acting = (weight, M_star, N if N.size else _EMPTY_2)
                if self.constant_actuation and not weight.flags.writeable:
                    self.acting = acting  # M_bar constant: M* and N too
            M_star, N = acting[1], acting[2]
            n_bar = dyn.n_bar
            if wrenches:
                n_bar = n_bar + state.S.T @ generalized_wrench_force(state, wrenches)
        backend = controller.backend
        guess = backend._active_sets.get(self.key)
        if guess is not self.guess:
            self._set_guess(guess)
        z = np.empty(self.nz)
        out = self.out
        # the compiled entry point when every array's type is certain: the
        # workspace's, a RobotState's u, fast_reduced_dynamics' and actuation()'s
        # float64 C arrays, the weight checked above; else numba's dispatch
        run = self.run if type(state) is RobotState else self.run_checked
        try:
            if torque:
                torques = np.empty(self.n_motors)
                u_next = np.empty(self.nu)
                code, alpha, key = run(
                    self.J, self.C_raw, self.floats, self.ints, u, M_star, dyn.A_bar,
                    n_bar, weight, N, z, torques, u_next, out,
                )  # fmt: skip
            else:
                code, alpha, key = run(
                    self.J, self.C_raw, self.floats, self.ints, u, z, out
                )
        except TypeError:  # an array of another layout: the reference path
            return self._evaluated(wrenches, values, bounds)
        if code < 0:  # (the kernel checked z, so u, and the torques)
            self.handed_over += 1
            return self._evaluated(wrenches, values, bounds)
        if torque:
            return self._finish(backend, state, code, alpha, key, z, u_next, torques)
        return self._finish(backend, state, code, alpha, key, z)

    def _set_params(
        self, settings: tuple[float, float, float, float], dt: float
    ) -> None:
        """The kernel's parameters from the controller's settings and dt [s]."""
        self.settings, self.dt = settings, dt
        params = self.params
        (
            params[kernel.P_DAMPING],
            params[kernel.P_THRESHOLD],
            params[kernel.P_REGULARIZATION],
            params[kernel.P_EPS_TORQUE],
        ) = settings
        params[kernel.P_DT] = dt
        params[kernel.P_SOLUTION_TOL] = _SOLUTION_TOLERANCE
        params[kernel.P_ACTIVE_TOL] = _ACTIVE_TOLERANCE

    def _set_guess(self, guess: tuple[np.ndarray, np.ndarray] | None) -> None:
        """The kernel's ints with the backend's last active set (or none)."""
        self.guess = guess
        self.ints = np.concatenate(
            [self.ints_static, _NO_GUESS_INTS]
            if guess is None
            else [self.ints_static, [len(guess[0])], guess[0], guess[1]]
        ).astype(np.int64)

    def _finish(
        self,
        backend: Any,
        state: RobotState,
        code: int,
        alpha: float,
        key: int,
        z: np.ndarray,
        u_next: np.ndarray | None = None,
        torques: np.ndarray | None = None,
    ) -> tuple[Command, Status]:
        """The backend's bookkeeping, the Command and Status of a solved tick.

        ``u_next`` and ``torques`` at torque level (None at velocity level).
        """
        out = self.out
        self.solved[code] += 1
        if code == _HOT:
            backend.calls += 1
            backend.hot_starts += 1
            backend._warm[KEY] = z
        elif code == _SEARCHED:  # a QP solved here: keep its active set
            backend.calls += 1
            backend._warm[KEY] = z
            self._keep_active_set(backend, out[self.norms_end :])
        else:
            backend.forget_active_set(KEY, self.nz, self.m)
        active: tuple[str, ...] = ()
        if key:
            known = self.active_names.get(key)
            if known is None:
                known = (
                    self._active_from(key) if key > 0 else self._active(out[: self.nb])
                )
            active = known
        message = ""
        if self.jpl_blocks:
            messages = []
            for block in self.jpl_blocks:
                if out[self.nb + block]:
                    owner = self.owners[block]
                    assert isinstance(owner, JointPositionLimit)
                    past = owner.past_limits(state)
                    if past:
                        messages.append(past)
            message = "; ".join(messages)
        level: Level
        if u_next is None:
            u, level, u_dot = z, "velocity", None
        else:
            u, level = u_next, "torque"
            u_dot = z if self.nz == self.nu else z[: self.nu].copy()
        return steady_result(  # u, level, u_dot, torque; ok, message, alpha_s, ...
            u,
            level,
            u_dot,
            torques,
            not message,
            message,
            alpha if active else 1.0,
            active,
            partial(residual_mapping, self.tasks, out[self.norms_span].tolist()),
        )

    def task_values(self, state: RobotState, tasks: Sequence[Task]) -> list[Any]:
        """The tasks' (J, b), or ``_WRITTEN`` for a task that wrote them in place.

        b is the desired velocity, or at torque level the desired
        acceleration minus the drift.
        """
        writers = self.task_writers
        values: list[Any]
        if self.torque:
            values = []
            for task, writer in zip(tasks, writers or self.no_writers, strict=True):
                if writer is None:
                    J = task.compute_jacobian(state)
                    acceleration = task.compute_desired_acceleration(state)
                    values.append((J, acceleration - task.compute_drift(state)))
                else:
                    writer[0](state, writer[1], writer[2])
                    values.append(_WRITTEN)
        elif writers:
            values = []
            for task, writer in zip(tasks, writers, strict=True):
                if writer is None:
                    J = task.compute_jacobian(state)
                    values.append((J, task.compute_desired_velocity(state)))
                else:
                    writer[0](state, writer[1], writer[2])
                    values.append(_WRITTEN)
        else:
            values = [
                (task.compute_jacobian(state), task.compute_desired_velocity(state))
                for task in tasks
            ]
        return values

    def bounds(
        self, state: RobotState, constraints: Sequence[Constraint], dt: float
    ) -> list[Any]:
        """The constraints' Bounds, or ``_WRITTEN`` where written in place."""
        if not self.bound_writers:
            return [c.compute_bounds(state, dt) for c in constraints]
        bounds: list[Any] = []
        for constraint, writer in zip(constraints, self.bound_writers, strict=True):
            if writer is None:
                bounds.append(constraint.compute_bounds(state, dt))
            else:
                writer[0](state, dt, writer[1], writer[2])
                bounds.append(_WRITTEN)
        return bounds

    def _keep_active_set(self, backend: Any, found: np.ndarray) -> None:
        """Store the active set the kernel found (``[a, rows (m), sides (m)]``).

        In the backend's form (row indices, True at the upper bound), as the
        reference path would after its QP; none active: forgotten.
        """
        a, m = int(found[0]), self.m
        if a == 0:
            backend.forget_active_set(KEY, self.nz, m)
            return
        rows = found[1 : 1 + a].astype(np.int64)
        at_upper = found[1 + m : 1 + m + a] != 0.0
        backend._active_sets[self.key] = (rows, at_upper)

    def _active_from(self, key: int) -> tuple[str, ...]:
        """The names of the blocks whose bit is set in ``key``, kept per key.

        In the reference's order: each name once, where it first appears.
        """
        on = {owner.name for i, owner in enumerate(self.owners) if key >> i & 1}
        names = dict.fromkeys(owner.name for owner in self.owners)  # first seen
        active = tuple(name for name in names if name in on)
        self.active_names[key] = active
        return active

    def _active(self, excess: np.ndarray) -> tuple[str, ...]:
        """Names of the constraints with an active row, in the reference's order."""
        if self.unique_names:  # the common case: a name per block
            return tuple(
                [
                    owner.name
                    for owner, value in zip(self.owners, excess.tolist(), strict=True)
                    if value > -_ACTIVE_TOLERANCE
                ]
            )
        worst: dict[str, float] = {}
        for owner, value in zip(self.owners, excess.tolist(), strict=True):
            name = owner.name
            previous = worst.get(name)
            worst[name] = value if previous is None or value > previous else previous
        return tuple(n for n, v in worst.items() if v > -_ACTIVE_TOLERANCE)

    def _all_in_place(
        self,
        tasks: Sequence[Task],
        values: list[Any],
        bounds: list[Any],
    ) -> bool:
        """True if nothing needs a copy: the steady tick's common case.

        Every task wrote its rows in place with its weight unchanged, and
        every constraint wrote its bounds or gave back the Bounds of
        read-only arrays last checked (:meth:`_pack`'s ``steady_bounds``).
        """
        for task, value, plan in zip(tasks, values, self.task_plan, strict=True):
            # a task that writes in place is of a type of ours: its _weight is
            # what its weight property gives
            if value is not _WRITTEN or task._weight is not plan[0]:
                return False
        steady = self.steady_bounds
        for found, block in zip(bounds, self.block_of, strict=True):
            if found is not _WRITTEN and (block < 0 or found is not steady[block]):
                return False
        return True

    def _pack(
        self,
        tasks: Sequence[Task],
        values: list[tuple[np.ndarray, np.ndarray]],
        bounds: list[Bounds | None],
    ) -> bool:
        """Copy the rows into the workspace; False if the structure changed.

        A task's J, a constraint's C, lower or upper is not copied when it is
        the same read-only array as last tick. With the lean torque tick, also
        what it expects next tick: per constraint the Bounds whose rows the
        workspace holds, or ``_NEVER`` (:meth:`lean_torque_tick`).
        """
        packed = self._pack_rows(tasks, values, bounds)
        expected = self.expected_bounds
        if expected is not None:
            steady = self.steady_bounds
            for i, block in enumerate(self.block_of):
                held = steady[block] if packed and block >= 0 else None
                expected[i] = _NEVER if held is None else held  # (None: checked)
        return packed

    def _pack_rows(
        self,
        tasks: Sequence[Task],
        values: list[tuple[np.ndarray, np.ndarray]],
        bounds: list[Bounds | None],
    ) -> bool:
        """:meth:`_pack` without the lean tick's expectations."""
        if self._all_in_place(tasks, values, bounds):
            return True
        J_all, J_sources = self.J, self.J_sources
        written = bool(self.task_writers)
        try:
            i = 0
            for task, value, (weight, shape, length, where) in zip(
                tasks, values, self.task_plan, strict=True
            ):
                if task.weight is not weight:
                    return False
                i += 1
                if value is _WRITTEN:
                    continue
                J, b = value
                if J.shape != shape or b.shape != length:
                    return False
                if J is not J_sources[i - 1] or J.flags.writeable:
                    J_all[where] = J
                    J_sources[i - 1] = J
                if written:  # the other tasks' b are in place
                    self.b[where] = b
            if not written:
                if len(values) == 1:
                    self.b[...] = values[0][1]
                elif values:
                    np.concatenate([v[1] for v in values], out=self.b)
            block = 0
            sources, steady = self.bound_sources, self.steady_bounds
            for found, (kind, rows, var, span) in zip(
                bounds, self.expected, strict=True
            ):
                if found is _WRITTEN:
                    block += 1
                    continue
                if kind >= 0 and found is not None:  # the same read-only rows?
                    if found is steady[block]:  # the same Bounds (a named tuple)
                        block += 1
                        continue
                    C, lower, upper, variable = found
                    last = sources[block]
                    if (
                        C is last[0]
                        and lower is last[1]
                        and upper is last[2]
                        and variable == var
                        and not C.flags.writeable
                        and not lower.flags.writeable
                        and not upper.flags.writeable
                    ):  # checked and copied when first seen
                        steady[block] = found
                        block += 1
                        continue
                if found is None or found.C.shape[0] == 0:
                    if kind != _ABSENT:
                        return False
                    continue
                C, lower, upper, variable = found
                if kind == _ABSENT or variable != var or C.shape[0] != rows:
                    return False
                if kind == _SKIP:
                    continue
                if lower.shape != span or upper.shape != span:
                    return False
                where = self.block_slices[block]
                last = sources[block]
                if kind == kernel.TORQUE_ALL:
                    if not is_identity_rows(C):
                        return False
                elif C is not last[0] or C.flags.writeable:
                    width = self.n_motors if kind == kernel.TORQUE_ROWS else self.nu
                    if C.shape[1] != width:
                        return False
                    self.C_raw[where, :width] = C
                if lower is not last[1] or lower.flags.writeable:
                    self.lower_raw[where] = lower
                if upper is not last[2] or upper.flags.writeable:
                    self.upper_raw[where] = upper
                sources[block] = (C, lower, upper)
                steady[block] = None  # (another Bounds may come back: check it)
                block += 1
        except (AttributeError, TypeError, ValueError):  # the reference path says
            return False
        return True
