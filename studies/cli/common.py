"""What every command shares: the one-line usage error, argument types that name the flag and its
range, the model flags, and writing JSON (the one place the CLI writes it)."""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import gaitsynth as gs

from ...io import atomic_write_text, dumps

__all__ = ["UsageError", "check_compiled", "Parser", "number", "integer", "output_file", "output_dir", "emit_json",
           "add_executor_args", "executor_from"]


class UsageError(Exception):
    """Bad command-line input (reported as one line, exit status 2).  ``literal``: the message
    quotes the library's parameter names as the user types them (e.g. ``--param-axis p_max:...``),
    so they are not respelled as flags."""

    def __init__(self, message: str, prog: str = "gaitsynth", *, literal: bool = False) -> None:
        super().__init__(message)
        self.prog = prog
        self.literal = literal


def check_compiled(compiled: bool | None) -> None:
    """Refuse ``--compiled`` where no C compiler is found (it requires the build)."""
    if compiled is True and gs.cache.find_compiler() is None:
        raise UsageError("--compiled needs a C compiler (cc, gcc or $CC) and none was found; "
                         "--no-compiled runs the NLPs interpreted")


class Parser(argparse.ArgumentParser):
    """The commands' parser: errors as :class:`UsageError`, no abbreviated flags (``--s`` is not
    ``--step-max``), and a negative number such as ``-inf`` or ``-1e5`` taken as a flag's value."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        raise UsageError(message, self.prog)

    def _parse_optional(self, arg_string: str) -> Any:
        if arg_string.startswith("-") and arg_string not in self._option_string_actions and _is_number(arg_string):
            return None     # a value (argparse takes only -1 and -.5 for numbers, not -inf or -1e5)
        return super()._parse_optional(arg_string)


def _is_number(text: str) -> bool:
    """Whether ``text`` is a number as the command line writes one (ASCII, no underscores)."""
    if not text.isascii() or "_" in text:
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


def _plain(flag: str, text: str, kind: str) -> None:
    """Refuse what Python's ``float``/``int`` accept but a command line should not: digits of
    other scripts (full-width '０.５', Arabic-Indic '٣') and digit-group underscores ('1_000')."""
    if not text.isascii() or "_" in text:
        raise argparse.ArgumentTypeError(f"{flag} must be {kind} written in ASCII digits without '_', got {text!r}")


def number(flag: str, *, low: float | None = None, strict: bool = False,
           allow_inf: bool = True, high: float | None = None) -> Callable[[str], float]:
    """An argument type: a number (NaN refused), optionally >= / > ``low`` and <= ``high``."""
    def parse(text: str) -> float:
        _plain(flag, text, "a number")
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a number, got {text!r}") from None
        if math.isnan(v) or (math.isinf(v) and not allow_inf):
            raise argparse.ArgumentTypeError(f"{flag} must be a finite number, got {text!r}")
        if low is not None and (v <= low if strict else v < low):
            op = ">" if strict else ">="
            raise argparse.ArgumentTypeError(f"{flag} must be {op} {low:g}, got {text!r}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"{flag} must be <= {high:g}, got {text!r}")
        return v
    return parse


def integer(flag: str, *, low: int, high: int | None = None) -> Callable[[str], int]:
    """An argument type: an integer >= ``low`` (and <= ``high``)."""
    def parse(text: str) -> int:
        _plain(flag, text, "an integer")
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be an integer, got {text!r}") from None
        if v < low or (high is not None and v > high):
            rng = f">= {low}" if high is None else f"in {low}..{high}"
            raise argparse.ArgumentTypeError(f"{flag} must be {rng}, got {text!r}")
        return v
    return parse


def _expanded(flag: str, text: str) -> Path:
    """``text`` as a path with ``~`` expanded (an unknown ``~user`` or a NUL byte is a usage error)."""
    if "\x00" in text:
        raise argparse.ArgumentTypeError(f"{flag}: a path cannot contain a NUL byte")
    try:
        return Path(text).expanduser()
    except RuntimeError:
        raise argparse.ArgumentTypeError(f"{flag}: cannot expand {text!r} (no such user's home)") from None


def _writable_folder(flag: str, folder: Path) -> None:
    """Refuse ``folder`` unless it exists and a file can be created in it (missing folders are
    not made silently: the user makes them, as for every other path)."""
    if not folder.exists():
        raise argparse.ArgumentTypeError(f"{flag}: the folder {str(folder)!r} does not exist (make it first)")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{flag} needs a folder it can write into; {folder} is a file")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".gaitsynth-probe.", dir=folder)
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{flag} needs a folder it can write into; {folder} refused a file"
                                         f" ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)


def output_file(flag: str, *, stdout: bool = True) -> Callable[[str], str]:
    """An argument type: a file the command will write (or ``-`` for stdout), checked before any work.

    The path must not be empty, must not be a folder or a read-only file (by its mode, which
    binds root too: a replaced file would lose it), and its folder must exist and accept a new file.
    """
    def parse(text: str) -> str:
        if stdout and text == "-":
            return text
        if not text.strip():
            raise argparse.ArgumentTypeError(f"{flag} must name a file{' (or - for stdout)' if stdout else ''}, "
                                             "got an empty string")
        path = _expanded(flag, text)
        if path.is_dir():
            raise argparse.ArgumentTypeError(f"{flag} must name a file, {text!r} is a folder")
        if path.exists() and (not os.access(path, os.W_OK) or (path.is_file() and not path.stat().st_mode & 0o222)):
            raise argparse.ArgumentTypeError(f"{flag}: {text!r} is not writable (read-only)")
        _writable_folder(flag, path.parent)
        return str(path)
    return parse


def output_dir(flag: str) -> Callable[[str], str]:
    """An argument type: a folder the command will write into, checked before any work: made if
    missing, where its parent folder exists (missing parents are refused, not made silently)."""
    def parse(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"{flag} must name a folder, got an empty string")
        path = _expanded(flag, text)
        if path.exists() and not path.is_dir():
            raise argparse.ArgumentTypeError(f"{flag} must name a folder, {text!r} is a file")
        _writable_folder(flag, path if path.exists() else path.absolute().parent)
        return str(path)
    return parse


def emit_json(target: str | None, doc: Any, *, indent: int | None = 2) -> None:
    """Write ``doc`` as strict JSON to ``target`` (a file, atomically, or ``-`` for stdout)."""
    if not target:
        return
    text = dumps(doc, indent=indent)
    if target == "-":
        sys.stdout.write(text)
    else:
        atomic_write_text(target, text)


def add_executor_args(p: argparse.ArgumentParser, what: str) -> None:
    """``--executor``, ``--workers``, ``--force-workers``, ``--scheduler``: where ``what`` runs."""
    p.add_argument("--executor", default="auto", choices=("auto", "serial", "process", "dask"),
                   help=f"run {what} on the cores this machine has (auto: a process pool when there is more "
                   "than one core), serially, in a process pool, or on dask (same results)")
    p.add_argument("--workers", type=integer("--workers", low=1, high=1024),
                   help=f"processes / dask workers (1..{os.cpu_count() or 1}, the CPUs here; more with --force-workers)")
    p.add_argument("--force-workers", action="store_true",
                   help="allow --workers above the CPU count (e.g. for a remote dask cluster)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler (default: a local cluster on loopback)")


def check_executor_args(args: argparse.Namespace) -> None:
    """Raise :class:`UsageError` unless :func:`add_executor_args`' flags combine: ``--scheduler``
    only with dask, ``--workers`` at most the CPUs unless ``--force-workers``."""
    if args.scheduler and args.executor != "dask":
        raise UsageError("--scheduler applies only to --executor dask")
    cpus = os.cpu_count() or 1
    if args.workers is not None and args.workers > cpus and not args.force_workers:
        raise UsageError(f"--workers must be <= {cpus} (the CPUs of this machine), got {args.workers}; "
                         "add --force-workers to run more")


def executor_from(args: argparse.Namespace, jobs: int) -> Any:
    """The executor context of :func:`add_executor_args`' flags (``jobs``: independent jobs; a
    single one runs serially under ``auto``), after checking that the flags combine."""
    from ..reproduce import make_executor, resolve_executor
    check_executor_args(args)
    cpus = os.cpu_count() or 1
    kind = resolve_executor(args.executor, jobs)
    workers = args.workers or (min(jobs, cpus) if kind != "dask" or not args.scheduler else None)
    return make_executor(kind, workers, args.scheduler)
