"""`gaitsynth reproduce`: run every study with its built-in defaults and write the report."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

from . import ranger_controller, thesis_regions
from .claims import StudyOutput
from .report import save_study, write_report

__all__ = ["STUDIES", "reproduce"]


def _regions(out: Path, quick: bool, progress: Callable[[str], None]) -> StudyOutput:
    settings = (thesis_regions.RegionsStudySettings.quick() if quick
                else thesis_regions.RegionsStudySettings())
    return thesis_regions.run(out / "figures", settings, progress)


def _controller(out: Path, quick: bool, progress: Callable[[str], None]) -> StudyOutput:
    return ranger_controller.run(out / "figures", quick, progress)


def _pareto(out: Path, quick: bool, progress: Callable[[str], None]) -> StudyOutput:
    return ranger_controller.run_pareto(out / "figures", quick, progress)


STUDIES: dict[str, Callable[[Path, bool, Callable[[str], None]], StudyOutput]] = {
    "regions": _regions,
    "controller": _controller,
    "pareto": _pareto,
}
"""Study name -> runner; each writes its figures into out/figures and returns its claims."""


def _header(mode: str) -> dict[str, Any]:
    try:
        version = metadata.version("gaitsynth")
    except metadata.PackageNotFoundError:
        version = "unknown"
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, cwd=Path(__file__).parent, timeout=5).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {"version": version, "commit": commit, "mode": mode}


def reproduce(out: str | Path = "gaitsynth-out", *, quick: bool = False,
              only: list[str] | None = None, log: Callable[[str], None] = print) -> dict[str, int]:
    """Run the studies (all, or ``only``) and write the report into ``out``."""
    names = list(STUDIES) if not only else only
    unknown = [n for n in names if n not in STUDIES]
    if unknown:
        raise ValueError(f"--only must name studies among {', '.join(STUDIES)}; got {', '.join(unknown)}")
    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    header = _header("quick" if quick else "full")
    t0 = time.perf_counter()
    outputs = []
    for name in names:
        ts = time.perf_counter()
        step = _Ticker(name)
        study = STUDIES[name](out, quick, step)
        step.done()
        seconds = time.perf_counter() - ts
        save_study(out, study, {**header, "seconds": round(seconds, 2)})
        outputs.append(study)
        n_ok = sum(c.status == "reproduced" for c in study.claims)
        log(f"{name}: {len(study.figures)} figures, {len(study.claims)} claims ({n_ok} reproduced) "
            f"in {seconds:.1f} s — {study.summary}")
    header["seconds"] = time.perf_counter() - t0
    counts = write_report(out, outputs, header)
    log(f"report: {out / 'report.html'} ({counts['reproduced']} reproduced, {counts['differs']} differ, "
        f"{counts['new']} new)")
    return counts


class _Ticker:
    """A one-line progress display of the current task of a study (stderr, TTY only)."""

    def __init__(self, name: str) -> None:
        self.name, self.k, self.t0 = name, 0, time.perf_counter()
        self.tty = sys.stderr.isatty()

    def __call__(self, what: str) -> None:
        self.k += 1
        if self.tty:
            sys.stderr.write(f"\r[{self.name}] {self.k:3d} {time.perf_counter() - self.t0:6.1f}s {what[:70]:<70}")
            sys.stderr.flush()

    def done(self) -> None:
        if self.tty:
            sys.stderr.write("\r" + " " * 100 + "\r")
