"""The model flags every command shares (``--model`` and its limits, ``--param``) and the model
they build: a built-in one by name or a user model by ``path/file.py:Class``."""

from __future__ import annotations

import argparse
from typing import Any

import gaitsynth as gs

from .common import UsageError, number


def add_model_args(p: argparse.ArgumentParser) -> None:
    names = gs.models.MODEL_NAMES
    p.add_argument("--model", required=True, metavar="{" + ",".join(names) + "}",
                   help="step model: " + ", ".join(names) + " (gaitsynth regions also takes a model of your own: "
                   "path/to/file.py:Class or package.module:Class)")
    p.add_argument("--p-max", type=number("--p-max", low=0), help="push-off limit p <= P (IP, Ranger)")
    p.add_argument("--t-min", type=number("--t-min", allow_inf=False),   # its range is the model's (> 0: lip-capture)
                   help="step-time limit t_st >= T (>= 0; lip-capture > 0)")
    p.add_argument("--x-max", type=number("--x-max", low=0, strict=True),
                   help="step-size limit x <= X (IP, Ranger)")
    p.add_argument("--l-max", type=number("--l-max", low=1, strict=True),
                   help="maximum leg length L > 1 (LIP; default 1.2)")
    p.add_argument("--z-max", type=number("--z-max", low=0, strict=True),
                   help="step-width limit |z| <= Z (3D IP; --x-max is its step-length limit)")
    p.add_argument("--step-max", type=number("--step-max", low=0, strict=True, allow_inf=False),
                   help="step-length limit |s| <= S (lip-capture, Koolen's l_max; default 0.8)")


def is_user_model(spec: str) -> bool:
    """Whether ``--model`` names a model of the user's (``file.py:Class`` or ``module:Class``)."""
    return ":" in spec


def parse_params(texts: list[str] | None, params: type | None = None) -> dict[str, float | int]:
    """``--param NAME=VALUE`` strings -> {name: number} (an integer where the field is one)."""
    import dataclasses
    types = {f.name: f.type for f in dataclasses.fields(params)} if params is not None and dataclasses.is_dataclass(params) else {}
    out: dict[str, float | int] = {}
    for t in texts or []:
        name, sep, value = t.partition("=")
        name = name.strip()
        if not sep or not name.isidentifier():
            raise UsageError(f"--param must be NAME=VALUE, got {t!r}")
        if types and name not in types:
            raise UsageError(f"--param {name} is no parameter of the model (it takes {', '.join(types) or 'none'})")
        try:
            out[name] = int(value) if types.get(name) in (int, "int") else float(value)
        except ValueError:
            kind = "an integer" if types.get(name) in (int, "int") else "a number"
            raise UsageError(f"--param {name} must be {kind}, got {value!r}") from None
    return out


def model_from(args: argparse.Namespace, *, user: bool = False) -> Any:
    """The model of ``--model`` and the limit flags (a limit it does not take is a usage error);
    with ``user``, also a model of the user's, ``path/to/file.py:Class`` or ``module:Class``,
    with its parameters from ``--param NAME=VALUE``."""
    names = gs.models.MODEL_NAMES
    given = getattr(args, "param", None)
    if is_user_model(args.model):
        if not user:
            raise UsageError(f"--model {args.model}: a model of your own runs in gaitsynth regions only; here --model "
                             f"must be one of {', '.join(names)}", literal=True)
        for flag in ("p_max", "t_min", "x_max", "l_max", "z_max", "step_max"):
            if getattr(args, flag, None) is not None:
                raise UsageError(f"--{flag.replace('_', '-')} applies to the built-in models; give a user model's "
                                 "parameters as --param NAME=VALUE", literal=True)
        try:
            cls = gs.models.model_class(args.model)
            return cls(**parse_params(given, getattr(cls, "Params", None)))
        except gs.GaitsynthError as exc:
            raise UsageError(f"--model {args.model}: {exc}", literal=True) from None
    if args.model not in names:
        raise UsageError(f"--model must be one of {', '.join(names)}"
                         + (" or path/to/file.py:Class" if user else "") + f"; got {args.model!r}")
    limits = {"p_max": args.p_max, "t_min": args.t_min, "x_max": args.x_max, "l_max": args.l_max,
              "z_max": getattr(args, "z_max", None), "step_max": getattr(args, "step_max", None)}
    for k, v in parse_params(given).items():
        if limits.get(k) is not None:
            raise UsageError(f"--param {k} repeats --{k.replace('_', '-')}")
        limits[k] = v
    return gs.models.make_model(args.model, **limits)   # a bad limit: main reports it with its flag
