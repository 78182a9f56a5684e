"""Study "passive": the simplest walker's periodic gaits, Floquet multipliers, continuation in the
slope, its basin of attraction in the thesis' axes, and the comparison with the actuated IP
(thesis Sec. 3.3, Fig. 3.7, App. A)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from ..models import IP2D
from ..models.simplest_walker import SimplestWalker, WalkerParams
from ..regions import IntervalSet, RegionEngine, RegionSettings

from .claims import StudyOutput, claim
from .plots import save_figure

__all__ = ["find_gait", "gaits", "basin", "to_thesis_axes", "from_thesis_axes", "passive_report", "run"]

SEEDS = {"stable": (0.2, -0.2), "unstable": (0.194, -0.2035)}   # (θ, θ') guesses at γ = 0.009


def _map(w: SimplestWalker, z: np.ndarray) -> np.ndarray:
    r = w.step(float(z[0]), float(z[1]))
    return r.next_state if r.ok else np.full(2, np.nan)


def find_gait(w: SimplestWalker, guess: tuple[float, float], *, tol: float = 1e-12, iters: int = 30,
              h: float = 1e-7) -> dict[str, Any] | None:
    """Newton on F(z) - z = 0 for the one-step map (central-difference Jacobian); the Floquet
    multipliers are the eigenvalues of the map's Jacobian at the fixed point."""
    z = np.asarray(guess, float)
    for _ in range(iters):
        F = _map(w, z)
        if np.isnan(F).any():
            return None
        J = np.column_stack([(_map(w, z + h * e) - _map(w, z - h * e)) / (2 * h) for e in np.eye(2)])
        if np.isnan(J).any():
            return None
        dz = np.linalg.solve(J - np.eye(2), -(F - z))
        z = z + dz
        if np.max(np.abs(dz)) < tol:
            break
    else:
        return None
    J = np.column_stack([(_map(w, z + h * e) - _map(w, z - h * e)) / (2 * h) for e in np.eye(2)])
    mult = np.linalg.eigvals(J)
    r = w.step(float(z[0]), float(z[1]))
    return {"theta": float(z[0]), "thetadot": float(z[1]), "period": float(r.period),
            "multipliers": mult, "stable": bool(np.max(np.abs(mult)) < 1),
            "midstance_velocity": float(abs(r.midstance_velocity))}


def gaits(slope: float) -> list[dict[str, Any]]:
    """The long-period (stable at small slopes) and short-period gaits at ``slope``, continued
    from γ = 0.009 (a slope without gaits returns an empty list)."""
    out = []
    for kind, seed in SEEDS.items():
        z = seed
        path = np.linspace(0.009, slope, max(2, int(abs(slope - 0.009) / 0.0005) + 2))
        g = None
        for gam in path:
            g = find_gait(SimplestWalker(slope=float(gam)), z)
            if g is None:
                break
            z = (g["theta"], g["thetadot"])
        if g is not None:
            out.append({"kind": "long-period" if kind == "stable" else "short-period", **g})
    return out


def sweep(slopes: np.ndarray) -> list[tuple[float, Any, Any]]:
    """Both gaits along sorted slopes by one continuation pass each way from γ = 0.009:
    rows (γ, long-period or None, short-period or None)."""
    slopes = np.sort(np.asarray(slopes, float))
    found: dict[float, dict[str, Any]] = {float(g): {} for g in slopes}
    for kind, seed in SEEDS.items():
        for part in (slopes[slopes >= 0.009], slopes[slopes < 0.009][::-1]):
            z: tuple[float, float] | None = seed
            last = 0.009
            for gam in part:
                if z is None:
                    break
                # small continuation steps between far-apart slopes
                for mid in np.linspace(last, gam, max(2, int(abs(gam - last) / 0.0005) + 2))[1:]:
                    g = find_gait(SimplestWalker(slope=float(mid)), z)
                    z = None if g is None else (g["theta"], g["thetadot"])
                    if z is None:
                        break
                last = float(gam)
                if z is not None:
                    found[float(gam)][kind] = g
    return [(g, found[float(g)].get("stable"), found[float(g)].get("unstable")) for g in slopes]


