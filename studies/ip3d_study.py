"""The 3D IP study (thesis App. E, Ch. 5): C_1 for the thesis' targets, C_n for three goals,
the counting rule 5.1, and the n-step MPC in closed loop on the numeric model."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from ..models.ip3d import IP3D
from ..regions.multistep import Goal
from ..regions.plane import PlaneGrid, agreement, controllable_plane, membership
from ..synthesis.mpc import MPC, run_closed_loop

from .claims import StudyOutput, claim
from .plots import save_figure

__all__ = ["Ip3dSettings", "GOALS", "evaluate_mpc", "family_dimensions", "mpc_figures", "run",
           "step_records"]

GOALS = (Goal("upright", 0.3), Goal("still"), Goal("heading", 0.3, 0.6))
"""The three goals of the C_n study: any heading, standing still, a heading-specific one."""


@dataclasses.dataclass(frozen=True)
class Ip3dSettings:
    """Resolutions of the study (``quick()``: coarser, same code paths)."""

    leans: int = 13
    speeds: int = 12
    n_max: int = 4
    c1_targets: tuple[tuple[float, float], ...] = tuple(
        (v, f) for v in (0.0, 0.1, 0.2, 0.3) for f in (0.0, 0.3, 0.6, 0.9, 1.2))
    c1_leans: int = 24
    c1_speeds: int = 20
    mpc_grid: int = 7
    mpc_trials: int = 24
    mpc_steps: int = 30
    boundary_slices: int = 12

    @classmethod
    def quick(cls) -> Ip3dSettings:
        return cls(leans=6, speeds=5, n_max=4,
                   c1_targets=((0.0, 0.6), (0.15, 0.6), (0.3, 1.2), (0.2, 0.0)),
                   c1_leans=16, c1_speeds=14, mpc_grid=3, mpc_trials=4, mpc_steps=30,
                   boundary_slices=4)

    def c1_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The finer grid of the one-step regions (thin bands for heading targets): cell
        centres over [-0.9, 0.9] x [0, 1]."""
        g = -0.9 + (np.arange(self.c1_leans) + 0.5) * 1.8 / self.c1_leans
        v = (np.arange(self.c1_speeds) + 0.5) / self.c1_speeds
        return g, v

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centred lean and speed samples over [-0.6, 0.6] x [0, 1]."""
        g = -0.6 + (np.arange(self.leans) + 0.5) * 1.2 / self.leans
        v = (np.arange(self.speeds) + 0.5) / self.speeds
        return g, v


# -- gaitsynth step --model ip3d ------------------------------------------------------------------
def step_records(model: IP3D, table: np.ndarray) -> list[dict[str, Any]]:
    """Rows (v0, gamma0, x, z, p) -> readable records with v1, gamma1, phi1 and the reason."""
    res = model.step(table[:, [1, 0]], table[:, 2:5])
    out = []
    for k, reason in enumerate(res.reasons()):
        rec: dict[str, Any] = {n: float(table[k, j]) for j, n in enumerate(("v0", "gamma0", "x", "z", "p"))}
        ok = reason is None
        rec["v1"] = float(res.next_state[k, 1]) if ok else None
        rec["gamma1"] = float(res.next_state[k, 0]) if ok else None
        rec["phi1"] = float(res.next_state[k, 2]) if ok else None
        rec["failure"] = None if ok else reason.message  # type: ignore[union-attr]
        t = float(res.step_time[k])
        rec["step_time"] = t if np.isfinite(t) else None
        rec["duration"] = float(res.duration[k]) if ok else None
        out.append(rec)
    return out


# -- counting rule 5.1 -------------------------------------------------------------------------
def _goal_map(model: IP3D, state: tuple[float, float], controls: np.ndarray, outputs: str
              ) -> np.ndarray:
    """Goal quantities after the plan (numeric model): 'EL' (E, L), 'ELh' (E, L, heading) of the
    last heel strike, or 'state+foot' ((γ, v, φ) at the last midstance and the foot X, Z)."""
    gamma, v, heading = state[0], state[1], 0.0
    foot = np.zeros(2)
    for k, u in enumerate(controls):
        r = model.step([gamma, v], u)
        ex = np.array([math.cos(heading), math.sin(heading)])
        ez = np.array([-math.sin(heading), math.cos(heading)])
        foot = foot + u[0] * ex + u[1] * ez
        if k == len(controls) - 1 and outputs != "state+foot":
            d = r.detail
            vals = [float(d["energy"]), float(d["momentum"])]
            if outputs == "ELh":
                vals.append(heading + float(d["heading_post"]))
            return np.array(vals)
        gamma, v = float(r.next_state[0]), float(r.next_state[1])
        heading += float(r.next_state[2])
    return np.array([gamma, v, heading, foot[0], foot[1]])


def family_dimensions(model: IP3D, eps: float = 1e-6) -> list[dict[str, Any]]:
    """The counting rule 5.1 against the rank of the goal map's Jacobian in the controls (central
    differences on the numeric model at generic feasible plans): the dimension of the family of
    controls reaching the goal is n·m_cont - rank, and the rule predicts n·m_cont - m_goal."""
    state = (0.12, 0.42)
    one = np.array([[0.5, 0.16, 0.06]])
    two = np.array([[0.5, 0.16, 0.06], [0.45, -0.1, 0.05]])
    cases = [("(i) stand still: γ = 0, v = 0", 2, 1, one, "EL"),
             ("(ii) any midstance state (γ, v, φ)", 3, 1, one, "ELh"),
             ("(iii) state and foot location, one step", 5, 1, one, "state+foot"),
             ("(iii) state and foot location, two steps", 5, 2, two, "state+foot")]
    rows = []
    for label, m_goal, n, plan, outputs in cases:
        u0 = plan.ravel()
        f0 = _goal_map(model, state, plan, outputs)
        jac = np.zeros((len(f0), len(u0)))
        for j in range(len(u0)):
            du = np.zeros_like(u0)
            du[j] = eps
            jac[:, j] = (_goal_map(model, state, (u0 + du).reshape(plan.shape), outputs)
                         - _goal_map(model, state, (u0 - du).reshape(plan.shape), outputs)) / (2 * eps)
        sv = np.linalg.svd(jac, compute_uv=False)
        rank = int(np.sum(sv > 1e-6 * sv[0]))
        rows.append({"goal": label, "m_goal": m_goal, "steps": n, "controls": 3 * n,
                     "rule_predicts_region": 3 * n >= m_goal,
                     "rule_family_dimension": 3 * n - m_goal if 3 * n >= m_goal else None,
                     "jacobian_rank": rank, "singular_values": sv.tolist(),
                     "family_dimension": 3 * n - rank if rank == len(f0) else None})
    return rows


# -- MPC evaluation ----------------------------------------------------------------------------
def evaluate_mpc(model: IP3D, horizon: int, goal: Goal, *, grid: int = 7, trials: int = 24,
                 steps: int = 30, disturbance: tuple[float, float, float] = (0.01, 0.01, 0.01),
                 seed: int = 0, compiled: bool = False, compare: bool = True,
                 progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Closed-loop evaluation of the ``horizon``-step MPC on the numeric model.

    * the success map: noise-free runs from a ``grid`` x ``grid`` set of perturbed initial
      states (lean, speed) at the goal's heading;
    * ``trials`` runs from random initial states of the same box, heading pushed by up to ±0.3,
      with random per-step pushes N(0, σ²) on (γ, v, φ), σ = ``disturbance``.
    Success: no failure in ``steps`` steps and back within 5% of the goal.  With ``compare`` the
    recoverable area (grid cells whose run succeeds) is compared with C_4 of the same goal at
    the same states (:func:`regions.plane.membership`), the regions' estimate of C_∞.
    """
    if int(horizon) != horizon or horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
    if int(trials) != trials or trials < 1:
        raise ValueError(f"trials must be an integer >= 1, got {trials!r}")
    mpc = MPC(model, horizon, goal, compiled=compiled)
    leans = -0.45 + (np.arange(grid) + 0.5) * 0.9 / grid
    speeds = 0.1 + (np.arange(grid) + 0.5) * 0.7 / grid
    success = np.zeros((grid, grid), bool)
    recover_steps: list[int] = []
    runs = []
    for i, gam in enumerate(leans):
        for j, v in enumerate(speeds):
            mpc.reset()
            r = run_closed_loop(model, mpc.control, (gam, v, goal.heading), goal, steps=steps,
                                solve_log=mpc.log)
            success[i, j] = r.success
            if r.success:
                recover_steps.append(int(r.recovered_at))  # type: ignore[arg-type]
            runs.append(r)
        if progress:
            progress(f"MPC horizon {horizon}: lean {gam:+.2f} done")
    rng = np.random.default_rng(seed)
    noisy_ok = 0
    for _ in range(int(trials)):
        while True:
            s0 = (rng.uniform(-0.45, 0.45), rng.uniform(0.1, 0.8), rng.uniform(-0.3, 0.3))
            if model.in_v0(s0[0], s0[1]):
                break
        mpc.reset()
        r = run_closed_loop(model, mpc.control, s0, goal, steps=steps, disturbance=disturbance,
                            rng=rng, solve_log=mpc.log)
        noisy_ok += r.success
        if r.success:
            recover_steps.append(int(r.recovered_at))  # type: ignore[arg-type]
    times = np.array([e["solve_s"] for e in mpc.log]) * 1e3
    cell = 0.9 / grid * 0.7 / grid
    doc: dict[str, Any] = {
        "horizon": int(horizon), "goal": dataclasses.asdict(goal), "trials": int(trials),
        "grid_runs": int(grid * grid), "steps": int(steps), "disturbance": list(disturbance),
        "success_rate": float((success.sum() + noisy_ok) / (success.size + trials)),
        "grid_success_rate": float(success.mean()), "noisy_success_rate": float(noisy_ok / trials),
        "steps_to_recover_median": float(np.median(recover_steps)) if recover_steps else None,
        "solve_ms_median": float(np.median(times)), "solve_ms_p99": float(np.percentile(times, 99)),
        "solves": int(len(times)),
        "least_squares_solves": int(sum(e["mode"] == "least squares" for e in mpc.log)),
        "recoverable_area": float(success.sum() * cell),
        "leans": leans.tolist(), "speeds": speeds.tolist(), "success_map": success.tolist(),
        "controllable_area": None,
    }
    if compare:
        region = membership(model, dataclasses.replace(goal, heading=0.0), 4, leans, speeds)
        inside = region.mask(4)
        doc["controllable_area"] = float(inside.sum() * cell)
        doc["recovered_outside_controllable"] = int(np.sum(success & ~inside))
    doc["_runs"] = runs
    doc["_times"] = times
    return doc


