"""``gaitsynth regions``: C_n, C̄_n, V_n, V̄_n (and Ĉ_n) of a 2D model, or C_n of the 3D IP in the
(γ0, v0) plane: a terminal summary, JSON and figures."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

import gaitsynth as gs

from ...models.ranger import NOMINAL_VELOCITY
from ...regions.convergence import SequenceLimit, paired_limits
from ...regions.measures import extended_area_ratios
from ...regions.multistep import GUESS_GAITS
from ...regions.one_step import MAX_STATE_RANGE, make_domain
from ...regions.parameters import parse_axis
from ...regions.plane import solved_rows
from ...regions.plotting import sequence_figure, state_label
from ...regions.sequences import AUTO_N_MAX, AUTO_SOLVE_BUDGET, auto_steps, check_target
from ...regions.stones import MAX_STONES
from ..plots import save_figure
from ..progress import Progress
from .budget import check_budget, plane_estimate, regions_estimate
from .common import (
    UsageError,
    add_model_args,
    check_compiled,
    emit_json,
    integer,
    is_user_model,
    model_from,
    number,
    output_dir,
    output_file,
)

EXAMPLE_TARGETS = {"ip2d": 0.3, "lip2d": 0.3, "ranger": NOMINAL_VELOCITY, "lip-capture": 0.0}
"""The thesis' example targets: 0.3 (eqs 3.17, 4.16), Ranger's nominal speed (6.2a), and for the
capture model the stop (r = 0: Koolen's N-step capture regions)."""


def add(sub: Any) -> None:
    p = sub.add_parser("regions", help="controllable, viable and extended regions for n = 1..inf",
                       description="Compute C_n, C̄_n (per control), V_n, V̄_n and optionally the strict Ĉ_n by "
                       "the parametric boundary NLPs (thesis Sec. 2.7).  Defaults: the thesis' example target "
                       "(0.3; Ranger 0.19), n_max auto (on until C_n and V_n have converged), 1001 state samples.")
    add_model_args(p)
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="a parameter of the model (repeat; a user model's parameters, or a built-in model's limits)")
    p.add_argument("--target", action="append", metavar="V|LO:HI",
                   help="target velocity or interval (repeat for a union)")
    p.add_argument("--n-max", type=n_max_arg,
                   help=f"largest n: 1..{AUTO_N_MAX}, or 'auto' (the default for the 2D models: on until C_n and V_n "
                   f"have converged, at most {AUTO_N_MAX} steps (fewer above 2000 samples) and {AUTO_SOLVE_BUDGET:,} NLP "
                   "solves); 3D IP 1..8, default 4; --terrain 1..8, default 3")
    p.add_argument("--resolution", type=integer("--resolution", low=3, high=100_001),
                   help="state samples (3..100001; default 1001; 3D IP: samples per axis 3..101, default 13)")
    p.add_argument("--force", action="store_true",
                   help="run a request whose estimated work (over an hour) or memory (over 2 GB) is refused otherwise")
    p.add_argument("--state-max", type=number("--state-max", low=0, strict=True, high=MAX_STATE_RANGE),
                   help=f"end of the computed velocity range for the LIP (default 2, at most {MAX_STATE_RANGE:g})")
    p.add_argument("--v-min", type=number("--v-min", allow_inf=False),
                   help="speed bound: every midstance state >= V_MIN, the initial one included (2D models)")
    p.add_argument("--v-max", type=number("--v-max", allow_inf=False),
                   help="speed bound: every midstance state <= V_MAX, the initial one included (2D models)")
    p.add_argument("--param-axis", metavar="NAME:LO:HI:K",
                   help="a model parameter as an extra state axis (Sec. 2.6.4): V_∞ and C_∞ at K values of NAME "
                   "(e.g. slope:-0.1:0.1:41 for ip2d/ranger; each value costs one region computation, ~10-30 s at "
                   "the default 41 samples)")
    p.add_argument("--strict", action="store_true", help="also compute the strict regions Ĉ_n")
    p.add_argument("--goal", choices=("upright", "still", "heading"), default="upright",
                   help="3D IP goal: upright at the target speed (any heading), stand still, or upright at the "
                   "target speed and --heading")
    p.add_argument("--heading", type=number("--heading", allow_inf=False), default=0.0,
                   help="3D IP goal heading relative to the initial one, |φ_t| <= π (goal heading)")
    p.add_argument("--min-step-time", type=number("--min-step-time", low=0, high=4.99),
                   help="3D IP: the NLPs' shortest step time t_c (default 0.1, a guard against the singular "
                   "foot swap; 0 switches it off)")
    p.add_argument("--max-stance-time", type=number("--max-stance-time", low=0, strict=True),
                   help="3D IP: the NLPs' longest stance phase (default 8, where their fixed-step RK4 stays "
                   "accurate; inf switches it off)")
    p.add_argument("--compiled", action=argparse.BooleanOptionalAction, default=None,
                   help="3D IP: the grid's NLPs as C code (built once, cached; the same grid): default the one-step "
                   "NLPs where a C compiler is found (~1.6x faster); --compiled every horizon (longer builds); "
                   "--no-compiled: interpreted")
    p.add_argument("--cold-guesses", type=integer("--cold-guesses", low=1, high=len(GUESS_GAITS)),
                   help=f"3D IP: cold guess gaits a grid state tries per horizon after the neighbour's plan "
                   f"(1..{len(GUESS_GAITS)}, default all; fewer is faster where most states lie outside)")
    p.add_argument("--mirror", action=argparse.BooleanOptionalAction, default=None,
                   help="3D IP: of two lean rows ±γ0 of a mirror-symmetric goal (upright, still, heading 0) solve the "
                   "first and read the second as its mirror image (the model is symmetric; the same grid, half the "
                   "solves; the default); --no-mirror solves every row")
    p.add_argument("--terrain", metavar="LO:HI,...", type=terrain_arg,
                   help="stepping stones (2D models): allowed foothold intervals, sorted and disjoint, numbered from 0, "
                   "e.g. 0:0.6,0.9:1.4,1.8:inf; the regions are then C_n in the (stance foot s, speed v) plane by "
                   "boundary NLPs per stone sequence (--resolution: speed slices, default 21; --n-max default 3)")
    p.add_argument("--goal-stone", type=integer("--goal-stone", low=0, high=MAX_STONES - 1),
                   help="with --terrain: the stone to reach, 0-based (default the last: cross the terrain); the speed "
                   "there in --target, or without --target in the flat model's V_∞")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the regions as JSON")
    p.add_argument("--plot", metavar="DIR", type=output_dir("--plot"), help="write figures (PNG) into DIR")
    p.set_defaults(handler=run)


