"""The study cache of ``gaitsynth reproduce``: one JSON file per finished study.

``OUT/cache/<study>-<key>.json`` holds a study's :class:`~gaitsynth.studies.claims.StudyOutput`
and its run time; the key hashes (study, mode, code version) and the file repeats them.  Nothing
in it depends on how ``OUT`` was spelled or on the working directory: figure paths are stored
relative to ``OUT`` (and must stay inside it) and resolved against the ``OUT`` of the run that
reads them, so an absolute and a relative spelling of one folder, from any directory, share it.

A file is used only when it is a cache of this format for this key, its ``sha256`` is that of the
rest of the file as written (so a hand-edited value, e.g. a claim's ``"ours"``, is detected), every
field has its declared type and every figure exists; anything else (a damaged or hand-edited file,
valid JSON of another shape, a file of format 1 that carried no digest, a pickle an older gaitsynth
left as ``.pkl``, which is never read) is ignored and the study recomputed.  Arrays are stored as
``.npy`` bytes in base64 (dtype, shape and values exact, no pickles), claims and checks field by field (non-finite floats as ``"nan"``, ``"inf"``,
``"-inf"``), ``meta`` as the JSON the results file holds (non-finite floats as null).  Writes are
atomic (:func:`gaitsynth.io.atomic_write_text`).
"""

from __future__ import annotations

import base64
import dataclasses
import functools
import hashlib
import io
import json
import math
import types
import typing
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from ..io import atomic_write_text, dumps, to_jsonable
from .claims import StudyOutput

__all__ = ["CacheMismatch", "cache_path", "load_cached", "save_cached"]

FORMAT = "gaitsynth-study-cache/2"
"""The ``format`` field of a cache file; a file with any other is ignored."""


class CacheMismatch(ValueError):
    """A cache file whose content is not what this code writes (it is ignored)."""


def _key(name: str, header: dict[str, Any]) -> dict[str, str]:
    return {"study": name, "mode": str(header["mode"]), "code_version": str(header["code_version"])}


def cache_path(out: Path, name: str, header: dict[str, Any]) -> Path:
    """The cache file of study ``name`` in the output folder ``out``.

    Parameters
    ----------
    out : Path
        The output folder (any spelling: the file name does not depend on it).
    name : str
        The study.
    header : dict
        The run's header, with its ``mode`` and ``code_version``.

    Returns
    -------
    Path
        ``out/cache/<name>-<hash of (name, mode, code version)>.json``.
    """
    key = _key(name, header)
    digest = hashlib.sha256("|".join(key.values()).encode()).hexdigest()[:20]
    return out / "cache" / f"{name}-{digest}.json"


def save_cached(out: Path, name: str, header: dict[str, Any], study: StudyOutput, seconds: float) -> Path:
    """Write the cache file of a finished study, atomically.

    Parameters
    ----------
    out : Path
        The output folder; every figure of ``study`` lies inside it.
    name : str
        The study.
    header : dict
        The run's header, with its ``mode`` and ``code_version``.
    study : StudyOutput
        What the study returned.
    seconds : float
        Its run time.

    Returns
    -------
    Path
        The file written (:func:`cache_path`).
    """
    figures = [(fig_id, Path(path).resolve().relative_to(out.resolve()).as_posix(), caption)
               for fig_id, path, caption in study.figures]
    doc = {"format": FORMAT, **_key(name, header), "seconds": _encode(float(seconds), float),
           "output": {**_encode(dataclasses.replace(study, figures=figures, arrays={}), StudyOutput),
                      "arrays": {k: _array_text(np.asarray(v)) for k, v in study.arrays.items()}}}
    return atomic_write_text(cache_path(out, name, header), dumps({**doc, "sha256": _digest(doc)}, indent=None))


def _digest(doc: dict[str, Any]) -> str:
    """SHA-256 of ``doc`` as this module writes it (strict JSON, one line, its keys in order)."""
    return hashlib.sha256(dumps(doc, indent=None).encode("utf-8")).hexdigest()


def load_cached(out: Path, name: str, header: dict[str, Any]) -> tuple[StudyOutput, float] | None:
    """The cached output and run time of study ``name``, or None where it must be recomputed.

    Parameters
    ----------
    out : Path
        The output folder, spelled as this run spells it (the figure paths returned start with it).
    name : str
        The study.
    header : dict
        The run's header, with its ``mode`` and ``code_version``.

    Returns
    -------
    tuple of (StudyOutput, float) or None
        None where there is no cache file, it does not match (module docstring) or a figure is missing.
    """
    try:
        doc = json.loads(cache_path(out, name, header).read_text(encoding="utf-8"))
        return _decode_doc(doc, out, _key(name, header))
    except (OSError, ValueError, RecursionError):   # none, unreadable, not JSON, or not our cache: recompute
        return None


