r"""Constraint arbitration with hysteresis and :math:`\beta^2` switches (paper §IV.C).

Each potential function :math:`\mathcal P_i` (joint-limit margin, obstacle
distance, ...) has a criticality :math:`c_i(state)`: a dimensionless number,
comparable between potentials (for instance 0 far from the limit, 1 at it).
A potential becomes *active* when :math:`c_i \ge` ``activate_at`` and stops
being active when :math:`c_i <` ``release_at`` (hysteresis:
``release_at < activate_at``). At every tick the :class:`Arbitrator` keeps
the selected potential while it is active, and hands over to another active
one only if that one is more critical by at least the challenger's hysteresis
width (``activate_at - release_at``, or a fixed ``switch_margin``). With equal
thresholds the selection is the plain most-critical-active rule, which
chatters near a boundary; the hysteresis removes that. A switch blends

.. math::

    \mathcal P(t) = \mathcal P_{new}(t) \beta(t)^2
                  + \mathcal P_{old}(t) (1 - \beta(t)^2)

over ``blend_time`` (the weights are returned; the controller mixes the
potentials' gradients, or raises their weights in a QP).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.exceptions import MissionDefinitionError
from wbc.mission.blending import Blend


class ArbitratedPotential:
    """A potential function with a criticality and hysteresis thresholds.

    Args:
        potential: The potential (any object; the controller uses it, e.g.
            its ``compute_gradient``).
        criticality: ``state -> float``, dimensionless, higher = more critical.
        activate_at: Criticality at or above which the potential becomes active.
        release_at: Criticality under which it stops being active;
            ``release_at <= activate_at`` (equal: no hysteresis).
        name: Unique name; the potential's ``name`` attribute if None.

    Attributes:
        active: Hysteresis state.
        criticality_value: Last finite criticality (-inf before the first).

    Raises:
        MissionDefinitionError: if a threshold is not finite, or
            ``release_at > activate_at``, or no name can be found.
    """

    def __init__(
        self,
        potential: Any,
        criticality: Callable[[Any], float],
        activate_at: float,
        release_at: float,
        name: str | None = None,
    ) -> None:
        if not callable(criticality):
            raise MissionDefinitionError(
                f"criticality must be a callable(state) -> float, got {criticality!r}"
            )
        self.potential = potential
        self.criticality = criticality
        self.activate_at = float(activate_at)
        self.release_at = float(release_at)
        label = name if name is not None else getattr(potential, "name", None)
        if not isinstance(label, str) or not label:
            raise MissionDefinitionError(
                f"give a name to the arbitrated potential {potential!r}"
            )
        self.name = label
        if not (math.isfinite(self.activate_at) and math.isfinite(self.release_at)):
            raise MissionDefinitionError(
                f"{label}: thresholds must be finite, got activate_at={activate_at}, "
                f"release_at={release_at}"
            )
        if self.release_at > self.activate_at:
            raise MissionDefinitionError(
                f"{label}: release_at={release_at} must be <= activate_at="
                f"{activate_at} (release under the activation level: hysteresis; "
                "equal values disable it)"
            )
        self.reset()

    @property
    def hysteresis(self) -> float:
        """Width ``activate_at - release_at`` (>= 0)."""
        return self.activate_at - self.release_at

    def reset(self) -> None:
        """Inactive, no criticality seen."""
        self.active = False
        self.criticality_value = -math.inf

    def update(self, state: Any) -> float:
        """Evaluate the criticality and update :attr:`active` (hysteresis).

        A non-finite criticality leaves the state and the last value unchanged.

        Returns:
            The criticality used (the last finite one).
        """
        value = float(self.criticality(state))
        if math.isfinite(value):
            self.criticality_value = value
            if self.active and value < self.release_at:
                self.active = False
            elif not self.active and value >= self.activate_at:
                self.active = True
        return self.criticality_value

    def __repr__(self) -> str:
        return (
            f"ArbitratedPotential({self.name!r}, activate_at={self.activate_at:g}, "
            f"release_at={self.release_at:g})"
        )


class ArbitrationSwitch(NamedTuple):
    """A change of the selected potential (``None``: no potential)."""

    t: float
    source: str | None
    target: str | None
    reason: str


@dataclass(frozen=True)
class ArbitrationOutput:
    r"""The potentials to optimise at one tick, with their blend weights.

    Attributes:
        t: Time [s].
        selected: Name of the selected potential, or None.
        previous: The potential selected before the last switch, or None.
        beta: :math:`\beta` of the last switch (1 when settled).
        weights: Weight of each potential still blended, by name; they sum to
            1 unless the blend comes from or goes to "no potential".
        potentials: ``(potential object, weight)`` pairs, the selected first.
        criticalities: Criticality of every potential, by name.
        active: Names of the active potentials (hysteresis state).
        switch: The switch that happened at this tick, if any.
    """

    t: float
    selected: str | None
    previous: str | None
    beta: float
    weights: dict[str, float]
    potentials: tuple[tuple[Any, float], ...]
    criticalities: dict[str, float]
    active: tuple[str, ...]
    switch: ArbitrationSwitch | None

    @property
    def weight_new(self) -> float:
        r""":math:`\beta^2`, weight of the selected potential's blend."""
        return self.beta**2

    @property
    def weight_old(self) -> float:
        r""":math:`1 - \beta^2`, weight of what was selected before."""
        return 1.0 - self.beta**2

    def combine(
        self, compute: Callable[[Any], npt.ArrayLike], default: npt.ArrayLike = 0.0
    ) -> np.ndarray:
        r""":math:`\sum_k w_k f(\mathcal P_k)`, e.g. the blended gradient.

        Args:
            compute: ``potential -> value`` (a value, a gradient, ...).
            default: Returned when no potential is weighted.
        """
        total: np.ndarray | None = None
        for potential, weight in self.potentials:
            term = weight * np.asarray(compute(potential), dtype=float)
            total = term if total is None else total + term
        return np.asarray(default, dtype=float) if total is None else total