def n_max_arg(text: str) -> int | str:
    """The ``--n-max`` type: ``auto`` or an integer 1..AUTO_N_MAX."""
    return "auto" if text == "auto" else integer("--n-max", low=1, high=AUTO_N_MAX)(text)


def terrain_arg(text: str) -> gs.stones.Terrain:
    """The ``--terrain`` type: stones ``LO:HI`` separated by commas."""
    try:
        return gs.stones.Terrain.parse(text)
    except gs.GaitsynthError as exc:
        raise argparse.ArgumentTypeError("--" + " ".join(str(exc).splitlines())) from None


def parse_target(texts: list[str] | None, model_name: str, model: Any = None) -> gs.regions.IntervalSet:
    """``V`` or ``LO:HI`` strings -> IntervalSet (default: the thesis' example target, or a user
    model's ``example_target``)."""
    if not texts:
        example = getattr(model, "example_target", None)
        if model_name not in EXAMPLE_TARGETS and example is None:
            raise UsageError(f"--target is required for --model {model_name} (it declares no example target: "
                             "gs.step_model(..., target=V))", literal=True)
        return gs.regions.IntervalSet.point(EXAMPLE_TARGETS[model_name]) if example is None else gs.regions.as_target(example)
    pieces = []
    for t in texts:
        try:
            vals = [float(p) for p in t.split(":")]
        except ValueError:
            raise UsageError(f"--target must be V or LO:HI with numbers, got {t!r}") from None
        if len(vals) == 1:
            vals = vals * 2
        if len(vals) != 2 or any(np.isnan(vals)):
            raise UsageError(f"--target must be V or LO:HI, got {t!r}")
        if vals[0] > vals[1]:
            raise UsageError(f"--target interval must have LO <= HI, got {t!r}")
        pieces.append(vals)
    return gs.regions.IntervalSet(pieces)


def outside_viable(target: gs.regions.IntervalSet, viable: gs.regions.RegionSequence, name: str) -> None:
    """Refuse a target outside V_∞: no state walks on from it, so "controllable to it" would
    contradict C_n ⊂ V_∞ (a usage error naming --target and V_∞)."""
    if not viable.check() and viable.limit.known:
        h = float(np.max(np.diff(viable.domain.samples)))
        inside = all(bool(viable.infinity.contains(np.array([lo, hi]), tol=h).all()) for lo, hi in target.intervals)
        if not inside:
            raise UsageError(f"--target {target} lies outside V_∞ = {viable.infinity} of {name} with these limits: "
                             "no state walks on from it (choose a target inside V_∞)")


