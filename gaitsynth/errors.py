"""The error types of the library: :class:`GaitsynthError` for bad arguments (a ``ValueError``,
which the CLI turns into exit status 2) and :class:`CorruptFile` for a damaged file it reads."""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["GaitsynthError", "ConvergenceError", "CorruptFile", "shown", "check_flags", "check_int"]


class GaitsynthError(ValueError):
    """A parameter outside its allowed range (the message names the parameter and the range)."""


class ConvergenceError(GaitsynthError):
    """A quantity asked of a computation that did not reach it: X_∞ of a region sequence still
    changing at n_max (the message says what is known instead: the inner and outer bounds)."""


class CorruptFile(GaitsynthError):
    """A file the library reads (a saved result, a cache entry, a compiled library) that is
    damaged, truncated, of the wrong kind or not the partner of its pair.  ``path``: the file;
    the message names it and says what is wrong with it."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:   # picklable across a process pool
        return type(self), (self.path, self.problem)


def shown(value: object) -> str:
    """``value`` as a message shows it: a real number plainly (``5.0``, not ``np.float64(5.0)``),
    anything else by its ``repr``.

    Examples
    --------
    >>> shown(np.float64(5.0)), shown(np.int64(3)), shown("a")
    ('5.0', '3', "'a'")
    """
    if isinstance(value, (bool, np.bool_)):
        return repr(bool(value))
    if isinstance(value, numbers.Integral):
        return repr(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "biuf":
        return shown(value.item())
    return repr(value)


def check_flags(**flags: object) -> None:
    """Raise :class:`GaitsynthError` naming the first of ``flags`` that is not a bool (a string or
    a number given for a flag would be truthy)."""
    for name, flag in flags.items():
        if not isinstance(flag, (bool, np.bool_)):
            raise GaitsynthError(f"{name} must be True or False, got {shown(flag)}")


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
    raise GaitsynthError(f"{name} must be an integer {allowed}{note}, got {shown(value)}")
