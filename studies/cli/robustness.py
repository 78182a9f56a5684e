"""``gaitsynth robustness``: the largest tolerable noise M_v, M_x, M_p and the tolerance surface."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import gaitsynth as gs

from ..plots import save_figure
from ..progress import Progress
from .common import UsageError, emit_json, integer
from .design import add_controller_args, controller_from

MAX_STEPS = 20_000
MAX_SEEDS = 100
MAX_RUN_STEPS = 100_000
MAX_SURFACE_POINTS = 20
"""The caps of --steps, --seeds, their product and --surface-points: the defaults (10,000 x 3,
10 x 10 surface) take about a minute on two cores, the largest allowed run about four minutes."""


def add(sub: Any) -> None:
    p = sub.add_parser("robustness", help="largest tolerable noise M_v, M_x, M_p and the tolerance surface",
                       description="Closed-loop runs with worst-case noise ±m of random sign (6.15): "
                       "bisection for M_v, M_x, M_p and the surface m_p(m_v, m_x) of Fig. 6.8.  The defaults take "
                       "about a minute on two cores, the largest allowed --steps, --seeds and --surface-points about "
                       "four minutes (--resolution 20001 adds about two); --controller optimal adds about ten seconds.")
    add_controller_args(p)
    p.add_argument("--steps", type=integer("--steps", low=1, high=MAX_STEPS), default=10_000,
                   help=f"steps per run (1..{MAX_STEPS}; --steps x --seeds <= {MAX_RUN_STEPS})")
    p.add_argument("--seeds", type=integer("--seeds", low=1, high=MAX_SEEDS), default=3,
                   help=f"runs per level (1..{MAX_SEEDS})")
    p.add_argument("--surface-points", type=integer("--surface-points", low=2, high=MAX_SURFACE_POINTS), default=10,
                   help=f"(m_v, m_x) points per axis of the surface (2..{MAX_SURFACE_POINTS})")
    p.add_argument("--pushoff", choices=("clip", "fail"), default="clip",
                   help="a noisy push-off below zero: clip to 0 (a real actuator) or count as failure")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.steps * args.seeds > MAX_RUN_STEPS:
        raise UsageError(f"--steps x --seeds must be <= {MAX_RUN_STEPS}, got {args.steps} x {args.seeds}")
    ctx, ctl, _ = controller_from(args)
    s = gs.robust.RobustnessSettings(steps=args.steps, seeds=args.seeds, surface_points=args.surface_points,
                              pushoff=args.pushoff)
    with Progress("robustness", 2, enabled=None if args.json != "-" else False) as bar:
        k = iter(range(1, 3))
        res = gs.robust.robustness(ctx, ctl, s, lambda _: bar.update(next(k, 2)))
    emit_json(args.json, {"M_v": res.M_v, "M_x": res.M_x, "M_p": res.M_p, "failure_modes": res.failure_modes,
                          "surface": res.surface.tolist(), "pushoff": s.pushoff,
                          "steps": s.steps, "seeds": s.seeds})
    if args.json != "-":
        for kind in "vxp":
            print(f"M_{kind} = {getattr(res, 'M_' + kind):.4f}  (fails above by: {res.failure_modes[kind]})")
        failing = int(np.isnan(res.surface[:, 2]).sum())
        print(f"surface: {len(res.surface)} (m_v, m_x) pairs ({failing} failing even with m_p = 0: null in the JSON), "
              f"{s.steps} steps, {s.seeds} seeds, negative push-offs: {s.pushoff}")
    if args.plot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(5.5, 4.5), constrained_layout=True)
        res.plot(ax)
        save_figure(fig, Path(args.plot) / "fig-6.8.png")
    return 0
