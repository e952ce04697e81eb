r"""Geometric paths :math:`p(\sigma)`, :math:`\sigma \in [0, 1]`, by arc length.

A path says where to go, a :class:`~wbc.trajectories.TimeLaw` says how fast.
Every path here is parametrised proportionally to its arc length, so that
:math:`\|dp/d\sigma\| = L` (its length) wherever it is defined.
"""

from __future__ import annotations

import abc
import math

import numpy as np
import numpy.typing as npt

from wbc._validation import as_positive
from wbc.exceptions import TaskDefinitionError
from wbc.trajectories._pose import as_vector3


class Path(abc.ABC):
    r"""A curve in space, :math:`p(\sigma)` for :math:`\sigma \in [0, 1]`.

    Attributes:
        length: Arc length :math:`L` [m].
    """

    length: float

    @abc.abstractmethod
    def evaluate(self, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""Point and derivatives at progress :math:`\sigma` (clamped to [0, 1]).

        Returns:
            :math:`p` (3,) [m], :math:`dp/d\sigma` (3,) [m],
            :math:`d^2p/d\sigma^2` (3,) [m].
        """


class LinePath(Path):
    r"""Straight segment :math:`p = p_0 + \sigma (p_1 - p_0)`.

    Args:
        start: :math:`p_0` (3,) [m].
        end: :math:`p_1` (3,) [m]; may equal ``start`` (a point).
    """

    def __init__(self, start: npt.ArrayLike, end: npt.ArrayLike) -> None:
        self.start = as_vector3(start, "start [m]")
        self.end = as_vector3(end, "end [m]")
        self._delta = self.end - self.start
        self.length = float(np.linalg.norm(self._delta))

    def evaluate(self, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Point and derivatives at progress sigma; see :meth:`Path.evaluate`."""
        sigma = min(max(float(sigma), 0.0), 1.0)
        return self.start + sigma * self._delta, self._delta.copy(), np.zeros(3)

    def __repr__(self) -> str:
        return f"LinePath(start={self.start.tolist()}, end={self.end.tolist()})"


class ArcPath(Path):
    r"""Arc of circle of radius :math:`\rho` about axis :math:`n` through :math:`c`.

    .. math::

        \varphi = \sigma \Delta\varphi, \qquad
        p = c + \rho (\cos\varphi\, e_1 + \sin\varphi\, e_2), \qquad e_2 = n \times e_1

    A positive sweep :math:`\Delta\varphi` turns counter-clockwise about
    :math:`n` (right-hand rule).

    Args:
        center: :math:`c` (3,) [m].
        radius: :math:`\rho` [m], > 0.
        normal: Axis :math:`n` (3,), normalised here.
        start_direction: Direction from the centre to the start point (3,);
            projected onto the plane normal to :math:`n`. Default: a vector
            perpendicular to :math:`n` (world x if possible).
        sweep: :math:`\Delta\varphi` [rad]; :math:`2\pi` is a full circle.
    """

    def __init__(
        self,
        center: npt.ArrayLike,
        radius: float,
        normal: npt.ArrayLike = (0.0, 0.0, 1.0),
        start_direction: npt.ArrayLike | None = None,
        sweep: float = 2.0 * math.pi,
    ) -> None:
        self.center = as_vector3(center, "center [m]")
        self.radius = as_positive(radius, "radius [m]", TaskDefinitionError)
        n = as_vector3(normal, "normal")
        if np.linalg.norm(n) < 1e-12:
            raise TaskDefinitionError("normal must be a non-zero 3-vector")
        self.normal = n / np.linalg.norm(n)
        if start_direction is None:
            guess = np.array([1.0, 0.0, 0.0])
            if abs(guess @ self.normal) > 0.9:
                guess = np.array([0.0, 1.0, 0.0])
        else:
            guess = as_vector3(start_direction, "start_direction")
        e1 = guess - (guess @ self.normal) * self.normal
        if np.linalg.norm(e1) < 1e-9:
            raise TaskDefinitionError(
                f"start_direction {guess.tolist()} is parallel to the normal "
                f"{self.normal.tolist()}: it must have a component in the plane"
            )
        self.e1 = e1 / np.linalg.norm(e1)
        self.e2 = np.cross(self.normal, self.e1)
        self.sweep = float(sweep)
        if not math.isfinite(self.sweep) or self.sweep == 0.0:
            raise TaskDefinitionError(f"sweep must be finite and non-zero, got {sweep}")
        self.length = self.radius * abs(self.sweep)

    def evaluate(self, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Point and derivatives at progress sigma; see :meth:`Path.evaluate`."""
        sigma = min(max(float(sigma), 0.0), 1.0)
        phi = sigma * self.sweep
        radial = math.cos(phi) * self.e1 + math.sin(phi) * self.e2  # (3,)
        tangent = -math.sin(phi) * self.e1 + math.cos(phi) * self.e2  # (3,)
        rho, dphi = self.radius, self.sweep
        return self.center + rho * radial, rho * dphi * tangent, -rho * dphi**2 * radial

    def __repr__(self) -> str:
        return (
            f"ArcPath(center={self.center.tolist()}, radius={self.radius:g} m, "
            f"normal={self.normal.tolist()}, sweep={self.sweep:g} rad)"
        )


class CompositePath(Path):
    r"""Paths joined end to end, re-parametrised by total arc length.

    With :math:`L = \sum_k L_k` and :math:`l = \sigma L` falling in segment
    :math:`k` (starting at arc length :math:`l_k`):

    .. math::

        \sigma_k = (l - l_k) / L_k, \qquad
        \frac{dp}{d\sigma} = \frac{L}{L_k} \frac{dp_k}{d\sigma_k}, \qquad
        \frac{d^2p}{d\sigma^2} = \Big(\frac{L}{L_k}\Big)^2 \frac{d^2p_k}{d\sigma_k^2}

    Args:
        segments: Paths whose ends meet (1e-8 m); zero-length ones are dropped.

    Raises:
        TaskDefinitionError: if there is no segment of positive length or two
            consecutive segments do not meet.
    """

    def __init__(self, segments: list[Path]) -> None:
        kept = [seg for seg in segments if seg.length > 1e-12]
        if not kept:
            raise TaskDefinitionError("a composite path needs a segment of length > 0")
        for k in range(len(kept) - 1):
            gap = np.linalg.norm(
                kept[k].evaluate(1.0)[0] - kept[k + 1].evaluate(0.0)[0]
            )
            if gap > 1e-8:
                raise TaskDefinitionError(
                    f"segment {k} ends {gap:.3g} m away from where segment {k + 1} "
                    "starts: the segments must meet"
                )
        self.segments = kept
        lengths = np.array([seg.length for seg in kept])
        self._starts = np.concatenate([[0.0], np.cumsum(lengths)])  # (K + 1,)
        self.length = float(self._starts[-1])

    def evaluate(self, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Point and derivatives at progress sigma; see :meth:`Path.evaluate`."""
        sigma = min(max(float(sigma), 0.0), 1.0)
        arc = sigma * self.length
        k = int(np.searchsorted(self._starts, arc, side="right")) - 1
        k = min(max(k, 0), len(self.segments) - 1)
        segment = self.segments[k]
        local = (arc - self._starts[k]) / segment.length
        p, dp, ddp = segment.evaluate(local)
        ratio = self.length / segment.length
        return p, ratio * dp, ratio * ratio * ddp

    def __repr__(self) -> str:
        return f"CompositePath({len(self.segments)} segments, length={self.length:g} m)"
