r"""Task: drive an operational quantity to its reference, at velocity or torque level.

Velocity level (paper eq. 16–18): a task asks for

.. math::

    \bar J u = \dot\xi_{ref} - K e, \qquad e = \xi - \xi_d,\ \bar J = J S,

Torque level (eq. 25–26): the task acceleration is affine in :math:`\dot u`,

.. math::

    \ddot\xi = \bar J \dot u + \dot{\bar J} u \quad (\text{"drift"}), \qquad
    \ddot\xi_d = \ddot\xi_{ref} - K_p e - K_d \dot e,\
    \dot e = \bar J u - \dot\xi_{ref},

with :math:`K_p = K^2` and :math:`K_d = 2\sqrt{K_p}` by default (critical
damping, a double pole at :math:`-K`: the same time constant as the velocity
level).
"""

from __future__ import annotations

import abc
import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import numpy.typing as npt

from wbc.exceptions import TaskDefinitionError

if TYPE_CHECKING:
    from collections.abc import Callable

    from wbc.model.dynamics import ExternalWrench
    from wbc.model.robot_state import RobotState

    # writer(state, J_out (k, nu), b_out (k,)): see Task._velocity_row_writer
    RowWriter = Callable[[RobotState, np.ndarray, np.ndarray], None]


_UNSET = object()  # no gains kept yet (see Task._torque_gains)


def _check_gain(value: float | None, name: str, unit: str) -> float | None:
    if value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise TaskDefinitionError(
            f"{name} must be a number {unit}, got {value!r}"
        ) from exc
    if not math.isfinite(number) or number < 0.0:
        raise TaskDefinitionError(
            f"{name} must be finite and >= 0 {unit}, got {value!r}"
        )
    return number


