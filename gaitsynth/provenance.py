"""Which code made a result: the git commit of the checkout gaitsynth was built or runs from, and
whether its tracked files differed from that commit (``dirty``).

A wheel built from a git checkout (``pip install .``, ``pip wheel .``) carries
``gaitsynth/_build_info.py``, written at build time by setup.py's ``build_py``; run from a checkout
(or an editable install) there is none and ``git`` is asked at run time.  Where neither knows
(an sdist built without git, no ``git`` on the machine) the commit is None.
"""

from __future__ import annotations

import dataclasses
import importlib
import subprocess
from pathlib import Path
from typing import Literal

__all__ = ["Provenance", "provenance", "git_provenance"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Provenance:
    """The code that made a result.

    Attributes
    ----------
    commit : str or None
        The abbreviated git commit, None where not known.
    dirty : bool or None
        True where tracked files differed from the commit (at build time for a build, now for a
        checkout); None where not known.
    source : {"build", "git", "unknown"}
        Where it was found: the build's ``_build_info.py``, ``git`` in the checkout, or nowhere.
    """

    commit: str | None
    dirty: bool | None
    source: Literal["build", "git", "unknown"]

    def label(self) -> str:
        """``"abc1234"``, ``"abc1234 (modified)"`` or ``"unknown"`` for a report's head."""
        if self.commit is None:
            return "unknown"
        return self.commit + (" (modified)" if self.dirty else "")


def _git(root: Path, *args: str) -> str | None:
    try:
        r = subprocess.run(["git", *args], capture_output=True, text=True, cwd=root, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout if r.returncode == 0 else None


def git_provenance(root: str | Path) -> Provenance:
    """The commit and dirty flag of the git checkout holding ``root`` (``git`` asked).

    Parameters
    ----------
    root : str or Path
        A folder inside the checkout.

    Returns
    -------
    Provenance
        ``source="git"`` where ``root`` is inside a checkout, else an unknown one.
    """
    commit = _git(Path(root), "rev-parse", "--short", "HEAD")
    if not commit or not commit.strip():
        return Provenance(commit=None, dirty=None, source="unknown")
    status = _git(Path(root), "status", "--porcelain", "--untracked-files=no")
    return Provenance(commit=commit.strip(), dirty=None if status is None else bool(status.strip()), source="git")


def provenance() -> Provenance:
    """The code this gaitsynth is: its build's record, else ``git`` in the checkout it runs from.

    Returns
    -------
    Provenance
        See :class:`Provenance`.
    """
    try:
        # written only into a build: imported by name, so the type checker sees no module either way
        _build_info = importlib.import_module(f"{__package__}._build_info")
    except ImportError:
        return git_provenance(Path(__file__).resolve().parent)
    commit = getattr(_build_info, "COMMIT", None)
    return Provenance(commit=commit, dirty=getattr(_build_info, "DIRTY", None),
                      source="build" if commit else "unknown")