@dataclasses.dataclass(frozen=True)
class RegionsRun:
    name: str
    model: Any
    target: gs.regions.IntervalSet
    controllable: gs.regions.RegionSequence
    viable: gs.regions.RegionSequence
    strict: gs.regions.RegionSequence | None

    @property
    def sequences(self) -> list[gs.regions.RegionSequence]:
        return [s for s in (self.controllable, self.viable, self.strict) if s is not None]

    def limits(self) -> tuple[SequenceLimit, SequenceLimit]:
        """What is known of C_∞ and V_∞, each with the bounds the other proves
        (:func:`~gaitsynth.regions.convergence.paired_limits`)."""
        c, v = self.controllable, self.viable
        h = float(np.max(np.diff(v.domain.samples)))
        viable_target = v.limit.known and self.target.issubset(v.limit.set, tol=h)   # type: ignore[arg-type]
        return paired_limits(c.limit, v.limit, c.settings.tol, target_viable=bool(viable_target))

    def checks(self) -> list[str]:
        """The failed self-checks of all sequences (C_n ⊂ V_∞ included)."""
        return (self.controllable.check(viable=self.viable) + self.viable.check()
                + (self.strict.check() if self.strict is not None else []))

    def solver(self) -> dict[str, Any]:
        """The solver statistics of all sequences together."""
        out: dict[str, Any] = {"nlp_solves": 0, "failures": 0, "infeasible": 0, "hull_fallbacks": 0,
                               "swept": 0, "sweep_fallbacks": 0, "second_start_failures": 0, "seconds": 0.0,
                               "statuses": {},
                               "failed_points": []}
        for seq in self.sequences:
            log = seq.log
            for k in ("nlp_solves", "failures", "infeasible", "hull_fallbacks", "swept", "sweep_fallbacks",
                      "second_start_failures", "seconds"):
                out[k] += log.get(k, 0)
            for k, v in log.get("statuses", {}).items():
                out["statuses"][k] = out["statuses"].get(k, 0) + v
            out["failed_points"] += log.get("failed_points", [])
        out["seconds"] = round(out["seconds"], 4)
        out["failed_points"] = out["failed_points"][:50]
        return out


def _sets_json(seq: gs.regions.RegionSequence, start: int, limit: SequenceLimit | None = None) -> dict[str, Any]:
    """X_start..X_n and ``"inf"``: X_∞ where it is known, ``null`` where it is not."""
    limit = limit or seq.limit
    out: dict[str, Any] = {str(n): seq.sets[n].to_list() for n in range(start, len(seq.sets))}
    out["inf"] = limit.set.to_list() if limit.set is not None else None
    return out


def limit_ratio(c: gs.regions.RegionSequence, limit: SequenceLimit) -> float:
    """μ(C_2)/μ(C_∞) with C_∞ as the paired limit knows it (closed by V_m, or the sequence's own)."""
    total = limit.set.measure if limit.set is not None else float("nan")
    return c.sets[min(2, c.n)].measure / total if total > 0 else float("nan")


def viable_not_controllable_measure(c: SequenceLimit, v: SequenceLimit) -> float | None:
    """μ(V_∞ \\ C_∞) (Claim A) where both limits are known, else ``None``."""
    return None if c.set is None or v.set is None else v.set.difference(c.set).measure


def undefined_claims(c: SequenceLimit, v: SequenceLimit) -> dict[str, str]:
    """Why each claim measure built on a limit that is not known is null."""
    out = {}
    if not c.known:
        out["two_step_ratio"] = out["extended_area_ratio"] = f"C_∞ not known: {c.reason}"
    if not (c.known and v.known):
        out["viable_not_controllable"] = ("C_∞" if not c.known else "V_∞") + f" not known: {(c if not c.known else v).reason}"
    return out


def model_params(model: Any) -> dict[str, Any]:
    """The model's parameters as JSON; a speed-bounded model adds its bounds to the base's."""
    if isinstance(model, gs.models.Bounded):
        return {**model_params(model.base), "v_min": model.params.v_min, "v_max": model.params.v_max}
    return dataclasses.asdict(model.params)


