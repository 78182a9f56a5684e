"""The cache of compiled NLP libraries: what it holds, and removing what is no longer used.

:func:`regions.multistep.compiled_library` builds each compiled NLP once into
:func:`regions.multistep.cache_dir` as ``<label>_<16 hex digits>.so`` (beside it a ``.lock``
file that serialises builds) and refreshes the file's modification time whenever a solver loads
it, so that time is the library's last use.  A library keyed by equations that changed (a new
gaitsynth, CasADi or build flags) is never loaded again but stays on disk: :func:`prune_libraries`
removes those unused for a given number of days, or all.  Only files of that naming pattern are
listed or removed (anything else in the folder is left as it is), and a library whose lock is
held (a build in progress) is skipped.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
from pathlib import Path

from ..errors import GaitsynthError
from ..results import Result
from .multistep import cache_dir

__all__ = ["CachedLibrary", "LibraryCache", "library_cache", "prune_libraries"]

_LIBRARY = re.compile(r"^[A-Za-z0-9_]+_[0-9a-f]{16}\.so$")
"""The file names :func:`regions.multistep.compiled_library` writes."""

_DAY = 86400.0


@dataclasses.dataclass(frozen=True)
class CachedLibrary(Result):
    """One compiled NLP library: its file name, size in bytes and last use (POSIX time)."""

    name: str
    size: int
    last_used: float

    def age_days(self, now: float | None = None) -> float:
        """Days since the last use (from ``now``, default the current time)."""
        return ((time.time() if now is None else now) - self.last_used) / _DAY


@dataclasses.dataclass(frozen=True)
class LibraryCache(Result):
    """The libraries of the folder ``folder``, most recently used first (what
    :func:`library_cache` lists, or what :func:`prune_libraries` removed)."""

    folder: str
    libraries: tuple[CachedLibrary, ...]

    @property
    def size(self) -> int:
        """Bytes of all the libraries together."""
        return sum(lib.size for lib in self.libraries)

    def summary(self, now: float | None = None) -> str:
        """One line per library (size in MB, days since its last use, name) and a total."""
        rows = [f"{lib.size / 1e6:8.1f} MB  {lib.age_days(now):7.1f} d  {lib.name}" for lib in self.libraries]
        return "\n".join(rows + [f"{len(self.libraries)} librar{'y' if len(self.libraries) == 1 else 'ies'}, "
                                 f"{self.size / 1e6:.1f} MB in {self.folder}"])


def library_cache(folder: str | Path | None = None) -> LibraryCache:
    """The compiled NLP libraries in a folder, most recently used first.

    Parameters
    ----------
    folder : str or Path, optional
        The cache folder (default :func:`regions.multistep.cache_dir`: ``$GAITSYNTH_CACHE/casadi``
        or ``~/.cache/gaitsynth/casadi``); an absent folder holds none.

    Returns
    -------
    LibraryCache
        Each library's file name, size and last use.

    Raises
    ------
    GaitsynthError
        If ``folder`` is a file.
    """
    where = _folder(folder)
    found = []
    for path in (where.iterdir() if where.is_dir() else ()):
        if _LIBRARY.match(path.name) and path.is_file():
            try:
                st = path.stat()
            except FileNotFoundError:   # removed meanwhile (another prune)
                continue
            found.append(CachedLibrary(path.name, int(st.st_size), float(st.st_mtime)))
    found.sort(key=lambda lib: (-lib.last_used, lib.name))
    return LibraryCache(str(where), tuple(found))


def prune_libraries(unused_days: float | None = None, folder: str | Path | None = None, *,
                    now: float | None = None) -> LibraryCache:
    """Remove the compiled libraries not used for more than ``unused_days`` days, and their lock files.

    A library is rebuilt on its next use (seconds to minutes per library), so removing one that
    is still in use costs time, never a result.  A library whose build lock is held (a build in
    progress in another process) is kept.

    Parameters
    ----------
    unused_days : float or None
        Remove those last used more than this many days ago (>= 0); ``None`` removes every one.
    folder : str or Path, optional
        The cache folder, as in :func:`library_cache`.
    now : float, optional
        The POSIX time the ages count from (default the current time).

    Returns
    -------
    LibraryCache
        The libraries removed.

    Raises
    ------
    GaitsynthError
        If ``unused_days`` is not a number >= 0, or ``folder`` is a file.
    """
    if unused_days is not None:
        if isinstance(unused_days, bool) or not isinstance(unused_days, (int, float)) or math.isnan(unused_days) \
                or unused_days < 0:
            raise GaitsynthError(f"unused_days must be a number >= 0 (days) or None (every library), got {unused_days!r}")
    listed = library_cache(folder)
    where = Path(listed.folder)
    t = time.time() if now is None else float(now)
    removed = []
    for lib in listed.libraries:
        if unused_days is not None and lib.age_days(t) <= unused_days:
            continue
        if _remove(where / lib.name):
            removed.append(lib)
    return LibraryCache(listed.folder, tuple(removed))


def _folder(folder: str | Path | None) -> Path:
    where = cache_dir() if folder is None else Path(folder)
    if where.exists() and not where.is_dir():
        raise GaitsynthError(f"folder must be a folder of compiled libraries, got the file {str(where)!r}")
    return where


def _remove(library: Path) -> bool:
    """Remove ``library`` and its lock file unless a build holds the lock; whether it was removed."""
    lock = library.with_name(library.name + ".lock")
    try:
        import fcntl
    except ImportError:   # pragma: no cover - not POSIX: no build locks to respect
        library.unlink(missing_ok=True)
        lock.unlink(missing_ok=True)
        return True
    if not lock.exists():
        library.unlink(missing_ok=True)
        return True
    with open(lock, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:   # a build of this library is running
            return False
        try:
            library.unlink(missing_ok=True)
            lock.unlink(missing_ok=True)
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
    return True
