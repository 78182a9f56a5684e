"""The thesis controller for Ranger derived from the computed regions (Sec. 6.2.5-6.2.7), and the
metrics every controller is judged by."""

from __future__ import annotations

import dataclasses
from typing import Any, cast

import cvxpy as cp
import numpy as np

from ..errors import ParameterError, SolverError, check_int
from ..models import IP2D, NominalGait, ranger_model, ranger_nominal
from ..regions import IntervalSet, RegionEngine, RegionSequence, RegionSettings
from ..results import Result
from .controllers import AbsValueStepSize, Controller, PiecewisePushoff
from .objectives import best_relative_error, pushoff_interval, relative_error, signed_distance, tcot_step
from .simulate import basin

__all__ = ["THESIS_PUSHOFF_TUNING", "DesignContext", "ControllerMetrics", "design_context",
           "fit_step_time_slope", "thesis_controller", "controller_metrics", "max_margin_slope",
           "ALPHA_RANGE"]

THESIS_PUSHOFF_TUNING: dict[str, Any] = {"alpha_p": 1.0, "p0": 0.1, "beta_p": 0.2}
"""The hand-picked push-off tuning of eq. 6.13 (design inputs that define the thesis controller)."""


@dataclasses.dataclass(frozen=True)
class DesignContext(Result):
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
    """The setting of a controller design: Ranger's proxy (by default) or another limited IP, its
    nominal gait (6.2), and C_n / C̄_n for the nominal target (Sec. 6.1.3).

    Parameters
    ----------
    model : IP2D, optional
        The IP with limits (default ``ranger()``); the nominal gait keeps Ranger's speed and
        step size, with the push-off solved from the map (6.2c).
    resolution : int
        State samples of the regions.

    Returns
    -------
    DesignContext

    Raises
    ------
    ParameterError
        For a model that is not an IP2D, or resolution < 3.
    """
    if model is not None and not isinstance(model, IP2D):
        raise ParameterError("design_context needs an IP2D model (e.g. gaitsynth.ranger())", parameter='design_context')
    resolution = check_int("resolution", resolution, 3)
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
        raise ParameterError("the model has no step-time limit: no minimum-step-time boundary to fit", parameter='ctx')
    w = region.witnesses[:, 0, 0]                       # lower-end witnesses
    ok = ~np.isnan(w).any(1)
    g = np.full(len(w), np.nan)
    g[ok] = ctx.model.constraint_values(w[ok, :1], w[ok, 1:])[:, names.index("t_min")]
    active = ok & (np.abs(g) < 1e-6) & (region.v0 > 0)
    v, x = region.v0[active], region.bands[active, 0, 0]
    if len(v) < 2:
        raise ParameterError("too few points on the minimum-step-time boundary to fit", parameter='ctx')
    alpha = cp.Variable()
    solve_convex(cp.Problem(cp.Minimize(cp.sum_squares(x - alpha * v))), "the fit of α to the minimum-step-time boundary")
    return float(cast(np.ndarray, alpha.value)), np.c_[v, x]


def solve_convex(problem: cp.Problem, what: str) -> None:
    """Solve a convex ``problem`` with Clarabel; :class:`~gaitsynth.errors.SolverError` naming
    ``what`` and the solver's status where it ends without a solution (no fallback exists)."""
    problem.solve(solver=cp.CLARABEL)
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise SolverError(f"{what}: Clarabel ended with status {problem.status!r}")


def thesis_controller(ctx: DesignContext, alpha: float | None = None) -> Controller:
    """The thesis controller (eq. 6.14): the absolute-value step size with slope α (6.7, fitted to
    the minimum-step-time boundary of C̄_∞^x) and the piecewise push-off with the tuning 6.13.

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions (:func:`design_context`).
    alpha : float, optional
        The slope α; default: fitted by :func:`fit_step_time_slope` (cvxpy + Clarabel).

    Returns
    -------
    Controller

    Raises
    ------
    ParameterError
        If α is fitted and the model has no step-time limit or too few boundary points.
    """
    if alpha is None:
        alpha, _ = fit_step_time_slope(ctx)
    g = ctx.gait
    return Controller(AbsValueStepSize(v_star=g.v, x_star=g.x, alpha_left=alpha, alpha_right=alpha),
                      PiecewisePushoff(v_star=g.v, p_star=g.p, **THESIS_PUSHOFF_TUNING))


@dataclasses.dataclass(frozen=True, kw_only=True)
class ControllerMetrics(Result):
    """How a controller does over C_∞ (Sec. 6.2, App. D.3): the largest ν_x (6.6) and ν_p (6.11)
    and where, ν_p for small disturbances, the smallest margin of u_x to the boundary of C̄_∞^x
    and where, the share of samples inside C̄_∞^x, the smallest margin of u_p inside the viable
    push-offs, basin and invariant set as fractions of μ(C_∞) (Sec. 2.5.3), the nominal TCOT
    (D.6).  ``samples`` velocities were used; the maxima are over the samples where they are
    defined: ``nu_failures`` samples have a failing step with the controller's own push-off (ν_p
    undefined there; they lie between ``failing_lo`` and ``failing_hi``), ``nu_x_failures`` have
    no viable push-off at all for the controller's step size (ν_x undefined)."""

    nu_x_max: float
    nu_x_max_at: float
    nu_p_max: float
    nu_p_max_at: float
    nu_p_small: float
    nu_failures: int
    margin_min: float
    margin_min_at: float
    inside_fraction: float
    push_margin_min: float
    basin_fraction: float
    invariant_fraction: float
    tcot_nominal: float
    samples: int
    nu_x_failures: int = 0
    failing_lo: float = float("nan")
    failing_hi: float = float("nan")


