"""Typed results that save and load: frozen dataclasses with ``to_dict`` / ``from_dict`` and
``save`` / ``load`` (arrays in ``<name>.npz``, everything else in ``<name>.json``).

One codec serves every result: a dataclass becomes a dict tagged with its class (``module:name``),
a model its class and parameters, an enum its value, an array stays an array in memory and goes
into the ``.npz`` file on disk.  Decoding follows the field annotations, so tuples, integer dict keys,
enums and nested results come back as they were.  :func:`same` compares two results (arrays with
NaN compared as equal), which is what the round-trip tests check.
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import io
import json
import math
import types
import typing
import warnings
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from .errors import CorruptFile, GaitsynthError, ParameterError, shown
from .io import atomic_write_bytes, atomic_write_text
from .provenance import provenance

__all__ = ["Result", "ModelSpec", "encode", "decode", "same", "load"]

R = TypeVar("R", bound="Result")


def _path(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _resolve(path: str) -> Any:
    """The class named by ``module:qualname`` or ``path/to/file.py:qualname`` (imported)."""
    from .models.loader import resolve
    return resolve(path)


def _model_path(cls: type) -> str:
    """Where a model class is found again: ``module:qualname``, or ``/abs/file.py:qualname`` for
    a class of a script (``__main__``) or of a file loaded by path."""
    from .models.loader import class_path
    return class_path(cls)


@dataclasses.dataclass(frozen=True)
class ModelSpec:
    """A model that could not be rebuilt on load (its class is not importable here): its class
    path (``module:Class`` or ``file.py:Class``), name and parameters, kept as data.  The engines
    refuse it; :meth:`rebuild` makes the model again from its class."""

    cls: str
    name: str
    params: dict[str, Any]

    def refusal(self) -> str:
        """The message with which the engines refuse this spec: how to pass the class instead."""
        qual = self.cls.rpartition(":")[2] or "Model"
        return (f"model is a saved ModelSpec of {self.cls!r} (its class could not be imported when the result was "
                f"loaded), not a model: pass the class, e.g. spec.rebuild({qual}) after importing {qual} from its "
                f"module, or {qual}(**spec.params); a result loads its model itself where {self.cls!r} is importable "
                "(put its folder on sys.path)")

    def rebuild(self, cls: type | None = None) -> Any:
        """The model: ``cls(**params)`` (``cls`` default: import :attr:`cls` again).

        Parameters
        ----------
        cls : type, optional
            The model class.

        Returns
        -------
        Model

        Raises
        ------
        ParameterError
            Where the class cannot be imported or does not take the parameters.
        """
        if cls is None:
            try:
                cls = _resolve(self.cls)
            except Exception as exc:
                raise ParameterError(f"cannot import {self.cls!r} ({exc}): pass the class, spec.rebuild(TheClass)", parameter='cls') from None
        assert cls is not None
        params = getattr(cls, "Params", None)
        if params is None:
            raise ParameterError(f"{cls!r} is not a model class (it has no Params)", parameter='cls')
        hints = _hints(params)
        return cls(params(**{k: decode(v, hints.get(k, Any)) for k, v in self.params.items()}))


def _is_model(obj: Any) -> bool:
    return hasattr(obj, "params") and hasattr(obj, "state_names") and \
        dataclasses.is_dataclass(getattr(obj, "params", None))


# -- encoding -------------------------------------------------------------------------------------
def encode(obj: Any) -> Any:
    """A tree of dicts, lists, scalars and numpy arrays that :func:`decode` turns back into
    ``obj`` (given its type)."""
    if isinstance(obj, np.ndarray):
        return obj
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj)
    if isinstance(obj, (complex, np.complexfloating)):
        return {"__complex__": [float(obj.real), float(obj.imag)]}
    if isinstance(obj, type):
        return {"__class__": _path(obj)}
    if _is_model(obj):
        return {"__model__": _model_path(type(obj)), "name": obj.name, "params": encode(obj.params)}
    if dataclasses.is_dataclass(obj):
        out: dict[str, Any] = {"__type__": _path(type(obj))}
        for f in dataclasses.fields(obj):
            if f.init:
                out[f.name] = encode(getattr(obj, f.name))
        return out
    if isinstance(obj, dict):
        return {str(k.value if isinstance(k, enum.Enum) else k): encode(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [encode(v) for v in obj]
    if obj is None or isinstance(obj, (str, int)):
        return obj
    raise TypeError(f"cannot encode a {type(obj).__name__} in a result")


# -- decoding -------------------------------------------------------------------------------------
def _hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls)
    except Exception:  # annotations that do not resolve here: decode by the data's own tags
        return {}


def _model(data: dict[str, Any]) -> Any:
    try:
        cls = _resolve(data["__model__"])
        params = {k: v for k, v in data["params"].items() if k != "__type__"}   # the class's own Params
        return cls(decode(params, cls.Params))
    except Exception as exc:
        spec = ModelSpec(cls=data["__model__"], name=data.get("name", ""), params=_plain(data["params"]))
        warnings.warn(f"the saved result's model {spec.cls!r} could not be rebuilt ({type(exc).__name__}: {exc}); "
                      "it loads as a ModelSpec (its regions and data are all there, but the engines need the model: "
                      "spec.rebuild(TheClass), or make the class importable and load again)", UserWarning, stacklevel=2)
        return spec


def decode(data: Any, hint: Any = Any) -> Any:
    """The inverse of :func:`encode`, guided by the type ``hint`` (a field annotation)."""
    if data is None:
        return None
    if isinstance(data, dict):
        if "__type__" in data:
            try:
                cls = _resolve(data["__type__"])
            except (ImportError, AttributeError):
                raise ParameterError(f"unknown result type {data['__type__']!r}", parameter='data') from None
            hints = _hints(cls)
            kwargs = {f.name: decode(data[f.name], hints.get(f.name, Any))
                      for f in dataclasses.fields(cls) if f.init and f.name in data}
            return cls(**kwargs)
        if "__model__" in data:
            return _model(data)
        if "__class__" in data:
            return _resolve(data["__class__"])
        if "__complex__" in data:
            re, im = data["__complex__"]
            return complex(re, im)
        if "__float__" in data:
            return float(data["__float__"])
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        for a in options:    # an array field stored as a list, or a scalar of the first type
            if a is np.ndarray or typing.get_origin(a) is np.ndarray:
                return np.asarray(data)
        if isinstance(data, list):   # a sequence: the option that is one (int | tuple[int, ...])
            options = [a for a in options if typing.get_origin(a) in (tuple, list)] or options
        return decode(data, options[0] if len(options) == 1 else Any)
    if hint is np.ndarray or origin is np.ndarray:
        return np.asarray(data)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return hint(data)
    if hint is float:
        return float(data)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint) and isinstance(data, dict):
        hints = _hints(hint)
        return hint(**{k: decode(v, hints.get(k, Any)) for k, v in data.items()})
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(decode(v, args[0]) for v in data)
        if args:
            return tuple(decode(v, a) for v, a in zip(data, args))
        return tuple(decode(v) for v in data)
    if origin is list:
        return [decode(v, args[0] if args else Any) for v in data]
    if origin is dict or isinstance(data, dict):
        kt, vt = args if len(args) == 2 else (str, Any)
        key = (lambda k: int(k)) if kt is int else (lambda k: k)
        return {key(k): decode(v, vt) for k, v in data.items()}
    if isinstance(data, list):
        return [decode(v) for v in data]
    return data


# -- files ----------------------------------------------------------------------------------------
def _split_arrays(tree: Any, arrays: dict[str, np.ndarray]) -> Any:
    """Replace arrays by references into ``arrays`` and non-finite floats by tags (strict JSON)."""
    if isinstance(tree, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = tree
        return {"__array__": key}
    if isinstance(tree, float) and not math.isfinite(tree):
        return {"__float__": repr(tree)}
    if isinstance(tree, dict):
        return {k: _split_arrays(v, arrays) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_split_arrays(v, arrays) for v in tree]
    return tree


def _join_arrays(tree: Any, arrays: Any) -> Any:
    if isinstance(tree, dict):
        if set(tree) == {"__array__"}:
            return arrays[tree["__array__"]]
        return {k: _join_arrays(v, arrays) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_join_arrays(v, arrays) for v in tree]
    return tree


def _paths(path: str | Path) -> tuple[Path, Path]:
    p = Path(path)
    stem = p.with_suffix("") if p.suffix in (".json", ".npz") else p
    return stem.with_name(stem.name + ".json"), stem.with_name(stem.name + ".npz")


def _version() -> str:
    from . import __version__
    return __version__


def load(path: str | Path) -> Any:
    """Load any saved result (``<path>.json`` and ``<path>.npz``) as its own type.

    The JSON file records the size and SHA-256 of its ``.npz`` partner (since gaitsynth 0.2.0's
    pair hashes): an ``.npz`` that is damaged, or another save's (``a.json`` beside ``b.npz``
    renamed ``a.npz``), is refused.  A file saved before the hashes were recorded has none to
    check: it loads as before, its arrays checked only for being readable and complete.

    Parameters
    ----------
    path : str or Path
        The path given to ``save`` (with or without the ``.json`` suffix).

    Returns
    -------
    Result
        The result, of the type it was saved as (a model whose class cannot be imported here
        comes back as a :class:`ModelSpec`); for the JSON of :func:`gaitsynth.export`, the
        exported controller (its content hash checked).

    Raises
    ------
    ParameterError
        Where ``path`` is empty or no saved result is found there, or an export was altered.
    CorruptFile
        (a GaitsynthError) naming the file where the JSON file is not a saved result (a folder,
        not UTF-8, not JSON, truncated, no data) or its ``.npz`` partner is missing, damaged,
        incomplete or not the one saved with it.
    """
    if not isinstance(path, (str, Path)) or not str(path).strip():
        raise ParameterError(f"path must name a saved result (its .json file), got {shown(path)}",
                             parameter='path', allowed='name a saved result (its .json file)')
    jpath, npath = _paths(path)
    if jpath.is_dir():
        raise CorruptFile(jpath, "is a folder, not a saved gaitsynth result")
    if not jpath.exists():
        if Path(path).is_dir():
            raise CorruptFile(path, "is a folder, not a saved gaitsynth result (give the path save() was given)")
        raise ParameterError(f"no saved result at {jpath}", parameter='path')
    doc = _read_json(jpath)
    if "format" in doc and "data" not in doc:   # an exported controller (gs.export)
        from .synthesis.export import from_document
        return from_document(doc, source=str(jpath)).controller
    if "data" not in doc:
        raise CorruptFile(jpath, "is not a saved gaitsynth result (no 'data' member)")
    data = doc.get("data")
    if not isinstance(data, dict):
        raise CorruptFile(jpath, f"holds no result (its 'data' is {shown(data)}, not a saved result's fields)")
    needed = _array_keys(data)
    arrays = _read_arrays(jpath, npath, doc, needed) if needed or npath.exists() else {}
    try:
        return decode(_join_arrays(data, arrays))
    except GaitsynthError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, ImportError) as exc:
        raise CorruptFile(jpath, f"its data does not decode as a saved result ({type(exc).__name__}: {exc})") from None


def _read_json(jpath: Path) -> dict[str, Any]:
    """The document of a saved result's JSON file, or :class:`CorruptFile` saying what is wrong."""
    try:
        raw = jpath.read_bytes()
    except OSError as exc:
        raise CorruptFile(jpath, f"cannot be read ({exc.strerror or exc})") from None
    if not raw.strip():
        raise CorruptFile(jpath, "is empty, not a saved gaitsynth result")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CorruptFile(jpath, f"is not UTF-8 text (byte {exc.start}): not a saved gaitsynth result") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CorruptFile(jpath, f"is not valid JSON (truncated or damaged: {exc.msg} at line {exc.lineno}, "
                                 f"column {exc.colno})") from None
    except RecursionError:
        raise CorruptFile(jpath, "is not a saved gaitsynth result (nested too deeply)") from None
    if not isinstance(doc, dict):
        raise CorruptFile(jpath, "is not a saved gaitsynth result (no 'data' member: not a JSON object)")
    return doc


