"""The report of a 2D region computation (what ``gaitsynth regions`` prints and writes): the sets
and their limits as JSON, the claims built on C_∞ and V_∞ (null with a reason where a limit is
not known), the terminal summary and the figures."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

import gaitsynth as gs

from .plots import save_figure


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

    def limits(self) -> tuple[gs.regions.SequenceLimit, gs.regions.SequenceLimit]:
        """What is known of C_∞ and V_∞, each with the bounds the other proves
        (:func:`~gaitsynth.regions.convergence.paired_limits`)."""
        c, v = self.controllable, self.viable
        h = float(np.max(np.diff(v.domain.samples)))
        viable_target = v.limit.known and self.target.issubset(v.limit.set, tol=h)   # type: ignore[arg-type]
        tol = c.settings.tol if isinstance(c.settings, gs.regions.RegionSettings) else gs.regions.RegionSettings().tol
        return gs.regions.paired_limits(c.limit, v.limit, tol, target_viable=bool(viable_target))

    def checks(self) -> list[str]:
        """The failed self-checks of all sequences (C_n ⊂ V_∞ included)."""
        return (self.controllable.check(viable=self.viable) + self.viable.check()
                + (self.strict.check() if self.strict is not None else []))

    def solver(self) -> dict[str, Any]:
        """The solver statistics of all sequences together."""
        total = gs.regions.SolverLog()
        for seq in self.sequences:
            total = total + gs.regions.SolverLog.from_summary(seq.log)
        return total.summary()


def _sets_json(seq: gs.regions.RegionSequence, start: int, limit: gs.regions.SequenceLimit | None = None) -> dict[str, Any]:
    """X_start..X_n and ``"inf"``: X_∞ where it is known, ``null`` where it is not."""
    limit = limit or seq.limit
    out: dict[str, Any] = {str(n): seq.sets[n].to_list() for n in range(start, len(seq.sets))}
    out["inf"] = limit.set.to_list() if limit.set is not None else None
    return out


def limit_ratio(c: gs.regions.RegionSequence, limit: gs.regions.SequenceLimit) -> float:
    """μ(C_2)/μ(C_∞) with C_∞ as the paired limit knows it (closed by V_m, or the sequence's own)."""
    total = limit.set.measure if limit.set is not None else float("nan")
    return c.sets[min(2, c.n)].measure / total if total > 0 else float("nan")


def viable_not_controllable_measure(c: gs.regions.SequenceLimit, v: gs.regions.SequenceLimit) -> float | None:
    """μ(V_∞ \\ C_∞) (Claim A) where both limits are known, else ``None``."""
    return None if c.set is None or v.set is None else v.set.difference(c.set).measure


def undefined_claims(c: gs.regions.SequenceLimit, v: gs.regions.SequenceLimit) -> dict[str, str]:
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
                                    else {k: gs.regions.extended_area_ratios(c, k) for k in res.model.control_names}),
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


def limit_line(sym: str, lim: gs.regions.SequenceLimit) -> str:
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
        r = gs.regions.extended_area_ratios(c, k)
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
    label = gs.regions.state_label(res.model)
    paths = []
    tgt = ", ".join(f"{a:g}" if a == b else f"[{a:g}, {b:g}]" for a, b in res.target.intervals)
    for kind, seq in (("controllable", res.controllable), ("viable", res.viable), ("strict", res.strict)):
        if seq is None:
            continue
        title = f"{res.name}: {kind} regions" + (f", target {tgt}" if kind != "viable" else "")
        fig, _ = gs.regions.sequence_figure(seq, title=title, state_label=label)
        path = out / f"{res.name}-{kind}.png"
        save_figure(fig, path)
        paths.append(path)
    return paths
