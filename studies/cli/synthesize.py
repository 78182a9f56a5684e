"""``gaitsynth synthesize``: the controller derived from the regions and its metrics; with
``--target-range`` the target-speed axis (thesis Sec. 6.5): the regions per target, a controller
of (v, v_t) (a family fitted in v_t and the thesis' look-up table) and their speed tracking."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from ..plots import save_figure
from ..progress import Progress
from ..ranger_controller import LOOKUP_NODES, fig_6_3, fig_6_4
from .common import UsageError, add_executor_args, emit_json, executor_from, integer
from .design import add_controller_args, controller_from


def target_range(text: str) -> tuple[float, float]:
    """The ``--target-range LO:HI`` type: two finite numbers with LO <= HI."""
    parts = text.split(":")
    try:
        lo, hi = (float(v) for v in parts) if len(parts) == 2 else (math.nan, math.nan)
    except ValueError:
        lo = hi = math.nan
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise argparse.ArgumentTypeError(f"--target-range must be LO:HI with finite numbers LO <= HI, got {text!r}")
    return lo, hi


def add(sub: Any) -> None:
    p = sub.add_parser("synthesize", help="derive the controller from the regions and report its metrics",
                       description="Fit α to the minimum-step-time boundary of C̄_∞^x (6.7), build the "
                       "controller (6.14) and report ν_x, ν_p, the margin and the nominal TCOT.  With --target-range LO:HI "
                       "the target-speed axis (Sec. 6.5): C_1, C_2, C_∞ per target and each target's nominal gait, "
                       "the Ch. 6 controller of every target, a family u(v, v_t) fitted to them in v_t, the look-up "
                       "table of 3-5 of them, and both tracking commanded speed schedules.")
    add_controller_args(p)
    p.add_argument("--target-range", metavar="LO:HI", type=target_range,
                   help="the target-speed axis (Sec. 6.5): C_1, C_2, C_∞ of K targets from LO to HI, each "
                   "target's least-TCOT periodic gait, the controller of (v, v_t) (family and look-up table) "
                   "and their speed tracking (--resolution defaults to 41 there)")
    p.add_argument("--targets", metavar="K", type=integer("--targets", low=1, high=101),
                   help="with --target-range: the number of targets, both ends included (1..101; default 11, "
                   "1 when LO = HI)")
    p.add_argument("--n-max", type=integer("--n-max", low=2, high=200),
                   help="with --target-range: the largest n of each C_n (2..200; default 20)")
    p.add_argument("--degree", type=integer("--degree", low=0, high=5),
                   help="with --target-range: the polynomial degree of the family's parameters in v_t (0..5; "
                   "default 2, at most K - 1)")
    p.add_argument("--design", choices=("optimised", "thesis"),
                   help="with --target-range: each target's step-size slope α with the largest margin to C̄_∞^x "
                   "(optimised, the default) or fitted to its minimum-step-time boundary (thesis, eq. 6.7)")
    add_executor_args(p, "the targets of --target-range")
    p.set_defaults(handler=run, resolution=None)


def run(args: argparse.Namespace) -> int:
    import gaitsynth as gs
    if args.target_range is not None:
        return run_targets(args)
    for flag, given in (("--targets", args.targets), ("--n-max", args.n_max), ("--degree", args.degree),
                        ("--design", args.design), ("--executor", None if args.executor == "auto" else args.executor),
                        ("--workers", args.workers), ("--scheduler", args.scheduler)):
        if given is not None:
            raise UsageError(f"{flag} applies only with --target-range")
    if args.resolution is None:
        args.resolution = 401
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


def run_targets(args: argparse.Namespace) -> int:
    """``--target-range``: the (v0, v_t) plane of Ranger's regions, one C_n sequence per target."""
    import gaitsynth as gs

    if args.model != "ranger":
        raise UsageError(f"--model must be ranger with --target-range; got {args.model!r}")
    if args.controller != "thesis" or args.weights is not None:
        raise UsageError("--target-range designs the thesis controller per target: it takes neither --controller optimal "
                         "nor --weights")
    lo, hi = args.target_range
    k = args.targets if args.targets is not None else (1 if lo == hi else 11)
    try:
        targets = gs.speed.parse_target_range(f"{lo!r}:{hi!r}", k)
    except gs.GaitsynthError as exc:
        raise UsageError(f"--{exc}") from None
    if args.degree is not None and args.degree > len(targets) - 1:   # the default 2 is lowered; a given one is not
        raise UsageError(f"--degree must be <= {len(targets) - 1} (K - 1 for --targets K = {len(targets)}), "
                         f"got {args.degree}")
    try:
        with executor_from(args, len(targets)) as ex, \
                Progress("targets", len(targets), enabled=None if args.json != "-" else False) as bar:
            seqs: list[Any] = []
            res = gs.speed.target_regions(gs.ranger(), targets, n_max=args.n_max or 20, resolution=args.resolution or 41,
                                    progress=bar.update, sequences=seqs, executor=ex)
        family = gs.speed.speed_family(gs.ranger(), targets, degree=2 if args.degree is None else args.degree,
                                 resolution=args.resolution or 41, sequences=seqs, design=args.design or "optimised")
        lookup = family.lookup(min(len(targets), LOOKUP_NODES))
        tracking = {c.kind: gs.speed.speed_tracking(c, float(targets[0]), float(targets[-1])) for c in (family, lookup)}
    except gs.GaitsynthError as exc:
        raise UsageError(f"--target-range: {exc}") from None
    doc = {"model": args.model, **res.to_json(), "controller": family.to_json(), "lookup": lookup.to_json(),
           "tracking": {kind: t.to_json() for kind, t in tracking.items()}, "tracking_setup": gs.speed.TRACKING_SETUP}
    doc.pop("note", None)
    emit_json(args.json, doc)
    if args.plot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
        res.plot(ax)
        ax.set_title("Ranger: C_1, C_2, C_∞ per target speed v_t")
        save_figure(fig, Path(args.plot) / "fig-target-plane.png")
    if args.json != "-":
        print(f"Ranger, {len(targets)} targets from {targets[0]:g} to {targets[-1]:g}")
        for j, key in enumerate(res.keys):
            g, conv = res.nominal[j], int(res.converged_at[j])
            print(f"  v_t = {key}: gait x = {g.x:.4f}, p = {g.p:.4f} (TCOT {res.tcot[j]:.4f}); C_1 = {res.c1[j]}, "
                  f"C_2 = {res.c2[j]}, C_∞ = {res.c_inf[j]} "
                  + (f"(converged at n = {conv})" if conv >= 0 else "(not converged by --n-max)")
                  + f", μ(C_2)/μ(C_∞) = {res.two_step_ratio[j]:.4f}")
        print(f"  family of degree {family.degree} in v_t (fit residual max "
              f"{float(family.residual.max()):.3g}); look-up table at {len(lookup.targets)} targets")
        for kind, t in tracking.items():
            fmt = lambda a: "n/a" if a is None else f"{a:.4g}"
            print(f"  {kind}: {t.failures} of {t.runs} runs failed ({t.noise_free_failures} noise-free), "
                  f"steps to 5% median {fmt(t.steps_to_5pct_median)}, tracking error {fmt(t.tracking_error)}, "
                  f"TCOT {fmt(t.tcot)}, max jump {fmt(t.max_jump)}"
                  + (" (the whole range)" if t.max_jump_saturated else ""))
        for m in res.checks:
            print(f"WARNING: {m}")
    return 0

