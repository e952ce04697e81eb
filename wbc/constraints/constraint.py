r"""Constraint: linear inequalities on the decision variables of one control tick.

A constraint returns ``Inequality(G, h, variable)`` meaning :math:`G x \le h`
on one variable:

- ``"u"``: the reduced velocity commanded for the coming tick (velocity
  level), or the velocity reached after it at torque level, where the
  controller substitutes :math:`u = u_{prev} + \Delta t\,\dot u`;
- ``"u_dot"``: the reduced acceleration (torque level), or
  :math:`(u - u_{prev})/\Delta t` at velocity level;
- ``"torque"``: the motor torques Γ (torque level only; ignored at
  velocity level).

``None`` means nothing to restrict now. Rolling without slipping is built
into S and never appears as a constraint. When the hard constraints of a
tick cannot all hold, controllers relax the lowest-priority relaxable one
(largest ``priority`` number) by the least amount and name it.

The controllers read the two-sided form ``Bounds(C, lower, upper, variable)``,
:math:`l \le C x \le u`, from :meth:`Constraint.compute_bounds`: by default
the rows of ``compute_inequalities`` with :math:`l = -\infty`; the built-in
constraints give both sides of a row at once (half the rows for the solver,
the same set).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np

from wbc.exceptions import ConstraintDefinitionError

if TYPE_CHECKING:
    from wbc.model.robot_state import RobotState

Variable = Literal["u", "u_dot", "torque"]
VARIABLES: tuple[Variable, ...] = ("u", "u_dot", "torque")


@dataclass(frozen=True)
class Inequality:
    r"""Rows :math:`G x \le h` on one decision variable.

    Attributes:
        G: Shape (m, n) with n = nu (``"u"``, ``"u_dot"``) or n_motors
            (``"torque"``).
        h: Shape (m,).
        variable: ``"u"``, ``"u_dot"`` or ``"torque"``.
    """

    G: np.ndarray
    h: np.ndarray
    variable: Variable = "u"

    def __post_init__(self) -> None:
        if self.variable not in VARIABLES:
            raise ConstraintDefinitionError(
                f"variable must be one of {VARIABLES}, got {self.variable!r}"
            )
        G = np.atleast_2d(np.asarray(self.G, dtype=float))
        h = np.atleast_1d(np.asarray(self.h, dtype=float))
        if G.shape[0] != h.shape[0] or h.ndim != 1:
            raise ConstraintDefinitionError(
                f"G {G.shape} and h {h.shape} must have the same number of rows"
            )
        object.__setattr__(self, "G", G)
        object.__setattr__(self, "h", h)

    def violation(self, x: np.ndarray) -> float:
        """Largest :math:`(G x - h)_i` (<= 0 when the rows hold)."""
        if self.G.shape[0] == 0:
            return -np.inf
        return float(np.max(self.G @ x - self.h))


_IDENTITIES: dict[int, np.ndarray] = {}


def identity_rows(n: int) -> np.ndarray:
    """A shared read-only identity (n, n): rows that select every variable.

    Controllers recognise it (:func:`is_identity_rows`) and skip the product.
    """
    eye = _IDENTITIES.get(n)
    if eye is None:
        eye = _IDENTITIES[n] = np.eye(n)
        eye.setflags(write=False)
    return eye


def is_identity_rows(C: np.ndarray) -> bool:
    """True if C is the shared identity of :func:`identity_rows`."""
    return _IDENTITIES.get(C.shape[0]) is C


class Bounds(NamedTuple):
    r"""Two-sided rows :math:`l \le C x \le u` on one decision variable.

    The same set as the :class:`Inequality` rows :math:`[C; -C]x \le [u; -l]`
    (rows with an infinite bound dropped). No checks: built every tick.

    Attributes:
        C: Shape (m, n), n as in :class:`Inequality`.
        lower: Shape (m,); ``-inf`` where a row has no lower bound.
        upper: Shape (m,); ``inf`` where a row has no upper bound.
        variable: ``"u"``, ``"u_dot"`` or ``"torque"``.
    """

    C: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    variable: Variable = "u"


class Constraint(abc.ABC):
    """A set of hard linear inequalities, recomputed every tick.

    Args:
        name: Name in status reports and relaxation messages.
        priority: 0 is the most important; the largest number is relaxed first.
        relaxable: False for physical limits that a controller must never
            relax (it brakes instead).

    Raises:
        ConstraintDefinitionError: for a negative priority.
    """

    def __init__(self, name: str, priority: int = 0, relaxable: bool = True) -> None:
        if isinstance(priority, bool) or not isinstance(priority, (int, np.integer)):
            raise ConstraintDefinitionError(
                f"priority must be an int, got {priority!r}"
            )
        if priority < 0:
            raise ConstraintDefinitionError(f"priority must be >= 0, got {priority}")
        self.name = str(name)
        self.priority = int(priority)
        self.relaxable = bool(relaxable)

    @abc.abstractmethod
    def compute_inequalities(self, state: RobotState, dt: float) -> Inequality | None:
        """Rows for this tick of length ``dt`` [s], or None."""

    def compute_bounds(self, state: RobotState, dt: float) -> Bounds | None:
        r"""The rows as :math:`l \le C x \le u` (what the controllers read), or None.

        Default: ``compute_inequalities`` with :math:`l = -\infty`. Override to
        give both sides of a row at once.
        """
        ineq = self.compute_inequalities(state, dt)
        if ineq is None or ineq.G.shape[0] == 0:
            return None
        return Bounds(ineq.G, np.full(ineq.h.shape, -np.inf), ineq.h, ineq.variable)

    def _bounds_writer(self) -> BoundsWriter | None:
        """A function writing this constraint's bounds in place, or None.

        For the controllers' steady ticks: ``writer(state, dt, lower_out,
        upper_out)`` writes :meth:`compute_bounds`' lower and upper, bit for
        bit, for a constraint whose rows always have the same C (filled from
        :meth:`compute_bounds` once), variable and count. None (the default)
        means the controller calls :meth:`compute_bounds`.
        """
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, priority={self.priority})"


# writer(state, dt [s], lower_out (m,), upper_out (m,)): see Constraint._bounds_writer
BoundsWriter = Callable[["RobotState", float, np.ndarray, np.ndarray], None]
