"""``gaitsynth regions --terrain``: controllable regions over stepping stones (thesis Sec. 2.5.1 iii)."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

import gaitsynth as gs

from ..plots import save_figure
from ..region_report import model_params
from .common import UsageError, emit_json
from .targets import parse_target

STONE_MODELS = ("ip2d", "lip2d", "ranger")


def run_stones(args: argparse.Namespace, model: Any) -> int:
    """``--terrain``: C_n of a stepping-stone goal in the (s, v) plane (plane-regions JSON)."""
    if args.terrain is None:
        raise UsageError("--goal-stone needs --terrain (the stones, e.g. --terrain 0:0.6,0.9:1.4,1.8:inf)")
    if args.model not in STONE_MODELS:
        raise UsageError(f"--terrain applies only to --model {', '.join(STONE_MODELS)} (2D models with a step length), "
                         f"not {args.model}")
    for flag, given in (("--strict", args.strict), ("--param-axis", args.param_axis is not None),
                        ("--v-min", args.v_min is not None), ("--v-max", args.v_max is not None),
                        ("--goal", args.goal != "upright"), ("--heading", args.heading != 0.0)):
        if given:
            raise UsageError(f"{flag} does not combine with --terrain")
    if args.state_max is not None and np.isfinite(model.state_box.hi[0]):
        raise UsageError(f"--state-max applies only to models with an unbounded state range (lip2d); "
                         f"{args.model}'s is [{model.state_box.lo[0]:g}, {model.state_box.hi[0]:g}]")
    terrain: gs.stones.Terrain = args.terrain
    k = terrain.n_stones - 1 if args.goal_stone is None else args.goal_stone
    if k >= terrain.n_stones:
        raise UsageError(f"--goal-stone must be in 0..{terrain.n_stones - 1} (the terrain has {terrain.n_stones} "
                         f"stone(s), numbered from 0), got {k}")
    if args.n_max == "auto":
        raise UsageError("--n-max auto does not combine with --terrain; give 1..8")
    n_max = args.n_max or 3
    if n_max > 8:
        raise UsageError(f"--n-max with --terrain must be in 1..8 (the stone sequences grow with n), got {n_max}")
    slices = args.resolution or 21
    if slices > 201:
        raise UsageError(f"--resolution with --terrain is the number of speed slices, 3..201; got {slices}")
    target = parse_target(args.target, args.model) if args.target else None
    domain = gs.regions.make_domain(model, 3, args.state_max)
    if target is not None:
        gs.regions.check_target(model, domain, target)
    lo, hi = domain.state_lo, domain.state_hi
    speeds = lo + (hi - lo) * (np.arange(slices) + 0.5) / slices
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # failed invariants are reported below
        res = gs.stones.stepping_stones(model, terrain, k, target, n_max=n_max, speeds=speeds, state_max=args.state_max)
    doc = {"model": args.model, "params": model_params(model), **res.to_json()}
    doc["model"] = args.model
    emit_json(args.json, doc, indent=None)
    if args.plot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
        res.plot(ax)
        path = Path(args.plot) / f"fig-{args.model}-stones-goal{k}.png"
        save_figure(fig, path)
        print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(stones_summary(res, args.model))
    return 0


def stones_summary(res: gs.stones.SteppingStones, name: str) -> str:
    """A readable account of a stepping-stone run."""
    tgt = str(res.target) + ("" if res.target_given else " (the flat V_∞)")
    lines = [f"model {name} {res.model.params}", f"terrain {res.terrain} (stones 0..{res.terrain.n_stones - 1}); "
             f"goal: stone {res.goal_stone} {res.terrain.stones[res.goal_stone]} with speed in {tgt}",
             f"  s range [{res.s_range[0]:g}, {res.s_range[1]:g}], {len(res.speeds)} speed slices"]
    for n in range(1, res.n_max + 1):
        lines.append(f"  μ(C_{n}) = {res.area(n):.4f}  (speed slices with a state in C_{n}: "
                     f"{int(res.speed_projection(n).sum())} of {len(res.speeds)})")
    conv = res.converged_at
    lines.append(f"  C_n stop changing at n = {conv}" if conv is not None else f"  not converged by n_max = {res.n_max}")
    log = res.log
    lines.append(f"solver: {log.get('nlp_solves', 0)} NLP solves over {log.get('sequences', 0)} (slice, stone sequence) "
                 f"pairs, {len(res.solver_failures)} failures, {log.get('seconds', 0):.2f} s")
    if res.agreement is not None:
        a = res.agreement
        lines.append(f"grid cross-check: {a['agree']} states agree, {a['grid_only']} only the grid reaches, "
                     f"{a['nlp_only']} only the NLPs reach, {a['near_boundary']} near a boundary (skipped)")
    for m in res.check():
        lines.append(f"WARNING: {m}")
    return "\n".join(lines)
