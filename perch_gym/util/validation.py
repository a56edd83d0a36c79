"""Argument checks that name the parameter and its allowed range."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def check_number(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    """Return ``value`` as a finite float in [lo, hi]; raise ValueError naming ``name`` otherwise."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {value!r}") from None
    if not (math.isfinite(number) and lo <= number <= hi):
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    return number


def check_real(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    """:func:`check_number` for a value given in code: a string or a bool is refused, not converted.

    ``float("90")`` would take a string read from a file for a number; an argument
    typed as a number should be one.
    """
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {value!r}")
    return check_number(name, value, lo, hi)


def check_integer(name: str, value: Any, lo: int, hi: int) -> int:
    """Return ``value`` as an int in [lo, hi]; raise ValueError naming ``name`` otherwise (64.5 included)."""
    message = f"{name} must be an integer in [{lo}, {hi}], got {value!r}"
    try:
        number = check_real(name, value, lo, hi)
    except ValueError:
        raise ValueError(message) from None
    if number != int(number):
        raise ValueError(message)
    return int(number)


def check_vector3(name: str, value: Any, limit: float) -> np.ndarray:
    """Return ``value`` as 3 finite floats within +-limit; raise ValueError naming ``name`` otherwise."""
    try:
        if np.asarray(value).dtype.kind in "USb":  # text or bools, which float64 would convert
            raise TypeError
        vector = np.asarray(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers, each in [-{limit}, {limit}], got {value!r}") from None
    if not (np.all(np.isfinite(vector)) and np.all(np.abs(vector) <= limit)):
        raise ValueError(f"{name} must be 3 numbers, each in [-{limit}, {limit}], got {value!r}")
    return vector


def check_bool(name: str, value: Any) -> bool:
    """Return ``value`` if it is a bool (numpy's included); raise ValueError naming ``name`` otherwise.

    Strings such as ``"no"`` are rejected rather than read as truthy.
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(f"{name} must be True or False, got {value!r}")


class UsageError(ValueError):
    """A command-line value or input file that is refused before any work starts.

    The ``perch-gym`` command prints its message and exits with status 2, as
    argparse does for the arguments it checks itself; no traceback.
    """


def check_option(name: str, value: Any, lo: float, hi: float, integer: bool = False) -> float:
    """``value`` of the option ``name`` if in [lo, hi] (and an integer, if asked); else UsageError."""
    kind = "an integer" if integer else "a number"
    try:
        number = check_number(name, value, lo, hi)
    except ValueError:
        raise UsageError(f"{name} must be {kind} in [{lo:g}, {hi:g}], got {value!r}") from None
    if integer and number != int(number):
        raise UsageError(f"{name} must be {kind} in [{lo:g}, {hi:g}], got {value!r}")
    return number
