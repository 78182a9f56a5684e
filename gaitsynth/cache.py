"""``gs.cache``: the cache of compiled NLP libraries: what it holds, and removing what is no longer used.

:func:`regions.plane.multistep.compiled_library` builds each compiled NLP once into
:func:`regions.plane.multistep.cache_dir` as ``<label>_<16 hex digits>.so`` (beside it a ``.lock``
file that serialises builds) and refreshes the file's modification time whenever a solver loads
it, so that time is the library's last use; beside it ``<library>.sha256`` records its size and
SHA-256 from the build, checked before every load (a damaged library is built again).  A library keyed by equations that changed (a new
gaitsynth, CasADi or build flags) is never loaded again but stays on disk: :func:`prune_libraries`
removes those unused for a given number of days, or all.  Only files of that naming pattern are
listed or removed (anything else in the folder is left as it is), and a library whose lock is
held (a build in progress) is skipped.

On an empty cache a script with a process pool sends :func:`prebuild_jobs` first (the
:class:`NLPSpec` of each compiled NLP it will load: e.g. ``gs.mpc.membership_libraries`` of a
grid, ``MPCSettings.libraries`` of an MPC), so that its workers build different libraries at once, the
longest first, instead of every worker waiting on the one its first job needs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import numbers
import os
import re
import time
from collections.abc import Callable
from pathlib import Path

from .errors import ParameterError
from .regions.plane.multistep import NLPSpec, cache_dir, find_compiler, library_record, prebuild, prebuild_jobs
from .results import Result

__all__ = ["CachedLibrary", "LibraryCache", "library_cache", "prune_libraries", "find_compiler", "NLPSpec", "prebuild",
           "prebuild_jobs"]

_LIBRARY = re.compile(r"[A-Za-z0-9_]+_[0-9a-f]{16}\.so")
"""The file names :func:`regions.plane.multistep.compiled_library` writes."""

_DAY = 86400.0

try:
    import fcntl
except ImportError:   # pragma: no cover - not POSIX: no build locks to respect
    fcntl = None  # type: ignore[assignment]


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
    :func:`library_cache` lists, or what :func:`prune_libraries` removed); ``kept``: the names a
    prune would have removed but kept (a build holds the lock, the library was loaded meanwhile,
    or the file could not be removed)."""

    folder: str
    libraries: tuple[CachedLibrary, ...]
    kept: tuple[str, ...] = ()

    @property
    def size(self) -> int:
        """Bytes of all the libraries together."""
        return sum(lib.size for lib in self.libraries)

    def summary(self, now: float | None = None) -> str:
        """One line per library (size in MB, days since its last use, name) and a total."""
        rows = [f"{lib.size / 1e6:8.1f} MB  {lib.age_days(now):7.1f} d  {lib.name}" for lib in self.libraries]
        total = f"{_count(len(self.libraries))}, {self.size / 1e6:.1f} MB in {self.folder}"
        return "\n".join(rows + [total] + ([f"kept {_count(len(self.kept))} (in use or not removable)"]
                                          if self.kept else []))

    def removal_summary(self) -> str:
        """One line for what a prune removed (these libraries) and kept."""
        return (f"removed {_count(len(self.libraries))}, {self.size / 1e6:.1f} MB, from {self.folder}"
                + (f"; kept {len(self.kept)} in use or not removable: {', '.join(self.kept)}" if self.kept else ""))

    def to_json(self) -> dict[str, object]:
        """The folder, the total bytes, each library (name, bytes, last use) and the kept names."""
        return {"folder": self.folder, "bytes": self.size,
                "libraries": [{"name": lib.name, "bytes": lib.size, "last_used": lib.last_used}
                              for lib in self.libraries], "kept": list(self.kept)}


def _count(n: int) -> str:
    return f"{n} librar{'y' if n == 1 else 'ies'}"


