"""`gaitsynth regions`: controllable, viable (and strict) region sequences of a 2D model, their
extended regions, claim measures, a terminal summary, JSON, and figures."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from ..models import StepModel
from ..models.ranger import NOMINAL_VELOCITY
from ..regions.measures import extended_area_ratios, two_step_ratio, viable_not_controllable
from ..regions.sequences import RegionEngine, RegionSequence, RegionSettings
from ..regions.sets import IntervalSet

from .plots import STATE_LABEL, save_figure, sequence_figure
from .progress import Progress

__all__ = ["default_target", "RegionsResult", "compute_regions", "regions_json", "regions_summary",
           "regions_figures", "parse_target"]

EXAMPLE_TARGETS = {"ip2d": 0.3, "lip2d": 0.3, "ranger": NOMINAL_VELOCITY}
"""The thesis' example targets: 0.3 (eqs 3.17, 4.16) and Ranger's nominal speed (6.2a)."""


def default_target(model_name: str) -> IntervalSet:
    return IntervalSet.point(EXAMPLE_TARGETS[model_name])


def parse_target(texts: list[str] | None, model_name: str) -> IntervalSet:
    """``V`` or ``LO:HI`` strings -> IntervalSet; ``ValueError`` names the bad one."""
    if not texts:
        return default_target(model_name)
    pieces = []
    for t in texts:
        parts = t.split(":")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"--target must be V or LO:HI with numbers, got {t!r}") from None
        if len(vals) == 1:
            vals = vals * 2
        if len(vals) != 2 or any(np.isnan(vals)):
            raise ValueError(f"--target must be V or LO:HI, got {t!r}")
        if vals[0] > vals[1]:
            raise ValueError(f"--target interval must have LO <= HI, got {t!r}")
        pieces.append(vals)
    return IntervalSet(pieces)


@dataclasses.dataclass(frozen=True)
class RegionsResult:
    name: str          # the model's command-line name (Ranger is an IP2D preset)
    model: StepModel
    target: IntervalSet
    controllable: RegionSequence
    viable: RegionSequence
    strict: RegionSequence | None
    solver: dict[str, Any]


def compute_regions(model: StepModel, target: IntervalSet, settings: RegionSettings, *,
                    strict: bool = False, progress: bool = True, name: str | None = None
                    ) -> RegionsResult:
    """All sequences with one engine (the NLP is built once)."""
    engine = RegionEngine(model, settings)
    engine.check_target(target)
    n_max = settings.n_max
    with Progress("controllable", n_max, enabled=None if progress else False) as bar:
        c = engine.controllable(target, progress=bar.update)
        bar.update(n_max)
    with Progress("viable", n_max, enabled=None if progress else False) as bar:
        v = engine.viable(progress=bar.update)
        bar.update(n_max)
    s = None
    if strict:
        with Progress("strict", n_max, enabled=None if progress else False) as bar:
            s = engine.strict(target, progress=bar.update)
            bar.update(n_max)
    return RegionsResult(name or model.name, model, target, c, v, s, engine.log.summary())


def _sets_json(seq: RegionSequence, start: int) -> dict[str, Any]:
    out = {str(n): seq.sets[n].to_list() for n in range(start, len(seq.sets))}
    out["inf"] = seq.infinity.to_list()
    return out


def regions_json(res: RegionsResult) -> dict[str, Any]:
    """The JSON document of `gaitsynth regions` (keys of the regions issue, and more)."""
    c, v = res.controllable, res.viable
    ext: dict[str, Any] = {}
    area: dict[str, Any] = {}
    for name in res.model.control_names:
        regions = c.extended[name]
        block: dict[str, Any] = {"v0": c.domain.samples.tolist()}
        for n, r in enumerate(regions):
            if r is not None:
                block[str(n)] = r.to_json()
        block["inf"] = regions[-1].to_json()  # type: ignore[union-attr]
        ext[name] = block
        area[name] = {str(n): r.measure for n, r in enumerate(regions) if r is not None}
        area[name]["inf"] = regions[-1].measure  # type: ignore[union-attr]
    lo_est, hi_est = c.limit_estimate()
    doc: dict[str, Any] = {
        "model": res.name,
        "params": dataclasses.asdict(res.model.params),
        "target": res.target.to_list(),
        "controllable": _sets_json(c, 1),
        "converged_at": c.converged_at,
        "extended_converged_at": c.extended_converged_at,
        "truncated": c.truncated,
        "limit_estimate": {"lo": lo_est, "hi": hi_est},
        "growth": [list(b) for b in c.growth()],
        "viable": _sets_json(v, 0),
        "viable_converged_at": v.converged_at,
        "extended": ext,
        "area": area,
        "claims": {
            "two_step_ratio": two_step_ratio(c),
            "extended_area_ratio": {k: extended_area_ratios(c, k) for k in res.model.control_names},
            "viable_not_controllable": viable_not_controllable(v, c),
        },
        "state_range": [c.domain.state_lo, c.domain.state_hi],
        "solver": res.solver,
    }
    if res.strict is not None:
        doc["strict"] = _sets_json(res.strict, 0)
        doc["strict_converged_at"] = res.strict.converged_at
    return doc


def regions_summary(res: RegionsResult) -> str:
    """A readable account of the run for the terminal."""
    c, v = res.controllable, res.viable
    lines = [f"model {res.name} {res.model.params}",
             f"target C_0 = {res.target}"]
    show = sorted({1, 2, 3, c.n} & set(range(c.n + 1)))
    for n in show:
        lines.append(f"  C_{n:<3} = {c.sets[n]}")
    if c.truncated:
        lines.append(f"  C_n reached the end of the computed state range ({c.domain.state_hi:g}) at "
                     f"n = {c.n}: not converged, it grows (upper ends: "
                     + ", ".join(f"{b[1]:.4g}" for b in c.growth()[1:]) + ")")
    elif c.converged_at is None:
        lo, hi = c.limit_estimate()
        lines.append(f"  not converged by n_max = {c.n}; Aitken estimate of the limit: [{lo:.6g}, {hi:.6g}]")
    else:
        lines.append(f"  C_∞ = C_{c.converged_at} = {c.infinity}  "
                     f"(extended regions stop changing at n = {c.extended_converged_at})")
    lines.append(f"  μ(C_2)/μ(C_∞) = {two_step_ratio(c):.4f}")
    for k in res.model.control_names:
        r = extended_area_ratios(c, k)
        lines.append(f"  μ(C̄_2^{k})/μ(C̄_∞^{k}) = {r.get('2', float('nan')):.4f}   "
                     f"area(C̄_∞^{k}) = {c.extended[k][-1].measure:.6g}")  # type: ignore[union-attr]
    lines.append(f"  V_∞ = {v.infinity} (V_n stops changing at n = {v.converged_at});  "
                 f"μ(V_∞ \\ C_∞) = {viable_not_controllable(v, c):.3g}")
    if res.strict is not None:
        lines.append(f"  Ĉ_∞ = {res.strict.infinity} (converged at {res.strict.converged_at})")
    s = res.solver
    lines.append(f"solver: {s['nlp_solves']} NLP solves, {s['failures']} failures, "
                 f"{s['infeasible']} infeasible, {s['seconds']:.2f} s in IPOPT/SQP")
    return "\n".join(lines)


def regions_figures(res: RegionsResult, out_dir: str | Path, *, prefix: str = "") -> list[Path]:
    """Controllable and viable figures (thesis layout of Figs 3.4/3.5, 4.3/4.4)."""
    out = Path(out_dir)
    label = STATE_LABEL.get(res.name, "state")
    paths = []
    tgt = ", ".join(f"{a:g}" if a == b else f"[{a:g}, {b:g}]" for a, b in res.target.intervals)
    for kind, seq in (("controllable", res.controllable), ("viable", res.viable), ("strict", res.strict)):
        if seq is None:
            continue
        title = f"{res.name}: {kind} regions" + (f", target {tgt}" if kind != "viable" else "")
        fig, _ = sequence_figure(seq, title=title, state_label=label)
        p = out / f"{prefix}{res.name}-{kind}.png"
        save_figure(fig, p)
        paths.append(p)
    return paths
