"""``gaitsynth pareto``: the Pareto front of a controller family over exact objectives, checked by
brute force (the thesis controller placed on it)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gaitsynth as gs

from ..plots import save_figure
from .common import UsageError, emit_json, integer, output_dir, output_file


def add(sub: Any) -> None:
    p = sub.add_parser("pareto", help="the Pareto front of a controller family (margin, step size, ν, TCOT, ...)",
                       description="NSGA-II (pymoo) over a controller family's parameter box with the exact objectives "
                       "as the fitness; the front's hypervolume, a brute-force check of the box, and where the thesis "
                       "controller stands.")
    p.add_argument("--model", default="ranger", help="model with a nominal gait (ranger)")
    p.add_argument("--family", default="abs", help="abs (two slopes, eq. 6.10), pwl:K (K knots, 2..12) or abs+pushoff "
                   "(the push-off 6.12 free too)")
    p.add_argument("--objectives", default=",".join(gs.synthesis.DEFAULT_OBJECTIVES),
                   help=f"comma-separated, at least two of {', '.join(gs.synthesis.OBJECTIVES)}")
    p.add_argument("--method", default="nsga2", help=f"the optimiser ({', '.join(gs.synthesis.METHODS)})")
    p.add_argument("--check-samples", type=integer("--check-samples", low=0, high=200_000), default=2000,
                   help="controllers of the brute-force check (0..200000; 0: none)")
    p.add_argument("--population", type=integer("--population", low=8, high=2000), default=100,
                   help="NSGA-II population (8..2000)")
    p.add_argument("--generations", type=integer("--generations", low=1, high=2000), default=60,
                   help="NSGA-II generations (1..2000)")
    p.add_argument("--samples", type=integer("--samples", low=5, high=2001), default=61,
                   help="design samples of the velocity range (5..2001)")
    p.add_argument("--seed", type=integer("--seed", low=0, high=2**31 - 1), default=0, help="optimiser seed")
    p.add_argument("--resolution", type=integer("--resolution", low=21, high=20_001), default=401,
                   help="state samples of the regions (21..20001)")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the result as JSON")
    p.add_argument("--plot", metavar="DIR", type=output_dir("--plot"), help="write fig-pareto.png into DIR")
    p.set_defaults(handler=run)


def settings_from(args: argparse.Namespace) -> gs.synthesis.ParetoSettings:
    """The ParetoSettings of the flags (a bad value as a one-line usage error)."""
    if args.model != "ranger":
        raise UsageError(f"--model must be ranger (the model with a nominal gait); got {args.model!r}")
    if args.method not in gs.synthesis.METHODS:
        raise UsageError(f"--method must be one of {', '.join(gs.synthesis.METHODS)}; got {args.method!r}")
    rated = "guaranteed_" in args.objectives          # M/M*: the robustness limit of the model (grid engine)
    limit = gs.robust.LimitSettings(engine="grid", grid=gs.regions.GridSettings(state_points=201, control_points=(61, 41)),
                             tol=1e-3, sweep=0) if rated else None
    try:
        return gs.synthesis.ParetoSettings(family=args.family, objectives=args.objectives, method=args.method,
                                 check_samples=args.check_samples, population=args.population,
                                 generations=args.generations, seed=args.seed, limit=limit,
                                 evaluation=gs.synthesis.ObjectiveSettings(samples=args.samples))
    except gs.GaitsynthError as exc:
        flag = "--family" if "family" in str(exc) else "--objectives" if "objectives" in str(exc) else "--method"
        raise UsageError(f"{flag}: {exc}", literal=True) from None


def run(args: argparse.Namespace) -> int:
    s = settings_from(args)
    ctx = gs.design_context(resolution=args.resolution)
    front = gs.pareto_front(ctx, s)
    doc = front.document()
    emit_json(args.json, doc)
    if args.plot:
        axes = front.plot()
        save_figure(axes.ravel()[0].figure, Path(args.plot) / "fig-pareto.png")
    if args.json != "-":
        names = front.objectives
        print(f"{len(front.points)} front points of {s.family} over {', '.join(names)} "
              f"(NSGA-II, {front.solver['evaluations']} evaluations); hypervolume {front.hypervolume:.4g} "
              f"against {dict(zip(names, front.reference))}")
        for n, (lo, hi) in front.spread().items():
            print(f"  {n:>12}: {lo:.5g} .. {hi:.5g}")
        if front.check is not None:
            c = front.check
            print(f"brute force: {c.samples} controllers ({c.feasible_count} feasible); {c.dominating_front} dominate a "
                  f"front point beyond the tolerances ({c.dominating_front_plain} at all); the front dominates "
                  f"{c.dominated_by_front}")
        t = front.thesis
        where = (f"dominated by {len(front.thesis_dominated_by)} front points" if front.thesis_dominated_by
                 else "not dominated")
        print(f"thesis controller: {', '.join(f'{n} {t.objectives[n]:.5g}' for n in names)}; {where}, "
              f"ε = {front.thesis_epsilon:+.4f} of the front's range")
        for label, i in front.chosen.items():
            q = front.points[i]
            print(f"  {label:>18}: {', '.join(f'{k} {v:.4f}' for k, v in q.params.items())} -> "
                  f"{', '.join(f'{n} {q.objectives[n]:.5g}' for n in names)}")
    return 0
