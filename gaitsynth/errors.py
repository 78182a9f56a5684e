"""The error type of bad arguments (a ``ValueError``), which the CLI turns into exit status 2."""

from __future__ import annotations

import numpy as np

__all__ = ["GaitsynthError", "check_flags"]


class GaitsynthError(ValueError):
    """A parameter outside its allowed range (the message names the parameter and the range)."""


def check_flags(**flags: object) -> None:
    """Raise :class:`GaitsynthError` naming the first of ``flags`` that is not a bool (a string or
    a number given for a flag would be truthy)."""
    for name, flag in flags.items():
        if not isinstance(flag, (bool, np.bool_)):
            raise GaitsynthError(f"{name} must be True or False, got {flag!r}")
