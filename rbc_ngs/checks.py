"""Input checks shared by the parameter classes, the cell shape and the experiments' Settings.

Each check raises :class:`ValueError` naming the field and what is accepted, and returns the value
in its canonical type (``float``, ``int``, ``tuple``). Numbers are Python or numpy reals; strings
and booleans are not numbers (``"1e-6"`` and ``True`` are rejected, as argparse would).
"""
from __future__ import annotations

import math
import numbers

import numpy as np


def is_real(value) -> bool:
    """A real number: int, float or a numpy integer/float, not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def interval(low: float = -math.inf, high: float = math.inf, *, low_open: bool = False,
             high_open: bool = False, allow_inf: bool = False) -> str:
    """The accepted interval in words, e.g. ``(0, inf)``; an infinite end is shown closed only if
    it is accepted (`allow_inf`)."""
    lo = "(" if low_open or (math.isinf(low) and not allow_inf) else "["
    hi = ")" if high_open or (math.isinf(high) and not allow_inf) else "]"
    return f"{lo}{low:g}, {high:g}{hi}"


def real(name: str, value, low: float = -math.inf, high: float = math.inf, *,
         low_open: bool = False, high_open: bool = False, allow_inf: bool = False) -> float:
    """`value` as a float if it is a real number in the interval, else ValueError naming `name`."""
    accepted = interval(low, high, low_open=low_open, high_open=high_open, allow_inf=allow_inf)
    bad = ValueError(f"{name} must be a number in {accepted}, got {value!r}")
    if not is_real(value):
        raise bad
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise bad
    if (v <= low if low_open else v < low) or (v >= high if high_open else v > high):
        raise bad
    return v


def integer(name: str, value, low: int | None = None, high: int | None = None) -> int:
    """`value` as an int if it is an integer (not a float, not a bool) in [low, high]."""
    accepted = ("an integer" if low is None and high is None
                else f"an integer ≥ {low}" if high is None else f"an integer in [{low}, {high}]")
    if not (isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))) \
            or (low is not None and value < low) or (high is not None and value > high):
        raise ValueError(f"{name} must be {accepted}, got {value!r}")
    return int(value)


def choice(name: str, value, choices) -> str:
    """`value` if it is one of `choices`."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(str, choices))}, got {value!r}")
    return value


def flag(name: str, value) -> bool:
    """`value` if it is true or false."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def reals(name: str, value, count: int, low: float = -math.inf, high: float = math.inf, *,
          low_open: bool = False) -> tuple[float, ...]:
    """`value` as a tuple of `count` floats, each in the interval (a list, tuple or 1-D array)."""
    accepted = interval(low, high, low_open=low_open)
    bad = ValueError(f"{name} must be a list of {count} numbers, each in {accepted}, got {value!r}")
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__") \
            or len(value) != count:
        raise bad
    try:
        return tuple(real(name, v, low, high, low_open=low_open) for v in value)
    except ValueError:
        raise bad from None


def optional_path(name: str, value) -> str | None:
    """None or a non-empty file name (str or os.PathLike)."""
    import os

    if value is None:
        return None
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str) or not value:
        raise ValueError(f"{name} must be a file name, got {value!r}")
    return value
