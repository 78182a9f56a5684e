"""Study "controller": the thesis controller for Ranger derived from the regions, its
convergence, margins and energy (Sec. 6.2, App. D.3), and its noise robustness (Sec. 6.3):
Figs 6.3-6.8 and D.2 with their claims.  Also the engines of `gaitsynth synthesize` and
`gaitsynth robustness`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import matplotlib.pyplot as plt
import numpy as np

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
from ..synthesis.simulate import NEGATIVE_VELOCITY
from .claims import Claim, StudyOutput, claim
from .plots import save_figure

__all__ = ["run", "run_pareto", "pareto_figure", "fig_6_3", "fig_6_4"]

V_LABEL = r"midstance velocity $\dot\theta_0$"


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
            c1 = ctx.regions.extended["x"][1]
            assert c1 is not None                    # defined for n >= 1
            lo1, hi1 = c1.envelope()
            ax.plot(c1.v0, lo1, "m-", lw=1.2, label=r"$\bar C_1^{x}$ (dead-beat steps)")
            ax.plot(c1.v0, hi1, "m-", lw=1.2)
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
    r = simulate(ctx.model, ctl, ctx.gait, steps=steps, seed=0, negative_pushoff=s.negative_pushoff,
                 **cast(dict[str, Any], {f"m_{kind}": levels}))
    fig, ax = plt.subplots(figsize=(6.2, 4.2), constrained_layout=True)
    ok = ~r.failed
    ax.plot(levels[ok], r.mean_error[ok], "o-", ms=3, label=r"mean $|\tilde\theta_0 - \dot\theta^*|$")
    ax.plot(levels[ok], r.max_error[ok], "s-", ms=3, label="max")
    ax.plot(levels[ok], r.std_error[ok], "^-", ms=3, label="std")
    if r.failed.any():
        ax.axvline(levels[r.failed].min(), color="r", ls="--", label="first failing level")
    ax.set_xlabel(f"noise level $m_{kind}$")
    ax.set_ylabel("velocity error")
    ax.legend(fontsize=8)
    ax.set_title(title)
    return fig


def run(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None
        ) -> StudyOutput:
    out = Path(out_dir)
    s = RobustnessSettings(steps=2000, seeds=2, surface_points=5) if quick else RobustnessSettings()
    n = 61 if quick else 121
    progress("regions of Ranger")
    ctx = design_context(resolution=201 if quick else 401)
    alpha, _ = fit_step_time_slope(ctx)
    ctl = thesis_controller(ctx, alpha)
    progress("controller metrics")
    m = controller_metrics(ctx, ctl)
    figs: list[tuple[str, str, str]] = []

    def save(fig: Any, fid: str, caption: str) -> None:
        p = out / f"fig-{fid}.png"
        save_figure(fig, p)
        figs.append((fid, str(p), caption))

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
    K = 200 if quick else 1000

    def tolerable(v0: float, kind: str, hi: float) -> float:
        def runf(mm: np.ndarray) -> np.ndarray:
            res = simulate(ctx.model, ctl, ctx.gait, steps=10, v_init=np.full(mm.shape + (K,), v0),
                           perturb_first=False, seed=7, negative_pushoff=s.negative_pushoff,
                           **cast(dict[str, Any], {f"m_{kind}": np.repeat(mm[..., None], K, axis=-1)}))
            return np.asarray(~res.failed.any(axis=-1))
        return float(threshold(runf, 0.0, hi, tol=s.tol))

    mx_001, mx_07 = tolerable(0.01, "x", 0.2), tolerable(0.7, "x", 0.2)
    rec_levels = {(v0, kind): tolerable(v0, kind, 0.3) for v0 in (0.01, 0.7) for kind in ("v", "p")}
    progress("negative push-offs counted as failures")
    s_fail = dataclasses.replace(s, negative_pushoff="fail")
    mp_fail = float(threshold(survival(ctx, ctl, steps=s_fail.steps, seeds=s_fail.seeds,
                                        negative_pushoff="fail", m_p=None), 0.0, 0.2, tol=s.tol))

    g = ctx.gait
    claims: list[Claim] = [
        claim("ctl-alpha", "6.2.3", "slope α of the line fitted to the minimum-step-time boundary (6.7)", 0.82, alpha, tol=0.015,
              explanation="least squares through the origin over the whole step-time-active lower boundary of C̄_∞^x; the thesis fitted by eye"),
        claim("ctl-nu-x", "6.2.5", "largest ν_x along the thesis step-size controller (< 0.62)", 0.62, m.nu_x_max, tol=0.0, upper=True),
        claim("ctl-nu-x-tight", "6.2.5", "the bound 0.62 is tight (largest ν_x within 0.01 of it)", 0.62, m.nu_x_max, tol=0.01),
        claim("ctl-nu-p", "6.2.6", "largest ν_p along the thesis controller (< 0.72)", 0.72, m.nu_p_max, tol=0.0, upper=True),
        claim("ctl-nu-p-at", "6.2.6", "velocity where ν_p is largest (≈ 0.12)", 0.12, m.nu_p_max_at, tol=0.01),
        claim("ctl-nu-p-small", "6.2.6", "ν_p for small disturbances (< 0.55; |θ̇0 − θ̇*| <= 0.02)", 0.55, m.nu_p_small, tol=0.0, upper=True),
        claim("ctl-tcot", "D.3", "TCOT c_1* of the nominal step (≈ 0.12)", 0.12, m.tcot_nominal, tol=0.005),
        claim("ctl-cmin", "D.3", "lowest next-step TCOT c_1^min over C̄_∞^x", None, cmin),
        claim("ctl-margin", "6.2.3", "smallest distance of u_x to the boundary of C̄_∞^x over C_∞ (negative: the curve leaves the region at large θ̇0)",
              None, m.margin_min),
        claim("rob-Mv", "6.3", "largest tolerable velocity noise M_v", 0.092, rb.M_v, tol=0.002),
        claim("rob-Mv-mode", "6.3", "failure above M_v by negative velocity (1 = yes)", 1.0,
              float(rb.failure_modes["v"] == NEGATIVE_VELOCITY), tol=0),
        claim("rob-Mx", "6.3", "largest tolerable step-size noise M_x", 0.082, rb.M_x, tol=0.002),
        claim("rob-Mx-mode", "6.3", "failure above M_x by flight after push-off (1 = yes)", 1.0,
              float("3.15a" in str(rb.failure_modes["x"])), tol=0),
        claim("rob-Mp", "6.3", "largest tolerable push-off noise M_p", 0.027, rb.M_p, tol=0.001),
        claim("rob-Mp-mode", "6.3", "failure above M_p by flight after push-off (1 = yes)", 1.0,
              float("3.15a" in str(rb.failure_modes["p"])), tol=0),
        claim("rob-Mv-rel", "6.3", "M_v relative to θ̇* (48%)", 0.48, rb.M_v / g.v, tol=0.015),
        claim("rob-Mx-rel", "6.3", "M_x relative to x* (23%)", 0.23, rb.M_x / g.x, tol=0.01),
        claim("rob-Mp-rel", "6.3", "M_p relative to p* (59%)", 0.59, rb.M_p / g.p, tol=0.03),
        claim("rec-05-five", "6.3", "noise-free recovery from 0.5: within 10% of θ̇* after five steps (relative error)",
              0.10, float(err5[1]), tol=0.0, upper=True),
        claim("rec-005-five", "6.3", "noise-free recovery from 0.05: within 10% of θ̇* after five steps (relative error)",
              0.10, float(err5[0]), tol=0.0, upper=True,
              explanation=(f"after five steps the error is {100 * err5[0]:.1f}% (10.5% with the thesis' α = 0.82), "
                           f"within 10% after six; the recovery from 0.5 meets the statement ({100 * err5[1]:.1f}%)")),
        claim("rec-tcot-005", "6.3", "10-step TCOT of the recovery from 0.05", 0.131, float(rec.tcot[0]), tol=0.005),
        claim("rec-tcot-05", "6.3", "10-step TCOT of the recovery from 0.5", 0.093, float(rec.tcot[1]), tol=0.005),
        claim("rec-mx-001", "6.3", "tolerable step-size noise recovering from 0.01 (K runs of 10 steps)", 0.058, mx_001, tol=0.003),
        claim("rec-mx-07", "6.3", "tolerable step-size noise recovering from 0.7 (= M_x)", 0.082, mx_07, tol=0.003),
        *[claim(f"rec-m{kind}-{str(v0).replace('.', '')}", "6.3",
                f"recovering from {v0}: largest m_{kind} with all K runs of 10 steps returning (thesis: all m_{kind} <= M_{kind})",
                {"v": 0.092, "p": 0.027}[kind], level, tol={"v": 0.002, "p": 0.001}[kind],
                explanation=f"our M_{kind} = {getattr(rb, f'M_{kind}'):.4f}")
          for (v0, kind), level in rec_levels.items()],
        claim("rob-Mp-fail", "new", "M_p when a negative noisy push-off counts as failure instead of being clipped to 0",
              None, mp_fail, explanation=f"clipped (a real actuator, the default): {rb.M_p:.4f}"),
        claim("ctl-basin", "2.5.3", "basin of attraction of the thesis controller as a fraction of μ(C_∞)", None, m.basin_fraction),
        claim("ctl-invariant", "2.5.3", "invariant set of the thesis controller as a fraction of μ(C_∞)", None, m.invariant_fraction),
        claim("ctl-push-margin", "6.2.6", "smallest margin of u_p inside the viable push-offs V̄^p_{u_x}", None, m.push_margin_min),
    ]
    arrays = {"surface": surf}
    meta = {"alpha": alpha, "metrics": m.record(),
            "robustness": {k: v for k, v in rb.record().items() if k != "surface"},
            "settings": dataclasses.asdict(s)}
    summary = (f"α = {alpha:.4f}; ν_x ≤ {m.nu_x_max:.3f}, ν_p ≤ {m.nu_p_max:.3f} at {m.nu_p_max_at:.3f}; "
               f"M_v = {rb.M_v:.4f}, M_x = {rb.M_x:.4f}, M_p = {rb.M_p:.4f}")
    return StudyOutput("controller", "Chapter 6, App. D", summary, figs, claims, arrays, meta)


def pareto_figure(front: dict[str, Any]) -> Any:
    """The front in the (worst-case ν, recovery TCOT) plane, coloured by M_v, thesis marked."""
    pts = front["all"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), constrained_layout=True)
    nu = np.array([q["nu_max"] for q in pts])
    tc = np.array([q["tcot"] for q in pts])
    mv = np.array([q["M_v"] for q in pts])
    on = np.array([any(q is r or q == r for r in front["front"]) for q in pts])
    sc = axes[0].scatter(nu, tc, c=mv, cmap="viridis", s=np.where(on, 45, 15), edgecolors=np.where(on, "k", "none"))
    fig.colorbar(sc, ax=axes[0], label="$M_v$")
    t = front["thesis"]
    axes[0].plot([t["nu_max"]], [t["tcot"]], "r*", ms=14, label="thesis controller")
    axes[0].set_xlabel(r"worst-case relative error $\nu$ (6.5) over the design range")
    axes[0].set_ylabel("mean 10-step recovery TCOT")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Pareto front (ringed: non-dominated)")
    al = np.array([q["params"]["alpha_left"] for q in pts])
    ar = np.array([q["params"]["alpha_right"] for q in pts])
    axes[1].plot(nu, al, "o-", label=r"$\alpha_L$ (slow side)")
    axes[1].plot(nu, ar, "s-", label=r"$\alpha_R$ (fast side)")
    axes[1].axhline(t["params"]["alpha_left"], color="r", ls=":", label=r"thesis $\alpha$")
    axes[1].set_xlabel(r"worst-case $\nu$")
    axes[1].set_ylabel("slope")
    axes[1].legend(fontsize=8)
    axes[1].set_title("optimised slopes")
    fig.suptitle(f"Step-size controllers by ε-constraint LPs (worst-case margin: optimised "
                 f"{min(q['margin_min'] for q in pts):.4f}, thesis {t['margin_min']:.4f})")
    return fig


def run_pareto(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None
               ) -> StudyOutput:
    from ..synthesis.pareto import ParetoSettings, pareto_front
    out = Path(out_dir)
    ctx = design_context(resolution=201 if quick else 401)
    s = ParetoSettings(steps=1000 if quick else 4000, samples=61 if quick else 121,
                       x_points=301)
    front = pareto_front(ctx, s, progress).document()
    p = out / "fig-pareto.png"
    save_figure(pareto_figure(front), p)
    t = front["thesis"]
    best = min(front["at_least_as_good_as_thesis"], key=lambda q: q["nu_max"], default=None)
    claims = [
        claim("pareto-size", "new", "distinct non-dominated controllers on the front", None, float(len(front["front"]))),
        claim("pareto-better", "new", "optimised controllers at least as good as the thesis one in worst-case margin and ν at equal nominal TCOT",
              None, float(len(front["at_least_as_good_as_thesis"]))),
        claim("pareto-thesis-margin", "6.2.3", "worst-case margin of the thesis controller over the design range", None, t["margin_min"]),
    ]
    if best is not None:
        claims.append(claim("pareto-best-nu", "new", "lowest worst-case ν among them (thesis: " f"{t['nu_max']:.4f})",
                            None, best["nu_max"],
                            explanation=f"α_L = {best['params']['alpha_left']:.4f}, α_R = {best['params']['alpha_right']:.4f}; "
                                        f"margin {best['margin_min']:.4f} vs {t['margin_min']:.4f}"))
    summary = (f"{len(front['front'])} non-dominated of {len(front['all'])} LP controllers; "
               f"{len(front['at_least_as_good_as_thesis'])} at least as good as the thesis controller")
    return StudyOutput("pareto", "Chapter 6 (extension): optimised controllers", summary,
                       [("pareto", str(p), "the ε-constraint front of step-size controllers, thesis controller marked")],
                       claims, {"nu": np.array([q["nu_max"] for q in front["all"]])},
                       {"front": front})
