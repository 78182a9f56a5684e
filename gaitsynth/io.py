"""Small I/O helpers: atomic writes (at once or piece by piece) and JSON that stays valid (no NaN /
Infinity literals), also written as it is produced."""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any, TextIO, cast

import numpy as np

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_text_writer", "to_jsonable", "dumps", "iter_dumps"]


@contextlib.contextmanager
def _atomic_file(path: str | os.PathLike[str], mode: str, **kw: Any) -> Iterator[IO[Any]]:
    """An open file that replaces ``path`` when the block ends normally: it is written as a
    temporary file in the same folder, flushed to disk, then renamed over ``path``; on any
    exception (Ctrl-C included) it is removed and ``path`` is left as it was.  A symbolic link
    stays a link (the file it points to is replaced); a ``path`` that is not a regular file (a
    device, a pipe such as ``/dev/stdout``) is written in place, as there is nothing to rename
    over (replacing it would put an ordinary file where the device was).  A file replaced keeps
    its permission bits; a new one gets the umask's."""
    path = Path(path)
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        with open(path, mode, **kw) as fh:
            yield fh
        return
    if path.is_symlink():
        path = Path(os.path.realpath(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **kw) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if st is not None:               # a file replaced keeps its mode (read-only stays read-only)
            os.chmod(tmp, stat.S_IMODE(st.st_mode))
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)    # mkstemp makes 0600; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    A crash or Ctrl-C leaves either the old file or the new one, never a half-written one.
    """
    with _atomic_file(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_text_writer(path: str | os.PathLike[str]) -> contextlib.AbstractContextManager[TextIO]:
    """A UTF-8 text file to write ``path`` piece by piece, atomically as :func:`atomic_write_bytes`:
    ``path`` is replaced only when the ``with`` block ends without an exception.

    Parameters
    ----------
    path : str or path-like
        The file to write (its folder is made if missing).

    Returns
    -------
    context manager
        Yields the open text file.
    """
    return cast(contextlib.AbstractContextManager[TextIO], _atomic_file(path, "w", encoding="utf-8", newline=""))


def to_jsonable(obj: Any) -> Any:
    """Convert numpy values and non-finite floats (-> None) so ``json`` writes strict JSON."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def dumps(obj: Any, *, indent: int | None = 2) -> str:
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False) + "\n"


def _nested(obj: Any, indent: int, depth: int) -> str:
    """``obj`` as strict JSON indented as a value ``depth`` levels deep."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False).replace("\n", "\n" + " " * (indent * depth))


def iter_dumps(head: dict[str, Any], key: str, items: Iterable[Any], *, indent: int = 2) -> Iterator[str]:
    """The text of ``dumps({**head, key: list(items)}, indent=indent)`` piece by piece, taking
    one item of ``items`` at a time (a long list is written without being held in memory).

    Parameters
    ----------
    head : dict
        The document's first members.
    key : str
        The name of the list member, written last.
    items : iterable
        The list's items, consumed lazily.
    indent : int
        Spaces per level (>= 1).

    Yields
    ------
    str
        Consecutive pieces of the document.
    """
    pad = " " * indent
    yield "{\n"
    for name, value in head.items():
        yield f"{pad}{json.dumps(str(name))}: {_nested(value, indent, 1)},\n"
    yield f"{pad}{json.dumps(key)}: ["
    empty = True
    for item in items:
        yield ("\n" if empty else ",\n") + pad * 2 + _nested(item, indent, 2)
        empty = False
    yield ("]" if empty else f"\n{pad}]") + "\n}\n"
