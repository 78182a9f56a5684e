"""The error type of bad arguments (a ``ValueError``), which the CLI turns into exit status 2."""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["GaitsynthError", "ConvergenceError", "check_flags", "check_int"]


class GaitsynthError(ValueError):
    """A parameter outside its allowed range (the message names the parameter and the range)."""


class ConvergenceError(GaitsynthError):
    """A quantity asked of a computation that did not reach it: X_∞ of a region sequence still
    changing at n_max (the message says what is known instead: the inner and outer bounds)."""


def check_flags(**flags: object) -> None:
    """Raise :class:`GaitsynthError` naming the first of ``flags`` that is not a bool (a string or
    a number given for a flag would be truthy)."""
    for name, flag in flags.items():
        if not isinstance(flag, (bool, np.bool_)):
            raise GaitsynthError(f"{name} must be True or False, got {flag!r}")


def check_int(name: str, value: object, low: int, high: int | None = None, *, note: str = "") -> int:
    """``value`` as an ``int`` where it is a whole number in ``low..high`` (an integer, or a float
    with an integral value; not a bool); otherwise :class:`GaitsynthError` naming ``name`` and the
    allowed range (``note`` is added after the range, e.g. why the range is what it is).

    Examples
    --------
    >>> check_int("n_max", 3.0, 1)
    3
    >>> check_int("n_max", 2.5, 1)
    Traceback (most recent call last):
        ...
    gaitsynth.errors.GaitsynthError: n_max must be an integer >= 1, got 2.5
    """
    n: int | None = None
    if not isinstance(value, (bool, np.bool_)):
        if isinstance(value, numbers.Integral):
            n = int(value)
        elif isinstance(value, numbers.Real) and math.isfinite(x := float(value)) and x.is_integer():
            n = int(x)
    if n is not None and n >= low and (high is None or n <= high):
        return n
    allowed = f">= {low}" if high is None else f"in {low}..{high}"
    raise GaitsynthError(f"{name} must be an integer {allowed}{note}, got {value!r}")
