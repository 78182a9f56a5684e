"""The thesis controller for Ranger derived from the computed regions (Sec. 6.2.5-6.2.7), and the
metrics every controller is judged by."""

from __future__ import annotations

import dataclasses
from typing import Any

import cvxpy as cp
import numpy as np

from ..models import IP2D, NominalGait, ranger_model, ranger_nominal
from ..regions import IntervalSet, RegionEngine, RegionSequence, RegionSettings

from .controllers import AbsValueStepSize, Controller, PiecewisePushoff
from .objectives import (best_relative_error, pushoff_interval, relative_error, signed_distance,
                         tcot_step)
from .simulate import basin

__all__ = ["THESIS_PUSHOFF_TUNING", "DesignContext", "design_context", "fit_step_time_slope",
           "thesis_controller", "controller_metrics"]

THESIS_PUSHOFF_TUNING = {"alpha_p": 1.0, "p0": 0.1, "beta_p": 0.2}
"""The hand-picked push-off tuning of eq. 6.13 (design inputs that define the thesis controller)."""


@dataclasses.dataclass(frozen=True)
class DesignContext:
    """Model, nominal gait and the controllable regions a design is made in."""

    model: IP2D
    gait: NominalGait
    regions: RegionSequence

    @property
    def step_region(self) -> Any:
        return self.regions.extended_infinity("x")

    @property
    def c_inf(self) -> IntervalSet:
        return self.regions.infinity


def design_context(model: IP2D | None = None, *, resolution: int = 401) -> DesignContext:
    """Ranger's proxy (by default), its nominal gait, and C_n / C̄_n for the nominal target."""
    model = model or ranger_model()
    gait = ranger_nominal(model)
    seq = RegionEngine(model, RegionSettings(resolution=resolution)).controllable(IntervalSet.point(gait.v))
    return DesignContext(model, gait, seq)


def fit_step_time_slope(ctx: DesignContext) -> tuple[float, np.ndarray]:
    """α of eq. 6.7: the least-squares line x = α v0 through the origin fitted (cvxpy + Clarabel)
    to the part of the lower boundary of C̄_∞^x where the step-time limit is the active
    constraint (identified from the band-end witnesses).  Returns α and the fitted points."""
    region = ctx.step_region
    names = ctx.model.row_names
    if "t_min" not in names:
        raise ValueError("the model has no step-time limit: no minimum-step-time boundary to fit")
    w = region.witnesses[:, 0, 0]                       # lower-end witnesses
    ok = ~np.isnan(w).any(1)
    g = np.full(len(w), np.nan)
    g[ok] = ctx.model.constraint_values(w[ok, :1], w[ok, 1:])[:, names.index("t_min")]
    active = ok & (np.abs(g) < 1e-6) & (region.v0 > 0)
    v, x = region.v0[active], region.bands[active, 0, 0]
    if len(v) < 2:
        raise ValueError("too few points on the minimum-step-time boundary to fit")
    alpha = cp.Variable()
    cp.Problem(cp.Minimize(cp.sum_squares(x - alpha * v))).solve(solver=cp.CLARABEL)
    return float(alpha.value), np.c_[v, x]


def thesis_controller(ctx: DesignContext, alpha: float | None = None) -> Controller:
    """Eq. 6.14: the absolute-value step size with slope α (6.7, fitted here) and the piecewise
    push-off with the tuning 6.13."""
    if alpha is None:
        alpha, _ = fit_step_time_slope(ctx)
    g = ctx.gait
    return Controller(AbsValueStepSize(v_star=g.v, x_star=g.x, alpha_left=alpha, alpha_right=alpha),
                      PiecewisePushoff(v_star=g.v, p_star=g.p, **THESIS_PUSHOFF_TUNING))


def controller_metrics(ctx: DesignContext, controller: Controller, *, samples: int = 801,
                       small: float = 0.02, scale: tuple[float, float] = (1.0, 1.0)) -> dict[str, Any]:
    """ν_x along the step-size curve (6.6), ν_p along both curves (6.11), the smallest margin of
    the step-size curve to the boundary of C̄_∞^x (axis ``scale``) and of the push-off curve
    inside the viable push-offs V̄^p_{u_x}, the basin of attraction and invariant set as
    fractions of μ(C_∞) (Sec. 2.5.3), and the nominal TCOT (D.6), over the velocities of C_∞
    (excluding the nominal one)."""
    lo, hi = ctx.c_inf.bounds
    v = np.linspace(lo, hi, samples)[1:-1]
    v = v[np.abs(v - ctx.gait.v) > 1e-9]
    x, p = controller(v)
    nu_x = best_relative_error(ctx.model, ctx.gait, v, x)
    nu_p = relative_error(ctx.model, ctx.gait, v, x, p)
    margin = signed_distance(np.c_[v, x], ctx.step_region, scale=scale)
    plo, phi = pushoff_interval(ctx.model, v, x)
    push_margin = np.minimum(p - plo, phi - p)          # vertical margin inside V̄^p_{u_x}
    near = np.abs(v - ctx.gait.v) <= small
    b = basin(ctx.model, controller, ctx.gait, np.linspace(lo, hi, 401)[1:-1])
    mu = ctx.c_inf.measure
    dv = (hi - lo) / 400
    nom = ctx.model.step([[ctx.gait.v]], [[ctx.gait.x, ctx.gait.p]])
    k_x, k_p = int(np.nanargmax(nu_x)), int(np.nanargmax(nu_p))
    return {
        "nu_x_max": float(nu_x[k_x]), "nu_x_max_at": float(v[k_x]),
        "nu_p_max": float(nu_p[k_p]), "nu_p_max_at": float(v[k_p]),
        "nu_p_small": float(np.nanmax(nu_p[near])), "nu_failures": int(np.isnan(nu_p).sum()),
        "margin_min": float(np.min(margin)), "margin_min_at": float(v[int(np.argmin(margin))]),
        "inside_fraction": float(np.mean(margin >= 0)),
        "push_margin_min": float(np.nanmin(push_margin)) if np.isfinite(push_margin).any() else float("nan"),
        "basin_fraction": float(b["basin"].sum() * dv / mu) if mu > 0 else float("nan"),
        "invariant_fraction": float(b["invariant"].sum() * dv / mu) if mu > 0 else float("nan"),
        "tcot_nominal": float(tcot_step(ctx.gait.x, ctx.gait.p, nom.duration[0])),
    }