# -- figures -----------------------------------------------------------------------------------
def _region_panel(ax: Any, grid: PlaneGrid, title: str) -> None:
    """The fewest steps to the goal per grid cell: C_n is the union of the colours up to n."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    colours = ["0.55", "white"] + [plt.get_cmap("viridis", grid.n_max)(k) for k in range(grid.n_max)]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(-1.5, grid.n_max + 1.5), cmap.N)
    ax.pcolormesh(grid.gammas, grid.speeds, grid.steps.T, cmap=cmap, norm=norm, shading="nearest")
    for n in range(1, grid.n_max + 1):
        ax.plot([], [], "s", color=colours[n + 1], label=f"$C_{n}$" + (r" \ $C_{%d}$" % (n - 1) if n > 1 else ""))
    ax.plot([], [], "s", color="0.55", label="outside $V_0$")
    g = np.linspace(grid.gammas[0], grid.gammas[-1], 200)
    ax.plot(g, np.sqrt(np.cos(g)), "k--", lw=0.8)
    ax.set_xlabel(r"lean $\gamma_0$")
    ax.set_ylabel(r"speed $v_0$")
    ax.set_title(title, fontsize=9)


def mpc_figures(evals: list[dict[str, Any]], out: Path) -> list[tuple[str, str, str]]:
    figs = []
    fig, axes = plt.subplots(1, len(evals), figsize=(4 * len(evals), 3.6), constrained_layout=True,
                             squeeze=False)
    for ax, ev in zip(axes[0], evals):
        ax.pcolormesh(ev["leans"], ev["speeds"], np.array(ev["success_map"]).T.astype(float),
                      cmap="RdYlGn", vmin=0, vmax=1, shading="nearest")
        ax.set_title(f"horizon {ev['horizon']}: {100 * ev['grid_success_rate']:.0f}% recovered")
        ax.set_xlabel(r"initial lean $\gamma_0$")
        ax.set_ylabel(r"initial speed $v_0$")
    p = out / "fig-ip3d-mpc-success.png"
    save_figure(fig, p)
    figs.append(("ip3d-mpc-success", str(p), "MPC success maps per horizon (green: back within 5% of the goal, no failure in 30 steps)"))
    fig, ax = plt.subplots(figsize=(6, 3.6), constrained_layout=True)
    for ev in evals:
        ax.hist(ev["_times"], bins=np.geomspace(0.5, max(2000.0, float(np.max(ev["_times"]))), 40),
                histtype="step", label=f"horizon {ev['horizon']} (median {ev['solve_ms_median']:.1f} ms)")
    ax.set_xscale("log")
    ax.set_xlabel("solve time per step [ms]")
    ax.set_ylabel("solves")
    ax.legend(fontsize=8)
    p = out / "fig-ip3d-mpc-times.png"
    save_figure(fig, p)
    figs.append(("ip3d-mpc-times", str(p), "MPC solve times per step"))
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    ev = evals[min(1, len(evals) - 1)]
    shown = [r for r in ev["_runs"] if len(r.footsteps) > 3][:: max(1, len(ev["_runs"]) // 6)][:6]
    for k, r in enumerate(shown):
        ax.plot(r.footsteps[:, 0], r.footsteps[:, 1], "o-", ms=3, lw=0.8, color=f"C{k}",
                label=f"γ0 = {r.states[0, 0]:+.2f}, v0 = {r.states[0, 1]:.2f}, φ0 = {r.states[0, 2]:+.1f}"
                + ("" if r.success else " (fails)"))
    ax.set_aspect("equal")
    ax.set_xlabel("X (ground)")
    ax.set_ylabel("Z (ground)")
    ax.set_title(f"footsteps, top view: horizon-{ev['horizon']} MPC from perturbed states")
    ax.legend(fontsize=7)
    p = out / "fig-ip3d-mpc-footsteps.png"
    save_figure(fig, p)
    figs.append(("ip3d-mpc-footsteps", str(p), "closed-loop footsteps (top view)"))
    return figs


# -- the study ---------------------------------------------------------------------------------
def run(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None
        ) -> StudyOutput:
    out = Path(out_dir)
    s = Ip3dSettings.quick() if quick else Ip3dSettings()
    model = IP3D()
    leans, speeds = s.axes()
    figs: list[tuple[str, str, str]] = []
    claims = []
    # C_1 for the thesis' targets
    c1 = {}
    c1_leans, c1_speeds = s.c1_axes()
    for v_t, f_t in s.c1_targets:
        progress(f"C_1 for v_t = {v_t}, φ_t = {f_t}")
        c1[(v_t, f_t)] = membership(model, Goal("heading", v_t, f_t), 1, c1_leans, c1_speeds)
    areas = {k: g.area(1) for k, g in c1.items()}
    cols = min(5, len(c1))
    rows_ = -(-len(c1) // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(3.0 * cols, 2.8 * rows_), constrained_layout=True,
                             squeeze=False, sharex=True, sharey=True)
    for ax in axes.ravel()[len(c1):]:
        ax.set_visible(False)
    for ax, ((v_t, f_t), g) in zip(axes.ravel(), c1.items()):
        _region_panel(ax, g, f"$v_t$ = {v_t:g}, $\\varphi_t$ = {f_t:g}: μ = {g.area(1):.3f}")
    p = out / "fig-E-C1.png"
    save_figure(fig, p)
    figs.append(("E-C1", str(p), "3D IP: C_1 in the (γ0, v0) plane for targets γ_t = 0 and several v_t, φ_t"))
    straight = [a for (v_t, f_t), a in areas.items() if v_t > 0 and f_t == 0]
    claims.append(claim("e-c1-nontrivial", "App. E", "share of the targets γ_t = 0, 0 <= v_t <= 0.3, "
                        "0 <= φ_t <= 1.2 whose C_1 has non-zero area (grid method)", 1.0,
                        float(np.mean([a > 0 for a in areas.values()])), tol=0.0,
                        explanation="the targets with φ_t = 0 and v_t > 0 have no area: L = 0 with heading 0 puts "
                                    "the new foot straight ahead of the hip (n_z = 0), so the impact keeps v_z and "
                                    "heading 0 needs v_z + p r_z = 0 at heel strike; from γ0 ≠ 0 the stance fall makes "
                                    "r_z v_z > 0, so p < 0. C_1 is the line γ0 = 0 (planar walking)"))
    if straight:
        claims.append(claim("e-c1-straight", "App. E", "largest C_1 area of the targets φ_t = 0, v_t > 0 "
                            "(zero by the argument of e-c1-nontrivial)", None, max(straight)))
    claims.append(claim("e-c1-smallest", "App. E", "smallest C_1 area over those targets (a lower bound: "
                        "replay-verified grid cells)", None, min(areas.values()),
                        explanation="the heading-specific regions are thin bands across the (γ0, v0) plane; "
                                    "at v_t = 0 a heading means nothing and the target is goal (i)"))
    # C_n for the three goals, with the boundary-NLP cross-check for the interval-shaped ones
    grids = {}
    for goal in GOALS:
        progress(f"C_1..C_{s.n_max} for {goal.label()}")
        grids[goal.kind] = membership(model, goal, s.n_max, leans, speeds)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), constrained_layout=True)
    for ax, goal in zip(axes, GOALS):
        g = grids[goal.kind]
        _region_panel(ax, g, goal.label())
        ax.legend(fontsize=7, loc="upper right")
    p = out / "fig-E-Cn.png"
    save_figure(fig, p)
    figs.append(("E-Cn", str(p), "3D IP: C_1..C_4 for three goals (grey: outside V_0)"))
    checks = {}
    for goal in GOALS[:2]:
        progress(f"boundary NLPs for {goal.label()}")
        bnd = controllable_plane(model, goal, 2, np.linspace(-0.55, 0.55, s.boundary_slices))
        checks[goal.kind] = {n: agreement(bnd, grids[goal.kind], n) for n in (1, 2)}
        checks[goal.kind]["areas"] = {n: bnd.area(n) for n in (1, 2)}
    for goal in GOALS:
        g = grids[goal.kind]
        ratio = g.area(2) / g.area(s.n_max) if g.area(s.n_max) > 0 else math.nan
        claims.append(claim(f"e-claimB-{goal.kind}", "5.1, App. E",
                            f"Claim B in 3D: μ(C_2)/μ(C_{s.n_max}), goal {goal.label()}", None, ratio,
                            explanation="the thesis' planar finding μ(C_2) ≈ μ(C_∞) (0.95 for the IP) "
                                        "tested on the 3D IP; grid method, cell counting"))
    up = grids["upright"]
    progress("near-planar slices")
    planar = controllable_plane(model, GOALS[0], 2, [-0.01, 0.01])
    claims.append(claim("e-planar-c2", "3.2, 5.1", "3D IP, lean slices γ0 = ±0.01, upright goal v_t = 0.3: "
                        "upper end of C_2 (thesis, planar IP: C_2 ≈ (0, 0.95])", 0.95,
                        float(np.nanmin(planar.hi[1])), tol=0.005))
    claims.append(claim("e-planar-c1", "3.2", "the same slices: upper end of C_1 (planar IP: 0.8204, "
                        "our 2D regions)", None, float(np.nanmin(planar.hi[0]))))
    for kind, chk in checks.items():
        claims.append(claim(f"e-crosscheck-{kind}", "2.7", f"grid vs boundary-NLP disagreements on C_1, C_2 "
                            f"(goal {kind}, points off the boundary)", None,
                            float(chk[1]["disagree"] + chk[2]["disagree"])))
    # counting rule
    fam = family_dimensions(model)
    for row in fam:
        ok = (row["rule_family_dimension"] == row["family_dimension"])
        claims.append(claim(f"e-count-{row['goal'][:5].strip('( )')}-{row['steps']}", "5.4, App. E",
                            f"counting rule 5.1 for {row['goal']}: family dimension n·m_cont - m_goal = "
                            f"{row['rule_family_dimension']} (1 = the rank matches)", None, float(ok)))
    # MPC
    evals = []
    heading_grid = grids["heading"]
    for h in (1, 2, 3):
        progress(f"MPC horizon {h}")
        evals.append(evaluate_mpc(model, h, Goal("heading", 0.3, 0.0), grid=s.mpc_grid,
                                  trials=s.mpc_trials, steps=s.mpc_steps, compare=h == 3,
                                  progress=progress))
    figs += mpc_figures(evals, out)
    rec = {ev["horizon"]: np.array(ev["success_map"]) for ev in evals}
    both = float(np.sum(rec[2] & rec[3]) / max(1, rec[3].sum()))
    claims.append(claim("e-mpc-2v3", "5 (two steps is almost everything)",
                        "share of the initial states the 3-step MPC recovers that the 2-step MPC also recovers "
                        "(bar: >= 0.95)", None, both))
    for ev in evals:
        claims.append(claim(f"e-mpc-{ev['horizon']}-success", "5", f"{ev['horizon']}-step MPC success rate "
                            "(grid and noisy runs)", None, ev["success_rate"]))
    summary = (f"C_1 areas {min(areas.values()):.3f}..{max(areas.values()):.3f}; μ(C_2)/μ(C_{s.n_max}) "
               + ", ".join(f"{k} {grids[k].area(2) / max(grids[k].area(s.n_max), 1e-12):.3f}" for k in grids)
               + "; MPC success " + ", ".join(f"{100 * ev['success_rate']:.0f}%" for ev in evals)
               + " (H = 1, 2, 3)")
    meta = {"c1_areas": {f"{k[0]},{k[1]}": v for k, v in areas.items()},
            "regions": {k: g.to_json() for k, g in grids.items()}, "cross_checks": checks,
            "counting": fam,
            "mpc": [{k: v for k, v in ev.items() if not k.startswith("_")} for ev in evals],
            "heading_goal_C4_area": heading_grid.area(s.n_max)}
    return StudyOutput("ip3d", "App. E, Ch. 5: the 3D inverted pendulum and the two-step MPC", summary,
                       figs, claims, {"upright_steps": up.steps}, meta)
