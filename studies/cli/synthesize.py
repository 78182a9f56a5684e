"""``gaitsynth synthesize``: the controller derived from the regions and its metrics."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..plots import save_figure
from ..ranger_controller import fig_6_3, fig_6_4
from .common import emit_json
from .design import add_controller_args, controller_from


def add(sub: Any) -> None:
    p = sub.add_parser("synthesize", help="derive the controller from the regions and report its metrics",
                       description="Fit α to the minimum-step-time boundary of C̄_∞^x (6.7), build the "
                       "controller (6.14) and report ν_x, ν_p, the margin and the nominal TCOT.")
    add_controller_args(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import gaitsynth as gs
    ctx, ctl, alpha = controller_from(args)
    m = gs.controller_metrics(ctx, ctl)
    g = ctx.gait
    doc: dict[str, Any] = {"nominal": {"v": g.v, "x": g.x, "p": g.p}, "alpha": alpha, "controller": ctl.to_json(),
           "metrics": m.record(), "c_inf": ctx.c_inf.to_list()}
    emit_json(args.json, doc)
    if args.plot:
        fa, fb = fig_6_3(ctx, ctl, 101)
        for fig, name in ((fa, "fig-6.3a.png"), (fb, "fig-6.3b.png"), (fig_6_4(ctx, ctl, 101), "fig-6.4.png")):
            save_figure(fig, Path(args.plot) / name)
    if args.json != "-":
        print(f"nominal gait v* = {g.v:g}, x* = {g.x:g}, p* = {g.p:.6g}")
        print(f"controller {doc['controller']['kind']}: "
              + ", ".join(f"{k} = {v:.6g}" for k, v in doc["controller"]["params"].items()))
        print(f"nu_x max {m.nu_x_max:.4f} at {m.nu_x_max_at:.4f}; nu_p max {m.nu_p_max:.4f} at "
              f"{m.nu_p_max_at:.4f}; nu_p small {m.nu_p_small:.4f} ({m.nu_failures} of {m.samples} samples with "
              "a failing step left out)")
        print(f"margin min {m.margin_min:.4f} at {m.margin_min_at:.4f} (inside on {100 * m.inside_fraction:.1f}% "
              f"of C_∞); nominal TCOT {m.tcot_nominal:.4f}")
    return 0
