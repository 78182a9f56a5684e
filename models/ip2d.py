"""The 2D inverted pendulum (IP) with push-off and step size (thesis Ch. 3, eqs 3.1-3.15, 3.31).

Non-dimensional (m = l = g = 1).  State: midstance velocity ``v0`` = θ̇ at θ = 0.  Controls: step
size ``x`` (x_st = -2 sin θ_sw, eq. 3.3) and push-off impulse ``p`` along the stance leg just
before heel strike.  Writing φ = asin(x/2) = -θ_sw for the stance angle at collision:

* θ̇⁻ = sqrt(2 - 2cos φ + v0²)                           (3.12)
* θ̇⁺ = θ̇⁻ cos 2φ + p sin 2φ                             (3.8 with θ_sw = -φ)
* v1² = (θ̇⁺)² - (2 - 2cos φ)                             (3.13)
* constraints 3.15a-d, the limits p <= p_max (3.31a), t_st >= t_min (3.31b), x <= x_max, and
  reaching the next midstance (θ̇⁺ >= 0 and v1² >= 0).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np
from scipy.optimize import brentq

from ..errors import ParameterError
from .base import NUMPY, Box, Equations, FailureReason, Row, SquaredVelocityEncoding, StepModel, carlson_rf, check_limit

__all__ = ["IP2D", "IP2DFailure", "IP2DParams", "step_time", "limit_row_nodes", "ode_replay", "MAX_SLOPE", "GAUSS_LEGENDRE_NODES",
           "one_step_band_3_18", "inf_step_size_3_20", "pushoff_corner_3_21"]

GAUSS_LEGENDRE_NODES = 32
"""Nodes of the symbolic step-time quadrature; 32 reach 1e-15 down to v0 = 1e-4 (tested)."""

SYMBOLIC_V0_FLOOR = 1e-9
"""Below this velocity the symbolic step time is held at its value there (t_st > 20, far above
any step-time limit); the exact numeric form has no floor."""


MAX_SLOPE = 0.5
"""The steepest ground slope (radians) the IP takes; a steeper one leaves no walking gait."""


class IP2DFailure(FailureReason):
    SUCCESS = 0, "no failure"
    STATE = 1, "initial velocity outside V_0: 0 <= v0 <= 1 (eq. 3.16a)"
    STEP_SIZE_RANGE = 2, "step size outside 0 <= x <= 2 (eq. 3.16c)"
    NEGATIVE_PUSHOFF = 3, "negative push-off: p >= 0 (eq. 3.15d)"
    PUSHOFF_LIMIT = 4, "push-off above its limit: p <= p_max (eq. 3.31a)"
    STEP_SIZE_LIMIT = 5, "step size above its limit: x <= x_max (eq. 6.1b)"
    FLIGHT_BEFORE_COLLISION = 6, "flight before heel strike: stance-leg tension < 0 (eq. 3.15b)"
    FLIGHT_AFTER_PUSHOFF = 7, "flight after push-off: ground impulse < 0 (eq. 3.15a)"
    STEP_TIME_LIMIT = 8, "step time below its limit: t_st >= t_min (eq. 3.31b)"
    NO_MIDSTANCE = 9, "falls back before the next midstance (v1 not real)"
    FLIGHT_AFTER_COLLISION = 10, "flight after heel strike: new stance-leg tension < 0 (eq. 3.15c)"


@dataclasses.dataclass(frozen=True, kw_only=True)
class IP2DParams:
    """Actuator limits of the IP: push-off p <= p_max, step time t_st >= t_min, step x <= x_max."""

    p_max: float = math.inf
    t_min: float = 0.0
    x_max: float = math.inf
    slope: float = 0.0
    """Ground slope γ in radians, downhill positive (|γ| <= 0.5); 0 is the level IP of Ch. 3."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_max", check_limit("p_max", self.p_max, low=0.0))
        object.__setattr__(self, "t_min", check_limit("t_min", self.t_min, low=0.0, allow_inf=False))
        object.__setattr__(self, "x_max", check_limit("x_max", self.x_max, low=0.0, strict=True))
        try:
            g = float(self.slope)
        except (TypeError, ValueError):
            g = math.nan
        if not abs(g) <= MAX_SLOPE:
            raise ParameterError(f"slope must be in [-{MAX_SLOPE:g}, {MAX_SLOPE:g}] (radians, downhill positive), "
                                 f"got {self.slope!r}",
                                 parameter='slope', allowed=f'in [-{MAX_SLOPE:g}, {MAX_SLOPE:g}] (radians, downhill positive)')
        object.__setattr__(self, "slope", g)


