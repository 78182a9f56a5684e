"""Model classes by their import path: ``package.module:Class`` or ``path/to/file.py:Class``
(what ``gaitsynth regions --model`` takes and what saved results record)."""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Any

from ..errors import GaitsynthError, ParameterError

__all__ = ["resolve", "class_path", "load_file", "model_class"]

_PREFIX = "gaitsynth_file_"
"""Module names of files loaded by path (``gaitsynth_file_<stem>_<hash of the path>``)."""


def load_file(path: str | Path) -> Any:
    """The module of a Python file, loaded once per path (registered in ``sys.modules`` under a
    name derived from the path, so its classes pickle and save)."""
    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise ParameterError(f"no Python file {str(path)!r} (a user model is given as path/to/file.py:Class)", parameter='model')
    stem = "".join(c if c.isalnum() else "_" for c in p.stem)
    name = f"{_PREFIX}{stem}_{hashlib.sha1(str(p).encode()).hexdigest()[:10]}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, p)
    if spec is None or spec.loader is None:
        raise ParameterError(f"{str(path)!r} is not a loadable Python file", parameter='model')
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def resolve(path: str) -> Any:
    """The object named by ``module:qualname`` or ``file.py:qualname`` (imported or loaded)."""
    where, sep, qual = path.rpartition(":")
    if not sep or not where or not qual:
        raise ParameterError(f"a class path is module:Class or file.py:Class, got {path!r}", parameter='model')
    obj: Any = load_file(where) if where.endswith(".py") else importlib.import_module(where)
    for part in qual.split("."):
        obj = getattr(obj, part)
    return obj


def class_path(cls: type) -> str:
    """``module:qualname``; for a class of a script (``__main__``) or of a file loaded by path,
    the file's absolute path instead of the module."""
    module = cls.__module__
    if module == "__main__" or module.startswith(_PREFIX):
        file = getattr(sys.modules.get(module), "__file__", None)
        if file:
            return f"{Path(file).resolve()}:{cls.__qualname__}"
    return f"{module}:{cls.__qualname__}"


def model_class(spec: str) -> type:
    """The model class of ``package.module:Class`` or ``path/to/file.py:Class``.

    Raises
    ------
    ParameterError
        Where the module or file cannot be loaded, has no such class, or the class is no model.
    """
    from .base import Model
    where, sep, qual = spec.rpartition(":")
    if not sep or not where or not qual:
        raise ParameterError(f"--model must be a built-in name, package.module:Class or path/to/file.py:Class, got {spec!r}",
                             parameter='--model', allowed='a built-in name, package.module:Class or path/to/file.py:Class')
    try:
        obj = resolve(spec)
    except GaitsynthError:
        raise
    except AttributeError:
        raise ParameterError(f"{where} has no class {qual!r}", parameter='--model') from None
    except ImportError as exc:
        raise ParameterError(f"cannot import {where!r} ({exc}); give path/to/file.py:Class or put the package on "
                             "PYTHONPATH",
                             parameter='model') from None
    except Exception as exc:
        raise ParameterError(f"loading {where!r} failed: {type(exc).__name__}: {exc}", parameter='--model') from None
    if not (isinstance(obj, type) and issubclass(obj, Model)):
        raise ParameterError(f"{spec} is not a model class (a gs.step_model or gs.models.StepModel subclass), got "
                             f"{type(obj).__name__}",
                             parameter='--model', allowed='a gs.step_model or gs.models.StepModel subclass')
    return obj