def from_thesis_axes(v_mid: np.ndarray, x_st: np.ndarray, slope: float) -> tuple[np.ndarray, np.ndarray]:
    """Post-collision (θ, θ') from the thesis' axes of Fig. 3.7: the step size x_st = 2 sin θ⁺ of
    the heel strike and the speed |θ'| at the midstance (θ = γ) before it.  Energy
    ½θ'² + cos(θ - γ) is conserved in stance, then the transition law applies."""
    th_plus = np.arcsin(np.clip(x_st / 2, 0, 1))
    th_minus = -th_plus
    w2 = v_mid**2 + 2 * (1 - np.cos(th_minus - slope))
    thd_minus = -np.sqrt(w2)
    return th_plus, np.cos(2 * th_minus) * thd_minus


def to_thesis_axes(theta: np.ndarray, thetadot: np.ndarray, slope: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`from_thesis_axes`: (|θ'| at the previous midstance, step size)."""
    th_minus = -np.asarray(theta)
    thd_minus = np.asarray(thetadot) / np.cos(2 * th_minus)
    v2 = thd_minus**2 - 2 * (1 - np.cos(th_minus - slope))
    return np.sqrt(np.maximum(v2, 0)), 2 * np.sin(np.asarray(theta))


def basin(slope: float, gait: dict[str, Any], v_axis: np.ndarray, x_axis: np.ndarray, *,
          steps: int = 40, tol: float = 1e-3, dt: float = 0.01) -> dict[str, np.ndarray]:
    """Basin of attraction of ``gait`` on a grid of the thesis' axes: iterate the vectorised step
    map; a state is in the basin if it never falls and ends within ``tol`` of the fixed point.
    Also the states that never fall within ``steps`` steps (a finite-step viable set)."""
    w = SimplestWalker(slope=slope)
    V, X = np.meshgrid(v_axis, x_axis, indexing="ij")
    th, thd = from_thesis_axes(V, X, slope)
    z = np.stack([th.ravel(), thd.ravel()])
    alive = np.isfinite(z).all(0)
    for _ in range(steps):
        idx = np.flatnonzero(alive)
        if len(idx) == 0:
            break
        r = w.step_many(z[0, idx], z[1, idx], dt=dt)
        z[:, idx] = r.next_state.T
        alive[idx[~r.ok]] = False
    z_star = np.array([gait["theta"], gait["thetadot"]])
    near = alive & (np.max(np.abs(z - z_star[:, None]), axis=0) < tol)
    return {"V": V, "X": X, "basin": near.reshape(V.shape), "survives": alive.reshape(V.shape)}


def passive_report(slope: float, resolution: int, *, steps: int = 40) -> dict[str, Any]:
    """The `gaitsynth passive` document: gaits, basin area in the thesis' axes, and its ratio to
    the area of C̄_∞^x of the unconstrained IP for the gait's midstance speed."""
    WalkerParams(slope=slope)   # validates
    if resolution < 3:
        raise ValueError(f"resolution must be >= 3, got {resolution}")
    found = gaits(slope)
    doc: dict[str, Any] = {"slope": slope, "gaits": [
        {"kind": g["kind"], "theta": g["theta"], "thetadot": g["thetadot"], "period": g["period"],
         "multipliers": [[float(m.real), float(m.imag)] for m in g["multipliers"]], "stable": g["stable"],
         "midstance_velocity": g["midstance_velocity"]} for g in found]}
    stable = [g for g in found if g["stable"]]
    if not stable:
        doc.update({"basin_area": None, "ip_region_area": None, "area_ratio": None,
                    "note": "no stable one-step gait at this slope" + ("" if found else " (no gait found)")})
        return doc
    g = stable[0]
    v_star, x_star = g["midstance_velocity"], 2 * np.sin(g["theta"])
    v_axis = np.linspace(0, min(1.0, 6 * v_star + 0.05), resolution)
    x_axis = np.linspace(0, min(2.0, 2.5 * x_star), resolution)
    b = basin(slope, g, v_axis, x_axis, steps=steps)
    cell = (v_axis[1] - v_axis[0]) * (x_axis[1] - x_axis[0])
    area = float(b["basin"].sum() * cell)
    ip = RegionEngine(IP2D(), RegionSettings(resolution=201)).controllable(IntervalSet.point(v_star))
    ip_area = ip.extended["x"][-1].measure
    doc.update({"basin_area": area, "ip_region_area": ip_area, "area_ratio": area / ip_area,
                "viable_area_steps": float(b["survives"].sum() * cell), "steps": steps,
                "grid": {"v": [float(v_axis[0]), float(v_axis[-1])], "x": [float(x_axis[0]), float(x_axis[-1])],
                         "resolution": resolution},
                "mapping": "v = |θ'| at the midstance before the heel strike (energy conserved in stance), "
                           "x = 2 sin θ⁺ (step size of that heel strike)"})
    doc["_basin"] = b
    doc["_ip"] = ip
    return doc


def _stability_limit(rows: list[tuple[float, Any, Any]], iters: int = 12) -> float:
    """Slope where the long-period gait's largest |multiplier| reaches 1, by bisection between
    the last stable and the first unstable slope of the sweep (NaN if it never does)."""
    unstable = lambda g: g is None or np.max(np.abs(g["multipliers"])) >= 1
    k = next((i for i, r in enumerate(rows) if unstable(r[1])), None)
    if k is None or k == 0:
        return float("nan")
    a, b, z = rows[k - 1][0], rows[k][0], (rows[k - 1][1]["theta"], rows[k - 1][1]["thetadot"])
    for _ in range(iters):
        m = 0.5 * (a + b)
        g = find_gait(SimplestWalker(slope=float(m)), z)
        if unstable(g):
            b = m
        else:
            a, z = m, (g["theta"], g["thetadot"])
    return float(0.5 * (a + b))


def run(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None
        ) -> StudyOutput:
    out = Path(out_dir)
    progress("gaits at γ = 0.009")
    g9 = gaits(0.009)
    lp = next(g for g in g9 if g["kind"] == "long-period")
    sp = next(g for g in g9 if g["kind"] == "short-period")
    progress("continuation in γ")
    slopes = np.linspace(0.001, 0.02, 12 if quick else 39)
    rows = sweep(slopes)
    progress("basin at γ = 0.004")
    doc = passive_report(0.004, 41 if quick else 81, steps=30 if quick else 40)
    b, ip = doc.pop("_basin"), doc.pop("_ip")
    figs = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for name, k, st in (("long-period", 1, "o-"), ("short-period", 2, "s-")):
        gg = [(r[0], r[k]) for r in rows if r[k] is not None]
        axes[0].plot([a for a, _ in gg], [q["theta"] for _, q in gg], st, ms=3, label=name)
        axes[1].plot([a for a, _ in gg], [np.max(np.abs(q["multipliers"])) for _, q in gg], st, ms=3, label=name)
    axes[0].set_xlabel(r"slope $\gamma$")
    axes[0].set_ylabel(r"$\theta^*$ just after heel strike")
    axes[0].legend()
    axes[1].axhline(1, color="k", lw=0.8)
    axes[1].set_yscale("log")
    axes[1].set_xlabel(r"slope $\gamma$")
    axes[1].set_ylabel("largest |Floquet multiplier|")
    axes[1].legend()
    fig.suptitle("Simplest walker: one-step gaits and their stability")
    p1 = out / "fig-passive-gaits.png"
    save_figure(fig, p1)
    figs.append(("passive-gaits", str(p1), "θ* and the largest Floquet multiplier of both gaits against the slope"))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    reg = ip.extended["x"][-1]
    lo, hi = reg.envelope()
    axes[0].fill_between(reg.v0, lo, hi, color="0.85", label=r"IP $\bar C^{x}_\infty$")
    axes[0].contourf(b["V"], b["X"], b["basin"].astype(float), levels=[0.5, 1.5], colors=["C3"])
    axes[0].plot([], [], "s", color="C3", label="simplest walker basin")
    axes[0].set_xlim(0, 1)
    axes[0].set_xlabel(r"velocity at the previous midstance")
    axes[0].set_ylabel(r"step size $x_{st}$")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Fig. 3.7: basin {100 * doc['area_ratio']:.2f}% of $\\bar C^x_\\infty$ in area")
    th, thd = from_thesis_axes(b["V"], b["X"], 0.004)
    axes[1].scatter(th[b["basin"]], thd[b["basin"]], s=2, color="C3")
    axes[1].set_xlabel(r"$\theta$ just after heel strike")
    axes[1].set_ylabel(r"$\dot\theta$ just after heel strike")
    axes[1].set_title("the same basin in (θ, θ')")
    p2 = out / "fig-3.7.png"
    save_figure(fig, p2)
    figs.append(("3.7", str(p2), "the simplest walker's basin (γ = 0.004) against the IP's C̄_∞^x"))
    lost = _stability_limit(rows)
    claims = [
        claim("sw-lp-theta", "3.3 [27]", "long-period gait at γ = 0.009: θ* (Garcia et al.)", 0.20031090049483, lp["theta"], tol=1e-6),
        claim("sw-lp-thetadot", "3.3 [27]", "long-period gait at γ = 0.009: θ'*", -0.19983247291764, lp["thetadot"], tol=1e-6),
        claim("sw-sp-theta", "3.3 [27]", "short-period gait at γ = 0.009: θ*", 0.19393736960624, sp["theta"], tol=1e-6),
        claim("sw-lp-stable", "3.3", "the long-period gait is stable at γ = 0.009 (largest |multiplier|)", None,
              float(np.max(np.abs(lp["multipliers"])))),
        claim("sw-loses-stability", "3.3", "slope above which the one-step (long-period) gait is unstable (thesis: stable gaits below ≈ 0.019)",
              0.019, lost, tol=0.001, expect_differs=True,
              explanation=(f"the one-step gait's multiplier passes -1 at γ ≈ {lost:.4f} (period doubling, as Garcia et al. "
                           "report); the thesis' 0.019 counts the period-doubled gaits that follow, which a one-step "
                           "Newton search does not follow")),
        claim("sw-basin-ratio", "3.3", "basin area / area of the IP's C̄_∞^x (text 0.6%; caption ≈ 2%)", 0.006,
              doc["area_ratio"], tol=0.004,
              explanation="computed with the mapping: velocity at the previous midstance from energy "
                          "conservation in stance, step size 2 sin θ⁺ of the heel strike; the thesis "
                          "copied and rescaled the basin from [75] by hand"),
        claim("sw-A-gait", "App. A", "μ(V_∞ \\ C_∞) for the target 'the stable gait' in the grid's area (finite-step viable minus basin)",
              None, doc["viable_area_steps"] - doc["basin_area"]),
        claim("sw-A-still", "App. A", "target 'standing still': C_∞ is empty on a slope, so V_∞ \\ C_∞ is the whole basin (area)",
              None, doc["viable_area_steps"]),
    ]
    return StudyOutput("passive", "Sec. 3.3, App. A: the passive simplest walker",
                       f"γ = 0.009 gaits to {abs(lp['theta'] - 0.20031090049483):.1e}; basin at γ = 0.004 is "
                       f"{100 * doc['area_ratio']:.2f}% of the IP's C̄_∞^x", figs, claims,
                       {"basin": b["basin"]}, {"report": doc})