def _array_keys(tree: Any) -> set[str]:
    """The keys of the arrays a saved tree refers to (``{"__array__": key}``)."""
    if isinstance(tree, dict):
        if set(tree) == {"__array__"}:
            return {str(tree["__array__"])}
        return set().union(*(_array_keys(v) for v in tree.values())) if tree else set()
    if isinstance(tree, list):
        return set().union(*(_array_keys(v) for v in tree)) if tree else set()
    return set()


def _sha256(data: bytes) -> str:
    import hashlib
    return hashlib.sha256(data).hexdigest()


def _read_arrays(jpath: Path, npath: Path, doc: dict[str, Any], needed: set[str]) -> dict[str, np.ndarray]:
    """The arrays of ``npath``, checked against what ``jpath`` recorded (size, SHA-256) and refers to."""
    if npath.is_dir() or not npath.exists():
        raise CorruptFile(npath, f"is missing: {jpath.name} refers to {len(needed)} array(s) kept there")
    try:
        raw = npath.read_bytes()
    except OSError as exc:
        raise CorruptFile(npath, f"cannot be read ({exc.strerror or exc})") from None
    recorded = doc.get("arrays_sha256")
    if recorded is not None and (recorded != _sha256(raw) or doc.get("arrays_bytes") not in (None, len(raw))):
        raise CorruptFile(npath, f"is not the .npz saved with {jpath.name} (its size or SHA-256 differs from the "
                                 "one recorded there: damaged, or another save's)")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:   # BadZipFile, zlib.error, EOFError, ValueError (a pickle, a bad header), ...
        raise CorruptFile(npath, f"is not a readable .npz archive ({type(exc).__name__}: {exc})") from None
    missing = sorted(needed - set(arrays))
    if missing:
        raise CorruptFile(npath, f"lacks the array(s) {', '.join(missing[:3])} that {jpath.name} refers to")
    return arrays


