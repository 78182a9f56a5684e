"""Beyond the thesis (Sec. 2.2.2 carried to its end): the robustness limit of Ranger's IP proxy,
the robust viability kernel K(m) shrinking to it, and the thesis controller measured against it.

The limits M*_v, M*_x, M*_p (clipped and failing push-offs) come from the brute-force robust
grid engine; M*_v also from the boundary NLPs, as the independent check.  The thesis controller's
guaranteed tolerance comes from its closed-loop robust invariant set, its simulated one from the
random-sign runs of Sec. 6.3; both are reported as fractions of M*.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np

import gaitsynth as gs

from .. import work
from ..regions.robust import PushoffRule
from .claims import StudyOutput, check, claim
from .plots import Figures

__all__ = ["run"]

KINDS: tuple[tuple[str, PushoffRule], ...] = (("v", "clip"), ("x", "clip"), ("p", "clip"), ("p", "fail"))


def _key(kind: str, rule: str) -> str:
    return kind if rule == "clip" else f"{kind}-fail"


def _most_robust(ctx: gs.synthesis.DesignContext, kind: str, search: gs.robust.MostRobustSettings, steps: int, seeds: int
                 ) -> tuple[gs.robust.MostRobust, float]:
    """The most robust controller of the thesis family for one noise kind and its simulated threshold."""
    best = gs.robust.most_robust_controller(ctx, kind, settings=search)
    return best, gs.robust.simulated_threshold(ctx, best.controller, kind, steps=steps, seeds=seeds)


@dataclasses.dataclass(frozen=True, kw_only=True)
class RobustStudySettings:
    """The robustness study's resolutions (``quick()``: coarser, the same code paths): the design
    regions' samples, the robust grid engine's nodes, the limits' bisection tolerance and the grid
    engine's sweep, the boundary-NLP limit's samples, the guaranteed tolerance's cells, the most
    robust search and the simulated thresholds' steps and seeds."""

    resolution: int = 401
    grid: gs.regions.GridSettings = gs.regions.GridSettings(state_points=401, control_points=(181, 121))
    tol: float = 1e-4
    grid_sweep: int = 10
    nlp_resolution: int = 21
    guarantee_cells: int = 4000
    search: gs.robust.MostRobustSettings = gs.robust.MostRobustSettings()
    steps: int = 10_000
    seeds: int = 3

    @classmethod
    def quick(cls) -> RobustStudySettings:
        return cls(resolution=201, grid=gs.regions.GridSettings(state_points=201, control_points=(61, 41)), tol=1e-3,
                   grid_sweep=6, nlp_resolution=11, guarantee_cells=2000,
                   search=gs.robust.MostRobustSettings(samples=4, starts=1, max_evaluations=30), steps=1000, seeds=2)


