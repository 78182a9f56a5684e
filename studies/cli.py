"""The ``gaitsynth`` command.

Every subcommand turns bad input into exit status 2 and one line on stderr naming the parameter and
its allowed range; library ``ValueError`` messages are passed through the same way.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

__all__ = ["main"]


class UsageError(Exception):
    """Bad command-line input (reported as one line, exit status 2)."""

    def __init__(self, message: str, prog: str = "gaitsynth") -> None:
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message, self.prog)


# -- argument types -----------------------------------------------------------------------------
def _number(flag: str, *, low: float | None = None, strict: bool = False,
            allow_inf: bool = True) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a number, got {text!r}") from None
        if math.isnan(v) or (math.isinf(v) and not allow_inf):
            raise argparse.ArgumentTypeError(f"{flag} must be a finite number, got {text!r}")
        if low is not None and (v <= low if strict else v < low):
            op = ">" if strict else ">="
            raise argparse.ArgumentTypeError(f"{flag} must be {op} {low:g}, got {text!r}")
        return v
    return parse


def _integer(flag: str, *, low: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be an integer, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{flag} must be >= {low}, got {text!r}")
        return v
    return parse


def _add_model_args(p: argparse.ArgumentParser) -> None:
    from ..models import MODEL_NAMES
    p.add_argument("--model", required=True, metavar="{" + ",".join(MODEL_NAMES) + "}",
                   help="step model: " + ", ".join(MODEL_NAMES))
    p.add_argument("--p-max", type=_number("--p-max", low=0), help="push-off limit p <= P (IP, Ranger)")
    p.add_argument("--t-min", type=_number("--t-min", low=0, allow_inf=False),
                   help="step-time limit t_st >= T")
    p.add_argument("--x-max", type=_number("--x-max", low=0, strict=True),
                   help="step-size limit x <= X (IP, Ranger)")
    p.add_argument("--l-max", type=_number("--l-max", low=1, strict=True),
                   help="maximum leg length L > 1 (LIP; default 1.2)")
    p.add_argument("--z-max", type=_number("--z-max", low=0, strict=True),
                   help="step-width limit |z| <= Z (3D IP; --x-max is its step-length limit)")


def _model_from(args: argparse.Namespace) -> Any:
    from ..models import MODEL_NAMES, make_model
    if args.model not in MODEL_NAMES:
        raise UsageError(f"--model must be one of {', '.join(MODEL_NAMES)}; got {args.model!r}")
    limits = {"p_max": args.p_max, "t_min": args.t_min, "x_max": args.x_max, "l_max": args.l_max,
              "z_max": getattr(args, "z_max", None)}
    try:
        return make_model(args.model, **limits)
    except ValueError as exc:  # a limit that does not apply to this model
        raise UsageError(str(exc).replace("p_max", "--p-max").replace("t_min", "--t-min")
                         .replace("x_max", "--x-max").replace("l_max", "--l-max")
                         .replace("z_max", "--z-max")) from None


def _emit_json(target: str | None, text: str) -> None:
    from ..io import atomic_write_text
    if target == "-":
        sys.stdout.write(text)
    elif target:
        atomic_write_text(target, text)


# -- gaitsynth step -----------------------------------------------------------------------------
def _add_step(sub: Any) -> None:
    p = sub.add_parser("step", help="evaluate steps of a model (one from flags, or many from CSV)",
                       description="Evaluate midstance-to-midstance steps.  IP and Ranger take "
                       "v0,x,p; the LIP takes v0,x,t.  A state or control outside its box is a "
                       "failed step with its reason, not an error.")
    _add_model_args(p)
    p.add_argument("--v0", type=_number("--v0"), help="midstance velocity")
    p.add_argument("--x", type=_number("--x"), help="step size")
    p.add_argument("--p", type=_number("--p"), help="push-off impulse (IP, Ranger)")
    p.add_argument("--t", type=_number("--t"), help="step time (LIP)")
    p.add_argument("--gamma0", type=_number("--gamma0"), help="midstance lean (3D IP)")
    p.add_argument("--z", type=_number("--z"), help="step width (3D IP)")
    p.add_argument("--input", metavar="FILE.csv", help="CSV with header v0,x,p (IP), v0,x,t (LIP) "
                   "or v0,gamma0,x,z,p (3D IP)")
    p.add_argument("--json", metavar="FILE|-", help="write the steps as JSON to FILE or stdout")
    p.set_defaults(handler=_run_step)


def _run_step(args: argparse.Namespace) -> int:
    import numpy as np

    from .stepping import evaluate_steps, read_steps_csv

    model = _model_from(args)
    if args.model == "ip3d":
        return _run_step_3d(args, model)
    for flag in ("gamma0", "z"):
        if getattr(args, flag) is not None:
            raise UsageError(f"--{flag} applies only to --model ip3d")
    columns = model.state_names + model.control_names
    second = model.control_names[1]
    other = "t" if second == "p" else "p"
    if getattr(args, other) is not None:
        raise UsageError(f"--{other} does not apply to model {model.name} (it takes {','.join(columns)})")
    flags = {"v0": args.v0, "x": args.x, second: getattr(args, second)}
    if args.input is not None:
        if any(v is not None for v in flags.values()):
            raise UsageError("give either --input FILE.csv or --v0/--x/--"
                             f"{second}, not both")
        table = read_steps_csv(args.input, columns)
    else:
        missing = [f"--{k}" for k, v in flags.items() if v is None]
        if missing:
            raise UsageError(f"missing {', '.join(missing)} (or give --input FILE.csv with "
                             f"columns {','.join(columns)})")
        table = np.array([[flags[c] for c in columns]], dtype=float)
    return _emit_steps(args, model, evaluate_steps(model, table))


def _emit_steps(args: argparse.Namespace, model: Any, records: list[dict[str, Any]]) -> int:
    """The step records as JSON (``--json``) or as a table."""
    from ..io import dumps
    from .stepping import format_table, steps_report
    if args.json:
        _emit_json(args.json, dumps(steps_report(model, records, args.model)))
    if not args.json:
        print(format_table(records))
    elif args.json != "-":
        n_ok = sum(r["failure"] is None for r in records)
        print(f"{len(records)} step(s), {n_ok} successful, written to {args.json}")
    return 0


def _run_step_3d(args: argparse.Namespace, model: Any) -> int:
    import numpy as np

    from .ip3d_study import step_records
    from .stepping import read_steps_csv

    if args.t is not None:
        raise UsageError("--t does not apply to model ip3d (it takes v0,gamma0,x,z,p)")
    columns = ("v0", "gamma0", "x", "z", "p")
    flags = {"v0": args.v0, "gamma0": args.gamma0, "x": args.x, "z": args.z, "p": args.p}
    if args.input is not None:
        if any(v is not None for v in flags.values()):
            raise UsageError("give either --input FILE.csv or --v0/--gamma0/--x/--z/--p, not both")
        table = read_steps_csv(args.input, columns)
    else:
        missing = [f"--{k}" for k, v in flags.items() if v is None and k != "gamma0"]
        if missing:
            raise UsageError(f"missing {', '.join(missing)} (or give --input FILE.csv with "
                             f"columns {','.join(columns)})")
        table = np.array([[flags[c] if flags[c] is not None else 0.0 for c in columns]], float)
    return _emit_steps(args, model, step_records(model, table))


# -- gaitsynth regions --------------------------------------------------------------------------
def _add_regions(sub: Any) -> None:
    p = sub.add_parser("regions", help="controllable, viable and extended regions for n = 1..inf",
                       description="Compute C_n, C̄_n (per control), V_n, V̄_n and optionally the "
                       "strict Ĉ_n by the parametric boundary NLPs (thesis Sec. 2.7).  Defaults: the "
                       "thesis' example target (0.3; Ranger 0.19), n_max 20, 1001 state samples.")
    _add_model_args(p)
    p.add_argument("--target", action="append", metavar="V|LO:HI",
                   help="target velocity or interval (repeat for a union)")
    p.add_argument("--n-max", type=_integer("--n-max", low=1),
                   help="largest n (>= 1; default 20, 3D IP 4)")
    p.add_argument("--resolution", type=_integer("--resolution", low=3),
                   help="state samples (>= 3; default 1001; 3D IP: samples per axis, default 13)")
    p.add_argument("--state-max", type=_number("--state-max", low=0, strict=True, allow_inf=False),
                   help="end of the computed velocity range for the LIP (default 2)")
    p.add_argument("--strict", action="store_true", help="also compute the strict regions Ĉ_n")
    p.add_argument("--goal", choices=("upright", "still", "heading"), default="upright",
                   help="3D IP goal: upright at the target speed (any heading), stand still, or "
                   "upright at the target speed and --heading")
    p.add_argument("--heading", type=_number("--heading", allow_inf=False), default=0.0,
                   help="3D IP goal heading relative to the initial one, |φ_t| <= π (goal heading)")
    p.add_argument("--json", metavar="FILE|-", help="write the regions as JSON")
    p.add_argument("--plot", metavar="DIR", help="write figures (PNG) into DIR")
    p.set_defaults(handler=_run_regions)


def _run_regions(args: argparse.Namespace) -> int:
    from ..regions.sequences import RegionSettings
    from ..io import dumps
    from .regions_study import (compute_regions, parse_target, regions_figures,
                                       regions_json, regions_summary)

    model = _model_from(args)
    if args.model == "ip3d":
        return _run_regions_3d(args, model)
    target = parse_target(args.target, args.model)
    if args.goal != "upright" or args.heading != 0.0:
        raise UsageError("--goal and --heading apply only to --model ip3d")
    settings = RegionSettings(n_max=args.n_max or 20, resolution=args.resolution or 1001,
                              state_max=args.state_max)
    res = compute_regions(model, target, settings, strict=args.strict, progress=args.json != "-",
                          name=args.model)
    if args.json:
        _emit_json(args.json, dumps(regions_json(res), indent=None))
    if args.plot:
        for path in regions_figures(res, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(regions_summary(res))
    return 0


def _run_regions_3d(args: argparse.Namespace, model: Any) -> int:
    import numpy as np

    from ..regions.multistep import Goal
    from ..regions.plane import membership
    from ..io import dumps
    from .plots import save_figure
    from .progress import Progress

    if args.target and len(args.target) > 1 or (args.target and ":" in args.target[0]):
        raise UsageError("--target for ip3d is one speed 0 <= V <= 0.9 (the goal's v_t)")
    try:
        speed = float(args.target[0]) if args.target else 0.3
    except ValueError:
        raise UsageError(f"--target must be a number, got {args.target[0]!r}") from None
    if args.goal == "still":
        speed = 0.0
    goal = Goal(args.goal, speed, args.heading)
    res = args.resolution or 13
    if res > 101:
        raise UsageError(f"--resolution for ip3d is the lean and speed samples per axis, 3..101; got {res}")
    n_max = args.n_max or 4
    gammas = -0.6 + (np.arange(res) + 0.5) * 1.2 / res
    speeds = (np.arange(res) + 0.5) / res
    with Progress("ip3d regions", res, enabled=None if args.json != "-" else False) as bar:
        k = iter(range(1, res + 1))
        grid = membership(model, goal, n_max, gammas, speeds, progress=lambda _: bar.update(next(k, res)))
    n_conv = next((n for n in range(2, n_max + 1) if grid.area(n) == grid.area(n - 1)), None)
    doc = {"model": "ip3d", "params": {k2: v for k2, v in vars(model.params).items()},
           "goal": {"kind": goal.kind, "speed": goal.speed, "heading": goal.heading},
           "target": [[goal.speed, goal.speed]],
           "state_names": ["gamma0", "v0"], **grid.to_json(),
           "controllable": {str(n): grid.mask(n).tolist() for n in range(1, n_max + 1)},
           "converged_at": n_conv}
    if args.json:
        _emit_json(args.json, dumps(doc, indent=None))
    if args.plot:
        import matplotlib.pyplot as plt

        from .ip3d_study import _region_panel
        fig, ax = plt.subplots(figsize=(5, 4), constrained_layout=True)
        _region_panel(ax, grid, goal.label())
        ax.legend(fontsize=7)
        path = Path(args.plot) / f"fig-ip3d-{goal.kind}-Cn.png"
        save_figure(fig, path)
        print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(f"3D IP, goal {goal.label()}: " + ", ".join(
            f"μ(C_{n}) = {grid.area(n):.4f}" for n in range(1, n_max + 1))
            + f"; {grid.unresolved} grid state(s) left undecided by the solver")
    return 0


# -- gaitsynth mpc ------------------------------------------------------------------------------
def _add_mpc(sub: Any) -> None:
    p = sub.add_parser("mpc", help="n-step MPC of the 3D IP in closed loop: success, recovery, solve times",
                       description="At each midstance one IPOPT NLP over the next H steps reaches the goal "
                       "(upright at --speed and heading 0) at the end of step H; the first step is applied "
                       "on the numeric ODE model.  Reports success over a grid of perturbed initial states "
                       "and --trials runs with random per-step pushes.")
    p.add_argument("--model", default="ip3d", help="ip3d (the only model with an MPC)")
    p.add_argument("--horizon", required=True, type=_integer("--horizon", low=1), help="steps planned (>= 1)")
    p.add_argument("--trials", type=_integer("--trials", low=1), default=24, help="noisy runs (>= 1)")
    p.add_argument("--grid", type=_integer("--grid", low=1), default=7, help="initial states per axis (>= 1)")
    p.add_argument("--steps", type=_integer("--steps", low=1), default=30, help="steps per run (>= 1)")
    p.add_argument("--speed", type=_number("--speed", low=0, allow_inf=False), default=0.3,
                   help="goal speed 0 <= v_t <= 0.9")
    p.add_argument("--noise", type=_number("--noise", low=0, allow_inf=False), default=0.01,
                   help="σ of the per-step pushes on lean, speed and heading")
    p.add_argument("--seed", type=_integer("--seed", low=0), default=0, help="random seed")
    p.add_argument("--compiled", action="store_true", help="compile the NLPs to C (cached; ~2.5x faster solves)")
    p.add_argument("--no-compare", action="store_true", help="skip C_4 on the same grid (controllable_area)")
    p.add_argument("--initial", metavar="GAMMA0,V0[,PHI0]", help="one run from this state instead of the evaluation")
    p.add_argument("--json", metavar="FILE|-", help="write the evaluation as JSON")
    p.add_argument("--plot", metavar="DIR", help="write the success map, solve-time histogram and footsteps")
    p.set_defaults(handler=_run_mpc)


def _run_mpc(args: argparse.Namespace) -> int:
    if args.model != "ip3d":
        raise UsageError(f"--model must be ip3d (the MPC is built on the 3D IP); got {args.model!r}")
    from ..models import IP3D
    from ..regions.multistep import Goal
    from ..io import dumps
    from .ip3d_study import evaluate_mpc, mpc_figures
    from .progress import Progress
    from ..synthesis.mpc import MPC, run_closed_loop
    model = IP3D()
    goal = Goal("heading", args.speed, 0.0)
    if args.initial is not None:
        try:
            parts = [float(t) for t in args.initial.split(",")]
        except ValueError:
            raise UsageError(f"--initial must be GAMMA0,V0[,PHI0] numbers, got {args.initial!r}") from None
        if len(parts) not in (2, 3):
            raise UsageError(f"--initial must be GAMMA0,V0[,PHI0], got {args.initial!r}")
        g0, v0, f0 = (parts + [0.0])[:3]
        if not model.in_v0(g0, v0):
            raise UsageError(f"--initial state outside V_0: need v0 >= 0, |gamma0| < pi/2 and "
                             f"cos(gamma0) - v0^2 >= 0; got gamma0 = {g0:g}, v0 = {v0:g}")
        mpc = MPC(model, args.horizon, goal, compiled=args.compiled)
        run = run_closed_loop(model, mpc.control, (g0, v0, f0), goal, steps=args.steps, solve_log=mpc.log)
        doc = {"horizon": args.horizon, "initial": [g0, v0, f0], "success": run.success,
               "failure": None if run.failure == 0 else str(model.Failure(run.failure)),
               "recovered_at": run.recovered_at, "states": run.states.tolist(),
               "controls": run.controls.tolist(), "footsteps": run.footsteps.tolist(),
               "solve_ms": (run.solve_s * 1e3).tolist()}
        if args.json:
            _emit_json(args.json, dumps(doc))
        if args.json != "-":
            print(f"horizon {args.horizon} from (γ0, v0, φ0) = ({g0:g}, {v0:g}, {f0:g}): "
                  + ("recovered at step " + str(run.recovered_at) if run.success else
                     f"not recovered ({doc['failure'] or 'not back within 5%'})"))
        return 0
    with Progress(f"mpc H={args.horizon}", args.grid, enabled=None if args.json != "-" else False) as bar:
        k = iter(range(1, args.grid + 1))
        doc = evaluate_mpc(model, args.horizon, goal, grid=args.grid, trials=args.trials,
                           steps=args.steps, disturbance=(args.noise,) * 3, seed=args.seed,
                           compiled=args.compiled, compare=not args.no_compare,
                           progress=lambda _: bar.update(next(k, args.grid)))
    if args.plot:
        for _, path, _ in mpc_figures([doc], Path(args.plot)):
            print(f"wrote {path}", file=sys.stderr)
    doc = {k2: v for k2, v in doc.items() if not k2.startswith("_")}
    if args.json:
        _emit_json(args.json, dumps(doc))
    if args.json != "-":
        ca = doc["controllable_area"]
        print(f"horizon {doc['horizon']}: success {100 * doc['success_rate']:.1f}% "
              f"(grid {100 * doc['grid_success_rate']:.1f}%, noisy {100 * doc['noisy_success_rate']:.1f}%), "
              f"median {doc['steps_to_recover_median']} steps to recover; solve {doc['solve_ms_median']:.1f} ms "
              f"median, {doc['solve_ms_p99']:.1f} ms p99; recoverable area {doc['recoverable_area']:.4f}"
              + ("" if ca is None else f" of controllable {ca:.4f}"))
    return 0


# -- gaitsynth synthesize / robustness ----------------------------------------------------------
def _add_controller_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="ranger", help="model with a nominal gait (ranger)")
    p.add_argument("--controller", default="thesis", help="thesis (eq. 6.14) or optimal (from the Pareto front)")
    p.add_argument("--weights", metavar="WM,WNU,WT",
                   help="with --controller optimal: weights of margin, ν and TCOT (>= 0, not all 0)")
    p.add_argument("--resolution", type=_integer("--resolution", low=3), default=401,
                   help="state samples of the regions the design uses")
    p.add_argument("--json", metavar="FILE|-", help="write the result as JSON")
    p.add_argument("--plot", metavar="DIR", help="write figures into DIR")


def _controller_from(args: argparse.Namespace) -> tuple[Any, Any, float]:
    if args.model != "ranger":
        raise UsageError(f"--model must be ranger (the model with a nominal gait); got {args.model!r}")
    if args.controller not in ("thesis", "optimal"):
        raise UsageError(f"--controller must be thesis or optimal; got {args.controller!r}")
    from ..synthesis import design_context, fit_step_time_slope, thesis_controller
    from ..synthesis.pareto import ParetoSettings, controller_of, pareto_front, parse_weights, select
    weights = parse_weights(getattr(args, "weights", None))
    if getattr(args, "weights", None) is not None and args.controller != "optimal":
        raise UsageError("--weights applies only to --controller optimal")
    ctx = design_context(resolution=args.resolution)
    alpha, _ = fit_step_time_slope(ctx)
    if args.controller == "thesis":
        return ctx, thesis_controller(ctx, alpha), alpha
    point = select(pareto_front(ctx, ParetoSettings(steps=2000)), weights)
    return ctx, controller_of(ctx, point), alpha


def _add_synthesize(sub: Any) -> None:
    p = sub.add_parser("synthesize", help="derive the controller from the regions and report its metrics",
                       description="Fit α to the minimum-step-time boundary of C̄_∞^x (6.7), build the "
                       "controller (6.14) and report ν_x, ν_p, the margin and the nominal TCOT.")
    _add_controller_args(p)
    p.set_defaults(handler=_run_synthesize)


def _run_synthesize(args: argparse.Namespace) -> int:
    from ..io import dumps
    from .ranger_controller import _fig_6_3, _fig_6_4, synthesize_report
    from .plots import save_figure
    ctx, ctl, alpha = _controller_from(args)
    doc = synthesize_report(ctx, ctl, alpha)
    if args.json:
        _emit_json(args.json, dumps(doc))
    if args.plot:
        fa, fb = _fig_6_3(ctx, ctl, 101)
        for fig, name in ((fa, "fig-6.3a.png"), (fb, "fig-6.3b.png"), (_fig_6_4(ctx, ctl, 101), "fig-6.4.png")):
            save_figure(fig, Path(args.plot) / name)
    if args.json != "-":
        m = doc["metrics"]
        print(f"nominal gait v* = {ctx.gait.v:g}, x* = {ctx.gait.x:g}, p* = {ctx.gait.p:.6g}")
        print(f"controller {doc['controller']['kind']}: " + ", ".join(f"{k} = {v:.6g}" for k, v in doc["controller"]["params"].items()))
        print(f"nu_x max {m['nu_x_max']:.4f} at {m['nu_x_max_at']:.4f}; nu_p max {m['nu_p_max']:.4f} at "
              f"{m['nu_p_max_at']:.4f}; nu_p small {m['nu_p_small']:.4f}")
        print(f"margin min {m['margin_min']:.4f} at {m['margin_min_at']:.4f} (inside on {100 * m['inside_fraction']:.1f}% "
              f"of C_∞); nominal TCOT {m['tcot_nominal']:.4f}")
    return 0


def _add_robustness(sub: Any) -> None:
    p = sub.add_parser("robustness", help="largest tolerable noise M_v, M_x, M_p and the tolerance surface",
                       description="Closed-loop runs with worst-case noise ±m of random sign (6.15): "
                       "bisection for M_v, M_x, M_p and the surface m_p(m_v, m_x) of Fig. 6.8.")
    _add_controller_args(p)
    p.add_argument("--steps", type=_integer("--steps", low=1), default=10_000, help="steps per run (>= 1)")
    p.add_argument("--seeds", type=_integer("--seeds", low=1), default=3, help="runs per level (>= 1)")
    p.add_argument("--surface-points", type=_integer("--surface-points", low=2), default=10,
                   help="(m_v, m_x) points per axis of the surface (>= 2)")
    p.add_argument("--negative-pushoff", choices=("clip", "fail"), default="clip",
                   help="a noisy push-off below zero: clip to 0 (a real actuator) or count as failure")
    p.set_defaults(handler=_run_robustness)


def _run_robustness(args: argparse.Namespace) -> int:
    from ..io import dumps
    from .progress import Progress
    from .ranger_controller import RobustnessSettings, robustness
    ctx, ctl, _ = _controller_from(args)
    s = RobustnessSettings(steps=args.steps, seeds=args.seeds, surface_points=args.surface_points,
                           negative_pushoff=args.negative_pushoff)
    with Progress("robustness", 4, enabled=None if args.json != "-" else False) as bar:
        k = iter(range(1, 5))
        res = robustness(ctx, ctl, s, lambda _: bar.update(next(k, 4)))
    if args.json:
        _emit_json(args.json, dumps(res))
    if args.json != "-":
        for kind in "vxp":
            print(f"M_{kind} = {res[f'M_{kind}']:.4f}  (fails above by: {res['failure_modes'][kind]})")
        print(f"surface: {len(res['surface'])} (m_v, m_x) pairs, {s.steps} steps, {s.seeds} seeds, "
              f"negative push-offs: {s.negative_pushoff}")
    return 0


def _add_pareto(sub: Any) -> None:
    p = sub.add_parser("pareto", help="optimised step-size controllers: the margin / ν / TCOT front",
                       description="ε-constraint LPs (cvxpy + Clarabel) over two-slope absolute-value "
                       "step-size controllers; every point and the thesis controller evaluated alike.")
    _add_controller_args(p)
    p.add_argument("--steps", type=_integer("--steps", low=1), default=4000, help="steps per threshold run")
    p.set_defaults(handler=_run_pareto)


def _run_pareto(args: argparse.Namespace) -> int:
    from ..io import dumps
    from .plots import save_figure
    from .ranger_controller import pareto_figure
    from ..synthesis.pareto import ParetoSettings, pareto_front
    ctx, _, _ = _controller_from(args)
    front = pareto_front(ctx, ParetoSettings(steps=args.steps))
    if args.json:
        _emit_json(args.json, dumps(front))
    if args.plot:
        save_figure(pareto_figure(front), Path(args.plot) / "fig-pareto.png")
    if args.json != "-":
        t = front["thesis"]
        print(f"{'':>8} {'alpha_L':>8} {'alpha_R':>8} {'margin':>8} {'nu_max':>8} {'TCOT':>7} {'M_v':>7} {'M_x':>7} {'M_p':>7}")
        for q in [*front["front"], {**t, "eps": "thesis"}]:
            pr = q["params"]
            print(f"{str(q['eps']):>8} {pr['alpha_left']:8.4f} {pr['alpha_right']:8.4f} {q['margin_min']:8.4f} "
                  f"{q['nu_max']:8.4f} {q['tcot']:7.4f} {q['M_v']:7.4f} {q['M_x']:7.4f} {q['M_p']:7.4f}")
        print(f"{len(front['at_least_as_good_as_thesis'])} optimised controller(s) at least as good as the thesis "
              "controller in worst-case margin and ν at equal nominal TCOT")
    return 0


# -- gaitsynth passive --------------------------------------------------------------------------
def _add_passive(sub: Any) -> None:
    p = sub.add_parser("passive", help="the passive simplest walker: gaits, basin, comparison with the IP",
                       description="Periodic gaits (Newton on the step map, Floquet multipliers) of the "
                       "simplest walker on slope G, the basin of the stable gait on a K x K grid of the "
                       "thesis' axes, and its area relative to the IP's C̄_∞^x (thesis Sec. 3.3).")
    p.add_argument("--slope", required=True, type=_number("--slope", low=0, strict=True, allow_inf=False),
                   help="slope γ in radians, 0 < γ < π/4")
    p.add_argument("--resolution", type=_integer("--resolution", low=3), default=61, help="grid points per axis (>= 3)")
    p.add_argument("--steps", type=_integer("--steps", low=1), default=40, help="steps simulated per state")
    p.add_argument("--json", metavar="FILE|-", help="write the result as JSON")
    p.set_defaults(handler=_run_passive)


def _run_passive(args: argparse.Namespace) -> int:
    import math
    from ..io import dumps
    from .passive_walker import passive_report
    if not args.slope < math.pi / 4:
        raise UsageError(f"--slope must be > 0 and < π/4 (0.785), got {args.slope:g}")
    doc = passive_report(args.slope, args.resolution, steps=args.steps)
    doc.pop("_basin", None)
    doc.pop("_ip", None)
    if args.json:
        _emit_json(args.json, dumps(doc))
    if args.json != "-":
        for g in doc["gaits"]:
            mult = ", ".join(f"{complex(a, b):.4g}" for a, b in g["multipliers"])
            print(f"{g['kind']:>13}: θ = {g['theta']:.12f}, θ' = {g['thetadot']:.12f}, period {g['period']:.6f}, "
                  f"multipliers {mult} ({'stable' if g['stable'] else 'unstable'})")
        if doc.get("basin_area") is None:
            print(doc["note"])
        else:
            print(f"basin area {doc['basin_area']:.6g}, IP C̄_∞^x area {doc['ip_region_area']:.6g}, "
                  f"ratio {100 * doc['area_ratio']:.3f}%")
    return 0


# -- gaitsynth reproduce ------------------------------------------------------------------------
def _add_reproduce(sub: Any) -> None:
    p = sub.add_parser("reproduce", help="recompute the thesis: figures, claims table, report",
                       description="Run every study with built-in defaults and write report.md, "
                       "report.html, claims.json, figures/ and results/ into --out.")
    p.add_argument("--out", default="gaitsynth-out", metavar="DIR", help="output folder (default ./gaitsynth-out)")
    p.add_argument("--quick", action="store_true", help="coarser resolutions, same code paths")
    p.add_argument("--only", nargs="+", metavar="STUDY", help="run only these studies "
                   "(models, regions, controller, pareto, passive, ip3d)")
    p.add_argument("--executor", default="serial", choices=("serial", "process", "dask"),
                   help="run the independent studies serially, in a process pool, or on dask")
    p.add_argument("--workers", type=_integer("--workers", low=1), help="processes / dask workers")
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler (default: a local cluster on loopback)")
    p.add_argument("--no-cache", action="store_true", help="recompute studies even when cached")
    p.set_defaults(handler=_run_reproduce)


def _run_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import reproduce
    if args.scheduler and args.executor != "dask":
        raise UsageError("--scheduler applies only to --executor dask")
    counts = reproduce(args.out, quick=args.quick, only=args.only, executor=args.executor,
                       workers=args.workers, scheduler=args.scheduler, use_cache=not args.no_cache)
    return 0 if counts["reproduced"] + counts["differs"] + counts["new"] > 0 else 1


# -- entry point --------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gaitsynth", description="Controllability-based synthesis of robust "
                     "walking controllers (after Zaytsev's thesis).")
    from importlib import metadata
    try:
        version = metadata.version("gaitsynth")
    except metadata.PackageNotFoundError:
        version = "unknown"
    parser.add_argument("--version", action="version", version=f"gaitsynth {version}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for add in _COMMANDS:
        add(sub)
    return parser


_COMMANDS: list[Callable[[Any], None]] = [_add_step, _add_regions, _add_synthesize, _add_robustness,
                                          _add_pareto, _add_passive, _add_mpc, _add_reproduce]


def main(argv: Sequence[str] | None = None) -> int:
    import signal
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not when SIGINT is ignored
        from ..regions.nlp import sigint_handler
        signal.signal(signal.SIGINT, sigint_handler)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.handler(args) or 0)
    except (UsageError, ValueError, OSError) as exc:
        lines = str(exc).splitlines() or [type(exc).__name__]
        print(f"{getattr(exc, 'prog', 'gaitsynth')}: error: {lines[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gaitsynth: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