def library_cache(folder: str | Path | None = None) -> LibraryCache:
    """The compiled NLP libraries in a folder, most recently used first.

    Parameters
    ----------
    folder : str or Path, optional
        The cache folder (default :func:`regions.plane.multistep.cache_dir`: ``$GAITSYNTH_CACHE/casadi``
        or ``~/.cache/gaitsynth/casadi``); an absent folder holds none.

    Returns
    -------
    LibraryCache
        Each library's file name, size and last use.

    Raises
    ------
    ParameterError
        If ``folder`` is a file.
    """
    where = _folder(folder)
    found = []
    for path in (where.iterdir() if where.is_dir() else ()):
        if _LIBRARY.fullmatch(path.name) and path.is_file() and not path.is_symlink():
            try:
                st = path.stat()
            except FileNotFoundError:   # removed meanwhile (another prune)
                continue
            found.append(CachedLibrary(path.name, int(st.st_size), float(st.st_mtime)))
    found.sort(key=lambda lib: (-lib.last_used, lib.name))
    return LibraryCache(str(where), tuple(found))


def prune_libraries(unused_days: float | None = None, folder: str | Path | None = None, *,
                    now: float | None = None) -> LibraryCache:
    """Remove the compiled libraries not used for more than ``unused_days`` days, and their lock files
    and build records.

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
    ParameterError
        If ``unused_days`` is not a number >= 0, or ``folder`` is a file.
    """
    days = None if unused_days is None else _real("unused_days", unused_days, "a number >= 0 (days) or None (every "
                                                   "library)", lambda x: x >= 0)
    t = time.time() if now is None else _real("now", now, "a finite POSIX time or None (the current time)",
                                              math.isfinite)
    listed = library_cache(folder)
    where = Path(listed.folder)
    newest = math.inf if days is None else t - days * _DAY   # remove what was last used before this
    removed: list[CachedLibrary] = []
    kept: list[CachedLibrary] = []
    for lib in listed.libraries:
        if lib.last_used >= newest:
            continue
        (removed if _remove(where / lib.name, newest) else kept).append(lib)
    return LibraryCache(listed.folder, tuple(removed), tuple(lib.name for lib in kept))


def _real(name: str, value: object, allowed: str, ok: Callable[[float], bool]) -> float:
    """``value`` as a float, or a :class:`GaitsynthError` naming ``name`` and ``allowed``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name} must be {allowed}, got {value!r}", parameter=name, allowed=f'{allowed}')
    try:
        x = float(value)
    except OverflowError:
        raise ParameterError(f"{name} must be {allowed}, got a number too large for a float", parameter=name, allowed=f'{allowed}') from None
    if math.isnan(x) or not ok(x):
        raise ParameterError(f"{name} must be {allowed}, got {value!r}", parameter=name, allowed=f'{allowed}')
    return x


def _folder(folder: str | Path | None) -> Path:
    """The folder to list: ``folder``, or the cache folder (an error naming GAITSYNTH_CACHE where
    a file stands in its way)."""
    if folder is not None and not isinstance(folder, (str, os.PathLike)):
        raise ParameterError(f"folder must be a path (str or os.PathLike) or None (the cache), got {folder!r}",
                             parameter='folder', allowed='a path (str or os.PathLike) or None (the cache)')
    where = cache_dir() if folder is None else Path(folder)
    blocked = next((p for p in (where, *where.parents) if p.exists() and not p.is_dir()), None)
    if blocked is not None:
        what = "folder" if folder is not None else "GAITSYNTH_CACHE"
        cannot = "" if blocked == where else f", so the libraries' folder {str(where)!r} cannot be"
        raise ParameterError(f"{what} must lead to a folder of compiled libraries, but {str(blocked)!r} is a "
                             f"file{cannot}",
                             parameter=what, allowed='a folder (or a path where one can be made)')
    return where


def _remove(library: Path, newest: float) -> bool:
    """Remove ``library`` (unless it was used at ``newest`` or later: loaded since it was listed)
    and its lock file, unless a build holds the lock; whether it was removed."""
    lock = library.with_name(library.name + ".lock")
    record = library_record(library)
    try:
        with contextlib.ExitStack() as held:
            if fcntl is not None and lock.exists():   # (a dangling link is no lock: opening it would make its target)
                handle = held.enter_context(open(lock, "a"))
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:   # a build of this library is running
                    return False
                held.callback(fcntl.flock, handle, fcntl.LOCK_UN)
            if library.stat().st_mtime >= newest:   # loaded meanwhile
                return False
            library.unlink()
            record.unlink(missing_ok=True)
            lock.unlink(missing_ok=True)
    except OSError:   # removed meanwhile, or a lock or file that cannot be opened or removed
        return not library.exists()
    return True
