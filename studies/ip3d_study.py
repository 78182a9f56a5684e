"""The 3D IP study (thesis App. E, Ch. 5): C_1 for the thesis' targets, C_n for three goals,
the counting rule 5.1, and the n-step MPC in closed loop on the numeric model; the explicit
controller (Sec. 6.5) against the MPC on the band protocol of issue #44 (states over the whole
plane labelled by their band of C_n, for the upright goal with and without limited actuation and
the heading goal) and on noisy runs of growing push size."""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from .. import work
from ..models.ip2d import IP2D
from ..models.ip3d import IP3D
from ..regions.api import controllable
from ..regions.plane.counting import family_dimensions
from ..regions.plane.grid import PlaneGrid, agreement, controllable_plane, membership_libraries, start_membership
from ..regions.plane.multistep import Goal, NLPSpec, StepTimeBounds, prebuild_jobs
from ..synthesis.bands import band_protocol, band_shares, band_table, noise_curve
from ..synthesis.explicit import ExplicitSettings, explicit_controller
from ..synthesis.mpc import MPC, EvaluationSettings, MPCEvaluation, MPCSettings, evaluate_controller, start_evaluation
from .claims import Check, Claim, StudyOutput, check, claim
from .plots import Figures

__all__ = ["Ip3dSettings", "GOALS", "mpc_figures", "run"]

GOALS = (Goal("upright", 0.3), Goal("still"), Goal("heading", 0.3, 0.6))
"""The three goals of the C_n study: any heading, standing still, a heading-specific one."""
LIMITS = {"p_max": 0.25, "t_min": 0.5}
"""Limited actuation of the 3D IP: the example bounds of the planar IP in thesis Sec. 3.2.5
(push-off p <= 0.25, step time >= 0.5, eq. 3.31), which App. E.2 names but never computes."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Ip3dSettings:
    """Resolutions of the study (``quick()``: coarser, same code paths)."""

    leans: int = 13
    speeds: int = 12
    n_max: int = 4
    c1_targets: tuple[tuple[float, float], ...] = tuple(
        (v, f) for v in (0.0, 0.1, 0.2, 0.3) for f in (0.0, 0.3, 0.6, 0.9, 1.2))
    c1_leans: int = 24
    c1_speeds: int = 20
    c1_cold_guesses: int = 2
    """Cold guess gaits per state of the C_1 target grids (``cold_guesses`` of
    :func:`regions.plane.grid.membership`; the other grids try all four).  Measured with all four on
    the 16 distinct targets' grids (6,244 states solved, 2026-12-23): every one-step plan but
    one came from the neighbour's plan or the first gait, that one from the second; the third
    and fourth found none, at 48% of the grids' solve time (nearly every state lies outside,
    where each gait ends in IPOPT's local infeasibility)."""
    mpc_grid: int = 7
    mpc_trials: int = 24
    mpc_steps: int = 30
    boundary_slices: int = 12
    limited_goals: int = 3
    """How many of :data:`GOALS` (in order) get the limited-actuation regions."""
    limited_n_max: int = 4
    """The largest n of the limited-actuation regions (<= n_max)."""
    explicit_nodes: int = 21
    """Nodes per axis of the explicit controller's table."""
    explicit_against: tuple[int, ...] = (1, 2, 3)
    """The MPC horizons the explicit controller is set against (upright goal, same runs)."""
    band_horizons: tuple[int, ...] = (1, 2, 3)
    """The MPC horizons of the band protocol (issue #44; 1 and 2 at least: the claims count the
    states MPC-1 loses and the explicit controller's share of MPC-2's successes)."""
    band_per_band: int | None = 12
    """At most this many states per band of the band protocol (None: every state of the grid)."""
    heading_nodes: tuple[int, int, int] = (15, 15, 9)
    """Nodes (leans, speeds, heading errors) of the heading goal's explicit law."""
    noise_sigmas: tuple[float, ...] = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2)
    """The push sizes σ of the success-against-noise curves (increasing to failure; the explicit
    controller and the MPC of the ``band_horizons`` up to 2 steps)."""
    noise_trials: int = 12
    """Noisy runs per σ (the same for every controller and σ)."""
    mpc_compiled: bool | None = None
    """The MPC's NLPs compiled to C (None: where a compiler is found; see :class:`MPCSettings`)."""
    mpc_fallback: str = "chain"
    """The MPC's fallback where its H-step NLP fails (:attr:`MPCSettings.fallback`): the NLP chain,
    whose runs the reproduction's numbers are (the library's default, ``"auto"``, falls back on
    the explicit controller from two steps on and moves them)."""
    grids_compiled: bool | None = None
    """The region grids' coarse NLPs compiled to C (None: those up to ``grids_compile_horizon``
    steps where a compiler is found; the same plans, faster)."""
    grids_compile_horizon: int = 4
    """The longest horizon the grids compile with ``grids_compiled=None``: every one of the
    study (the same plans, the solves several times faster than interpreted; the first run builds
    the libraries, minutes of CPU per goal kind and limits (the four-step one ~5 min), the upright
    and still goals sharing theirs, cached for every run after; see
    :data:`regions.plane.grid.GRID_COMPILE_HORIZON`)."""

    @classmethod
    def quick(cls) -> Ip3dSettings:
        return cls(leans=6, speeds=5, n_max=4,
                   c1_targets=((0.0, 0.6), (0.15, 0.6), (0.3, 1.2), (0.2, 0.0)),
                   c1_leans=16, c1_speeds=14, mpc_grid=3, mpc_trials=4, mpc_steps=30,
                   boundary_slices=4, limited_goals=1, limited_n_max=2,
                   explicit_against=(2,), mpc_compiled=False,   # a few hundred solves: building C costs more
                   grids_compile_horizon=1, band_horizons=(1, 2), band_per_band=3, heading_nodes=(9, 9, 5),
                   noise_sigmas=(0.0, 0.02, 0.05, 0.1), noise_trials=4)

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


