"""``gaitsynth regions``: C_n, C̄_n, V_n, V̄_n (and Ĉ_n) of a 2D model, or C_n of the 3D IP in the
(γ0, v0) plane (:mod:`.regions_plane`), or over stepping stones (:mod:`.regions_stones`): a
terminal summary, JSON and figures (:mod:`gaitsynth.studies.region_report`)."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

import gaitsynth as gs

from ..plots import save_figure
from ..progress import Progress
from ..region_report import RegionsRun, model_params, regions_figures, regions_json, regions_summary
from .budget import check_budget, regions_estimate
from .common import (
    UsageError,
    check_compiled,
    emit_json,
    integer,
    number,
    output_dir,
    output_file,
)
from .model_args import add_model_args, is_user_model, model_from
from .regions_plane import run_plane
from .regions_stones import run_stones
from .targets import outside_viable, parse_target


def add(sub: Any) -> None:
    p = sub.add_parser("regions", help="controllable, viable and extended regions for n = 1..inf",
                       description="Compute C_n, C̄_n (per control), V_n, V̄_n and optionally the strict Ĉ_n by "
                       "the parametric boundary NLPs (thesis Sec. 2.7).  Defaults: the thesis' example target "
                       "(0.3; Ranger 0.19), n_max auto (on until C_n and V_n have converged), 1001 state samples.")
    add_model_args(p)
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="a parameter of the model (repeat; a user model's parameters, or a built-in model's limits)")
    p.add_argument("--target", action="append", metavar="V|LO:HI",
                   help="target velocity or interval (repeat for a union)")
    p.add_argument("--n-max", type=n_max_arg,
                   help=f"largest n: 1..{gs.regions.AUTO_N_MAX}, or 'auto' (the default for the 2D models: on until C_n and V_n "
                   f"have converged, at most {gs.regions.AUTO_N_MAX} steps (fewer above 2000 samples) and {gs.regions.AUTO_SOLVE_BUDGET:,} NLP "
                   "solves); 3D IP 1..8, default 4; --terrain 1..8, default 3")
    p.add_argument("--resolution", type=integer("--resolution", low=3, high=100_001),
                   help="state samples (3..100001; default 1001; 3D IP: samples per axis 3..101, default 13)")
    p.add_argument("--force", action="store_true",
                   help="run a request whose estimated work (over an hour) or memory (over 2 GB) is refused otherwise")
    p.add_argument("--state-max", type=number("--state-max", low=0, strict=True, high=gs.regions.MAX_STATE_RANGE),
                   help=f"end of the computed velocity range for the LIP (default 2, at most {gs.regions.MAX_STATE_RANGE:g})")
    p.add_argument("--v-min", type=number("--v-min", allow_inf=False),
                   help="speed bound: every midstance state >= V_MIN, the initial one included (2D models)")
    p.add_argument("--v-max", type=number("--v-max", allow_inf=False),
                   help="speed bound: every midstance state <= V_MAX, the initial one included (2D models)")
    p.add_argument("--param-axis", metavar="NAME:LO:HI:K",
                   help="a model parameter as an extra state axis (Sec. 2.6.4): V_∞ and C_∞ at K values of NAME "
                   "(e.g. slope:-0.1:0.1:41 for ip2d/ranger; each value costs one region computation, ~10-30 s at "
                   "the default 41 samples)")
    p.add_argument("--strict", action="store_true", help="also compute the strict regions Ĉ_n")
    p.add_argument("--goal", choices=("upright", "still", "heading"), default="upright",
                   help="3D IP goal: upright at the target speed (any heading), stand still, or upright at the "
                   "target speed and --heading")
    p.add_argument("--heading", type=number("--heading", allow_inf=False), default=0.0,
                   help="3D IP goal heading relative to the initial one, |φ_t| <= π (goal heading)")
    p.add_argument("--min-step-time", type=number("--min-step-time", low=0, high=4.99),
                   help="3D IP: the NLPs' shortest step time t_c (default 0.1, a guard against the singular "
                   "foot swap; 0 switches it off)")
    p.add_argument("--max-stance-time", type=number("--max-stance-time", low=0, strict=True),
                   help="3D IP: the NLPs' longest stance phase (default 8, where their fixed-step RK4 stays "
                   "accurate; inf switches it off)")
    p.add_argument("--compiled", action=argparse.BooleanOptionalAction, default=None,
                   help="3D IP: the grid's NLPs as C code (built once, cached; the same grid): default the one-step "
                   "NLPs where a C compiler is found (faster); --compiled every horizon (longer builds); "
                   "--no-compiled: interpreted")
    p.add_argument("--cold-guesses", type=integer("--cold-guesses", low=1, high=len(gs.mpc.GUESS_GAITS)),
                   help=f"3D IP: cold guess gaits a grid state tries per horizon after the neighbour's plan "
                   f"(1..{len(gs.mpc.GUESS_GAITS)}, default all; fewer is faster where most states lie outside)")
    p.add_argument("--mirror", action=argparse.BooleanOptionalAction, default=None,
                   help="3D IP: of two lean rows ±γ0 of a mirror-symmetric goal (upright, still, heading 0) solve the "
                   "first and read the second as its mirror image (the model is symmetric; the same grid, half the "
                   "solves; the default); --no-mirror solves every row")
    p.add_argument("--terrain", metavar="LO:HI,...", type=terrain_arg,
                   help="stepping stones (2D models): allowed foothold intervals, sorted and disjoint, numbered from 0, "
                   "e.g. 0:0.6,0.9:1.4,1.8:inf; the regions are then C_n in the (stance foot s, speed v) plane by "
                   "boundary NLPs per stone sequence (--resolution: speed slices, default 21; --n-max default 3)")
    p.add_argument("--goal-stone", type=integer("--goal-stone", low=0, high=gs.stones.MAX_STONES - 1),
                   help="with --terrain: the stone to reach, 0-based (default the last: cross the terrain); the speed "
                   "there in --target, or without --target in the flat model's V_∞")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the regions as JSON")
    p.add_argument("--plot", metavar="DIR", type=output_dir("--plot"), help="write figures (PNG) into DIR")
    p.set_defaults(handler=run)


def n_max_arg(text: str) -> int | str:
    """The ``--n-max`` type: ``auto`` or an integer 1..AUTO_N_MAX."""
    return "auto" if text == "auto" else integer("--n-max", low=1, high=gs.regions.AUTO_N_MAX)(text)


def terrain_arg(text: str) -> gs.stones.Terrain:
    """The ``--terrain`` type: stones ``LO:HI`` separated by commas."""
    try:
        return gs.stones.Terrain.parse(text)
    except gs.GaitsynthError as exc:
        raise argparse.ArgumentTypeError("--" + " ".join(str(exc).splitlines())) from None


def run(args: argparse.Namespace) -> int:
    model = model_from(args, user=True)
    args.label = model.name if is_user_model(args.model) else args.model    # the JSON's "model", file names
    for flag, given, what in (
            ("--min-step-time", args.min_step_time is not None, "a safeguard of its multi-step NLPs"),
            ("--max-stance-time", args.max_stance_time is not None, "a safeguard of its multi-step NLPs"),
            ("--compiled" if args.compiled else "--no-compiled", args.compiled is not None,
             "its grid's multi-step NLPs"),
            ("--cold-guesses", args.cold_guesses is not None, "the cold starts of its grid's NLPs"),
            ("--mirror" if args.mirror else "--no-mirror", args.mirror is not None, "the lean rows of its grid")):
        if given and args.model != "ip3d":
            raise UsageError(f"{flag} applies only to --model ip3d ({what})")
        if given and args.terrain is not None:
            raise UsageError(f"{flag} does not combine with --terrain (it sets --model ip3d's (γ0, v0) grid)")
    check_compiled(args.compiled)
    if args.terrain is not None or args.goal_stone is not None:
        return run_stones(args, model)
    if args.model == "ip3d":
        for flag, given in (("--state-max", args.state_max is not None), ("--strict", args.strict),
                            ("--v-min", args.v_min is not None), ("--v-max", args.v_max is not None),
                            ("--param-axis", args.param_axis is not None)):
            if given:
                raise UsageError(f"{flag} does not apply to --model ip3d (its regions are grids in the (γ0, v0) plane)")
        return run_plane(args, model)
    if args.state_max is not None and np.isfinite(model.state_box.hi[0]):
        raise UsageError(f"--state-max applies only to models with an unbounded state range (lip2d); "
                         f"{args.label}'s is [{model.state_box.lo[0]:g}, {model.state_box.hi[0]:g}]")
    if args.goal != "upright" or args.heading != 0.0:
        raise UsageError("--goal and --heading apply only to --model ip3d")
    if args.v_min is not None or args.v_max is not None:
        model = gs.models.Bounded(model, args.v_min, args.v_max)
    target = parse_target(args.target, args.label, model)
    if args.param_axis:
        return run_parameter_axis(args, model, target)
    kw = {"n_max": args.n_max or "auto", "resolution": args.resolution or 1001, "state_max": args.state_max}
    steps = gs.regions.auto_steps(kw["resolution"]) if kw["n_max"] == "auto" else kw["n_max"]
    check_budget(regions_estimate(args.model, kw["resolution"], steps, 3 if args.strict else 2), args.force)
    show = None if args.json != "-" else False
    gs.regions.check_target(model, gs.regions.make_domain(model, kw["resolution"], kw["state_max"]), target)   # before any work
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # failed invariants are reported below
        with Progress("viable", steps, enabled=show) as bar:
            v = gs.viable(model, progress=bar.update, **kw)
        outside_viable(target, v, args.label)
        with Progress("controllable", steps, enabled=show) as bar:
            c = gs.controllable(model, target, progress=bar.update, **kw)
        s = None
        if args.strict:
            with Progress("strict", steps, enabled=show) as bar:
                s = gs.strict(model, target, progress=bar.update, **kw)
    res = RegionsRun(args.label, model, target, c, v, s)
    emit_json(args.json, regions_json(res), indent=None)
    if args.plot:
        for path in regions_figures(res, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(regions_summary(res))
    return 0


def run_parameter_axis(args: argparse.Namespace, model: Any, target: gs.regions.IntervalSet) -> int:
    """``--param-axis``: V_∞ and C_∞ over (state, parameter), per value of the parameter."""
    if args.strict or args.state_max is not None:
        raise UsageError("--param-axis takes neither --strict nor --state-max")
    try:
        name, values = gs.regions.parse_axis(args.param_axis)
        base = model.base if isinstance(model, gs.models.Bounded) else model
        if isinstance(model, gs.models.Bounded):
            raise UsageError("--param-axis does not combine with --v-min/--v-max")
        with Progress(f"{name} axis", len(values), enabled=None if args.json != "-" else False) as bar:
            res = gs.regions.parameter_regions(base, name, values, target, n_max=args.n_max or "auto",
                                       resolution=args.resolution or 41, progress=bar.update)
    except gs.GaitsynthError as exc:
        raise UsageError(str(exc).replace("param-axis", "--param-axis"), literal=True) from None
    doc = {"model": args.label, "params": model_params(model), "target": target.to_list(), **res.to_json()}
    emit_json(args.json, doc, indent=None)
    if args.plot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
        res.plot(ax)
        ax.set_title(f"{args.label}: V_∞ (light) and C_∞ (dark) over {name}")
        path = Path(args.plot) / f"fig-{args.label}-{name}-axis.png"
        save_figure(fig, path)
        print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(f"model {args.label}, target {target}, {name} from {values[0]:g} to {values[-1]:g} ({len(values)} values)")
        for k, g in enumerate(res.values):
            c = res.controllable[k] if res.controllable is not None else None
            inf = "∞" if res.converged[k] else "n (last; not converged)"
            print(f"  {name} = {g:+.4g}: V_{inf} = {res.viable[k]}, C_{inf} = {c}"
                  + ("  (target held)" if res.holds_target[k] else ""))
        print(f"fatal ({name} with V_∞ = ∅): {', '.join(f'{g:g}' for g in res.values[res.fatal]) or 'none'}; "
              f"target held on {int(res.holds_target.sum())} of {len(res.values)}")
        if not res.converged.all():
            print(f"WARNING: {int((~res.converged).sum())} value(s) of {name} did not converge: their sets are the last "
                  "computed ones (JSON 'converged': false), not V_∞ and C_∞")
        for m in res.checks:
            print(f"WARNING: {m}")
    return 0