def run(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None,
        executor: Executor | None = None) -> StudyOutput:
    """The study's figures (into ``out_dir``), claims and checks.  ``executor``: where its
    independent computations (limits, tolerances, searches per noise kind) run (serial by
    default; the results are the same)."""
    work.check_executor(executor)
    model = gs.ranger()
    s = RobustStudySettings.quick() if quick else RobustStudySettings()
    ctx = gs.design_context(model, resolution=s.resolution)
    ctl = gs.thesis_controller(ctx)
    nominal = ctx.gait.v
    grid = s.grid
    cell = float(model.state_box.hi[0] if np.isfinite(model.state_box.hi[0]) else 0.9) / (grid.state_points - 1)
    tol = s.tol
    guarantee = gs.robust.GuaranteeSettings(cells=s.guarantee_cells)
    search = dataclasses.replace(s.search, final=guarantee)
    steps, seeds = s.steps, s.seeds
    # independent jobs (through ``executor`` if given), the longest first
    jobs: list[tuple[str, Callable[[], Any]]] = [
        (f"most robust controller for m_{kind}", functools.partial(_most_robust, ctx, kind, search, steps, seeds))
        for kind in "vxp"]
    jobs += [(f"robustness limit M*_{_key(kind, rule)} (grid)", functools.partial(
        gs.robust.robustness_limit, model, kind, nominal=nominal, pushoff=rule,
        settings=gs.robust.LimitSettings(engine="grid", grid=grid, tol=tol, sweep=s.grid_sweep))) for kind, rule in KINDS]
    jobs.append(("robustness limit M*_v (boundary NLPs)", functools.partial(
        gs.robust.robustness_limit, model, "v", nominal=nominal,
        settings=gs.robust.LimitSettings(resolution=s.nlp_resolution, tol=tol, sweep=0))))
    for kind, rule in KINDS:
        jobs.append((f"thesis controller: guaranteed m_{_key(kind, rule)}", functools.partial(
            gs.robust.guaranteed_tolerance, model, ctl, kind, nominal, pushoff=rule, settings=guarantee)))
    simulated_job: dict[PushoffRule, str] = {r: f"thesis controller: simulated thresholds ({r})" for r in ("clip", "fail")}
    for each_rule, label in simulated_job.items():   # the kinds of one rule in one bisection (each kind's value alone)
        kinds = tuple(kind for kind, r in KINDS if r == each_rule)
        jobs.append((label, functools.partial(gs.robust.simulated_thresholds, ctx, ctl, kinds, pushoff=each_rule,
                                              steps=steps, seeds=seeds)))
    results = dict(zip([label for label, _ in jobs],
                       work.run_jobs(executor, [job for _, job in jobs],
                                     lambda k: progress(f"{jobs[k - 1][0]}: done")), strict=True))
    limits: dict[str, gs.robust.RobustnessLimit] = {
        _key(kind, rule): results[f"robustness limit M*_{_key(kind, rule)} (grid)"] for kind, rule in KINDS}
    nlp_v = results["robustness limit M*_v (boundary NLPs)"]
    guaranteed: dict[str, gs.robust.GuaranteedTolerance] = {
        _key(kind, rule): results[f"thesis controller: guaranteed m_{_key(kind, rule)}"] for kind, rule in KINDS}
    simulated: dict[str, float] = {_key(kind, rule): results[simulated_job[rule]][kind] for kind, rule in KINDS}
    best: dict[str, gs.robust.MostRobust] = {}
    best_simulated: dict[str, float] = {}
    for kind in "vxp":
        best[kind], best_simulated[kind] = results[f"most robust controller for m_{kind}"]

    figures = Figures(out_dir)
    figures.save(_kernel_figure(limits, guaranteed), "robust-kernel",
                 "robust viability kernels K(m) against the noise bound, the limits M* and the thesis "
                 "controller's guaranteed tolerance")

    claims = []
    for kind, rule in KINDS:
        key = _key(kind, rule)
        lim, g, sim = limits[key], guaranteed[key], simulated[key]
        label = {"v": "velocity noise m_v (6.15a)", "x": "step-size noise m_x (6.15b)",
                 "p": "push-off noise m_p (6.15c)"}[kind] + ("" if rule == "clip" or kind != "p" else ", negative push-off fails")
        first = _key(kind, "clip")          # the other push-off rule giving the same limit is a what-if of it
        same = f"robust-Mstar-{first}" if key != first and limits[first].M_star == lim.M_star else None
        claims.append(claim(f"robust-Mstar-{key}", "2.2.2", f"robustness limit M* (K(m) non-empty) for {label}", None,
                           lim.M_star, resolution=lim.bracket[1] - lim.bracket[0], same_as=same,
                           explain="bracket {lo:.5f}..{hi:.5f} (the grid resolves the noise to {res:.4f}); "
                           "K(M*) spans {klo:.4f}..{khi:.4f}; {evals:.0f} kernels ({undecided:.0f} undecided) on "
                           "{n:.0f} grid states",
                           values={"lo": lim.bracket[0], "hi": lim.bracket[1], "evals": float(len(lim.evaluations)),
                                   "undecided": float(lim.undecided), "n": float(grid.state_points),
                                   "res": float(lim.log.get("noise_resolution", float("nan"))),
                                   "klo": _ends(lim.kernel())[0], "khi": _ends(lim.kernel())[1]}))
        nominal_limit = lim.M_star_nominal if lim.M_star_nominal is not None else float("nan")
        nominal_same = (same or f"robust-Mstar-{key}") if nominal_limit == lim.M_star else None
        claims.append(claim(f"robust-Mstar-nominal-{key}", "2.2.2",
                            f"largest {label} whose kernel still holds the nominal gait", None, nominal_limit,
                            explain="nominal θ̇* = {v:.2f}", values={"v": nominal}, same_as=nominal_same,
                            resolution=(lim.bracket_nominal[1] - lim.bracket_nominal[0]) if lim.bracket_nominal else None))
        claims.append(claim(f"robust-thesis-guaranteed-{key}", "6.3",
                            f"thesis controller's guaranteed tolerance to {label} (closed-loop robust invariant set)",
                            None, g.m, resolution=g.bracket[1] - g.bracket[0], explain="random-sign simulation {sim:.4f}; M/M* = {ratio:.3f}, "
                            "simulated/M* = {sratio:.3f}; invariant set at it spans {ilo:.4f}..{ihi:.4f}",
                            values={"sim": sim, "ratio": g.m / lim.M_star, "sratio": sim / lim.M_star,
                                    "ilo": _ends(g.invariant)[0], "ihi": _ends(g.invariant)[1]}))
        claims.append(claim(f"robust-thesis-ratio-{key}", "new", f"thesis controller's M/M* for {label}", None,
                            g.m / lim.M_star))
    for kind in "vxp":
        b, lim = best[kind], limits[kind]
        params = b.controller.to_json()["params"]
        claims.append(claim(f"robust-best-guaranteed-{kind}", "new",
                            f"guaranteed tolerance to m_{kind} of the most robust controller of the thesis family "
                            "(6.10 + 6.12 tuned for it)", None, b.guaranteed.m,
                            resolution=b.guaranteed.bracket[1] - b.guaranteed.bracket[0],
                            explain="M/M* = {ratio:.3f} against the thesis controller's {tratio:.3f} ({gain:.2f} times its "
                            "tolerance); "
                            "random-sign simulation {sim:.4f}; α_L = {aL:.3f}, α_R = {aR:.3f}, α_p = {ap:.3f}, "
                            "p_0 = {p0:.3f}, β_p = {bp:.3f}; {lost:.0f} of the {ev:.0f} parameter sets evaluated in the "
                            "search lose the nominal gait without noise (scored 0, listed in the study's JSON)",
                            values={"lost": float(b.log["nominal_lost"]), "ev": float(b.evaluations),
                                    "ratio": b.guaranteed.m / lim.M_star, "tratio": b.thesis.m / lim.M_star,
                                    "gain": b.gain, "sim": best_simulated[kind], "aL": params["alpha_left"],
                                    "aR": params["alpha_right"], "ap": params["alpha_p"], "p0": params["p0"],
                                    "bp": params["beta_p"]}))
        claims.append(claim(f"robust-best-ratio-{kind}", "new",
                            f"M/M* of the most robust controller of the family for m_{kind}", None,
                            b.guaranteed.m / lim.M_star))
    pmax = float(model.control_box.hi[model.control_names.index("p")])
    claims.append(claim("robust-Mstar-v-nlp", "2.2.2", "robustness limit M*_v by the boundary NLPs (the grid's check)",
                        None, nlp_v.M_star, explain="grid {grid:.5f}; the push-off limit p_max = {pmax:.2f}",
                        values={"grid": limits["v"].M_star, "pmax": pmax}))

    checks = [check("robust-nlp-grid-v", "M*_v by the NLPs and by the grid agree within a grid cell and the brackets",
                    max(0.0, abs(nlp_v.M_star - limits["v"].M_star) - cell - 2 * tol), 0.0)]
    for key, lim in limits.items():
        g = guaranteed[key]
        top = lim.bracket_nominal[1] if lim.bracket_nominal is not None else lim.bracket[1]
        checks.append(check(f"robust-guaranteed-below-limit-{key}",
                            f"the thesis controller's guaranteed tolerance does not exceed M*_nominal ({key}), "
                            "to a grid cell", max(0.0, g.m - top - cell), 0.0))
        if key in best:
            checks.append(check(f"robust-best-below-limit-{key}", f"the most robust controller's guaranteed "
                                f"tolerance does not exceed M*_nominal ({key}), to a grid cell",
                                max(0.0, best[key].guaranteed.m - top - cell), 0.0))
            checks.append(check(f"robust-best-below-simulated-{key}", "its guaranteed tolerance does not exceed its "
                                f"random-sign simulated one ({key}), to the bisection tolerances",
                                max(0.0, best[key].guaranteed.m - best_simulated[key] - 5e-4), 0.0))
        checks.append(check(f"robust-nested-{key}", f"the kernels K(m) are nested in m ({key})",
                            float(_nesting_violations(lim)), 0.0))
    zero = gs.viable(model, engine="grid", grid=grid, noise=gs.Noise.of("x", 0.0))
    nominal_grid = gs.viable(model, engine="grid", grid=grid)
    checks.append(check("robust-zero-noise", "the kernel at m = 0 is the nominal V_∞ (grid)",
                        zero.infinity.hausdorff(nominal_grid.infinity), 1e-12))

    summary = (f"M*_v = {limits['v'].M_star:.4f}, M*_x = {limits['x'].M_star:.4f}, M*_p = {limits['p'].M_star:.4f}; "
               f"thesis controller M/M*: v {guaranteed['v'].m / limits['v'].M_star:.2f}, "
               f"x {guaranteed['x'].m / limits['x'].M_star:.2f}, p {guaranteed['p'].m / limits['p'].M_star:.2f}; "
               f"most robust of its family: v {best['v'].guaranteed.m / limits['v'].M_star:.2f}, "
               f"x {best['x'].guaranteed.m / limits['x'].M_star:.2f}, p {best['p'].guaranteed.m / limits['p'].M_star:.2f}")
    meta: dict[str, Any] = {
        "limits": {k: {"M_star": v.M_star, "bracket": list(v.bracket), "M_star_nominal": v.M_star_nominal,
                       "kernel": v.kernel().intervals.tolist(), "log": v.log} for k, v in limits.items()},
        "nlp_v": {"M_star": nlp_v.M_star, "bracket": list(nlp_v.bracket), "log": nlp_v.log},
        "thesis_controller": {k: {"guaranteed": g.m, "simulated": simulated[k], "ratio": g.m / limits[k].M_star,
                                  "invariant": g.invariant.intervals.tolist()} for k, g in guaranteed.items()},
        "most_robust": {k: {"guaranteed": b.guaranteed.m, "simulated": best_simulated[k],
                            "ratio": b.guaranteed.m / limits[k].M_star, "params": b.controller.to_json()["params"],
                            "evaluations": b.evaluations, "nominal_lost": b.log["nominal_lost"],
                            "nominal_lost_params": b.log["nominal_lost_params"]} for k, b in best.items()}}
    arrays = {f"kernel_m_{k}": np.array([e.m for e in v.evaluations]) for k, v in limits.items()}
    return StudyOutput("robust", "Sec. 2.2.2 (extension): the robustness limit", summary, list(figures), claims,
                       arrays, meta, checks)


