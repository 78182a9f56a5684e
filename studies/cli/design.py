"""The flags and the controller of the controller commands (synthesize, robustness, pareto)."""

from __future__ import annotations

import argparse

import gaitsynth as gs

from .common import UsageError, integer, output_dir, output_file


def add_controller_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="ranger", help="model with a nominal gait (ranger)")
    p.add_argument("--controller", default="thesis", help="thesis (eq. 6.14) or optimal (from the Pareto front)")
    p.add_argument("--weights", metavar="WM,WNU,WT",
                   help="with --controller optimal: weights of margin, ν and TCOT (>= 0, not all 0)")
    p.add_argument("--resolution", type=integer("--resolution", low=3, high=20_001), default=401,
                   help="state samples of the regions the design uses (3..20001)")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the result as JSON")
    p.add_argument("--plot", metavar="DIR", type=output_dir("--plot"), help="write figures into DIR")


def controller_from(args: argparse.Namespace) -> tuple[gs.synthesis.DesignContext, gs.synthesis.Controller, float]:
    """The design context, the chosen controller and the fitted α of eq. 6.7."""
    if args.model != "ranger":
        raise UsageError(f"--model must be ranger (the model with a nominal gait); got {args.model!r}")
    if args.controller not in ("thesis", "optimal"):
        raise UsageError(f"--controller must be thesis or optimal; got {args.controller!r}")
    weights = gs.synthesis.parse_weights(getattr(args, "weights", None))
    if getattr(args, "weights", None) is not None and args.controller != "optimal":
        raise UsageError("--weights applies only to --controller optimal")
    ctx = gs.design_context(resolution=args.resolution)
    try:
        alpha, _ = gs.synthesis.fit_step_time_slope(ctx)
    except gs.GaitsynthError as exc:
        raise UsageError(f"--resolution {args.resolution} is too coarse for the design ({exc}); "
                         "use a few dozen samples or more (default 401)") from None
    if args.controller == "thesis":
        return ctx, gs.thesis_controller(ctx, alpha), alpha
    return ctx, gs.synthesis.optimal_controller(ctx, weights).controller, alpha