class Result:
    """Mixin of the typed results (frozen dataclasses): conversion to and from plain data, and
    saving to / loading from ``.json`` + ``.npz``."""

    def to_dict(self) -> dict[str, Any]:
        """Plain data (dicts, lists, scalars, numpy arrays) that :meth:`from_dict` reads back."""
        return encode(self)

    def record(self) -> dict[str, Any]:
        """The fields as plain JSON-ready data (no type tags, arrays as lists, models as their
        name and parameters): the form the CLI prints."""
        return _plain(self.to_dict())

    @classmethod
    def from_dict(cls: type[R], data: dict[str, Any]) -> R:
        """Rebuild a result from :meth:`to_dict` output."""
        obj = decode(data, cls)
        if not isinstance(obj, cls):
            raise ParameterError(f"expected a saved {cls.__name__}, got {type(obj).__name__}", parameter='cls')
        return obj

    def save(self, path: str | Path) -> Path:
        """Write ``<path>.npz`` (the arrays) and ``<path>.json`` (metadata, scalars, the gaitsynth
        version and commit, :mod:`gaitsynth.provenance`, the size and SHA-256 of the ``.npz`` that
        ties the pair), each atomically, the JSON last; returns the JSON path."""
        jpath, npath = _paths(path)
        arrays: dict[str, np.ndarray] = {}
        data = _split_arrays(self.to_dict(), arrays)
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # numpy stub: **kwds vs allow_pickle
        raw = buf.getvalue()
        atomic_write_bytes(npath, raw)
        code = provenance()
        doc = {"gaitsynth": _version(), "commit": code.commit, "dirty": code.dirty, "type": type(self).__name__,
               "saved": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
               "arrays": npath.name, "arrays_bytes": len(raw), "arrays_sha256": _sha256(raw), "data": data}
        atomic_write_text(jpath, json.dumps(doc, indent=1, allow_nan=False) + "\n")
        return jpath

    @classmethod
    def load(cls: type[R], path: str | Path) -> R:
        """Load a result saved by :meth:`save`."""
        obj = load(path)
        if not isinstance(obj, cls):
            raise ParameterError(f"{path} holds a {type(obj).__name__}, not a {cls.__name__}", parameter='path')
        return obj


def _plain(tree: Any) -> Any:
    if isinstance(tree, np.ndarray):
        return tree.tolist()
    if isinstance(tree, dict):
        if "__model__" in tree:
            return {"name": tree["name"], "params": _plain(tree["params"])}
        if "__complex__" in tree:
            return tree["__complex__"]
        return {k: _plain(v) for k, v in tree.items() if k != "__type__"}
    if isinstance(tree, list):
        return [_plain(v) for v in tree]
    return tree


def same(a: Any, b: Any) -> bool:
    """Whether two results (or any encodable values) hold the same data (NaN equals NaN).

    Parameters
    ----------
    a, b : Result or any encodable value
        The values compared field by field (arrays elementwise, exactly).

    Returns
    -------
    bool
    """
    return _same(encode(a), encode(b))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        if a.dtype.kind in "fc" or b.dtype.kind in "fc":
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)