def _half_angle(ops: Any, x: Any) -> tuple[Any, Any, Any]:
    """cos φ, sin(φ/2), cos(φ/2) for φ = asin(x/2); sin(φ/2) = sin φ / (2 cos(φ/2)) avoids a
    root that vanishes at x = 0."""
    cphi = ops.sqrt(1 - x * x / 4)
    chalf = ops.sqrt((1 + cphi) / 2)
    return cphi, x / (4 * chalf), chalf


def limit_row_nodes(t_min: float) -> int:
    """Gauss-Legendre nodes of the symbolic step time in the row t_min - t_st <= 0 (3.31b).

    The row needs the step time accurately only where the quadrature interval [0, U] of
    :func:`step_time`, U = asinh(2 sin(φ/2) / v0), is shorter than t_min: the integrand is >= 1
    and the weights are positive, so both the quadrature and the exact t_st are >= U, and where
    U >= t_min the row is <= 0 either way (the feasible set is the exact one).  On [0, U] the
    integrand is analytic up to its singularity at σ* = asinh(2 / v0) >= asinh(2) (v0 <= 1, the
    IP's state box), so the N-point rule converges like ρ^(-2N) with ρ the Bernstein ellipse
    through σ* (Trefethen, Approximation Theory and Approximation Practice, Thm 19.3):
    ρ = ξ + sqrt(ξ² - 1), ξ = 2σ*/t_min - 1.  This returns the N of a 1e-16 bound plus four
    (measured: 8 nodes reach the rounding floor, ~1e-15 relative, at t_min = 0.5, 14 at 1.0;
    ``tests/unit/test_models.py``), and all :data:`GAUSS_LEGENDRE_NODES` where ρ <= 1.5.
    Ranger's t_min = 0.4 gets 12 nodes instead of 32.  (Where the state is fixed, the region
    NLPs impose the row as a step-size bound instead: :attr:`IP2D.fixed_state_rows`.)
    """
    if not (t_min > 0 and math.isfinite(t_min)):
        raise ParameterError(f"t_min must be finite and > 0, got {t_min!r}", parameter='t_min', allowed='finite and > 0')
    xi = 2.0 * math.asinh(2.0) / t_min - 1.0
    rho = xi + math.sqrt(xi * xi - 1.0) if xi > 1.0 else 0.0
    if rho <= 1.5:
        return GAUSS_LEGENDRE_NODES
    return min(GAUSS_LEGENDRE_NODES, math.ceil(16.0 / math.log10(rho * rho)) + 4)


def step_time(ops: Any, v0: Any, x: Any, nodes: int = GAUSS_LEGENDRE_NODES) -> Any:
    """Time t_st from midstance (θ = 0, θ̇ = v0) to the stance angle φ = asin(x/2) (eq. 3.1).

    With energy conservation dt = dθ / sqrt(v0² + 4 sin²(θ/2)).  Numerically this is the
    incomplete elliptic integral written with Carlson's R_F,
    t_st = 2 s R_F(v0² c², v0² + 4 s², v0²) with s, c = sin, cos(φ/2), exact for all v0 >= 0
    (infinite at v0 = 0 unless x = 0).  Symbolically the substitution sin(θ/2) = (v0/2) sinh σ
    gives dt = dσ / sqrt(1 - (v0²/4) sinh² σ) on [0, asinh(2s/v0)], a smooth integrand
    integrated by Gauss-Legendre quadrature with ``nodes`` nodes (differentiable for the NLPs;
    the numeric form is exact and ignores ``nodes``).
    """
    _, s, c = _half_angle(ops, x)
    if not ops.symbolic:
        v0 = np.asarray(v0, dtype=float)
        with np.errstate(invalid="ignore"):
            t = 2 * s * carlson_rf(v0**2 * c**2, v0**2 + 4 * s**2, v0**2)
        return np.where(s == 0, 0.0, t)
    nodes_, weights = np.polynomial.legendre.leggauss(nodes)
    v0 = ops.fmax(v0, SYMBOLIC_V0_FLOOR)   # t_st -> inf as v0 -> 0; keep NLP trial points finite
    upper = ops.asinh(2 * s / v0)
    total = 0
    for z, w in zip((nodes_ + 1) / 2, weights / 2):
        total = total + w / ops.sqrt(1 - (v0 * v0 / 4) * ops.sinh(upper * z) ** 2)
    return upper * total


