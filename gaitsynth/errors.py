"""The error types of the library, one per kind of failure (the docs' "Errors" page has the table).

=====================  ==========================  =============================================
class                  also an                     raised for
=====================  ==========================  =============================================
``GaitsynthError``     ``Exception``               the base: ``except gs.GaitsynthError`` catches them all
``ParameterError``     ``ValueError``              an argument outside its allowed range; ``.parameter``
                                                   names it, ``.allowed`` says what is allowed
``ConvergenceError``   ``ArithmeticError``         a quantity asked of a computation that did not reach it
                                                   (X_∞ of a sequence still changing, a continuation
                                                   that ran out of its Newton budget)
``SolverError``        ``RuntimeError``            a numerical solver that failed where no fallback exists
``CompilerNotFound``   ``RuntimeError``            compiled NLPs asked for on a machine without a C compiler
``CorruptFile``        ``ValueError``              a file the library reads that is damaged (``.path``)
=====================  ==========================  =============================================

The command line turns a ``ParameterError`` into exit status 2 and one line naming the flag
(``.parameter`` mapped to its option), any other ``GaitsynthError`` into status 2 and its message.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["GaitsynthError", "ParameterError", "ConvergenceError", "SolverError", "CompilerNotFound", "CorruptFile",
           "shown", "check_flags", "check_int"]


class GaitsynthError(Exception):
    """The base of the library's errors."""


class ParameterError(GaitsynthError, ValueError):
    """An argument outside its allowed range.

    Parameters
    ----------
    message : str
        The whole message; it names the parameter and the allowed range.
    parameter : str, optional
        The parameter's name as the function takes it (``"t_min"``, ``"settings.n_max"``); the
        command line maps it to its flag.
    allowed : str, optional
        What the parameter may be (``"in [0, 1]"``, ``"one of ip2d, lip2d"``).

    Examples
    --------
    >>> err = ParameterError("t_min must be >= 0, got -1.0", parameter="t_min", allowed=">= 0")
    >>> isinstance(err, ValueError), err.parameter, err.allowed
    (True, 't_min', '>= 0')
    """

    def __init__(self, message: str, *, parameter: str | None = None, allowed: str | None = None) -> None:
        super().__init__(message)
        self.parameter = parameter
        self.allowed = allowed

    def __reduce__(self) -> tuple[object, ...]:   # picklable across a process pool, keywords kept
        return _rebuild_parameter_error, (type(self), str(self), self.parameter, self.allowed)


def _rebuild_parameter_error(cls: type[ParameterError], message: str, parameter: str | None,
                             allowed: str | None) -> ParameterError:
    return cls(message, parameter=parameter, allowed=allowed)


class ConvergenceError(GaitsynthError, ArithmeticError):
    """A quantity asked of a computation that did not reach it: X_∞ of a region sequence still
    changing at n_max (the message says what is known instead: the inner and outer bounds), or a
    continuation that needed more than its budget of solves."""


class SolverError(GaitsynthError, RuntimeError):
    """A numerical solver (IPOPT, Clarabel, a Newton iteration) that failed where the library has
    no fallback; the message names the solver and its status."""


class CompilerNotFound(GaitsynthError, RuntimeError):
    """Compiled NLPs were asked for and no C compiler is found (``cc``, ``gcc`` or ``$CC``); the
    interpreted NLPs (``compiled=False``) give the same results, slower."""


class CorruptFile(GaitsynthError, ValueError):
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
            raise ParameterError(f"{name} must be True or False, got {shown(flag)}", parameter=name, allowed='True or False')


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
    raise ParameterError(f"{name} must be an integer {allowed}{note}, got {shown(value)}", parameter=name, allowed=f'an integer {allowed}{note}')