class Arbitrator:
    r"""Pick the potential to optimise with the redundancy, tick by tick (§IV.C).

    Selection at each :meth:`update`:

    1. every potential updates its criticality and its hysteresis state;
    2. if the selected potential is still active, it stays selected unless the
       most critical other active one exceeds it by at least that
       challenger's margin (``switch_margin``, or its own hysteresis width
       ``activate_at - release_at`` if None);
    3. otherwise the most critical active potential (or none) is selected.

    Each change starts a :math:`\beta^2` blend of ``blend_time`` and is
    logged in :attr:`switches` with its reason.

    Args:
        potentials: Arbitrated potentials with unique names.
        blend_time: Duration of a switch [s], >= 0.
        switch_margin: Fixed margin for a hand-over between two active
            potentials; None uses the challenger's hysteresis width.

    Raises:
        MissionDefinitionError: if names repeat or the times are negative.
    """

    def __init__(
        self,
        potentials: Sequence[ArbitratedPotential],
        blend_time: float = 0.5,
        switch_margin: float | None = None,
    ) -> None:
        self.potentials = tuple(potentials)
        names = [p.name for p in self.potentials]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise MissionDefinitionError(f"duplicate potential names {duplicates}")
        self._by_name = {p.name: p for p in self.potentials}
        self.switch_margin = (
            None
            if switch_margin is None
            else as_positive(
                switch_margin, "switch_margin", MissionDefinitionError, strict=False
            )
        )
        self._blend: Blend[str | None] = Blend(None, blend_time)
        self.reset()

    def reset(self) -> None:
        """Nothing selected, no switch logged, every potential inactive."""
        for p in self.potentials:
            p.reset()
        self.selected: ArbitratedPotential | None = None
        self.previous: ArbitratedPotential | None = None
        self.switches: list[ArbitrationSwitch] = []
        self._blend.reset(None)

    def _margin(self, challenger: ArbitratedPotential) -> float:
        if self.switch_margin is not None:
            return self.switch_margin
        return challenger.hysteresis

    def update(self, state: Any, t: float) -> ArbitrationOutput:
        """Evaluate the criticalities at ``state`` and choose (see the class docstring).

        Args:
            state: Passed to every criticality function.
            t: Time [s], for the blend.
        """
        values = {p.name: p.update(state) for p in self.potentials}
        active = [p for p in self.potentials if p.active]
        current = self.selected
        choice, reason = current, ""
        if current is not None and current.active:
            others = [p for p in active if p is not current]
            if others:
                best = max(others, key=lambda p: p.criticality_value)
                lead = best.criticality_value - current.criticality_value
                if lead > 0.0 and lead >= self._margin(best):
                    choice = best
                    reason = (
                        f"{best.name} criticality {best.criticality_value:.4g} exceeds "
                        f"{current.name} {current.criticality_value:.4g} by "
                        f"{lead:.3g} >= {self._margin(best):.3g}"
                    )
        else:
            choice = max(active, key=lambda p: p.criticality_value) if active else None
            parts = []
            if current is not None:
                parts.append(
                    f"{current.name} released: {current.criticality_value:.4g} < "
                    f"{current.release_at:g}"
                )
            if choice is not None:
                parts.append(
                    f"{choice.name} most critical active: "
                    f"{choice.criticality_value:.4g} "
                    f"(activate_at {choice.activate_at:g})"
                )
            reason = "; ".join(parts)
        switch = None
        if choice is not current:
            switch = ArbitrationSwitch(
                t,
                None if current is None else current.name,
                None if choice is None else choice.name,
                reason,
            )
            self.switches.append(switch)
            self.previous, self.selected = current, choice
            self._blend.switch(None if choice is None else choice.name, t)
        weights = {
            name: w
            for name, w in self._blend.weights(t).items()
            if name is not None and w > 0.0
        }
        return ArbitrationOutput(
            t=t,
            selected=None if self.selected is None else self.selected.name,
            previous=None if self.previous is None else self.previous.name,
            beta=self._blend.beta(t),
            weights=weights,
            potentials=tuple(
                (self._by_name[name].potential, w) for name, w in weights.items()
            ),
            criticalities=values,
            active=tuple(p.name for p in active),
            switch=switch,
        )

    def __repr__(self) -> str:
        names = [p.name for p in self.potentials]
        return f"Arbitrator({names}, blend_time={self._blend.blend_time:g} s)"