def mpc_figures(evals: list[MPCEvaluation], out: Path) -> list[tuple[str, str, str]]:
    figs = Figures(out)
    fig, axes = plt.subplots(1, len(evals), figsize=(4 * len(evals), 3.6), constrained_layout=True,
                             squeeze=False)
    for ax, ev in zip(axes[0], evals):
        ev.plot(ax)
    figs.save(fig, "ip3d-mpc-success", "MPC success maps per horizon (green: back within 5% of the goal, no failure in 30 steps)")
    fig, ax = plt.subplots(figsize=(6, 3.6), constrained_layout=True)
    for ev in evals:
        ax.hist(ev.solve_ms, bins=np.geomspace(0.5, max(2000.0, float(np.max(ev.solve_ms))), 40),  # type: ignore[arg-type]  # mpl stub: array bins
                histtype="step", label=f"horizon {ev.horizon} (median {ev.solve_ms_median:.1f} ms)")
    ax.set_xscale("log")
    ax.set_xlabel("solve time per step [ms]")
    ax.set_ylabel("solves")
    ax.legend(fontsize=8)
    figs.save(fig, "ip3d-mpc-times", "MPC solve times per step")
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    ev = evals[min(1, len(evals) - 1)]
    shown = [r for r in ev.runs if len(r.footsteps) > 3][:: max(1, len(ev.runs) // 6)][:6]
    for k, r in enumerate(shown):
        ax.plot(r.footsteps[:, 0], r.footsteps[:, 1], "o-", ms=3, lw=0.8, color=f"C{k}",
                label=f"γ0 = {r.states[0, 0]:+.2f}, v0 = {r.states[0, 1]:.2f}, φ0 = {r.states[0, 2]:+.1f}"
                + ("" if r.success else " (fails)"))
    ax.set_aspect("equal")
    ax.set_xlabel("X (ground)")
    ax.set_ylabel("Z (ground)")
    ax.set_title(f"footsteps, top view: horizon-{ev.horizon} MPC from perturbed states")
    ax.legend(fontsize=7)
    figs.save(fig, "ip3d-mpc-footsteps", "closed-loop footsteps (top view)")
    return figs


EXPLICIT_GOAL = Goal("upright", 0.3)
"""The explicit controller's goal (heading-free: it sees only (γ, v))."""


def start_explicit_against_mpc(model: IP3D, s: Ip3dSettings, executor: Executor | None = None
                               ) -> tuple[work.Later[Any], dict[int, work.Later[MPCEvaluation]]]:
    """The work of :func:`explicit_against_mpc` that needs nothing else, started: the explicit
    controller's table (one job) and the MPC's runs on the upright goal per horizon."""
    table = work.Later(work.start_jobs(executor, [functools.partial(
        explicit_controller, model, EXPLICIT_GOAL, ExplicitSettings(leans=s.explicit_nodes, speeds=s.explicit_nodes))]),
        lambda done: done[0])
    proto = _explicit_protocol(s)
    mpcs = {h: start_evaluation(model, MPC(model, h, EXPLICIT_GOAL, _mpc_settings(s)),
                                EXPLICIT_GOAL, proto, horizon=h, executor=executor) for h in s.explicit_against}
    return table, mpcs


def _explicit_protocol(s: Ip3dSettings) -> EvaluationSettings:
    return EvaluationSettings(grid=s.mpc_grid, trials=s.mpc_trials, steps=s.mpc_steps, compare=False)


def explicit_against_mpc(model: IP3D, s: Ip3dSettings, heading_evals: list[MPCEvaluation], figs: Figures,
                         progress: Callable[[str], None], executor: Executor | None = None,
                         started: tuple[work.Later[Any], dict[int, work.Later[MPCEvaluation]]] | None = None
                         ) -> tuple[list[Claim], dict[str, Any]]:
    """Sec. 6.5's explicit 3D controller against the MPC on the same closed-loop runs (upright
    goal), and the lookahead check on the heading goal: runs the 2-step MPC recovers and the
    3-step one does not.  The table and the MPC's runs go through ``executor`` (``started``: as
    :func:`start_explicit_against_mpc` started them); the explicit controller's runs stay in this
    process (its evaluation time per step is a claim)."""
    table, pending = started or start_explicit_against_mpc(model, s, executor)
    progress("explicit controller")
    ctl = table.result()
    proto = _explicit_protocol(s)
    explicit = evaluate_controller(model, ctl, EXPLICIT_GOAL, proto)
    mpcs = {}
    for h in s.explicit_against:
        progress(f"MPC horizon {h}, upright goal")
        mpcs[h] = pending[h].result()
    fig, axes = plt.subplots(1, 1 + len(mpcs), figsize=(3.6 * (1 + len(mpcs)), 3.4), constrained_layout=True,
                             squeeze=False)
    for ax, ev in zip(axes[0], [explicit, *mpcs.values()]):
        ev.plot(ax)
    figs.save(fig, "ip3d-explicit-vs-mpc", f"success maps on the same runs, goal {EXPLICIT_GOAL.label()}: the "
              "explicit controller (a table of planned first steps, interpolated) and the MPC")
    # the bars count the noise-free grid runs: with pushes of σ = 0.01 against a band of ±0.015 in
    # speed, whether a noisy run ends inside the band is partly the luck of its last pushes
    mine = explicit.success_map.ravel()
    label = ("{both:.0f} of the {ref:.0f} perturbed states the 2-step MPC recovers ({runs:.0f} noise-free runs of "
             "{steps:.0f} steps; noisy runs recovered: explicit {en:.0f}, MPC {mn:.0f} of {trials:.0f})")
    claims = [claim("e-explicit-success", "6.5", f"explicit 3D controller (x, z, p)(γ, v): success rate, goal "
                    f"{EXPLICIT_GOAL.label()} (grid and noisy runs; back within 5% and staying)", None,
                    explicit.success_rate, resolution=1 / (proto.grid ** 2 + proto.trials),
                    explain="{n:.0f} table nodes, {ls:.0f} from least-squares plans",
                    values={"n": float(ctl.mode.size), "ls": float((ctl.mode == 2).sum())})]
    if 2 in mpcs:
        ref = mpcs[2].success_map.ravel()
        share = float((mine & ref).sum() / ref.sum()) if ref.any() else math.nan
        claims.append(claim("e-explicit-share-of-mpc2", "6.5", "share of the perturbed states the 2-step MPC recovers "
                            "that the explicit controller recovers too (same noise-free runs)", "0.9", share,
                            comparison="at_least", tol=0.0, basis="the bar of issue #12",
                            source="issue #12 (done-when bar)", explain=label, kind="project",
                            values={"both": float((mine & ref).sum()), "ref": float(ref.sum()), "runs": float(len(ref)),
                                    "steps": float(proto.steps), "trials": float(proto.trials),
                                    "en": explicit.noisy_success_rate * proto.trials,
                                    "mn": mpcs[2].noisy_success_rate * proto.trials}))
    claims.append(claim("e-explicit-eval-ms", "6.5", "explicit controller: 99th percentile of its evaluation time per "
                        "step [ms]", "0.1", explicit.solve_ms_p99, comparison="at_most", tol=0.0,
                        basis="the bar of issue #12", source="issue #12 (done-when bar)", kind="project",
                        explain="median {med:.4f} ms over {n:.0f} evaluations",
                        values={"med": explicit.solve_ms_median, "n": float(explicit.solves)}))
    for h, ev in mpcs.items():
        claims.append(claim(f"e-mpc-upright-{h}-success", "5", f"{h}-step MPC success rate, goal "
                            f"{EXPLICIT_GOAL.label()} (the explicit controller's runs)", None, ev.success_rate,
                            resolution=1 / (ev.settings.grid ** 2 + ev.settings.trials)))
    by_h = {ev.horizon: ev for ev in heading_evals}
    if 2 in by_h and 3 in by_h:
        two, three = by_h[2].success_map.ravel(), by_h[3].success_map.ravel()
        lost = int((two & ~three).sum())
        claims.append(claim("e-mpc-lookahead", "5", "perturbed states the 2-step MPC recovers and the 3-step one does "
                            "not (heading goal, same noise-free runs)", "0", lost, comparison="at_most", tol=0.0,
                            basis="the bar of issue #12: more lookahead should not lose states",
                            source="issue #12 (done-when bar)", kind="project",
                            explain="the 3-step MPC recovers {g3:.0f} of {n:.0f} states, the 2-step {g2:.0f}; noisy "
                                    "runs: {r3:.2f} and {r2:.2f}",
                            values={"g3": float(three.sum()), "g2": float(two.sum()), "n": float(len(two)),
                                    "r3": by_h[3].noisy_success_rate, "r2": by_h[2].noisy_success_rate}))
    meta = {"controller": ctl.to_json(), "explicit": explicit.document(),
            "mpc": {str(h): ev.document() for h, ev in mpcs.items()}}
    return claims, meta


def start_limited(s: Ip3dSettings, executor: Executor | None = None) -> dict[str, work.Later[PlaneGrid]]:
    """The limited-actuation grids of :func:`limited_actuation`, started (on the study's grid)."""
    model = IP3D(**LIMITS)
    top = min(s.limited_n_max, s.n_max)
    leans, speeds = s.axes()
    return {goal.kind: start_membership(model, goal, top, leans, speeds, executor, compiled=s.grids_compiled,
                                compile_horizon=s.grids_compile_horizon)
            for goal in GOALS[: s.limited_goals]}


def limited_actuation(grids: dict[str, PlaneGrid], s: Ip3dSettings, figs: Figures,
                      progress: Callable[[str], None], executor: Executor | None = None,
                      started: dict[str, work.Later[PlaneGrid]] | None = None,
                      missed: dict[str, int] | None = None
                      ) -> tuple[list[Claim], list[Check], dict[str, Any]]:
    """C_1..C_m (m = ``s.limited_n_max``) of the first ``s.limited_goals`` goals with the limits :data:`LIMITS`, on
    the grid of the unlimited ones (``grids``, the study's grid), against them: a figure, claims of the share each
    limited region keeps, and the check that no state is controllable with limits but not
    without (limits only remove plans, so C_n^lim ⊂ C_n).  ``started``: the grids as
    :func:`start_limited` started them.  ``missed``: per goal kind, the states the unlimited grid
    took from the limited one's plans (:meth:`PlaneGrid.united`, done by the caller): the claim
    ``e-limited-missed`` says how many states needed it, and the check (0 by construction on
    united grids) is left out."""
    top = min(s.limited_n_max, s.n_max)
    pending = started or start_limited(s, executor)
    limited: dict[str, PlaneGrid] = {}
    for goal in GOALS[: s.limited_goals]:
        progress(f"C_1..C_{top} with p_max {LIMITS['p_max']}, t_min {LIMITS['t_min']} for {goal.label()}")
        limited[goal.kind] = pending[goal.kind].result()
    fig, axes = plt.subplots(1, len(limited), figsize=(4 * len(limited), 3.8), constrained_layout=True,
                             squeeze=False)
    for ax, (kind, lim) in zip(axes[0], limited.items()):
        lim.plot(ax)
        free = grids[kind]
        g, v = (np.concatenate([[a[0] - (a[1] - a[0])], a, [a[-1] + (a[-1] - a[-2])]])   # padded: a region
                for a in (free.gammas, free.speeds))                                       # filling the grid
        ax.contour(g, v, np.pad(free.mask(top), 1).T.astype(float), levels=[0.5], colors="r",  # shows its edge
                   linewidths=1.0)
        ax.plot([], [], "r-", lw=1.0, label=f"$C_{top}$ unlimited")
        ax.legend(fontsize=7, loc="upper right")
    figs.save(fig, "E-Cn-limited", f"3D IP with limited actuation (p <= {LIMITS['p_max']}, t_st >= "
              f"{LIMITS['t_min']}): C_1..C_{top}; red: the unlimited C_{top}")
    claims, wrong = [], 0
    for kind, lim in limited.items():
        free = grids[kind]
        wrong += int(sum((lim.mask(n) & ~free.mask(n)).sum() for n in range(1, top + 1)))
        shown: list[int] = []
        for n in sorted({1, min(2, top), top}):
            share = lim.area(n) / free.area(n) if free.area(n) > 0 else math.nan
            # C_n = C_m with and without the limits (m < n): one share, the later n a reference to it
            same = next((f"e-limited-{kind}-c{m}" for m in shown if np.array_equal(lim.mask(m), lim.mask(n))
                         and np.array_equal(free.mask(m), free.mask(n))), None)
            if same is None:
                shown.append(n)
            claims.append(claim(f"e-limited-{kind}-c{n}", "3.2.5, App. E.2",
                                f"3D IP, goal {lim.goal.label()}: μ(C_{n}) with p <= {LIMITS['p_max']}, t_st >= "
                                f"{LIMITS['t_min']} over μ(C_{n}) without", None, share, same_as=same,
                                resolution=1 / max(1, int(free.mask(n).sum())),
                                explain="grid method, {cells:.0f} of {free:.0f} cells kept; {open:.0f} limited "
                                        "grid state(s) left undecided by the solver (a lower bound there)",
                                values={"cells": float(lim.mask(n).sum()), "free": float(free.mask(n).sum()),
                                        "open": float(lim.unresolved)}))
        if top > 2:
            two = lim.area(2) / lim.area(top) if lim.area(top) > 0 else math.nan
            claims.append(claim(f"e-limited-{kind}-two-step", "3.2.5, 5.1",
                                f"two steps with limited actuation: μ(C_2)/μ(C_{top}), goal {lim.goal.label()} "
                                "(the planar IP with these limits: C_2 = C_∞)", None, two))
    # on united grids (``missed`` given) no limited state can lie outside the unlimited C_n: the check
    # would be 0 by construction, and what it measured before the union is e-limited-missed
    checks = [] if missed is not None else [
        check("e-limited-inside", "states in a limited C_n but not in the unlimited C_n (limits only remove plans; a "
              "count above 0 means a solver missed an unlimited plan)", wrong, 0)]
    if missed is not None:   # how many states the union needed
        claims.append(claim("e-limited-missed", "App. E.2", "grid states the unlimited solvers missed and the limited "
                            "grid's plans supplied (a plan within the limits is a plan without them)", None,
                            float(sum(missed.values())),
                            explain="per goal: " + ", ".join(f"{k} {{{k}:.0f}}" for k in missed),
                            values={k: float(n) for k, n in missed.items()}))
    meta = {"limits": LIMITS, "regions": {k: g.to_json() for k, g in limited.items()}}
    return claims, checks, meta


HEADING_BAND_GOAL = Goal("heading", 0.3, 0.0)
"""The heading goal of the band protocol: the MPC study's (mirror-symmetric, heading 0)."""
BAND_SETS = ("upright", "upright-limited", "heading")
"""The band protocol's goal and limit sets: the upright goal without and with :data:`LIMITS`, and
:data:`HEADING_BAND_GOAL`."""


def _band_model(name: str) -> IP3D:
    return IP3D(**LIMITS) if name.endswith("limited") else IP3D()


def _band_goal(name: str) -> Goal:
    return HEADING_BAND_GOAL if name == "heading" else EXPLICIT_GOAL


def start_bands(s: Ip3dSettings, executor: Executor | None = None) -> dict[str, Any]:
    """What the band protocol needs and nothing computed here does, started: the explicit tables
    of the upright goal without and with :data:`LIMITS` and of the heading goal (a law of
    (γ, v, φ - φ_t)), each over the protocol's plane, and the heading goal's C_n grid on the
    study's grid."""
    leans, speeds = s.axes()
    gl, gv, ge = s.heading_nodes
    n = s.explicit_nodes
    # the tables span the protocol's plane (the default table's speeds end at 0.85, below the top
    # band of states; clamped there, it lost C_2 \ C_1 of the upright goal)
    lean_range, speed_range = (-0.6, 0.6), (0.0, 1.0)
    flat = ExplicitSettings(leans=n, speeds=n, lean_range=lean_range, speed_range=speed_range)
    settings = {"upright": flat, "upright-limited": flat,
                "heading": ExplicitSettings(leans=gl, speeds=gv, headings=ge, lean_range=lean_range,
                                            speed_range=speed_range)}
    tables = {name: work.Later(work.start_jobs(executor, [functools.partial(
        explicit_controller, _band_model(name), _band_goal(name), settings[name])]), lambda done: done[0])
        for name in BAND_SETS}
    grid = start_membership(IP3D(), HEADING_BAND_GOAL, s.n_max, leans, speeds, executor, compiled=s.grids_compiled,
                            compile_horizon=s.grids_compile_horizon)
    return {"tables": tables, "heading_grid": grid}


def _band_key(name: str) -> str:
    """A band's name as a claim id's part: C_1 -> c1, C_2 \\ C_1 -> c2, outside C_4 -> out."""
    return "out" if name.startswith("outside") else name.split(" ")[0].replace("_", "").lower()


def band_comparisons(s: Ip3dSettings, grids: dict[str, PlaneGrid], figs: Figures,
                     progress: Callable[[str], None], executor: Executor | None = None,
                     started: dict[str, Any] | None = None) -> tuple[list[Claim], dict[str, Any]]:
    """Issue #44: the explicit controller and the MPC of ``s.band_horizons`` on the band protocol
    (:func:`gaitsynth.synthesis.bands.band_protocol`, at most ``s.band_per_band`` states per band
    of the goal's C_n grid over the study's plane) for the upright goal without and with
    :data:`LIMITS` (``grids``: "upright" and "upright-limited") and the heading goal (its grid
    computed here); success per band, the explicit controller's share of MPC-2's successes per
    band, the states MPC-1 loses, and success against push size on the same noisy runs.  The
    explicit controllers' runs stay in this process (their evaluation time per step is a claim)."""
    begun = started or start_bands(s, executor)
    tables = {k: v.result() for k, v in begun["tables"].items()}
    all_grids = {**grids, "heading": begun["heading_grid"].result()}
    base = EvaluationSettings(trials=1, steps=s.mpc_steps, disturbance=(0.0, 0.0, 0.0), compare=False)
    claims: list[Claim] = []
    meta: dict[str, Any] = {}
    results: dict[str, Any] = {}
    for name in BAND_SETS:
        model, goal, ctl = _band_model(name), _band_goal(name), tables[name]
        proto = band_protocol(all_grids[name], s.band_per_band)
        settings = proto.settings(base)
        progress(f"band protocol: {name}, {len(proto.bands)} states")
        pending = {h: start_evaluation(model, MPC(model, h, goal, _band_mpc_settings(s)), goal,
                                       settings, horizon=h, executor=executor) for h in s.band_horizons}
        evals = {"explicit": evaluate_controller(model, ctl, goal, settings)}
        evals.update({f"MPC-{h}": pending[h].result() for h in s.band_horizons})
        table = band_table(proto, evals)
        results[name] = (proto, table, evals)
        ok = {c: proto.success(ev) for c, ev in evals.items()}
        lost = ~ok["MPC-1"]
        others = np.any([v for c, v in ok.items() if c != "MPC-1"], axis=0)
        label = f"goal {goal.label()}" + (f", p <= {LIMITS['p_max']}, t_st >= {LIMITS['t_min']}" if
                                          name.endswith("limited") else "")
        counts = ", ".join(f"{n} {int(k)}" for n, k in zip(proto.names, proto.counts()))
        claims.append(claim(f"e-bands-{name}-mpc1-lost", "5", f"band protocol ({label}): share of its states the "
                            "1-step MPC loses (the protocol discriminates where this is at least 0.2)", "0.2",
                            float(lost.mean()), comparison="at_least", tol=0.0, basis="the bar of issue #44",
                            source="issue #44 (done-when bar)", kind="project", resolution=1 / len(lost),
                            explain="{lost:.0f} of {n:.0f} states lost by MPC-1, {rec:.0f} of them recovered by another "
                                    "controller; states per band: " + counts,
                            values={"lost": float(lost.sum()), "n": float(len(lost)),
                                    "rec": float((lost & others).sum())}))
        claims.append(claim(f"e-bands-{name}-mpc1-lost-recovered", "5", f"band protocol ({label}): states the 1-step "
                            "MPC loses and another controller recovers (0: the protocol does not tell the controllers "
                            "apart)", 1, float((lost & others).sum()), comparison="at_least",
                            basis="the bar of issue #44", source="issue #44", kind="project"))
        if "MPC-2" in ok:
            both, ref = band_shares(ok["explicit"], ok["MPC-2"], proto.bands, len(proto.names))
            for k, band in enumerate(proto.names):
                if ref[k] == 0:
                    continue
                claims.append(claim(f"e-bands-{name}-explicit-share-{_band_key(band)}", "6.5",
                                    f"band {band} ({label}): share of the states the 2-step MPC recovers that the "
                                    "explicit controller recovers too (same noise-free runs)", "0.9", both[k] / ref[k],
                                    comparison="at_least", tol=0.0, basis="the bar of issue #12",
                                    source="issue #12 (done-when bar), per band as issue #44 asks", kind="project",
                                    resolution=1 / ref[k],
                                    explain="{both:.0f} of {ref:.0f} (of {n:.0f} states in the band)",
                                    values={"both": float(both[k]), "ref": float(ref[k]),
                                            "n": float(proto.counts()[k])}))
        ex = evals["explicit"]
        claims.append(claim(f"e-bands-{name}-explicit-eval-ms", "6.5", f"explicit controller ({label}): 99th percentile "
                            "of its evaluation time per step [ms]", "0.1", ex.solve_ms_p99, comparison="at_most",
                            tol=0.0, basis="the bar of issue #12", source="issue #12 (done-when bar)", kind="project",
                            explain="median {med:.4f} ms over {n:.0f} evaluations",
                            values={"med": ex.solve_ms_median, "n": float(ex.solves)}))
        meta[name] = {"protocol": proto.to_json(), "table": table.to_json(),
                      "explicit": ctl.to_json() | {"table": None},
                      "eval_ms": {"median": ex.solve_ms_median, "p99": ex.solve_ms_p99}}
    # success against push size: the same noisy runs for every controller and σ
    curves = {}
    for name in ("upright", "heading"):
        model, goal = _band_model(name), _band_goal(name)
        progress(f"success against noise: {name}")
        ctls = {"explicit": (tables[name], 0), **{f"MPC-{h}": (MPC(model, h, goal, _band_mpc_settings(s)), h)
                                                   for h in s.band_horizons if h <= 2}}   # MPC-3: bands only (cost)
        curves[name] = noise_curve(model, ctls, goal, s.noise_sigmas, trials=s.noise_trials, steps=s.mpc_steps,
                                   executor=executor)
        curve = curves[name]
        for c in curve.controllers:
            at, falls = curve.failure_sigma(c), curve.failure_sigma(c, survival=True)
            rates, alive = (a[curve.controllers.index(c)] for a in (curve.rates(), curve.survival()))
            claims.append(claim(f"e-noise-{name}-{c.lower()}", "5", f"{c}, goal {goal.label()}: share of the noisy "
                                f"runs walked without a fall at the largest push σ = {s.noise_sigmas[-1]:g}", None,
                                float(alive[-1]), resolution=1 / s.noise_trials, kind="project", source="issue #44",
                                explain="per σ, without a fall / recovered: " + ", ".join(
                                    f"{x:g}: {a:.2f} / {r:.2f}" for x, a, r in zip(s.noise_sigmas, alive, rates))
                                + (f"; recovered below half from σ = {at:g}" if at is not None else
                                   "; recovered never below half")
                                + (f", falls in half from σ = {falls:g}" if falls is not None else
                                   ", never falls in half")))
        meta[f"noise-{name}"] = curves[name].to_json()
    _band_figures(results, curves, figs)
    return claims, meta


def _band_figures(results: dict[str, Any], curves: dict[str, Any], figs: Figures) -> None:
    """Success per band per controller (one panel per goal and limit set) and the success-against-σ curves."""
    fig, axes = plt.subplots(1, len(results), figsize=(4.6 * len(results), 3.6), constrained_layout=True,
                             squeeze=False)
    for ax, (name, (_, table, _)) in zip(axes[0], results.items()):
        n_c = len(table.controllers)
        x = np.arange(len(table.names))
        for c, ctl in enumerate(table.controllers):
            ax.bar(x + (c - (n_c - 1) / 2) * 0.8 / n_c, np.nan_to_num(table.rate(ctl)), 0.8 / n_c, label=ctl)
        ax.set_xticks(x, [f"{b}\n({int(k)})" for b, k in zip(table.names, table.runs)], fontsize=7)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("success")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7)
    figs.save(fig, "ip3d-bands", "success per band of the goal's C_n (states per band in brackets), same runs for "
              "every controller: upright goal, upright goal with limited actuation, heading goal")
    fig, axes = plt.subplots(1, len(curves), figsize=(4.6 * len(curves), 3.4), constrained_layout=True, squeeze=False)
    for ax, (name, curve) in zip(axes[0], curves.items()):
        for c, ctl in enumerate(curve.controllers):
            ax.plot(curve.sigmas, curve.survival()[c], "o-", color=f"C{c}", label=f"{ctl}: no fall")
            ax.plot(curve.sigmas, curve.rates()[c], "s--", color=f"C{c}", ms=3, label=f"{ctl}: recovered")
        ax.set_xscale("symlog", linthresh=0.01)
        ax.set_xlabel("push σ on (γ, v, φ) per step")
        ax.set_ylabel(f"success ({curve.trials} runs)")
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7)
    figs.save(fig, "ip3d-noise", "success against push size, the same noisy runs for every controller and σ: runs "
              "without a fall (solid) and runs back within 5% of the goal at the end (dashed)")


