"""The build hook of gaitsynth (the rest is in pyproject.toml): ``build_py`` writes
``gaitsynth/_build_info.py`` into the build with the git commit of the checkout it builds from
and whether its tracked files were modified (gaitsynth.provenance reads it)."""

import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


def _git(*args):
    try:
        r = subprocess.run(["git", *args], capture_output=True, text=True, timeout=10,
                           cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def write_build_info(build_lib):
    """Write gaitsynth/_build_info.py under ``build_lib`` (COMMIT, DIRTY: None where git does not
    know); returns its path."""
    commit = _git("rev-parse", "--short", "HEAD") or None
    status = _git("status", "--porcelain", "--untracked-files=no") if commit else None
    dirty = None if status is None else bool(status)
    target = Path(build_lib) / "gaitsynth" / "_build_info.py"
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text('"""Written at build time by setup.py (gaitsynth.provenance reads it)."""\n'
                      f"COMMIT = {commit!r}\nDIRTY = {dirty!r}\n")
    return target


class BuildWithInfo(build_py):
    """build_py, then gaitsynth/_build_info.py (:func:`write_build_info`)."""

    def run(self):
        super().run()
        write_build_info(self.build_lib)


setup(cmdclass={"build_py": BuildWithInfo})
