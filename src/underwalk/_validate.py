"""Small input checks shared across the package (messages name the value)."""

from __future__ import annotations

import math

from .errors import ParameterError

__all__ = ["finite_float"]


def finite_float(value, what: str) -> float:
    """``float(value)``, or a ParameterError naming ``what`` if it is not a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} = {value!r}: must be a number") from None
    if not math.isfinite(v):
        raise ParameterError(f"{what} = {v!r}: must be finite")
    return v
