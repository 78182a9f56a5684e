"""Study "passive": the simplest walker's periodic gaits, Floquet multipliers, continuation in the
slope, its basin of attraction in the thesis' axes, and the comparison with the actuated IP
(thesis Sec. 3.3, Fig. 3.7, App. A)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import cast

import matplotlib.pyplot as plt
import numpy as np

import gaitsynth as gs

from ..models.walker_gaits import PassiveGait, from_thesis_axes, stability_limit, sweep
from .claims import StudyOutput, claim
from .plots import Figures

__all__ = ["ip_yardstick", "run"]


def ip_yardstick(basin: gs.walker.PassiveBasin) -> gs.regions.RegionSequence:
    """The regions of the unconstrained IP for the target at the gait's midstance speed: the area
    of C̄_∞^x is the yardstick of the basin's area (thesis Sec. 3.3)."""
    return gs.controllable(gs.IP2D(), basin.gait.midstance_velocity, resolution=201)


def _crossing(rows: list[tuple[float, PassiveGait | None, PassiveGait | None]], lost: float
              ) -> tuple[str, dict[str, float]]:
    """How the long-period gait loses stability, from the first unstable gait of the sweep: an
    explanation template and its values (the critical multiplier, real or complex)."""
    after = next((r for r in rows if r[0] > lost and r[1] is not None), None)
    if after is None or after[1] is None:
        return "no one-step gait found above the slope {ours:.4f} in the sweep", {}
    mu = complex(after[1].multipliers[np.argmax(np.abs(after[1].multipliers))])
    kind = ("a real multiplier below -1: period doubling" if abs(mu.imag) < 1e-9 and mu.real < 0 else
            "a real multiplier above 1" if abs(mu.imag) < 1e-9 else "a complex pair leaving the unit circle")
    return ("at γ = {g_after:.4f}, past the limit, the largest Floquet multiplier is {mu_re:.3f}{mu_im:+.3f}i (" + kind + ")",
            {"g_after": float(after[0]), "mu_re": mu.real, "mu_im": mu.imag})


@dataclasses.dataclass(frozen=True, kw_only=True)
class PassiveStudySettings:
    """The passive walker study's resolutions (``quick()``: coarser): the slopes of the
    continuation in [0.001, 0.02], the basin's grid and its steps."""

    slopes: int = 39
    basin_resolution: int = 81
    basin_steps: int = 40

    @classmethod
    def quick(cls) -> PassiveStudySettings:
        return cls(slopes=12, basin_resolution=41, basin_steps=30)


