"""A minimal progress bar on stderr for long commands (no dependency; silent when not a TTY)."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress("controllable", total=20) as bar: bar.update(n)``."""

    def __init__(self, label: str, total: int, *, stream=None, enabled: bool | None = None) -> None:
        self.label, self.total = label, max(1, total)
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        frac = min(1.0, done / self.total)
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label:<14} [{bar:<30}] {done}/{self.total} "
                          f"{time.perf_counter() - self.t0:6.1f}s")
        self.stream.flush()

    def __enter__(self) -> Progress:
        self.update(0)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
