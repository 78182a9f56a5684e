"""``gaitsynth robust-kernel``: the robust viability kernel K(m), the robustness limit M* of one
noise kind, and the thesis controller's guaranteed and simulated tolerances against it."""

from __future__ import annotations

import argparse
import math
from typing import Any

import gaitsynth as gs

from ..progress import Progress
from .common import (
    UsageError,
    emit_json,
    integer,
    number,
    output_file,
)
from .model_args import add_model_args, model_from


def add(sub: Any) -> None:
    p = sub.add_parser("robust-kernel", help="robust viability kernel K(m) and the robustness limit M*",
                       description="The largest noise of one kind (eq. 6.15) that any controller of the model "
                       "survives (M*: K(m) non-empty; M*_nominal: K(m) holds the nominal gait), the kernel at "
                       "--m (default M*/2), and the thesis controller's guaranteed tolerance (closed-loop robust "
                       "invariant set) and random-sign simulated tolerance, with their ratios to M*, and the same for "
                       "the most robust controller of the thesis family (tuned for the guaranteed tolerance).")
    add_model_args(p)
    p.add_argument("--noise", required=True, choices=("v", "x", "p"), help="the noise kind: v, x or p")
    p.add_argument("--pushoff", choices=("clip", "fail"), default="clip",
                   help="a noisy push-off below zero: clipped to 0 or a failure")
    p.add_argument("--m", type=number("--m", low=0, allow_inf=False),
                   help="noise bound of the reported kernel (default M*/2)")
    p.add_argument("--engine", choices=("nlp", "grid"), default="nlp",
                   help="boundary NLPs (exact ends; M*_v in about a minute, M*_x and M*_p in about 20) or the "
                        "brute-force grid (401 states; minutes, the noise resolved to one node spacing)")
    p.add_argument("--resolution", type=integer("--resolution", low=3, high=401), default=21,
                   help="state samples of the NLP engine's bands (3..401; each kernel's cost grows with it)")
    p.add_argument("--tol", type=number("--tol", low=1e-8, allow_inf=False, high=0.1), default=1e-4,
                   help="width of the limit's bracket (1e-8..0.1)")
    p.add_argument("--sim-steps", type=integer("--sim-steps", low=1, high=1_000_000), default=10_000,
                   help="steps per random-sign run of the simulated tolerance (1..1e6)")
    p.add_argument("--design-resolution", type=integer("--design-resolution", low=3, high=20_001), default=401,
                   help="state samples of the regions the thesis controller is designed in (3..20001)")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the result as JSON")
    p.add_argument("--plot", metavar="FILE", type=output_file("--plot", stdout=False), help="write the figure K(m) against m (PNG)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    model = model_from(args)
    if not isinstance(model, gs.models.StepModel) or len(model.state_names) != 1:
        raise UsageError(f"--model {args.model}: the robust kernel needs a model with a one-dimensional state")
    if args.noise != "v" and args.noise not in model.control_names:
        raise UsageError(f"--noise {args.noise}: {model.name} has the controls {', '.join(model.control_names)}")
    if args.m is not None:       # refused before any work (a bound wider than its box)
        try:
            gs.Noise.of(args.noise, args.m).check(model)
        except gs.GaitsynthError as exc:
            raise UsageError(f"--m: {exc}") from None
    ctx = gs.design_context(model, resolution=args.design_resolution) if isinstance(model, gs.IP2D) else None
    nominal = None if ctx is None else ctx.gait.v
    skipped = None if ctx is not None else f"{args.model} has no thesis controller (no nominal gait)"
    ctl = None
    if ctx is not None:
        try:   # before any kernel: the design needs the step-time boundary (eq. 6.7)
            ctl = gs.thesis_controller(ctx)
        except gs.GaitsynthError as exc:
            skipped = f"no thesis controller for these limits ({exc}; it needs --t-min > 0)"
    settings = gs.robust.LimitSettings(engine=args.engine, resolution=args.resolution, tol=args.tol)
    quiet = args.json == "-"
    # about: the bracket's doublings, two bisections to --tol, the sweep (one bar step per kernel)
    expected = 4 + 2 * math.ceil(math.log2(0.5 / args.tol)) + settings.sweep
    with Progress(f"kernels K(m_{args.noise})", expected, enabled=None if not quiet else False) as bar:
        done = iter(range(1, 10_000))
        limit = gs.robust.robustness_limit(model, args.noise, nominal=nominal, pushoff=args.pushoff, settings=settings,
                                    progress=lambda _: bar.update(min(next(done), expected)))
        bar.update(expected)
    m = limit.M_star / 2 if args.m is None else args.m
    kernel = gs.viable(model, noise=gs.Noise.of(args.noise, m, pushoff=args.pushoff), engine=args.engine,
                       resolution=args.resolution, controls=model.control_names[:1])
    controllers = []
    if ctx is not None and nominal is not None and ctl is not None:
        try:
            g = gs.robust.guaranteed_tolerance(model, ctl, args.noise, nominal, pushoff=args.pushoff)
            best = gs.robust.most_robust_controller(ctx, args.noise, pushoff=args.pushoff)
        except gs.GaitsynthError as exc:   # M* stands on its own; say why the controllers are missing
            skipped = f"the controllers' tolerances are not defined here: {exc}"
        else:
            for name, c, tol in (("thesis", ctl, g), ("most_robust", best.controller, best.guaranteed)):
                sim = gs.robust.simulated_threshold(ctx, c, args.noise, steps=args.sim_steps,
                                             pushoff=args.pushoff)
                controllers.append({"name": name, "params": c.to_json()["params"], "guaranteed": tol.m,
                                    "simulated": sim, "ratio": _ratio(tol.m, limit.M_star),
                                    "ratio_nominal": _ratio(tol.m, limit.M_star_nominal),
                                    "simulated_ratio": _ratio(sim, limit.M_star),
                                    "invariant": tol.invariant.intervals.tolist()})
    doc = {"model": args.model, "noise": args.noise, "pushoff": args.pushoff,
           "M_star": limit.M_star, "M_star_bracket": list(limit.bracket),
           "M_star_nominal": limit.M_star_nominal, "nominal": nominal,
           "m": m, "kernel": kernel.last.intervals.tolist(), "kernel_converged": kernel.limit.known,
           "controllers": controllers, "controllers_skipped": skipped,
           "solver": {"limit": {**limit.log, "evaluations": len(limit.evaluations), "undecided": limit.undecided},
                      "kernel": {k: kernel.log.get(k) for k in ("nlp_solves", "failures", "infeasible", "seconds")}}}
    emit_json(args.json, doc)
    if args.plot:
        from ..plots import save_figure
        save_figure(limit.plot().figure, args.plot)
    if not quiet:
        print(f"M*_{args.noise} = {limit.M_star:.5f} (bracket {limit.bracket[0]:.5f}..{limit.bracket[1]:.5f}; "
              f"{len(limit.evaluations)} kernels, {limit.undecided} undecided)")
        if limit.M_star_nominal is not None:
            print(f"M*_{args.noise} keeping the nominal gait {nominal:g}: {limit.M_star_nominal:.5f}")
        print(f"K(m_{args.noise} = {m:.5g}) = {kernel.infinity}" if kernel.limit.known
              else f"K(m_{args.noise} = {m:.5g}) not reached by n_max = {kernel.n}: K_{kernel.n} = {kernel.last} contains it")
        if skipped:
            print(f"controllers: none ({skipped})")
        for row in controllers:
            print(f"{row['name']} controller: guaranteed {row['guaranteed']:.5f} ({row['ratio']:.1%} of M*), "
                  f"simulated {row['simulated']:.5f} ({row['simulated_ratio']:.1%} of M*)")
    return 0


def _ratio(m: float, limit: float | None) -> float | None:
    return None if limit is None or not limit > 0 or not math.isfinite(limit) else m / limit
