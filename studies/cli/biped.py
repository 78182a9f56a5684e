"""``gaitsynth biped``: a synthesised controller on the MuJoCo biped (optional extra [sim]): the
closed-loop walk, the biped's step map against the IP's, and its noise thresholds beside the
model's."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gaitsynth as gs

from ..plots import save_figure
from .common import UsageError, emit_json, integer, output_dir, output_file
from .export import controller_choice, resolve_controller


def add(sub: Any) -> None:
    p = sub.add_parser("biped", help="a controller on the MuJoCo biped: walk, step map, noise thresholds",
                       description="Run a controller designed on the IP proxy of Ranger on a multibody planar biped "
                       "in MuJoCo (pip install 'gaitsynth[sim]'): walk --steps steps from v*, report a fall with its "
                       "step and state; --map measures the biped's step map against the IP's; --thresholds finds "
                       "M_v, M_x, M_p on the biped and on the model by the same bisection (Sec. 6.3).  A 500-step "
                       "walk takes about 15 s, --map 3 s, --thresholds a few minutes.")
    p.add_argument("--controller", required=True, type=controller_choice, metavar="{thesis,most-robust,pareto:K}",
                   help="thesis (eq. 6.14), most-robust (largest guaranteed tolerance to --noise) or pareto:K")
    p.add_argument("--model", help="the design model (ranger)")
    p.add_argument("--steps", type=integer("--steps", low=1, high=100_000), default=500, help="steps to walk")
    p.add_argument("--map", action="store_true", help="measure the step map v1 = F(v0, x, p) against the IP's")
    p.add_argument("--map-points", type=integer("--map-points", low=2, high=21), default=5,
                   help="grid points per axis of --map (2..21)")
    p.add_argument("--thresholds", action="store_true", help="M_v, M_x, M_p of the biped and of the model")
    p.add_argument("--threshold-steps", type=integer("--threshold-steps", low=1, high=10_000), default=100,
                   help="steps per run of --thresholds, on the biped and on the model alike")
    p.add_argument("--seeds", type=integer("--seeds", low=1, high=20), default=1, help="runs per noise level")
    p.add_argument("--resolution", type=integer("--resolution", low=21, high=20_001), default=401,
                   help="state samples of the regions the design uses")
    p.add_argument("--noise", choices=("v", "x", "p"), default="v", help="with most-robust: the noise kind maximised")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the result as JSON")
    p.add_argument("--plot", metavar="DIR", type=output_dir("--plot"), help="write figures into DIR")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    B = gs.biped
    if args.controller in ("speed-family", "explicit-3d"):
        raise UsageError(f"--controller must be thesis, most-robust or pareto:K on the 2D biped; got {args.controller!r}")
    if args.map_points != 5 and not args.map:
        raise UsageError("--map-points applies only with --map")
    if (args.threshold_steps != 100 or args.seeds != 1) and not args.thresholds:
        raise UsageError("--threshold-steps and --seeds apply only with --thresholds")
    B.require_mujoco()
    controller, kw, name = resolve_controller(args)
    ctl = getattr(controller, "controller", controller)
    ctx = kw["model"]
    label = args.controller if args.controller != "most-robust" else f"most-robust ({args.noise})"
    report = B.biped_report(ctl, ctx.model, label=label, steps=args.steps,
                            map_points=(args.map_points,) * 3 if args.map else None, thresholds=args.thresholds,
                            threshold_steps=args.threshold_steps, seeds=args.seeds, design=ctx)
    doc = report.to_json()
    emit_json(args.json, doc)
    if args.plot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
        report.plot(ax)
        save_figure(fig, Path(args.plot) / "fig-biped-walk.png")
        if report.map is not None:
            fig, ax = plt.subplots(figsize=(5, 4.2), constrained_layout=True)
            report.map.plot(ax)
            save_figure(fig, Path(args.plot) / "fig-biped-map.png")
    if args.json != "-":
        r = report.run
        print(f"{label}: walked {r.steps_walked} of {args.steps} steps"
              + (f"; FELL at step {r.fall_step}: {r.fall_reason} (v0 {r.fall_state['v_seen']:.4f}, "
                 f"x {r.fall_state['x']:.4f}, p {r.fall_state['p']:.4f})" if r.fell and r.fall_state else ""))
        if report.map is not None:
            m = report.map
            print(f"step map vs the IP: max |error| {m.max_error:.4g}, RMS {m.rms_error:.4g} over {int(m.both.sum())} "
                  f"steps both took; {m.disagreements} grid points where one of them fails")
        if report.thresholds is not None and report.model_thresholds is not None:
            for k in "vxp":
                print(f"M_{k}: biped {report.thresholds[k]:.4f}, model {report.model_thresholds[k]:.4f} "
                      f"({args.threshold_steps} steps x {args.seeds} seed(s))")
        print(f"{report.seconds:.1f} s")
    return 0
