"""Study "regions": the viable and controllable regions of the 2D IP, the LIP and Ranger's proxy
(thesis Ch. 3, 4, 5.1, Sec. 6.1.3, App. C), with the thesis' figures and claims."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from .. import work
from ..models import IP2D, LIP2D, Bounded, LIPCapture, StepModel, capture_radius, ip2d, lip2d, ranger_model, ranger_nominal
from ..regions import (
    ExtendedRegion,
    GridSettings,
    IntervalSet,
    RegionEngine,
    RegionSequence,
    RegionSettings,
    TransitionTable,
    extended_area_ratios,
    two_step_ratio,
    viable_not_controllable,
)
from ..regions.batch import RegionRequest, start_many
from ..regions.grid import grid_sequence, target_mask
from ..regions.nlp import SolverLog
from ..regions.parameters import parameter_regions
from ..regions.plane.capture import capture_areas_grid, capture_regions_3d
from ..regions.stones import Terrain, stepping_stones
from .claims import Check, Claim, StudyOutput, check, claim
from .plots import CONTROL_LABELS, Figures, plot_extended, plot_sets, sequence_figure

__all__ = ["RegionsStudySettings", "run"]

IP_LABEL, LIP_LABEL = r"midstance velocity $\dot\theta_0$", r"midstance velocity $v_0$"


def _extended(seq: RegionSequence, control: str, n: int) -> ExtendedRegion:
    """``seq.extended[control][n]``, read here only where it is defined (n >= 1 or n = -1)."""
    region = seq.extended[control][n]
    assert region is not None, f"no extended region {n} of {control!r}"
    return region


@dataclasses.dataclass(frozen=True, kw_only=True)
class RegionsStudySettings:
    """State samples and n_max of every sequence; quick mode uses fewer samples."""

    resolution: int = RegionSettings.thesis().resolution
    n_max: int = RegionSettings.thesis().n_max   # type: ignore[assignment]
    grid_controls: int = 151

    @classmethod
    def quick(cls) -> RegionsStudySettings:
        q = RegionSettings.quick()
        return cls(resolution=q.resolution, n_max=q.n_max, grid_controls=81)   # type: ignore[arg-type]


@dataclasses.dataclass(frozen=True)
class _Request:
    """One region sequence the study needs: its kind, model, target (controllable), state cut,
    n_max and resolution (None: the study's)."""

    kind: str
    model: StepModel
    target: float | None = None
    state_max: float | None = None
    n_max: int | None = None
    resolution: int | None = None

    def label(self) -> str:
        extra = [f"{k} {v}" for k, v in (("state_max", self.state_max), ("n_max", self.n_max),
                                          ("resolution", self.resolution)) if v is not None]
        return (f"{self.kind} {self.model}" + (f" target {self.target}" if self.kind == "controllable" else "")
                + (f" ({', '.join(extra)})" if extra else ""))


class _Runner:
    """Computes each sequence the study needs once (the same request twice is one computation)
    and reports progress.  With an executor, the study's :func:`_plan` is sent to it up front,
    the longest first, and the sections collect the results as they need them; a request that is
    not in the plan is computed here and listed in :attr:`unplanned` (a plan out of step with the
    sections)."""

    def __init__(self, settings: RegionsStudySettings, progress: Callable[[str], None],
                 executor: Executor | None = None) -> None:
        work.check_executor(executor)
        self.s, self.progress, self.executor = settings, progress, executor
        self.engines: dict[Any, RegionEngine] = {}
        self.self_checks: list[str] = []
        self.logs: list[SolverLog] = []
        self.unplanned: list[str] = []
        self._planned: set[_Request] = set()
        self._futures: dict[_Request, Future[Any]] = {}
        self._done: dict[_Request, RegionSequence] = {}

    def settings(self, request: _Request) -> RegionSettings:
        return RegionSettings(resolution=request.resolution or self.s.resolution,
                              n_max=request.n_max or self.s.n_max, state_max=request.state_max)

    def _normal(self, request: _Request) -> _Request:
        """The request with the study's n_max and resolution spelt as None (the same computation)."""
        return dataclasses.replace(request, n_max=None if request.n_max == self.s.n_max else request.n_max,
                                   resolution=None if request.resolution == self.s.resolution else request.resolution)

    def library_request(self, request: _Request) -> RegionRequest:
        """The request as the library's batch API takes it (the study's settings filled in)."""
        return RegionRequest(kind=request.kind, model=request.model, target=request.target,  # type: ignore[arg-type]
                             settings=self.settings(request))

    def plan(self, requests: list[_Request]) -> None:
        """The sequences the sections will ask for (sent to the executor, if any, in this order)."""
        fresh = [r for r in dict.fromkeys(map(self._normal, requests)) if r not in self._planned]
        self._planned.update(fresh)
        library = {r: self.library_request(r) for r in fresh}
        started = start_many(library.values(), self.executor)
        self._futures.update({r: started[lib] for r, lib in library.items() if lib in started})

    def sequence(self, request: _Request) -> RegionSequence:
        request = self._normal(request)
        if request in self._done:
            return self._done[request]
        self.progress(request.label())
        if request not in self._planned:
            self.unplanned.append(request.label())
        future = self._futures.pop(request, None)
        seq, log = work.collect(future.result()) if future is not None else self.library_request(request).compute()
        self.logs.append(log)
        self._done[request] = self.checked(seq, request.label())
        return seq

    def engine(self, model: StepModel, state_max: float | None = None) -> RegionEngine:
        """An engine for computations other than whole sequences (kept for the solver totals)."""
        key = (model, state_max)
        if key not in self.engines:
            self.engines[key] = RegionEngine(model, RegionSettings(
                resolution=self.s.resolution, n_max=self.s.n_max, state_max=state_max))
        return self.engines[key]

    def controllable(self, model: StepModel, target: float, state_max: float | None = None,
                     n_max: int | None = None, resolution: int | None = None) -> RegionSequence:
        return self.sequence(_Request("controllable", model, target, state_max, n_max, resolution))

    def viable(self, model: StepModel, state_max: float | None = None) -> RegionSequence:
        return self.sequence(_Request("viable", model, None, state_max))

    def checked(self, seq: RegionSequence, what: str) -> RegionSequence:
        """Keep the failed self-checks of ``seq`` (invariants and the grid probe) for the report."""
        self.self_checks += [f"{what}: {m}" for m in seq.check()]
        return seq

    def models(self) -> int:
        """How many distinct models the study computed regions of."""
        return len({r.model for r in self._done} | {model for model, _ in self.engines})

    def totals(self) -> dict[str, int]:
        total = SolverLog()
        for log in [*self.logs, *(e.log for e in self.engines.values())]:
            total = total + log
        return {k: getattr(total, k) for k in ("nlp_solves", "failures", "infeasible", "hull_fallbacks")}


LIP = LIP2D(l_max=1.2)
"""The study's LIP (Ch. 4) and the one with t_st >= 0.5."""
LIP_T = LIP2D(l_max=1.2, t_min=0.5)
IP_LIMITED = IP2D(p_max=0.25, t_min=0.5)
"""The IP with limited actuation of Sec. 3.2.5 (Fig. 3.6)."""
CUT_RESOLUTION = 201
"""State samples of the constraint cuts (Fig. 2.6)."""


def _cut_cases() -> list[tuple[str, StepModel]]:
    """Fig. 2.6: the unconstrained IP, each of Ranger's limits and a speed bound alone, all four."""
    base = IP2D()
    return [("none", base), ("t_min 0.4", IP2D(t_min=0.4)), ("p_max 0.3", IP2D(p_max=0.3)),
            ("x_max 0.9", IP2D(x_max=0.9)), ("v <= 0.6", Bounded(base, v_max=0.6)),
            ("all four", Bounded(ranger_model(), v_max=0.6))]


def _sweep_targets(s: RegionsStudySettings) -> tuple[float, ...]:
    """The targets of Sec. 3.2.3 / 5.1's sweep besides 0.3."""
    return (0.1, 0.7) if s.resolution < 1001 else (0.1, 0.2, 0.4, 0.5, 0.6, 0.7, 0.8)


def _plan(s: RegionsStudySettings) -> list[_Request]:
    """Every sequence the sections ask the runner for, the longest first (as measured in quick
    mode), so that a pool's workers finish together."""
    ip, rm = IP2D(), ranger_model()
    vr = ranger_nominal(rm).v
    C, V = "controllable", "viable"
    sweep = _sweep_targets(s)
    cuts = [_Request(C, m, 0.3, resolution=min(s.resolution, CUT_RESOLUTION)) for _, m in _cut_cases()]
    return [
        _Request(C, rm, vr), *[_Request(C, ip, t) for t in sweep if t < 0.3],
        _Request(C, ranger_model(p_max=float("inf")), vr), _Request(V, LIP_T, state_max=1.5),
        _Request(V, rm), _Request(C, LIP, 0.3, 2.0), _Request(C, ip, 0.95),
        _Request(C, IP2D(p_max=0.5, t_min=0.5), 0.5), *[_Request(C, LIP_T, t, 1.5) for t in sweep],
        *cuts, _Request(C, IP2D(p_max=0.25, t_min=0.5), 0.5), _Request(C, IP_LIMITED, 0.3),
        *[_Request(C, ip, t) for t in sweep if t > 0.3], _Request(C, ip, 0.3),
        _Request(C, IP2D(t_min=0.5, x_max=2 * LIP.params.x_max), 0.3), _Request(C, LIP_T, 0.3, 1.5),
        *[_Request(C, LIP, t, n_max=1) for t in (0.3, 0.0, 0.8)], _Request(V, LIP, state_max=2.0),
        *[_Request(C, ip, t, n_max=1) for t in (0.3, 0.0, 0.8)], _Request(V, ip),
    ]


def _one_step_figure(runner: _Runner, model: StepModel, targets: list[float], label: str,
                     title: str, n_max: int = 1) -> Any:
    """Figs 3.2/3.3/4.1/4.2: per target a column with C_1, C̄_1^u for each control."""
    rows = 1 + len(model.control_names)
    fig, axes = plt.subplots(rows, len(targets), figsize=(4.4 * len(targets), 3.0 * rows),
                             constrained_layout=True, squeeze=False)
    for j, vt in enumerate(targets):
        seq = runner.controllable(model, vt, n_max=n_max)
        plot_sets(axes[0, j], seq, [0, 1], state_label=label)
        axes[0, j].set_title(f"target {vt:g}")
        for i, c in enumerate(model.control_names, start=1):
            plot_extended(axes[i, j], seq, c, [1], state_label=label)
    fig.suptitle(title)
    return fig


def _figure_c1(runner: _Runner, inf_p: Any) -> Any:
    """Fig. C.1: one-step regions Ĉ(θ_t) in the (θ̇_0, p) plane and the boundary of C̄_∞^p."""
    fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
    for vt, col in zip((0.0, 0.3, 0.6, 0.8, 0.9), plt.cm.plasma(np.linspace(0.1, 0.85, 5))):
        r = runner.engine(IP2D()).one_step(IntervalSet.point(vt)).extended["p"]
        lo, hi = r.envelope()
        ax.fill_between(r.v0, lo, hi, where=~np.isnan(lo), color=col, alpha=0.35, lw=0,
                        label=rf"$\hat{{\bar C}}({vt:g})$")
    lo, hi = inf_p.envelope()
    ax.plot(inf_p.v0, hi, "k-", lw=1.5, label=r"$\bar C^p_\infty$ (NLP)")
    v = inf_p.v0[(inf_p.v0 > 0) & (inf_p.v0 < 1)]
    ax.plot(v, ip2d.pushoff_corner_3_21(v), "r--", lw=1, label="eq. 3.21 / C.3")
    ax.set_xlabel(IP_LABEL)
    ax.set_ylabel(CONTROL_LABELS["p"])
    ax.legend(fontsize=8)
    ax.set_title("Fig. C.1: composition of $\\bar C^p_\\infty$")
    return fig


def _figure_c2(settings: RegionsStudySettings) -> tuple[Any, dict[str, Any]]:
    """Fig. C.2: the full two-control region C̄_∞^{p,x} (target in C_∞ = (0, 1)) as lower and
    upper push-off surfaces over (θ̇_0, x_st), from the grid engine."""
    m = settings.grid_controls
    tab = TransitionTable.build(IP2D(), GridSettings(state_points=max(61, settings.resolution // 10),
                                                     control_points=(m, 2 * m),
                                                     control_max=(1.5, 1.0)))
    axis = tab.state_axes[0]
    target = target_mask(axis, IntervalSet([[axis[1], axis[-2]]]))
    feas = tab.one_step(target)                      # (v0, x, p)
    p = tab.control_axes[1]
    has = feas.any(axis=2)
    lower = np.where(has, p[np.argmax(feas, axis=2)], np.nan)
    upper = np.where(has, p[len(p) - 1 - np.argmax(feas[..., ::-1], axis=2)], np.nan)
    V, X = np.meshgrid(axis, tab.control_axes[0], indexing="ij")
    fig = plt.figure(figsize=(11, 4.8), constrained_layout=True)
    for k, (elev, azim, name) in enumerate(((25, -60, "front"), (25, 120, "back"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.plot_surface(V, X, np.ma.masked_invalid(upper), cmap="viridis", alpha=0.85, lw=0)
        ax.plot_surface(V, X, np.ma.masked_invalid(lower), cmap="magma", alpha=0.6, lw=0)
        ax.set_xlabel(r"$\dot\theta_0$")
        ax.set_ylabel(r"$x_{st}$")
        ax.set_zlabel(r"$p$")
        ax.view_init(elev, azim)
        ax.set_title(f"({'ab'[k]}) {name} surfaces")
    fig.suptitle(r"Fig. C.2: full extended region $\bar C^{p,x_{st}}_\infty$ of the 2D IP (grid engine)")
    dv, dx = axis[1] - axis[0], X[0, 1] - X[0, 0]
    volume = float(np.nansum(upper - lower) * dv * dx)
    viable = grid_sequence(tab, "viable", n_max=settings.n_max)      # V_∞ on the same grid
    feas_v = tab.one_step(viable.sets[-1])                              # V̄_∞^{p,x}
    excess = float((feas_v & ~feas).sum() / max(int(feas.sum()), 1))
    return fig, {"c2_volume": volume, "c2_transitions": tab.n_transitions, "viable_excess": excess,
                 "cell_share": 2.0 / (len(axis) - 1)}


def _small_steps_figure() -> tuple[Any, dict[str, float]]:
    """Sec. 4.3.2: v1 of the IP map 3.14 against v0 + p x (4.24), of the LIP map 4.11 against
    v0 + sinh(t) x (4.25) and v0 + t x (4.26), for shrinking steps (the bare maps: such small
    steps with this push-off or step time violate 3.15a or 4.12c): the errors fall as x²."""
    ip, lip = IP2D(), LIP2D(l_max=2.0)
    xs = np.geomspace(1e-3, 0.3, 25)
    v0, p, t = 0.4, 0.1, 0.2
    e_ip = np.abs(ip.poincare_map(np.full((25, 1), v0), np.c_[xs, np.full(25, p)])[:, 0] - (v0 + p * xs))
    v1l = lip.poincare_map(np.full((25, 1), v0), np.c_[xs, np.full(25, t)])[:, 0]
    e_l25, e_l26 = np.abs(v1l - (v0 + np.sinh(t) * xs)), np.abs(v1l - (v0 + t * xs))
    fig, ax = plt.subplots(figsize=(6, 4.2), constrained_layout=True)
    ax.loglog(xs, e_ip, "o-", ms=3, label=r"IP: $|\dot\theta_1 - (\dot\theta_0 + p\,x_{st})|$ (4.24)")
    ax.loglog(xs, e_l25, "s-", ms=3, label=r"LIP: $|v_1 - (v_0 + \sinh t_{st}\,x_{st})|$ (4.25)")
    ax.loglog(xs, e_l26, "^-", ms=3, label=r"LIP: $|v_1 - (v_0 + t_{st}\,x_{st})|$ (4.26)")
    ax.loglog(xs, xs**2, "k:", label=r"$x_{st}^2$")
    ax.set_xlabel(r"step size $x_{st}$")
    ax.set_ylabel("error of the small-step law")
    ax.legend(fontsize=8)
    ax.set_title(f"Sec. 4.3.2: small steps (v0 = {v0}, p = {p}, t = {t})")
    slope = lambda e: float(np.polyfit(np.log(xs[:10]), np.log(e[:10]), 1)[0])
    return fig, {"ip_order": slope(e_ip), "lip_order_4_25": slope(e_l25),
                 "lip_const_4_26": float(np.polyfit(xs[:10], e_l26[:10], 1)[0])}


def _sample_spacing(seq: RegionSequence) -> float:
    return float(np.max(np.diff(seq.domain.samples)))


def _chapter3(R: _Runner, save: Callable[[Any, str, str], None]) -> tuple[list[Claim], list[Check], RegionSequence]:
    """Ch. 3 (and App. C.1-C.3): the unconstrained IP, target 0.3; limited actuation (3.2.5)."""
    ip = IP2D()
    c03 = R.controllable(ip, 0.3)
    v = c03.domain.samples
    h = _sample_spacing(c03)
    i04 = int(np.argmin(np.abs(v - 0.4)))
    lo04, hi04 = _extended(c03, "x", 1).bands[i04, 0]
    inside = (v > 0.01) & (v < 0.99)
    err320 = float(np.max(np.abs(_extended(c03, "x", -1).bands[inside, 0, 1] - ip2d.inf_step_size_3_20(v[inside]))))
    top_p = _extended(c03, "p", -1).bands[:, 0, 1]
    corner = ip2d.pushoff_corner_3_21(v)
    gap = top_p - corner
    valid = (v > 0.01) & (v <= 0.8)
    beyond = np.flatnonzero((gap > 1e-6) & (v < 0.999))
    first_bad = float(v[beyond[0]]) if len(beyond) else float("nan")
    k_ex = int(beyond[np.argmax(gap[beyond])]) if len(beyond) else 0
    p_witness = _extended(c03, "p", -1).witnesses
    x_ex = float(p_witness[k_ex, 0, 1, 1]) if p_witness is not None else float("nan")
    ex_state, ex_control = [[float(v[k_ex])]], [[x_ex, float(top_p[k_ex])]]
    feasible_ex = float(bool(np.isfinite(x_ex) and ip.step(ex_state, ex_control, tol=ACTIVE_TOL).ok[0]))
    g_ex = ip.constraint_values(ex_state, ex_control)[0] if np.isfinite(x_ex) else np.full(len(ip.rows), np.nan)
    active_ex = ", ".join(n for n, g in zip(ip.row_names, g_ex) if abs(g) <= ACTIVE_TOL) or "none"
    claims = [
        claim("ip-c1x-0.4-lo", "3.2.2", "smallest one-step step size at θ̇0 = 0.4 (target 0.3)", "0.56", lo04),
        claim("ip-c1x-0.4-hi", "3.2.2", "largest one-step step size at θ̇0 = 0.4 (target 0.3)", "1.39", hi04),
        claim("ip-c1-max", "3.2.2", "largest one-step controllable velocity (target 0.3)", "0.82", c03.sets[1].bounds[1]),
        claim("ip-c2-max", "3.2.3, 5.1", "C_2 ≈ (0, 0.95] (target 0.3), so μ(C_2)/μ(C_∞) ≈ 0.95 (Claim B)", "0.95",
              c03.sets[2].bounds[1], explain="μ(C_2)/μ(C_∞) = {ratio:.4f}", values={"ratio": two_step_ratio(c03)}),
        claim("ip-cinf-lo", "3.2.3", "C_∞ = (0, 1): lower end (open in the thesis; our sets are closures)", 0,
              c03.infinity.bounds[0], tol=h, basis="one state sample",
              explain="our C_∞ is the closed [{ours:.6g}, {hi:.6g}]: θ̇0 = 0 is the upright equilibrium (infinite step time) "
                      "and θ̇0 = 1 the end of V_0 (3.16a), so the open and closed sets differ by measure zero",
              values={"hi": c03.infinity.bounds[1]}),
        claim("ip-cinf-hi", "3.2.3", "C_∞ = (0, 1): upper end", 1, c03.infinity.bounds[1], tol=1e-6,
              basis="the end of V_0 (3.16a), exact up to the NLP tolerance"),
        claim("ip-c2x-area", "5.1", "μ(C̄_2^x)/μ(C̄_∞^x) (target 0.3)", "0.95", extended_area_ratios(c03, "x")["2"]),
        claim("ip-c2p-area", "5.1", "μ(C̄_2^p)/μ(C̄_∞^p) (target 0.3)", "0.97", extended_area_ratios(c03, "p")["2"]),
        claim("ip-3.20", "3.2.3", "the top of C̄_∞^x is 3.20: max |NLP − 3.20| on 0.01 < θ̇0 < 0.99", 0, err320, tol=1e-6,
              basis="the NLP's boundary accuracy (convergence tolerance 1e-6)"),
        claim("ip-3.21-valid", "3.2.3 / C.2", "the top of C̄_∞^p equals 3.21 for 0.01 < θ̇0 <= 0.8: max deviation", 0,
              float(np.max(np.abs(gap[valid]))), tol=1e-6, basis="the NLP's boundary accuracy (convergence tolerance 1e-6)"),
        claim("ip-3.21-range", "3.2.3 / C.2",
              "3.21 is the top of C̄_∞^p for all 0 < θ̇0 < 1 (largest excess of the true top over 3.21)", 0,
              float(np.nanmax(gap[inside])), tol=1e-6, basis="the NLP's boundary accuracy (convergence tolerance 1e-6)",
              explain="above θ̇0 ≈ {first:.3f} the top of C̄_∞^p is above the corner of zero leg tension before and after "
                      "heel strike (3.21): e.g. at θ̇0 = {v_ex:.3f} the push-off {p_ex:.4f} (step {x_ex:.4f}; a feasible step "
                      "of the map: {feasible:.0f}), while 3.21 gives {p_321:.4f}; the constraints active at that step: "
                      + active_ex,
              values={"first": first_bad, "v_ex": float(v[k_ex]), "p_ex": float(top_p[k_ex]),
                      "x_ex": x_ex, "p_321": float(corner[k_ex]), "feasible": feasible_ex}),
    ]
    save(sequence_figure(c03, title="Fig. 3.4: n-step controllability of the 2D IP (target 0.3)", state_label=IP_LABEL)[0],
         "3.4", "C_n, C̄_n^x, C̄_n^p of the unconstrained IP for the target 0.3 (NLP engine)")
    save(_one_step_figure(R, ip, [0.3], IP_LABEL, "Fig. 3.2: one-step regions of the 2D IP (target 0.3)"),
         "3.2", "C_1, C̄_1^x, C̄_1^p for the target 0.3; boundaries 3.18a-d and 3.19a-d")
    save(_one_step_figure(R, ip, [0.0, 0.8], IP_LABEL, "Fig. 3.3: one-step regions for targets 0 and 0.8"),
         "3.3", "one-step regions for the targets 0 (Koolen's capture basin) and 0.8")
    v_ip = R.viable(ip)
    save(sequence_figure(v_ip, title="Fig. 3.5: viable regions of the 2D IP", state_label=IP_LABEL)[0],
         "3.5", "V_n, V̄_n^x, V̄_n^p of the unconstrained IP: all equal V_0 (3.24)")
    claims += [
        claim("ip-vn-v0", "3.2.4", "V_n = V_0 for all n (3.24): n at which V_n stops changing", 0,
              float(v_ip.converged_at if v_ip.converged_at is not None else np.nan)),
        claim("ip-claim-a", "3.2.4", "μ(V_∞ \\ C_∞): viable is controllable (Claim A)", 0,
              viable_not_controllable(v_ip, c03), tol=h, basis="one state sample"),
    ]
    save(_figure_c1(R, c03.extended["p"][-1]), "C.1", "one-step regions in the (θ̇0, p) plane and the top of C̄_∞^p")
    fig, c2 = _figure_c2(R.s)
    save(fig, "C.2", "the full two-control region C̄_∞^{p,x} as push-off surfaces (grid engine)")
    claims += [
        claim("ip-c2-volume", "C.3", "volume of C̄_∞^{p,x} in (θ̇0, x_st, p) (grid engine)", None, c2["c2_volume"]),
        claim("ip-cpx-vpx", "App. C", "C̄_∞^{p,x} = V̄_∞^{p,x}: volume of V̄_∞ \\ C̄_∞ relative to C̄_∞ (grid engine)", 0,
              c2["viable_excess"], tol=c2["cell_share"], basis="the grid's resolution (the volume share of one (θ̇0, x_st) column)"),
    ]
    cl = R.controllable(IP_LIMITED, 0.3)
    save(sequence_figure(cl, title="Fig. 3.6: IP with p <= 0.25, t_st >= 0.5 (target 0.3)", state_label=IP_LABEL)[0],
         "3.6", "controllability with limited actuation: C_2 = C_∞, C̄_3 = C̄_∞")
    claims += [
        claim("lim-c2-cinf", "3.2.5", "C_2 = C_∞ (3.33): n at which C_n stops changing", 2, float(cl.converged_at or np.nan)),
        claim("lim-c3bar", "3.2.5", "C̄_3 = C̄_∞ (3.32): n at which C̄_n stops changing", 3, float(cl.extended_converged_at or np.nan)),
        claim("lim-cinf-max", "3.2.5", "largest ∞-step controllable velocity with limits (≈ 0.84)", "0.84", cl.infinity.bounds[1]),
        claim("lim-c2x-area", "5.1", "μ(C̄_2^x)/μ(C̄_∞^x) with limits", "0.82", extended_area_ratios(cl, "x")["2"]),
        claim("lim-c2p-area", "5.1", "μ(C̄_2^p)/μ(C̄_∞^p) with limits", "0.90", extended_area_ratios(cl, "p")["2"]),
    ]
    return claims, [], c03


def _appendix_c4(R: _Runner, save: Callable[[Any, str, str], None]) -> list[Claim]:
    """App. C.4: a large target and push-off limits."""
    ip = IP2D()
    c095 = R.controllable(ip, 0.95)
    save(sequence_figure(c095, title="Fig. C.3: IP, target 0.95", state_label=IP_LABEL)[0],
         "C.3", "a large target speed: two steps are far from enough")
    c_p25 = R.controllable(IP2D(p_max=0.25, t_min=0.5), 0.5)
    c_p50 = R.controllable(IP2D(p_max=0.5, t_min=0.5), 0.5)
    fig, axes = plt.subplots(3, 2, figsize=(10, 11), constrained_layout=True)
    for col, (seq, pm) in enumerate(((c_p25, 0.25), (c_p50, 0.5))):
        plot_sets(axes[0, col], seq, state_label=IP_LABEL)
        axes[0, col].set_title(f"max. allowed push-off {pm}")
        plot_extended(axes[1, col], seq, "x", state_label=IP_LABEL)
        plot_extended(axes[2, col], seq, "p", state_label=IP_LABEL)
    fig.suptitle("Fig. C.4: push-off limits 0.25 and 0.5 (t_st >= 0.5, target 0.5)")
    save(fig, "C.4", "a small push-off limit needs several steps; p_max = 0.5 makes C_2 ≈ C_∞")
    h = _sample_spacing(c_p50)
    return [
        claim("c3-two-step", "C.4", "target 0.95: θ̇0 = 0.1 needs three or more steps (1 = outside C_2)", 1,
              float(not c095.sets[2].contains(0.1))),
        claim("c3-ratio", "C.4", "target 0.95: μ(C̄_2^x)/μ(C̄_∞^x) (not most of it)", None, extended_area_ratios(c095, "x")["2"]),
        claim("c4-p50", "C.4", "p_max = 0.5: C_2 = C_∞ (1 - μ(C_2)/μ(C_∞))", 0, 1 - two_step_ratio(c_p50),
              tol=h / max(c_p50.infinity.measure, h), basis="one state sample of C_∞"),
        claim("c4-p50-ext", "C.4", "p_max = 0.5: C̄_2^x = C̄_∞^x (1 - area ratio)", 0, 1 - extended_area_ratios(c_p50, "x")["2"],
              tol=1e-3, basis="the trapezoidal area's accuracy at the sample spacing"),
        claim("c4-p25", "C.4", "p_max = 0.25: μ(C_2)/μ(C_∞), several steps needed", None, two_step_ratio(c_p25)),
    ]


def _chapter4(R: _Runner, save: Callable[[Any, str, str], None]) -> tuple[list[Claim], list[Check], RegionSequence, float]:
    """Ch. 4: the LIP, unconstrained and with t_st >= 0.5; Sec. 4.3: IP against LIP."""
    lip = LIP
    xm = lip.params.x_max
    cz = R.controllable(lip, 0.3, state_max=2.0)
    save(sequence_figure(cz, title="Fig. 4.3: n-step controllability of the 2D LIP (target 0.3)", state_label=LIP_LABEL)[0],
         "4.3", "the LIP's regions grow without bound (computed up to v0 = 2)")
    save(_one_step_figure(R, lip, [0.3], LIP_LABEL, "Fig. 4.1: one-step regions of the 2D LIP (target 0.3)"),
         "4.1", "C_1, C̄_1^x, C̄_1^t of the LIP; boundaries 4.15, 4.17")
    save(_one_step_figure(R, lip, [0.0, 0.8], LIP_LABEL, "Fig. 4.2: LIP one-step regions for targets 0 and 0.8"),
         "4.2", "one-step regions of the LIP for the targets 0 and 0.8")
    v_lip = R.viable(lip, state_max=2.0)
    save(sequence_figure(v_lip, title="Fig. 4.4: viable regions of the 2D LIP", state_label=LIP_LABEL)[0],
         "4.4", "V_n of the LIP: all equal (4.19)")
    inside = (cz.domain.samples > 0.02) & (cz.domain.samples < cz.sets[-2].bounds[1])
    checks = [check("lip-c1-closed-form", "LIP C_1 end against sqrt(x_max² + v_t²) (4.15)",
                    cz.sets[1].bounds[1] - float(np.sqrt(xm**2 + 0.09)), 1e-5)]
    claims = [
        claim("lip-c1-max", "4.2.1", "C_1 = (0, sqrt(x_max² + v_t²)] ≈ (0, 0.73]", "0.73", cz.sets[1].bounds[1]),
        claim("lip-c2-max", "4.2.2", "largest two-step controllable velocity ≈ 0.98", "0.98", cz.sets[2].bounds[1]),
        claim("lip-xbound", "4.2.2", "C̄_∞^x is bounded by x_st <= 2 x_max ≈ 1.33 (largest step found)", "1.33",
              float(np.nanmax(_extended(cz, "x", -1).bands[inside, :, 1]))),
        claim("lip-unbounded", "4.2.2", "C_n grows without bound (1 = still growing at the end of the computed range)", 1,
              float(cz.truncated)),
    ]
    lt = LIP_T
    ct = R.controllable(lt, 0.3, state_max=1.5)
    save(sequence_figure(ct, title="Fig. 4.5: LIP with t_st >= 0.5 (target 0.3)", state_label=LIP_LABEL)[0],
         "4.5", "the step-time limit bounds the LIP's regions (4.23)")
    v_lt = R.viable(lt, state_max=1.5)
    save(sequence_figure(v_lt, title="Fig. 4.6: viability of the LIP with t_st >= 0.5", state_label=LIP_LABEL)[0],
         "4.6", "V_1 = V_∞ for the LIP with a step-time limit")
    bound = lip2d.velocity_bound_4_23(xm, 0.5)
    hi_est = ct.infinity.bounds[1]     # the limit of the C_n ends (ct.limit: how it is known, its error)
    c_inf_measure = ct.infinity.measure
    checks.append(check("lipt-bound-closed-form", f"the LIP's C_∞ end ({ct.limit.status}) against eq. 4.23",
                        hi_est - bound, 1e-3))
    claims += [
        claim("lipt-bound", "4.2.4", "right end of C_∞ with t_st >= 0.5, x_max/sinh(t_min) ≈ 1.27 (the limit of the C_n ends)",
              "1.27", hi_est, explain="eq. 4.23 gives {exact:.6f}", values={"exact": bound}),
        claim("lipt-c2-max", "4.2.4", "largest two-step controllable velocity ≈ 0.82: the two-step share of the walking "
              "range 0 <= v0 <= 1 (82%)", "0.82", ct.sets[2].bounds[1],
              explain="share of [0, 1]: {share:.4f}", values={"share": ct.sets[2].intersection(IntervalSet([[0, 1]])).measure}),
        claim("lipt-c2-ratio", "4.2.4", "C_2 is about 65% of C_∞ (μ(C_∞) from the limit of the C_n ends)", "0.65",
              ct.sets[2].measure / c_inf_measure),
        claim("lipt-v1-vinf", "4.2.4", "V_1 = V_∞ with t_st >= 0.5 (n at which V_n stops changing)", 1,
              float(v_lt.converged_at if v_lt.converged_at is not None else np.nan)),
        claim("lipt-vinf-max", "4.2.4", "largest viable velocity = the bound 4.23 ≈ 1.27", "1.27", v_lt.infinity.bounds[1],
              same_as="lipt-bound", explain="V_∞'s end from the viable sets, {d:.1e} from lipt-bound's C_∞ end",
              values={"d": v_lt.infinity.bounds[1] - hi_est}),
    ]
    ip_m = IP2D(t_min=0.5, x_max=2 * xm)
    c_ipm = R.controllable(ip_m, 0.3)
    lim_end = R.controllable(IP_LIMITED, 0.3).infinity.bounds[1]     # Sec. 3.2.5's sequence (lim-cinf-max)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    plot_sets(axes[0], c_ipm, state_label=IP_LABEL)
    axes[0].set_title("(a) IP")
    plot_sets(axes[1], ct, state_label=LIP_LABEL)
    axes[1].set_title("(b) LIP")
    plot_extended(axes[2], c_ipm, "x", [1, c_ipm.n], state_label="midstance velocity")
    for n, st in ((1, "--"), (ct.n, "-")):
        lo, hi = _extended(ct, "x", n).envelope()
        axes[2].plot(ct.domain.samples, hi, "r" + st, lw=1, label=f"LIP n={n}" if n == 1 else "LIP ∞")
        axes[2].plot(ct.domain.samples, lo, "r" + st, lw=1)
    axes[2].legend(fontsize=7)
    axes[2].set_title("(c) step sizes: IP filled, LIP lines")
    fig.suptitle("Fig. 4.7: IP vs LIP with t_st >= 0.5, x_st <= 2 x_max (target 0.3)")
    save(fig, "4.7", "IP vs LIP controllability with matched constraints")
    claims += [
        claim("ipvlip-ip-max", "4.3.1", "largest ∞-step controllable IP velocity with t_st >= 0.5, x_st <= 1.33 (≈ 0.84)",
              "0.84", c_ipm.infinity.bounds[1], same_as="lim-cinf-max",
              explain="the end with p <= 0.25, t_st >= 0.5 (lim-cinf-max) differs by {d:.1e}: the two models share only "
                      "the step-time limit", values={"d": c_ipm.infinity.bounds[1] - lim_end}),
        claim("ipvlip-ratio", "4.3.1", "the LIP recovers from about 50% larger velocities than the IP (ratio of the C_∞ ends)",
              "1.5", hi_est / c_ipm.infinity.bounds[1]),
    ]
    fig, ss = _small_steps_figure()
    save(fig, "4.3.2", "small steps: push-off in the IP acts as step time in the LIP")
    claims += [
        claim("small-ip", "4.3.2", "IP: θ̇1 - (θ̇0 + p x_st) = O(x_st²) (fitted order)", 2, ss["ip_order"], tol=0.05,
              basis="a log-log fit over x_st in [1e-3, 0.03]"),
        claim("small-lip", "4.3.2", "LIP: v1 - (v0 + sinh(t) x_st) = O(x_st²) (fitted order)", 2, ss["lip_order_4_25"], tol=0.05,
              basis="a log-log fit over x_st in [1e-3, 0.03]"),
    ]
    return claims, checks, ct, hi_est


def _ranger(R: _Runner, save: Callable[[Any, str, str], None]) -> tuple[list[Claim], list[Check], RegionSequence]:
    """Sec. 6.1.3: Ranger's proxy: two-step controllability, the push-off limit, viable = controllable."""
    rm = ranger_model()
    gait = ranger_nominal(rm)
    cr = R.controllable(rm, gait.v)
    save(sequence_figure(cr, title="Fig. 6.2: controllability of the IP model of Ranger (target 0.19)", state_label=IP_LABEL)[0],
         "6.2", "Ranger's proxy: C_2 = C_∞, C̄_2^x = C̄_∞^x, C̄_3^p = C̄_∞^p")
    free = R.controllable(ranger_model(p_max=float("inf")), gait.v)
    vr = R.viable(rm)
    h = _sample_spacing(cr)
    area_tol = 2 * h * max(float(np.nanmax(_extended(cr, "x", -1).widths)), 1e-12)
    fixed = rm.step([[gait.v]], [[gait.x, gait.p]])
    checks = [check("ranger-fixed-point", "the nominal gait is a fixed point of the map (|v1 − v*|)",
                    float(fixed.next_state[0, 0]) - gait.v, 1e-12)]
    claims = [
        claim("ranger-pstar", "6.1.3", "nominal push-off p* from the map (6.2c)", "0.046", gait.p),
        claim("ranger-c2", "6.1.3", "C_2 = C_∞ (6.3): n at which C_n stops changing", 2, float(cr.converged_at or np.nan)),
        claim("ranger-c2x", "6.1.3", "C̄_2^x = C̄_∞^x (1 - area ratio)", 0, 1 - extended_area_ratios(cr, "x")["2"], tol=1e-6,
              basis="equal regions computed twice agree to the NLP tolerance"),
        claim("ranger-c3p", "6.1.3", "C̄_3^p = C̄_∞^p (1 - area ratio)", 0, 1 - extended_area_ratios(cr, "p")["3"], tol=1e-6,
              basis="equal regions computed twice agree to the NLP tolerance"),
        claim("ranger-c2p", "6.1.3", "C̄_2^p ≈ C̄_∞^p but not equal (area ratio)", None, extended_area_ratios(cr, "p")["2"]),
        claim("ranger-0.8", "6.1.3", "θ̇0 = 0.8 needs two steps (1 = in C_2 and not in C_1)", 1,
              float(cr.sets[2].contains(0.8) and not cr.sets[1].contains(0.8))),
        claim("ranger-pmax-none", "6.1.3", "the push-off limit has no effect on C̄_∞^x: area of C̄_∞^x without p <= 0.3 minus with",
              0, _extended(free, "x", -1).measure - _extended(cr, "x", -1).measure, tol=area_tol,
              basis="two state samples of the region's width"),
        claim("ranger-v-c-x", "6.1.3", "C̄_∞^x = V̄_∞^x for Ranger: area of V̄_∞^x minus C̄_∞^x", 0,
              _extended(vr, "x", -1).measure - _extended(cr, "x", -1).measure, tol=area_tol,
              basis="two state samples of the region's width"),
        claim("ranger-v-c-p", "6.1.3", "C̄_∞^p = V̄_∞^p for Ranger: area of V̄_∞^p minus C̄_∞^p", 0,
              _extended(vr, "p", -1).measure - _extended(cr, "p", -1).measure,
              tol=2 * h * max(float(np.nanmax(_extended(cr, "p", -1).widths)), 1e-12), basis="two state samples of the region's width"),
    ]
    return claims, checks, cr


CAPTURE_LIMITS = {"step_max": 0.8, "t_min": 0.3}
"""The capture study's point-foot LIP: step length <= 0.8, stance time >= 0.3 (ω = 1)."""


def _capture(R: _Runner, save: Callable[[Any, str, str], None]) -> tuple[list[Claim], list[Check], dict[str, Any]]:
    """Sec. 2.6.5, Ch. 5: the goal "come to a stop" on Koolen et al.'s point-foot LIP, the N-step
    capture regions C_N by the boundary NLPs against their closed form d_N; then the 3D LIP's
    capture regions on the ground (:func:`_capture_3d`)."""
    model = LIPCapture(**CAPTURE_LIMITS)
    R.progress("capture regions")
    # the ends come from the hull NLPs (exact at any resolution); 41 samples keep the bands cheap
    engine = RegionEngine(model, RegionSettings(resolution=min(R.s.resolution, 41), n_max=10))
    c = R.checked(engine.controllable(IntervalSet.point(0.0)), "lip-capture controllable, target 0")
    ns = range(1, len(c.sets))
    d = np.array([capture_radius(n, **CAPTURE_LIMITS) for n in ns])
    ends = np.array([[c.sets[n].bounds[0], c.sets[n].bounds[1]] for n in ns])
    err = float(np.max(np.abs(ends - np.c_[-d, d])))
    d_inf = capture_radius(math.inf, **CAPTURE_LIMITS)
    hi_est = c.infinity.bounds[1]      # the limit of the C_n ends (c.limit: how it is known)
    fig, ax = plt.subplots(figsize=(6, 3.6), constrained_layout=True)
    plot_sets(ax, c, list(ns), state_label=r"capture point $r$ (from the stance foot)")
    rows = np.arange(len(d))          # plot_sets draws C_n on row n - 1
    ax.plot(d, rows, "k|", ms=10, label=r"$\pm d_N$ (Koolen et al.)")
    ax.plot(-d, rows, "k|", ms=10)
    ax.axvline(d_inf, color="k", ls=":", lw=0.8)
    ax.axvline(-d_inf, color="k", ls=":", lw=0.8)
    ax.legend(fontsize=7)
    save(fig, "capture-regions", f"N-step capture regions C_N of the point-foot LIP (step <= {CAPTURE_LIMITS['step_max']}, "
         f"stance time >= {CAPTURE_LIMITS['t_min']}) by the boundary NLPs, with Koolen et al.'s d_N (ticks) and d_∞ "
         f"(dotted); largest end error {err:.1e}.")
    checks = [check("capture-closed-form", "capture regions C_1..C_10 against d_N = (d_{N-1} + l_max) e^{-Δt} "
                    "(max end error)", err, 1e-6),
              check("capture-limit", "the limit of the C_N ends (a verified geometric tail) against d_∞ = l_max / (e^{Δt} - 1)",
                    hi_est - d_inf, 1e-6)]
    src = "Koolen et al. (IJRR 2012), point-foot LIP, as cited in Sec. 5.1"
    claims = [
        claim("capture-d1", "2.6.5, 5.1", "one-step capture region end d_1 (step 0.8, stance time 0.3)", None,
              c.sets[1].bounds[1], explain="closed form {d:.9g}", values={"d": float(d[0])}, source=src),
        claim("capture-dinf", "2.6.5, 5.1", "∞-step capture region end d_∞ (the limit of the C_N ends)", None,
              hi_est, explain="closed form {d:.9g}", values={"d": d_inf}, source=src),
        claim("capture-two-step-ratio", "5.1", "μ(C_2)/μ(C_∞) of the 1D point-foot LIP capture regions", None,
              c.sets[2].measure / (2 * hi_est), explain="closed form {r:.6f}",
              values={"r": capture_radius(2, **CAPTURE_LIMITS) / d_inf}, source=src),
    ]
    claims_3d, checks_3d, meta_3d = _capture_3d(save, R.progress)
    return claims + claims_3d, checks + checks_3d, meta_3d


CAPTURE_3D_R0 = 0.76
"""Koolen et al.'s initial state as Sec. 5.1 cites it (non-dimensional speed about 0.76), read as
the CoM above the stance foot moving at 0.76: the capture point r0 = x + ẋ/ω = 0.76 from the foot."""

CAPTURE_3D_SWEEP = {"step_max": (0.6, 0.8, 1.0, 1.2), "t_min": (0.1, 0.2, 0.3, 0.5)}
"""The limits over which the study's meta tabulates μ(A_2)/μ(A_∞) (the thesis does not give
Koolen et al.'s)."""


def _capture_3d(save: Callable[[Any, str, str], None], progress: Callable[[str], None] = lambda s: None
                ) -> tuple[list[Claim], list[Check], dict[str, Any]]:
    """Sec. 5.1: Koolen et al.'s N-step capture regions of the 3D point-foot LIP on the ground for
    the initial speed 0.76, their areas exactly and by counting cells, and μ(A_2)/μ(A_∞) against
    the thesis' "about 50%" (at CAPTURE_LIMITS; the ratio over other limits in the meta)."""
    progress("3D capture regions")
    lim = CAPTURE_LIMITS
    r0, n_max = CAPTURE_3D_R0, 8
    cap = capture_regions_3d(r0, n_max=n_max, **lim)
    grid = capture_areas_grid(r0, n_max=n_max, cell=lim["step_max"] / 400, **lim)
    exact, counted = np.r_[cap.areas[1:], cap.area_inf], np.r_[grid.areas[1:], grid.area_inf]
    rel = float(np.max(np.abs(counted - exact) / np.maximum(exact, 0.05 * cap.disk_area)))
    table = [{"step_max": sm, "t_min": tm, "ratio": c.two_step_ratio, "steps_needed": c.steps_needed}
             for sm in CAPTURE_3D_SWEEP["step_max"] for tm in CAPTURE_3D_SWEEP["t_min"]
             for c in [capture_regions_3d(r0, step_max=sm, t_min=tm, n_max=2)]]
    spread = [row["ratio"] for row in table if math.isfinite(row["ratio"])]
    params = f"r0 {r0:g} (CoM over the stance foot at speed {r0:g}), step_max {lim['step_max']:g}, t_min {lim['t_min']:g}"
    fig, ax = plt.subplots(figsize=(7.6, 4.8), constrained_layout=True)
    cap.plot(ax)
    a1 = (f"A_1 is the segment of length {cap.a1_length:.3g} on the ICP's path" if cap.a1_length > 0 else
          f"A_1 is empty (r0 > d_1 = {cap.radii[1]:.4f})")
    save(fig, "capture-3d-regions", f"Koolen et al.'s N-step capture regions A_2..A_{n_max} and A_∞ of the 3D point-foot "
         f"LIP on the ground, {params}: footholds after which the state is (N−1)-step capturable; "
         f"μ(A_2)/μ(A_∞) = {cap.two_step_ratio:.3f} (the thesis cites about 0.5 from Koolen et al.'s figure, whose "
         f"limits it does not give); {a1}.")
    src = "Koolen et al. (IJRR 2012), 3D point-foot LIP, as cited in Sec. 5.1"
    ratio_basis = ("the thesis' 'about 50%' is read off Koolen et al.'s figure of the regions, not computed: ±0.1 in the "
                   "ratio is what 'about' allows for areas compared by eye")
    claims = [
        claim("capture-3d-two-step-ratio", "5.1", f"μ(A_2)/μ(A_∞) of the 3D point-foot LIP capture regions, {params}",
              "0.5", cap.two_step_ratio, tol=0.1, basis=ratio_basis, source=src,
              explain="computed {ours:.3f} at step_max " + f"{lim['step_max']:g}, t_min {lim['t_min']:g} (the study's "
                      "CAPTURE_LIMITS; the thesis does not state Koolen et al.'s l_max and Δt_s); the ratio depends on "
                      "them: {lo:.3f} to {hi:.3f} over step_max 0.6-1.2, t_min 0.1-0.5 (meta capture_3d.table)",
              values={"lo": min(spread), "hi": max(spread)}),
        claim("capture-3d-two-step-capturable", "5.1", f"the initial state is two-step capturable: A_2 non-empty "
              f"(1 = yes), {params}", 1, float(cap.area(2) > 0), source=src),
        claim("capture-3d-steps-needed", "5.1", f"fewest steps that bring the initial state to a stop, {params}", None,
              float(cap.steps_needed), explain="d_1 = {d1:.4f} < r0 <= d_2 = {d2:.4f}",
              values={"d1": float(cap.radii[1]), "d2": float(cap.radii[2])}, source=src),
        claim("capture-3d-area-2", "5.1", f"area μ(A_2) of the two-step capture region on the ground, {params}", None,
              cap.area(2), explain="exact; counted cells {g:.6f}", values={"g": float(grid.areas[1])}, source=src),
        claim("capture-3d-area-inf", "5.1", f"area μ(A_∞) of the ∞-step capture region on the ground, {params}", None,
              cap.area_inf, explain="exact; π step_max² = {disk:.6f} (all reachable footholds); counted cells {g:.6f}",
              values={"disk": cap.disk_area, "g": grid.area_inf}, source=src),
    ]
    checks = [
        check("capture-3d-methods", f"3D capture region areas A_2..A_{n_max}, A_∞: exact (piecewise closed form) against "
              f"counted cells of side {grid.cell:.1e} with the stance time sampled and the capture recursion simulated "
              "(largest relative difference)", rel, 1e-3),
        check("capture-3d-invariants", "failed invariants of the 3D capture regions (nested areas within the disk, "
              "ratio and flags consistent; count)", len(cap.check()), 0),
    ]
    meta = {"r0": r0, "assumption": f"r0 = x + ẋ/ω with the CoM over the stance foot (x = 0) moving at {r0:g}", **lim,
            "n_max": n_max, "radii": cap.radii.tolist(), "d_inf": cap.d_inf,
            "areas": cap.areas.tolist(), "area_inf": cap.area_inf, "two_step_ratio": cap.two_step_ratio,
            "grid": {"cell": grid.cell, "cells": grid.cells, "areas": grid.areas.tolist(), "area_inf": grid.area_inf,
                     "undecided": grid.undecided, "seconds": grid.seconds}, "table": table}
    return claims, checks, meta


def _constraint_cuts(R: _Runner, save: Callable[[Any, str, str], None]) -> tuple[list[Claim], list[Check]]:
    """Fig. 2.6 computed: C_∞ and C̄_∞^x of the unconstrained IP (target 0.3) and what each of
    Ranger's limits (t_min, p_max, x_max, eq. 6.1) and a speed bound v <= 0.6 cut off, one at a
    time and together."""
    every = _cut_cases()
    cases = every[1:]
    seqs = {label: R.controllable(model, 0.3, resolution=min(R.s.resolution, CUT_RESOLUTION)) for label, model in every}
    area = {k: _extended(q, "x", -1).measure for k, q in seqs.items()}
    length = {k: q.infinity.measure for k, q in seqs.items()}
    fig, ax = plt.subplots(figsize=(6.4, 4.4), constrained_layout=True)
    reg = _extended(seqs["all four"], "x", -1)
    lo, hi = reg.envelope()
    ax.fill_between(reg.v0, lo, hi, where=~np.isnan(lo), color="0.35", alpha=0.6, lw=0, label="all four")
    for (label, q), col in zip(seqs.items(), ["k", "C0", "C1", "C2", "C3", "0.35"]):
        if label == "all four":
            continue
        r = _extended(q, "x", -1)
        elo, ehi = r.envelope()
        ax.plot(r.v0, ehi, "--" if label == "none" else "-", color=col, lw=1.2,
                label=f"{label}: removes {1 - area[label] / area['none']:.0%}" if label != "none" else "none")
        ax.plot(r.v0, elo, "--" if label == "none" else "-", color=col, lw=1.2)
    ax.set_xlabel(IP_LABEL)
    ax.set_ylabel("step size x")
    ax.legend(fontsize=7)
    save(fig, "2.6", "Fig. 2.6 computed: C̄_∞^x of the IP for the target 0.3 without limits (dashed), with each of "
         "Ranger's limits and a speed bound alone (lines), and with all four (shaded); the legend gives the fraction of "
         f"the area each removes (all four: {1 - area['all four'] / area['none']:.0%}).")
    order = sum(max(0.0, area["all four"] - area[k]) + max(0.0, area[k] - area["none"]) for k, _ in cases)
    h = float(np.max(np.diff(seqs["none"].domain.samples)))
    checks = [check("fig2.6-nested", "areas of C̄_∞^x ordered: all four <= each alone <= none (sum of violations)",
                    order, 2 * h * max(float(np.nanmax(_extended(seqs["none"], "x", -1).widths)), 1e-12))]
    claims = [claim(f"cut-{k.split()[0].replace('_', '-')}", "2.5, Fig. 2.6",
                    f"fraction of area(C̄_∞^x) of the unconstrained IP (target 0.3) that {k} removes", None,
                    1 - area[k] / area["none"], explain="μ(C_∞) {full:.4g} -> {cut:.4g}",
                    values={"full": length["none"], "cut": length[k]}) for k, _ in cases]
    return claims, checks


def _slopes(R: _Runner, save: Callable[[Any, str, str], None]) -> tuple[list[Claim], list[Check]]:
    """Sec. 2.6.4: the ground slope as a parameter axis of the IP, with and without Ranger's
    limits: V_∞ and C_∞ of Ranger's nominal speed over the slope, the fatal slopes, and the
    slopes on which the speed can be held (a gait)."""
    values = np.linspace(-0.1, 0.1, 3 if R.s.resolution <= 201 else 9)
    target = ranger_nominal(ranger_model()).v
    runs = {}
    for label, model in (("ranger", ranger_model()), ("unlimited", IP2D())):
        R.progress(f"slope axis: {label}")
        # the unlimited IP's C_n creep towards V_∞ = [0, 1] over many steps: its V_∞ and gaits suffice
        runs[label] = parameter_regions(model, "slope", values, target, n_max=R.s.n_max, resolution=11,
                                        controllable=label == "ranger", executor=R.executor)
        R.self_checks += [f"slope axis {label}: {m}" for m in runs[label].checks]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True, sharey=True)
    for ax, (label, res) in zip(axes, runs.items()):
        res.plot(ax)
        ax.set_title(f"{label}: V_∞ (light)" + (f", C_∞ of {target:.3g} (dark)" if res.controllable else ""))
        ax.set_xlabel(IP_LABEL)
    save(fig, "slope-axis", f"Sec. 2.6.4: the slope (radians, downhill positive) as a parameter axis of the IP; V_∞ and "
         f"C_∞ of the speed {target:.3g} at {len(values)} slopes, with Ranger's limits (left) and V_∞ without (right); dots: "
         "the speed is a gait there.")
    rr, ru = runs["ranger"], runs["unlimited"]
    uphill_fatal = values[rr.fatal & (values < 0)]
    claims = [
        claim("slope-fatal-ranger", "2.6.4", "steepest uphill slope computed on which Ranger's limits leave no gait "
              "(V_∞ = ∅): the mildest fatal one", None, float(uphill_fatal.max()) if len(uphill_fatal) else math.nan,
              explain="fatal slopes {n:.0f} of {k:.0f}", values={"n": float(rr.fatal.sum()), "k": float(len(values))}),
        claim("slope-held-ranger", "2.6.4", f"slopes (of {len(values)}) on which Ranger holds {target:.3g} (a gait)",
              None, float(rr.holds_target.sum())),
        claim("slope-held-unlimited", "2.6.4", f"slopes (of {len(values)}) on which the unlimited IP holds {target:.3g}",
              None, float(ru.holds_target.sum())),
    ]
    zero = int(np.argmin(np.abs(values)))
    level = R.viable(ranger_model())
    checks = [check("slope-zero-is-level", "V_∞ at slope 0 against the level model's V_∞ (largest end difference)",
                    max(abs(a - b) for a, b in zip(rr.viable[zero].bounds, level.infinity.bounds)), 1e-6)]
    return claims, checks


def _target_sweeps(R: _Runner, save: Callable[[Any, str, str], None], c03: RegionSequence, ct: RegionSequence,
                   lip_end: float) -> list[Claim]:
    """Sec. 3.2.3, 4.2.2: C_∞ is the same for every target inside V_∞; Sec. 5.1: two steps are
    (almost) enough for targets up to 0.8, for the IP and the LIP with t_st >= 0.5."""
    targets = _sweep_targets(R.s)
    ip, lt = IP2D(), LIP_T
    ip_seqs = {0.3: c03, **{t: R.controllable(ip, t) for t in targets}}
    lt_seqs = {0.3: ct, **{t: R.controllable(lt, t, state_max=1.5) for t in targets}}
    ip_ratio = {t: two_step_ratio(s) for t, s in sorted(ip_seqs.items())}
    lt_ratio = {t: two_step_ratio(s) for t, s in sorted(lt_seqs.items())}
    ip_spread = max(s.infinity.hausdorff(c03.infinity) for s in ip_seqs.values())
    lt_spread = max(abs(s.infinity.bounds[1] - lip_end) for s in lt_seqs.values())
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    axes[0].plot(list(ip_ratio), list(ip_ratio.values()), "o-", label="IP (unconstrained)")
    axes[0].plot(list(lt_ratio), list(lt_ratio.values()), "s-", label=r"LIP, $t_{st} \geq 0.5$")
    axes[0].set_xlabel("target velocity")
    axes[0].set_ylabel(r"$\mu(C_2)/\mu(C_\infty)$")
    axes[0].set_ylim(0, 1.05)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Sec. 5.1: two steps against the target")
    for y, (t, s) in enumerate(sorted(ip_seqs.items())):
        for lo, hi in s.infinity.intervals:
            axes[1].plot([lo, hi], [y, y], "-", lw=5, color="C0")
        axes[1].plot([t], [y], "k|", ms=12)
    axes[1].set_yticks(range(len(ip_seqs)), [f"target {t:g}" for t in sorted(ip_seqs)])
    axes[1].set_xlabel(IP_LABEL)
    axes[1].set_title(r"IP: $C_\infty$ for each target (the mark: the target)")
    save(fig, "5.1-targets", "two-step controllability and C_∞ against the target speed (IP and LIP with t_st >= 0.5)")
    h = _sample_spacing(c03)
    below = [t for t in ip_ratio if t <= 0.8]
    return [
        claim("sweep-cinf-ip", "3.2.3", "C_∞ is the same for every target inside V_∞ (IP): largest Hausdorff distance "
              "between the C_∞ of the targets " + ", ".join(f"{t:g}" for t in sorted(ip_seqs)), 0, ip_spread,
              tol=2 * h, basis="two state samples"),
        claim("sweep-cinf-lip", "4.2.4", "the same for the LIP with t_st >= 0.5: largest distance between the limits "
              "of the C_∞ ends", 0, lt_spread, tol=5e-3, basis="the extrapolated limit's accuracy (lipt-bound-closed-form)"),
        claim("sweep-two-step-ip", "5.1", "two steps are almost everything for targets <= 0.8 (IP): the smallest "
              "μ(C_2)/μ(C_∞) over the targets (the thesis gives a share only for the target 0.3, ip-c2-max, and "
              "'most target speeds' without a number)", None, min(ip_ratio[t] for t in below),
              explain="ratios " + ", ".join(f"{t:g}: {{r{k}:.3f}}" for k, t in enumerate(below)),
              values={f"r{k}": ip_ratio[t] for k, t in enumerate(below)}),
        claim("sweep-two-step-lip", "5.1", "the same for the LIP with t_st >= 0.5: the smallest μ(C_2)/μ(C_∞) over the targets",
              "0.65", min(lt_ratio[t] for t in lt_ratio if t <= 0.8), comparison="at_least", tol=0, basis="a lower bound",
              explain="ratios " + ", ".join(f"{t:g}: {{r{k}:.3f}}" for k, t in enumerate(lt_ratio)),
              values={f"r{k}": r for k, r in enumerate(lt_ratio.values())}),
    ]


ACTIVE_TOL = 1e-6
"""A constraint row |g| <= this at a boundary witness counts as active (the NLP's tolerance)."""

STONES_TERRAIN = "0:0.6,0.9:1.4,1.8:inf"
"""The stepping-stone study's terrain: two stones and the far side (stone 2) beyond two gaps."""


def _stones(R: _Runner, save: Callable[[Any, str, str], None], flat: RegionSequence) -> tuple[list[Claim], list[Check]]:
    """Sec. 2.5.1 iii, 2.5.2 iv: crossing a terrain of stepping stones with Ranger's limits
    (steps <= 0.9) to its nominal speed, C_n in the (s, v) plane by the boundary NLPs per stone
    sequence, cross-checked by the grid engine; ``flat`` is Ranger's flat-ground C_n of the same
    target (Fig. 6.2)."""
    model, terrain = ranger_model(), Terrain.parse(STONES_TERRAIN)
    target = ranger_nominal(model).v
    n_max = 3
    slices = 11 if R.s.resolution <= 201 else 41
    R.progress("stepping stones")
    speeds = (np.arange(slices) + 0.5) / slices
    res = stepping_stones(model, terrain, 2, target, n_max=n_max, speeds=speeds)
    R.self_checks += [f"stepping stones: {m}" for m in res.check()]
    fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
    res.plot(ax)
    save(fig, "stepping-stones", f"Stepping stones (Sec. 2.5.1 iii, 2.5.2 iv): Ranger's IP (steps <= 0.9) crossing the "
         f"terrain {STONES_TERRAIN} (stones black, gaps grey, the goal stone 2 red) to its nominal speed {target:.3g}; "
         f"the colour is the fewest steps, from the boundary NLPs on {slices} speed slices (witnesses replayed).")
    first = terrain.stones[0]
    inf_set = flat.infinity
    in_flat = np.array([bool(inf_set.contains(v)) for v in speeds])
    cross = np.array([not res.region(n_max, j).intersection(IntervalSet([first])).is_empty for j in range(slices)])
    share = float((cross & in_flat).sum() / max(1, in_flat.sum()))
    a: dict[str, float] = dict(res.agreement) if res.agreement is not None else {"grid_only": math.nan, "agree": 0, "nlp_only": 0}
    def same_area(n: int) -> str | None:     # C_n = C_{n-1}: one area, the later n a reference to the first
        k = n
        while k > 1 and res.area(k - 1) == res.area(n):
            k -= 1
        return f"stones-area-c{k}" if k < n else None

    claims = [claim(f"stones-area-c{n}", "2.5.1 iii", f"μ(C_{n}) of crossing {STONES_TERRAIN} in the (s, v) plane "
                    f"(Ranger, speed {target:.3g} on the far stone; s in [{res.s_range[0]:g}, {res.s_range[1]:g}])",
                    None, res.area(n), same_as=same_area(n)) for n in range(1, n_max + 1)]
    claims.append(claim("stones-cross-share", "2.5.2 iv", f"share of the flat C_∞ speed slices from which some foot "
                        f"position on the first stone crosses within {n_max} steps", None, share,
                        explain="{k:.0f} of {m:.0f} slices", values={"k": float((cross & in_flat).sum()),
                                                                     "m": float(in_flat.sum())}))
    checks = [check("stones-engines-agree", "stepping stones: grid states the NLP sets miss away from the boundaries "
                    f"(of {a['agree'] + a['nlp_only'] + a['grid_only']} compared)", a["grid_only"], 0),
              check("stones-solver-failures", "stepping stones: NLP solves without a verified solution (not proven "
                    "infeasible)", len(res.solver_failures), 0),
              check("stones-interior-witnesses", "stepping stones: interior points of the per-sequence NLP intervals "
                    f"without a replayed witness of their own (of {res.log.get('interior_checked', 0)} checked)",
                    len(res.log.get("interior_unverified", [])), 0)]
    return claims, checks


def run(out_dir: str | Path, settings: RegionsStudySettings | None = None,
        progress: Callable[[str], None] = lambda s: None, executor: Executor | None = None) -> StudyOutput:
    """The study's figures (into ``out_dir``), claims and checks.  ``executor``: where its region
    sequences and parameter sweeps are computed (e.g. a process pool; serial by default; the
    results are the same)."""
    s = settings or RegionsStudySettings()
    out = Path(out_dir)
    R = _Runner(s, progress, executor)
    R.plan(_plan(s))
    figs = Figures(out)
    save = figs.save
    claims, checks, c03 = _chapter3(R, save)
    claims += _appendix_c4(R, save)
    lip_claims, lip_checks, ct, lip_end = _chapter4(R, save)
    claims += lip_claims
    checks += lip_checks
    ranger_claims, ranger_checks, cr = _ranger(R, save)
    claims += ranger_claims
    checks += ranger_checks
    claims += _target_sweeps(R, save, c03, ct, lip_end)
    cut_claims, cut_checks = _constraint_cuts(R, save)
    claims += cut_claims
    checks += cut_checks
    slope_claims, slope_checks = _slopes(R, save)
    claims += slope_claims
    checks += slope_checks
    capture_claims, capture_checks, capture_meta = _capture(R, save)
    claims += capture_claims
    checks += capture_checks
    stone_claims, stone_checks = _stones(R, save, cr)
    claims += stone_claims
    checks += stone_checks
    arrays = {"v0": c03.domain.samples, "ip_cinf_x_top": _extended(c03, "x", -1).bands[:, 0, 1],
              "ip_cinf_p_top": _extended(c03, "p", -1).bands[:, 0, 1], "ranger_cinf_x_lo": _extended(cr, "x", -1).envelope()[0],
              "ranger_cinf_x_hi": _extended(cr, "x", -1).envelope()[1]}
    checks.append(check("region-self-checks", "failed invariants and grid-probe disagreements of the region "
                        "sequences (count; each listed in the study's meta)", len(R.self_checks), 0))
    solver = R.totals()
    meta = {"settings": dataclasses.asdict(s), "solver": solver, "self_checks": R.self_checks[:50],
            "capture_3d": capture_meta, "unplanned_sequences": R.unplanned}
    summary = (f"{len(claims)} claims from {R.models()} models; {solver['nlp_solves']} NLP solves, "
               f"{solver['failures']} failures")
    return StudyOutput("regions", "Chapters 3-5, Sec. 6.1, App. C", summary, figs, claims, arrays, meta, checks)