def regions_json(res: RegionsRun) -> dict[str, Any]:
    """The JSON document of ``gaitsynth regions`` (the keys documented in the README)."""
    c, v = res.controllable, res.viable
    ext: dict[str, Any] = {}
    area: dict[str, Any] = {}
    for name in res.model.control_names:
        regions = c.extended[name]
        block: dict[str, Any] = {"v0": c.domain.samples.tolist()}
        for n, r in enumerate(regions):
            if r is not None:
                block[str(n)] = r.to_json()
        block["inf"] = c.extended_infinity(name).to_json()
        ext[name] = block
        area[name] = {str(n): r.measure for n, r in enumerate(regions) if r is not None}
        area[name]["inf"] = c.extended_infinity(name).measure
    c_lim, v_lim = res.limits()
    undefined = undefined_claims(c_lim, v_lim)
    resolved = areas_resolved(c)
    doc: dict[str, Any] = {
        "model": res.name,
        "params": model_params(res.model),
        "target": res.target.to_list(),
        "controllable": _sets_json(c, 1, c_lim),
        "converged_at": c.converged_at,
        "extended_converged_at": c.extended_converged_at,
        "truncated": c.truncated,
        "limit": c_lim.to_json(),
        "growth": [list(b) for b in c.growth()],
        "viable": _sets_json(v, 0, v_lim),
        "viable_converged_at": v.converged_at,
        "viable_limit": v_lim.to_json(),
        "extended": ext,
        "area": area,
        "area_resolved": resolved,
        "claims": {
            "two_step_ratio": None if "two_step_ratio" in undefined else limit_ratio(c, c_lim),
            "extended_area_ratio": (None if "extended_area_ratio" in undefined or c.extended_converged_at is None
                                    else {k: extended_area_ratios(c, k) for k in res.model.control_names}),
            "viable_not_controllable": viable_not_controllable_measure(c_lim, v_lim),
        },
        "claims_undefined": undefined,
        "state_range": [c.domain.state_lo, c.domain.state_hi],
        "solver": res.solver(),
        "checks": res.checks(),
    }
    if res.strict is not None:
        doc["strict"] = _sets_json(res.strict, 0)
        doc["strict_converged_at"] = res.strict.converged_at
    return doc


def areas_resolved(seq: gs.regions.RegionSequence) -> bool:
    """Whether the state samples resolve the sets: every non-degenerate piece of C_1..C_n spans
    at least two sample spacings (otherwise the trapezoidal areas of the extended regions are
    dominated by the spacing, not by the regions)."""
    h = float(np.max(np.diff(seq.domain.samples)))
    widths = [hi - lo for s in seq.sets[1:] for lo, hi in s.intervals if hi - lo > 1e-9]
    return not widths or min(widths) >= 2 * h


def _ratio(value: float, denominator: str) -> str:
    """A ratio for the terminal; 0/0 is said, not printed as nan."""
    return f"{value:.4f}" if np.isfinite(value) else f"undefined ({denominator} = 0)"


def limit_line(sym: str, lim: SequenceLimit) -> str:
    """One line on what is known of X_∞: the set and how it is known, or its bounds."""
    if lim.known:
        how = {"converged": f"C_n stop changing at n = {lim.at}".replace("C", sym),
               "extrapolated": f"geometric limit of the ends, error <= {lim.error:.2g}",
               "bounded": lim.reason}[lim.status]
        return f"{sym}_∞ = {lim.set} ({how})"
    bounds = [f"{lim.inner} ⊂ {sym}_∞" if lim.inner is not None else "",
              f"{sym}_∞ ⊂ {lim.outer}" if lim.outer is not None else ""]
    return f"{sym}_∞ not reached by n_max = {lim.n}: " + ", ".join(b for b in bounds if b)


