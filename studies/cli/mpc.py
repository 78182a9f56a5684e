"""``gaitsynth mpc``: the 3D IP's n-step MPC in closed loop: success, recovery, solve times."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import gaitsynth as gs

from ...synthesis.mpc import EXPLICIT_FROM_HORIZON, FALLBACKS, MPCSettings
from ..ip3d_study import mpc_figures
from ..progress import Progress
from .budget import check_budget, mpc_estimate
from .common import UsageError, add_executor_args, check_compiled, emit_json, executor_from, integer, number, output_dir, output_file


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
                   "interpolated (microseconds per step; synthesised first, ~5-10 s; its goal is upright at "
                   "--speed, any heading)")
    p.add_argument("--goal", choices=("heading", "upright"),
                   help="heading: upright at --speed and heading 0 (the MPC's default); upright: any heading "
                   "(the explicit controller's, and its default)")
    p.add_argument("--compiled", action=argparse.BooleanOptionalAction, default=None,
                   help="compile the NLPs to C (~2.5x faster solves; built once, cached); default: compiled when a "
                   "C compiler is found, interpreted with a warning otherwise; --no-compiled: interpreted")
    p.add_argument("--fallback", choices=FALLBACKS,
                   help="where the H-step NLP fails: explicit, the explicit controller's action where its table covers "
                   "the state and the model takes the step (synthesised first, ~5 s), the NLP chain elsewhere; chain, "
                   "the shorter horizons, least squares, a fresh start; auto (default): explicit from "
                   f"--horizon {EXPLICIT_FROM_HORIZON} on, chain below")
    p.add_argument("--deadline-ms", type=number("--deadline-ms", low=0, strict=True, allow_inf=False),
                   help="time budget per control call in ms (> 0): no further NLP once it is out, the best action so far")
    p.add_argument("--no-compare", action="store_true", help="skip C_4 on the same grid (controllable_area)")
    p.add_argument("--force", action="store_true",
                   help="run an evaluation whose estimated work (over an hour) is refused otherwise")
    p.add_argument("--initial", metavar="GAMMA0,V0[,PHI0]", help="one run from this state instead of the evaluation")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the evaluation as JSON")
    p.add_argument("--plot", metavar="DIR", type=output_dir("--plot"), help="write the success map, solve-time histogram and footsteps")
    add_executor_args(p, "the runs of the evaluation")
    p.set_defaults(handler=run)


def _initial(text: str, model: gs.IP3D) -> tuple[float, float, float]:
    try:
        parts = [float(t) for t in text.split(",")]
    except ValueError:
        raise UsageError(f"--initial must be GAMMA0,V0[,PHI0] numbers, got {text!r}") from None
    if len(parts) not in (2, 3) or not all(abs(p) < 1e6 for p in parts):
        raise UsageError(f"--initial must be GAMMA0,V0[,PHI0] (finite numbers), got {text!r}")
    g0, v0, f0 = (parts + [0.0])[:3]
    if not model.in_v0(g0, v0):
        raise UsageError(f"--initial state outside V_0: need v0 >= 0, |gamma0| < pi/2 and "
                         f"cos(gamma0) - v0^2 >= 0; got gamma0 = {g0:g}, v0 = {v0:g}")
    return g0, v0, f0


def run(args: argparse.Namespace) -> int:
    if args.model != "ip3d":
        raise UsageError(f"--model must be ip3d (the MPC is built on the 3D IP); got {args.model!r}")
    model = gs.IP3D()
    explicit = args.controller == "explicit"
    kind = args.goal or ("upright" if explicit else "heading")
    if explicit and kind == "heading":
        raise UsageError("--controller explicit sees only (γ, v): its goal is --goal upright (any heading), "
                         "not --goal heading")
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
        check_budget(mpc_estimate(args.horizon or 2, args.grid, args.trials, args.steps), args.force)
    goal = gs.Goal(kind, args.speed, 0.0)
    settings = MPCSettings(compiled=args.compiled, deadline_ms=args.deadline_ms,
                           **({} if args.fallback is None else {"fallback": args.fallback}))
    if args.initial is not None:   # checked before the NLPs are built (or compiled)
        if args.plot:
            raise UsageError("--plot applies to the evaluation over a grid, not to one run from --initial")
        g0, v0, f0 = _initial(args.initial, model)
    ctl: Any
    if explicit:
        with Progress("explicit controller", 1, enabled=None if args.json != "-" else False) as bar:
            ctl = gs.explicit_controller(model, goal)
            bar.update(1)
    else:   # building the NLPs (and their C code, once per cache) takes seconds: say so
        with Progress(f"mpc H={args.horizon} NLPs", 1, enabled=None if args.json != "-" else False) as bar:
            ctl = gs.MPC(model, args.horizon, goal, settings)
            bar.update(1)
    name = "explicit controller" if explicit else f"horizon {args.horizon}"
    if args.initial is not None:
        run = gs.run_closed_loop(model, ctl.control, (g0, v0, f0), goal, steps=args.steps, solve_log=ctl.log)
        doc = {"controller": args.controller, "horizon": args.horizon or 0, "initial": [g0, v0, f0],
               "success": run.success,
               "failure": None if run.failure == 0 else str(cast(Callable[[int], gs.FailureReason], model.Failure)(run.failure)),
               "recovered_at": run.recovered_at, "states": run.states.tolist(),
               "controls": run.controls.tolist(), "footsteps": run.footsteps.tolist(),
               "solve_ms": (run.solve_s * 1e3).tolist()}
        emit_json(args.json, doc)
        if args.json != "-":
            print(f"{name} from (γ0, v0, φ0) = ({g0:g}, {v0:g}, {f0:g}): "
                  + ("recovered at step " + str(run.recovered_at) if run.success else
                     f"not recovered ({doc['failure'] or 'not back within 5%'})"))
        return 0
    protocol = gs.EvaluationSettings(grid=args.grid, trials=args.trials, steps=args.steps,
                                     disturbance=(args.noise,) * 3, seed=args.seed, compare=not args.no_compare,
                                     compare_compiled=False if args.compiled is False else None)
    with executor_from(args, args.grid) as ex, Progress("explicit" if explicit else f"mpc H={args.horizon}", args.grid,
                                                        enabled=None if args.json != "-" else False) as bar:
        k = iter(range(1, args.grid + 1))
        ev = gs.evaluate_controller(model, ctl, goal, protocol, horizon=0 if explicit else args.horizon,
                                    progress=lambda _: bar.update(next(k, args.grid)), executor=ex)
    if args.plot:
        for _, path, _ in mpc_figures([ev], Path(args.plot)):
            print(f"wrote {path}", file=sys.stderr)
    doc = ev.document()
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
              + f"; recoverable area {ev.recoverable_area:.4f}" + ("" if ca is None else f" of controllable {ca:.4f}"))
    return 0
