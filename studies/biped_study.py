"""Study "biped": the controllers designed on Ranger's IP proxy (Ch. 6) run on a multibody planar
biped in MuJoCo (:mod:`gaitsynth.synthesis.biped`; optional extra [sim]).

Per controller -- the thesis controller (6.14), the most robust one for velocity noise and (full
mode) three points of the Pareto front -- a 500-step walk from v*, and the noise thresholds M_v,
M_x, M_p on the biped by the model's bisection, beside the model's simulated ones (same steps,
seeds and tolerance), its guaranteed ones and the robustness limit M* (Sec. 6.3, 2.2.2).  Once:
the biped's step map against the IP's over the design range, the largest midstance pushes the
thesis controller survives (walking 20 more steps), and a stick-figure strip of its recovery
from a velocity perturbation.  All claims are new (the thesis has no multibody check); a
controller that falls is reported with the step and the state, no tolerance is chosen.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from .claims import StudyOutput, claim
from .plots import save_figure

__all__ = ["run"]

WALK_STEPS = 500
RECOVERY_FROM = (0.05, 0.5)
"""The initial velocities of the thesis' noise-free recoveries (Fig. 6.5)."""


def _steps_to(v: np.ndarray, v_star: float) -> float:
    """The first step from which the velocity stays within 10 % of v* (NaN: it does not)."""
    inside = np.abs(np.asarray(v, float) - v_star) <= 0.1 * v_star
    for k in range(len(inside)):
        if inside[k:].all():
            return float(k)
    return float("nan")


@dataclasses.dataclass(frozen=True, kw_only=True)
class BipedStudySettings:
    """The biped study's resolutions (``quick()``: coarser, no Pareto controllers): the design
    regions' samples, the most robust search, the thresholds' run length and bisection
    tolerance, the step map's grid and the pushes' bisection tolerance."""

    resolution: int = 401
    search: Any = None
    pareto: bool = True
    threshold_steps: int = 200
    threshold_tol: float = 5e-3
    map_points: tuple[int, int, int] = (7, 7, 7)
    push_tol: float = 2e-3

    @classmethod
    def quick(cls) -> BipedStudySettings:
        import gaitsynth as gs
        return cls(resolution=201, pareto=False, threshold_steps=50, threshold_tol=1e-2, map_points=(3, 3, 3), push_tol=1e-2,
                   search=gs.robust.MostRobustSettings(samples=4, starts=1, max_evaluations=30,
                                                      search=gs.robust.GuaranteeSettings(cells=400, tol=1e-3),
                                                      final=gs.robust.GuaranteeSettings(cells=1000)))