def regions_summary(res: RegionsRun) -> str:
    """A readable account of the run for the terminal."""
    c = res.controllable
    lines = [f"model {res.name} {res.model.params}", f"target C_0 = {res.target}"]
    for n in sorted({1, 2, 3, c.n} & set(range(c.n + 1))):
        lines.append(f"  C_{n:<3} = {c.sets[n]}")
    c_lim, v_lim = res.limits()
    lines.append("  " + limit_line("C", c_lim))
    lines.append("  μ(C_2)/μ(C_∞) = " + (_ratio(limit_ratio(c, c_lim), "μ(C_∞)") if c_lim.known
                                         else "undefined (C_∞ not known)"))
    if not areas_resolved(c):
        lines.append(f"  note: the {len(c.domain.samples)} state samples do not resolve the sets (a piece narrower than "
                     "two spacings): the extended areas below are rough; raise --resolution")
    ext_known = c_lim.known and c.extended_converged_at is not None
    for k in res.model.control_names:
        r = extended_area_ratios(c, k)
        last = "∞" if ext_known else str(c.n)
        ratio = (_ratio(r["2"], f"area(C̄_∞^{k})") if ext_known and "2" in r
                 else f"undefined (C̄_∞^{k} not reached by n_max = {c.n})")
        lines.append(f"  μ(C̄_2^{k})/μ(C̄_∞^{k}) = {ratio}   area(C̄_{last}^{k}) = {c.extended_infinity(k).measure:.6g}")
    lines.append("  " + limit_line("V", v_lim))
    if (vnc := viable_not_controllable_measure(c_lim, v_lim)) is not None:
        lines.append(f"  μ(V_∞ \\ C_∞) = {vnc:.3g}")
    else:
        lines.append("  μ(V_∞ \\ C_∞) undefined (" + ("C_∞" if not c_lim.known else "V_∞") + " not known)")
    for sym, lim in (("C", c_lim), ("V", v_lim)):
        if not lim.known:
            lines.append(f"WARNING: {sym}_∞ not reached: {lim.reason}; the claims built on it are undefined")
    if res.strict is not None:
        conv = res.strict.converged_at
        lines.append(f"  Ĉ_∞ = {res.strict.infinity} (converged at {conv})" if res.strict.limit.known
                     else f"  Ĉ_∞ not reached by n_max = {res.strict.n} (last: {res.strict.last})")
    s = res.solver()
    lines.append(f"solver: {s['nlp_solves']} NLP solves, {s['failures']} failures, "
                 f"{s['infeasible']} infeasible, {s['seconds']:.2f} s in IPOPT/SQP"
                 + (f"; {s['hull_fallbacks']} hull(s) taken from the samples after a failed NLP"
                    if s["hull_fallbacks"] else "")
                 + (f"; band ends: {s['swept']} by the sweep, {s['sweep_fallbacks']} by NLP where it found none"
                    if s["swept"] or s["sweep_fallbacks"] else ""))
    for m in res.checks():
        lines.append(f"WARNING: {m}")
    return "\n".join(lines)


def regions_figures(res: RegionsRun, out_dir: str | Path) -> list[Path]:
    """Controllable, viable (and strict) figures in the thesis layout of Figs 3.4/3.5, 4.3/4.4."""
    out = Path(out_dir)
    label = state_label(res.model)
    paths = []
    tgt = ", ".join(f"{a:g}" if a == b else f"[{a:g}, {b:g}]" for a, b in res.target.intervals)
    for kind, seq in (("controllable", res.controllable), ("viable", res.viable), ("strict", res.strict)):
        if seq is None:
            continue
        title = f"{res.name}: {kind} regions" + (f", target {tgt}" if kind != "viable" else "")
        fig, _ = sequence_figure(seq, title=title, state_label=label)
        path = out / f"{res.name}-{kind}.png"
        save_figure(fig, path)
        paths.append(path)
    return paths


