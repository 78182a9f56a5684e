"""The error type of bad arguments (a ``ValueError``), which the CLI turns into exit status 2."""

from __future__ import annotations

__all__ = ["GaitsynthError"]


class GaitsynthError(ValueError):
    """A parameter outside its allowed range (the message names the parameter and the range)."""
