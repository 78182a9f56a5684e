"""gaitsynth: controllability-based synthesis of robust walking-robot controllers.

``import gaitsynth as gs`` is the public interface; see the README's "Python API".
"""

from __future__ import annotations

from pathlib import Path as _Path

# In a source checkout the subpackages sit beside this folder (models/, regions/, synthesis/,
# studies/ at the top level); the wheel maps them under gaitsynth/ (pyproject package-dir).
# Searching the checkout root as well makes ``gaitsynth.models`` resolve to ``models/`` in both.
_here = _Path(__file__).resolve().parent
if not (_here / "models").is_dir() and (_here.parent / "models" / "__init__.py").is_file():
    __path__.append(str(_here.parent))  # noqa: F821 (the package's own search path)

__version__ = "0.2.0"