def run(args: argparse.Namespace) -> int:
    model = model_from(args, user=True)
    args.label = model.name if is_user_model(args.model) else args.model    # the JSON's "model", file names
    for flag, given, what in (
            ("--min-step-time", args.min_step_time is not None, "a safeguard of its multi-step NLPs"),
            ("--max-stance-time", args.max_stance_time is not None, "a safeguard of its multi-step NLPs"),
            ("--compiled" if args.compiled else "--no-compiled", args.compiled is not None,
             "its grid's multi-step NLPs"),
            ("--cold-guesses", args.cold_guesses is not None, "the cold starts of its grid's NLPs"),
            ("--mirror" if args.mirror else "--no-mirror", args.mirror is not None, "the lean rows of its grid")):
        if given and args.model != "ip3d":
            raise UsageError(f"{flag} applies only to --model ip3d ({what})")
        if given and args.terrain is not None:
            raise UsageError(f"{flag} does not combine with --terrain (it sets --model ip3d's (γ0, v0) grid)")
    check_compiled(args.compiled)
    if args.terrain is not None or args.goal_stone is not None:
        return run_stones(args, model)
    if args.model == "ip3d":
        for flag, given in (("--state-max", args.state_max is not None), ("--strict", args.strict),
                            ("--v-min", args.v_min is not None), ("--v-max", args.v_max is not None),
                            ("--param-axis", args.param_axis is not None)):
            if given:
                raise UsageError(f"{flag} does not apply to --model ip3d (its regions are grids in the (γ0, v0) plane)")
        return run_plane(args, model)
    if args.state_max is not None and np.isfinite(model.state_box.hi[0]):
        raise UsageError(f"--state-max applies only to models with an unbounded state range (lip2d); "
                         f"{args.label}'s is [{model.state_box.lo[0]:g}, {model.state_box.hi[0]:g}]")
    if args.goal != "upright" or args.heading != 0.0:
        raise UsageError("--goal and --heading apply only to --model ip3d")
    if args.v_min is not None or args.v_max is not None:
        model = gs.models.Bounded(model, args.v_min, args.v_max)
    target = parse_target(args.target, args.label, model)
    if args.param_axis:
        return run_parameter_axis(args, model, target)
    kw = {"n_max": args.n_max or "auto", "resolution": args.resolution or 1001, "state_max": args.state_max}
    steps = auto_steps(kw["resolution"]) if kw["n_max"] == "auto" else kw["n_max"]
    check_budget(regions_estimate(args.model, kw["resolution"], steps, 3 if args.strict else 2), args.force)
    show = None if args.json != "-" else False
    check_target(model, make_domain(model, kw["resolution"], kw["state_max"]), target)   # before any work
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # failed invariants are reported below
        with Progress("viable", steps, enabled=show) as bar:
            v = gs.viable(model, progress=bar.update, **kw)
        outside_viable(target, v, args.label)
        with Progress("controllable", steps, enabled=show) as bar:
            c = gs.controllable(model, target, progress=bar.update, **kw)
        s = None
        if args.strict:
            with Progress("strict", steps, enabled=show) as bar:
                s = gs.strict(model, target, progress=bar.update, **kw)
    res = RegionsRun(args.label, model, target, c, v, s)
    emit_json(args.json, regions_json(res), indent=None)
    if args.plot:
        for path in regions_figures(res, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(regions_summary(res))
    return 0


def run_parameter_axis(args: argparse.Namespace, model: Any, target: gs.regions.IntervalSet) -> int:
    """``--param-axis``: V_∞ and C_∞ over (state, parameter), per value of the parameter."""
    if args.strict or args.state_max is not None:
        raise UsageError("--param-axis takes neither --strict nor --state-max")
    try:
        name, values = parse_axis(args.param_axis)
        base = model.base if isinstance(model, gs.models.Bounded) else model
        if isinstance(model, gs.models.Bounded):
            raise UsageError("--param-axis does not combine with --v-min/--v-max")
        with Progress(f"{name} axis", len(values), enabled=None if args.json != "-" else False) as bar:
            res = gs.regions.parameter_regions(base, name, values, target, n_max=args.n_max or "auto",
                                       resolution=args.resolution or 41, progress=bar.update)
    except gs.GaitsynthError as exc:
        raise UsageError(str(exc).replace("param-axis", "--param-axis"), literal=True) from None
    doc = {"model": args.label, "params": model_params(model), "target": target.to_list(), **res.to_json()}
    emit_json(args.json, doc, indent=None)
    if args.plot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
        res.plot(ax)
        ax.set_title(f"{args.label}: V_∞ (light) and C_∞ (dark) over {name}")
        path = Path(args.plot) / f"fig-{args.label}-{name}-axis.png"
        save_figure(fig, path)
        print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(f"model {args.label}, target {target}, {name} from {values[0]:g} to {values[-1]:g} ({len(values)} values)")
        for k, g in enumerate(res.values):
            c = res.controllable[k] if res.controllable is not None else None
            inf = "∞" if res.converged[k] else "n (last; not converged)"
            print(f"  {name} = {g:+.4g}: V_{inf} = {res.viable[k]}, C_{inf} = {c}"
                  + ("  (target held)" if res.holds_target[k] else ""))
        print(f"fatal ({name} with V_∞ = ∅): {', '.join(f'{g:g}' for g in res.values[res.fatal]) or 'none'}; "
              f"target held on {int(res.holds_target.sum())} of {len(res.values)}")
        if not res.converged.all():
            print(f"WARNING: {int((~res.converged).sum())} value(s) of {name} did not converge: their sets are the last "
                  "computed ones (JSON 'converged': false), not V_∞ and C_∞")
        for m in res.checks:
            print(f"WARNING: {m}")
    return 0


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def run_plane(args: argparse.Namespace, model: Any) -> int:
    """The 3D IP: C_n in the (γ0, v0) plane by the grid method."""
    if args.target and len(args.target) > 1 or (args.target and ":" in args.target[0]):
        raise UsageError("--target for ip3d is one speed 0 <= V <= 0.9 (the goal's v_t)")
    try:
        speed = float(args.target[0]) if args.target else 0.3
    except ValueError:
        raise UsageError(f"--target must be a number, got {args.target[0]!r}") from None
    if args.heading != 0.0 and args.goal != "heading":
        raise UsageError(f"--heading applies only to --goal heading (got --goal {args.goal})")
    if args.goal == "still":
        if args.target:
            raise UsageError("--target does not apply to --goal still (the goal is speed 0)")
        speed = 0.0
    goal = gs.mpc.Goal(args.goal, speed, args.heading)
    res = args.resolution or 13
    if res > 101:
        raise UsageError(f"--resolution for ip3d is the lean and speed samples per axis, 3..101; got {res}")
    if args.n_max == "auto":
        raise UsageError("--n-max auto applies to the 2D models; for --model ip3d give 1..8")
    n_max = args.n_max or 4
    if n_max > 8:
        raise UsageError(f"--n-max for ip3d must be in 1..8 (one NLP per step count and state), got {n_max}")
    defaults = gs.mpc.StepTimeBounds()
    bounds = gs.mpc.StepTimeBounds(
        min_step_time=defaults.min_step_time if args.min_step_time is None else args.min_step_time,
        max_stance_time=defaults.max_stance_time if args.max_stance_time is None else args.max_stance_time)
    if not model.params.t_min < bounds.max_stance_time:
        raise UsageError(f"--t-min must be < {bounds.max_stance_time:g} (the longest stance phase the 3D NLPs "
                         f"consider, --max-stance-time), got {model.params.t_min:g}")
    check_budget(plane_estimate(res, n_max), args.force)
    gammas = -0.6 + (np.arange(res) + 0.5) * 1.2 / res
    speeds = (np.arange(res) + 0.5) / res
    mirror = args.mirror is not False
    cold_guesses = args.cold_guesses or len(GUESS_GAITS)
    rows = len(solved_rows(model, goal, gammas, mirror))
    with Progress("ip3d regions", rows, enabled=None if args.json != "-" else False) as bar:
        k = iter(range(1, rows + 1))
        grid = gs.plane_regions(model, goal, n_max=n_max, gammas=gammas, speeds=speeds,
                                progress=lambda _: bar.update(next(k, rows)), bounds=bounds, compiled=args.compiled,
                                mirror=mirror, cold_guesses=cold_guesses)
    assert isinstance(grid, gs.mpc.PlaneGrid)
    # converged_at: the smallest m with C_m = C_{m+1} (as for the 2D models)
    n_conv = next((n - 1 for n in range(2, n_max + 1) if np.array_equal(grid.mask(n), grid.mask(n - 1))), None)
    doc = {"model": "ip3d", "params": dataclasses.asdict(model.params),
           "goal": {"kind": goal.kind, "speed": goal.speed, "heading": goal.heading},
           "nlp_bounds": {"min_step_time": bounds.min_step_time,
                          "max_stance_time": _finite_or_none(bounds.max_stance_time)},
           "cold_guesses": cold_guesses,
           "target": [[goal.speed, goal.speed]], "state_names": list(model.state_names), **grid.to_json(),
           "controllable": {str(n): grid.mask(n).tolist() for n in range(1, n_max + 1)}, "converged_at": n_conv}
    emit_json(args.json, doc, indent=None)
    if args.plot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(5, 4), constrained_layout=True)
        grid.plot(ax)
        ax.legend(fontsize=7)
        path = Path(args.plot) / f"fig-ip3d-{goal.kind}-Cn.png"
        save_figure(fig, path)
        print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(f"3D IP, goal {goal.label()}: " + ", ".join(f"μ(C_{n}) = {grid.area(n):.4f}" for n in range(1, n_max + 1))
              + " (inner bounds)")
        print(f"  {grid.undecided} grid state(s) in V_0 without a plan within {n_max} steps: undecided (the NLPs are "
              f"local; none is proved outside), {grid.unresolved} of them after a solver failure")
    return 0