class Task(abc.ABC):
    r"""Drive an operational quantity :math:`\xi(q)` to its reference :math:`\xi_d`.

    Subclasses give :meth:`compute_error` and :meth:`compute_jacobian` (on u,
    so a task never sees a wheel spin rate) and, at torque level,
    :meth:`compute_drift`. A task builds no QP matrices: every controller reads
    the same (Jacobian, desired velocity or acceleration, weight).

    Args:
        dimension: Number k of error coordinates.
        weight: Weight of each error coordinate (> 0), scalar or shape (k,).
        gain: Velocity-level feedback gain :math:`K` [1/s] (>= 0).
        priority: Hierarchy level; 0 is the highest.
        name: Name used in status reports; defaults to a description.
        kp: Torque-level stiffness :math:`K_p` [1/s²]; default ``gain**2``.
        kd: Torque-level damping :math:`K_d` [1/s]; default ``2 sqrt(kp)``.

    Attributes:
        dimension: k.
        weight: Weight of each error coordinate, shape (k,).
        gain: :math:`K` [1/s].
        priority: Hierarchy level (0 highest).
        name: Name in status reports.

    Raises:
        TaskDefinitionError: for a negative or non-finite gain, a non-positive
            weight or a weight of the wrong size.
    """

    error_unit: ClassVar[str] = ""  # "m", "rad", ...: printed in status reports

    def __init__(
        self,
        dimension: int,
        weight: npt.ArrayLike = 1.0,
        gain: float = 1.0,
        priority: int = 0,
        name: str | None = None,
        kp: float | None = None,
        kd: float | None = None,
    ) -> None:
        self.dimension = int(dimension)
        self.gain: float = _check_gain(gain, "gain", "[1/s]") or 0.0
        self._kp = _check_gain(kp, "kp", "[1/s^2]")
        self._kd = _check_gain(kd, "kd", "[1/s]")
        self.weight = weight
        if isinstance(priority, bool) or not isinstance(priority, (int, np.integer)):
            raise TaskDefinitionError(f"priority must be an int >= 0, got {priority!r}")
        if priority < 0:
            raise TaskDefinitionError(
                f"priority must be >= 0 (0 is highest), got {priority}"
            )
        self.priority = int(priority)
        self.name = name if name is not None else self._default_name()

    # ------------------------------------------------------------ parameters
    def _check_weight(self, weight: npt.ArrayLike) -> np.ndarray:
        try:
            w = np.array(weight, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TaskDefinitionError(
                f"weight must be numeric, got {weight!r}"
            ) from exc
        if w.ndim == 0:
            w = np.full(self.dimension, float(w))
        if w.shape != (self.dimension,):
            raise TaskDefinitionError(
                f"weight must be a scalar or have {self.dimension} entries (one per "
                f"error coordinate), got shape {w.shape}"
            )
        if not np.all(np.isfinite(w)) or np.any(w <= 0.0):
            raise TaskDefinitionError(f"weights must be finite and > 0, got {w}")
        w.setflags(write=False)  # change it with set_weight (controllers cache it)
        return w

    @property
    def weight(self) -> np.ndarray:
        """Weight of each error coordinate, shape (k,) (read-only array)."""
        return self._weight

    @weight.setter
    def weight(self, weight: npt.ArrayLike) -> None:
        self._weight = self._check_weight(weight)

    def set_weight(self, weight: npt.ArrayLike) -> None:
        """Change the weight (scalar or one per error coordinate, > 0)."""
        self.weight = weight

    @property
    def kp(self) -> float:
        """Torque-level stiffness :math:`K_p` [1/s²] (default :math:`K^2`)."""
        return float(self.gain) ** 2 if self._kp is None else self._kp

    @property
    def kd(self) -> float:
        r"""Torque-level damping :math:`K_d` [1/s] (default :math:`2\sqrt{K_p}`)."""
        return 2.0 * math.sqrt(self.kp) if self._kd is None else self._kd

    # (gain, _kp, _kd, (kp, kd)): the last gains, kept while the three are the
    # same objects (a float gain: immutable); see _torque_gains
    _gains_memo: tuple[object, object, object, tuple[float, float]] = (
        _UNSET,
        _UNSET,
        _UNSET,
        (0.0, 0.0),
    )

    def _torque_gains(self) -> tuple[float, float]:
        """(:attr:`kp`, :attr:`kd`) in one call (the same values).

        Kept while ``gain``, ``_kp`` and ``_kd`` are the same objects and the
        gain a float (the writers read ``_gains_memo`` themselves).
        """
        gain = self.gain
        memo = self._gains_memo
        if memo[0] is gain and memo[1] is self._kp and memo[2] is self._kd:
            return memo[3]
        kp = float(gain) ** 2 if self._kp is None else self._kp
        gains = kp, (2.0 * math.sqrt(kp) if self._kd is None else self._kd)
        if type(gain) is float:  # (an array could change in place)
            self._gains_memo = (gain, self._kp, self._kd, gains)
        return gains

    def _default_name(self) -> str:
        return type(self).__name__

    # ------------------------------------------------------------ velocity level
    @abc.abstractmethod
    def compute_error(self, state: RobotState) -> np.ndarray:
        r"""Error :math:`e = \xi - \xi_d` in [error_unit], shape (k,)."""

    @abc.abstractmethod
    def compute_jacobian(self, state: RobotState) -> np.ndarray:
        r"""Jacobian :math:`\bar J` on u: :math:`\dot\xi = \bar J u`, shape (k, nu)."""

    def compute_reference_velocity(self, state: RobotState) -> np.ndarray:
        """Feed-forward velocity [error_unit/s], shape (k,); zero by default."""
        return np.zeros(self.dimension)

    def compute_desired_velocity(self, state: RobotState) -> np.ndarray:
        r""":math:`\dot\xi_{ref} - K e` [error_unit/s], shape (k,)."""
        e = self.compute_error(state)
        return self.compute_reference_velocity(state) - self.gain * e

    # ------------------------------------------------------------ torque level
    def compute_drift(self, state: RobotState) -> np.ndarray:
        r"""Task acceleration at :math:`\dot u = 0`, :math:`\dot{\bar J} u`, shape (k,).

        Zero by default (tasks whose Jacobian is constant).
        """
        return np.zeros(self.dimension)

    def compute_reference_acceleration(self, state: RobotState) -> np.ndarray:
        """Feed-forward acceleration [error_unit/s²], shape (k,); zero by default."""
        return np.zeros(self.dimension)

    def compute_error_rate(self, state: RobotState) -> np.ndarray:
        r""":math:`\dot e = \bar J u - \dot\xi_{ref}` [error_unit/s], shape (k,)."""
        J = self.compute_jacobian(state)
        if type(J) is not np.ndarray:
            J = np.asarray(J, dtype=float)
        return J.dot(state.u) - self.compute_reference_velocity(state)

    def compute_desired_acceleration(self, state: RobotState) -> np.ndarray:
        r""":math:`\ddot\xi_{ref} - K_p e - K_d \dot e` [error_unit/s²], shape (k,)."""
        e = self.compute_error(state)
        e_dot = self.compute_error_rate(state)
        return (
            self.compute_reference_acceleration(state) - self.kp * e - self.kd * e_dot
        )

    # ------------------------------------------------------------ fast path
    def _velocity_row_writer(self) -> RowWriter | None:
        r"""A function writing this task's velocity-level rows in place, or None.

        For the controllers' steady ticks: ``writer(state, J_out, b_out)``
        writes :meth:`compute_desired_velocity` into ``b_out`` (k,) and
        :meth:`compute_jacobian` into ``J_out`` (k, nu), bit for bit, or
        leaves ``J_out`` as it is when the Jacobian is constant (it was
        filled from :meth:`compute_jacobian` once). None (the default) means
        the controller calls the two methods.
        """
        return None

    def _torque_row_writer(self) -> RowWriter | None:
        """As :meth:`_velocity_row_writer` at torque level.

        ``b_out`` receives :meth:`compute_desired_acceleration` minus
        :meth:`compute_drift` (the rows the controllers stack); None (the
        default) means the controller calls the methods.
        """
        return None

    def external_wrenches(self, state: RobotState) -> tuple[ExternalWrench, ...]:
        r"""Contact wrenches this task models (the :math:`\bar B^T f_c` term); none."""
        return ()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, gain={self.gain})"