def _c_inf_samples(ctx: DesignContext, samples: Any) -> np.ndarray:
    """``samples`` velocities spread over C_∞, its two ends and the nominal v* dropped: where
    :func:`controller_metrics` and :func:`max_margin_slope` evaluate a controller."""
    samples = check_int("samples", samples, 5)
    lo, hi = ctx.c_inf.bounds
    v = np.linspace(lo, hi, samples)[1:-1]
    return v[np.abs(v - ctx.gait.v) > 1e-9]


def controller_metrics(ctx: DesignContext, controller: Controller, *, samples: int = 801,
                       small: float = 0.02, scale: tuple[float, float] = (1.0, 1.0)) -> ControllerMetrics:
    """Evaluate a controller on the velocities of C_∞ (excluding the nominal one).

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions (:func:`design_context`).
    controller : Controller
        The step-size and push-off curves.
    samples : int
        Velocities sampled over C_∞ (the two ends are dropped).
    small : float
        Half-width of the neighbourhood of v* for ``nu_p_small``.
    scale : (float, float)
        Axis scales of the margin's metric in the (v0, x) plane.

    Returns
    -------
    ControllerMetrics

    Raises
    ------
    ParameterError
        For samples < 5.
    """
    v = _c_inf_samples(ctx, samples)
    lo, hi = ctx.c_inf.bounds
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
    failing = v[np.isnan(nu_p)]
    return ControllerMetrics(
        nu_x_max=float(nu_x[k_x]), nu_x_max_at=float(v[k_x]),
        nu_p_max=float(nu_p[k_p]), nu_p_max_at=float(v[k_p]),
        nu_p_small=float(np.nanmax(nu_p[near])), nu_failures=int(np.isnan(nu_p).sum()),
        margin_min=float(np.min(margin)), margin_min_at=float(v[int(np.argmin(margin))]),
        inside_fraction=float(np.mean(margin >= 0)),
        push_margin_min=float(np.nanmin(push_margin)) if np.isfinite(push_margin).any() else float("nan"),
        basin_fraction=float(b["basin"].sum() * dv / mu) if mu > 0 else float("nan"),
        invariant_fraction=float(b["invariant"].sum() * dv / mu) if mu > 0 else float("nan"),
        tcot_nominal=float(tcot_step(ctx.gait.x, ctx.gait.p, nom.duration[0])),
        samples=int(len(v)), nu_x_failures=int(np.isnan(nu_x).sum()),
        failing_lo=float(failing.min()) if len(failing) else float("nan"),
        failing_hi=float(failing.max()) if len(failing) else float("nan"),
    )



ALPHA_RANGE = (0.0, 3.0)
"""Slopes α of eq. 6.10 searched by :func:`max_margin_slope`."""


def max_margin_slope(ctx: DesignContext, *, samples: int = 201) -> float:
    """The slope α of the absolute-value step size (6.10, both sides) with the largest exact
    margin to C̄_∞^x: an alternative to the line fit of eq. 6.7 that optimises the Ch. 6
    robustness objective directly.

    Over the velocities of C_∞ the curve (v0, x* + α|v0 - v*|) should keep the most samples inside
    C̄_∞^x with a push-off that makes the step (a scan of 33 push-offs) and, among those slopes,
    the largest smallest signed distance to the boundary of C̄_∞^x (the margin of Sec. 6.2.3): a
    scan of :data:`ALPHA_RANGE` in steps of 0.01, refined by a bounded scalar search (scipy)
    around the best node.

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions.
    samples : int
        Velocities over C_∞ (the ends and v* dropped; >= 5).

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        For samples < 5 or a C_∞ that is empty or a point.
    """
    from scipy import optimize
    lo, hi = ctx.c_inf.bounds
    if not hi > lo:
        raise ParameterError("C_∞ is empty or a point: no slope to optimise", parameter='ctx')
    g = ctx.gait
    v = _c_inf_samples(ctx, samples)
    region = ctx.step_region
    pushes = np.linspace(0.0, min(float(ctx.model.control_box.hi[1]), 1.5), 33)

    def margin(alpha: float) -> float:
        """The smallest signed distance, 10 less per sample outside C̄_∞^x or where no push-off
        of the scan makes the step (the fewest such samples first)."""
        x = g.x + alpha * np.abs(v - g.v)
        d = signed_distance(np.c_[v, x], region)
        ok = ctx.model.step(np.repeat(v, len(pushes))[:, None], np.c_[np.repeat(x, len(pushes)), np.tile(pushes, len(v))],
                            timing=False).ok.reshape(len(v), len(pushes))
        return float(np.min(d) - 10.0 * (np.sum(d < 0) + np.sum(~ok.any(1))))

    nodes = np.arange(ALPHA_RANGE[0], ALPHA_RANGE[1] + 1e-9, 0.01)
    margins = [margin(a) for a in nodes]
    k = int(np.argmax(margins))
    alpha = float(nodes[k])
    a_lo, a_hi = nodes[max(k - 1, 0)], nodes[min(k + 1, len(nodes) - 1)]
    best = margins[k]
    r = optimize.minimize_scalar(lambda a: -margin(a), bounds=(a_lo, a_hi), method="bounded", options={"xatol": 1e-6})
    return float(r.x) if -r.fun > best else alpha