STONE_MODELS = ("ip2d", "lip2d", "ranger")


def run_stones(args: argparse.Namespace, model: Any) -> int:
    """``--terrain``: C_n of a stepping-stone goal in the (s, v) plane (plane-regions JSON)."""
    if args.terrain is None:
        raise UsageError("--goal-stone needs --terrain (the stones, e.g. --terrain 0:0.6,0.9:1.4,1.8:inf)")
    if args.model not in STONE_MODELS:
        raise UsageError(f"--terrain applies only to --model {', '.join(STONE_MODELS)} (2D models with a step length), "
                         f"not {args.model}")
    for flag, given in (("--strict", args.strict), ("--param-axis", args.param_axis is not None),
                        ("--v-min", args.v_min is not None), ("--v-max", args.v_max is not None),
                        ("--goal", args.goal != "upright"), ("--heading", args.heading != 0.0)):
        if given:
            raise UsageError(f"{flag} does not combine with --terrain")
    if args.state_max is not None and np.isfinite(model.state_box.hi[0]):
        raise UsageError(f"--state-max applies only to models with an unbounded state range (lip2d); "
                         f"{args.model}'s is [{model.state_box.lo[0]:g}, {model.state_box.hi[0]:g}]")
    terrain: gs.stones.Terrain = args.terrain
    k = terrain.n_stones - 1 if args.goal_stone is None else args.goal_stone
    if k >= terrain.n_stones:
        raise UsageError(f"--goal-stone must be in 0..{terrain.n_stones - 1} (the terrain has {terrain.n_stones} "
                         f"stone(s), numbered from 0), got {k}")
    if args.n_max == "auto":
        raise UsageError("--n-max auto does not combine with --terrain; give 1..8")
    n_max = args.n_max or 3
    if n_max > 8:
        raise UsageError(f"--n-max with --terrain must be in 1..8 (the stone sequences grow with n), got {n_max}")
    slices = args.resolution or 21
    if slices > 201:
        raise UsageError(f"--resolution with --terrain is the number of speed slices, 3..201; got {slices}")
    target = parse_target(args.target, args.model) if args.target else None
    domain = make_domain(model, 3, args.state_max)
    if target is not None:
        check_target(model, domain, target)
    lo, hi = domain.state_lo, domain.state_hi
    speeds = lo + (hi - lo) * (np.arange(slices) + 0.5) / slices
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # failed invariants are reported below
        res = gs.stones.stepping_stones(model, terrain, k, target, n_max=n_max, speeds=speeds, state_max=args.state_max)
    doc = {"model": args.model, "params": model_params(model), **res.to_json()}
    doc["model"] = args.model
    emit_json(args.json, doc, indent=None)
    if args.plot:
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
        res.plot(ax)
        path = Path(args.plot) / f"fig-{args.model}-stones-goal{k}.png"
        save_figure(fig, path)
        print(f"wrote {path}", file=sys.stderr)
    if args.json != "-":
        print(stones_summary(res, args.model))
    return 0


