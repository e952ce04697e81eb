r"""Rows with one nonzero entry (joint dampers, arm motor limits) as a box on u."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.constraints.constraint import Bounds, Constraint


class OneJointRows:
    r"""The rows of a matrix with one nonzero entry: row indices, columns, entries."""

    __slots__ = ("C", "rows", "columns", "entries", "simple", "unit", "every_row")

    def __init__(self, C: np.ndarray) -> None:
        self.C = C  # kept: the cache is keyed by its id
        single = np.flatnonzero(np.count_nonzero(C, axis=1) == 1)
        self.rows = single
        self.columns = np.argmax(C[single] != 0.0, axis=1)
        self.entries = C[single, self.columns]
        # positive entries on distinct columns: the box is a plain assignment
        self.simple = bool(
            np.all(self.entries > 0.0)
            and np.unique(self.columns).size == self.columns.size
        )
        self.unit = bool(np.all(self.entries == 1.0))
        self.every_row = single.size == C.shape[0]


def one_joint_rows(C: np.ndarray, cache: dict[int, OneJointRows]) -> OneJointRows:
    """:class:`OneJointRows` of C, cached while C is the same read-only array."""
    if not C.flags.writeable:
        found = cache.get(id(C))
        if found is not None and found.C is C:
            return found
    found = OneJointRows(C)
    if not C.flags.writeable:
        if len(cache) > 64:
            cache.clear()
        cache[id(C)] = found
    return found


def single_joint_box(
    blocks: Sequence[tuple[Constraint, Bounds]],
    kind: type,
    nu: int,
    cache: dict[int, OneJointRows],
) -> tuple[np.ndarray, np.ndarray] | None:
    r"""Bounds on u from the one-coordinate rows of the constraints of ``kind``.

    Returns ``(lower, upper)``, shape (nu,) each (infinite where no row), or
    None when there is no such row.
    """
    lower = upper = None
    for constraint, bounds in blocks:
        if not isinstance(constraint, kind) or bounds.variable != "u":
            continue
        one = one_joint_rows(bounds.C, cache)
        if not one.rows.size:
            continue
        g, j = one.entries, one.columns
        lo, hi = bounds.lower[one.rows] / g, bounds.upper[one.rows] / g
        if lower is None or upper is None:
            lower, upper = np.full(nu, -np.inf), np.full(nu, np.inf)
        if one.simple:
            lower[j] = np.maximum(lower[j], lo)
            upper[j] = np.minimum(upper[j], hi)
            continue
        lo, hi = np.where(g > 0, lo, hi), np.where(g > 0, hi, lo)
        np.maximum.at(lower, j, lo)
        np.minimum.at(upper, j, hi)
    if lower is None or upper is None:
        return None
    return lower, np.maximum(upper, lower)
