"""Synthesis by optimisation: the trade-off between robustness margin and convergence of the
step-size controller, by the ε-constraint method (the thesis picks by hand; we optimise).

For the two-slope absolute-value family x = x* + α_L (v* - v0)_+ + α_R (v0 - v*)_+, the step
size at each sampled velocity is linear in (α_L, α_R).  At each velocity the step sizes with
best relative error ν_x <= ε form an interval (read off the exact ν_x map), and the margin to the
lower and upper boundary of C̄_∞^x is linearised by the boundary's local slope.  So

    maximise m  subject to  ν-interval(ε) and margin constraints at every sample,  α >= 0

is a linear program (cvxpy + Clarabel).  The linearised margin does not see the corner of 3.15b
where the boundary turns, so each LP solution is then refined on the *exact* margin, the
Euclidean distance to the boundary curves (:func:`refine_exact_margin`): the distance to each
boundary segment is convex in the step size, so its tangent at the current controller is a
global under-estimate, and the LP over those tangent cuts (within a trust region that keeps the
segments left out from becoming nearest) raises the exact margin at every iteration, until the
cut margin and the exact one agree to ``margin_tol``.  Sweeping ε traces the front; every front
point is then evaluated exactly (the margin it optimised, ν_x, recovery TCOT, noise thresholds,
guaranteed tolerances) like the thesis controller, and dominated points are dropped.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, cast

import cvxpy as cp
import numpy as np

from ..errors import GaitsynthError
from ..regions.grid import GridSettings
from ..regions.robust import LimitSettings, robustness_limit
from ..results import Result
from .controllers import AbsValueStepSize, Controller
from .design import DesignContext, controller_metrics, thesis_controller
from .guaranteed import GuaranteeSettings, guaranteed_tolerance
from .objectives import relative_error, signed_distance
from .robustness import simulated_thresholds, simulated_thresholds_of
from .simulate import simulate

__all__ = ["ParetoSettings", "ControllerEvaluation", "ParetoPoint", "ParetoFront", "nu_intervals",
           "max_margin_controller", "refine_exact_margin", "pareto_front", "evaluate_controller", "optimal_controller", "parse_weights", "select"]

THRESHOLD_TOL = 5e-4
"""Bisection tolerance of the controllers' noise thresholds M_v, M_x, M_p in the evaluations."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParetoSettings:
    """Design range of velocities, samples, the ε values swept, and the evaluation effort
    (``guarantee`` / ``limit`` None and ``thresholds`` False leave those numbers out)."""

    v_range: tuple[float, float] = (0.02, 0.8)
    samples: int = 121
    x_points: int = 301
    eps: tuple[float, ...] = tuple(np.round(np.linspace(0.6, 0.96, 19), 3))
    steps: int = 2000
    seeds: int = 1
    recovery_from: tuple[float, ...] = (0.05, 0.1, 0.3, 0.5)
    margin_tol: float = 1e-4
    guarantee: GuaranteeSettings | None = GuaranteeSettings(cells=2000, tol=2e-4)
    limit: LimitSettings | None = LimitSettings(engine="grid", grid=GridSettings(state_points=301, control_points=(91, 61)),
                                                tol=5e-4, sweep=0)
    thresholds: bool = True
    """Simulate M_v, M_x, M_p of every point (False: NaN; the front and :func:`select` need only
    the margin, ν and TCOT)."""

    def __post_init__(self) -> None:
        if not self.v_range[0] < self.v_range[1]:
            raise GaitsynthError("v_range must be increasing")
        if self.samples < 5 or self.x_points < 5:
            raise GaitsynthError("samples and x_points must be >= 5")
        if not self.eps or any(e <= 0 for e in self.eps):
            raise GaitsynthError("eps must be positive convergence bounds")
        if self.steps < 1 or self.seeds < 1:
            raise GaitsynthError("steps and seeds must be >= 1")
        if not (0 < self.margin_tol < 0.1):
            raise GaitsynthError(f"margin_tol must be in (0, 0.1), got {self.margin_tol!r}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ControllerEvaluation(Result):
    """The numbers every controller of a trade-off study is judged by (over the design range):
    worst-case margin to C̄_∞^x, worst-case ν with the controller's own push-off (``nu_failures``
    samples where that step fails are left out of it), the mean 10-step recovery TCOT, the nominal
    TCOT, basin and invariant fractions, the push-off margin, and M_v, M_x, M_p."""

    margin_min: float
    nu_max: float
    nu_failures: int
    tcot: float
    tcot_nominal: float
    basin_fraction: float
    invariant_fraction: float
    push_margin_min: float
    M_v: float
    M_x: float
    M_p: float
    guaranteed_v: float = float("nan")
    guaranteed_x: float = float("nan")
    guaranteed_p: float = float("nan")
    """Guaranteed tolerances (closed-loop robust invariant set, :mod:`~gaitsynth.synthesis.guaranteed`;
    NaN: not computed, or the loop does not hold the nominal gait without noise)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParetoPoint(Result):
    """One optimised controller (``eps``: its ν bound; None: margin only, or the thesis
    controller), the LP's linearised margin, and its evaluation."""

    eps: float | None
    controller: Controller
    lp_margin: float | None
    evaluation: ControllerEvaluation

    def to_json(self) -> dict[str, Any]:
        return {"eps": self.eps, "params": self.controller.to_json()["params"],
                "lp_margin": self.lp_margin, **self.evaluation.record()}


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParetoFront(Result):
    """Every LP controller (``points``), which of them are non-dominated (``front``), the thesis
    controller evaluated alike, which points are at least as good as it (margin, ν, nominal
    TCOT), the design range of velocities and the settings."""

    points: tuple[ParetoPoint, ...]
    front_indices: tuple[int, ...]
    thesis: ParetoPoint
    better_indices: tuple[int, ...]
    design_range: tuple[float, float]
    settings: ParetoSettings
    limit: dict[str, float] | None = None
    """M* of each noise kind (the robustness limit no controller of the model beats)."""
    limit_nominal: dict[str, float | None] | None = None
    """The largest noise of each kind whose kernel still holds the nominal gait."""

    @property
    def front(self) -> list[ParetoPoint]:
        return [self.points[i] for i in self.front_indices]

    @property
    def at_least_as_good_as_thesis(self) -> list[ParetoPoint]:
        return [self.points[i] for i in self.better_indices]

    def document(self) -> dict[str, Any]:
        """The JSON document of ``gaitsynth pareto``."""
        thesis = self.thesis.to_json()
        thesis.pop("eps")
        thesis.pop("lp_margin")
        def rated(doc: dict[str, Any]) -> dict[str, Any]:   # M/M*: the fourth axis of the front
            for k in "vxp":
                top = (self.limit or {}).get(k)
                doc[f"ratio_{k}"] = doc[f"guaranteed_{k}"] / top if top and np.isfinite(top) and top > 0 else None
            return doc
        return {"front": [rated(q.to_json()) for q in self.front], "all": [rated(q.to_json()) for q in self.points],
                "thesis": rated(thesis),
                "at_least_as_good_as_thesis": [rated(q.to_json()) for q in self.at_least_as_good_as_thesis],
                "design_range": list(self.design_range), "settings": dataclasses.asdict(self.settings),
                "limit": self.limit, "limit_nominal": self.limit_nominal}

    def plot(self, ax: Any = None) -> Any:
        """The points in the (worst-case ν, recovery TCOT) plane coloured by the guaranteed
        M_v/M*_v (by the simulated M_v without a limit), the front ringed and the thesis
        controller starred; returns the Axes."""
        from ..regions.plotting import axes_or_new
        ax = axes_or_new(ax)
        ev = [q.evaluation for q in self.points]
        on = np.isin(np.arange(len(ev)), self.front_indices)
        top = (self.limit or {}).get("v")
        colour = [e.guaranteed_v / top for e in ev] if top else [e.M_v for e in ev]
        sc = ax.scatter([e.nu_max for e in ev], [e.tcot for e in ev], c=colour, cmap="viridis",
                        s=np.where(on, 45, 15), edgecolors=np.where(on, "k", "none"))
        ax.figure.colorbar(sc, ax=ax, label="guaranteed $M_v / M^*_v$" if top else "$M_v$")
        t = self.thesis.evaluation
        ax.plot([t.nu_max], [t.tcot], "r*", ms=14, label="thesis controller")
        ax.set_xlabel(r"worst-case relative error $\nu$ (6.5) over the design range")
        ax.set_ylabel("mean 10-step recovery TCOT")
        ax.legend(fontsize=8)
        return ax


def _design_samples(ctx: DesignContext, s: ParetoSettings) -> np.ndarray:
    lo, hi = ctx.c_inf.bounds
    v = np.linspace(max(lo, s.v_range[0]), min(hi, s.v_range[1]), s.samples)
    return v[np.abs(v - ctx.gait.v) > 1e-3]


def nu_intervals(ctx: DesignContext, v: np.ndarray, s: ParetoSettings, push: Any
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The relative error ν (6.5) the controller actually has, with its push-off ``push``,
    on (v, x) samples inside C̄_∞^x: the x grid (len(v), x_points) and ν on it (NaN where the
    step with that push-off fails)."""
    region = ctx.step_region
    xlo = np.interp(v, region.v0, region.envelope()[0])
    xhi = np.interp(v, region.v0, region.envelope()[1])
    t = np.linspace(0, 1, s.x_points)
    X = xlo[:, None] + (xhi - xlo)[:, None] * t
    V = np.repeat(v[:, None], s.x_points, 1)
    nu = relative_error(ctx.model, ctx.gait, V, X, np.repeat(push(v)[:, None], s.x_points, 1))
    return X, nu


def _interval_at(X: np.ndarray, nu: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the run of step sizes around the best one with ν_x <= ε (NaN if none)."""
    lo, hi = np.full(len(X), np.nan), np.full(len(X), np.nan)
    for i in range(len(X)):
        ok = np.isfinite(nu[i]) & (np.nan_to_num(nu[i], nan=np.inf) <= eps)
        if not ok.any():
            continue
        k = int(np.nanargmin(np.nan_to_num(nu[i], nan=np.inf)))
        a = b = k
        while a > 0 and ok[a - 1]:
            a -= 1
        while b < len(ok) - 1 and ok[b + 1]:
            b += 1
        lo[i], hi[i] = X[i, a], X[i, b]
    return lo, hi


def max_margin_controller(ctx: DesignContext, v: np.ndarray, X: np.ndarray, nu: np.ndarray,
                          eps: float | None, push: Any, margin_tol: float = 1e-4) -> tuple[Controller, float] | None:
    """The controller of largest exact worst-case margin with ν <= ε at every sample (None:
    infeasible): the linearised-margin LP gives the start, :func:`refine_exact_margin` the
    exact optimum.  Without ε the step sizes are still kept where the push-off works (ν
    finite).  Returns the controller and its cut margin (the exact one to ``margin_tol``)."""
    g = ctx.gait
    region = ctx.step_region
    lo_env, hi_env = region.envelope()
    xlo, xhi = np.interp(v, region.v0, lo_env), np.interp(v, region.v0, hi_env)
    wlo = np.sqrt(1 + np.gradient(xlo, v) ** 2)
    whi = np.sqrt(1 + np.gradient(xhi, v) ** 2)
    a, b = np.maximum(g.v - v, 0), np.maximum(v - g.v, 0)
    aL, aR, m = cp.Variable(nonneg=True), cp.Variable(nonneg=True), cp.Variable()
    x = g.x + aL * a + aR * b
    cons = [m * wlo <= x - xlo, m * whi <= xhi - x]
    nlo, nhi = _interval_at(X, nu, np.inf if eps is None else eps)
    if np.isnan(nlo).any():
        return None
    cons += [x >= nlo, x <= nhi]
    prob = cp.Problem(cp.Maximize(m), cons)
    prob.solve(solver=cp.CLARABEL)
    if prob.status not in ("optimal", "optimal_inaccurate"):
        return None
    step = AbsValueStepSize(v_star=g.v, x_star=g.x, alpha_left=float(cast(np.ndarray, aL.value)),
                            alpha_right=float(cast(np.ndarray, aR.value)))
    ctl, margin, _ = refine_exact_margin(ctx, v, Controller(step, push), np.maximum(nlo, xlo), np.minimum(nhi, xhi),
                                         tol=margin_tol)
    return ctl, margin


def _curve_segments(region: Any) -> tuple[np.ndarray, np.ndarray]:
    """The segments of the lower and upper boundary curves of C̄_∞^x (the margin's boundary)."""
    lo, hi = region.envelope()
    ok = ~np.isnan(lo)
    curves = [np.c_[region.v0[ok], lo[ok]], np.c_[region.v0[ok], hi[ok]]]
    return np.concatenate([c[:-1] for c in curves]), np.concatenate([c[1:] for c in curves])


def _segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of each point to each segment and its derivative in the point's second coordinate."""
    ab = b - a
    t = np.clip(((points[:, None, :] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0, 1)
    diff = points[:, None, :] - (a + t[..., None] * ab)
    d = np.sqrt((diff ** 2).sum(-1))
    return d, diff[..., 1] / np.maximum(d, 1e-300)


def refine_exact_margin(ctx: DesignContext, v: np.ndarray, ctl: Controller, x_lo: np.ndarray, x_hi: np.ndarray,
                        *, tol: float = 1e-4, trust: float = 0.02, max_iter: int = 200
                        ) -> tuple[Controller, float, int]:
    """Raise the exact worst-case margin of a two-slope controller by sequential tangent-cut
    LPs (module docstring), with its step sizes kept in [x_lo, x_hi] at the samples ``v``.

    Returns the refined controller, its cut (linearised) margin, which the exact margin at it
    meets to ``tol``, and the number of LPs solved.
    """
    g = ctx.gait
    a_seg, b_seg = _curve_segments(ctx.step_region)
    wa, wb = np.maximum(g.v - v, 0), np.maximum(v - g.v, 0)
    theta = np.array([ctl.step.alpha_left, ctl.step.alpha_right], float)

    def at(th: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xk = g.x + th[0] * wa + th[1] * wb
        d, dx = _segment_distances(np.c_[v, xk], a_seg, b_seg)
        return xk, d, dx

    xk, d, dx = at(theta)
    exact = lp = float(d.min())
    solved = 0
    while solved < max_iter:
        solved += 1
        # per sample, the segments that can become nearest within the trust region
        rows, cols = np.nonzero(d <= d.min(axis=1, keepdims=True) + 2 * trust)
        aL, aR, m = cp.Variable(nonneg=True), cp.Variable(nonneg=True), cp.Variable()
        x = g.x + aL * wa + aR * wb
        cut = d[rows, cols] + cp.multiply(dx[rows, cols], (x - xk)[rows])
        prob = cp.Problem(cp.Maximize(m), [m <= cut, cp.abs(x - xk) <= trust, x >= x_lo, x <= x_hi])
        prob.solve(solver=cp.CLARABEL)
        if prob.status not in ("optimal", "optimal_inaccurate"):
            break
        new_lp = float(cast(np.ndarray, m.value))
        if new_lp < exact - tol:            # no ascent (solver inaccuracy): keep the current controller
            break
        new_theta = np.maximum([float(cast(np.ndarray, aL.value)), float(cast(np.ndarray, aR.value))], 0.0)
        xk, d, dx = at(new_theta)
        new_exact = float(d.min())
        done = new_lp - exact <= tol and abs(new_exact - new_lp) <= tol
        theta, lp, exact = new_theta, new_lp, new_exact
        if done:
            break
    step = dataclasses.replace(ctl.step, alpha_left=float(theta[0]), alpha_right=float(theta[1]))
    return Controller(step, ctl.push), lp, solved


def evaluate_controller(ctx: DesignContext, ctl: Controller, s: ParetoSettings,
                        thresholds: dict[str, float] | None = None) -> ControllerEvaluation:
    """The same numbers for every controller: worst margin and worst ν over the design range
    (exact), the mean 10-step TCOT of noise-free recoveries, and M_v, M_x, M_p (NaN unless
    ``s.thresholds``; ``thresholds``: those already found, e.g. by
    :func:`~gaitsynth.synthesis.robustness.simulated_thresholds_of` for several controllers at
    once) and the guaranteed tolerances (with ``s.guarantee``)."""
    v = _design_samples(ctx, s)
    x, p = ctl(v)
    margin = signed_distance(np.c_[v, x], ctx.step_region)
    nu = relative_error(ctx.model, ctx.gait, v, x, p)
    rec = simulate(ctx.model, ctl, ctx.gait, steps=10, v_init=np.array(s.recovery_from), perturb_first=False)
    cm = controller_metrics(ctx, ctl, samples=41)
    if not s.thresholds:
        found: dict[str, float] = {}
    elif thresholds is not None:
        found = thresholds
    else:
        found = simulated_thresholds(ctx, ctl, steps=s.steps, seeds=s.seeds, tol=THRESHOLD_TOL)
    levels = {f"M_{kind}": found.get(kind, float("nan")) for kind in "vxp"}
    if s.guarantee is not None:
        for kind in "vxp":
            try:
                levels[f"guaranteed_{kind}"] = guaranteed_tolerance(ctx.model, ctl, kind, ctx.gait.v,
                                                                    settings=s.guarantee).m
            except GaitsynthError:   # the closed loop loses the nominal gait without noise
                levels[f"guaranteed_{kind}"] = float("nan")
    return ControllerEvaluation(
        margin_min=float(np.min(margin)), nu_max=float(np.nanmax(nu)) if np.isfinite(nu).any() else float("nan"),
        nu_failures=int(np.isnan(nu).sum()),
        tcot=float(np.mean(rec.tcot)) if not rec.failed.any() else float("nan"),
        tcot_nominal=cm.tcot_nominal, basin_fraction=cm.basin_fraction,
        invariant_fraction=cm.invariant_fraction, push_margin_min=cm.push_margin_min, **levels)


def _dominated(a: ControllerEvaluation, b: ControllerEvaluation) -> bool:
    """b dominates a (margin up, ν down, TCOT down; at least one strictly)."""
    ge = b.margin_min >= a.margin_min and b.nu_max <= a.nu_max and b.tcot <= a.tcot
    gt = b.margin_min > a.margin_min or b.nu_max < a.nu_max or b.tcot < a.tcot
    return ge and gt


def pareto_front(ctx: DesignContext, s: ParetoSettings | None = None,
                 progress: Callable[[str], None] = lambda _: None) -> ParetoFront:
    """The trade-off between robustness margin, convergence ν and TCOT of two-slope step-size
    controllers (with the thesis push-off curve 6.12-6.13), by the ε-constraint method.

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions (:func:`design_context`).
    s : ParetoSettings, optional
        Design range, samples, the ε values and the evaluation effort.
    progress : callable, optional
        Called with a line per LP and evaluation.

    Returns
    -------
    ParetoFront
        Every LP controller evaluated exactly, the non-dominated ones, and the thesis controller
        evaluated the same way.
    """
    s = s or ParetoSettings()
    v = _design_samples(ctx, s)
    push = thesis_controller(ctx).push            # the push-off curve 6.12 with its tuning 6.13
    progress("ν map")
    X, nu = nu_intervals(ctx, v, s, push)
    found: list[tuple[float | None, Controller, float]] = []
    for eps in (*s.eps, None):
        progress(f"LP ε = {eps}")
        sol = max_margin_controller(ctx, v, X, nu, eps, push, s.margin_tol)
        if sol is None:
            continue
        ctl, lp_m = sol
        if any(np.allclose([q.step.alpha_left, q.step.alpha_right],
                           [ctl.step.alpha_left, ctl.step.alpha_right], atol=1e-6) for _, q, _ in found):
            continue
        found.append((eps, ctl, lp_m))
    thesis = thesis_controller(ctx)
    controllers = [ctl for _, ctl, _ in found] + [thesis]
    levels: list[dict[str, float] | None] = [None] * len(controllers)
    if s.thresholds:     # every controller's noise thresholds in one bisection (the values each gets alone)
        progress(f"noise thresholds of {len(controllers)} controllers")
        levels = list(simulated_thresholds_of(ctx, controllers, steps=s.steps, seeds=s.seeds, tol=THRESHOLD_TOL))
    points: list[ParetoPoint] = []
    for (eps, ctl, lp_m), lv in zip(found, levels):
        progress(f"evaluate ε = {eps}")
        points.append(ParetoPoint(eps=eps, controller=ctl, lp_margin=lp_m,
                                  evaluation=evaluate_controller(ctx, ctl, s, lv)))
    front = tuple(i for i, q in enumerate(points)
                  if not any(_dominated(q.evaluation, r.evaluation) for r in points if r is not q))
    progress("evaluate the thesis controller")
    tm = evaluate_controller(ctx, thesis, s, levels[-1])
    better = tuple(i for i, q in enumerate(points)
                   if q.evaluation.margin_min >= tm.margin_min and q.evaluation.nu_max <= tm.nu_max
                   and q.evaluation.tcot_nominal <= tm.tcot_nominal + 1e-12)
    limit = limit_nominal = None
    if s.limit is not None:
        limit, limit_nominal = {}, {}
        for kind in "vxp":
            progress(f"robustness limit M*_{kind}")
            lim = robustness_limit(ctx.model, kind, nominal=ctx.gait.v, settings=s.limit)
            limit[kind], limit_nominal[kind] = lim.M_star, lim.M_star_nominal
    return ParetoFront(points=tuple(points), front_indices=front,
                       thesis=ParetoPoint(eps=None, controller=thesis, lp_margin=None, evaluation=tm),
                       better_indices=better, design_range=(float(v[0]), float(v[-1])), settings=s,
                       limit=limit, limit_nominal=limit_nominal)


def parse_weights(text: str | None) -> tuple[float, float, float]:
    """``"w_margin,w_nu,w_tcot"`` (non-negative, not all zero) -> weights; default 1,1,1."""
    if text is None:
        return (1.0, 1.0, 1.0)
    try:
        w = tuple(float(t) for t in text.split(","))
    except ValueError:
        raise GaitsynthError(f"--weights must be three numbers w_margin,w_nu,w_tcot; got {text!r}") from None
    if len(w) != 3 or any(not np.isfinite(x) or x < 0 for x in w) or sum(w) == 0:
        raise GaitsynthError(f"--weights must be three numbers >= 0, not all zero (w_margin,w_nu,w_tcot); got {text!r}")
    return w


def optimal_controller(ctx: DesignContext, weights: tuple[float, float, float] = (1.0, 1.0, 1.0),
                       s: ParetoSettings | None = None,
                       progress: Callable[[str], None] = lambda _: None) -> ParetoPoint:
    """The front point :func:`select` picks with ``weights``, from a front evaluated only in what
    the choice depends on: the margin, ν and TCOT (no thresholds, guaranteed tolerances or
    robustness limits, which make up nearly all the time of :func:`pareto_front`).

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions.
    weights : tuple of float
        Weights of margin, ν and TCOT (:func:`parse_weights`).
    s : ParetoSettings, optional
        Design range, samples and ε values (its evaluation effort is not used).
    progress : callable, optional
        Called with a line per LP and evaluation.

    Returns
    -------
    ParetoPoint
        The chosen point; its M_v, M_x, M_p and guaranteed tolerances are NaN.
    """
    quick = dataclasses.replace(s or ParetoSettings(), thresholds=False, guarantee=None, limit=None)
    return select(pareto_front(ctx, quick, progress), weights)


def select(front: ParetoFront, weights: tuple[float, float, float]) -> ParetoPoint:
    """The front point with the best weighted score: margin up, ν and TCOT down, each
    normalised to [0, 1] over the front."""
    pts = front.front
    if not pts:
        raise GaitsynthError("the front is empty")
    m = np.array([[q.evaluation.margin_min, -q.evaluation.nu_max, -q.evaluation.tcot] for q in pts])
    span = np.ptp(m, axis=0)
    z = (m - m.min(0)) / np.where(span > 0, span, 1)
    return pts[int(np.argmax(z @ np.asarray(weights)))]
