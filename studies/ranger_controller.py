"""Study "controller": the thesis controller for Ranger derived from the regions, its
convergence, margins and energy (Sec. 6.2, App. D.3), and its noise robustness (Sec. 6.3):
Figs 6.3-6.8 and D.2 with their claims.  Also the engines of `gaitsynth synthesize` and
`gaitsynth robustness`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import matplotlib.pyplot as plt
import numpy as np

from ..regions.targets import TargetRegions, target_regions
from ..synthesis import (
    Controller,
    DesignContext,
    best_relative_error,
    controller_metrics,
    design_context,
    fit_step_time_slope,
    min_tcot,
    pushoff_interval,
    relative_error,
    simulate,
    thesis_controller,
    threshold,
)
from ..synthesis.robustness import RobustnessSettings, robustness, survival
from ..synthesis.simulate import NEGATIVE_VELOCITY, THRESHOLD_DEPTH, basin
from ..synthesis.speed_control import (
    SpeedFamily,
    SpeedLookup,
    speed_family,
)
from ..synthesis.tracking import MAX_JUMP_TOL, TrackingReport, speed_tracking
from .claims import Claim, StudyOutput, claim
from .plots import Figures, save_figure

__all__ = ["run", "run_pareto", "pareto_figure", "fig_6_3", "fig_6_4", "target_plane", "target_claims",
           "speed_controllers", "speed_claims", "design_claims", "LOOKUP_NODES"]

V_LABEL = r"midstance velocity $\dot\theta_0$"


# -- the target speed as an axis (Sec. 6.5) ----------------------------------------------------------
@dataclasses.dataclass(frozen=True, kw_only=True)
class ControllerStudySettings:
    """The controller study's resolutions (``quick()``: coarser, the same code paths): the design
    regions' samples, the noise thresholds' runs, the 1-D scans' points, the recovery runs, and
    the target-speed plane's targets and samples."""

    resolution: int = 401
    robustness: RobustnessSettings = RobustnessSettings(per_seed=True)
    scan_points: int = 121
    recovery_runs: int = 1000
    targets: int = 11
    target_resolution: int = 41

    @classmethod
    def quick(cls) -> ControllerStudySettings:
        return cls(resolution=201, robustness=RobustnessSettings(steps=2000, seeds=2, surface_points=5, per_seed=True),
                   scan_points=61, recovery_runs=200, targets=3, target_resolution=11)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParetoStudySettings:
    """The Pareto study's design regions' samples and NSGA-II budget (``quick()``: smaller)."""

    resolution: int = 401
    population: int = 200
    generations: int = 60
    check_samples: int = 4000
    objective_samples: int = 61

    @classmethod
    def quick(cls) -> ParetoStudySettings:
        return cls(resolution=201, population=100, generations=40, check_samples=2000, objective_samples=41)


def target_plane(quick: bool = False, sequences: list[Any] | None = None) -> tuple[TargetRegions, Any]:
    """Ranger's C_1, C_2, C_∞ over target speeds 0.1..0.3 (3 targets at 11 samples in quick mode,
    11 at 41 otherwise) and its figure; each target's sequence is appended to ``sequences``."""
    from ..models.ranger import ranger_model
    st = ControllerStudySettings.quick() if quick else ControllerStudySettings()
    plane = target_regions(ranger_model(), np.linspace(0.1, 0.3, st.targets), n_max=20,
                           resolution=st.target_resolution, sequences=sequences)
    fig, ax = plt.subplots(figsize=(6.2, 4.4), constrained_layout=True)
    plane.plot(ax)
    ax.set_title("Sec. 6.5: C_1, C_2, C_∞ of Ranger per target speed v_t")
    return plane, fig


def target_claims(plane: TargetRegions) -> list[Claim]:
    """How two-step controllability and C_∞ change with the target speed (new results, Sec. 6.5)."""
    t = plane.targets
    ratio = plane.two_step_ratio
    k = int(np.nanargmin(ratio))
    top = np.array([c.bounds[1] for c in plane.c_inf])
    top1 = np.array([c.bounds[1] for c in plane.c1])
    slope = float(np.polyfit(t, top, 1)[0]) if len(t) > 1 else float("nan")
    slope1 = float(np.polyfit(t, top1, 1)[0]) if len(t) > 1 else float("nan")
    span = f"{len(t)} target speeds from {t[0]:g} to {t[-1]:g}"
    return [
        claim("target-two-step-min", "6.5", f"smallest μ(C_2)/μ(C_∞) of Ranger over {span} (1: every state of C_∞ "
              "reaches every target within two steps)", None, float(ratio[k]),
              explain="smallest at v_t = {at:g}", values={"at": float(t[k])}),
        claim("target-cinf-upper-trend", "6.5", f"least-squares slope of the upper end of C_∞ over v_t ({span})", None,
              slope, explain="C_∞'s upper end runs from {lo:.4f} to {hi:.4f}",
              values={"lo": float(top[0]), "hi": float(top[-1])}),
        claim("target-c1-upper-trend", "6.5", f"least-squares slope of the upper end of C_1 over v_t ({span})", None,
              slope1, explain="C_1's upper end runs from {lo:.4f} to {hi:.4f}",
              values={"lo": float(top1[0]), "hi": float(top1[-1])}),
    ]


LOOKUP_NODES = 5
"""The look-up table's targets (the thesis: 3-5): min(K, 5) of the K targets, both ends included."""

def speed_controllers(plane: TargetRegions, quick: bool = False, sequences: list[Any] | None = None
                      ) -> tuple[SpeedFamily, SpeedLookup, dict[str, Any], SpeedFamily]:
    """The controller of (v, v_t) on the plane's targets (the optimised family and the look-up
    table of min(K, 5) of its targets; regions at 11 samples in quick mode, 41 otherwise, or the
    plane's ``sequences``), their tracking, and the family of the thesis' design rules on the
    same regions (for the comparison of the designs)."""
    from ..models.ranger import ranger_model
    family = speed_family(ranger_model(), plane.targets, resolution=plane.resolution, sequences=sequences)
    rules = speed_family(ranger_model(), plane.targets, resolution=plane.resolution, sequences=sequences,
                         design="thesis")
    lookup = family.lookup(min(len(plane.targets), LOOKUP_NODES))
    lo, hi = float(plane.targets[0]), float(plane.targets[-1])
    return family, lookup, {c.kind: speed_tracking(c, lo, hi) for c in (family, lookup)}, rules


