r"""Smooth switches: the :math:`\beta(t)^2` blend of paper §IV.C.

On a switch at :math:`t_0`, :math:`\beta` rises linearly from 0 to 1 over the
blend time :math:`T_b`, and the outgoing and incoming items (tasks,
potentials, commands) are mixed as

.. math::

    x(t) = \beta(t)^2 x_{new}(t) + (1 - \beta(t)^2) x_{old}(t), \qquad
    \beta = \min(\max((t - t_0)/T_b, 0), 1)

The weight :math:`\beta^2` starts with zero slope, so the mix leaves
:math:`x_{old}` smoothly; its slope never exceeds :math:`2/T_b`, twice that of
:math:`\beta`. If :math:`x_{old}` and :math:`x_{new}` are continuous in time,
so is :math:`x`: blending the final commands is the controller-agnostic way to
keep the command continuous across a switch (any controller, closed form or
QP, strict hierarchy or not), at the cost of computing both commands during
the blend. Scaling task weights instead is cheaper but only fades a task in a
weighted formulation: in a strict hierarchy a task alone on its level is
solved whatever its weight.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Iterable
from typing import Generic, TypeVar

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.exceptions import MissionDefinitionError

K = TypeVar("K", bound=Hashable | None)
X = TypeVar("X")


def blend_factor(elapsed: float, blend_time: float) -> float:
    r"""Linear switching function :math:`\beta = \mathrm{clip}(elapsed / T_b, 0, 1)`.

    Args:
        elapsed: Time since the switch started [s].
        blend_time: :math:`T_b` [s]; 0 gives an immediate switch (:math:`\beta = 1`).
    """
    if blend_time <= 0.0:
        return 1.0
    beta = elapsed / blend_time
    if not math.isfinite(beta):
        return 1.0
    return min(max(beta, 0.0), 1.0)


class Blend(Generic[K]):
    r"""Blend weights of items over time, one :math:`\beta^2` ramp per switch.

    At a switch to ``key`` at :math:`t_0`, the weights :math:`w_k(t_0)` of
    every item are frozen and then

    .. math::

        w_k(t) = (1 - \beta^2) w_k(t_0) + \beta^2 [k = key]

    A switch during a blend therefore starts from the current mix, the weights
    stay continuous and always sum to 1. When :math:`\beta` reaches 1 only
    ``key`` is left.

    Args:
        initial: The item active at the start (weight 1).
        blend_time: :math:`T_b` [s], >= 0.

    Attributes:
        target: The item being switched to (or active).
        started_at: Time of the last switch :math:`t_0` [s] (-inf before any).
    """

    def __init__(self, initial: K, blend_time: float) -> None:
        self.blend_time = as_positive(
            blend_time, "blend_time [s]", MissionDefinitionError, strict=False
        )
        self.reset(initial)

    def reset(self, initial: K) -> None:
        """Forget every switch: ``initial`` with weight 1."""
        self.target: K = initial
        self.started_at = -math.inf
        self._frozen: dict[K, float] = {}

    def beta(self, t: float) -> float:
        r""":math:`\beta(t)` of the last switch (1 when settled)."""
        return blend_factor(t - self.started_at, self.blend_time)

    def blending(self, t: float) -> bool:
        """True while a switch is in progress at ``t``."""
        return self.beta(t) < 1.0

    def switch(self, key: K, t: float) -> None:
        """Start blending towards ``key`` at time ``t`` [s] (no-op if already there)."""
        if key == self.target and not self.blending(t):
            return
        self._frozen = self.weights(t)
        self.target = key
        self.started_at = t

    def weights(self, t: float) -> dict[K, float]:
        """Weight of each item at ``t``, the target first; they sum to 1."""
        beta2 = self.beta(t) ** 2
        out: dict[K, float] = {self.target: beta2}
        if beta2 < 1.0:
            for key, weight in self._frozen.items():
                out[key] = out.get(key, 0.0) + (1.0 - beta2) * weight
        return out


class CommandBlender:
    r"""Blend two commands: :math:`c = \beta^2 c_{new} + (1 - \beta^2) c_{old}`.

    Works with any controller, since it only mixes their outputs (velocity
    :math:`u` or torque :math:`\Gamma`). During a blend the caller computes
    the command of the outgoing and of the incoming task set (see
    :meth:`wbc.mission.MissionOutput.blend_commands`, which does it for every
    mode still weighted) and mixes them here. The same object also blends a
    switch between two controllers.

    Args:
        blend_time: :math:`T_b` [s], >= 0.

    Example:
        >>> blender = CommandBlender(0.5)
        >>> blender.start(t=2.0)
        >>> blender(2.25, old=[1.0, 0.0], new=[0.0, 1.0])  # beta = 0.5
        array([0.75, 0.25])
    """

    def __init__(self, blend_time: float) -> None:
        self.blend_time = as_positive(
            blend_time, "blend_time [s]", MissionDefinitionError, strict=False
        )
        self.started_at = -math.inf

    def start(self, t: float) -> None:
        """Start a switch at ``t`` [s]."""
        self.started_at = t

    def beta(self, t: float) -> float:
        r""":math:`\beta(t)` of the switch started last (1 if none)."""
        return blend_factor(t - self.started_at, self.blend_time)

    def blending(self, t: float) -> bool:
        """True while the switch is in progress at ``t``."""
        return self.beta(t) < 1.0

    def __call__(self, t: float, old: npt.ArrayLike, new: npt.ArrayLike) -> np.ndarray:
        r"""Mix ``old`` and ``new`` with :math:`\beta(t)^2` (see :meth:`mix`)."""
        return self.mix(old, new, self.beta(t))

    @staticmethod
    def mix(old: npt.ArrayLike, new: npt.ArrayLike, beta: float) -> np.ndarray:
        r""":math:`\beta^2 c_{new} + (1 - \beta^2) c_{old}`, :math:`\beta` in [0, 1]."""
        b2 = min(max(float(beta), 0.0), 1.0) ** 2
        return b2 * np.asarray(new, dtype=float) + (1.0 - b2) * np.asarray(
            old, dtype=float
        )

    @staticmethod
    def combine(
        components: Iterable[tuple[X, float]], compute: Callable[[X], npt.ArrayLike]
    ) -> np.ndarray:
        r"""Weighted sum :math:`\sum_k w_k\, c(x_k)` over items of non-zero weight.

        Args:
            components: ``(item, weight)`` pairs, weights summing to 1 (as in
                :attr:`MissionOutput.components`).
            compute: The command of one item (e.g. a mode's task set).
        """
        total: np.ndarray | None = None
        for item, weight in components:
            if weight <= 0.0:
                continue
            term = weight * np.asarray(compute(item), dtype=float)
            total = term if total is None else total + term
        if total is None:
            raise ValueError("combine needs at least one component of weight > 0")
        return total