@dataclasses.dataclass(frozen=True)
class _Collision:
    """Heel-strike geometry: cosines of the stance angles at heel strike (θ⁻) and after it
    (θ⁺), the chords they sweep, cos and sin of the inter-leg angle 2φ, and θ̇⁻ (3.12)."""

    c_hit: Any
    c_rise: Any
    x_hit: Any
    x_rise: Any
    cos2: Any
    sin2: Any
    w_minus: Any


class IP2D(SquaredVelocityEncoding, StepModel):
    """The 2D IP step map (eq. 3.14) with walking constraints (3.15) and optional limits (3.31)."""

    name: ClassVar[str] = "ip2d"
    state_names: ClassVar[tuple[str, ...]] = ("v0",)
    control_names: ClassVar[tuple[str, ...]] = ("x", "p")
    Failure: ClassVar[type[FailureReason]] = IP2DFailure
    Params: ClassVar[type] = IP2DParams
    params: IP2DParams


    @property
    def state_box(self) -> Box:
        return Box(self.state_names, (0.0,), (1.0,))

    @property
    def control_box(self) -> Box:
        P = self.params
        return Box(self.control_names, (0.0, 0.0), (min(2.0, P.x_max), P.p_max))

    @property
    def rows(self) -> tuple[Row, ...]:
        F, P = IP2DFailure, self.params
        rows = [Row("v0_min", F.STATE), Row("v0_max", F.STATE),
                Row("x_min", F.STEP_SIZE_RANGE), Row("x_max_geometric", F.STEP_SIZE_RANGE),
                Row("p_min", F.NEGATIVE_PUSHOFF)]
        if math.isfinite(P.p_max):
            rows.append(Row("p_max", F.PUSHOFF_LIMIT))
        if math.isfinite(P.x_max):
            rows.append(Row("x_max", F.STEP_SIZE_LIMIT))
        rows += [Row("tension_before", F.FLIGHT_BEFORE_COLLISION),
                 Row("flight_after_pushoff", F.FLIGHT_AFTER_PUSHOFF)]
        if P.t_min > 0:
            rows.append(Row("t_min", F.STEP_TIME_LIMIT))
        rows += [Row("rebound", F.NO_MIDSTANCE), Row("midstance", F.NO_MIDSTANCE),
                 Row("tension_after", F.FLIGHT_AFTER_COLLISION)]
        if P.slope != 0:
            rows += [Row("collision_after_midstance", F.STEP_SIZE_RANGE),
                     Row("midstance_after_collision", F.NO_MIDSTANCE)]
        return tuple(rows)

    reach_reason: ClassVar[str] = "t_st(v0, x) <= t_st(v0, min(2, x_max)) falls with v0, eq. 3.1"
    """Why :meth:`stepping_reach` bounds the states that can step (for messages)."""

    def stepping_reach(self) -> float | None:
        """The largest midstance speed from which a step can meet t_st >= t_min (3.31b): v* with
        t_st(v*, x_cap) = t_min, x_cap = min(2, x_max), as t_st grows with the step size and falls
        with v0 (eq. 3.1); every V_n and C_n lies in [0, v*].  None where no step-time limit binds
        inside V_0 (v* >= 1) or on a slope (where this bound is not derived)."""
        P = self.params
        if P.t_min <= 0 or P.slope != 0:
            return None
        x_cap = min(2.0, P.x_max)

        def excess(log_v: float) -> float:
            return float(step_time(NUMPY, math.exp(log_v), x_cap)) - P.t_min

        if excess(0.0) >= 0:
            return None
        low = math.log(1e-150)   # below it v0² underflows in the exact step time
        if excess(low) < 0:
            return 0.0
        return math.exp(brentq(excess, low, 0.0, xtol=1e-12))

    def t_min_for_reach(self, v0: float) -> float:
        """The step-time limit whose :meth:`stepping_reach` is ``v0``: t_st(v0, min(2, x_max))."""
        return float(step_time(NUMPY, v0, min(2.0, self.params.x_max)))

    @property
    def fixed_state_rows(self) -> tuple[tuple[str, int], ...]:
        """The step-time limit 3.31b: at a fixed v0, t_st grows with the step size x alone, so
        t_st >= t_min is a lower bound on x."""
        return (("t_min", 0),) if self.params.t_min > 0 else ()

    def _collision(self, ops: Any, v0: Any, x: Any) -> _Collision:
        """The heel-strike geometry of a step of size ``x`` from midstance speed ``v0``, shared by
        the step map and :meth:`pushoff_interval`."""
        cphi, _, _ = _half_angle(ops, x)
        sphi = x / 2
        cos2, sin2 = 1 - 2 * sphi * sphi, 2 * sphi * cphi
        if self.params.slope == 0:
            c_hit = c_rise = cphi                 # the stance angle at heel strike is φ on either side
            x_hit = x_rise = x
        else:  # downhill slope γ: heel strike at θ⁻ = φ + γ, the new stance leg at θ⁺ = γ - φ
            cg, sg = math.cos(self.params.slope), math.sin(self.params.slope)
            c_hit, c_rise = cphi * cg - sphi * sg, cphi * cg + sphi * sg
            s_hit, s_rise = sphi * cg + cphi * sg, sphi * cg - cphi * sg
            x_hit, x_rise = 2 * s_hit, 2 * s_rise  # chords of the two swept angles (for step_time)
        drop = 2 - 2 * c_hit                      # 2 - 2 cos θ⁻: height lost from midstance to heel strike
        return _Collision(c_hit, c_rise, x_hit, x_rise, cos2, sin2, ops.sqrt(drop + v0 * v0))  # 3.12

    interval_control: ClassVar[str | None] = "p"
    """At a fixed v0 and step size the feasible push-offs form an interval
    (:meth:`pushoff_interval`): every row and the successor are monotone in p where θ̇⁺ >= 0."""

    def control_interval(self, state: Any, others: Any, lo: Any, hi: Any) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`pushoff_interval` in the engine's terms: ``state`` (..., 1), ``others`` the step
        sizes (..., 1), the successor in [lo, hi]."""
        return self.pushoff_interval(np.asarray(state, float)[..., 0], np.asarray(others, float)[..., 0], lo, hi)

    def pushoff_interval(self, v0: Any, x: Any, v1_lo: Any, v1_hi: Any) -> tuple[np.ndarray, np.ndarray]:
        """The push-offs p with which the step of size ``x`` from midstance speed ``v0`` meets every
        row (3.15a-d, 3.31a-b, x <= x_max, the next midstance reached) and lands at a midstance
        speed in [v1_lo, v1_hi]: the interval [p_lo, p_hi], with p_lo > p_hi where there is none.

        Closed form (arrays broadcast).  With s = sin 2φ > 0, θ̇⁺ = θ̇⁻ cos 2φ + p s (3.8) grows
        with p, and v1² = θ̇⁺² - (2 - 2 cos θ⁺) (3.13) with it where θ̇⁺ >= 0, so each row is a
        bound on p: p >= 0, p <= p_max, p cos 2φ <= θ̇⁻ sin 2φ (3.15a), θ̇⁺ >= 0, and
        v1² in [max(v1_lo², 0), min(v1_hi², 3 cos θ⁺ - 2)] (the target and 3.15c).  At x = 0
        (s = 0) p = 0 is the only push-off (3.15a) and v1 = v0.  The rows in v0 and x alone
        (3.15b, the ranges, x <= x_max, t_st >= t_min with the exact step time) empty the
        interval where they fail; so does a NaN input (p_lo <= p_hi is then false)."""
        P = self.params
        v0, x, a, b = (np.asarray(z, float) for z in (v0, x, v1_lo, v1_hi))   # broadcast as they go
        with np.errstate(all="ignore"):
            g = self._collision(NUMPY, v0, x)
            c2, s2, wm = g.cos2, g.sin2, g.w_minus
            top = np.minimum(np.sign(b) * b * b, 3 * g.c_rise - 2)     # v1² <= v1_hi², 3.15c
            bottom = np.maximum(np.sign(a) * a * a, 0.0)              # v1² >= v1_lo², v1² >= 0
            rise = 2 - 2 * g.c_rise
            lo = np.maximum((np.sqrt(bottom + rise) - wm * c2) / s2, 0.0)
            hi = np.minimum((np.sqrt(top + rise) - wm * c2) / s2, P.p_max)
            hi = np.where(c2 > 0, np.minimum(hi, s2 * wm / c2), hi)   # 3.15a
            hi = np.where(top >= bottom, hi, -np.inf)
            flat = s2 == 0                          # x = 0: p = 0 and v1 = v0
            at_rest = (v0 >= a) & (v0 <= b) & (v0 * v0 <= top)
            lo = np.where(flat, 0.0, lo)
            hi = np.where(flat, np.where(at_rest, 0.0, -np.inf), hi)
            ok = (v0 >= 0) & (v0 <= 1) & (x >= 0) & (x <= 2) & (x <= P.x_max) \
                & ((2 + v0 * v0) / 3 - g.c_hit <= 0)
            if P.slope != 0:
                ok &= (g.x_hit >= 0) & (g.x_rise >= 0)
            if P.t_min > 0:
                ok &= step_time(NUMPY, v0, g.x_hit) >= P.t_min
            hi = np.where(ok & ~np.isnan(lo) & ~np.isnan(hi), hi, -np.inf)
        lo, hi = np.broadcast_arrays(lo, hi)
        return lo, hi

    def _equations(self, ops: Any, state: Any, control: Any, *, timing: bool = True,
                   events: Any = ()) -> Equations:
        (v0,) = state
        x, p = control
        P = self.params
        g = self._collision(ops, v0, x)
        c_hit, c_rise, x_hit, x_rise, cos2, sin2, w_minus = \
            g.c_hit, g.c_rise, g.x_hit, g.x_rise, g.cos2, g.sin2, g.w_minus
        w_plus = w_minus * cos2 + p * sin2        # 3.8 (the collision sees only the inter-leg angle 2φ)
        v1sq = w_plus * w_plus - (2 - 2 * c_rise)  # 3.13: height regained from θ⁺ to the next midstance
        v1 = ops.sqrt(ops.fmax(v1sq, 0))
        t_st = step_time(ops, v0, x_hit) if timing else None
        rows = [-v0, v0 - 1, -x, x - 2, -p]
        if math.isfinite(P.p_max):
            rows.append(p - P.p_max)
        if math.isfinite(P.x_max):
            rows.append(x - P.x_max)
        rows += [(2 + v0 * v0) / 3 - c_hit,        # 3.15b
                 p * cos2 - sin2 * w_minus]        # 3.15a
        if P.t_min > 0:                            # 3.31b (symbolic: fewer nodes suffice, see limit_row_nodes)
            t_row = (t_st if t_st is not None and not ops.symbolic
                     else step_time(ops, v0, x_hit, nodes=limit_row_nodes(P.t_min)))
            rows.append(P.t_min - t_row)
        rows += [-w_plus, -v1sq,                   # reaches the next midstance
                 (2 + v1sq) / 3 - c_rise]          # 3.15c
        if P.slope != 0:
            rows += [-x_hit, -x_rise]              # heel strike after midstance, new stance leg behind it
        # the second half of the step is a swing from the next midstance back to θ⁺, time-reversed
        duration = t_st + step_time(ops, v1, x_rise) if timing else None
        return Equations([v1], rows, t_st, duration, successor=[v1sq])

    # -- closed-form helpers ------------------------------------------------------------------
    def pushoff_for(self, v0: Any, x: Any, v1: Any) -> np.ndarray:
        """The push-off p that maps (v0, x) to v1, solving the Poincaré map 3.14 for p."""
        v0, x, v1 = (np.asarray(a, dtype=float) for a in (v0, x, v1))
        with np.errstate(all="ignore"):
            cphi = np.sqrt(1 - x * x / 4)
            sin2, cos2 = x * cphi, 1 - x * x / 2
            drop = 2 - 2 * cphi
            return (np.sqrt(drop + v1 * v1) - cos2 * np.sqrt(drop + v0 * v0)) / sin2

    def collision_states(self, v0: Any, x: Any, p: Any) -> dict[str, np.ndarray]:
        """Phase just before and after heel strike: θ⁻, θ̇⁻, θ⁺, θ̇⁺ (eqs 3.4, 3.8, 3.12)."""
        v0, x, p = (np.asarray(a, dtype=float) for a in (v0, x, p))
        phi = np.arcsin(x / 2)
        w_minus = np.sqrt(2 - 2 * np.cos(phi) + v0 * v0)
        w_plus = w_minus * np.cos(2 * phi) + p * np.sin(2 * phi)
        return {"theta_minus": phi, "thetadot_minus": w_minus,
                "theta_plus": -phi, "thetadot_plus": w_plus}

    @staticmethod
    def energy(theta: Any, thetadot: Any) -> np.ndarray:
        """Total mechanical energy E = cos θ + θ̇²/2 (eq. 3.11)."""
        return np.cos(theta) + 0.5 * np.asarray(thetadot) ** 2


def ode_replay(v0: float, x: float, p: float, slope: float = 0.0) -> float:
    """The next midstance velocity by integrating the pendulum θ̈ = sin θ (eq. 3.1) with events.

    From midstance (θ = 0, θ̇ = v0) to heel strike at θ⁻ = φ + γ (φ = asin(x/2), γ the slope),
    the collision with push-off (3.4, 3.8: θ̇⁺ = θ̇⁻ cos 2φ + p sin 2φ, θ⁺ = θ⁻ - 2φ), then to
    the next midstance θ = 0: an independent check of the closed-form map 3.14 on any slope.

    Parameters
    ----------
    v0, x, p : float
        Midstance velocity, step size and push-off of a feasible step.
    slope : float
        Ground slope in radians, downhill positive.

    Returns
    -------
    float
        θ̇ at the next midstance.
    """
    from scipy.integrate import solve_ivp
    phi = math.asin(x / 2)
    rhs = lambda t, y: [y[1], math.sin(y[0])]
    hit = lambda t, y: y[0] - (phi + slope)
    hit.terminal, hit.direction = True, 1  # type: ignore[attr-defined]  # solve_ivp event attributes
    a = solve_ivp(rhs, (0, 200), [0.0, v0], events=hit, method="DOP853", rtol=1e-12, atol=1e-12)
    th, thd = a.y_events[0][0]
    mid = lambda t, y: y[0]
    mid.terminal, mid.direction = True, 1  # type: ignore[attr-defined]  # solve_ivp event attributes
    b = solve_ivp(rhs, (0, 200), [th - 2 * phi, thd * math.cos(2 * phi) + p * math.sin(2 * phi)], events=mid,
                  method="DOP853", rtol=1e-12, atol=1e-12)
    return float(b.y_events[0][0][1])


# -- closed-form region boundaries (thesis 3.18-3.21), the NLP engine's cross-checks ----------
def _phi_of_cos(c: float) -> float:
    return float(np.arccos(np.clip(c, -1, 1)))


def one_step_band_3_18(v0: float, vt: float) -> tuple[float, float]:
    """Band [x_lo, x_hi] of C̄_1^x of the unconstrained IP at v0 for target vt (eqs 3.18a-d):
    x_hi from the tension limits 3.18c, 3.18d; x_lo from 3.18b (v0 < vt, no collision impulse)
    or 3.18a (v0 > vt, zero push-off).  NaN when v0 is not one-step controllable."""
    phi_hi = min(_phi_of_cos((2 + v0**2) / 3), _phi_of_cos((2 + vt**2) / 3))

    def rhs(phi: float) -> float:
        c, s2, c2 = np.cos(phi), np.sin(2 * phi), np.cos(2 * phi)
        if v0 <= vt:   # 3.18b
            return -(2 - 2 * c) * s2**2 + vt**2 * c2**2 - v0**2
        return ((2 - 2 * c) * s2**2 + vt**2) / c2**2 - v0**2 if c2 > 0 else np.inf  # 3.18a

    if v0 == vt:
        phi_lo = 0.0
    else:
        f_hi = rhs(phi_hi)
        if (v0 < vt and f_hi > 0) or (v0 > vt and f_hi < 0):
            return (np.nan, np.nan)
        phi_lo = brentq(rhs, 0.0, phi_hi, xtol=1e-15)
    return 2 * np.sin(phi_lo), 2 * np.sin(phi_hi)


def inf_step_size_3_20(v0: np.ndarray) -> np.ndarray:
    """Top of C̄_∞^x (eq. 3.20): x = 2 sin(acos((2 + v0²)/3)), for 0 < v0 < 1."""
    return 2 * np.sin(np.arccos((2 + np.asarray(v0) ** 2) / 3))


def pushoff_corner_3_21(v0: np.ndarray) -> np.ndarray:
    """Eq. 3.21 (C.3): the push-off with zero leg tension just before and after heel strike.
    It is the top of C̄_∞^p only where no step with 3.15a and 3.15c both active pushes harder
    (our NLP and brute force find it so for v0 up to about 0.83; see the report)."""
    w = 2 + np.asarray(v0) ** 2
    return np.sqrt(3 / w - w / 3)
