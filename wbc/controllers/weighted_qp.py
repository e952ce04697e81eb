r"""WeightedQPController: every task as a weighted cost, every constraint hard.

Velocity level (x = u):

.. math::

    \min_u \sum_i \|W_i^{1/2}(\bar J_i u - \dot\xi_{d,i})\|^2
    + (\epsilon + \lambda^2)\|u\|^2 \quad \text{s.t.}\quad G u \le h .

Torque level (x = (u̇, Γ) with the dynamics eliminated, see
:mod:`wbc.controllers.formulation`): the task rows are accelerations, and
:math:`\epsilon_\Gamma\|W_\Gamma^{1/2}\Gamma\|^2` distributes the torque of
over-actuated bases. Task priorities are ignored (use the hierarchical
controller for strict priorities); potentials enter as
:math:`\|u - u_0\|^2_{W}` with :math:`u_0 = -K S^T\nabla\mathcal P`.

The damping :math:`\lambda` follows the smallest singular value
:math:`\sigma_{min}` of the stacked, weighted task rows (see
:func:`~wbc.controllers.least_squares.adaptive_damping`). Hot path: with
:math:`A` those rows, one Cholesky factorisation of
:math:`A^TA - \sigma_0^2 I` tells whether :math:`\sigma_{min} \ge \sigma_0`
(no damping), and one of :math:`P = A^TA + (\epsilon + \lambda^2)I` gives the
unconstrained optimum :math:`-P^{-1}q`, the answer whenever it keeps every
row, and the factor of the QP's hot start. Near a singularity, or when P is
too ill-conditioned for the normal equations (condition bound above
:data:`CONDITION_LIMIT`), the SVD of the rows is used instead, as before.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.linalg import lapack

from wbc.constraints.constraint import Constraint
from wbc.controllers.command import Command, Status, _set_time
from wbc.controllers.formulation import Formulation, scaled_identity
from wbc.controllers.least_squares import (
    QP_REGULARIZATION,
    adaptive_damping,
    cholesky,
    damped_solve,
    solve_bounded,
)
from wbc.controllers.qp_controller import QPController
from wbc.model.robot_state import RobotState
from wbc.tasks.task import Task

CONDITION_LIMIT = 1e9  # above this bound on cond(P), solve by SVD
_clock = time.perf_counter
_PROBE_THRESHOLD = 0.02  # sigma_0 used to bound cond(P) when damping is off


class _WeightedProblem:
    """The QP of one tick without its rows: P, q and the unconstrained optimum."""

    __slots__ = ("P", "q", "factor", "z_free")

    def __init__(
        self,
        P: np.ndarray,
        q: np.ndarray,
        factor: np.ndarray | None,
        z_free: np.ndarray,
    ) -> None:
        self.P = P
        self.q = q
        self.factor = factor  # lower Cholesky factor of P, or None
        self.z_free = z_free  # -P^-1 q


def _fast_module() -> Any:
    """:mod:`wbc.controllers._weighted_fast` (numba), or None if numba is missing.

    Imported on the first controller made, not with :mod:`wbc`: numba and
    the compiled kernel (from its on-disk cache) take ~0.3 s to load.
    """
    global _FAST
    if _FAST is None:
        try:
            from wbc.controllers import _weighted_fast
        except ImportError:  # pragma: no cover - numba is a dependency
            _FAST = False
        else:
            _FAST = _weighted_fast
    return _FAST or None


_FAST: Any = None


class WeightedQPController(QPController):
    """Weighted least squares on the tasks under hard inequalities.

    See :class:`~wbc.controllers.qp_controller.QPController` for the arguments.

    Steady ticks (the same task and constraint objects as the last tick, the
    last active set still optimal) take a fused path
    (:mod:`wbc.controllers._weighted_fast`): the same command as the
    reference path, to rounding, in a fraction of the time. Set
    ``fast_path = False`` to send every tick through the reference path.
    """

    fast_path: bool = True
    _plain: bool = False  # set per instance: _compute not overridden

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._fast: Any = None  # the workspace of the fast tick
        # compute_command may skip _compute on a steady tick (not if overridden)
        self._plain = type(self)._compute is WeightedQPController._compute
        _fast_module()  # numba and the kernel loaded here, not on the first tick

    def __getstate__(self) -> dict[str, Any]:
        """Without the fast tick's workspace (made again on the next tick)."""
        state = self.__dict__.copy()
        state["_fast"] = None
        return state

    def compute_command(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        constraints: Sequence[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        """See :meth:`Controller.compute_command`.

        A steady tick (a float dt in (0, inf), finite q and u, the fast
        tick's workspace matching the tasks and constraints) goes straight to
        the fast tick; any other tick, and one the fast tick cannot finish
        (handed over with what it evaluated), takes the base class's path. A
        subclass that overrides ``_compute`` always takes the base path.
        """
        fast = self.__dict__.get("_fast")
        if fast is not None and self.fast_path and fast.supported and self._plain:
            start = _clock()
            try:
                result = fast.steady(self, state, tasks, constraints, dt)
            except Exception:  # the base class's path says what went wrong
                result = None
            if type(result) is tuple:  # (command, status), checked finite
                _set_time(result[1], _clock() - start)
                return result
            self._handed_over = result  # what _compute needs not evaluate again
            try:
                return super().compute_command(state, tasks, constraints, dt)
            finally:
                self.__dict__.pop("_handed_over", None)  # never kept past the tick
        return super().compute_command(state, tasks, constraints, dt)

    def _compute(
        self,
        state: RobotState,
        tasks: list[Task],
        constraints: list[Constraint],
        dt: float,
    ) -> tuple[Command, Status]:
        module = _FAST or None
        fast = self.__dict__.get("_fast")
        use = module is not None and self.fast_path
        # what this tick's steady_tick evaluated (its workspace matched), if any
        evaluated = self.__dict__.pop("_handed_over", None)
        if evaluated is None:
            if use and fast is not None and fast.matches(state, tasks, constraints):
                if fast.supported:
                    result = fast.tick(self, state, tasks, constraints, dt)
                    if type(result) is tuple:  # (command, status)
                        return result
                    evaluated = result  # the reference path needs not call again
            else:
                fast = None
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
        if module is not None and self.fast_path and (fast is None or fast.stale):
            self._fast = module.FastTick(f, tasks, constraints)
        return out

    def _task_matrix(self, f: Formulation) -> tuple[np.ndarray, np.ndarray]:
        r"""Stacked rows :math:`W^{1/2}\bar J` (k, nu) and :math:`W^{1/2}b` (k,)."""
        J, b, _, _ = f.stacked_tasks
        return J * f.sqrt_weight_column, b * f.sqrt_weights

    def _damping(self, A: np.ndarray, nz: int, gram: np.ndarray) -> tuple[float, float]:
        r""":math:`\lambda^2` and a lower bound on :math:`\lambda_{min}(A^TA)`.

        :math:`\sigma_{min}` is the :math:`\min(k, n_z)`-th singular value of
        the rows on z (zero if that exceeds nu: the torque-distribution
        columns of z carry no task row). ``gram`` is :math:`A^TA`.
        """
        k, nu = A.shape
        m = min(k, nz)
        damping, threshold = self.damping, self.singular_threshold
        damped = damping > 0.0 and threshold > 0.0
        if m == 0:
            return adaptive_damping(1.0, damping, threshold), 0.0
        if m > nu:  # structurally rank deficient on z
            return adaptive_damping(0.0, damping, threshold), 0.0
        if m != nu:
            gram = A.dot(A.T)  # (m, m): the same nonzero eigenvalues
        probe = threshold if damped else _PROBE_THRESHOLD
        shifted = gram - scaled_identity(m, probe * probe)
        if lapack.dpotrf(shifted, lower=1, overwrite_a=1)[1] == 0:
            return 0.0, (probe * probe if m == nu == nz else 0.0)  # sigma >= probe
        if not damped:
            return 0.0, 0.0
        eigenvalues = lapack.dsyevd(gram, compute_v=0)[0]
        lowest = max(float(eigenvalues[0]), 0.0)
        lam2 = adaptive_damping(math.sqrt(lowest), damping, threshold)
        return lam2, (lowest if m == nu == nz else 0.0)

    def _torque_scale(self, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r""":math:`\epsilon_\Gamma W` (n_m,) and as a column, reused while W is kept.

        Recomputed when W is another array, or a writeable one, or when
        :math:`\epsilon_\Gamma` changed.
        """
        eps = self.torque_regularization
        cached = self.__dict__.get("_torque_scale_cache")
        if (
            cached is not None
            and cached[0] is weight
            and cached[1] == eps
            and not weight.flags.writeable
        ):
            return cached[2], cached[3]
        scale2 = eps * weight
        column = scale2[:, None]
        self.__dict__["_torque_scale_cache"] = (weight, eps, scale2, column)
        return scale2, column

    def _prepare(self, f: Formulation) -> _WeightedProblem:
        nu, nz = f.nu, f.nz
        A, r = self._task_matrix(f)  # on u; z = (u or u_dot, gamma)
        gram = A.T.dot(A)  # a new array: P below is filled in it
        lam2, lowest = self._damping(A, nz, gram)
        d = lam2 + self.regularization
        weight = d + QP_REGULARIZATION
        q = -A.T.dot(r)
        if nz == nu:
            P = gram
        else:
            P = np.zeros((nz, nz))
            P[:nu, :nu] = gram
            q = np.concatenate([q, np.zeros(nz - nu)])
        torque_rows = f.level == "torque" and self.torque_regularization > 0
        if torque_rows:  # + eps ||W^1/2 Gamma||^2, Gamma = offset + torque_map z
            scale2, column = self._torque_scale(f.torque_weight)  # (n_m,), (n_m, 1)
            T = f.torque_map  # (n_m, nz)
            P += T.T.dot(column * T)
            q += T.T.dot(scale2 * f.torque_offset)
        if not P.flags.c_contiguous:
            P = np.ascontiguousarray(P)
        diagonal = P.ravel()[:: nz + 1]  # a view (P is contiguous)
        bound = (float(diagonal.sum()) + nz * weight) / (lowest + weight)
        diagonal += weight  # P = A^T A (+ torque rows) + weight I
        factor = cholesky(P) if bound <= CONDITION_LIMIT else None
        if factor is not None:
            z_free = lapack.dpotrs(factor, q, lower=1)[0]
            z_free *= -1.0
        else:  # exact minimum-norm solution by SVD (singular or damped rows)
            rows, rhs = (
                [A if nz == nu else np.hstack([A, np.zeros((A.shape[0], nz - nu))])],
                [r],
            )
            if torque_rows:
                scale = np.sqrt(self.torque_regularization * f.torque_weight)
                rows.append(scale[:, None] * f.torque_map)
                rhs.append(-scale * f.torque_offset)
            z_free = damped_solve(np.vstack(rows), np.concatenate(rhs), d)
        return _WeightedProblem(P, q, factor, z_free)

    def _free_z(self, f: Formulation, problem: object) -> np.ndarray:
        assert isinstance(problem, _WeightedProblem)
        return problem.z_free

    def _solve_z(
        self,
        f: Formulation,
        problem: object,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> tuple[np.ndarray, list[str]]:
        assert isinstance(problem, _WeightedProblem)
        result = solve_bounded(
            self.backend,
            problem.P,
            problem.q,
            problem.z_free,
            C,
            lower,
            upper,
            key="weighted",
            factor=problem.factor,
        )
        return result.z, []

    def __repr__(self) -> str:
        return f"WeightedQPController(level={self.level!r}, solver={self.solver!r})"
