"""``gaitsynth export``: a synthesised controller as JSON (``gs.load`` reads it back) or as a
dependency-free C99 header and source for a robot's control loop."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gaitsynth as gs

from .common import UsageError, integer, output_dir

CONTROLLERS = ("thesis", "pareto:K", "speed-family", "explicit-3d", "most-robust")


def controller_choice(text: str) -> str:
    """The ``--controller`` type: one of :data:`CONTROLLERS` (``pareto:K`` with an integer K >= 0)."""
    if text in CONTROLLERS and text != "pareto:K":
        return text
    head, _, k = text.partition(":")
    if head == "pareto" and k.isdigit():
        return text
    raise argparse.ArgumentTypeError(f"--controller must be one of thesis, pareto:K (K = 0, 1, ... along the front), "
                                     f"speed-family, explicit-3d, most-robust; got {text!r}")


def add(sub: Any) -> None:
    p = sub.add_parser("export", help="write a controller as JSON or as C99 for a robot's control loop",
                       description="Synthesise a controller and write it as a JSON document (family, parameters, "
                       "design domain, units, model and limits, gaitsynth version, content hash; gs.load reads it "
                       "back) or as a C99 header and source (no allocation, libm only fabs/fmin/fmax; an input "
                       "outside the design domain is clamped, a non-finite one replaced by a fallback, each with a "
                       "status bit).  thesis and speed-family take seconds, pareto:K, explicit-3d and "
                       "most-robust tens of seconds.")
    p.add_argument("--controller", required=True, type=controller_choice, metavar="{" + ",".join(CONTROLLERS) + "}",
                   help="thesis (eq. 6.14), pareto:K (the K-th point of the margin/ν/TCOT front, from 0), "
                   "speed-family (u(v0, v_t) over the targets 0.1..0.3, Sec. 6.5), explicit-3d (the 3D IP table "
                   "controller, goal speed 0.3), most-robust "
                   "(the largest guaranteed tolerance to --noise)")
    p.add_argument("--model", help="the model designed for: ranger (default; the 2D controllers) or ip3d "
                   "(explicit-3d, the default there)")
    p.add_argument("--format", choices=("json", "c"), default="json", help="JSON document or C99 header + source")
    p.add_argument("--out", required=True, metavar="DIR", type=output_dir("--out"), help="folder to write into")
    p.add_argument("--name", help="base name of the files and C header guard (a C identifier; default by controller)")
    p.add_argument("--resolution", type=integer("--resolution", low=21, high=20_001), default=401,
                   help="state samples of the regions the 2D designs use (21..20001)")
    p.add_argument("--noise", choices=("v", "x", "p"), default="v", help="with most-robust: the noise kind maximised")
    p.add_argument("--check", action="store_true",
                   help="with --format c: compile the C with the system compiler and compare it with the Python "
                   "controller on >= 10,000 inputs (the domain's edges, NaN and infinities included)")
    p.set_defaults(handler=run)


def resolve_controller(args: argparse.Namespace) -> tuple[Any, dict[str, Any], str]:
    """The controller of ``--controller`` (with ``--model``, ``--resolution``, ``--noise``), the
    keywords of :func:`gs.synthesis.describe` (the design context as ``model`` for the 2D ones) and a default
    base name."""
    kind = args.controller
    model = args.model or ("ip3d" if kind == "explicit-3d" else "ranger")
    if kind == "explicit-3d":
        if model != "ip3d":
            raise UsageError(f"--model must be ip3d with --controller explicit-3d; got {model!r}")
        ip3d = gs.IP3D()
        return gs.mpc.explicit_controller(ip3d, 0.3), {"model": ip3d}, "gs_explicit_3d"
    if model != "ranger":
        raise UsageError(f"--model must be ranger with --controller {kind} (the model with a nominal gait); got {model!r}")
    if args.noise != "v" and kind != "most-robust":
        raise UsageError("--noise applies only to --controller most-robust")
    if kind == "speed-family":
        return gs.speed.speed_family(gs.ranger(), [0.1, 0.15, 0.2, 0.25, 0.3]), {}, "gs_speed_family"
    ctx = gs.design_context(resolution=args.resolution)
    if kind == "thesis":
        return gs.thesis_controller(ctx), {"model": ctx}, "gs_thesis"
    if kind == "most-robust":
        return gs.robust.most_robust_controller(ctx, args.noise), {"model": ctx}, f"gs_most_robust_{args.noise}"
    k = int(kind.partition(":")[2])
    front = gs.pareto_front(ctx, gs.synthesis.ParetoSettings(check_samples=0))
    if k >= len(front.front):
        raise UsageError(f"--controller pareto:K needs K in 0..{len(front.front) - 1} (the front has "
                         f"{len(front.front)} points), got {k}")
    return front.front[k], {"model": ctx, "domain": [front.design_range]}, f"gs_pareto_{k}"


def run(args: argparse.Namespace) -> int:
    if args.name is not None and not args.name.isidentifier():
        raise UsageError(f"--name must be a C identifier (letters, digits, _), got {args.name!r}")
    if args.check and args.format != "c":
        raise UsageError("--check applies only with --format c")
    if args.check:
        if gs.cache.find_compiler() is None:
            raise UsageError("--check needs a C compiler ($CC, cc or gcc) and none was found")
    controller, kw, default = resolve_controller(args)
    e = gs.synthesis.describe(controller, name=args.name or default, **kw)
    for path in gs.export(e, Path(args.out) / e.name, format=args.format):
        print(path)
    if args.check:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="gaitsynth-check-") as tmp:
            res = gs.synthesis.check_c(e, tmp)
        errors = ", ".join(f"{k} {v:.3g}" for k, v in res["max_error"].items())
        print(f"C vs Python on {res['inputs']} inputs: max |error| {errors}; "
              f"{'identical bits' if res['identical'] else 'not bit-identical'}; "
              f"{res['status_mismatches']} status mismatches, {res['nonfinite_outputs']} non-finite outputs")
    return 0