def design_claims(optimised: SpeedFamily, thesis: SpeedFamily) -> list[Claim]:
    """The optimised per-target designs against the thesis' rules on the same regions: the
    smallest margin to C̄_∞^x over all targets and the C_∞ samples where the controller's own
    step fails (ν_p undefined)."""
    def worst(fam: SpeedFamily) -> tuple[float, int, int]:
        ms = [m for m in fam.metrics if m is not None]
        return (min((m.margin_min for m in ms), default=math.nan), sum(m.nu_failures for m in ms),
                len(fam.metrics) - len(ms))
    (m_o, f_o, u_o), (m_t, f_t, u_t) = worst(optimised), worst(thesis)
    n = len(optimised.targets)
    return [
        claim("speed-design-margin-min", "6.2.3, 6.5", f"smallest margin of u_x to the boundary of C̄_∞^x over the {n} "
              "targets' optimised controllers (largest-margin α)", None, m_o,
              explain="the thesis' rules (α of 6.7, tuning 6.13) on the same regions: {rules:.4f}; targets without "
                      "metrics: {u:.0f} optimised, {ut:.0f} thesis", values={"rules": m_t, "u": u_o, "ut": u_t}),
        claim("speed-design-failing-samples", "6.2.5, 6.5", f"C_∞ samples, summed over the {n} targets, where the "
              "optimised controller's own step fails", None, float(f_o),
              explain="the thesis' rules on the same samples: {rules:.0f}", values={"rules": float(f_t)}),
    ]


def _num(a: Any) -> float:
    return math.nan if a is None else float(a)


def speed_claims(tracking: dict[str, TrackingReport], lo: float, hi: float) -> list[Claim]:
    """Speed tracking of the family and the look-up table (new results, Sec. 6.5 future work):
    failures on the noise-free schedules (the issue's done-when: none), tracking error, max jump."""
    out = []
    for kind, t in tracking.items():
        noise_free = [r for r in t.per_run if r["seed"] is None]
        out += [
            claim(f"speed-{kind}-noise-free-failures", "6.5", f"failed noise-free runs of the {kind} controller of "
                  f"(v, v_t) on the step, ramp and random schedules in [{lo:g}, {hi:g}]", None,
                  float(sum(r["failures"] for r in noise_free)), explain="{ours:.0f} of {n:g} runs failed", values={"n": len(noise_free)}),
            claim(f"speed-{kind}-tracking-error", "6.5", f"mean |v - v_t| of the {kind} controller over the "
                  f"{t.tracking_error_runs} of its {t.runs} tracking runs (noise-free and noisy) where it is defined",
                  None, _num(t.tracking_error),
                  explain="{failed:.0f} of the runs fail and count only their steps before the failure; {left:.0f} "
                          "left out (never within 5 %); median steps to within 5 %: {s:g}",
                  values={"s": _num(t.steps_to_5pct_median), "left": float(t.runs - t.tracking_error_runs),
                          "failed": float(t.failed_runs)}),
            claim(f"speed-{kind}-max-jump", "6.5", f"largest command step in [{lo:g}, {hi:g}] the {kind} controller "
                  "follows without a failure (noise-free)", None, float(t.max_jump),
                  explain="saturated at the whole range (1 = yes, a lower bound then): {sat:g}",
                  values={"sat": float(t.max_jump_saturated)}, resolution=MAX_JUMP_TOL),
        ]
    return out