# -- the study ---------------------------------------------------------------------------------
MPC_GOAL = Goal("heading", 0.3, 0.0)
"""The goal of the MPC study (heading 0: mirror-symmetric)."""
MPC_HORIZONS = (3, 2, 1)
"""The MPC study's horizons, in the order their runs are started (the longest first)."""


def _mpc_settings(s: Ip3dSettings) -> MPCSettings:
    return MPCSettings(compiled=s.mpc_compiled, fallback=s.mpc_fallback)


def _band_mpc_settings(s: Ip3dSettings) -> MPCSettings:
    """The MPCs of the band protocol and the noise curves (the library's default fallback)."""
    return MPCSettings(compiled=s.mpc_compiled)


def _mpc_protocol(s: Ip3dSettings, horizon: int) -> EvaluationSettings:
    return EvaluationSettings(grid=s.mpc_grid, trials=s.mpc_trials, steps=s.mpc_steps, compare=horizon == 3,
                              compare_compiled=s.grids_compiled, compare_compile_horizon=s.grids_compile_horizon)


def study_libraries(s: Ip3dSettings) -> list[NLPSpec]:
    """Every compiled NLP that :func:`run` loads with settings ``s`` (the region grids' and the
    MPCs'), for :func:`~gaitsynth.regions.plane.multistep.prebuild_jobs`, listed from the same
    settings objects :func:`run` uses.  A library missing here would only be built by its first
    user, as without the prebuild; one listed and never loaded would be built for nothing."""
    model, limited = IP3D(), IP3D(**LIMITS)
    grid = functools.partial(membership_libraries, compiled=s.grids_compiled, compile_horizon=s.grids_compile_horizon)
    specs: list[NLPSpec] = []
    for h in MPC_HORIZONS:
        specs += _mpc_settings(s).libraries(model, h, MPC_GOAL.kind) + _mpc_protocol(s, h).libraries(model, MPC_GOAL)
    for goal in GOALS:
        specs += grid(model, goal, s.n_max)
    for goal in GOALS[: s.limited_goals]:
        specs += grid(limited, goal, min(s.limited_n_max, s.n_max))
    for h in s.explicit_against:
        specs += _mpc_settings(s).libraries(model, h, EXPLICIT_GOAL.kind)
    specs += grid(model, HEADING_BAND_GOAL, s.n_max)
    for name in BAND_SETS:
        for h in s.band_horizons:
            specs += _band_mpc_settings(s).libraries(_band_model(name), h, _band_goal(name).kind)
    for v_t, f_t in s.c1_targets:
        specs += grid(model, Goal("heading", v_t, f_t), 1)
    return list(dict.fromkeys(specs))