def _ends(s: gs.regions.IntervalSet) -> tuple[float, float]:
    return (float(s.intervals[0, 0]), float(s.intervals[-1, 1])) if not s.is_empty else (float("nan"), float("nan"))


def _nesting_violations(lim: gs.robust.RobustnessLimit) -> int:
    """Pairs of converged kernels K(m1), K(m2), m1 < m2, where K(m2) is not inside K(m1)."""
    done = sorted((e for e in lim.evaluations if e.converged), key=lambda e: e.m)
    bad = 0
    for a, b in zip(done, done[1:]):
        if b.kernel.is_empty:
            continue
        probe = np.concatenate([np.linspace(lo, hi, 25) for lo, hi in b.kernel.intervals])
        bad += int(not a.kernel.contains(probe, tol=1e-9).all())
    return bad


def _kernel_figure(limits: dict[str, gs.robust.RobustnessLimit], guaranteed: dict[str, gs.robust.GuaranteedTolerance]) -> Any:
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(limits), figsize=(4.2 * len(limits), 3.8), constrained_layout=True, sharey=True)
    for ax, (key, lim) in zip(np.atleast_1d(axes), limits.items()):
        lim.plot(ax)
        ax.axvline(guaranteed[key].m, color="C1", ls="-.", label=f"thesis controller {guaranteed[key].m:.4f}")
        ax.set_title(f"K(m), noise on {key}", fontsize=10)
        ax.legend(fontsize=7)
    return fig
