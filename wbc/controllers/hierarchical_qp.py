r"""HierarchicalQPController: strict priorities, one least-squares QP per level.

Levels are the distinct task priorities (0 first). With :math:`x = x_0 + Z_0 z`
(:mod:`wbc.controllers.formulation`), level k solves

.. math::

    \min_{z_k} \|W_k^{1/2}(A_k(x_{k-1} + Z_{k-1}z_k) - b_k)\|^2 + \lambda_k^2\|z_k\|^2
    \quad\text{s.t.}\quad G(x_{k-1} + Z_{k-1}z_k) \le h,

(the damping :math:`\lambda_k^2` acting on the part of the whole command that
level k can still change, so the result does not depend on which optimum the
higher levels returned), then :math:`x_k = x_{k-1} + Z_{k-1}z_k` and
:math:`Z_k = Z_{k-1}\,\mathrm{null}(A_kZ_{k-1})`: every lower level moves
only where :math:`A_k x` keeps its optimum, so it can never increase a higher
level's residual (the "equality" form of the hierarchy, exact since the
optimal :math:`A_k x` is unique). Hard inequalities hold at every level. At
torque level a last level distributes torque
(:math:`\min\|W_\Gamma^{1/2}\Gamma\|`), then a minimum-norm level makes the
command unique.

With no inequality active, level 1 = a task and level 2 =
:math:`\|u - u_0\|_W` equals the closed form of eq. 18 (and eq. 26 with
:math:`W = \bar A`) to rounding.

The SVD of each level's rows (its damping, its damped minimum-norm step and
the null space :math:`Z_k`) does not depend on the constraints: it is
computed once per tick and serves both the constrained pass and the
unconstrained one that :math:`\alpha_s` needs.

How a tick is solved (issues 6 and 7):

- If the unconstrained hierarchy keeps every row (and no level above the
  last is damped) it is the answer: no QP at all.
- Otherwise level by level; a level whose unconstrained step keeps the rows
  takes it. Rows the higher levels already fixed (:math:`CZ_k \approx 0`)
  are dropped from a level's QP (their rounding noise would otherwise be
  scaled to unit rows by the backend).
- A level's QP is solved in whitened coordinates :math:`y = D^{1/2}V^T(s-c)`
  from its SVD, where the Hessian is the identity (the directions of
  :math:`\ker A` get a small :data:`NULL_REGULARIZATION` so it is
  definite). Below the first level s = 0 is feasible and an exact primal
  active set (:func:`projection_active_set`, warm-started by the previous
  tick's working set) solves it. The first level goes to the backend, and
  if the point it returns exceeds a row by more than :data:`ROW_TOLERANCE`
  an exact active set replaces it (primal if s = 0 is feasible, else
  :func:`dual_active_set`), then the unwhitened backend; if none holds the
  rows, the level is solved once more with every bound widened by
  :data:`WIDENING` (rows that meet only to the controller's tolerance in
  their own units, e.g. a relaxation's, can miss by 1e-7 on unit rows when
  their norm is 1e-2); if that fails too the controller relaxes the rows.
- Each QP level's solution is polished to the exact optimum of its own cost
  on its active rows (no bias from the regularisation), and every step is
  checked against all rows.
- Compiled (numba, :mod:`wbc.controllers._hierarchy_kernel`): each level's
  factors, and every level whose free step holds or whose last active set
  (the first level: the rows active at its last optimum; below it: the last
  working set) still gives its optimum, the KKT conditions checked; any
  other level runs the numpy code. Both paths are tested against a frozen
  copy of the pre-compiled controller and a nested lexicographic solve
  (tests/test_hierarchy_reference.py). The compiled pieces have fixed
  signatures (compiled or loaded from numba's cache on import: no tick
  compiles) and write into per-level arrays the controller keeps while the
  structure (level sizes) stays the same (:class:`_LevelBuffers`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from scipy.linalg import lapack

from wbc.constraints.constraint import Bounds, Constraint, is_identity_rows
from wbc.constraints.joint_position_limit import JointPositionLimit
from wbc.controllers import _hierarchy_kernel
from wbc.controllers._hierarchy_kernel import (
    ACTIVE_SET_TOLERANCE,
    BIG,
    FIXED_ROW_TOLERANCE,
    LEVEL_REGULARIZATION,
    MULTIPLIER_TOLERANCE,
    NULL_REGULARIZATION,
    RANK_TOLERANCE,
    ROW_ROUNDING,
    ROW_TOLERANCE,
)
from wbc.controllers.command import steady_command, steady_status
from wbc.controllers.controller import _clock
from wbc.controllers.formulation import (
    ConstraintRows,
    Evaluated,
    Formulation,
    _robot_terms,
    actuation,
    fast_reduced_dynamics,
    gathered_wrenches,
    residual_mapping,
    residual_norms,
    same_objects,
    same_problem,
    wrench_tasks,
)
from wbc.controllers.least_squares import (
    QP_REGULARIZATION,
    adaptive_damping,
    holds,
    largest_fraction_within,
)
from wbc.controllers.qp_controller import (
    ACTIVE_TOLERANCE,
    SOLUTION_TOLERANCE,
    QPController,
    _joints_past_their_limits,
)
from wbc.exceptions import QPBackendError
from wbc.model.dynamics import generalized_wrench_force
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task

if TYPE_CHECKING:
    from wbc.controllers.command import Command, Status

# [unit of the row] the first level's bounds are widened by this when its rows
# have no common point to the solvers' tolerance (a third of the controller's
# SOLUTION_TOLERANCE: the final check still holds)
WIDENING = 3e-8
_EPS = float(np.finfo(float).eps)
_NO_ROWS = np.zeros(0, dtype=np.int64)  # no working set
_NO_BASIS = np.zeros((0, 0))  # the identity, to the compiled level_factors
_NO_C, _NO_VALUES = np.zeros((0, 0)), np.zeros(0)  # no rows, to hierarchy_tick
_NO_ACTIVE = (_NO_ROWS, np.zeros(0, dtype=bool))  # no active rows, likewise
# a task's rows in a plan: its (J, b, weights) views, the (J, b, weights)
# copied last if read-only (else None), their shapes (:class:`_Plan`)
_Slot = tuple[
    tuple[np.ndarray, np.ndarray, np.ndarray],
    list["np.ndarray | None"],
    tuple[tuple[int, int], tuple[int], tuple[int]],
]


def _svd(
    A: np.ndarray, full_matrices: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """U, sigma, V^T as np.linalg.svd (LAPACK gesdd), without numpy's wrapper.

    Called directly, gesdd costs a third of np.linalg.svd on these small
    matrices; if it reports a failure, np.linalg.svd runs (and raises).
    """
    if A.shape[0] and A.shape[1]:
        U, sigma, Vt, info = lapack.dgesdd(
            A, compute_uv=1, full_matrices=int(full_matrices)
        )
        if info == 0:
            return U, sigma, Vt
    return np.linalg.svd(A, full_matrices=full_matrices)  # type: ignore[return-value]


class _Level:
    """One level of the hierarchy: its rows on z and their SVD in the level basis."""

    __slots__ = (
        "name",
        "A_z",
        "b",
        "basis",
        "A",
        "lam2",
        "step_map",
        "V",
        "sigma2",
        "null",
        "n_null",
    )

    def __init__(
        self,
        name: str,
        A_z: np.ndarray,
        b: np.ndarray,
        basis: np.ndarray | None,
        A: np.ndarray,
        lam2: float,
        step_map: np.ndarray,
        V: np.ndarray,
        sigma2: np.ndarray,
        null: np.ndarray,
    ) -> None:
        self.name = name
        self.A_z = A_z  # (m, nz0) rows on z, scaled by sqrt(weight)
        self.b = b  # (m,) right-hand side minus A x0
        self.basis = basis  # (nz0, n_k) Z_{k-1} in z coordinates; None: identity
        self.A = A  # (m, n_k) = A_z @ basis
        self.lam2 = lam2
        self.step_map = step_map  # (n_k, m): damped minimum-norm inverse of A
        self.V = V  # (n_k, n_k) right singular vectors of A
        self.sigma2 = sigma2  # (n_k,) squared singular values, zero-padded
        self.null = null  # (n_k, n_k - rank) orthonormal basis of ker A
        self.n_null = null.shape[1]


class _LevelBuffers:
    """A level's arrays for the compiled ``level_factors``, reused tick after tick.

    One per (level index, rows m, size n_k, nz0); its :class:`_Level` is
    reused too (its name, damping, basis and null space set each tick).
    Arrays of a tick's hierarchy are therefore overwritten by the next tick:
    nothing reads them after the tick (alpha_s reads the hierarchy's own
    ``z_free``).
    """

    __slots__ = ("level", "null", "next", "views", "outputs")

    def __init__(self, m: int, n: int, nz0: int) -> None:
        self.null = np.empty(n * n)  # flat: (n, n_null) in its first entries
        self.next = np.empty(nz0 * n)  # flat: (nz0, n_null) likewise
        self.level = _Level(
            "",
            np.zeros((m, nz0)),
            np.empty(m),
            None,
            np.empty((m, n)),
            0.0,
            np.empty((n, m)),
            np.empty((n, n)),
            np.empty(n),
            self.null[:0].reshape(n, 0),
        )
        # n_null: (null (n, n_null), next basis (nz0, n_null)), views of the above
        self.views: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        level = self.level
        # level_factors' output arrays, in its order
        self.outputs = (
            level.A_z,
            level.b,
            level.A,
            level.step_map,
            level.V,
            level.sigma2,
            self.null,
            self.next,
        )

    def null_views(
        self, n: int, nz0: int, n_null: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """The null space and the next basis, (n, n_null) and (nz0, n_null)."""
        views = self.views.get(n_null)
        if views is None:
            views = self.views[n_null] = (
                self.null[: n * n_null].reshape(n, n_null),
                self.next[: nz0 * n_null].reshape(nz0, n_null),
            )
        return views


class _Plan:
    """The flat arrays of :func:`~wbc.controllers._hierarchy_kernel.hierarchy_tick`.

    Made for one structure (the levels' row counts and widths, nz0) and kept
    while it stays (:meth:`pack` says when it does not). ``rows`` holds each
    level's J, b and weights (copied in each tick; a read-only array that
    comes back is not copied again), ``store`` the levels' arrays (see the
    kernel); the :class:`_Level` views of them are made only when a tick
    reads its levels (:meth:`levels`). The store is overwritten by the next
    tick, as the level buffers are. A level of several tasks holds their
    rows in task-list order (as ``_level_rows`` concatenates them); each
    task's J, b and weights are copied into its own slice of them
    (``slots``), tick after tick.
    """

    __slots__ = (
        "nz0",
        "shapes",
        "views",
        "sources",
        "rows",
        "layout",
        "store",
        "params",
        "settings",
        "out",
        "lam2s",
        "level_views",
        "level_lists",
        "working",
        "working_key",
        "priorities",
        "task_levels",
        "slots",
        "offsets",
        "level",
        "names",
        "flags",
        "torque_level",
        "torque_wanted",
        "packed",
    )

    def __init__(
        self,
        rows: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]],
        nz0: int,
        f: Formulation,
    ) -> None:
        self.nz0 = nz0
        # the formulation's, per task (:meth:`pack_formulation` checks them)
        self.priorities = tuple([t.task.priority for t in f.tasks])
        groups = _level_groups(self.priorities)
        if groups is None:  # (``_level_rows`` made no list of them)
            raise ValueError("priorities not ordered")
        self.task_levels = len(groups)  # the levels of tasks, first in rows
        self.level = f.level
        self.names = [item[0] for item in rows]
        shapes: list[tuple[tuple[int, int], tuple[int], tuple[int]]] = []
        layout = [len(rows), nz0, 0, 0]
        size = store = 0
        for _, J, _, _ in rows:
            m, width = J.shape
            shapes.append(((m, width), (m,), (m,)))
            layout += [m, width, size, store]
            size += m * width + 2 * m
            store += m * (3 * nz0 + 1) + nz0 * (3 * nz0 + 1)
        self.shapes = tuple(shapes)
        self.rows = np.zeros(size)
        self.layout = np.array(layout, dtype=np.int64)
        self.store = np.zeros(store)
        views = []
        for k, ((m, width), _, _) in enumerate(self.shapes):
            start = int(self.layout[_hierarchy_kernel.LAYOUT_HEAD + 4 * k + 2])
            J = self.rows[start : start + m * width].reshape(m, width)
            start += m * width
            views.append(
                (J, self.rows[start : start + m], self.rows[start + m : start + 2 * m])
            )
        self.views = tuple(views)
        # per level: the (J, b, weight) copied last, if read-only (else None)
        self.sources: list[list[np.ndarray | None]] = [[None] * 3 for _ in rows]
        self.slots, self.offsets = self._task_slots(f, groups)
        self.params = np.zeros(2 + len(rows))
        self.settings: tuple[Any, ...] = ()
        self.out = np.zeros(_hierarchy_kernel.OUT_HEAD + 2 * len(rows), dtype=np.int64)
        self.lam2s = np.zeros(len(rows))
        # (level, n_k, rank) -> its _Level of views and its next basis (nz0, n_null)
        self.level_views: dict[tuple[int, int, int], tuple[_Level, np.ndarray]] = {}
        # the (n_k, rank) of the levels built -> their list (of those views)
        self.level_lists: dict[tuple[int, ...], list[_Level]] = {}
        self.working = _NO_ROWS
        self.working_key = -1  # the controller's _working_version it was packed at
        self.flags = (0, 0)  # layout[2:4] as last written
        # torque level: the torque distribution's index (its rows are copied
        # only when a tick builds it: :meth:`pack_torque`), whether the last
        # tick built it, and the levels packed this tick (layout[0])
        self.torque_level = self.task_levels if f.level == "torque" else -1
        self.torque_wanted = True
        self.packed = len(rows)

    def _task_slots(
        self, f: Formulation, groups: _Groups
    ) -> tuple[list[_Slot], list[tuple[int, int]]]:
        """Per task its rows in the plan (views, sources, shapes) and their starts.

        A level's only task has the level's own views and sources; a task of
        a group the slice of the level's rows it is given in ``_level_rows``
        (task-list order), with sources of its own. The starts: its J's and
        its b's in ``rows``.
        """
        slots: list[_Slot | None] = [None] * len(self.priorities)
        offsets: list[tuple[int, int]] = [(0, 0)] * len(self.priorities)
        head = _hierarchy_kernel.LAYOUT_HEAD
        for k, (_, members) in enumerate(groups):
            (m, width), _, _ = self.shapes[k]
            start = int(self.layout[head + 4 * k + 2])
            if len(members) == 1:
                slots[members[0]] = (self.views[k], self.sources[k], self.shapes[k])
                offsets[members[0]] = (start, start + m * width)
                continue
            J, b, weight = self.views[k]
            row = 0
            for i in members:
                n = f.tasks[i].jacobian.shape[0]
                views = (J[row : row + n], b[row : row + n], weight[row : row + n])
                shapes = ((n, width), (n,), (n,))
                slots[i] = (views, [None] * 3, shapes)
                offsets[i] = (start + row * width, start + m * width + row)
                row += n
            if row != m:
                raise ValueError("the level's rows are not its tasks'")
        return cast("list[_Slot]", slots), offsets

    def _forget(self) -> None:
        """No array copied last is known (every level's and task's copied again)."""
        for source in self.sources:
            source[:] = [None] * 3
        for _, source, _ in self.slots:
            source[:] = [None] * 3

    def pack(self, rows: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]) -> bool:
        """Copy the tick's rows in; False if their structure is not the plan's."""
        if len(rows) != len(self.shapes):
            return False
        try:
            for (_, J, b, weight), shape, view, source in zip(
                rows, self.shapes, self.views, self.sources, strict=True
            ):
                for k, given in enumerate((J, b, weight)):
                    if given is source[k]:
                        continue  # the same read-only array as last tick
                    if given.shape != shape[k]:
                        return False
                    view[k][...] = given
                    source[k] = None if given.flags.writeable else given
        except (AttributeError, TypeError, ValueError):  # the level code says
            self._forget()
            return False
        return True

    def pack_formulation(self, f: Formulation) -> bool:
        """:meth:`pack` on the formulation's levels (those of ``_level_rows``).

        The tasks of the plan's priorities, each into its slot of its level's
        rows, then (torque level) the torque distribution and the
        minimum-norm level, as ``_level_rows`` lists them; False if the
        formulation is not that.
        """
        tasks = f.tasks
        priorities = self.priorities
        if len(tasks) != len(priorities) or f.level != self.level:
            return False
        sources = self.sources
        try:
            k = 0
            for t in tasks:
                if t.task.priority != priorities[k] or not self._copy(
                    k, t.jacobian, t.b, t.weight
                ):
                    return False
                k += 1
            k = self.task_levels
            if self.level == "torque":
                # the torque distribution: copied now if the last tick built
                # it, else only if this tick does (``_prepare``)
                packed = len(self.shapes)
                if self.torque_wanted:
                    if not self.pack_torque(f):
                        return False
                else:
                    packed = k
                if packed != self.packed:
                    self.layout[0] = self.packed = packed
                k += 1
            # the minimum-norm level: its constant rows (of this nu), copied
            # when made
            identity = sources[k][0]
            if identity is None or identity.shape[1] != f.nu:
                return False
        except (AttributeError, TypeError, ValueError):  # the level code says
            self._forget()
            return False
        return True

    def pack_torque(self, f: Formulation) -> bool:
        """The torque distribution's rows into the plan; False if a shape differs.

        (torque_map, -torque_offset, torque_weight), as ``_level_rows``.
        """
        return self.pack_torque_rows(f.torque_map, f.torque_offset, f.torque_weight)

    def pack_torque_rows(
        self, J: np.ndarray, offset: np.ndarray, weight: np.ndarray
    ) -> bool:
        """:meth:`pack_torque` from (torque_map, torque_offset, torque_weight)."""
        k = self.torque_level
        view, source, shape = self.views[k], self.sources[k], self.shapes[k]
        if J.shape != shape[0] or offset.shape != shape[1]:
            return False
        view[0][...] = J
        np.negative(offset, out=view[1])
        if weight is not source[2]:
            if weight.shape != shape[2]:
                return False
            view[2][...] = weight
            source[2] = None if weight.flags.writeable else weight
        return True

    def needs_torque(self) -> bool:
        """The torque distribution, not packed, is needed.

        (The last call stopped at the levels packed with freedom left.)
        """
        out, built = self.out, int(self.out[0])
        if built != self.packed or self.packed == len(self.shapes):
            return False
        if not built:  # (no task level: all the freedom left)
            return True
        head = _hierarchy_kernel.OUT_HEAD + 2 * (built - 1)
        return bool(out[head] != out[head + 1])  # (n_k > rank)

    def pack_values(
        self,
        tasks: Sequence[Task],
        values: list[tuple[np.ndarray, np.ndarray]],
    ) -> bool:
        """:meth:`pack_formulation` at velocity level from the tasks' (J, b)."""
        n = len(self.priorities)
        if len(tasks) != n or len(values) != n or self.level != "velocity":
            return False
        sources = self.sources
        try:
            if not self._copy_tasks(tasks, values):
                return False
            # the minimum-norm level: its constant rows, copied when made
            # (the last level of a velocity plan: ``_level_rows``)
            if sources[self.task_levels][0] is None:
                return False
        except (AttributeError, TypeError, ValueError):  # the level code says
            self._forget()
            return False
        return True

    def pack_torque_values(
        self,
        tasks: Sequence[Task],
        values: list[tuple[np.ndarray, np.ndarray]],
        torque_map: np.ndarray,
        torque_offset: np.ndarray,
        torque_weight: np.ndarray,
        nu: int,
    ) -> bool:
        """:meth:`pack_formulation` at torque level from the tasks' (J, b).

        With the tick's torque distribution (T, Γ_0, W), copied if the last
        tick built it, as :meth:`pack_formulation` copies it.
        """
        n = len(self.priorities)
        if len(tasks) != n or len(values) != n or self.level != "torque":
            return False
        sources = self.sources
        k = self.task_levels
        try:
            if not self._copy_tasks(tasks, values):
                return False
            packed = len(self.shapes)
            if self.torque_wanted:
                if not self.pack_torque_rows(torque_map, torque_offset, torque_weight):
                    return False
            else:
                packed = k
            if packed != self.packed:
                self.layout[0] = self.packed = packed
            k += 1
            identity = sources[k][0]  # the minimum-norm level's (of this nu)
            if identity is None or identity.shape[1] != nu:
                return False
        except (AttributeError, TypeError, ValueError):  # the level code says
            self._forget()
            return False
        return True

    def _copy_tasks(
        self, tasks: Sequence[Task], values: list[tuple[np.ndarray, np.ndarray]]
    ) -> bool:
        """The tasks' (J, b) and weights into their slots of the plan's rows.

        (:meth:`_copy`.) False if a task's priority or a shape is not the
        plan's; as many tasks as the plan's priorities (checked by the caller).
        """
        for k, (task, (J, b), priority) in enumerate(
            zip(tasks, values, self.priorities, strict=True)
        ):
            if task.priority != priority or not self._copy(k, J, b, task.weight):
                return False
        return True

    def _copy(self, k: int, J: np.ndarray, b: np.ndarray, weight: np.ndarray) -> bool:
        """Task k's rows into its slot of the plan; False if a shape is not the plan's.

        (A read-only array met last tick is not copied again, nor the plan's
        own rows: a writer wrote them there, :meth:`_RowWriters.evaluate_into`.)
        """
        view, source, shape = self.slots[k]
        if J is not source[0]:
            if J is view[0]:  # (written in place: nothing to copy)
                source[0] = None
            else:
                if J.shape != shape[0]:
                    return False
                view[0][...] = J
                source[0] = None if J.flags.writeable else J
        if b is not source[1]:
            if b is view[1]:
                source[1] = None
            else:
                if b.shape != shape[1]:
                    return False
                view[1][...] = b
                source[1] = None if b.flags.writeable else b
        if weight is not source[2]:
            if weight.shape != shape[2]:
                return False
            view[2][...] = weight
            source[2] = None if weight.flags.writeable else weight
        return True

    def levels(self) -> list[_Level]:
        """The levels the last call built, as :class:`_Level` views of the store."""
        out, head = self.out, _hierarchy_kernel.OUT_HEAD
        key = tuple(out[head : head + 2 * int(out[0])].tolist())  # (n_k, rank)s
        levels = self.level_lists.get(key)
        if levels is None:
            levels = self.level_lists[key] = self._level_list()
        for level, lam2 in zip(levels, self.lam2s.tolist(), strict=False):
            level.lam2 = lam2
        return levels

    def _level_list(self) -> list[_Level]:
        """:meth:`levels` for the sizes of the last call, made (views kept)."""
        nz0, layout, out, names = self.nz0, self.layout, self.out, self.names
        head = _hierarchy_kernel.OUT_HEAD
        levels: list[_Level] = []
        basis: np.ndarray | None = None
        for k in range(int(out[0])):
            n, rank = int(out[head + 2 * k]), int(out[head + 2 * k + 1])
            found = self.level_views.get((k, n, rank))
            if found is None:
                m = int(layout[_hierarchy_kernel.LAYOUT_HEAD + 4 * k])
                o = int(layout[_hierarchy_kernel.LAYOUT_HEAD + 4 * k + 3])
                store = self.store
                sizes = (m * nz0, m, m * nz0, nz0 * m, nz0 * nz0, nz0, nz0 * nz0)
                starts = np.cumsum((o,) + sizes).tolist()
                A_z = store[starts[0] : starts[0] + m * nz0].reshape(m, nz0)
                b = store[starts[1] : starts[1] + m]
                A = store[starts[2] : starts[2] + m * n].reshape(m, n)
                step_map = store[starts[3] : starts[3] + n * m].reshape(n, m)
                V = store[starts[4] : starts[4] + n * n].reshape(n, n)
                sigma2 = store[starts[5] : starts[5] + n]
                null = store[starts[6] : starts[6] + n * (n - rank)].reshape(
                    n, n - rank
                )
                after = starts[7]
                next_basis = store[after : after + nz0 * (n - rank)].reshape(
                    nz0, n - rank
                )
                level = _Level("", A_z, b, None, A, 0.0, step_map, V, sigma2, null)
                found = self.level_views[(k, n, rank)] = (level, next_basis)
            level, next_basis = found
            level.name = names[k]
            level.basis = basis
            levels.append(level)
            basis = next_basis
        return levels


