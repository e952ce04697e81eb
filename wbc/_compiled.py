"""Calling a compiled kernel without numba's type dispatch.

A numba dispatcher checks the type of every argument on each call (~0.05 µs
per array) to pick the compiled version. A kernel compiled for one explicit
signature can be called at its compiled entry point instead, when the
caller guarantees the arguments' types (dtype, number of dimensions, C
layout): arrays it allocated itself, or that a function of this package
returns with those types by construction. Given other types, the entry point
reads memory as if they were right, so the callers check what they do not
own, once.
"""

from __future__ import annotations

from typing import Any


def entry_point(dispatcher: Any) -> Any:
    """The compiled function behind a one-signature numba dispatcher.

    Falls back on the dispatcher itself (the same results, type-checked) when
    it has several signatures, none yet, or a numba without this attribute.
    """
    try:
        (signature,) = dispatcher.signatures
        return dispatcher.overloads[signature].entry_point
    except (AttributeError, KeyError, ValueError, TypeError):
        return dispatcher