# -- figures --------------------------------------------------------------------------------------
def _nu_x_map(ctx: DesignContext, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    region = ctx.step_region
    lo, hi = region.envelope()
    v = np.linspace(ctx.c_inf.bounds[0] + 1e-3, ctx.c_inf.bounds[1] - 1e-3, n)
    x = np.linspace(0, np.nanmax(hi), n)
    V, X = np.meshgrid(v, x, indexing="ij")
    inside = region.contains(V, X)
    nu = np.where(inside, best_relative_error(ctx.model, ctx.gait, V, X), np.nan)
    return V, X, nu


def deadbeat_controllers(ctx: DesignContext, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two dead-beat step-size controllers of Fig. 6.3a (ν_x = 0: inside C̄_1^x): the middle of
    C̄_1^x and its smallest step sizes, at the velocities ``v`` (NaN outside C_1)."""
    c1 = ctx.regions.extended["x"][1]
    assert c1 is not None
    lo, hi = c1.envelope()
    lo_v, hi_v = np.interp(v, c1.v0, lo, left=np.nan, right=np.nan), np.interp(v, c1.v0, hi, left=np.nan, right=np.nan)
    return 0.5 * (lo_v + hi_v), lo_v


def fig_6_3(ctx: DesignContext, ctl: Controller, n: int) -> tuple[Any, Any]:
    V, X, nu = _nu_x_map(ctx, n)
    figs = []
    for panel in "ab":
        fig, ax = plt.subplots(figsize=(6.4, 4.6), constrained_layout=True)
        cs = ax.contourf(V, X, np.clip(nu, 0, 1), levels=np.linspace(0, 1, 11), cmap="viridis")
        ax.contour(V, X, nu, levels=[0.2, 0.4, 0.6, 0.8], colors="w", linewidths=0.5)
        fig.colorbar(cs, ax=ax, label=r"best relative error $\nu_x$ (6.6)")
        lo_b, hi_b = ctx.step_region.envelope()
        ax.plot(ctx.step_region.v0, lo_b, "k-", lw=1)
        ax.plot(ctx.step_region.v0, hi_b, "k-", lw=1, label=r"boundary of $\bar C^x_\infty$")
        v = V[:, 0]
        g = ctx.gait
        if panel == "a":
            for curve, style, label in ((deadbeat_controllers(ctx, v)[0], "m--", "a dead-beat controller (middle of $\\bar C_1^{x}$)"),
                                        (deadbeat_controllers(ctx, v)[1], "m-.", "dead-beat, smallest steps")):
                ax.plot(v, curve, style, lw=1.4, label=label)
            lin = g.x + 0.3 * (v - g.v)
            ax.plot(v, lin, "r:", lw=1.5, label="a linear controller (slow for small θ̇0)")
        ax.plot(v, ctl.step(v), "y-", lw=2, label=r"thesis controller $u_x$ (6.10)")
        ax.plot([g.v], [g.x], "ro", ms=5, label="nominal gait")
        ax.set_xlabel(V_LABEL)
        ax.set_ylabel(r"step size $x_{st}$")
        ax.legend(fontsize=7, loc="upper left")
        ax.set_title(f"Fig. 6.3{panel}: step-size controllers in $\\bar C^x_\\infty$ (Ranger)")
        figs.append(fig)
    return figs[0], figs[1]


def fig_6_4(ctx: DesignContext, ctl: Controller, n: int) -> Any:
    v = np.linspace(ctx.c_inf.bounds[0] + 1e-3, ctx.c_inf.bounds[1] - 1e-3, n)
    x = ctl.step(v)
    plo, phi = pushoff_interval(ctx.model, v, x)
    p = np.linspace(0, np.nanmax(phi) if np.isfinite(phi).any() else 0.3, n)
    V, P = np.meshgrid(v, p, indexing="ij")
    inside = (P >= plo[:, None]) & (P <= phi[:, None])
    nu = np.where(inside, relative_error(ctx.model, ctx.gait, V, ctl.step(V), P), np.nan)
    fig, ax = plt.subplots(figsize=(6.4, 4.6), constrained_layout=True)
    cs = ax.contourf(V, P, np.clip(nu, 0, 1.5), levels=np.linspace(0, 1.5, 16), cmap="viridis")
    ax.contour(V, P, nu, levels=[0.25, 0.5, 0.75, 1.0], colors="w", linewidths=0.5)
    fig.colorbar(cs, ax=ax, label=r"relative error $\nu_p$ (6.11)")
    ax.plot(v, ctl.push(v), "y-", lw=2, label=r"thesis push-off controller $u_p$ (6.12)")
    ax.plot(v, plo, "b-", lw=0.8, label=r"boundary of $\bar V^p_{u_x}$")
    ax.plot(v, phi, "b-", lw=0.8)
    ax.plot([ctx.gait.v], [ctx.gait.p], "ro", ms=5)
    ax.set_xlabel(V_LABEL)
    ax.set_ylabel(r"push-off $p$")
    ax.legend(fontsize=7)
    ax.set_title("Fig. 6.4: push-off controller in $\\bar V^p_{u_x}$ (Ranger)")
    return fig


def _fig_d2(ctx: DesignContext, n: int) -> tuple[Any, float]:
    V, X, _ = _nu_x_map(ctx, n)
    inside = ctx.step_region.contains(V, X)
    c = np.where(inside, min_tcot(ctx.model, ctx.gait, V, X, samples=61), np.nan)
    fig, ax = plt.subplots(figsize=(6.4, 4.6), constrained_layout=True)
    cs = ax.contourf(V, X, np.clip(c, 0, 0.5), levels=np.linspace(0, 0.5, 11), cmap="viridis")
    ax.contour(V, X, c, levels=[0.1, 0.12, 0.15, 0.2, 0.3], colors="w", linewidths=0.5)
    fig.colorbar(cs, ax=ax, label=r"$c_1^{min}$ (TCOT of the next step, D.6)")
    ax.plot([ctx.gait.v], [ctx.gait.x], "ro", ms=5)
    ax.set_xlabel(V_LABEL)
    ax.set_ylabel(r"step size $x_{st}$")
    ax.set_title("Fig. D.2: energy cost of the next step (Ranger)")
    return fig, float(np.nanmin(c))


def _stats_figure(ctx: DesignContext, ctl: Controller, kind: str, levels: np.ndarray, steps: int,
                  s: RobustnessSettings, title: str) -> Any:
    r = simulate(ctx.model, ctl, ctx.gait, steps=steps, seed=0, pushoff=s.pushoff,
                 **cast(dict[str, Any], {f"m_{kind}": levels}))
    fig, ax = plt.subplots(figsize=(6.2, 4.2), constrained_layout=True)
    ok = ~r.failed
    ax.plot(levels[ok], r.mean_error[ok], "o-", ms=3, label=r"mean $|\tilde\theta_0 - \dot\theta^*|$")
    ax.plot(levels[ok], r.max_error[ok], "s-", ms=3, label="max")
    ax.plot(levels[ok], r.std_error[ok], "^-", ms=3, label="std")
    if kind == "v" and r.mean_error_pre is not None:
        ax.plot(levels[ok], r.mean_error_pre[ok], "d--", ms=3, label=r"mean $|\dot\theta_0 - \dot\theta^*|$ before the perturbation")
    if r.failed.any():
        ax.axvline(levels[r.failed].min(), color="r", ls="--", label="first failing level")
    ax.set_xlabel(f"noise level $m_{kind}$")
    ax.set_ylabel("velocity error")
    ax.legend(fontsize=8)
    ax.set_title(title)
    return fig


def _slope_spread(ctx: DesignContext) -> tuple[float, float, float]:
    """Smallest and largest x/θ̇0 along the step-time-active boundary of C̄_∞^x, and how many samples."""
    _, pts = fit_step_time_slope(ctx)
    ratio = pts[:, 1] / pts[:, 0]
    return float(ratio.min()), float(ratio.max()), float(len(pts))


def _deadbeat_checks(ctx: DesignContext, ctl: Controller) -> dict[str, float]:
    """ν_x along the middle dead-beat controller; the dead-beat push-off's slope α_p near θ̇*
    along u_x (6.2.6); the controller's gap to the step-time boundary against the nominal's (6.2.5)."""
    g, model = ctx.gait, ctx.model
    c1 = ctx.regions.extended["x"][1]
    assert c1 is not None
    v = c1.v0[(c1.n_bands > 0) & (np.abs(c1.v0 - g.v) > 1e-3)]
    v = v[(v > v.min()) & (v < v.max())]
    mid = deadbeat_controllers(ctx, v)[0]
    nu_mid = best_relative_error(model, g, v, mid)
    window = 0.05
    vw = np.linspace(g.v - window, g.v + window, 41)
    vw = vw[np.abs(vw - g.v) > 1e-9]
    p_db = model.pushoff_for(vw, ctl.step(vw), np.full_like(vw, g.v))
    alpha_p = -float(np.polyfit(vw, p_db, 1)[0])
    alpha, pts = fit_step_time_slope(ctx)
    lo_env = ctx.step_region.envelope()[0]
    vr = ctx.step_region.v0
    active = (vr >= pts[0, 0]) & (vr <= pts[-1, 0])
    gap = ctl.step(vr[active]) - lo_env[active]
    gap_nominal = float(g.x - np.interp(g.v, vr, lo_env))
    k = int(np.nanargmin(gap))
    return {"nu_mid": float(np.nanmax(nu_mid)), "alpha_p": alpha_p, "window": window,
            "gap_excess": float(gap[k] - gap_nominal), "gap_at": float(vr[active][k]),
            "line_error": float(np.nanmax(np.abs(lo_env[active] - alpha * vr[active])))}


def _bigger_steps(ctx: DesignContext) -> tuple[dict[str, float], Any]:
    """Sec. 6.2.2/6.5: at every velocity, the range of viable push-offs grows with the step size."""
    region = ctx.step_region
    lo_env, hi_env = region.envelope()
    vs = np.linspace(0.05, min(0.6, ctx.c_inf.bounds[1] - 0.05), 12)
    fig, ax = plt.subplots(figsize=(6.2, 4.2), constrained_layout=True)
    grows, peaks, faster, at_cap, lo_rises = [], [], [], [], []
    for k, v in enumerate(vs):
        xlo, xhi = float(np.interp(v, region.v0, lo_env)), float(np.interp(v, region.v0, hi_env))
        x = np.linspace(xlo, xhi, 30)[1:-1]
        plo, phi = pushoff_interval(ctx.model, np.full_like(x, v), x)
        width = phi - plo
        ok = np.isfinite(width)
        grows.append(bool(ok.sum() >= 2 and np.all(np.diff(width[ok]) >= -1e-9)))
        if ok.any():
            j = int(np.argmax(width[ok]))
            peaks.append((x[ok][j] - xlo) / max(xhi - xlo, 1e-12))
            at_cap.append(bool(abs(phi[ok][j] - ctx.model.params.p_max) <= 1e-6))
            lo_rises.append(bool(j + 1 < ok.sum() and plo[ok][-1] > plo[ok][j] + 1e-9))
        # convergence: does some step larger than the nominal one reduce the error at least as much?
        if abs(v - ctx.gait.v) > 1e-3 and xlo <= ctx.gait.x <= xhi:
            nu_nom = float(best_relative_error(ctx.model, ctx.gait, v, ctx.gait.x))
            larger = x[x > ctx.gait.x]
            nu_big = best_relative_error(ctx.model, ctx.gait, np.full_like(larger, v), larger)
            if np.isfinite(nu_nom) and np.isfinite(nu_big).any():
                faster.append(bool(np.nanmin(nu_big) <= nu_nom + 1e-12))
        if k % 3 == 0:
            ax.plot(x[ok], width[ok], "-", label=f"θ̇0 = {v:.2f}" + (" (slow)" if v < ctx.gait.v else " (fast)"))
    ax.set_xlabel(r"step size $x_{st}$")
    ax.set_ylabel("width of the viable push-offs")
    ax.legend(fontsize=8)
    ax.set_title("Sec. 6.5: bigger steps widen the viable push-offs (Ranger)")
    return {"share": float(np.mean(grows)), "k": float(sum(grows)), "n": float(len(vs)),
            "lo": float(vs[0]), "hi": float(vs[-1]), "peak": float(np.median(peaks)) if peaks else float("nan"),
            "p_max": float(ctx.model.params.p_max), "faster": float(np.mean(faster)) if faster else float("nan"),
            "n_faster": float(len(faster)), "at_cap": float(sum(at_cap)), "lo_rises": float(sum(lo_rises)),
            "n_peak": float(len(at_cap))}, fig


def _invariant_and_basin(ctx: DesignContext, ctl: Controller) -> dict[str, float]:
    """Sec. 2.5.3: the controller's basin lies in C_∞ and its invariant set in V_∞ (on 401 samples of V_0)."""
    import gaitsynth as gs
    v = np.linspace(0.0, 1.0, 401)[1:-1]
    h = float(v[1] - v[0])
    b = basin(ctx.model, ctl, ctx.gait, v)
    viable = gs.viable(ctx.model, resolution=len(ctx.regions.domain.samples)).infinity
    return {"h": h, "basin_outside": h * float(np.sum(b["basin"] & ~ctx.c_inf.contains(v, tol=h / 2))),
            "invariant_outside": h * float(np.sum(b["invariant"] & ~viable.contains(v, tol=h / 2))),
            "basin_fraction": h * float(b["basin"].sum()) / ctx.c_inf.measure,
            "invariant_fraction": h * float(b["invariant"].sum()) / viable.measure}


def run(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None
        ) -> StudyOutput:
    out = Path(out_dir)
    study = ControllerStudySettings.quick() if quick else ControllerStudySettings()
    s = study.robustness
    n = study.scan_points
    progress("regions of Ranger")
    ctx = design_context(resolution=study.resolution)
    alpha, _ = fit_step_time_slope(ctx)
    ctl = thesis_controller(ctx, alpha)
    progress("controller metrics")
    m = controller_metrics(ctx, ctl)
    figs = Figures(out)
    save = figs.save

    progress("figures 6.3, 6.4, D.2")
    fa, fb = fig_6_3(ctx, ctl, n)
    save(fa, "6.3a", "ν_x over C̄_∞^x: dead-beat steps (C̄_1^x) and a slow linear controller")
    save(fb, "6.3b", "the thesis step-size controller (6.10) with α fitted to the step-time boundary")
    save(fig_6_4(ctx, ctl, n), "6.4", "ν_p over the viable push-offs given u_x, with the thesis push-off controller")
    fd, cmin = _fig_d2(ctx, n)
    save(fd, "D.2", "smallest TCOT of the next step over push-offs that bring the velocity closer")

    # noise-free recoveries (Fig. 6.5)
    rec = simulate(ctx.model, ctl, ctx.gait, steps=10, v_init=np.array([0.05, 0.5]), keep_history=True,
                   perturb_first=False)
    h = rec.history
    assert h is not None                             # keep_history=True
    err5 = np.abs(h[5] - ctx.gait.v) / ctx.gait.v      # relative error after five steps
    fig, ax = plt.subplots(figsize=(6.2, 4.2), constrained_layout=True)
    for k, v0 in enumerate((0.05, 0.5)):
        ax.plot(range(11), h[:, k], "o-", label=f"θ̇0 = {v0}: 10-step TCOT {rec.tcot[k]:.3f}")
    ax.axhspan(0.9 * ctx.gait.v, 1.1 * ctx.gait.v, color="g", alpha=0.15, label="±10% of θ̇*")
    ax.set_xlabel("step")
    ax.set_ylabel(V_LABEL)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 6.5: recoveries without noise")
    save(fig, "6.5", "noise-free recoveries from 0.05 and 0.5")

    progress("robustness thresholds and surface")
    rb = robustness(ctx, ctl, s, progress)
    save(_stats_figure(ctx, ctl, "v", np.linspace(0, 0.12, 25), s.steps, s, "Fig. 6.6a: velocity noise"),
         "6.6a", "statistics of runs with velocity noise ±m_v")
    ex = simulate(ctx.model, ctl, ctx.gait, steps=100, m_v=0.05, keep_history=True, seed=1)
    assert ex.history is not None                    # keep_history=True
    fig, ax = plt.subplots(figsize=(6.2, 3.8), constrained_layout=True)
    ax.plot(ex.history, "k.-", lw=0.6, ms=3, label=r"perturbed $\tilde\theta_0$")
    ax.axhline(ctx.gait.v, color="r", lw=0.8, label="nominal")
    ax.set_xlabel("step")
    ax.set_ylabel(V_LABEL)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 6.6b: an example run with m_v = 0.05")
    save(fig, "6.6b", "100 steps with velocity noise of magnitude 0.05")
    save(_stats_figure(ctx, ctl, "x", np.linspace(0, 0.1, 21), s.steps, s, "Fig. 6.7a: step-size noise"),
         "6.7a", "statistics of runs with step-size noise ±m_x")
    save(_stats_figure(ctx, ctl, "p", np.linspace(0, 0.035, 21), s.steps, s, "Fig. 6.7b: push-off noise"),
         "6.7b", "statistics of runs with push-off noise ±m_p")
    surf = rb.surface
    k = int(np.sqrt(len(surf)))
    fig = plt.figure(figsize=(6.4, 5), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(surf[:, 0].reshape(k, k), surf[:, 1].reshape(k, k), np.nan_to_num(surf[:, 2].reshape(k, k)),
                    cmap="viridis", alpha=0.9)
    ax.set_xlabel("$m_v$")
    ax.set_ylabel("$m_x$")
    ax.set_zlabel("$m_p$")
    ax.set_title("Fig. 6.8: largest tolerable disturbances")
    save(fig, "6.8", f"tolerance surface ({k}×{k} (m_v, m_x) pairs, bisection in m_p, {s.steps} steps, {s.seeds} seeds)")

    # recovery from large disturbances: K = 1000 runs of 10 steps (Sec. 6.3)
    progress("recoveries from 0.01 and 0.7")
    K = study.recovery_runs

    def tolerable(v0: float, kind: str, hi: float) -> float:
        def runf(mm: np.ndarray) -> np.ndarray:              # mm: (candidates,), the K runs each
            res = simulate(ctx.model, ctl, ctx.gait, steps=10, v_init=np.full((K,) + mm.shape, v0),
                           perturb_first=False, seed=7, pushoff=s.pushoff, repeats=mm.shape[-1],
                           tcot=False,
                           **cast(dict[str, Any], {f"m_{kind}": np.broadcast_to(mm, (K,) + mm.shape)}))
            return np.asarray(~res.failed.any(axis=0))
        return float(threshold(runf, 0.0, hi, tol=s.tol, depth=THRESHOLD_DEPTH))

    mx_001, mx_07 = tolerable(0.01, "x", 0.2), tolerable(0.7, "x", 0.2)
    rec_levels = {(v0, kind): tolerable(v0, kind, 0.3) for v0 in (0.01, 0.7) for kind in ("v", "p")}
    progress("negative push-offs counted as failures")
    s_fail = dataclasses.replace(s, pushoff="fail")
    mp_fail = float(threshold(survival(ctx, ctl, steps=s_fail.steps, seeds=s_fail.seeds, pushoff="fail",
                                        candidates=True, m_p=None), 0.0, 0.2, tol=s.tol, depth=THRESHOLD_DEPTH))

    g = ctx.gait
    progress("the thesis' α for comparison; dead-beat controllers; larger steps")
    alpha_claim = claim("ctl-alpha", "6.2.3", "", "0.82", alpha)       # its thesis value, for the what-ifs below
    assert alpha_claim.thesis is not None
    ctl82 = thesis_controller(ctx, alpha_claim.thesis)
    m82 = controller_metrics(ctx, ctl82)
    rec82 = simulate(ctx.model, ctl82, ctx.gait, steps=10, v_init=np.array([0.05, 0.5]), keep_history=True,
                     perturb_first=False)
    assert rec82.history is not None
    err5_82 = np.abs(rec82.history[5] - g.v) / g.v
    within = np.abs(h - g.v) / g.v <= 0.10
    steps_to_10 = [int(np.argmax(within[:, k])) if within[:, k].any() else -1 for k in range(2)]
    x_pts = _slope_spread(ctx)
    db = _deadbeat_checks(ctx, ctl)
    bigger, fig_big = _bigger_steps(ctx)
    save(fig_big, "6.5-bigger-steps", "larger steps widen the range of viable push-offs (Sec. 6.2.2, 6.5)")
    sets = _invariant_and_basin(ctx, ctl)
    invariant_is_basin = math.isclose(sets["invariant_fraction"], sets["basin_fraction"], rel_tol=1e-9)
    progress("the target speed as an axis (Sec. 6.5)")
    plane_seqs: list[Any] = []
    plane, fig_plane = target_plane(quick, plane_seqs)
    save(fig_plane, "target-plane", f"C_1, C_2, C_∞ per target speed v_t ({len(plane.targets)} targets from "
         f"{plane.targets[0]:g} to {plane.targets[-1]:g}): the (v0, v_t) plane")
    progress("a controller of (v, v_t) and speed tracking (Sec. 6.5)")
    family, lookup, tracking, rules = speed_controllers(plane, quick, plane_seqs)
    bis = s.tol                                        # the thresholds are known to ± the bisection tolerance

    def noise_tol(kind: str) -> tuple[float, str, dict[str, float]]:
        seeds = rb.per_seed.get(kind, ())
        spread = (max(seeds) - min(seeds)) if seeds else 0.0
        vals = {f"seed{i}": v for i, v in enumerate(seeds)}
        return (5e-4 + bis + spread, "printed precision, the bisection's tolerance and the spread of the "
                "per-seed thresholds (the random signs)", vals)

    claims: list[Claim] = [
        claim("ctl-alpha", "6.2.3", "slope α of the line through the origin that approximates the minimum-step-time "
              "boundary of C̄_∞^x (6.7)", "0.82", alpha, tol=5e-3 + 0.5 * (x_pts[1] - x_pts[0]),
              basis="printed precision and half the spread of x/θ̇0 along the boundary (it is not exactly a line)",
              explain="least squares (cvxpy + Clarabel) over the {n:.0f} step-time-active boundary samples; x/θ̇0 there "
                      "ranges over [{lo:.4f}, {hi:.4f}]", values={"n": x_pts[2], "lo": x_pts[0], "hi": x_pts[1]}),
        claim("ctl-nu-x", "6.2.5", f"largest ν_x along the thesis step-size controller (ν_x < 0.62) over the {m.samples - m.nu_x_failures}"
              f" of {m.samples} velocities of C_∞ where a push-off makes the step", "0.62", m.nu_x_max, comparison="at_most",
              tol=0, basis="an upper bound as printed",
              explain="at θ̇0 = {at:.4f}; with the thesis' α = {a82:.2f}: {nu82:.4f}; the {k:.0f} samples where ν_x is "
                      "undefined are counted in ctl-nu-x-undefined",
              values={"at": m.nu_x_max_at, "nu82": m82.nu_x_max, "a82": alpha_claim.thesis, "k": m.nu_x_failures}),
        claim("ctl-nu-x-undefined", "6.2.5", f"ν_x < 0.62 'for any velocity': velocities of C_∞ (of {m.samples} samples) "
              "where no push-off makes the thesis step-size controller's step, so ν_x is undefined", 0,
              float(m.nu_x_failures), explain="footnote 4 neglects the top-right corner of C̄_∞^x (ctl-fail-lo: where "
              "the failures begin)" if m.nu_x_failures else ""),
        claim("ctl-fail-lo", "6.2.3 fn. 4", "the failures lie in the corner footnote 4 neglects (θ̇0 > 0.81, zero leg "
              "tension before heel strike): smallest velocity of C_∞ where the thesis controller's step fails", "0.81",
              m.failing_lo if m.nu_failures else ctx.c_inf.bounds[1], comparison="at_least", tol=0,
              basis="a lower bound as printed",
              explain="" if m.nu_failures else "no failing velocity: the upper end of C_∞"),
        claim("ctl-fail-range", "6.2.3 fn. 4", "velocities of C_∞ where the thesis controller's step fails (its curve "
              "leaves C̄_∞^x at the top-right corner; the thesis neglects it): width of the range", None,
              (m.failing_hi - m.failing_lo) if m.nu_failures else 0.0,
              explain="{k:.0f} of {n:.0f} samples, θ̇0 from {lo:.4f} to {hi:.4f} (3.15b and x <= 0.9)",
              values={"k": m.nu_failures, "n": m.samples, "lo": m.failing_lo, "hi": m.failing_hi}),
        claim("ctl-nu-p", "6.2.6", f"largest ν_p along the thesis controller (ν_p < 0.72) over the {m.samples - m.nu_failures}"
              f" of {m.samples} velocities where its step succeeds", "0.72", m.nu_p_max, comparison="at_most", tol=0,
              basis="an upper bound as printed", explain="the {k:.0f} failing samples are counted in ctl-nu-p-undefined",
              values={"k": m.nu_failures}),
        # where no push-off makes the step the controller's own fails too: equal counts are the same samples
        claim("ctl-nu-p-undefined", "6.2.6", f"ν_p < 0.72 'for any disturbance': velocities of C_∞ (of {m.samples} samples) "
              "where the thesis controller's own step fails, so ν_p is undefined", 0, float(m.nu_failures),
              same_as="ctl-nu-x-undefined" if m.nu_failures == m.nu_x_failures else None,
              explain="from θ̇0 = {lo:.4f} to {hi:.4f} (ctl-fail-lo, ctl-fail-range)" if m.nu_failures else "",
              values={"lo": m.failing_lo, "hi": m.failing_hi}),
        claim("ctl-nu-p-at", "6.2.6", "velocity where ν_p is largest (≈ 0.12)", "0.12", m.nu_p_max_at,
              explain="with the thesis' α = {a82:.2f} the maximum is at θ̇0 = {at82:.4f} (ν_p {nu82:.4f})",
              values={"at82": m82.nu_p_max_at, "nu82": m82.nu_p_max, "a82": alpha_claim.thesis}),
        claim("ctl-nu-p-small", "6.2.6", "ν_p for small disturbances (ν_p < 0.55 for |θ̇0 − θ̇*| <= 0.02)", "0.55",
              m.nu_p_small, comparison="at_most", tol=0, basis="an upper bound as printed"),
        claim("ctl-deadbeat-p", "6.2.6", "slope α_p of the dead-beat push-off (ν_p = 0) near θ̇* (≈ 2)", "2", db["alpha_p"],
              explain="fitted over |θ̇0 − θ̇*| <= {w:.2f}", values={"w": db["window"]}),
        claim("ctl-deadbeat-x", "6.2.2", "dead-beat step-size controllers inside C̄_1^x have ν_x = 0 (largest ν_x "
              "along the middle of C̄_1^x)", 0, db["nu_mid"], tol=1e-6, basis="the replay tolerance of the band ends"),
        claim("ctl-step-time-distance", "6.2.5", "the controller keeps at least the nominal's distance to the step-time "
              "boundary (smallest gap x − x_min(θ̇0) minus the nominal's, over the step-time-active range)", 0,
              db["gap_excess"], comparison="at_least", tol=0, basis="a lower bound, compared exactly",
              explain="the smallest gap is at θ̇0 = {at:.4f}; the boundary is up to {line:.4f} from the line x = α θ̇0 the "
                      "thesis' argument uses (a what-if, not the status: within that it would hold)",
              values={"at": db["gap_at"], "line": db["line_error"]}),
        claim("ctl-bigger-steps", "6.2.2, 6.5", "bigger steps widen the range of viable push-offs, for slow and fast "
              "velocities alike: share of sampled velocities where the width grows with the step size", 1,
              bigger["share"], tol=0, basis="every sampled velocity",
              explain="{k:.0f} of {n:.0f} velocities from {lo:.3f} to {hi:.3f}; the widest push-off range lies at {peak:.0%} "
                      "of the band of step sizes (median over the velocities); there the largest viable push-off is the "
                      "limit p_max = {p_max:g} at {at_cap:.0f} of {n_peak:.0f} velocities, and beyond it the smallest viable "
                      "push-off rises at {lo_rises:.0f}",
              values={"k": bigger["k"], "n": bigger["n"], "lo": bigger["lo"], "hi": bigger["hi"], "peak": bigger["peak"],
                      "p_max": bigger["p_max"], "at_cap": bigger["at_cap"], "lo_rises": bigger["lo_rises"],
                      "n_peak": bigger["n_peak"]}),
        claim("ctl-bigger-faster", "6.2.2, 6.5", "bigger steps converge faster: share of sampled velocities where a step "
              "larger than the nominal one reduces the error at least as much as the nominal step (best push-off)", 1,
              bigger["faster"], tol=0, basis="every sampled velocity", explain="{n:.0f} velocities (those whose band holds x*)",
              values={"n": bigger["n_faster"]}),
        claim("ctl-tcot", "D.3", "TCOT c_1* of the nominal step (≈ 0.12)", "0.12", m.tcot_nominal),
        claim("ctl-cmin", "D.3", "lowest next-step TCOT c_1^min over C̄_∞^x", None, cmin),
        claim("ctl-margin", "6.2.3", "smallest distance of u_x to the boundary of C̄_∞^x over C_∞ (negative: the curve "
              "leaves the region at large θ̇0)", None, m.margin_min),
        claim("ctl-basin-in-cinf", "2.5.3", "the controller's basin of attraction lies in C_∞: its measure outside C_∞", 0,
              sets["basin_outside"], tol=sets["h"], basis="one state sample"),
        claim("ctl-invariant-in-vinf", "2.5.3", "the controller's invariant set lies in V_∞: its measure outside V_∞", 0,
              sets["invariant_outside"], tol=sets["h"], basis="one state sample"),
        claim("ctl-basin", "2.5.3", "basin of attraction of the thesis controller as a fraction of μ(C_∞)", None,
              sets["basin_fraction"]),
        claim("ctl-invariant", "2.5.3", "invariant set of the thesis controller as a fraction of μ(V_∞) (= μ(C_∞) for Ranger)",
              None, sets["invariant_fraction"], same_as="ctl-basin" if invariant_is_basin else None,
              explain="the invariant set is the basin here ({d:.1e} apart in measure)" if invariant_is_basin else "",
              values={"d": sets["invariant_fraction"] - sets["basin_fraction"]}),
        claim("ctl-push-margin", "6.2.6", "smallest margin of u_p inside the viable push-offs V̄^p_{u_x}", None, m.push_margin_min),
    ]
    for kind, thesis_value, mode, mode_text in (("v", "0.092", NEGATIVE_VELOCITY, "negative velocity"),
                                                 ("x", "0.082", "3.15a", "flight after push-off (3.15a)"),
                                                 ("p", "0.027", "3.15a", "flight after push-off (3.15a)")):
        tol, basis, vals = noise_tol(kind)
        level = getattr(rb, f"M_{kind}")
        rule = " (a noisy push-off below zero clipped to 0)" if kind == "p" else ""
        what_if, extra = "", {}
        if kind == "p":   # the thesis states one M_p: the other push-off rule is a what-if, not a second claim
            closer = "clipping" if abs(level - float(thesis_value)) <= abs(mp_fail - float(thesis_value)) else "failure"
            what_if = ("; the thesis does not state what a noisy push-off below zero does: counted as a failure "
                       "instead, M_p = {fail:.4f} (the thesis' value is nearer the " + closer + " rule)")
            extra = {"fail": mp_fail}
        claims.append(claim(f"rob-M{kind}", "6.3", f"largest tolerable {'velocity step-size push-off'.split()['vxp'.index(kind)]} "
                            f"noise M_{kind}{rule} ({s.steps} steps, {s.seeds} seeds)", thesis_value, level, tol=tol, basis=basis,
                            explain="{rel:.1%} of the nominal value; per seed: " + ", ".join(f"{{{k}:.4f}}" for k in vals)
                            + what_if,
                            values={**vals, **extra, "rel": level / {"v": g.v, "x": g.x, "p": g.p}[kind]}, resolution=bis))
        claims.append(claim(f"rob-M{kind}-mode", "6.3", f"failure just above M_{kind} by {mode_text} (1 = yes)", 1,
                            float(mode in str(rb.failure_modes[kind]))))
    claims += [
        claim("rec-05-five", "6.3", "noise-free recovery from 0.5: within 10% of θ̇* after five steps (relative error)", "0.10",
              float(err5[1]), comparison="at_most", tol=0, basis="an upper bound as printed"),
        claim("rec-005-five", "6.3", "noise-free recovery from 0.05: within 10% of θ̇* after five steps (relative error)", "0.10",
              float(err5[0]), comparison="at_most", tol=0, basis="an upper bound as printed",
              explain="within {thesis:.0%} after {k:.0f} steps; with the thesis' α = {a82:.2f} the error after five steps "
                      "is {e82:.1%}", values={"k": steps_to_10[0], "e82": float(err5_82[0]), "a82": alpha_claim.thesis}),
        claim("rec-tcot-005", "6.3", "10-step TCOT of the recovery from 0.05", "0.131", float(rec.tcot[0]),
              explain="with the thesis' α = {a82:.2f}: {t82:.4f}", values={"t82": float(rec82.tcot[0]), "a82": alpha_claim.thesis}),
        claim("rec-tcot-05", "6.3", "10-step TCOT of the recovery from 0.5", "0.093", float(rec.tcot[1]),
              explain="with the thesis' α = {a82:.2f}: {t82:.4f}", values={"t82": float(rec82.tcot[1]), "a82": alpha_claim.thesis}),
        claim("rec-mx-001", "6.3", f"tolerable step-size noise recovering from 0.01 ({K} runs of 10 steps)", "0.058", mx_001,
              tol=5e-4 + bis, basis="printed precision and the bisection's tolerance", resolution=bis),
        claim("rec-mx-07", "6.3", f"recovering from 0.7: every m_x <= M_x is tolerable ({K} runs of 10 steps)", "0.082", mx_07,
              comparison="at_least", tol=5e-4 + bis, basis="a lower bound, to the printed precision and the bisection's tolerance",
              resolution=bis),
        *[claim(f"rec-m{kind}-{str(v0).replace('.', '')}", "6.3",
                f"recovering from {v0}: every m_{kind} <= M_{kind} is tolerable (the largest with all {K} runs of 10 steps "
                "returning)", {"v": "0.092", "p": "0.027"}[kind], level, comparison="at_least", tol=5e-4 + bis,
                basis="a lower bound, to the printed precision and the bisection's tolerance",
                explain="our M_" + kind + " = {M:.4f}", values={"M": getattr(rb, f"M_{kind}")}, resolution=bis)
          for (v0, kind), level in rec_levels.items()],
        *target_claims(plane),
        *speed_claims(tracking, float(plane.targets[0]), float(plane.targets[-1])),
        *design_claims(family, rules),
    ]
    arrays = {"surface": surf}
    meta = {"alpha": alpha, "metrics": m.record(), "metrics_thesis_alpha": m82.record(), "targets": plane.to_json(),
            "speed": {"controller": family.to_json(), "lookup": lookup.to_json(), "tracking": {kind: t.to_json() for kind, t in tracking.items()},
                      "thesis_design": rules.to_json()},
            "robustness": {k: v for k, v in rb.record().items() if k != "surface"},
            "settings": dataclasses.asdict(s)}
    summary = (f"α = {alpha:.4f}; ν_x ≤ {m.nu_x_max:.3f}, ν_p ≤ {m.nu_p_max:.3f} at {m.nu_p_max_at:.3f}; "
               f"M_v = {rb.M_v:.4f}, M_x = {rb.M_x:.4f}, M_p = {rb.M_p:.4f}")
    return StudyOutput("controller", "Chapter 6, App. D", summary, figs, claims, arrays, meta)


def pareto_figure(front: Any) -> Any:
    """Pairwise projections of a :class:`~gaitsynth.synthesis.pareto.ParetoFront` (front blue, knee
    ringed, thesis controller starred, brute-force sample grey); returns the figure."""
    axes = front.plot()
    fig = np.ravel(axes)[0].figure
    fig.suptitle(f"Pareto front of the {front.family} family: {len(front.points)} points, hypervolume "
                 f"{front.hypervolume:.3g}")
    return fig


def price_of_robustness(front: Any) -> tuple[float, int]:
    """Margin gained per unit of largest step along the front: the least-squares slope of the
    worst-case margin against the largest step over the front points that are non-dominated in
    those two objectives alone, and how many they are (NaN with fewer than two)."""
    from ..synthesis.pareto import nondominated
    F = front.values()
    i, j = front.objectives.index("margin"), front.objectives.index("step_max")
    two = F[nondominated(np.c_[-F[:, i], F[:, j]])]
    if len(np.unique(two[:, j])) < 2:
        return float("nan"), int(len(two))
    return float(np.polyfit(two[:, j], two[:, i], 1)[0]), int(len(two))


def run_pareto(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None
               ) -> StudyOutput:
    """The Pareto front of the two-slope family over margin, largest step, ν and recovery TCOT
    (NSGA-II), its brute-force check and where the thesis controller stands."""
    from ..synthesis.objectives import ObjectiveSettings
    from ..synthesis.pareto import ParetoSettings, pareto_front
    out = Path(out_dir)
    study = ParetoStudySettings.quick() if quick else ParetoStudySettings()
    ctx = design_context(resolution=study.resolution)
    s = ParetoSettings(population=study.population, generations=study.generations, check_samples=study.check_samples,
                       evaluation=ObjectiveSettings(samples=study.objective_samples))
    front = pareto_front(ctx, s, progress)
    doc = front.document()
    p = out / "fig-pareto.png"
    save_figure(pareto_figure(front), p)
    spread = front.spread()
    t = front.thesis
    price, n_two = price_of_robustness(front)
    near = front.points[front.thesis_nearest]
    chk = front.check
    assert chk is not None
    claims = [
        claim("pareto-size", "new", "points on the front (non-dominated, duplicates within the tolerances dropped)", None,
              float(len(front.points)), explain="from {n:.0f} NSGA-II evaluations ({f:.0f} feasible)",
              values={"n": front.solver["evaluations"], "f": front.solver["feasible"]}),
        *[claim(f"pareto-spread-{n}", "new", f"spread of {OBJ_WORDS.get(n, n)} over the front (largest - smallest)", None,
                hi - lo, explain="{lo:.5g} to {hi:.5g}", values={"lo": lo, "hi": hi}) for n, (lo, hi) in spread.items()],
        claim("pareto-hypervolume", "new", "hypervolume of the front against the stated reference point", None,
              front.hypervolume, explain="reference " + ", ".join(f"{n} {{r{k}:g}}" for k, n in enumerate(front.objectives)),
              values={f"r{k}": float(r) for k, r in enumerate(front.reference)}),
        claim("pareto-check-dominating", "new", "brute-force controllers of the two-slope box that dominate a front point "
              "by more than the objectives' tolerances", None, float(chk.dominating_front),
              explain="{s:.0f} sampled, {f:.0f} feasible; {p:.0f} dominate one at all",
              values={"s": chk.samples, "f": chk.feasible_count, "p": chk.dominating_front_plain}),
        claim("pareto-check-dominated", "new", "brute-force controllers the front dominates", None,
              float(chk.dominated_by_front), explain="of {f:.0f} feasible", values={"f": chk.feasible_count}),
        claim("pareto-thesis-margin", "6.2.3", "worst-case margin of the thesis controller over the design range", None,
              t.objectives["margin"], explain="largest step {x:.4f}, ν {nu:.4f}, recovery TCOT {c:.5f}",
              values={"x": t.objectives["step_max"], "nu": t.objectives["nu"], "c": t.objectives["tcot"]}),
        claim("pareto-thesis-position", "6.2.5", "additive ε-indicator of the thesis controller against the front (units "
              "of each objective's range; < 0: dominated by that much in every objective)", None, front.thesis_epsilon,
              explain="dominated by {d:.0f} front points; the nearest (α_L = {aL:.4f}, α_R = {aR:.4f}) has margin {m:.4f}, "
                      "largest step {x:.4f}, ν {nu:.4f}, TCOT {c:.5f}",
              values={"d": float(len(front.thesis_dominated_by)), "aL": near.params["alpha_left"],
                      "aR": near.params["alpha_right"], "m": near.objectives["margin"], "x": near.objectives["step_max"],
                      "nu": near.objectives["nu"], "c": near.objectives["tcot"]}),
        claim("pareto-price-of-robustness", "6.2.5", "worst-case margin gained per unit of largest step along the front",
              None, price, explain="least-squares slope over the {n:.0f} points non-dominated in margin and largest step",
              values={"n": float(n_two)}),
    ]
    for label, i in front.chosen.items():
        q = front.points[i]
        claims.append(claim(f"pareto-choice-{label.split()[0]}", "new", f"worst-case margin of the controller chosen "
                            f"with '{label}' weights", None, q.objectives["margin"],
                            explain="α_L = {aL:.4f}, α_R = {aR:.4f}; largest step {x:.4f}, ν {nu:.4f}, TCOT {c:.5f}",
                            values={"aL": q.params["alpha_left"], "aR": q.params["alpha_right"],
                                    "x": q.objectives["step_max"], "nu": q.objectives["nu"], "c": q.objectives["tcot"]}))
    summary = (f"{len(front.points)} front points; margin {spread['margin'][0]:.4f}-{spread['margin'][1]:.4f}, largest step "
               f"{spread['step_max'][0]:.3f}-{spread['step_max'][1]:.3f}; brute force: {chk.dominating_front} of "
               f"{chk.samples} dominate a front point; thesis controller "
               f"{'dominated' if front.thesis_dominated_by else 'not dominated'} (ε {front.thesis_epsilon:+.3f})")
    return StudyOutput("pareto", "Chapter 6 (extension): the trade-off front", summary,
                       [("pareto", str(p), "pairwise projections of the front, thesis controller starred, brute-force "
                         "sample grey")],
                       claims, {"front": front.values(), "check": chk.values},
                       {"front": doc})


OBJ_WORDS = {"margin": "the worst-case margin", "step_max": "the largest step", "step_mean": "the mean step",
             "nu": "the worst-case ν", "nu_x": "the worst-case ν_x", "steps_5": "the steps to within 5%",
             "tcot": "the mean recovery TCOT", "tcot_nominal": "the nominal TCOT"}
