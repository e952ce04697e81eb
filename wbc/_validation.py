"""Small checks shared by every constructor: finite, positive, right shape."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def as_finite_array(
    value: npt.ArrayLike,
    name: str,
    shape: tuple[int, ...] | None = None,
    error: type[Exception] = ValueError,
) -> np.ndarray:
    """Return ``value`` as a float array, checking finiteness and shape.

    Raises:
        error: if the value is not numeric, has NaN/inf or the wrong shape.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} must be numeric, got {value!r}") from exc
    if shape is not None and array.shape != shape:
        raise error(f"{name} must have shape {shape}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise error(f"{name} must be finite (no NaN or inf), got {array}")
    return array


def as_positive(
    value: float, name: str, error: type[Exception] = ValueError, strict: bool = True
) -> float:
    """Return ``value`` as a float, checking it is finite and > 0 (>= 0 if not strict).

    Raises:
        error: if the value is not finite or not positive.
    """
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} must be a number, got {value!r}") from exc
    if not np.isfinite(number) or (number <= 0.0 if strict else number < 0.0):
        sign = "> 0" if strict else ">= 0"
        raise error(f"{name} must be finite and {sign}, got {value!r}")
    return number
