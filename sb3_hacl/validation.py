"""Parameter checks shared by the public classes: each error names the parameter, value and range."""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np


def check_int(name: str, value: Any, minimum: Optional[int] = None, maximum: Optional[int] = None) -> int:
    """Return ``value`` as an int, or raise naming ``name`` and the accepted range."""
    bounds = _bounds(minimum, maximum)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer{bounds}, got {type(value).__name__} {value!r}")
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        raise ValueError(f"{name} must be an integer{bounds}, got {value}")
    return int(value)


def check_float(
    name: str,
    value: Any,
    minimum: Optional[float] = None,
    maximum: Optional[float] = None,
    min_inclusive: bool = True,
    max_inclusive: bool = True,
) -> float:
    """Return ``value`` as a finite float, or raise naming ``name`` and the accepted range."""
    low = "" if minimum is None else f"{minimum} {'<=' if min_inclusive else '<'} "
    high = "" if maximum is None else f" {'<=' if max_inclusive else '<'} {maximum}"
    accepted = f"a finite number with {low}{name}{high}" if (low or high) else "a finite number"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be {accepted}, got {type(value).__name__} {value!r}")
    number = float(value)
    ok = math.isfinite(number)
    if ok and minimum is not None:
        ok = number >= minimum if min_inclusive else number > minimum
    if ok and maximum is not None:
        ok = number <= maximum if max_inclusive else number < maximum
    if not ok:
        raise ValueError(f"{name} must be {accepted}, got {value!r}")
    return number


def _bounds(minimum: Optional[int], maximum: Optional[int]) -> str:
    if minimum is not None and maximum is not None:
        return f" in [{minimum}, {maximum}]"
    if minimum is not None:
        return f" >= {minimum}"
    if maximum is not None:
        return f" <= {maximum}"
    return ""