def run(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None
        ) -> StudyOutput:
    out = Path(out_dir)
    settings = PassiveStudySettings.quick() if quick else PassiveStudySettings()
    progress("gaits at γ = 0.009")
    g9 = {g.kind: g for g in gs.walker.passive_gaits(0.009)}
    lp, sp = g9["long-period"], g9["short-period"]
    progress("continuation in γ")
    slopes = np.linspace(0.001, 0.02, settings.slopes)
    rows = sweep(slopes)
    progress("basin at γ = 0.004")
    b = gs.walker.passive_basin(0.004, resolution=settings.basin_resolution, steps=settings.basin_steps)
    ip = ip_yardstick(b)
    ip_area = ip.extended_infinity("x").measure
    area_ratio = b.area / ip_area
    figs = Figures(out)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for name, k, st in (("long-period", 1, "o-"), ("short-period", 2, "s-")):
        gg = [(r[0], cast(PassiveGait, r[k])) for r in rows if r[k] is not None]   # k = 1, 2: the gaits
        axes[0].plot([a for a, _ in gg], [q.theta for _, q in gg], st, ms=3, label=name)
        axes[1].plot([a for a, _ in gg], [q.largest_multiplier for _, q in gg], st, ms=3, label=name)
    axes[0].set_xlabel(r"slope $\gamma$")
    axes[0].set_ylabel(r"$\theta^*$ just after heel strike")
    axes[0].legend()
    axes[1].axhline(1, color="k", lw=0.8)
    axes[1].set_yscale("log")
    axes[1].set_xlabel(r"slope $\gamma$")
    axes[1].set_ylabel("largest |Floquet multiplier|")
    axes[1].legend()
    fig.suptitle("Simplest walker: one-step gaits and their stability")
    figs.save(fig, "passive-gaits", "θ* and the largest Floquet multiplier of both gaits against the slope")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    reg = ip.extended["x"][-1]
    assert reg is not None                           # C̄_∞^x of a controllable sequence
    lo, hi = reg.envelope()
    axes[0].fill_between(reg.v0, lo, hi, color="0.85", label=r"IP $\bar C^{x}_\infty$")
    b.plot(axes[0])
    axes[0].plot([], [], "s", color="C3", label="simplest walker basin")
    axes[0].set_xlim(0, 1)
    axes[0].set_xlabel(r"velocity at the previous midstance")
    axes[0].set_ylabel(r"step size $x_{st}$")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Fig. 3.7: basin {100 * area_ratio:.2f}% of $\\bar C^x_\\infty$ in area")
    V, X = np.meshgrid(b.v_axis, b.x_axis, indexing="ij")
    th, thd = from_thesis_axes(V, X, 0.004)
    axes[1].scatter(th[b.basin], thd[b.basin], s=2, color="C3")
    axes[1].set_xlabel(r"$\theta$ just after heel strike")
    axes[1].set_ylabel(r"$\dot\theta$ just after heel strike")
    axes[1].set_title("the same basin in (θ, θ')")
    figs.save(fig, "3.7", "the simplest walker's basin (γ = 0.004) against the IP's C̄_∞^x")
    lost = stability_limit(rows)
    garcia_a = "Garcia et al. 1998 [27], as cited in App. A"
    crossing, cross_vals = _crossing(rows, lost)
    garcia = "Garcia et al. 1998 [27] (their published fixed points), as cited in Sec. 3.3"
    g_tol, g_basis = 1e-9, "the accuracy of both computations (Garcia et al.'s digits, our 1e-12 integration)"
    claims = [
        claim("sw-lp-theta", "3.3 [27]", "long-period gait at γ = 0.009: θ*", "0.20031090049483", lp.theta,
              tol=g_tol, basis=g_basis, source=garcia),
        claim("sw-lp-thetadot", "3.3 [27]", "long-period gait at γ = 0.009: θ'*", "-0.19983247291764", lp.thetadot,
              tol=g_tol, basis=g_basis, source=garcia),
        claim("sw-sp-theta", "3.3 [27]", "short-period gait at γ = 0.009: θ*", "0.19393736960624", sp.theta,
              tol=g_tol, basis=g_basis, source=garcia),
        claim("sw-lp-stable", "3.3", "the long-period gait is stable at γ = 0.009 (largest |multiplier|)", None,
              lp.largest_multiplier),
        claim("sw-loses-stability", "App. A, 3.3", "slope above which the one-step (long-period) gait is unstable "
              "(App. A: a stable gait for γ <= 0.015, Garcia et al.; Sec. 3.3's 'stable periodic gaits below γ ≈ 0.019', "
              "citing [75], is not compared)", "0.015", lost, source=garcia_a,
              explain=crossing + "; Sec. 3.3's slope (citing [75]) is of stable gaits of any period, which this one-step "
                      "search does not compute", values=cross_vals),
        claim("sw-basin-ratio", "3.3", "basin area / area of the IP's C̄_∞^x (text 0.6%; caption: about 2%)", "0.006",
              area_ratio,
              explain="our basin is computed (simulated, {res:.0f}x{res:.0f} grid) and mapped to the thesis' axes by "
                      "energy conservation in stance and the step size 2 sin θ⁺; the thesis' basin is not computed but "
                      "copied approximately from [75] (its footnote 4), and its text and caption give different shares",
              values={"res": float(len(b.v_axis))}),
        claim("sw-A-gait", "App. A", "μ(V_∞ \\ C_∞) for the target 'the stable gait' in the grid's area (finite-step viable minus basin)",
              None, b.viable_area - b.area),
        claim("sw-A-still", "App. A", "target 'standing still': C_∞ is empty on a slope, so V_∞ \\ C_∞ is the whole finite-step "
              "viable set (area)", None, b.viable_area),
    ]
    return StudyOutput("passive", "Sec. 3.3, App. A: the passive simplest walker",
                       f"γ = 0.009 gaits to {abs(lp.theta - 0.20031090049483):.1e}; basin at γ = 0.004 is "
                       f"{100 * area_ratio:.2f}% of the IP's C̄_∞^x", figs, claims,
                       {"basin": b.basin}, {"basin_area": b.area, "ip_region_area": ip_area, "area_ratio": area_ratio})