def _controllers(s: BipedStudySettings, progress: Callable[[str], None]) -> tuple[Any, list[tuple[str, Any]]]:
    import gaitsynth as gs
    ctx = gs.design_context(resolution=s.resolution)
    out: list[tuple[str, Any]] = [("thesis", gs.thesis_controller(ctx))]
    progress("most robust controller (v)")
    search = s.search if s.search is not None else gs.robust.MostRobustSettings()
    out.append(("most-robust (v)", gs.robust.most_robust_controller(ctx, "v", settings=search).controller))
    if s.pareto:
        progress("Pareto front")
        front = gs.pareto_front(ctx, gs.synthesis.ParetoSettings(check_samples=0)).front
        for k in sorted({0, len(front) // 2, len(front) - 1}):
            out.append((f"pareto:{k}", front[k].controller))
    return ctx, out


def run(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None) -> StudyOutput:
    out = Path(out_dir)
    title = "Ch. 6 on a multibody biped (MuJoCo): the IP's controllers off the model"
    try:
        from ..synthesis import biped as B
        B.require_mujoco()
    except Exception as exc:            # the optional extra is missing: say so, claim nothing
        return StudyOutput("biped", title, f"not run: {exc}", [], [], {}, {"skipped": str(exc)})
    import gaitsynth as gs
    settings = BipedStudySettings.quick() if quick else BipedStudySettings()
    ctx, controllers = _controllers(settings, progress)
    t_steps, tol = settings.threshold_steps, settings.threshold_tol
    claims: list[Any] = []
    rows: list[dict[str, Any]] = []
    limits: dict[str, float] = {}
    progress("robustness limits M*")
    limit_settings = gs.robust.LimitSettings(engine="grid", grid=gs.regions.GridSettings(state_points=201, control_points=(61, 41)),
                                      tol=1e-3, sweep=0)
    for k in "vxp":
        limits[k] = float(gs.robust.robustness_limit(ctx.model, k, nominal=ctx.gait.v, settings=limit_settings).M_star)
    for label, ctl in controllers:
        progress(f"biped: {label}")
        rep = B.biped_report(ctl, ctx.model, label=label, steps=WALK_STEPS, thresholds=True, threshold_steps=t_steps,
                             tol=tol, design=ctx)
        guaranteed = {k: float(gs.robust.guaranteed_tolerance(ctx.model, ctl, k, ctx.gait.v).m) for k in "vxp"}
        r = rep.run
        fall = "" if not r.fell else (f"; it FELL at step {r.fall_step} ({r.fall_reason}; midstance velocity "
                                      f"{r.fall_state['v_seen']:.4f}, commands x {r.fall_state['x']:.4f}, "
                                      f"p {r.fall_state['p']:.4f})" if r.fall_state else "")
        claims.append(claim(f"biped-walk-{label}", "6.3", f"the biped walks {WALK_STEPS} steps from v* on the "
                            f"{label} controller (steps walked)", None, r.steps_walked,
                            explain=f"walked {{ours:.0f}} of {WALK_STEPS}{fall}"))
        assert rep.thresholds is not None and rep.model_thresholds is not None
        for k in "vxp":
            claims.append(claim(f"biped-M{k}-{label}", "6.3", f"M_{k} of the {label} controller on the biped "
                                f"({t_steps}-step runs, the model's bisection)", None, rep.thresholds[k],
                                explain="biped {ours:.4f}; model simulated {model:.4f}, guaranteed {guaranteed:.4f}, "
                                        "limit M* {limit:.4f}",
                                values={"model": rep.model_thresholds[k], "guaranteed": guaranteed[k], "limit": limits[k]},
                                resolution=tol))     # a bisection's result: a point of its lattice
        rows.append({"controller": label, "steps_walked": r.steps_walked, "fell": r.fell, "fall": r.fall,
                     "thresholds": rep.thresholds, "model_thresholds": rep.model_thresholds,
                     "guaranteed": guaranteed, "limit": limits, "v_settled": float(np.mean(r.v[-20:]))})
    progress("biped step map")
    smap = B.step_map(ctx.model, points=settings.map_points)
    claims.append(claim("biped-map-max", "3.1, 6.1", "the biped's step map against the IP's (eq. 3.14): largest "
                        "|v1 error| over the design range where both step", None, smap.max_error,
                        explain="max {ours:.4f}, RMS {rms:.4f} over {n:.0f} steps; {dis:.0f} grid points where one of "
                                "the two steps and the other fails",
                        values={"rms": smap.rms_error, "n": float(smap.both.sum()), "dis": float(smap.disagreements)}))
    thesis = controllers[0][1]
    progress("pushes")
    push_tol = settings.push_tol
    pushes = {"forward": B.largest_push(thesis, tol=push_tol), "backward": B.largest_push(thesis, tol=push_tol, direction=-1.0)}
    for d, m in pushes.items():
        claims.append(claim(f"biped-push-{d}", "6.3", f"the largest {d} push at midstance (a velocity change, IP units) "
                            "the biped survives on the thesis controller, walking 20 more steps", None, m,
                            resolution=push_tol))
    figures = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    smap.plot(axes[0])
    for label, ctl in controllers:
        w = B.walk(ctl, steps=60, label=label, m_v=0.02, seed=1)
        axes[1].plot(w.v, ".-", ms=2, label=f"{label} (±0.02 velocity noise)")
    axes[1].set_xlabel("step")
    axes[1].set_ylabel("midstance velocity (IP units)")
    axes[1].legend(fontsize=7)
    path = out / "fig-biped-map.png"
    save_figure(fig, path)
    figures.append(("biped-map", str(path), "the biped's step map against the IP's, and walks under velocity noise"))
    progress("recoveries (Fig. 6.5)")
    v_star = float(thesis.step.v_star)
    for v0 in RECOVERY_FROM:
        walked = B.walk(thesis, steps=10, v_init=v0, label="thesis")
        history = gs.simulate(ctx.model, thesis, ctx.gait, steps=10, v_init=v0, keep_history=True,
                              perturb_first=False).history
        model = np.ravel(np.asarray(history, float))
        claims.append(claim(f"biped-recovery-{v0:g}", "6.3, Fig. 6.5", f"steps the biped takes from v0 = {v0:g} to within "
                            "10 % of v* on the thesis controller (the thesis: five, on the IP model)", None,
                            _steps_to(walked.v, v_star),
                            explain="{ours:.0f} on the biped (10 steps walked: {walked:.0f}), {model:.0f} on the model",
                            values={"walked": float(walked.steps_walked), "model": _steps_to(model, v_star)}))
    progress("recovery strip")
    rec = B.walk(thesis, steps=6, v_init=RECOVERY_FROM[-1], frames=60, label="thesis")
    fig, ax = plt.subplots(figsize=(11, 2.6), constrained_layout=True)
    B.stick_figure(rec, ax)
    ax.set_title(f"thesis controller: recovery from v0 = {RECOVERY_FROM[-1]:g} (Fig. 6.5; midstance velocities "
                 f"{np.round(rec.v, 3).tolist()})", fontsize=9)
    path = out / "fig-biped-recovery.png"
    save_figure(fig, path)
    figures.append(("biped-recovery", str(path), "stick figures of the biped recovering from a velocity perturbation"))
    fell = [str(r["controller"]) for r in rows if r["fell"]]
    summary = (f"{len(controllers)} controllers on the MuJoCo biped: "
               + (f"fell: {', '.join(fell)}" if fell else f"all walked {WALK_STEPS} steps")
               + f"; step-map error max {smap.max_error:.3g}, RMS {smap.rms_error:.3g}")
    return StudyOutput("biped", title, summary, figures, claims,
                       {"map_biped": smap.biped, "map_ip": smap.ip}, {"controllers": rows, "pushes": pushes})
