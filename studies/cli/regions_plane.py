"""``gaitsynth regions --model ip3d``: C_n of the 3D IP in the (γ0, v0) plane (thesis Sec. 5.3)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

import gaitsynth as gs

from ..plots import save_figure
from ..progress import Progress
from .budget import check_budget, plane_estimate
from .common import UsageError, emit_json


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def run_plane(args: argparse.Namespace, model: Any) -> int:
    """The 3D IP: C_n in the (γ0, v0) plane by the grid method."""
    if args.target and len(args.target) > 1 or (args.target and ":" in args.target[0]):
        raise UsageError("--target for ip3d is one speed 0 <= V <= 0.9 (the goal's v_t)")
    try:
        speed = float(args.target[0]) if args.target else 0.3
    except ValueError:
        raise UsageError(f"--target must be a number, got {args.target[0]!r}") from None
    if args.heading != 0.0 and args.goal != "heading":
        raise UsageError(f"--heading applies only to --goal heading (got --goal {args.goal})")
    if args.goal == "still":
        if args.target:
            raise UsageError("--target does not apply to --goal still (the goal is speed 0)")
        speed = 0.0
    goal = gs.mpc.Goal(args.goal, speed, args.heading)
    res = args.resolution or 13
    if res > 101:
        raise UsageError(f"--resolution for ip3d is the lean and speed samples per axis, 3..101; got {res}")
    if args.n_max == "auto":
        raise UsageError("--n-max auto applies to the 2D models; for --model ip3d give 1..8")
    n_max = args.n_max or 4
    if n_max > 8:
        raise UsageError(f"--n-max for ip3d must be in 1..8 (one NLP per step count and state), got {n_max}")
    defaults = gs.mpc.StepTimeBounds()
    bounds = gs.mpc.StepTimeBounds(
        min_step_time=defaults.min_step_time if args.min_step_time is None else args.min_step_time,
        max_stance_time=defaults.max_stance_time if args.max_stance_time is None else args.max_stance_time)
    if not model.params.t_min < bounds.max_stance_time:
        raise UsageError(f"--t-min must be < {bounds.max_stance_time:g} (the longest stance phase the 3D NLPs "
                         f"consider, --max-stance-time), got {model.params.t_min:g}")
    check_budget(plane_estimate(res, n_max), args.force)
    gammas = -0.6 + (np.arange(res) + 0.5) * 1.2 / res
    speeds = (np.arange(res) + 0.5) / res
    mirror = args.mirror is not False
    cold_guesses = args.cold_guesses or len(gs.mpc.GUESS_GAITS)
    rows = len(gs.mpc.solved_rows(model, goal, gammas, mirror))
    with Progress("ip3d regions", rows, enabled=None if args.json != "-" else False) as bar:
        k = iter(range(1, rows + 1))
        grid = gs.plane_regions(model, goal, n_max=n_max, gammas=gammas, speeds=speeds,
                                progress=lambda _: bar.update(next(k, rows)), bounds=bounds, compiled=args.compiled,
                                mirror=mirror, cold_guesses=cold_guesses)
    assert isinstance(grid, gs.mpc.PlaneGrid)
    # converged_at: the smallest m with C_m = C_{m+1} (as for the 2D models)
    n_conv = next((n - 1 for n in range(2, n_max + 1) if np.array_equal(grid.mask(n), grid.mask(n - 1))), None)
    doc = {"model": "ip3d", "params": dataclasses.asdict(model.params),
           "goal": {"kind": goal.kind, "speed": goal.speed, "heading": goal.heading},
           "nlp_bounds": {"min_step_time": bounds.min_step_time,
                          "max_stance_time": _finite_or_none(bounds.max_stance_time)},
           "cold_guesses": cold_guesses,
           "target": [[goal.speed, goal.speed]], "state_names": list(model.state_names), **grid.to_json(),
           "controllable": {str(n): grid.mask(n).tolist() for n in range(1, n_max + 1)}, "converged_at": n_conv}
    emit_json(args.json, doc, indent=None)
    if args.plot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(5, 4), constrained_layout=True)
        grid.plot(ax)
        ax.legend(fontsize=7)
        path = Path(args.plot) / f"fig-ip3d-{goal.kind}-Cn.png"
        save_figure(fig, path)
        print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(f"3D IP, goal {goal.label()}: " + ", ".join(f"μ(C_{n}) = {grid.area(n):.4f}" for n in range(1, n_max + 1))
              + " (inner bounds)")
        print(f"  {grid.undecided} grid state(s) in V_0 without a plan within {n_max} steps: undecided (the NLPs are "
              f"local; none is proved outside), {grid.unresolved} of them after a solver failure")
    return 0
