"""Synthesis by optimisation: the trade-off between robustness margin and convergence of the
step-size controller, by the ε-constraint method (the thesis picks by hand; we optimise).

For the two-slope absolute-value family x = x* + α_L (v* - v0)_+ + α_R (v0 - v*)_+, the step
size at each sampled velocity is linear in (α_L, α_R).  At each velocity the step sizes with
best relative error ν_x <= ε form an interval (read off the exact ν_x map), and the margin to the
lower and upper boundary of C̄_∞^x is linearised by the boundary's local slope.  So

    maximise m  subject to  ν-interval(ε) and margin constraints at every sample,  α >= 0

is a linear program (cvxpy + Clarabel).  Sweeping ε traces the front; every front point is then
evaluated exactly (Euclidean margin to the computed boundary, ν_x, recovery TCOT, noise
thresholds) like the thesis controller, and dominated points are dropped.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import cvxpy as cp
import numpy as np

from .controllers import AbsValueStepSize, Controller
from .design import DesignContext, controller_metrics, thesis_controller
from .objectives import relative_error, signed_distance
from .simulate import simulate, threshold

__all__ = ["ParetoSettings", "ParetoPoint", "nu_intervals", "max_margin_controller",
           "pareto_front", "evaluate_controller"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParetoSettings:
    """Design range of velocities, samples, the ε values swept, and the evaluation effort."""

    v_range: tuple[float, float] = (0.02, 0.8)
    samples: int = 121
    x_points: int = 301
    eps: tuple[float, ...] = tuple(np.round(np.linspace(0.6, 0.96, 19), 3))
    steps: int = 2000
    seeds: int = 1
    recovery_from: tuple[float, ...] = (0.05, 0.1, 0.3, 0.5)

    def __post_init__(self) -> None:
        if not self.v_range[0] < self.v_range[1]:
            raise ValueError("v_range must be increasing")
        if self.samples < 5 or self.x_points < 5:
            raise ValueError("samples and x_points must be >= 5")
        if not self.eps or any(e <= 0 for e in self.eps):
            raise ValueError("eps must be positive convergence bounds")
        if self.steps < 1 or self.seeds < 1:
            raise ValueError("steps and seeds must be >= 1")


@dataclasses.dataclass(frozen=True)
class ParetoPoint:
    eps: float | None
    controller: Controller
    lp_margin: float
    metrics: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        return {"eps": self.eps, "params": self.controller.to_json()["params"],
                "lp_margin": self.lp_margin, **self.metrics}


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
                          eps: float | None, push: Any) -> tuple[Controller, float] | None:
    """The LP: largest linearised margin with ν <= ε at every sample (None: infeasible).
    Without ε the step sizes are still kept where the push-off works (ν finite)."""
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
    step = AbsValueStepSize(v_star=g.v, x_star=g.x, alpha_left=float(aL.value), alpha_right=float(aR.value))
    return Controller(step, push), float(m.value)


def evaluate_controller(ctx: DesignContext, ctl: Controller, s: ParetoSettings) -> dict[str, Any]:
    """The same numbers for every controller: worst margin and worst ν_x over the design range
    (exact), the mean 10-step TCOT of noise-free recoveries, and M_v, M_x, M_p."""
    v = _design_samples(ctx, s)
    x, p = ctl(v)
    margin = signed_distance(np.c_[v, x], ctx.step_region)
    nu = relative_error(ctx.model, ctx.gait, v, x, p)
    rec = simulate(ctx.model, ctl, ctx.gait, steps=10, v_init=np.array(s.recovery_from), perturb_first=False)
    cm = controller_metrics(ctx, ctl, samples=41)
    out = {"margin_min": float(np.min(margin)), "nu_max": float(np.nanmax(nu)) if np.isfinite(nu).any() else float("nan"),
           "nu_failures": int(np.isnan(nu).sum()),
           "tcot": float(np.mean(rec.tcot)) if not rec.failed.any() else float("nan"),
           **{k: cm[k] for k in ("tcot_nominal", "basin_fraction", "invariant_fraction", "push_margin_min")}}
    for kind, hi in (("v", 0.3), ("x", 0.3), ("p", 0.2)):
        def survive(mm: np.ndarray, kind: str = kind) -> np.ndarray:
            ok = np.ones(mm.shape, bool)
            for seed in range(s.seeds):
                ok &= ~simulate(ctx.model, ctl, ctx.gait, steps=s.steps, seed=seed, **{f"m_{kind}": mm}).failed
            return ok
        out[f"M_{kind}"] = float(threshold(survive, 0.0, hi, tol=5e-4))
    return out


def _dominated(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """b dominates a (margin up, ν down, TCOT down; at least one strictly)."""
    ge = b["margin_min"] >= a["margin_min"] and b["nu_max"] <= a["nu_max"] and b["tcot"] <= a["tcot"]
    gt = b["margin_min"] > a["margin_min"] or b["nu_max"] < a["nu_max"] or b["tcot"] < a["tcot"]
    return ge and gt


def pareto_front(ctx: DesignContext, s: ParetoSettings | None = None,
                 progress: Callable[[str], None] = lambda _: None) -> dict[str, Any]:
    """Sweep ε, solve the LPs, evaluate, keep the non-dominated points; evaluate the thesis
    controller the same way."""
    s = s or ParetoSettings()
    v = _design_samples(ctx, s)
    push = thesis_controller(ctx).push            # the push-off curve 6.12 with its tuning 6.13
    progress("ν map")
    X, nu = nu_intervals(ctx, v, s, push)
    points: list[ParetoPoint] = []
    for eps in (*s.eps, None):
        progress(f"LP ε = {eps}")
        sol = max_margin_controller(ctx, v, X, nu, eps, push)
        if sol is None:
            continue
        ctl, lp_m = sol
        if any(np.allclose([q.controller.step.alpha_left, q.controller.step.alpha_right],
                           [ctl.step.alpha_left, ctl.step.alpha_right], atol=1e-6) for q in points):
            continue
        progress(f"evaluate ε = {eps}")
        points.append(ParetoPoint(eps, ctl, lp_m, evaluate_controller(ctx, ctl, s)))
    front = [q for q in points if not any(_dominated(q.metrics, r.metrics) for r in points if r is not q)]
    progress("evaluate the thesis controller")
    thesis = thesis_controller(ctx)
    tm = evaluate_controller(ctx, thesis, s)
    better = [q for q in points if q.metrics["margin_min"] >= tm["margin_min"] and q.metrics["nu_max"] <= tm["nu_max"]
              and q.metrics["tcot_nominal"] <= tm["tcot_nominal"] + 1e-12]
    return {"front": [q.to_json() for q in front], "all": [q.to_json() for q in points],
            "thesis": {"params": thesis.to_json()["params"], **tm},
            "at_least_as_good_as_thesis": [q.to_json() for q in better],
            "design_range": [float(v[0]), float(v[-1])], "settings": dataclasses.asdict(s)}


def parse_weights(text: str | None) -> tuple[float, float, float]:
    """``"w_margin,w_nu,w_tcot"`` (non-negative, not all zero) -> weights; default 1,1,1."""
    if text is None:
        return (1.0, 1.0, 1.0)
    try:
        w = tuple(float(t) for t in text.split(","))
    except ValueError:
        raise ValueError(f"--weights must be three numbers w_margin,w_nu,w_tcot; got {text!r}") from None
    if len(w) != 3 or any(not np.isfinite(x) or x < 0 for x in w) or sum(w) == 0:
        raise ValueError(f"--weights must be three numbers >= 0, not all zero (w_margin,w_nu,w_tcot); got {text!r}")
    return w  # type: ignore[return-value]


def select(front: dict[str, Any], weights: tuple[float, float, float]) -> dict[str, Any]:
    """The front point with the best weighted score: margin up, ν and TCOT down, each
    normalised to [0, 1] over the front."""
    pts = front["front"]
    if not pts:
        raise ValueError("the front is empty")
    m = np.array([[q["margin_min"], -q["nu_max"], -q["tcot"]] for q in pts])
    span = np.ptp(m, axis=0)
    z = (m - m.min(0)) / np.where(span > 0, span, 1)
    return pts[int(np.argmax(z @ np.asarray(weights)))]


def controller_of(ctx: DesignContext, point: dict[str, Any]) -> Controller:
    """Rebuild the controller of a front point (two slopes; the thesis push-off curve)."""
    g = ctx.gait
    step = AbsValueStepSize(v_star=g.v, x_star=g.x, alpha_left=point["params"]["alpha_left"],
                            alpha_right=point["params"]["alpha_right"])
    return Controller(step, thesis_controller(ctx).push)
