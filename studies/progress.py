"""Progress of long commands on stderr: a bar on a terminal, one line per finished stage
otherwise, nothing with ``--quiet`` (no dependency)."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

__all__ = ["Progress", "set_quiet", "quiet"]

_QUIET = False


def set_quiet(value: bool) -> None:
    """Silence every progress display (the CLI's ``--quiet``)."""
    global _QUIET
    _QUIET = bool(value)


def quiet() -> bool:
    return _QUIET


class Progress:
    """``with Progress("controllable", total=20) as bar: bar.update(n)``: a bar on a terminal; on
    a pipe or file one line when the stage ends; nothing when ``enabled=False`` or quiet."""

    def __init__(self, label: str, total: int, *, stream: TextIO | None = None, enabled: bool | None = None) -> None:
        self.label, self.total = label, max(1, total)
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.enabled = enabled is not False and not _QUIET
        self.done = 0
        self.t0 = time.perf_counter()

    def update(self, done: int) -> None:
        self.done = done
        if not (self.enabled and self.tty):
            return
        frac = min(1.0, done / self.total)
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label:<14} [{bar:<30}] {done}/{self.total} "
                          f"{time.perf_counter() - self.t0:6.1f}s")
        self.stream.flush()

    def __enter__(self) -> Progress:
        self.update(0)
        return self

    def __exit__(self, *exc: Any) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\n")
        elif exc[0] is None:
            self.stream.write(f"{self.label}: done in {time.perf_counter() - self.t0:.1f} s\n")
        self.stream.flush()