class _Hierarchy:
    """A tick's levels, the unconstrained hierarchy's z and what the fused call solved.

    ``levels`` may be built when first read (``build``: the fused call's
    levels are views of its plan's arrays, made only if a tick needs them).
    ``fused`` (the fused call's C, lower, upper, z and levels solved) is set
    when :func:`~wbc.controllers._hierarchy_kernel.hierarchy_tick` already
    solved levels on those rows.
    """

    __slots__ = (
        "_levels",
        "_build",
        "nz",
        "damped_above_last",
        "z_free",
        "fused",
        "steps",
        "replay",
    )

    def __init__(
        self,
        levels: list[_Level] | None,
        nz: int,
        damped_above_last: bool | None = None,
        z_free: np.ndarray | None = None,
        build: Callable[[], list[_Level]] | None = None,
        fused: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]
        | None = None,
    ) -> None:
        self._levels = levels
        self._build = build
        self.nz = nz
        # a level above the last is damped (then level by level, always)
        if damped_above_last is None:
            damped_above_last = any(level.lam2 != 0.0 for level in self.levels[:-1])
        self.damped_above_last = damped_above_last
        # the unconstrained hierarchy's z (compiled, for alpha_s), if known
        self.z_free = z_free
        self.fused = fused
        # the plan whose levels (this tick's) _steps solves on given rows, or None
        self.steps: _Plan | None = None
        # the steady tick's outcome on these rows (C), for the first _solve_z
        self.replay: tuple[np.ndarray, Any] | None = None

    @property
    def levels(self) -> list[_Level]:
        levels = self._levels
        if levels is None:
            assert self._build is not None
            levels = self._levels = self._build()
        return levels


