"""``gaitsynth step``: evaluate steps of a model, one from flags or many from a CSV file."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numpy as np

from .common import (
    UsageError,
    number,
    output_file,
)
from .model_args import add_model_args, model_from
from .steps_io import iter_step_records, read_steps_csv, table_lines, write_steps_json

FLAGS = ("v0", "gamma0", "r", "x", "z", "s", "p", "t")
"""Every state and control flag of the models (each model takes its own subset)."""
OPTIONAL = {"gamma0": 0.0}
"""Flags with a default: an upright midstance of the 3D IP."""


def add(sub: Any) -> None:
    p = sub.add_parser("step", help="evaluate steps of a model (one from flags, or many from CSV)",
                       description="Evaluate midstance-to-midstance steps.  IP and Ranger take v0,x,p; the LIP "
                       "v0,x,t; the 3D IP gamma0,v0,x,z,p; lip-capture r,s,t.  A state or control outside its box is a failed step "
                       "with its reason, not an error.")
    add_model_args(p)
    p.add_argument("--v0", type=number("--v0", allow_inf=False), help="midstance velocity")
    p.add_argument("--x", type=number("--x", allow_inf=False), help="step size (3D IP: step length)")
    p.add_argument("--p", type=number("--p", allow_inf=False), help="push-off impulse (IP, Ranger, 3D IP)")
    p.add_argument("--t", type=number("--t", allow_inf=False), help="step time (LIP), stance time (lip-capture)")
    p.add_argument("--r", type=number("--r", allow_inf=False), help="capture point relative to the stance foot "
                   "(lip-capture)")
    p.add_argument("--s", type=number("--s", allow_inf=False), help="step length (lip-capture)")
    p.add_argument("--gamma0", type=number("--gamma0", allow_inf=False), help="midstance lean (3D IP; default 0)")
    p.add_argument("--z", type=number("--z", allow_inf=False), help="step width (3D IP)")
    p.add_argument("--input", metavar="FILE.csv", help="CSV (UTF-8, a BOM allowed; - for stdin) whose header names "
                   "the model's columns (v0,x,p for the IP, v0,x,t for the LIP, v0,gamma0,x,z,p for the 3D IP, r,s,t "
                   "for lip-capture; any order); every field a finite number")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the steps as JSON to FILE or stdout")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    model = model_from(args)
    columns = model.state_names + model.control_names
    given = {f: getattr(args, f) for f in FLAGS if getattr(args, f) is not None}
    foreign = [f for f in given if f not in columns]
    if foreign:
        raise UsageError(f"--{foreign[0]} does not apply to model {args.model} (it takes {','.join(columns)})")
    if args.input is not None:
        if given:
            raise UsageError(f"give either --input FILE.csv or --{'/--'.join(columns)}, not both")
        table = read_steps_csv(args.input, columns)
    else:
        missing = [f"--{c}" for c in columns if c not in given and c not in OPTIONAL]
        if missing:
            raise UsageError(f"missing {', '.join(missing)} (or give --input FILE.csv with columns {','.join(columns)})")
        table = np.array([[given.get(c, OPTIONAL.get(c)) for c in columns]], dtype=float)
    records = iter_step_records(model, table)
    if not args.json:
        for line in table_lines(records):
            print(line)
        return 0
    n, n_ok = write_steps_json(args.json, {"model": args.model, "params": dataclasses.asdict(model.params)}, records)
    if args.json != "-":
        print(f"{n} step(s), {n_ok} successful, written to {args.json}")
    return 0