def _decode_doc(doc: Any, out: Path, key: dict[str, str]) -> tuple[StudyOutput, float] | None:
    """The (study, seconds) of a parsed cache file; None where a figure is missing.

    Raises
    ------
    CacheMismatch
        Where the file is not a cache of this format and key, or a field has the wrong type.
    """
    head = _decode(doc, dict[str, Any])
    if head.keys() != {"format", *key, "seconds", "output", "sha256"} or head["format"] != FORMAT \
            or any(head[k] != v for k, v in key.items()):
        raise CacheMismatch("not a cache of this format and key")
    body = {k: v for k, v in head.items() if k != "sha256"}
    if head["sha256"] != _digest(body):
        raise CacheMismatch("edited or damaged: its content does not match its sha256")
    seconds = _decode(head["seconds"], float)
    if not (math.isfinite(seconds) and seconds >= 0):
        raise CacheMismatch(f"run time {seconds!r}")
    output = _decode(head["output"], dict[str, Any])
    arrays = _decode(output.get("arrays"), dict[str, str])
    study = _decode({**output, "arrays": {}}, StudyOutput)
    figures = [(fig_id, out.joinpath(*_inside(rel)), caption) for fig_id, rel, caption in study.figures]
    if not all(p.is_file() for _, p, _ in figures):
        return None
    return dataclasses.replace(study, figures=[(f, str(p), c) for f, p, c in figures],
                               arrays={k: _array(v) for k, v in arrays.items()}), seconds


def _inside(rel: str) -> tuple[str, ...]:
    """The parts of a relative path that stays inside the output folder."""
    parts = PurePosixPath(rel).parts
    if not parts or PurePosixPath(rel).is_absolute() or ".." in parts:
        raise CacheMismatch(f"figure path {rel!r} is not inside the output folder")
    return parts


def _array_text(a: np.ndarray) -> str:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=False)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _array(text: str) -> np.ndarray:
    try:
        return np.lib.format.read_array(io.BytesIO(base64.b64decode(text, validate=True)), allow_pickle=False)
    except (ValueError, EOFError, OSError) as exc:
        raise CacheMismatch(f"not an array: {exc}") from None


# -- fields by their annotations ------------------------------------------------------------------
@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _is_dataclass(hint: Any) -> bool:
    return isinstance(hint, type) and dataclasses.is_dataclass(hint)


def _optional(hint: Any) -> Any:
    """``X`` of ``X | None``; None for any other hint."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and len(args) == 2 and type(None) in args:
        return next(a for a in args if a is not type(None))
    return None


def _encode(value: Any, hint: Any) -> Any:
    """``value`` (of type ``hint``) as JSON data that :func:`_decode` reads back as it was."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return to_jsonable(value)
    inner = _optional(hint)
    if inner is not None:
        return None if value is None else _encode(value, inner)
    if hint is float:
        f = float(value)
        return f if math.isfinite(f) else repr(f)    # "nan", "inf", "-inf"
    if _is_dataclass(hint):
        return {f.name: _encode(getattr(value, f.name), _hints(hint)[f.name]) for f in dataclasses.fields(hint)}
    if origin in (list, tuple):
        items = args[:1] * len(value) if origin is list else args
        return [_encode(v, h) for v, h in zip(value, items, strict=True)]
    if origin is dict:
        return {str(k): _encode(v, args[1]) for k, v in value.items()}
    return value     # str, bool, Literal: JSON as they are


def _decode(data: Any, hint: Any) -> Any:
    """JSON ``data`` as a value of type ``hint``.

    Raises
    ------
    CacheMismatch
        Where ``data`` does not have the shape and types ``hint`` gives.
    """
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return data
    inner = _optional(hint)
    if inner is not None:
        return None if data is None else _decode(data, inner)
    if hint is float and isinstance(data, str) and data in ("nan", "inf", "-inf"):
        return float(data)
    if hint is float and isinstance(data, (int, float)) and not isinstance(data, bool):
        return float(data)
    if hint in (str, bool) and isinstance(data, hint):
        return data
    if origin is typing.Literal and any(type(data) is type(a) and data == a for a in args):
        return data
    if _is_dataclass(hint) and isinstance(data, dict):
        fields = {f.name for f in dataclasses.fields(hint)}
        if data.keys() != fields:
            raise CacheMismatch(f"{hint.__name__}: fields {sorted(data)}, expected {sorted(fields)}")
        return hint(**{k: _decode(v, _hints(hint)[k]) for k, v in data.items()})
    if origin is list and isinstance(data, list):
        return [_decode(v, args[0]) for v in data]
    if origin is tuple and isinstance(data, list) and len(data) == len(args):
        return tuple(_decode(v, h) for v, h in zip(data, args))
    if origin is dict and isinstance(data, dict):
        return {k: _decode(v, args[1]) for k, v in data.items()}
    raise CacheMismatch(f"expected {hint}, got {type(data).__name__}")
