"""``gaitsynth mpc``: the 3D IP's n-step MPC in closed loop: success, recovery, solve times."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np

import gaitsynth as gs

from ..ip3d_study import mpc_figures
from ..progress import Progress
from .budget import check_budget, mpc_estimate, plane_estimate
from .common import UsageError, add_executor_args, check_compiled, emit_json, executor_from, integer, number, output_dir, output_file
from .mpc_args import initial, model_of, sigmas


def add(sub: Any) -> None:
    p = sub.add_parser("mpc", help="n-step MPC of the 3D IP in closed loop: success, recovery, solve times",
                       description="At each midstance one IPOPT NLP over the next H steps reaches the goal "
                       "(upright at --speed and heading 0) at the end of step H; the first step is applied "
                       "on the numeric ODE model (--controller explicit: a table of planned first steps over (γ, v), "
                       "interpolated, instead of a solve per step).  Reports success over a grid of perturbed initial "
                       "states and --trials runs with random per-step pushes (the same runs for every controller).")
    p.add_argument("--model", default="ip3d", help="ip3d (the only model with an MPC)")
    p.add_argument("--horizon", type=integer("--horizon", low=1, high=10),
                   help="steps planned (1..10; required with --controller mpc)")
    p.add_argument("--trials", type=integer("--trials", low=1, high=100_000), default=24, help="noisy runs (1..1e5)")
    p.add_argument("--grid", type=integer("--grid", low=1, high=101), default=7, help="initial states per axis (1..101)")
    p.add_argument("--steps", type=integer("--steps", low=1, high=10_000), default=30, help="steps per run (1..10000)")
    p.add_argument("--speed", type=number("--speed", low=0, allow_inf=False, high=0.9), default=0.3,
                   help="goal speed 0 <= v_t <= 0.9")
    p.add_argument("--noise", type=number("--noise", low=0, allow_inf=False, high=1.0), default=0.01,
                   help="σ of the per-step pushes on lean, speed and heading (0..1)")
    p.add_argument("--seed", type=integer("--seed", low=0, high=2**32 - 1), default=0, help="random seed (0..2^32-1)")
    p.add_argument("--controller", choices=("mpc", "explicit"), default="mpc",
                   help="mpc: the H-step receding-horizon NLP; explicit: a table of planned first steps over (γ, v), "
                   "interpolated (microseconds per step; synthesised first, ~5-10 s; over (γ, v, φ - φ_t) for --goal heading, "
                   "about a minute)")
    p.add_argument("--goal", choices=("heading", "upright"),
                   help="heading: upright at --speed and heading 0 (the MPC's default; the explicit controller's "
                   "table then has the heading error as a third input); upright: any heading (the explicit "
                   "controller's default)")
    p.add_argument("--table-nodes", type=integer("--table-nodes", low=3, high=201),
                   help="the explicit controller's nodes per (γ, v) axis (3..201; default 21, a heading goal's 11)")
    p.add_argument("--heading-nodes", type=_odd("--heading-nodes", 3, 41),
                   help="the explicit controller's heading-error nodes over [-0.6, 0.6] (odd, 3..41; default 7)")
    p.add_argument("--compiled", action=argparse.BooleanOptionalAction, default=None,
                   help="compile the NLPs to C (the same plans, faster solves; built once, cached); default: compiled when a "
                   "C compiler is found, interpreted with a warning otherwise; --no-compiled: interpreted")
    p.add_argument("--fallback", choices=gs.mpc.FALLBACKS,
                   help="where the H-step NLP fails: explicit, the explicit controller's action where its table covers "
                   "the state and the model takes the step (synthesised first, ~5 s), the NLP chain elsewhere; chain, "
                   "the shorter horizons, least squares, a fresh start; auto (default): explicit from "
                   f"--horizon {gs.mpc.EXPLICIT_FROM_HORIZON} on, chain below")
    p.add_argument("--deadline-ms", type=number("--deadline-ms", low=0, strict=True, allow_inf=False),
                   help="time budget per control call in ms (> 0): no further NLP once it is out, the best action so far")
    p.add_argument("--no-compare", action="store_true", help="skip C_4 on the same grid (controllable_area)")
    p.add_argument("--protocol", choices=("grid", "bands"), default="grid",
                   help="grid: --grid x --grid initial states over lean [-0.45, 0.45], speed [0.1, 0.8]; bands: the "
                   "states of the goal's C_n grid over the whole plane (lean [-0.6, 0.6], speed [0, 1], --band-resolution "
                   "per axis, as regions --model ip3d computes it), up to and past the edge of C_--band-n-max, with "
                   "success reported per band C_1, C_2 \\ C_1, ..., outside C_n")
    p.add_argument("--band-resolution", type=integer("--band-resolution", low=3, high=41), default=9,
                   help="states per axis of the band protocol's C_n grid (3..41)")
    p.add_argument("--band-n-max", type=integer("--band-n-max", low=1, high=8), default=4,
                   help="the band protocol's largest n (1..8; C_n standing for C_∞)")
    p.add_argument("--per-band", type=integer("--per-band", low=1, high=10_000),
                   help="at most this many states per band, evenly spaced (default: every state of the grid)")
    p.add_argument("--noise-levels", metavar="S1,S2,...", type=sigmas,
                   help="also the success against push size: the --trials noisy runs at each σ (0..1, increasing), "
                   "the same runs at every σ")
    p.add_argument("--p-max", type=number("--p-max", low=0), help="push-off limit p <= P (as regions --model ip3d)")
    p.add_argument("--t-min", type=number("--t-min", low=0, allow_inf=False), help="step-time limit t_st >= T (>= 0)")
    p.add_argument("--x-max", type=number("--x-max", low=0, strict=True), help="step-length limit |x| <= X")
    p.add_argument("--z-max", type=number("--z-max", low=0, strict=True), help="step-width limit |z| <= Z")
    p.add_argument("--force", action="store_true",
                   help="run an evaluation whose estimated work (over an hour) is refused otherwise")
    p.add_argument("--initial", metavar="GAMMA0,V0[,PHI0]", help="one run from this state instead of the evaluation")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the evaluation as JSON")
    p.add_argument("--plot", metavar="DIR", type=output_dir("--plot"), help="write the success map, solve-time histogram and footsteps")
    add_executor_args(p, "the runs of the evaluation")
    p.set_defaults(handler=run)


def _odd(flag: str, low: int, high: int) -> Callable[[str], int]:
    """An argument type: an odd integer in [low, high]."""
    base = integer(flag, low=low, high=high)

    def parse(text: str) -> int:
        v = base(text)
        if v % 2 == 0:
            raise argparse.ArgumentTypeError(f"{flag} must be odd (e = 0 a node), got {v}")
        return v
    return parse


def run(args: argparse.Namespace) -> int:
    if args.model != "ip3d":
        raise UsageError(f"--model must be ip3d (the MPC is built on the 3D IP); got {args.model!r}")
    model = model_of(args)
    explicit = args.controller == "explicit"
    bands = args.protocol == "bands"
    if not bands and (args.per_band is not None or args.band_resolution != 9 or args.band_n_max != 4):
        raise UsageError("--per-band, --band-resolution and --band-n-max apply to --protocol bands")
    if bands and args.initial is not None:
        raise UsageError("--protocol bands is an evaluation; --initial runs one state")
    if args.noise_levels is not None and args.initial is not None:
        raise UsageError("--noise-levels applies to the evaluation, not to one run from --initial")
    kind = args.goal or ("upright" if explicit else "heading")
    if not explicit and (args.table_nodes is not None or args.heading_nodes is not None):
        raise UsageError("--table-nodes and --heading-nodes apply to --controller explicit")
    if args.heading_nodes is not None and kind != "heading":
        raise UsageError("--heading-nodes applies to --goal heading (the heading error is the law's third input)")
    if explicit and args.compiled is not None:
        raise UsageError(f"{'--compiled' if args.compiled else '--no-compiled'} applies to --controller mpc "
                         "(the explicit controller solves no NLP per step)")
    if explicit and (args.fallback is not None or args.deadline_ms is not None):
        raise UsageError(f"{'--fallback' if args.fallback is not None else '--deadline-ms'} applies to "
                         "--controller mpc (the explicit controller solves no NLP per step)")
    if explicit and args.horizon is not None:
        raise UsageError("--horizon applies to --controller mpc (the explicit controller tabulates 2-step plans)")
    if not explicit and args.horizon is None:
        raise UsageError("--horizon is required with --controller mpc (steps planned, 1..10)")
    check_compiled(args.compiled)
    if args.initial is None:   # the evaluation: grid² + trials runs (one run from --initial is small)
        runs_grid = args.band_resolution if bands else args.grid
        levels = len(args.noise_levels or ())
        check_budget(mpc_estimate(args.horizon or 2, runs_grid, args.trials * (1 + levels), args.steps), args.force)
        if bands:
            check_budget(plane_estimate(args.band_resolution, args.band_n_max), args.force)
    goal = gs.mpc.Goal(kind, args.speed, 0.0)
    settings = gs.mpc.MPCSettings(compiled=args.compiled, deadline_ms=args.deadline_ms,
                                  **({} if args.fallback is None else {"fallback": args.fallback}))
    if args.initial is not None:   # checked before the NLPs are built (or compiled)
        if args.plot:
            raise UsageError("--plot applies to the evaluation over a grid, not to one run from --initial")
        g0, v0, f0 = initial(args.initial, model)
    ctl: Any
    if explicit:
        with Progress("explicit controller", 1, enabled=None if args.json != "-" else False) as bar:
            nodes = args.table_nodes or (21 if kind != "heading" else 11)
            ctl = gs.mpc.explicit_controller(model, goal, gs.mpc.ExplicitSettings(leans=nodes, speeds=nodes,
                                                                     headings=args.heading_nodes or 7))
            bar.update(1)
    else:   # building the NLPs (and their C code, once per cache) takes seconds: say so
        with Progress(f"mpc H={args.horizon} NLPs", 1, enabled=None if args.json != "-" else False) as bar:
            ctl = gs.mpc.MPC(model, args.horizon, goal, settings)
            bar.update(1)
    name = "explicit controller" if explicit else f"horizon {args.horizon}"
    if args.initial is not None:
        run = gs.mpc.run_closed_loop(model, ctl.control, (g0, v0, f0), goal, steps=args.steps, solve_log=ctl.log)
        doc = {"controller": args.controller, "horizon": args.horizon or 0, "initial": [g0, v0, f0],
               "success": run.success,
               "failure": None if run.failure == 0 else str(cast(Callable[[int], gs.models.FailureReason], model.Failure)(run.failure)),
               "recovered_at": run.recovered_at, "states": run.states.tolist(),
               "controls": run.controls.tolist(), "footsteps": run.footsteps.tolist(),
               "solve_ms": (run.solve_s * 1e3).tolist()}
        emit_json(args.json, doc)
        if args.json != "-":
            print(f"{name} from (γ0, v0, φ0) = ({g0:g}, {v0:g}, {f0:g}): "
                  + ("recovered at step " + str(run.recovered_at) if run.success else
                     f"not recovered ({doc['failure'] or 'not back within 5%'})"))
        return 0
    protocol = gs.mpc.EvaluationSettings(grid=args.grid, trials=args.trials, steps=args.steps,
                                     disturbance=(args.noise,) * 3, seed=args.seed,
                                     compare=not args.no_compare and not bands,
                                     compare_compiled=False if args.compiled is False else None)
    quiet = None if args.json != "-" else False
    band_set = None
    with executor_from(args, args.grid) as ex:
        if bands:   # the goal's C_n over the whole plane, as regions --model ip3d computes it
            res = args.band_resolution
            gammas, speeds = -0.6 + (np.arange(res) + 0.5) * 1.2 / res, (np.arange(res) + 0.5) / res
            region_goal = dataclasses.replace(goal, heading=0.0)   # the runs start at the goal's heading
            with Progress(f"C_1..C_{args.band_n_max} for the bands", 1, enabled=quiet) as bar:
                plane = gs.mpc.membership(model, region_goal, args.band_n_max, gammas, speeds, executor=ex,
                                   compiled=False if args.compiled is False else None)
                bar.update(1)
            band_set = gs.mpc.band_protocol(plane, args.per_band)
            protocol = band_set.settings(protocol)
        rows = len({g for g, _ in protocol.initial}) if protocol.initial is not None else args.grid
        with Progress("explicit" if explicit else f"mpc H={args.horizon}", rows, enabled=quiet) as bar:
            k = iter(range(1, rows + 1))
            ev = gs.mpc.evaluate_controller(model, ctl, goal, protocol, horizon=0 if explicit else args.horizon,
                                        progress=lambda _: bar.update(next(k, rows)), executor=ex)
        curve = None
        if args.noise_levels is not None:
            with Progress("noise levels", 1, enabled=quiet) as bar:
                curve = gs.mpc.noise_curve(model, {name: (ctl, 0 if explicit else args.horizon)}, goal, args.noise_levels,
                                    trials=args.trials, steps=args.steps, seed=args.seed, executor=ex)
                bar.update(1)
    if args.plot:
        for _, path, _ in mpc_figures([ev], Path(args.plot)):
            print(f"wrote {path}", file=sys.stderr)
    doc = ev.document()
    doc["params"] = dataclasses.asdict(model.params)
    table = None
    if band_set is not None:
        table = gs.mpc.band_table(band_set, {name: ev})
        doc["protocol"] = {**band_set.to_json(), "success": table.success[0].tolist()}
    if curve is not None:
        doc["noise_curve"] = curve.to_json()
    if explicit:
        doc["explicit"] = ctl.to_json()
    else:   # how the calls whose H-step NLP failed were answered
        doc.update(fallback=ctl.fallback, deadline_ms=args.deadline_ms,
                   explicit_calls=sum(e["mode"] == "explicit" for e in ctl.log),
                   deadline_calls=sum(bool(e["deadline"]) for e in ctl.log))
    emit_json(args.json, doc)
    if args.json != "-":
        ca = ev.controllable_area
        what = "eval" if explicit else "solve"
        print(f"{name}: success {100 * ev.success_rate:.1f}% (grid {100 * ev.grid_success_rate:.1f}%, "
              f"noisy {100 * ev.noisy_success_rate:.1f}%), median {ev.steps_to_recover_median} steps to recover; "
              f"{what} {ev.solve_ms_median:.3g} ms median, {ev.solve_ms_p99:.3g} ms p99"
              + ("" if ev.fallback_calls is None else
                 f" ({ev.fallback_calls} of {ev.solves} calls fell back beyond the first NLP, {doc['explicit_calls']} "
                 f"took the explicit action, {doc['deadline_calls']} were cut by the deadline; the others' p99 "
                 f"{ev.one_solve_ms_p99:.3g} ms)")
              + ("" if ev.nlp_solve_ms_p99 is None else
                 f"; one NLP solve {ev.nlp_solve_ms_median:.3g} ms median, {ev.nlp_solve_ms_p99:.3g} ms p99")
              + ("" if band_set is not None else f"; recoverable area {ev.recoverable_area:.4f}")
              + ("" if ca is None else f" of controllable {ca:.4f}"))
        if table is not None:
            for line in table.lines():
                print("  " + line)
        if curve is not None:
            print(f"  against σ, of {curve.trials} noisy runs recovered / without a fall: " + ", ".join(
                f"σ {x:g}: {int(n)} / {int(a)}" for x, n, a in zip(curve.sigmas, curve.success[0], curve.survived[0])))
    return 0
