"""Argument checks shared by every stage: each raises ``ValueError`` naming the value and what was expected.

Example:
    >>> check_positive_int("bins", 3)
    3
    >>> check_positive_int("bins", 0)
    Traceback (most recent call last):
    ...
    ValueError: bins=0: expected an integer >= 1
    >>> check_probability("random_eps", 1.5)
    Traceback (most recent call last):
    ...
    ValueError: random_eps=1.5: expected a probability in [0, 1]
    >>> check_finite("lr", float("inf"))
    Traceback (most recent call last):
    ...
    ValueError: lr=inf: expected a finite number
"""

from __future__ import annotations

import math
import numbers


def check_positive_int(name: str, value: object) -> int:
    """``value`` as an int if it is an integer >= 1 (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name}={value!r}: expected an integer >= 1")
    return int(value)


def check_non_negative_int(name: str, value: object) -> int:
    """``value`` as an int if it is an integer >= 0 (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"{name}={value!r}: expected an integer >= 0")
    return int(value)


def check_finite(name: str, value: object) -> float:
    """``value`` as a float if it is a finite real number (not a bool, NaN or infinite)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
        raise ValueError(f"{name}={value!r}: expected a finite number")
    return float(value)


def check_probability(name: str, value: object) -> float:
    """``value`` as a float if it is a number in [0, 1]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name}={value!r}: expected a probability in [0, 1]")
    return float(value)


__all__ = ["check_finite", "check_non_negative_int", "check_positive_int", "check_probability"]
