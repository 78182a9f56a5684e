"""``gaitsynth pareto``: optimised step-size controllers, the margin / ν / TCOT front."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gaitsynth as gs

from ..plots import save_figure
from ..ranger_controller import pareto_figure
from .common import UsageError, emit_json, integer
from .design import add_controller_args, controller_from


def add(sub: Any) -> None:
    p = sub.add_parser("pareto", help="optimised step-size controllers: the margin / ν / TCOT front",
                       description="ε-constraint LPs (cvxpy + Clarabel) over two-slope absolute-value "
                       "step-size controllers; every point and the thesis controller evaluated alike.")
    add_controller_args(p)
    p.add_argument("--steps", type=integer("--steps", low=1, high=20_000), default=4000,
                   help="steps per threshold run (1..20000; the default front takes a few minutes, the cost grows "
                   "linearly with it)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.controller != "thesis" or args.weights is not None:
        raise UsageError("--controller and --weights do not apply to pareto (it computes the whole front; "
                         "pick a point with synthesize or robustness --controller optimal --weights)")
    ctx, _, _ = controller_from(args)
    front = gs.pareto_front(ctx, gs.ParetoSettings(steps=args.steps))
    doc = front.document()
    emit_json(args.json, doc)
    if args.plot:
        save_figure(pareto_figure(doc), Path(args.plot) / "fig-pareto.png")
    if args.json != "-":
        t = doc["thesis"]
        print(f"{'':>8} {'alpha_L':>8} {'alpha_R':>8} {'margin':>8} {'nu_max':>8} {'TCOT':>7} {'M_v':>7} {'M_x':>7} {'M_p':>7}")
        for q in [*doc["front"], {**t, "eps": "thesis"}]:
            pr = q["params"]
            eps = q["eps"] if isinstance(q["eps"], str) else ("-" if q["eps"] is None else f"{q['eps']:.3g}")
            print(f"{eps:>8} {pr['alpha_left']:8.4f} {pr['alpha_right']:8.4f} {q['margin_min']:8.4f} "
                  f"{q['nu_max']:8.4f} {q['tcot']:7.4f} {q['M_v']:7.4f} {q['M_x']:7.4f} {q['M_p']:7.4f}")
        print(f"{len(doc['at_least_as_good_as_thesis'])} optimised controller(s) at least as good as the thesis "
              "controller in worst-case margin and ν at equal nominal TCOT")
    return 0