def stones_summary(res: gs.stones.SteppingStones, name: str) -> str:
    """A readable account of a stepping-stone run."""
    tgt = str(res.target) + ("" if res.target_given else " (the flat V_∞)")
    lines = [f"model {name} {res.model.params}", f"terrain {res.terrain} (stones 0..{res.terrain.n_stones - 1}); "
             f"goal: stone {res.goal_stone} {res.terrain.stones[res.goal_stone]} with speed in {tgt}",
             f"  s range [{res.s_range[0]:g}, {res.s_range[1]:g}], {len(res.speeds)} speed slices"]
    for n in range(1, res.n_max + 1):
        lines.append(f"  μ(C_{n}) = {res.area(n):.4f}  (speed slices with a state in C_{n}: "
                     f"{int(res.speed_projection(n).sum())} of {len(res.speeds)})")
    conv = res.converged_at
    lines.append(f"  C_n stop changing at n = {conv}" if conv is not None else f"  not converged by n_max = {res.n_max}")
    log = res.log
    lines.append(f"solver: {log.get('nlp_solves', 0)} NLP solves over {log.get('sequences', 0)} (slice, stone sequence) "
                 f"pairs, {len(res.solver_failures)} failures, {log.get('seconds', 0):.2f} s")
    if res.agreement is not None:
        a = res.agreement
        lines.append(f"grid cross-check: {a['agree']} states agree, {a['grid_only']} only the grid reaches, "
                     f"{a['nlp_only']} only the NLPs reach, {a['near_boundary']} near a boundary (skipped)")
    for m in res.check():
        lines.append(f"WARNING: {m}")
    return "\n".join(lines)