def _free_rows(
    C: np.ndarray, lower: np.ndarray, upper: np.ndarray, row_norms: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows fixed by the higher levels (C Z_k ~ 0) dropped: zero, unbounded.

    Such a row keeps the value the higher levels gave it whatever the level
    does (it holds at z = 0 below the first level); left in, its rounding
    noise would be scaled to a unit row by the backend and constrain at
    random. Sizes are kept so the backend's hot start still applies.
    """
    fixed = np.einsum("ij,ij->i", C, C) <= (FIXED_ROW_TOLERANCE * row_norms) ** 2
    if not fixed.any():
        return C, lower, upper
    C = C.copy()
    C[fixed] = 0.0
    lower = np.where(fixed, -np.inf, lower)
    upper = np.where(fixed, np.inf, upper)
    return C, lower, upper


def _within_rows(
    C: np.ndarray, lower: np.ndarray, upper: np.ndarray, step: np.ndarray, index: int
) -> np.ndarray:
    r"""The step, brought within :math:`l \le Cs \le u` if a solver overshot.

    Below the first level s = 0 is feasible: the step is shortened to the
    largest fraction that keeps every row (to :data:`ROW_TOLERANCE`). The
    first level is checked in :meth:`HierarchicalQPController._level_qp`.
    """
    if C.shape[0] == 0 or index == 0:
        return step
    value = C @ step
    if np.maximum(value - upper, lower - value).max() <= ROW_TOLERANCE:
        return step  # the common case (the tolerance is at least this)
    tol_u = ROW_TOLERANCE + ROW_ROUNDING * np.abs(upper)
    tol_l = ROW_TOLERANCE + ROW_ROUNDING * np.abs(lower)
    over = value > upper + tol_u
    under = value < lower - tol_l
    if not (over.any() or under.any()):
        return step
    with np.errstate(divide="ignore", invalid="ignore"):
        t_over = np.where(over, (upper + tol_u) / value, 1.0)
        t_under = np.where(under, (lower - tol_l) / value, 1.0)
    t = float(np.clip(min(t_over.min(), t_under.min()), 0.0, 1.0))
    return t * step


def _active_rows(
    C: np.ndarray, lower: np.ndarray, upper: np.ndarray, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rows at a bound at s (as the polish finds them): indices, at the upper."""
    value = C @ s
    at_upper = value >= upper - 10.0 * (
        ROW_TOLERANCE + ROW_ROUNDING * np.minimum(np.abs(upper), BIG)
    )
    at_lower = value <= lower + 10.0 * (
        ROW_TOLERANCE + ROW_ROUNDING * np.minimum(np.abs(lower), BIG)
    )
    rows = np.flatnonzero(at_upper | at_lower).astype(np.int64)
    return rows, at_upper[rows]


def _holds_tightly(
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    y: np.ndarray,
    factor: float = 1.0,
) -> bool:
    """l <= C y <= u to factor (ROW_TOLERANCE + ROW_ROUNDING |bound|)."""
    if C.shape[0] == 0:
        return True
    value = C @ y
    if np.maximum(value - upper, lower - value).max() <= factor * ROW_TOLERANCE:
        return True  # the common case (the tolerance is at least this); NaN: no
    tol_u = factor * (ROW_TOLERANCE + ROW_ROUNDING * np.abs(upper))
    tol_l = factor * (ROW_TOLERANCE + ROW_ROUNDING * np.abs(lower))
    return bool((value <= upper + tol_u).all() and (value >= lower - tol_l).all())


def dual_active_set(q: np.ndarray, G: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    r""":math:`\min \tfrac12\|y\|^2 + q^Ty` s.t. :math:`Gy \le h` (Goldfarb–Idnani).

    The dual active-set method for an identity Hessian: from the unconstrained
    optimum :math:`-q`, the most violated row enters the active set; a
    partial step drops the active row whose multiplier reaches zero first
    (Goldfarb and Idnani 1983). Needs no feasible start, and is exact.

    Args:
        q: Linear term, shape (n,).
        G: Rows, shape (m, n).
        h: Bounds, shape (m,).

    Returns:
        The optimum, or None if the rows have no common point (or the
        iteration cap is reached).
    """
    n = q.shape[0]
    norms = np.sqrt(np.einsum("ij,ij->i", G, G))
    keep = norms > 1e-12
    G, h, norms = G[keep], h[keep], norms[keep]
    # a tenth of what the caller accepts, in the units of the row
    tol = 0.1 * (ROW_TOLERANCE + ROW_ROUNDING * np.abs(h)) / norms
    G, h = G / norms[:, None], h / norms
    y = -np.asarray(q, dtype=float)
    active: list[int] = []
    mu = np.zeros(0)  # multipliers of the active rows (>= 0)
    for _ in range(4 * (n + G.shape[0]) + 10):
        violation = G @ y - h - tol
        if active:
            violation[active] = -np.inf
        p = int(np.argmax(violation)) if violation.shape[0] else -1
        if p < 0 or violation[p] <= 0.0:
            for _ in range(2):  # refine: the active rows exactly at their bounds
                if not active:
                    break
                G_a = G[active]
                y = y + np.linalg.lstsq(G_a, h[active] - G_a @ y, rcond=None)[0]
            return y
        mu_p = 0.0
        for _ in range(n + 2):  # partial steps until row p is active
            normal = G[p]
            if active:
                Q, R = np.linalg.qr(G[active].T)
                direction = normal - Q @ (Q.T @ normal)  # primal, (n,)
                dual = np.linalg.lstsq(R, Q.T @ normal, rcond=None)[0]  # (k,)
            else:
                direction, dual = normal, np.zeros(0)
            t1, drop = np.inf, -1
            positive = np.flatnonzero(dual > 1e-14)
            if positive.shape[0]:
                ratios = mu[positive] / dual[positive]
                best = int(np.argmin(ratios))
                t1, drop = float(ratios[best]), int(positive[best])
            curvature = float(direction @ normal)
            t2 = np.inf
            if curvature > 1e-14:
                t2 = float(G[p] @ y - h[p]) / curvature
            t = min(t1, t2)
            if not np.isfinite(t):
                return None  # no common point
            y = y - t * direction
            mu = mu - t * dual
            mu_p += t
            if t2 <= t1:
                active.append(p)
                mu = np.append(mu, mu_p)
                break
            active.pop(drop)
            mu = np.delete(mu, drop)
        else:
            return None
    return None


def projection_active_set(
    q: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    y0: np.ndarray,
    guess: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r""":math:`\min \tfrac12\|y\|^2 + q^Ty` s.t. :math:`Gy \le h`, from a feasible y0.

    The projection of :math:`-q` on the polyhedron, by a primal active-set
    method (Nocedal–Wright, alg. 16.3) for an identity Hessian: on a working
    set W the step is :math:`p = -(I - Q Q^T)(y + q)` with :math:`Q R = G_W^T`
    and the multipliers :math:`\mu = -R^{-1}Q^T(y + p + q)`. Every iterate
    stays feasible. ``guess`` (the working set of the previous tick) is tried
    first: its equality-constrained optimum is the answer if it is feasible
    with :math:`\mu \ge 0` (the KKT conditions: exact).

    Args:
        q: Linear term, shape (n,).
        G: Rows, shape (m, n).
        h: Bounds, shape (m,); y0 satisfies G y0 <= h (to rounding).
        y0: Feasible start, shape (n,).
        guess: Row indices of a working set to try first.

    Returns:
        The optimum (or, after the iteration cap, a feasible point no worse
        than y0) and its working set.
    """
    n = q.shape[0]
    norms = np.sqrt(np.einsum("ij,ij->i", G, G))
    keep = norms > 1e-12
    if not keep.all():  # a zero row holds at y0: it never restricts
        G, h = G.copy(), h.copy()
        G[~keep], h[~keep] = 0.0, np.inf
    norms[~keep] = 1.0
    G, h = G / norms[:, None], h / norms
    tol = ACTIVE_SET_TOLERANCE * (1.0 + np.abs(h))
    if guess is not None and 0 < guess.shape[0] <= n and keep[guess].all():
        G_w = G[guess]
        _, _, mu, info = lapack.dgesv(G_w @ G_w.T, -(G_w @ q) - h[guess])
        if info != 0:  # singular
            mu = None
        if mu is not None and mu.min() >= -MULTIPLIER_TOLERANCE * (
            1.0 + np.abs(mu).max()
        ):
            y = -q - G_w.T @ mu
            if (G @ y <= h + tol).all():
                return y, guess
    y = np.array(y0, dtype=float)
    working: list[int] = []
    for _ in range(3 * n + 3 * len(h) // 2 + 10):
        g = y + q  # gradient
        if working:
            Q, R = np.linalg.qr(G[working].T)
            p = -(g - Q @ (Q.T @ g))
        else:
            p = -g
        if np.sqrt(p @ p) <= 1e-12 * (1.0 + np.sqrt(g @ g)):
            if not working:
                return y, np.zeros(0, dtype=int)
            mu = -np.linalg.lstsq(R, Q.T @ (y + q), rcond=None)[0]
            if mu.min() >= -MULTIPLIER_TOLERANCE * (1.0 + np.abs(mu).max()):
                return y, np.array(working)
            working.pop(int(np.argmin(mu)))
            continue
        rate = G @ p
        slack = np.maximum(h - G @ y, 0.0)
        moving = rate > 1e-12 * np.sqrt(p @ p)
        moving[working] = False
        alpha, blocking = 1.0, -1
        if moving.any():
            candidates = np.flatnonzero(moving)
            steps = slack[candidates] / rate[candidates]
            best = int(np.argmin(steps))
            if steps[best] < 1.0:
                alpha, blocking = float(steps[best]), int(candidates[best])
        y = y + alpha * p
        if blocking >= 0:
            working.append(blocking)
    return y, np.array(working, dtype=int)


_MINIMUM_NORM: dict[int, tuple[str, np.ndarray, np.ndarray, np.ndarray]] = {}
# per level (by increasing priority) its name and its tasks' indices, in
# task-list order
_Groups = tuple[tuple[str, tuple[int, ...]], ...]
# priorities of the tasks -> their levels (see _level_groups)
_LEVEL_GROUPS: dict[tuple[float, ...], _Groups | None] = {}


def _level_groups(priorities: tuple[float, ...]) -> _Groups | None:
    """The levels of tasks of these priorities, as ``_grouped_rows`` makes them.

    Per distinct priority, smallest first: ("priority {p}", the indices of
    its tasks in the task list); None if a priority is not ordered (NaN:
    ``_grouped_rows`` says what is wrong). Kept per priorities.
    """
    if priorities in _LEVEL_GROUPS:
        return _LEVEL_GROUPS[priorities]
    groups: _Groups | None
    try:
        order = sorted(set(priorities))
        groups = tuple(
            (
                f"priority {priority}",
                tuple([i for i, p in enumerate(priorities) if p == priority]),
            )
            for priority in order
        )
    except TypeError:
        groups = None
    if groups is not None and not all(members for _, members in groups):
        groups = None  # (a priority not equal to itself)
    if len(_LEVEL_GROUPS) > 256:
        _LEVEL_GROUPS.clear()
    _LEVEL_GROUPS[priorities] = groups
    return groups


def _minimum_norm_rows(nu: int) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """The last level, min |u|^2: (name, I, 0, 1), read-only, made once per nu."""
    rows = _MINIMUM_NORM.get(nu)
    if rows is None:
        J, b, w = np.eye(nu), np.zeros(nu), np.ones(nu)
        for array in (J, b, w):
            array.setflags(write=False)
        rows = _MINIMUM_NORM[nu] = ("minimum norm", J, b, w)
    return rows


def _task_residuals(
    tasks: Sequence[Task],
    values: list[tuple[np.ndarray, np.ndarray]],
    v: np.ndarray,
) -> dict[str, float]:
    r"""Task name -> :math:`\|J v - b\|`: ``Formulation.residuals`` on (J, b) per task.

    The same floats (the rows stacked, converted and reduced as
    :attr:`Formulation.stacked_tasks` and ``residuals`` do); v is x's u part
    (torque level: u_dot).
    """
    if not tasks:
        return {}
    jacobians, targets = [], []
    starts = [0]
    total = 0
    for J, b in values:
        if type(J) is not np.ndarray or J.dtype != np.float64:
            J = np.asarray(J, dtype=float)
        if type(b) is not np.ndarray or b.dtype != np.float64:
            b = np.asarray(b, dtype=float)
        jacobians.append(J)
        targets.append(b)
        total += b.shape[0]
        starts.append(total)
    if len(jacobians) == 1:
        J_all, b_all = jacobians[0], targets[0]
    else:
        J_all, b_all = np.concatenate(jacobians), np.concatenate(targets)
    return residual_mapping(tasks, residual_norms(J_all.dot(v) - b_all, starts))


def _read_only(array: np.ndarray) -> np.ndarray:
    """The array, made read-only."""
    array.setflags(write=False)
    return array


def _c_arrays(*arrays: np.ndarray) -> list[np.ndarray]:
    """C-contiguous float64 copies where needed (the compiled signatures)."""
    return [np.ascontiguousarray(a, dtype=float) for a in arrays]


class _RowWriters:
    """The tasks and constraints of a problem that write their rows in place.

    Made from a tick's formulation (:meth:`make`), kept while the same robot,
    level, task and constraint objects come back (:meth:`matches`). Per task
    ``(writer, k, writes_J, scratch)`` or None (its methods are called):
    ``writes_J`` False for a writer that leaves ``J_out`` as it is (a
    constant Jacobian: :meth:`Task.compute_jacobian` gives J, the writer b
    only; it writes into ``scratch``, which nothing reads). Whether a writer
    writes J is found once, by running it on the formulation's state into
    arrays filled with NaN; a writer that writes part of J, or whose rows
    differ from the methods' beyond rounding, is not used. Per constraint
    ``(writer, C)`` or None: velocity level only (as the weighted QP), for
    rows on u whose C is a read-only array (the writers' C never changes).
    """

    __slots__ = (
        "robot",
        "level",
        "tasks",
        "constraints",
        "task_plan",
        "bound_plan",
        "wrench_tasks",
        "used",
    )

    def __init__(
        self,
        f: Formulation,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
    ) -> None:
        state = f.state
        self.robot = state.robot
        self.level = f.level
        self.tasks = tuple(tasks)
        self.constraints = tuple(constraints)
        velocity = f.level == "velocity"
        nu = f.nu
        plan: list[tuple[Any, int, bool, np.ndarray] | None] = []
        for task, rows in zip(self.tasks, f.tasks, strict=True):
            plan.append(
                self._task_entry(task, rows.jacobian, rows.b, state, nu, velocity)
            )
        self.task_plan = tuple(plan)
        bound_plan: list[tuple[Any, np.ndarray] | None] = []
        for constraint, bounds in zip(self.constraints, f.all_bounds, strict=True):
            entry = None
            if velocity and bounds is not None:
                C, lower, upper, var = bounds
                if (
                    var == "u"
                    and C.shape[0]
                    and type(C) is np.ndarray
                    and not C.flags.writeable
                    and lower.shape == upper.shape == (C.shape[0],)
                ):
                    writer = constraint._bounds_writer()
                    if writer is not None:
                        entry = (writer, C)
            bound_plan.append(entry)
        self.bound_plan = tuple(bound_plan)
        # the tasks that may model contact wrenches (Task's own method gives none)
        self.wrench_tasks = wrench_tasks(self.tasks)
        self.used = any(plan) or any(bound_plan)

    @staticmethod
    def _task_entry(
        task: Task,
        J: np.ndarray,
        b: np.ndarray,
        state: RobotState,
        nu: int,
        velocity: bool,
    ) -> tuple[Any, int, bool, np.ndarray] | None:
        """The task's plan entry (see the class), or None."""
        try:
            writer = (
                task._velocity_row_writer() if velocity else task._torque_row_writer()
            )
            if writer is None:
                return None
            k = b.shape[0]
            if J.shape != (k, nu) or b.ndim != 1:
                return None
            J_out, b_out = np.full((k, nu), np.nan), np.full(k, np.nan)
            writer(state, J_out, b_out)
        except Exception:  # the methods say what is wrong, each tick
            return None
        nan = np.isnan(J_out)
        if nan.all():
            writes_J = False
        elif not nan.any():
            writes_J = True
            if not np.allclose(J_out, J, rtol=1e-9, atol=1e-12, equal_nan=True):
                return None
        else:
            return None  # part of J: not a case the protocol knows
        if not np.allclose(b_out, b, rtol=1e-9, atol=1e-12, equal_nan=True):
            return None
        return writer, k, writes_J, np.empty((k, nu))

    def matches(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        level: str,
    ) -> bool:
        """The same robot, level, task and constraint objects as the plan's."""
        return (
            state.robot is self.robot
            and level == self.level
            and same_objects(tasks, self.tasks)
            and same_objects(constraints, self.constraints)
        )

    def evaluate(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> Evaluated:
        """The tick's task rows and bounds, as :class:`Formulation` would call them.

        The same calls in the same order (torque level: the reduced dynamics
        and the wrenches first), a writer in place of a task's or
        constraint's methods; the arrays written are new ones every tick (a
        status may read them later).
        """
        velocity = self.level == "velocity"
        wrenches = None
        if not velocity:
            fast_reduced_dynamics(state)  # (stored on the state, as Formulation)
            wrenches = gathered_wrenches(self.wrench_tasks, state)  # (the others: none)
        nu = self.robot.nu
        values: list[tuple[np.ndarray, np.ndarray]] = []
        for task, entry in zip(tasks, self.task_plan, strict=True):
            if entry is None:
                J = task.compute_jacobian(state)
                if velocity:
                    b = task.compute_desired_velocity(state)
                else:
                    b = task.compute_desired_acceleration(state) - task.compute_drift(
                        state
                    )
            else:
                writer, k, writes_J, scratch = entry
                b = np.empty(k)
                if writes_J:
                    J = np.empty((k, nu))
                    writer(state, J, b)
                else:
                    J = task.compute_jacobian(state)
                    writer(state, scratch, b)
            values.append((J, b))
        return Evaluated(wrenches, values, self._bounds(state, constraints, dt))

    def _bounds(
        self, state: RobotState, constraints: Sequence[Constraint], dt: float
    ) -> list[Bounds | None]:
        """The constraints' Bounds: their writers' into fresh arrays, else computed."""
        bounds: list[Bounds | None] = []
        for constraint, bound_entry in zip(constraints, self.bound_plan, strict=True):
            if bound_entry is None:
                bounds.append(constraint.compute_bounds(state, dt))
            else:
                C = bound_entry[1]
                m = C.shape[0]
                lower, upper = np.empty(m), np.empty(m)
                bound_entry[0](state, dt, lower, upper)
                bounds.append(Bounds(C, lower, upper, "u"))
        return bounds

    def outs_for(self, plan: _Plan) -> tuple[_Out | None, ...] | None:
        """Per task the plan's rows its writer writes into (:meth:`evaluate_into`).

        Velocity level, the task's slot of its level's rows (the level's
        rows, or its slice of a group's: :meth:`_Plan._task_slots`, as
        ``_level_rows`` lists them and :meth:`_Plan.pack_values` checks each
        tick): (J or None, b, J's start, b's start in ``plan.rows``) where a
        writer's (k, nu) rows are the slot's shape (J None for a writer that
        leaves J: its J copied as before), else None; None if no task's.
        """
        if (
            self.level != "velocity"
            or plan.level != "velocity"
            or len(self.task_plan) != len(plan.priorities)
        ):
            return None
        nu = self.robot.nu
        outs: list[_Out | None] = []
        for entry, (view, _, _), (J_start, b_start) in zip(
            self.task_plan, plan.slots, plan.offsets, strict=True
        ):
            out = None
            if entry is not None:
                _, m, writes_J, _ = entry
                J, b = view[0], view[1]
                if b.shape == (m,) and (not writes_J or J.shape == (m, nu)):
                    out = (J if writes_J else None, b, J_start, b_start)
            outs.append(out)
        return tuple(outs) if any(out is not None for out in outs) else None

    def evaluate_into(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
        outs: tuple[_Out | None, ...],
    ) -> Evaluated:
        """:meth:`evaluate` at velocity level, the writers of ``outs`` into them.

        The same calls in the same order and the same floats: a writer
        given the plan's level rows (:meth:`outs_for`) writes its J and b
        there (the same arrays every tick: its argument checks pass once),
        so that :meth:`_Plan.pack_values` has nothing to copy. Those rows are
        overwritten by the next tick: a tick that hands them over or a
        status that reads them later takes a copy (``_steady_tick``).
        """
        nu = self.robot.nu
        values: list[tuple[np.ndarray, np.ndarray]] = []
        for task, entry, out in zip(tasks, self.task_plan, outs, strict=True):
            if entry is None:
                J = task.compute_jacobian(state)
                b = task.compute_desired_velocity(state)
            else:
                writer, k, writes_J, scratch = entry
                if out is not None:
                    b = out[1]
                    if writes_J:
                        J = out[0]  # type: ignore[assignment]
                        writer(state, J, b)
                    else:
                        J = task.compute_jacobian(state)
                        writer(state, scratch, b)
                else:
                    b = np.empty(k)
                    if writes_J:
                        J = np.empty((k, nu))
                        writer(state, J, b)
                    else:
                        J = task.compute_jacobian(state)
                        writer(state, scratch, b)
            values.append((J, b))
        return Evaluated(None, values, self._bounds(state, constraints, dt))


# a task's rows in a plan: (J or None, b, J's start, b's start in plan.rows)
_Out = tuple[np.ndarray | None, np.ndarray, int, int]


def _own_values(
    values: list[tuple[np.ndarray, np.ndarray]],
    outs: tuple[_Out | None, ...],
    kept: np.ndarray | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (J, b) per task with copies of those written into a plan (``outs``).

    Copies of the plan's rows as they are now, or (``kept``: a copy of
    ``plan.rows`` taken at the tick) views of that copy.
    """
    own = []
    for (J, b), out in zip(values, outs, strict=True):
        if out is not None:
            if J is out[0]:
                if kept is None:
                    J = J.copy()
                else:
                    J = kept[out[2] : out[2] + J.size].reshape(J.shape)
            if b is out[1]:
                b = b.copy() if kept is None else kept[out[3] : out[3] + b.shape[0]]
        own.append((J, b))
    return own


class _Steady:
    """What a steady tick reuses (``_steady_tick``, ``_steady_torque_tick``).

    Made from a reference tick's formulation and kept while the same robot,
    task and constraint objects come back (:meth:`matches`) at its level.
    Per constraint the variable of its rows (none, u, u_dot: scaled and
    shifted by Formulation, torque: not at velocity level) and their count:
    the structure. :meth:`rows` (velocity) and :meth:`torque_rows` stack a
    tick's rows as Formulation does, keeping what a read-only C gives (C,
    C / dt or dt C, and at velocity level the stacked C) while the same C
    comes back.
    """

    __slots__ = (
        "robot",
        "level",
        "tasks",
        "constraints",
        "writers",
        "supported",
        "kinds",
        "counts",
        "sources",
        "pieces",
        "dts",
        "C",
        "owners",
        "starts",
        "joint_limits",
        "n_null",
        "nu",
        "kept",
        "constant_actuation",
        "names",
        "heads",
        "outs",
    )

    _KINDS = {"u": 1, "u_dot": 2, "torque": 3}  # 0: no rows

    def __init__(
        self,
        f: Formulation,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        writers: _RowWriters | None,
    ) -> None:
        self.robot = f.state.robot
        self.level = f.level
        self.writers = writers  # the row writers of these tasks and constraints
        self.supported = False
        self.tasks = tuple(tasks)
        self.constraints = tuple(constraints)
        torque = f.level == "torque"
        kinds, counts = [], []
        owners, starts = [], [0]
        for constraint, bounds in zip(self.constraints, f.all_bounds, strict=True):
            if bounds is None or bounds.C.shape[0] == 0:
                kinds.append(0)
                counts.append(0)
                continue
            kind = self._KINDS[bounds.variable]  # (KeyError: not covered)
            kinds.append(kind)
            counts.append(bounds.C.shape[0])
            if kind != 3 or torque:
                owners.append(constraint)
                starts.append(starts[-1] + bounds.C.shape[0])
        if owners != f.rows.owners or starts != f.rows.starts:
            raise ValueError("not Formulation's stacking")
        self.kinds, self.counts = tuple(kinds), tuple(counts)
        self.owners, self.starts = owners, starts
        # the owners' names if no two are the same (else None) and the first
        # row of each (ConstraintRows.violations' reduceat)
        names = tuple(owner.name for owner in owners)
        self.names = names if len(set(names)) == len(names) else None
        self.heads = starts[:-1]
        n = len(kinds)
        # per constraint: the read-only C last seen, its piece of the stacked
        # C (C, or C / dt at that dt); the stacked C of those pieces
        self.sources: list[np.ndarray | None] = [None] * n
        self.pieces: list[np.ndarray | None] = [None] * n
        self.dts: list[float] = [0.0] * n
        self.C: np.ndarray | None = None
        # (index among the constraints, the constraint) of the joint dampers
        # (Formulation's blocks: at velocity level not those on torques)
        self.joint_limits = tuple(
            (i, c)
            for i, c in enumerate(self.constraints)
            if isinstance(c, JointPositionLimit)
            and (kinds[i] in (1, 2) or (torque and kinds[i] == 3))
        )
        self.nu = f.nu
        # M_bar constant (no steered wheel): M* and N kept (formulation.actuation)
        self.constant_actuation = self.robot.platform.n_steered == 0
        # torque level: the Bounds of the last tick, if each with rows is of
        # read-only arrays, their (index, kind, C) and their lower and upper
        # stacked (see torque_rows)
        self.kept: (
            tuple[
                list[Bounds | None],
                tuple[tuple[int, int, np.ndarray, np.ndarray], ...],
                np.ndarray,
                np.ndarray,
            ]
            | None
        ) = None
        self.n_null = f.n_null
        # velocity level: (the plan, its rows the writers write into: see
        # _RowWriters.outs_for), made on the first steady tick of a plan
        self.outs: tuple[_Plan, tuple[_Out | None, ...] | None] | None = None
        self.supported = f.level in ("velocity", "torque")

    @classmethod
    def make(
        cls,
        f: Formulation,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        writers: _RowWriters | None,
    ) -> _Steady:
        """The workspace, ``supported`` False for rows the steady tick does not cover.

        (An unsupported one is kept all the same: not made again while the
        problem stays.)
        """
        try:
            return cls(f, tasks, constraints, writers)
        except (AttributeError, KeyError, TypeError, ValueError):
            unsupported = cls.__new__(cls)
            unsupported.robot = f.state.robot
            unsupported.level = f.level
            unsupported.tasks = tuple(tasks)
            unsupported.constraints = tuple(constraints)
            unsupported.supported = False
            return unsupported

    def matches(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
    ) -> bool:
        """The same robot, task and constraint objects as the workspace's."""
        return same_problem(self, state, tasks, constraints)

    def active(
        self, C: np.ndarray, lower: np.ndarray, upper: np.ndarray, z: np.ndarray
    ) -> tuple[str, ...] | None:
        """Names of the constraints with a row active at z, as the status gives them.

        ``ConstraintRows.violations`` (inlined when every owner has a name of
        its own): a name whose largest excess exceeds ``-ACTIVE_TOLERANCE``;
        None if one exceeds ``SOLUTION_TOLERANCE`` (a row broken: the
        reference path raises on it).
        """
        names = self.names
        if names is None:  # (two owners of one name: their largest excess)
            violations = ConstraintRows(
                C, lower, upper, self.owners, self.starts
            ).violations(z)
            pairs: Iterable[tuple[str, float]] = violations.items()
        elif names:
            Cz = C.dot(z)
            excess = np.maximum(Cz - upper, lower - Cz)
            if len(names) == 1:
                pairs = zip(names, (float(excess.max()),), strict=True)
            else:
                per_owner = np.maximum.reduceat(excess, self.heads).tolist()
                pairs = zip(names, per_owner, strict=True)
        else:
            pairs = ()
        active = []
        for name, value in pairs:
            if value > -ACTIVE_TOLERANCE:
                active.append(name)
                if value > SOLUTION_TOLERANCE:
                    return None
        return tuple(active)

    def past_limits(self, state: RobotState, bounds: list[Bounds | None]) -> list[str]:
        """The status's messages of joints past a joint damper's limit (or none).

        ``_joints_past_their_limits`` on the dampers' bounds, called only when
        a damper's bounds have the wrong sign (else it says nothing: the
        common case, checked first).
        """
        for i, _ in self.joint_limits:
            found = bounds[i]
            assert found is not None
            if not (
                min(found.upper.tolist()) >= 0.0 and max(found.lower.tolist()) <= 0.0
            ):
                blocks = [(c, bounds[j]) for j, c in self.joint_limits]
                return _joints_past_their_limits(_Blocks(state, blocks))  # type: ignore[arg-type]
        return []

    def rows(
        self, bounds: list[Bounds | None], u: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The tick's C, lower and upper on z, stacked as Formulation stacks them.

        (``Formulation._constraint_rows`` at velocity level: rows on u as they
        are, rows on u_dot as (C / dt, lower + C u / dt, upper + C u / dt),
        rows on torques left out.) None if the rows are not of the
        workspace's structure (a variable or a row count changed).
        """
        pieces: list[np.ndarray] = []
        lowers, uppers = [], []
        kept = True  # every piece the one the stacked C was made of
        sources, stored = self.sources, self.pieces
        for i, (found, kind) in enumerate(zip(bounds, self.kinds, strict=True)):
            if found is None or found.C.shape[0] == 0:
                if kind:
                    return None
                continue
            C, lower, upper, var = found
            if self._KINDS.get(var) != kind or C.shape[0] != self.counts[i]:
                return None
            if kind == 3:
                continue  # torque rows do not apply at velocity level
            if kind == 2:  # u_dot = (u - u_prev) / dt
                shift = C.dot(u) / dt
                lower, upper = lower + shift, upper + shift
            piece = stored[i]
            if (
                piece is None
                or C is not sources[i]
                or (kind == 2 and dt != self.dts[i])
            ):
                piece = C / dt if kind == 2 else C
                kept = False
                if type(C) is np.ndarray and not C.flags.writeable:
                    sources[i], stored[i], self.dts[i] = C, piece, dt
                else:
                    sources[i] = stored[i] = None
            pieces.append(piece)  # (not None)
            lowers.append(lower)
            uppers.append(upper)
        if not pieces:  # (as Formulation: no rows on z)
            empty = np.zeros(0)
            return np.zeros((0, self.nu)), empty, empty
        if len(pieces) == 1:
            return pieces[0], lowers[0], uppers[0]
        C_all = self.C
        if not kept or C_all is None:
            C_all = np.concatenate(pieces)
            cached = all(
                sources[i] is not None
                for i, kind in enumerate(self.kinds)
                if kind in (1, 2)
            )
            self.C = C_all if cached else None  # (made of the pieces kept)
        return C_all, np.concatenate(lowers), np.concatenate(uppers)

    def torque_rows(
        self,
        bounds: list[Bounds | None],
        u: np.ndarray,
        dt: float,
        torque_map: np.ndarray,
        torque_offset: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        r""":meth:`rows` at torque level, on :math:`z = (\dot u, \gamma)`.

        As ``Formulation._constraint_rows`` stacks them: rows on u as
        (dt C, lower - C u, upper - C u) (u = u_prev + dt u_dot), rows on
        u_dot as they are, both with zero columns on :math:`\gamma`; rows on
        torques (:math:`\Gamma = \Gamma_0 + T z`) as (C T, lower - C
        :math:`\Gamma_0`, upper - C :math:`\Gamma_0`), T and
        :math:`\Gamma_0` themselves for the shared identity. None if the
        rows are not of the workspace's structure.
        """
        kept = self.kept
        if kept is not None and same_objects(bounds, kept[0]):
            # the same Bounds of read-only arrays as last tick: their rows
            # shifted once, stacked (l - s per row: the same floats)
            pieces: list[np.ndarray] = []
            shifts: list[np.ndarray] = []
            stored, dts = self.pieces, self.dts
            for i, kind, C, zero in kept[1]:
                if kind == 3:
                    if is_identity_rows(C):
                        shifts.append(torque_offset)
                        pieces.append(torque_map)
                    else:
                        shifts.append(C.dot(torque_offset))
                        pieces.append(C.dot(torque_map))
                    continue
                piece = stored[i]
                if piece is None or (kind == 1 and dt != dts[i]):
                    break  # (made again below)
                shifts.append(C.dot(u) if kind == 1 else zero)  # (u_dot: l - 0)
                pieces.append(piece)
            else:
                shift = np.concatenate(shifts)
                return np.concatenate(pieces), kept[2] - shift, kept[3] - shift
        pieces = []
        lowers, uppers = [], []
        # (for kept) per constraint with rows (index, kind, C, zeros of its rows)
        raw: list[tuple[int, int, np.ndarray, np.ndarray]] | None = []
        raw_lowers, raw_uppers = [], []
        sources, stored, n_null = self.sources, self.pieces, self.n_null
        for i, (found, kind) in enumerate(zip(bounds, self.kinds, strict=True)):
            if found is None or found.C.shape[0] == 0:
                if kind:
                    return None
                continue
            C, lower, upper, var = found
            if self._KINDS.get(var) != kind or C.shape[0] != self.counts[i]:
                return None
            if raw is not None:
                if all(
                    type(a) is np.ndarray and not a.flags.writeable
                    for a in (C, lower, upper)
                ):
                    raw.append((i, kind, C, _NO_VALUES))
                    raw_lowers.append(lower)
                    raw_uppers.append(upper)
                else:
                    raw = None
            if kind == 3:  # torque rows: of this tick's T and Γ_0
                if is_identity_rows(C):
                    shift, piece = torque_offset, torque_map
                else:
                    shift, piece = C.dot(torque_offset), C.dot(torque_map)
                lower, upper = lower - shift, upper - shift
            else:
                if kind == 1:  # u = u_prev + dt u_dot
                    shift = C.dot(u)
                    lower, upper = lower - shift, upper - shift
                found_piece = stored[i]
                if (
                    found_piece is None
                    or C is not sources[i]
                    or (kind == 1 and dt != self.dts[i])
                ):
                    found_piece = dt * C if kind == 1 else C
                    if n_null:
                        found_piece = np.hstack(
                            [found_piece, np.zeros((C.shape[0], n_null))]
                        )
                    if type(C) is np.ndarray and not C.flags.writeable:
                        sources[i], stored[i], self.dts[i] = C, found_piece, dt
                    else:
                        sources[i] = stored[i] = None
                piece = found_piece
            pieces.append(piece)
            lowers.append(lower)
            uppers.append(upper)
        if not pieces:
            empty = np.zeros(0)
            return np.zeros((0, self.nu + n_null)), empty, empty
        if len(pieces) == 1:
            self.kept = None
            return pieces[0], lowers[0], uppers[0]
        self.kept = None
        if raw is not None:
            self.kept = (
                list(bounds),
                tuple(
                    (i, kind, C, np.zeros(C.shape[0]) if kind == 2 else zero)
                    for i, kind, C, zero in raw
                ),
                _read_only(np.concatenate(raw_lowers)),
                _read_only(np.concatenate(raw_uppers)),
            )
        return np.concatenate(pieces), np.concatenate(lowers), np.concatenate(uppers)


class _Blocks:
    """The part of a Formulation ``_joints_past_their_limits`` reads."""

    __slots__ = ("state", "_blocks")

    def __init__(
        self, state: RobotState, blocks: list[tuple[Constraint, Bounds]]
    ) -> None:
        self.state = state
        self._blocks = blocks


class HierarchicalQPController(QPController):
    """Strict task hierarchy by priority, hard inequalities at every level.

    See :class:`~wbc.controllers.qp_controller.QPController` for the arguments.

    Ticks with the same task and constraint objects as the last let the tasks
    and constraints that can write their rows in place
    (:meth:`Task._velocity_row_writer`, :meth:`Task._torque_row_writer`,
    :meth:`Constraint._bounds_writer`; :class:`_RowWriters`), as the
    weighted QP does: the same rows to rounding. Set ``fast_path = False``
    to call every task's methods.
    """

    fast_path: bool = True
    # hierarchy_tick's steps when no level above the last is damped: 1 if its
    # free z clearly misses a row (the same z as _free_z, holds, _steps: the
    # test's 3, never)
    _missed_steps: int = 1

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # the row writers of the last problem (None: none made yet)
        self._writers: _RowWriters | None = None
        # per level: the z-frame of its last QP (aligns the next one to it)
        self._frames: dict[tuple[int, int, int], np.ndarray] = {}
        # the first level's rows active at its last QP's optimum (by size and
        # row count): their indices and whether at the upper bound
        self._active0: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        # per level (index, size): the one-sided row count and the working set
        # of its last active-set solve
        self._working: dict[tuple[int, int], tuple[int, np.ndarray]] = {}
        # the compiled level_factors' arrays, by (level index, m, n_k, nz0)
        self._buffers: dict[tuple[int, int, int, int], _LevelBuffers] = {}
        # the fused call's arrays (None: none made yet) and a count of the
        # changes of _working (its packed copy is made again after one)
        self._plan: _Plan | None = None
        self._working_version = 0
        # the steady velocity tick's workspace (None: none, or not covered)
        self._steady: _Steady | None = None
        # compute_command may take the steady tick (not in a subclass that
        # overrides a step of the tick)
        cls = type(self)
        self._plain = all(
            getattr(cls, name) is getattr(HierarchicalQPController, name)
            for name in ("_compute", "_compute_formulation", "_prepare", "_solve_z")
        )

    def __getstate__(self) -> dict[str, Any]:
        """Without the level buffers (their views would be copies once unpickled)."""
        state = self.__dict__.copy()
        state["_buffers"] = {}
        state["_plan"] = None
        state["_steady"] = None
        state["_writers"] = None  # (made again on the next tick)
        return state

    def compute_command(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        """See :meth:`Controller.compute_command`.

        A steady tick (a float dt in (0, inf), finite q and u, the steady
        workspace matching the level, tasks and constraints) takes
        :meth:`_steady_tick` (velocity level) or :meth:`_steady_torque_tick`;
        any other tick, and one it cannot finish
        (handed over with what it evaluated), the base class's path. A
        subclass that overrides ``_compute`` always takes the base path.
        """
        steady = self.__dict__.get("_steady")
        if (
            steady is not None
            and steady.supported
            and self.fast_path
            and self._plain
            and steady.level == self.level
            and type(dt) is float
            and 0.0 < dt < math.inf
        ):
            q, u = state.q, state.u
            if math.isfinite(q.dot(q) + u.dot(u)) and steady.matches(
                state, tasks, constraints
            ):
                start = _clock()
                try:
                    if self.level == "velocity":
                        result = self._steady_tick(steady, state, dt)
                    else:
                        result = self._steady_torque_tick(steady, state, dt)
                except Exception:  # the base class's path says what went wrong
                    result = None
                if type(result) is tuple:  # (command, status), checked finite
                    command, status = cast("tuple[Command, Status]", result)
                    status._with_solve_time(_clock() - start)
                    return command, status
                self._handed_over = result  # what _compute needs not evaluate
                try:
                    return super().compute_command(state, tasks, constraints, dt)
                finally:  # never kept past the tick
                    self.__dict__.pop("_handed_over", None)
                    self.__dict__.pop("_handed_problem", None)
        return super().compute_command(state, tasks, constraints, dt)

    def _steady_tick(
        self, steady: _Steady, state: RobotState, dt: float
    ) -> tuple[Command, Status] | Evaluated | None:
        """The reference path's tick without a Formulation, or what it evaluated.

        The same calls (the writers' evaluate), the same rows, the same
        ``_fused`` and ``_solve_z``, then ``_compute_formulation``'s checks
        and status. A tick it cannot finish (a level failed, the backend
        raised, a row broken, a non-finite point) goes to the reference path
        with what it evaluated and solved (``_handed_problem``: that path's
        ``_prepare`` returns the problem, its first ``_solve_z`` the outcome,
        so nothing is solved twice and the state the solves keep changes
        once, as on the reference path alone).
        """
        writers = self._writers
        plan = self._plan
        if writers is None or writers is not steady.writers or plan is None:
            return None
        tasks, constraints = steady.tasks, steady.constraints
        found_outs = steady.outs
        if found_outs is None or found_outs[0] is not plan:
            found_outs = steady.outs = (plan, writers.outs_for(plan))
        outs = found_outs[1]
        if outs is None:
            evaluated = writers.evaluate(state, tasks, constraints, dt)
        else:  # the writers write into the plan's rows
            # (a tick that raises may leave a level's rows half written: the
            # next pack copies them again, their sources being None, as the
            # reference tick that made the workspace packed fresh arrays)
            evaluated = writers.evaluate_into(state, tasks, constraints, dt, outs)
        values, bounds = evaluated.task_values, evaluated.bounds
        stacked = steady.rows(bounds, state.u, dt)
        if stacked is None or not plan.pack_values(tasks, values):
            self._steady = None  # made again after the reference tick
            return self._handed_rows(evaluated, outs)
        C, lower, upper = stacked
        problem = self._fused(plan, C, lower, upper)
        outcome: tuple[np.ndarray, list[str]] | BaseException
        try:
            outcome = self._solve_z(None, problem, C, lower, upper)  # type: ignore[arg-type]
        except Exception as exc:  # the reference path raises it (replayed)
            outcome = exc
        if type(outcome) is not tuple or outcome[1]:  # raised, or a level failed
            self._handed_problem = (problem, C, lower, upper, outcome)
            return self._handed_rows(evaluated, outs)
        z = outcome[0]
        # _compute_formulation's checks and status (no failure, no relaxation)
        if not math.isfinite(z.dot(z)) and not np.isfinite(z).all():
            self._handed_problem = (problem, C, lower, upper, outcome)
            return self._handed_rows(evaluated, outs)  # the reference path raises
        active = steady.active(C, lower, upper, z)
        if active is None:  # a row broken: the reference path raises on it
            self._handed_problem = (problem, C, lower, upper, outcome)
            return self._handed_rows(evaluated, outs)
        messages = steady.past_limits(state, bounds)
        command = steady_command(z, "velocity")
        alpha: float | Callable[[], float] = 1.0
        if active:
            z_free = problem.z_free
            assert z_free is not None  # (the fused call's)
            alpha = lambda: largest_fraction_within(C, lower, upper, z_free)  # noqa: E731
        if outs is not None:  # the status's rows: a copy of the plan's
            kept = plan.rows.copy()
            residuals = lambda: _task_residuals(  # noqa: E731
                tasks, _own_values(values, outs, kept), z
            )
        else:
            residuals = lambda: _task_residuals(tasks, values, z)  # noqa: E731
        status = steady_status(
            not messages,
            "; ".join(messages),
            alpha,
            active,
            residuals,  # computed when read
        )
        return command, status

    @staticmethod
    def _handed_rows(
        evaluated: Evaluated, outs: tuple[_Out | None, ...] | None
    ) -> Evaluated:
        """What the steady tick evaluated, handed over with rows of its own.

        (The rows written into the plan are copied: the reference path's
        Formulation and status keep them past the plan's next tick.)
        """
        if outs is None:
            return evaluated
        values = _own_values(evaluated.task_values, outs)
        return Evaluated(evaluated.wrenches, values, evaluated.bounds)

    def _steady_torque_tick(
        self, steady: _Steady, state: RobotState, dt: float
    ) -> tuple[Command, Status] | Evaluated | None:
        r""":meth:`_steady_tick` at torque level: :math:`z = (\dot u, \gamma)`.

        The same calls (the writers' evaluate: the reduced dynamics, the
        wrenches, the tasks, the constraints), then what
        ``Formulation._setup_torque`` computes from them (eq. 25:
        :math:`\Gamma_0 = \bar M^\star(\bar n + \bar B^Tf_c)`,
        :math:`T = [\bar M^\star\bar A, N]`), the rows stacked as
        ``Formulation._constraint_rows`` stacks them (:meth:`_Steady.torque_rows`),
        the plan packed as ``_prepare`` packs it (the torque distribution
        (T, -Γ_0, W) when a tick builds it), the same ``_fused`` and
        ``_solve_z``, then ``_compute_formulation``'s checks, command
        (:math:`x = x_0 + Zz`: u_dot and :math:`\Gamma = \Gamma_0 + Tz`,
        :math:`u = u_{prev} + dt\,\dot u`) and status. A tick it cannot
        finish goes to the reference path as in :meth:`_steady_tick`.
        """
        writers = self._writers
        plan = self._plan
        if writers is None or writers is not steady.writers or plan is None:
            return None
        tasks, constraints = steady.tasks, steady.constraints
        evaluated = writers.evaluate(state, tasks, constraints, dt)
        values, bounds = evaluated.task_values, evaluated.bounds
        # Formulation._setup_torque on what was evaluated
        robot = state.robot
        terms = _robot_terms(robot)
        torque_weight = self.torque_weight
        weight = terms.default_weight if torque_weight is None else torque_weight
        dyn = fast_reduced_dynamics(state)  # (the terms evaluate stored)
        n_bar = dyn.n_bar
        wrenches = evaluated.wrenches
        if wrenches:
            n_bar = dyn.n_bar + (state.S.T @ generalized_wrench_force(state, wrenches))
        cached = terms.actuation  # actuation(...)'s common case inlined
        if steady.constant_actuation and cached is not None and cached[3] is weight:
            M_star, N = cached[1], cached[2]
        else:
            M_star, N = actuation(terms, robot, dyn.M_bar, weight)
        n_null = steady.n_null
        if N.shape[1] != n_null:
            self._steady = None  # made again after the reference tick
            return evaluated
        torque_offset = M_star.dot(n_bar)  # Γ at u_dot = 0, (n_m,)
        torque_map = M_star.dot(dyn.A_bar)  # (n_m, nu)
        if n_null:
            torque_map = np.hstack([torque_map, N])  # (n_m, nz)
        stacked = steady.torque_rows(bounds, state.u, dt, torque_map, torque_offset)
        nu = steady.nu
        if stacked is None or not plan.pack_torque_values(
            tasks, values, torque_map, torque_offset, weight, nu
        ):
            self._steady = None  # made again after the reference tick
            return evaluated
        C, lower, upper = stacked
        # _prepare's torque distribution: copied and the levels made again
        # if this tick needs it after all
        problem = self._fused(plan, C, lower, upper)
        if plan.packed != len(plan.shapes) and plan.needs_torque():
            try:
                packed = plan.pack_torque_rows(torque_map, torque_offset, weight)
            except (AttributeError, TypeError, ValueError):  # the level code says
                packed = False
            if not packed:  # (as _prepare: a new plan, on the reference path)
                self._plan = self._steady = None
                return evaluated
            plan.layout[0] = plan.packed = len(plan.shapes)
            problem = self._fused(plan, C, lower, upper)
        plan.torque_wanted = int(plan.out[0]) > plan.torque_level
        outcome: tuple[np.ndarray, list[str]] | BaseException
        try:
            outcome = self._solve_z(None, problem, C, lower, upper)  # type: ignore[arg-type]
        except Exception as exc:  # the reference path raises it (replayed)
            outcome = exc
        if type(outcome) is not tuple or outcome[1]:  # raised, or a level failed
            self._handed_problem = (problem, C, lower, upper, outcome)
            return evaluated
        z = outcome[0]
        # _compute_formulation's checks and status (no failure, no relaxation)
        x = np.concatenate([z[:nu], torque_offset + torque_map.dot(z)])  # x_of
        if not math.isfinite(x.dot(x)) and not np.isfinite(x).all():
            self._handed_problem = (problem, C, lower, upper, outcome)
            return evaluated  # the reference path raises on it
        active = steady.active(C, lower, upper, z)
        if active is None:  # a row broken: the reference path raises on it
            self._handed_problem = (problem, C, lower, upper, outcome)
            return evaluated
        u_dot, torque = x[:nu], x[nu:]  # Formulation.split
        u = state.u + dt * u_dot
        if not math.isfinite(u.dot(u)) and not np.isfinite(u).all():
            self._handed_problem = (problem, C, lower, upper, outcome)
            return evaluated  # the base class brakes on it
        messages = steady.past_limits(state, bounds)
        command = steady_command(u, "torque", u_dot, torque)
        alpha: float | Callable[[], float] = 1.0
        if active:
            z_free = problem.z_free
            assert z_free is not None  # (the fused call's)
            alpha = lambda: largest_fraction_within(C, lower, upper, z_free)  # noqa: E731
        status = steady_status(
            not messages,
            "; ".join(messages),
            alpha,
            active,
            lambda: _task_residuals(tasks, values, u_dot),  # computed when read
        )
        return command, status

    def _compute(
        self,
        state: RobotState,
        tasks: list[Task],
        constraints: list[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        """The base class's tick, the rows written in place where the tasks can.

        The writers are found on the first tick of a problem (its rows by
        the tasks' methods) and used from the next one while the robot,
        level, tasks and constraints are the same objects. A tick of a
        problem whose rows the steady ticks cover (velocity or torque level)
        makes their workspace (:class:`_Steady`).
        """
        if not self.fast_path:
            return super()._compute(state, tasks, constraints, dt)
        writers = self.__dict__.get("_writers")
        # what this tick's steady tick evaluated (its workspace matched), if any
        evaluated = self.__dict__.pop("_handed_over", None)
        known = writers is not None and writers.matches(
            state, tasks, constraints, self.level
        )
        if evaluated is None and known and writers is not None and writers.used:
            evaluated = writers.evaluate(state, tasks, constraints, dt)
        f = Formulation(
            state,
            tasks,
            constraints,
            dt,
            self.level,
            self.torque_weight,
            evaluated=evaluated,
        )
        out = self._compute_formulation(f)
        if not known:
            self._writers = _RowWriters(f, tasks, constraints)
        else:
            steady = self.__dict__.get("_steady")
            if steady is None or not steady.matches(state, tasks, constraints):
                self._steady = _Steady.make(f, tasks, constraints, writers)
        return out

    def _level_rows(
        self, f: Formulation
    ) -> Iterable[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
        """(name, J, b, weight) per level: the rows on z are sqrt(weight) J.

        J may have fewer columns than z (nu of nz): the rest are zero. A
        level's rows are those of its tasks concatenated in task-list order
        (``_grouped_rows``; one task's as they are), the levels by increasing
        priority (:func:`_level_groups`), then (torque level) the torque
        distribution and the minimum-norm level; a list, as the plan packs
        it (priorities not ordered: ``_grouped_rows``' generator).
        """
        tasks = f.tasks
        priorities = tuple([t.task.priority for t in tasks])
        groups = _level_groups(priorities)
        if groups is None:
            return self._grouped_rows(f, priorities)
        rows: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
        for name, members in groups:
            if len(members) == 1:
                t = tasks[members[0]]
                rows.append((name, t.jacobian, t.b, t.weight))
            else:
                group = [tasks[i] for i in members]
                J = np.concatenate([t.jacobian for t in group])
                b = np.concatenate([t.b for t in group])
                w = np.concatenate([t.weight for t in group])
                rows.append((name, J, b, w))
        if f.level == "torque":
            rows.append(
                ("torque distribution", f.torque_map, -f.torque_offset, f.torque_weight)
            )
        rows.append(_minimum_norm_rows(f.nu))
        return rows

    @staticmethod
    def _grouped_rows(
        f: Formulation, priorities: tuple[float, ...]
    ) -> Iterator[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
        """:meth:`_level_rows` as a generator (priorities not ordered).

        Per distinct priority, smallest first, its tasks' rows concatenated
        in task-list order (the floats of ``_level_rows``' list).
        """
        tasks = f.tasks
        for priority in sorted(set(priorities)):
            group = [t for t, p in zip(tasks, priorities, strict=True) if p == priority]
            if len(group) == 1:
                J, b, w = group[0].jacobian, group[0].b, group[0].weight
            else:
                J = np.concatenate([t.jacobian for t in group])
                b = np.concatenate([t.b for t in group])
                w = np.concatenate([t.weight for t in group])
            yield (f"priority {priority}", J, b, w)
        if f.level == "torque":
            yield (
                "torque distribution",
                f.torque_map,
                -f.torque_offset,
                f.torque_weight,
            )
        yield _minimum_norm_rows(f.nu)

    def _prepare(self, f: Formulation) -> _Hierarchy:
        """Each level's factors and, when it can, the levels solved: one compiled call.

        The levels' rows are copied into the plan's arrays
        (:class:`_Plan`, kept while the structure stays) and
        :func:`~wbc.controllers._hierarchy_kernel.hierarchy_tick` factors
        every level and, if a level above the last is damped (else the
        unconstrained hierarchy may be the answer: ``_solve_z``), solves the
        levels it can on the formulation's rows, as ``_solve_z`` would
        (which then takes it from there). Rows the plan does not cover (a
        level without rows, a generator of levels, rows of the wrong size)
        take :meth:`_prepare_levels`.
        """
        handed = self.__dict__.pop("_handed_problem", None)
        if handed is not None:  # this tick's, from the steady tick
            problem, C, lower, upper, outcome = handed
            given = f.rows
            if (
                np.array_equal(given.C, C, equal_nan=True)
                and np.array_equal(given.lower, lower, equal_nan=True)
                and np.array_equal(given.upper, upper, equal_nan=True)
            ):  # (they are: the same bounds, stacked alike)
                problem.replay = (given.C, outcome)
                return problem
        if not _hierarchy_kernel.ENABLED:
            return self._prepare_numpy(f)
        nz0 = f.nz
        plan = self.__dict__.get("_plan")
        if plan is None or plan.nz0 != nz0 or not plan.pack_formulation(f):
            rows = self._level_rows(f)
            if type(rows) is not list or any(
                not J.shape[0] or J.shape[1] > nz0 for _, J, _, _ in rows
            ):
                self._plan = None
                return self._prepare_levels(f, rows)  # (wider than z: it raises)
            try:
                plan = _Plan(rows, nz0, f)
            except ValueError:  # (rows that are not the tasks')
                self._plan = None
                return self._prepare_levels(f, rows)
            if not plan.pack(rows):
                self._plan = None
                return self._prepare_levels(f, rows)
            self._plan = plan
        found = getattr(f, "rows", None)  # (a test's stand-in may have none)
        if found is None:
            C = lower = upper = None
        else:
            C, lower, upper = found.C, found.lower, found.upper
        problem = self._fused(plan, C, lower, upper)
        if plan.torque_level >= 0:
            if plan.needs_torque():  # its rows copied, the levels made again
                try:
                    packed = plan.pack_torque(f)
                except (AttributeError, TypeError, ValueError):  # the level code says
                    packed = False
                if not packed:  # (as pack_formulation's False: a new plan)
                    self._plan = None
                    return self._prepare(f)
                plan.layout[0] = plan.packed = len(plan.shapes)
                problem = self._fused(plan, C, lower, upper)
            plan.torque_wanted = int(plan.out[0]) > plan.torque_level
        return problem

    def _fused(
        self,
        plan: _Plan,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> _Hierarchy:
        """The packed plan's levels by ``hierarchy_tick`` (see :meth:`_prepare`).

        With rows (C, lower, upper; None: the factors only) the levels it can
        solve on them too.
        """
        nz0 = plan.nz0
        settings = (self.damping, self.singular_threshold, self.regularization)
        if settings != plan.settings:
            plan.settings = settings
            params = [self.damping, self.singular_threshold]
            params += [
                self.regularization if name == "minimum norm" else 0.0
                for name in plan.names
            ]
            plan.params = np.array(params, dtype=float)
        layout = plan.layout
        has_rows = C is not None and lower is not None and upper is not None
        if has_rows:
            assert C is not None and lower is not None and upper is not None
            active = self._active0.get((nz0, C.shape[0]))
            flags = (self._missed_steps, 0 if active is None else 1)
            if active is None:
                active = _NO_ACTIVE
            working = self._packed_working(plan)
        else:
            C, lower, upper, active = _NO_C, _NO_VALUES, _NO_VALUES, _NO_ACTIVE
            flags = (0, 0)
            working = _NO_ROWS
        if flags != plan.flags:  # (layout[2:4]: steps, active rows known)
            layout[2], layout[3] = plan.flags = flags
        z_free = np.zeros(nz0)
        z = np.empty(nz0)
        try:
            _hierarchy_kernel.hierarchy_tick(
                plan.rows,
                layout,
                plan.params,
                plan.store,
                C,
                lower,
                upper,
                active[0],
                active[1],
                working,
                z_free,
                z,
                plan.lam2s,
                plan.out,
            )
        except TypeError:  # rows not C-contiguous float64: the levels alone
            C, lower, upper = _NO_C, _NO_VALUES, _NO_VALUES
            layout[2] = 0
            plan.flags = (0, int(layout[3]))
            _hierarchy_kernel.hierarchy_tick(
                plan.rows,
                layout,
                plan.params,
                plan.store,
                C,
                lower,
                upper,
                _NO_ACTIVE[0],
                _NO_ACTIVE[1],
                _NO_ROWS,
                z_free,
                z,
                plan.lam2s,
                plan.out,
            )
        built, damped, solved = plan.out[:3].tolist()
        fused = None
        if plan.flags[0] and damped:
            fused = (C, lower, upper, z, solved, built)
        problem = _Hierarchy(None, nz0, damped == 1, z_free, plan.levels, fused)
        if has_rows and not damped:
            problem.steps = plan
        return problem

    def _steps(
        self, plan: _Plan, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> tuple[np.ndarray, int]:
        """The levels this tick's fused call built, solved on rows: (z, levels solved).

        ``hierarchy_tick`` in steps only (called when the unconstrained
        hierarchy does not hold the rows, within the tick).
        """
        nz0 = plan.nz0
        active = self._active0.get((nz0, C.shape[0]))
        layout = plan.layout
        layout[2], layout[3] = plan.flags = (2, 0 if active is None else 1)
        z = np.empty(nz0)
        try:
            _hierarchy_kernel.hierarchy_tick(
                plan.rows,
                layout,
                plan.params,
                plan.store,
                C,
                lower,
                upper,
                _NO_ACTIVE[0] if active is None else active[0],
                _NO_ACTIVE[1] if active is None else active[1],
                self._packed_working(plan),
                _NO_VALUES,
                z,
                plan.lam2s,
                plan.out,
            )
        except TypeError:  # rows not C-contiguous float64: the levels here
            z[:] = 0.0
            return z, 0
        solved = int(plan.out[2])
        if solved < plan.out[0]:
            plan.working_key = -1  # packed again on the next tick
        return z, solved

    def _packed_working(self, plan: _Plan) -> np.ndarray:
        """The last working sets of the levels below the first, for the plan.

        Per level, for the n_k it had on the last tick: [n_k, 1 if a working
        set is kept, its row count, its size, its rows] (see
        ``hierarchy_tick``); made again only when a working set changed or a
        level the fused call could not solve was solved here (its n_k may
        have changed: ``_solve_z``).
        """
        key = self._working_version
        if key == plan.working_key:
            return plan.working
        out, head = plan.out, _hierarchy_kernel.OUT_HEAD
        sizes = out[head + 2 : head + 2 * int(out[0]) : 2].tolist()
        packed: list[int] = []
        for index, n in enumerate(sizes, start=1):
            last = self._working.get((index, n))
            if last is None:
                packed += [n, 0, -1, 0]
            else:
                packed += [n, 1, last[0], last[1].shape[0]] + last[1].tolist()
        plan.working = np.array(packed, dtype=np.int64)
        plan.working_key = key
        return plan.working

    def _prepare_levels(
        self,
        f: Formulation,
        rows: Iterable[tuple[str, np.ndarray, np.ndarray, np.ndarray]],
    ) -> _Hierarchy:
        """Each level's factors (compiled ``level_factors``), in reused arrays."""
        nz0 = f.nz
        n_k = nz0
        basis: np.ndarray | None = None  # identity
        levels: list[_Level] = []
        buffers = self._buffers
        factors = _hierarchy_kernel.level_factors
        damping, threshold = self.damping, self.singular_threshold
        z_free = np.zeros(nz0)
        damped = False  # a level above the last is damped
        lam2 = 0.0
        for index, (name, J, b_raw, weight) in enumerate(rows):
            m = J.shape[0]
            if not m:  # (rare) a level without rows: the numpy code
                damped = damped or lam2 != 0.0
                level, basis = self._numpy_level(name, J, b_raw, weight, basis, nz0)
                for attr in ("A_z", "b", "A", "step_map", "V", "sigma2", "null"):
                    setattr(level, attr, np.ascontiguousarray(getattr(level, attr)))
                basis = np.ascontiguousarray(basis)
                lam2 = level.lam2
                levels.append(level)
                z_free = self._free_z_level(level, z_free)
                if not basis.shape[1]:
                    break
                n_k = basis.shape[1]
                continue
            key = (index, m, n_k, nz0)
            buffer = buffers.get(key)
            if buffer is None:
                if len(buffers) > 64:  # many structures met: start again
                    buffers.clear()
                buffer = buffers[key] = _LevelBuffers(m, n_k, nz0)
            level = buffer.level
            extra = self.regularization if name == "minimum norm" else 0.0
            damped = damped or lam2 != 0.0  # (the level above)
            outputs = buffer.outputs
            try:
                lam2, rank = factors(
                    J,
                    b_raw,
                    weight,
                    _NO_BASIS if basis is None else basis,
                    basis is not None,
                    damping,
                    threshold,
                    extra,
                    *outputs,
                    z_free,
                )
            except TypeError:  # rows not C-contiguous float64 arrays
                J, b_raw, weight = _c_arrays(J, b_raw, weight)
                lam2, rank = factors(
                    J,
                    b_raw,
                    weight,
                    _NO_BASIS if basis is None else basis,
                    basis is not None,
                    damping,
                    threshold,
                    extra,
                    *outputs,
                    z_free,
                )
            n_null = n_k - rank
            views = buffer.views.get(n_null)
            if views is None:
                views = buffer.null_views(n_k, nz0, n_null)
            null, next_basis = views
            level.name = name
            level.basis = basis
            level.lam2 = lam2
            level.null = null
            level.n_null = n_null
            levels.append(level)
            if not n_null:  # no freedom left: no level below
                break
            basis = next_basis
            n_k = n_null
        return _Hierarchy(levels, nz0, damped, z_free)

    def _prepare_numpy(self, f: Formulation) -> _Hierarchy:
        """:meth:`_prepare` in numpy (what ``level_factors`` is tested against)."""
        nz0 = f.nz
        basis: np.ndarray | None = None  # identity
        levels: list[_Level] = []
        rows = iter(self._level_rows(f))
        while basis is None or basis.shape[1]:
            item = next(rows, None)  # (none after the level that leaves no freedom)
            if item is None:
                break
            level, basis = self._numpy_level(*item, basis, nz0)
            levels.append(level)
        return _Hierarchy(levels, nz0)

    def _numpy_level(
        self,
        name: str,
        J: np.ndarray,
        b_raw: np.ndarray,
        weight: np.ndarray,
        basis: np.ndarray | None,
        nz0: int,
    ) -> tuple[_Level, np.ndarray]:
        """A level's factors in numpy (as ``level_factors``) and the next basis."""
        n_k = nz0 if basis is None else basis.shape[1]
        extra = self.regularization if name == "minimum norm" else 0.0
        scale = np.sqrt(weight)
        A_z = J * scale[:, None]
        if J.shape[1] != nz0:
            A_z = np.hstack([A_z, np.zeros((A_z.shape[0], nz0 - J.shape[1]))])
        b = b_raw * scale
        A = A_z if basis is None else A_z @ basis
        U, sigma, Vt = _svd(A)
        k = sigma.shape[0]  # min(A.shape)
        values = sigma.tolist()  # descending; Python floats: cheaper here
        top = values[0] if k else 0.0
        sigma_min = values[-1] if k else 1.0
        lam2 = adaptive_damping(sigma_min, self.damping, self.singular_threshold)
        lam2 += extra
        # damped minimum-norm inverse (as damped_solve): V diag(inv) U^T
        tol = max(A.shape) * _EPS * top
        if k and sigma_min > tol:
            inv = sigma / (sigma * sigma + lam2)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.where(sigma > tol, sigma / (sigma**2 + lam2), 0.0)
        step_map = (Vt[:k].T * inv) @ U[:, :k].T  # (n_k, m)
        sigma2 = np.zeros(n_k)
        sigma2[:k] = sigma * sigma
        V = Vt.T
        threshold = RANK_TOLERANCE * max(1.0, top)
        if k and sigma_min > threshold:
            rank = k
        else:
            rank = sum(1 for v in values if v > threshold)
        null = V[:, rank:]  # (n_k, n_k - rank)
        level = _Level(name, A_z, b, basis, A, lam2, step_map, V, sigma2, null)
        return level, null if basis is None else basis @ null

    def _alpha(
        self,
        f: Formulation,
        problem: object,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> Callable[[], float]:
        """alpha_s of the status, computed only when read.

        The compiled hierarchy holds its z without rows (``z_free``, its own
        array: the level arrays are the next tick's by then); the numpy one
        is built anew each tick, so it can be read later.
        """
        assert isinstance(problem, _Hierarchy)
        z_free = problem.z_free
        if z_free is not None:
            return lambda: largest_fraction_within(C, lower, upper, z_free)
        return lambda: largest_fraction_within(
            C, lower, upper, self._free_z(f, problem)
        )

    def _free_z(self, f: Formulation, problem: object) -> np.ndarray:
        assert isinstance(problem, _Hierarchy)
        z = np.zeros(problem.nz)
        for level in problem.levels:
            z = self._free_z_level(level, z)
        return z

    @staticmethod
    def _free_z_level(level: _Level, z: np.ndarray) -> np.ndarray:
        """z after the level's damped free step (a new array)."""
        basis = level.basis
        c = -z if basis is None else -(basis.T @ z)  # damping acts on x
        r = level.b - level.A_z @ z
        step = c + level.step_map @ (r - level.A @ c)
        return z + step if basis is None else z + basis @ step

    def _solve_z(
        self,
        f: Formulation,
        problem: object,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> tuple[np.ndarray, list[str]]:
        assert isinstance(problem, _Hierarchy)
        replay = problem.replay
        if replay is not None and C is replay[0]:  # solved by the steady tick
            problem.replay = None
            outcome = replay[1]
            if isinstance(outcome, BaseException):
                raise outcome
            return outcome  # type: ignore[no-any-return]
        fused = problem.fused
        if (
            fused is not None
            and C is fused[0]
            and lower is fused[1]
            and upper is fused[2]
        ):
            # the fused call solved the first levels on these rows (a level
            # above the last is damped: no shortcut below)
            z, solved, built = fused[3], fused[4], fused[5]
            if solved == built:
                return z, []
            plan = self.__dict__.get("_plan")
            if plan is not None:
                plan.working_key = -1  # packed again on the next tick
            return self._solve_levels(problem, C, lower, upper, z, solved)
        levels = problem.levels
        if not problem.damped_above_last:
            # no inequality active at the unconstrained hierarchy: it is the
            # answer (each level reaches its unconstrained optimum and, with no
            # damping above the last level, the optimum of every level is the
            # same as level by level)
            with np.errstate(invalid="ignore"):  # a NaN target: caught later
                z_free = self._free_z(f, problem)
            if holds(C, lower, upper, z_free):
                return z_free, []
            steps = problem.steps
            if steps is not None and C.shape[0]:
                z, solved = self._steps(steps, C, lower, upper)
                if solved == len(levels):
                    return z, []
                return self._solve_levels(problem, C, lower, upper, z, solved)
        return self._solve_levels(problem, C, lower, upper, np.zeros(problem.nz), 0)

    def _solve_levels(
        self,
        problem: _Hierarchy,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        z: np.ndarray,
        start: int,
    ) -> tuple[np.ndarray, list[str]]:
        """The levels from ``start`` on; z (in Z_0's coordinates) holds those above."""
        levels = problem.levels
        failures: list[str] = []
        m = C.shape[0]
        row_norms: np.ndarray | None = None  # |C_i|, when a level needs them
        # compiled: the hierarchy's arrays are C-contiguous (``_prepare``)
        compiled = problem.z_free is not None
        if compiled and not (
            C.flags.c_contiguous
            and lower.flags.c_contiguous
            and upper.flags.c_contiguous
        ):
            C, lower, upper = _c_arrays(C, lower, upper)
        for index, level in enumerate(levels):
            if index < start:
                continue  # solved by the fused call
            basis = level.basis
            if compiled and basis is None and m:
                # the first level compiled, if its free step holds or the
                # rows active at the last tick's optimum give this one
                last0 = self._active0.get((level.A.shape[1], m))
                if last0 is not None and (
                    _hierarchy_kernel.first_level_step(
                        level.b,
                        level.A,
                        level.step_map,
                        level.V,
                        level.sigma2,
                        level.n_null,
                        level.lam2,
                        C,
                        lower,
                        upper,
                        last0[0],
                        last0[1],
                        z,
                    )
                    >= 0
                ):
                    continue  # z written (it was 0 before the first level)
            elif compiled and basis is not None:
                # the whole level compiled, if its free step holds or its
                # last working set still gives its optimum (z updated)
                last = self._working.get((index, basis.shape[1]))
                if (
                    _hierarchy_kernel.level_step(
                        z,
                        basis,
                        level.A_z,
                        level.b,
                        level.A,
                        level.step_map,
                        level.V,
                        level.sigma2,
                        level.n_null,
                        level.lam2,
                        C,
                        lower,
                        upper,
                        _NO_ROWS if last is None else last[1],
                        -1 if last is None else last[0],
                    )
                    >= 0
                ):
                    continue
            c = -z if basis is None else -(basis.T @ z)  # damping acts on x
            A = level.A
            r = level.b - level.A_z @ z
            rc = r - A @ c
            step_free = c + level.step_map @ rc
            C_level = C if basis is None else C @ basis
            if m:
                value = C @ z
                lower_level, upper_level = lower - value, upper - value
                if index > 0:
                    # z = 0 (the higher levels' solution) must stay feasible:
                    # rows the previous QP left a rounding error beyond their
                    # bound are held at it
                    lower_level = np.minimum(lower_level, 0.0)
                    upper_level = np.maximum(upper_level, 0.0)
            else:
                lower_level = upper_level = np.zeros(0)
            if holds(C_level, lower_level, upper_level, step_free):
                step = step_free
            else:
                C_qp = C_level
                if index > 0:
                    if row_norms is None:
                        row_norms = np.sqrt(np.einsum("ij,ij->i", C, C))
                    C_qp, lower_qp, upper_qp = _free_rows(
                        C_level, lower_level, upper_level, row_norms
                    )
                else:
                    lower_qp, upper_qp = lower_level, upper_level
                try:
                    step = self._level_qp(
                        level, index, r, c, C_qp, lower_qp, upper_qp, rc=rc
                    )
                except QPBackendError as exc:
                    if index == 0:
                        raise
                    failures.append(
                        f"{level.name}: {exc}; kept the higher levels' solution"
                    )
                    step = np.zeros(A.shape[1])
                step = _within_rows(C_level, lower_level, upper_level, step, index)
                if index == 0 and m:
                    self._active0[(A.shape[1], m)] = _active_rows(C, lower, upper, step)
            z = z + step if basis is None else z + basis @ step
        return z, failures

    def _level_qp(
        self,
        level: _Level,
        index: int,
        r: np.ndarray,
        c: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        widened: bool = False,
        rc: np.ndarray | None = None,
    ) -> np.ndarray:
        r""":math:`\min\|A s - r\|^2 + w\|s - c\|^2 + \rho\|N^T(s - c)\|^2` (backend).

        N spans ker A: :math:`\rho` (:data:`NULL_REGULARIZATION`) makes the
        Hessian definite without touching the directions the level sees, and
        what it picks in ker A is overwritten by the lower levels (they move
        in ker A from any optimum of this level). With the SVD
        :math:`A = U\Sigma V^T` the Hessian is :math:`V D V^T`,
        :math:`D = \Sigma^2 + w + \rho [\ker]`, so the backend solves in
        :math:`y = D^{1/2}V^T(s - c)`, where the Hessian is the identity
        (a projection: few iterations, an exact hot start). ``rc`` is
        :math:`r - Ac` when the caller has it.
        """
        V = level.V
        n = V.shape[0]
        top2 = max(1.0, float(level.sigma2[0])) if n else 1.0
        weight = level.lam2 + max(QP_REGULARIZATION, LEVEL_REGULARIZATION * top2)
        d = level.sigma2 + weight  # (n,) eigenvalues of the Hessian along V
        n_null = level.n_null
        if n_null:
            d[n - n_null :] += NULL_REGULARIZATION * top2
        root = np.sqrt(d)
        T = V / root  # (n, n): s = c + T y
        # cost in y: 1/2 |y|^2 - (T^T A^T (r - A c)) y
        if rc is None:
            rc = r - level.A @ c
        q = -(T.T @ (level.A.T @ rc))
        C_y = C @ T
        shift = C @ c
        lower_y, upper_y = lower - shift, upper - shift
        y0 = -(root * (V.T @ c))  # s = 0
        if index > 0:  # s = 0 is feasible: an exact primal active set from there
            up, low = np.isfinite(upper_y), np.isfinite(lower_y)
            G = np.concatenate([C_y[up], -C_y[low]])
            h = np.concatenate([upper_y[up], -lower_y[low]])
            key = (index, n)
            last = self._working.get(key)  # (row count, working set)
            guess = last[1] if last is not None and last[0] == G.shape[0] else None
            y_w, working = projection_active_set(q, G, h, y0, guess)
            self._working[key] = (G.shape[0], np.asarray(working, dtype=np.int64))
            self._working_version = self.__dict__.get("_working_version", 0) + 1
            return self._exact_on_active(level, r, c, C, lower, upper, c + T @ y_w)
        P = np.eye(n)  # writable: proxsuite rejects a read-only P
        backend_key = ("level", index, n)
        # the last active set first: its KKT point is the optimum in any
        # orthonormal frame of y. Only when it fails does the backend
        # warm-start, from its last solve's y: the frame is then aligned to
        # that solve's (kept by _alignment)
        y: np.ndarray | None = self.backend.hot_start(
            P, q, C_y, lower_y, upper_y, backend_key
        )
        if y is None:
            R = self._alignment(T, level.basis, index)
            T, q, C_y, y0 = T @ R, R.T @ q, C_y @ R, R.T @ y0
            try:
                y = self.backend.solve_bounds(
                    P, q, C_y, lower_y, upper_y, backend_key, hot_start=False
                )
            except QPBackendError:
                y = None
        if y is None or not _holds_tightly(C_y, lower_y, upper_y, y):
            # the backend failed or stopped short of the rows (badly scaled
            # rows): an exact active set (primal from s = 0 if feasible, else
            # dual), if the rows have a common point
            up, low = np.isfinite(upper_y), np.isfinite(lower_y)
            G = np.concatenate([C_y[up], -C_y[low]])
            h = np.concatenate([upper_y[up], -lower_y[low]])
            exact: np.ndarray | None
            if holds(C, lower, upper, np.zeros(n)):  # s = 0 feasible: primal
                exact = projection_active_set(q, G, h, y0)[0]
            else:
                exact = dual_active_set(q, G, h)
            if exact is not None and _holds_tightly(C_y, lower_y, upper_y, exact):
                y = exact
            elif y is None or not _holds_tightly(C_y, lower_y, upper_y, y, 10.0):
                # (nearly) no common point: last, the level unwhitened (rows
                # of very different scale), else the caller relaxes the rows
                s = self._unwhitened(level, index, r, c, C, lower, upper, weight)
                if s is not None:
                    return s
                if not widened:
                    # a common point to the controller's tolerance but not to
                    # the solvers' (on unit rows): e.g. a relaxation's bounds,
                    # held to KKT_TOLERANCE in the rows' own units, miss by
                    # 1e-7 on rows of norm 1e-2. Once more, every bound
                    # widened by WIDENING [unit of the row]
                    return self._level_qp(
                        level,
                        index,
                        r,
                        c,
                        C,
                        lower - WIDENING,
                        upper + WIDENING,
                        widened=True,
                    )
                raise QPBackendError(
                    f"{self.solver}: the rows of {level.name} have no common "
                    "point (to rounding)"
                )
        return self._exact_on_active(level, r, c, C, lower, upper, c + T @ y)

    def _unwhitened(
        self,
        level: _Level,
        index: int,
        r: np.ndarray,
        c: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        weight: float,
    ) -> np.ndarray | None:
        r""":math:`\min\|As - r\|^2 + w\|s - c\|^2` by the backend in s, or None.

        Accepted if it keeps the rows to the controller's final tolerance.
        """
        A = level.A
        n = A.shape[1]
        P = A.T @ A
        P.flat[:: n + 1] += weight
        try:
            s = self.backend.solve_bounds(
                P, -(A.T @ r) - weight * c, C, lower, upper, ("level s", index, n)
            )
        except QPBackendError:
            return None
        return s if _holds_tightly(C, lower, upper, s, 10.0) else None

    def _exact_on_active(
        self,
        level: _Level,
        r: np.ndarray,
        c: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        s: np.ndarray,
    ) -> np.ndarray:
        r"""The level's optimum without :math:`\rho`, on the rows active at s.

        On the active rows :math:`C_W s = d_W` (:math:`s = s_p + N_W t`), the
        level's own cost :math:`\|As - r\|^2 + w\|s - c\|^2` is minimised
        by least squares, t held near the regularised solution only in the
        directions the cost does not see. Returned if it keeps every row and
        costs no more than s, else s: the regularisation then biases the
        level's residual by :math:`O(\rho)` at most.
        """
        if C.shape[0] == 0 or level.n_null == 0:
            return s  # no rows, or no regularisation in ker A: s is exact
        top2 = max(1.0, float(level.sigma2[0])) if level.sigma2.shape[0] else 1.0
        w = level.lam2 + QP_REGULARIZATION
        hold2 = QP_REGULARIZATION * top2  # pull to the regularised t
        if _hierarchy_kernel.ENABLED:  # the same, compiled
            exact = np.empty(s.shape[0])
            try:
                polished = _hierarchy_kernel.polish(
                    C, lower, upper, level.A, r, c, s, w, hold2, exact
                )
            except TypeError:  # not C-contiguous float64 arrays: the numpy code
                pass
            else:
                return exact if polished else s
        value = C @ s
        # (a bound's rounding share capped: an infinite bound is never reached)
        at_upper = value >= upper - 10.0 * (
            ROW_TOLERANCE + ROW_ROUNDING * np.minimum(np.abs(upper), BIG)
        )
        at_lower = value <= lower + 10.0 * (
            ROW_TOLERANCE + ROW_ROUNDING * np.minimum(np.abs(lower), BIG)
        )
        at_lower &= ~at_upper
        active = np.flatnonzero(at_upper | at_lower)
        if not active.shape[0]:
            return s
        C_w = C[active]  # (k, n)
        d_w = np.where(at_upper[active], upper[active], lower[active])
        U, sigma, Vt = _svd(C_w)
        threshold = RANK_TOLERANCE * max(1.0, float(sigma[0]))
        rank = (
            sigma.shape[0]
            if sigma[-1] > threshold
            else int(np.count_nonzero(sigma > threshold))
        )
        n = C.shape[1]
        if rank == n:
            return s
        s_p = Vt[:rank].T @ ((U[:, :rank].T @ d_w) / sigma[:rank])
        N_w = Vt[rank:].T  # (n, n - rank) orthonormal basis of ker C_w
        A = level.A
        # min |A N t - (r - A s_p)|^2 + w |N t - (c - s_p)|^2 + hold2 |t - t_s|
        # (t_s = N^T (s - s_p)); N orthonormal: the last two terms are
        # mu |t - t0|^2 + const, mu = w + hold2, t0 their weighted mean. With
        # t = t0 + delta, a ridge regression on B = A N by B's SVD
        mu = w + hold2
        t0 = N_w.T @ ((w / mu) * (c - s_p) + (hold2 / mu) * (s - s_p))
        x0 = s_p + N_w @ t0
        B = A @ N_w  # (m, n - rank)
        Ub, sb, Vbt = _svd(B, full_matrices=False)
        e = r - A @ x0
        # singular values at rounding level are zero (as the levels' step
        # maps): sigma / (sigma^2 + mu) would scale their noise by 1 / mu
        cut = max(B.shape) * _EPS * (float(sb[0]) if sb.shape[0] else 0.0)
        factor = np.where(sb > cut, sb / (sb * sb + mu), 0.0)
        delta = Vbt.T @ (factor * (Ub.T @ e))
        s_exact = x0 + N_w @ delta
        if not _holds_tightly(C, lower, upper, s_exact):
            return s
        e_s, d_s = A @ s - r, s - c
        e_x, d_x = A @ s_exact - r, s_exact - c
        before = float(e_s @ e_s + w * (d_s @ d_s))
        after = float(e_x @ e_x + w * (d_x @ d_x))
        return s_exact if after <= before + 1e-12 * (1.0 + before) else s

    def _alignment(
        self, T: np.ndarray, basis: np.ndarray | None, index: int
    ) -> np.ndarray:
        r"""R orthogonal: the frame T R is the closest to the previous tick's (in z).

        The Hessian in y stays the identity for any R; R (orthogonal
        Procrustes: :math:`R = \mathrm{polar}(T^TB^TF_{prev})`) removes the
        arbitrary signs and rotations of the SVD between ticks, so warm
        starts (the previous y) stay meaningful.
        """
        frame = T if basis is None else basis @ T  # (nz, n) columns in z
        key = (index, T.shape[1], frame.shape[0])
        previous = self._frames.get(key)
        if previous is None:
            R = np.eye(T.shape[1])
        else:
            U, _, Wt = np.linalg.svd(frame.T @ previous)
            R = U @ Wt
        self._frames[key] = frame @ R
        return R

    def __repr__(self) -> str:
        return f"HierarchicalQPController(level={self.level!r}, solver={self.solver!r})"