def run(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None,
        executor: Executor | None = None) -> StudyOutput:
    """The study's figures (into ``out_dir``), claims and checks.  ``executor``: where the region
    grids' lean rows and the MPC's closed-loop runs go (e.g. a process pool; serial by default;
    the results are the same)."""
    work.check_executor(executor)
    out = Path(out_dir)
    s = Ip3dSettings.quick() if quick else Ip3dSettings()
    model = IP3D()
    leans, speeds = s.axes()
    # Every piece that needs nothing computed here is started now, the longest first: with an
    # executor they all run beside the figures and claims made below (the pool never waits on
    # one stage to finish before the next); serially each runs when first read, as before.
    # The MPC's closed-loop runs first (the longest jobs: the pool's queue is first in, first out,
    # and a long job started last leaves the other worker idle at the end), the longest horizon first:
    # On an empty cache the compiled NLPs' libraries are built first, two at a time, the longest
    # first (minutes each; the MPCs made here in the meantime build their own or wait for them):
    prebuilt = work.start_jobs(executor, prebuild_jobs(study_libraries(s)) if executor is not None else [])
    started_mpc = {h: start_evaluation(model, MPC(model, h, MPC_GOAL, _mpc_settings(s)), MPC_GOAL, _mpc_protocol(s, h),
                                       horizon=h, executor=executor)
                   for h in MPC_HORIZONS}
    # The boundary NLPs of two goals and the near-planar slices:
    planes = work.start_jobs(executor, [
        *(functools.partial(controllable_plane, model, goal, 2, np.linspace(-0.55, 0.55, s.boundary_slices))
          for goal in GOALS[:2]),
        functools.partial(controllable_plane, model, GOALS[0], 2, [-0.01, 0.01], ends=("max",))])  # only hi is used
    started_grids = {goal.kind: start_membership(model, goal, s.n_max, leans, speeds, executor, compiled=s.grids_compiled,
                                compile_horizon=s.grids_compile_horizon)
                     for goal in GOALS}
    started_limited = start_limited(s, executor)
    started_explicit = start_explicit_against_mpc(model, s, executor)
    started_bands = start_bands(s, executor)
    c1_leans, c1_speeds = s.c1_axes()
    c1_goals = list(dict.fromkeys(Goal("heading", v_t, f_t) for v_t, f_t in s.c1_targets))
    started_c1 = {goal: start_membership(model, goal, 1, c1_leans, c1_speeds, executor, compiled=s.grids_compiled,
                                compile_horizon=s.grids_compile_horizon, cold_guesses=s.c1_cold_guesses)
                  for goal in c1_goals}
    figs = Figures(out)
    claims = []
    # C_1 for the thesis' targets
    c1 = {}
    by_goal: dict[Goal, PlaneGrid] = {}   # at v_t = 0 every heading is the goal "stand still": one grid
    for v_t, f_t in s.c1_targets:
        goal = Goal("heading", v_t, f_t)
        if goal not in by_goal:
            progress(f"C_1 for v_t = {v_t}, φ_t = {f_t}")
            by_goal[goal] = started_c1[goal].result()
        c1[(v_t, f_t)] = by_goal[goal]
    areas = {k: g.area(1) for k, g in c1.items()}
    cols = min(5, len(c1))
    rows_ = -(-len(c1) // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(3.0 * cols, 2.8 * rows_), constrained_layout=True,
                             squeeze=False, sharex=True, sharey=True)
    for ax in axes.ravel()[len(c1):]:
        ax.set_visible(False)
    for ax, ((v_t, f_t), g) in zip(axes.ravel(), c1.items()):
        g.plot(ax)
        ax.set_title(f"$v_t$ = {v_t:g}, $\\varphi_t$ = {f_t:g}: μ = {g.area(1):.3f}", fontsize=9)
    figs.save(fig, "E-C1", "3D IP: C_1 in the (γ0, v0) plane for targets γ_t = 0 and several v_t, φ_t")
    straight = [a for (v_t, f_t), a in areas.items() if v_t > 0 and f_t == 0]
    distinct: dict[tuple[str, float, float], float] = {}          # at v_t = 0 every heading is the same goal (i)
    for (v_t, f_t), a in areas.items():
        goal = Goal("heading", v_t, f_t)
        distinct[(goal.kind, goal.speed, goal.heading)] = a
    nontrivial = float(np.mean([a > 0 for a in distinct.values()]))
    claims.append(claim("e-c1-nontrivial", "App. E", "share of the distinct targets γ_t = 0, 0 <= v_t <= 0.3, "
                        "0 <= φ_t <= 1.2 whose C_1 has non-zero area (grid method; v_t = 0 counted once: standing still)",
                        1, nontrivial, tol=0, basis="every target (the thesis: non-trivial for all)",
                        explain="{k:.0f} of {n:.0f} targets; the targets with φ_t = 0 and v_t > 0 have no area: L = 0 with "
                                "heading 0 puts the new foot straight ahead of the hip (n_z = 0), so the impact keeps v_z "
                                "and heading 0 needs v_z + p r_z = 0 at heel strike; from γ0 ≠ 0 the stance fall makes "
                                "r_z v_z > 0, so p < 0: C_1 is the line γ0 = 0 (planar walking), largest area {zero:.3g}",
                        values={"k": sum(a > 0 for a in distinct.values()), "n": len(distinct),
                                "zero": max(straight) if straight else 0.0}))
    claims.append(claim("e-c1-smallest", "App. E", "smallest C_1 area over the targets with a non-zero one (a lower bound: "
                        "replay-verified grid cells)", None, min([a for a in distinct.values() if a > 0], default=0.0),
                        explain="the heading-specific regions are thin bands across the (γ0, v0) plane"))
    # C_n for the three goals, with the boundary-NLP cross-check for the interval-shaped ones
    grids = {}
    for goal in GOALS:
        progress(f"C_1..C_{s.n_max} for {goal.label()}")
        grids[goal.kind] = started_grids[goal.kind].result()
    # a plan within the limits is a plan without them: the unlimited grids take in the limited ones' plans
    missed = {}
    for kind, later in started_limited.items():
        grids[kind], missed[kind] = grids[kind].united(later.result())
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), constrained_layout=True)
    for ax, goal in zip(axes, GOALS):
        grids[goal.kind].plot(ax)
        ax.legend(fontsize=7, loc="upper right")
    figs.save(fig, "E-Cn", "3D IP: C_1..C_4 for three goals (grey: outside V_0)")
    checks: dict[str, dict[Any, Any]] = {}
    *boundaries, planar = planes.results()
    for goal, bnd in zip(GOALS[:2], boundaries):
        progress(f"boundary NLPs for {goal.label()}")
        checks[goal.kind] = {n: agreement(bnd, grids[goal.kind], n) for n in (1, 2)}
        checks[goal.kind]["areas"] = {n: bnd.area(n) for n in (1, 2)}
    for goal in GOALS:
        g = grids[goal.kind]
        ratio = g.area(2) / g.area(s.n_max) if g.area(s.n_max) > 0 else math.nan
        claims.append(claim(f"e-two-step-{goal.kind}", "5.1, App. E",
                            f"two steps in 3D: the share of C_{s.n_max} covered by C_2 (μ(C_2)/μ(C_{s.n_max})), goal "
                            f"{goal.label()}", None, ratio, resolution=1 / max(1, int(g.mask(s.n_max).sum())),
                            explain="the thesis' planar finding μ(C_2) ≈ μ(C_∞) tested on the 3D IP; grid method "
                                    "({cells:.0f} cells of C_{n}), C_{n} standing for C_∞",
                            values={"cells": float(g.mask(s.n_max).sum()), "n": float(s.n_max)}))
    limited_claims, study_checks, limited_meta = limited_actuation(grids, s, figs, progress, executor,
                                                                   started=started_limited, missed=missed)
    claims += limited_claims
    up = grids["upright"]
    progress("near-planar slices")
    claims.append(claim("e-planar-c2", "3.2, 5.1", "3D IP, lean slices γ0 = ±0.01, upright goal v_t = 0.3: "
                        "upper end of C_2 (thesis, planar IP: C_2 ≈ (0, 0.95])", "0.95",
                        float(np.nanmin(planar.hi[1]))))
    planar_res = 101
    planar_c1 = controllable(IP2D(), 0.3, n_max=1, resolution=planar_res).sets[1].bounds[1]
    claims.append(claim("e-planar-c1", "3.2", "the same slices: upper end of C_1 (against the planar IP's C_1, "
                        "ip-c1-max)", None, float(np.nanmin(planar.hi[0])),
                        explain="the planar IP's C_1 (computed here, {res:.0f} samples) ends at {c1:.4f}",
                        values={"c1": planar_c1, "res": float(planar_res)}))
    for kind, chk in checks.items():
        claims.append(claim(f"e-crosscheck-{kind}", "2.7", f"grid vs boundary-NLP disagreements on C_1, C_2 "
                            f"(goal {kind}, points off the boundary)", None,
                            float(chk[1]["disagree"] + chk[2]["disagree"])))
    # counting rule
    fam = family_dimensions(model)
    for row in fam:
        claims.append(claim(f"e-count-{row.goal[:5].strip('( )')}-{row.steps}", "5.4, App. E",
                            f"counting rule 5.1 for {row.goal}: family dimension n·m_cont - m_goal = "
                            f"{row.rule_family_dimension} (1 = the rank matches)", None, float(row.agrees)))
    # MPC
    evals = []
    heading_grid = grids["heading"]
    for h in (1, 2, 3):
        progress(f"MPC horizon {h}")
        evals.append(started_mpc[h].result())
    figs += mpc_figures(evals, out)
    for ev in evals:
        claims.append(claim(f"e-mpc-{ev.horizon}-success", "5", f"{ev.horizon}-step MPC success rate (grid and noisy "
                            "runs; success: back within 5% of the goal and staying there to the end of the run)", None,
                            ev.success_rate, explain="{runs:.0f} runs of {steps:.0f} steps",
                            resolution=1 / (ev.settings.grid ** 2 + ev.settings.trials),
                            values={"runs": float(ev.settings.grid ** 2 + ev.settings.trials),
                                    "steps": float(ev.settings.steps)}))
    explicit_claims, explicit_meta = explicit_against_mpc(model, s, evals, figs, progress, executor,
                                                          started=started_explicit)
    claims += explicit_claims
    band_claims, band_meta = band_comparisons(
        s, {"upright": grids["upright"], "upright-limited": started_limited["upright"].result()},
        figs, progress, executor, started=started_bands)
    claims += band_claims
    prebuilt.results()   # long done: their CPU counted here (gcc's, a subprocess, is not), an error
    # (a required build failing) raised
    summary = (f"C_1 areas {min(areas.values()):.3f}..{max(areas.values()):.3f}; μ(C_2)/μ(C_{s.n_max}) "
               + ", ".join(f"{k} {grids[k].area(2) / max(grids[k].area(s.n_max), 1e-12):.3f}" for k in grids)
               + "; MPC success " + ", ".join(f"{100 * ev.success_rate:.0f}%" for ev in evals)
               + " (H = 1, 2, 3)")
    meta = {"c1_areas": {f"{k[0]},{k[1]}": v for k, v in areas.items()},
            "regions": {k: g.to_json() for k, g in grids.items()}, "cross_checks": checks,
            "c1_distinct_targets": len(distinct),
            "counting": [row.record() for row in fam],
            "mpc": [ev.document() for ev in evals],
            "heading_goal_C4_area": heading_grid.area(s.n_max), "limited_actuation": limited_meta,
            "explicit_controller": explicit_meta, "band_protocol": band_meta,
            "nlp_bounds": dataclasses.asdict(StepTimeBounds())}
    return StudyOutput("ip3d", "App. E, Ch. 5: the 3D inverted pendulum and the two-step MPC", summary,
                       figs, claims, {"upright_steps": up.steps}, meta, study_checks)
