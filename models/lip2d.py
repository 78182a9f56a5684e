"""The 2D linear inverted pendulum (LIP) with step size and step time (thesis Ch. 4, eqs 4.3-4.12, 4.21).

Non-dimensional (m = y_G = 1, time unit sqrt(m/k)).  State: midstance hip velocity ``v0``.
Controls: step size ``x`` and step time ``t`` (midstance to heel strike).  With
x⁻ = v0 sinh t (4.10), ẋ⁻ = v0 cosh t, x⁺ = x⁻ - x, ẋ⁺ = ẋ⁻ (4.5), the orbital energy (4.9) gives
v1² = v0² + 2 v0 x sinh t - x² (4.11).  Constraints: leg length before and after heel strike
(4.12a, b) with x_max = sqrt(l_max² - 1), stepping ahead of the hip (4.12c), v0, t, x >= 0
(4.12d, e), reaching the next midstance (v1² >= 0), and optionally t >= t_min (4.21).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np

from .base import Box, Equations, FailureReason, Row, SquaredVelocityEncoding, StepModel, check_limit

__all__ = ["LIP2D", "LIP2DFailure", "LIP2DParams", "one_step_band_4_15", "inf_step_time_4_18",
           "velocity_bound_4_23"]


class LIP2DFailure(FailureReason):
    SUCCESS = 0, "no failure"
    STATE = 1, "initial velocity outside V_0: v0 >= 0 (eq. 4.13a)"
    STEP_SIZE_RANGE = 2, "step size outside 0 <= x <= 2 x_max (eq. 4.13b)"
    NEGATIVE_STEP_TIME = 3, "negative step time: t >= 0 (eq. 4.12e)"
    STEP_TIME_LIMIT = 4, "step time below its limit: t >= t_min (eq. 4.21)"
    STANCE_LEG_TOO_LONG = 5, "stance leg longer than l_max before heel strike (eq. 4.12a)"
    STEP_BEHIND_HIP = 6, "steps behind the hip: x >= v0 sinh t (eq. 4.12c)"
    SWING_LEG_TOO_LONG = 7, "new stance leg longer than l_max after heel strike (eq. 4.12b)"
    NO_MIDSTANCE = 8, "turns back before the next midstance (v1 not real, eq. 4.11)"


@dataclasses.dataclass(frozen=True, kw_only=True)
class LIP2DParams:
    """Maximum leg length l_max > 1 (eq. 4.7a; thesis example 1.2, eq. 4.14) and step time t >= t_min."""

    l_max: float = 1.2
    t_min: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "l_max", check_limit("l_max", self.l_max, low=1.0, strict=True))
        object.__setattr__(self, "t_min", check_limit("t_min", self.t_min, low=0.0, allow_inf=False))

    @property
    def x_max(self) -> float:
        """Horizontal hip offset at full leg extension, sqrt(l_max² - 1)."""
        return self.l_max * math.sqrt(1 - self.l_max**-2) if math.isfinite(self.l_max) else math.inf  # no overflow


class LIP2D(SquaredVelocityEncoding, StepModel):
    """The 2D LIP step map (eq. 4.11) with constraints (4.12) and the step-time limit (4.21)."""

    name: ClassVar[str] = "lip2d"
    state_names: ClassVar[tuple[str, ...]] = ("v0",)
    control_names: ClassVar[tuple[str, ...]] = ("x", "t")
    Failure: ClassVar[type[FailureReason]] = LIP2DFailure
    Params: ClassVar[type] = LIP2DParams
    params: LIP2DParams


    @property
    def state_box(self) -> Box:
        return Box(self.state_names, (0.0,), (math.inf,))

    @property
    def control_box(self) -> Box:
        return Box(self.control_names, (0.0, self.params.t_min), (2 * self.params.x_max, math.inf))

    reach_reason: ClassVar[str] = "the stance leg at heel strike x⁻ = v0 sinh t <= sqrt(l_max² - 1), eq. 4.12a"
    """Why :meth:`stepping_reach` bounds the states that can step (for messages)."""

    def stepping_reach(self) -> float | None:
        """The largest midstance speed from which a step can meet t >= t_min (4.21): the stance
        leg at heel strike x⁻ = v0 sinh t <= x_max (4.12a) needs v0 <= x_max / sinh(t_min), so
        every V_n and C_n lies in [0, x_max / sinh(t_min)].  None without a step-time limit or
        with l_max = inf."""
        P = self.params
        if P.t_min <= 0 or not math.isfinite(P.l_max):
            return None
        return P.x_max / math.sinh(P.t_min) if P.t_min < 700 else 0.0

    def t_min_for_reach(self, v0: float) -> float:
        """The step-time limit whose :meth:`stepping_reach` is ``v0``: asinh(x_max / v0)."""
        return math.asinh(self.params.x_max / v0)

    def step_magnitude(self, state_hi: float) -> float:
        """The size M of the terms whose difference is a step's squared successor speed
        v1² = ẋ⁻² - x⁺² (4.9b), on states [0, S], S = ``state_hi``: every step from v0 has
        ẋ⁻ = v0 cosh t >= v0 cosh t_min, a stance leg x⁻ = v0 sinh t <= x_max (so v0 <= x_max /
        sinh t_min) and changes v² by at most about 4 x_max² (|x⁺| <= x_max, x <= 2 x_max),
        so M = min(S, x_max / sinh t_min, 2 x_max) cosh t_min.  v1² is known to about
        eps·M² in double precision."""
        P = self.params
        if P.t_min >= 700:
            return math.inf
        reach = P.x_max / math.sinh(P.t_min) if P.t_min > 0 else math.inf
        return min(state_hi, reach, 2 * P.x_max) * math.cosh(P.t_min)

    def magnitude_note(self, state_hi: float, limit: float) -> str | None:
        """Why the regions on states [0, ``state_hi``] cannot be computed where
        :meth:`step_magnitude` exceeds ``limit`` (None where it does not)."""
        m = self.step_magnitude(state_hi)
        if m <= limit:
            return None
        P = self.params
        return (f"these limits make a step's terms too large to resolve: ẋ⁻ = v0 cosh t reaches {m:.3g} (t_min = "
                f"{P.t_min:g}, speeds up to {state_hi:g}, a leg reach sqrt(l_max² - 1) = {P.x_max:.3g}), where "
                f"v1² = ẋ⁻² - x⁺² (eq. 4.9b) keeps no digit below {np.finfo(float).eps * m * m:.2g} in double "
                f"precision (the region NLPs need 1e-10; at most {limit:g} is computed); lower t_min, state_max or "
                "l_max (the LIP is scale-free: speeds, the leg reach and step sizes scale together)")

    def nlp_control_caps(self, state_hi: float) -> dict[str, float]:
        """A finite end of the step-size axis for the region NLPs on states [0, S], S = ``state_hi``.

        Every transition v0 -> v1 inside [0, S] with t >= t_min has a witness with
        x⁻ <= A = S·max(1, sinh t_min) (x⁻ = max(sqrt(v1² - v0²), v0 sinh t_min), eq. 4.10) and
        |x⁺| = sqrt(x⁻² - v1² + v0²) <= sqrt(A² + S²), so x = x⁻ + |x⁺| <= 2A + S: the sets C_n,
        V_n are exact under this cap.  It binds only for long legs (2 x_max above it, e.g.
        l_max = inf), where the extended regions in x are cut at it.
        """
        t_min = self.params.t_min   # sinh overflows past 710: no cap (the engine refuses such a t_min)
        a = state_hi * max(1.0, math.sinh(t_min)) if t_min < 700 else math.inf
        return {"x": 2 * a + state_hi}

    @property
    def rows(self) -> tuple[Row, ...]:
        F, finite = LIP2DFailure, math.isfinite(self.params.l_max)
        rows = [Row("v0_min", F.STATE), Row("x_min", F.STEP_SIZE_RANGE)]
        if finite:
            rows.append(Row("x_max_geometric", F.STEP_SIZE_RANGE))
        if self.params.t_min > 0:              # t >= t_min > 0 makes t >= 0 redundant
            rows.append(Row("t_min", F.STEP_TIME_LIMIT))
        else:
            rows.append(Row("t_nonnegative", F.NEGATIVE_STEP_TIME))
        if finite:
            rows.append(Row("stance_leg_length", F.STANCE_LEG_TOO_LONG))
        rows.append(Row("step_ahead", F.STEP_BEHIND_HIP))
        if finite:
            rows.append(Row("swing_leg_length", F.SWING_LEG_TOO_LONG))
        rows.append(Row("midstance", F.NO_MIDSTANCE))
        return tuple(rows)

    def _equations(self, ops: Any, state: Any, control: Any, *, timing: bool = True,
                   events: Any = ()) -> Equations:
        (v0,) = state
        x, t = control
        P = self.params
        xm, finite = P.x_max, math.isfinite(P.l_max)
        x_minus = v0 * ops.sinh(t)                  # 4.10
        xdot = v0 * ops.cosh(t)                     # 4.5b: velocity is continuous
        x_plus = x_minus - x                        # 4.5a
        v1sq = xdot * xdot - x_plus * x_plus        # 4.9b, i.e. 4.11
        v1 = ops.sqrt(ops.fmax(v1sq, 0))
        rows = [-v0, -x]
        if finite:
            rows.append(x - 2 * xm)                 # 4.13b
        rows.append(P.t_min - t if P.t_min > 0 else -t)   # 4.21, else 4.12e
        if finite:
            rows.append(x_minus - xm)               # 4.12a
        rows.append(x_minus - x)                    # 4.12c
        if finite:
            rows.append(x - xm - x_minus)           # 4.12b
        rows.append(-v1sq)                          # real v1
        # time from heel strike (hip at x⁺ <= 0 moving at ẋ⁺) to the next midstance, from 4.4
        duration = t + ops.atanh(-x_plus / xdot) if timing else None
        return Equations([v1], rows, t, duration, successor=[v1sq])

    interval_control: ClassVar[str | None] = "t"
    """At a fixed v0 and step size the feasible step times form an interval
    (:meth:`step_time_interval`): v1² = v0² + 2 x v0 sinh t - x² (4.11) and every row is monotone
    in sinh t."""

    def control_interval(self, state: Any, others: Any, lo: Any, hi: Any) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step_time_interval` in the engine's terms: ``state`` (..., 1), ``others`` the step
        sizes (..., 1), the successor in [lo, hi]."""
        return self.step_time_interval(np.asarray(state, float)[..., 0], np.asarray(others, float)[..., 0], lo, hi)

    def step_time_interval(self, v0: Any, x: Any, v1_lo: Any, v1_hi: Any) -> tuple[np.ndarray, np.ndarray]:
        """The step times t with which the step of size ``x`` from midstance speed ``v0`` meets
        every row (4.12, 4.13b, t >= t_min of 4.21) and lands at a midstance speed in
        [v1_lo, v1_hi]: the interval [t_lo, t_hi], t_lo > t_hi where there is none.

        Closed form (arrays broadcast): with s = sinh t, x⁻ = v0 s (4.10) and
        v1² = v0² + 2 x v0 s - x² (4.11), so each row is a bound on s: x⁻ <= x_max (4.12a),
        x⁻ <= x (4.12c), x - x_max <= x⁻ (4.12b), and v1² in [max(v1_lo², 0), v1_hi²].  Where
        v0 = 0 or x = 0 the rows and v1 do not depend on t: the interval is every t >= t_min or
        none.  A NaN input gives no interval (t_lo <= t_hi is then false)."""
        P = self.params
        v0, x, a, b = (np.asarray(z, float) for z in (v0, x, v1_lo, v1_hi))
        xm, finite = P.x_max, math.isfinite(P.l_max)
        with np.errstate(all="ignore"):
            bottom = np.maximum(np.sign(a) * a * a, 0.0)
            top = np.sign(b) * b * b
            d = 2 * x * v0
            s_lo = np.full(np.broadcast_shapes(v0.shape, x.shape, a.shape, b.shape), math.sinh(P.t_min))
            s_hi = np.full_like(s_lo, np.inf)
            s_hi = np.where(v0 > 0, np.minimum(s_hi, x / v0), s_hi)              # 4.12c
            if finite:
                s_hi = np.where(v0 > 0, np.minimum(s_hi, xm / v0), s_hi)         # 4.12a
                s_lo = np.where(v0 > 0, np.maximum(s_lo, (x - xm) / v0), s_lo)   # 4.12b
            s_lo = np.where(d > 0, np.maximum(s_lo, (bottom - v0 * v0 + x * x) / d), s_lo)
            s_hi = np.where(d > 0, np.minimum(s_hi, (top - v0 * v0 + x * x) / d), s_hi)
            still = v0 * v0 - x * x                  # v1² where it does not depend on t
            ok = (v0 >= 0) & (x >= 0) & ((d > 0) | ((still >= bottom) & (still <= top)))
            if finite:
                ok &= (x <= 2 * xm) & ((v0 > 0) | (x <= xm))
            t_lo, t_hi = np.arcsinh(s_lo), np.arcsinh(s_hi)
            t_hi = np.where(ok & ~np.isnan(t_lo) & ~np.isnan(t_hi), t_hi, -np.inf)
        t_lo, t_hi = np.broadcast_arrays(t_lo, t_hi)
        return t_lo, t_hi

    # -- closed-form helpers ------------------------------------------------------------------
    def step_time_for(self, v0: Any, x: Any, v1: Any) -> np.ndarray:
        """The step time t that maps (v0, x) to v1, solving 4.11 for t."""
        v0, x, v1 = (np.asarray(a, dtype=float) for a in (v0, x, v1))
        with np.errstate(all="ignore"):
            return np.arcsinh((v1 * v1 - v0 * v0 + x * x) / (2 * v0 * x))

    def collision_states(self, v0: Any, x: Any, t: Any) -> dict[str, np.ndarray]:
        """Phase just before and after heel strike: x⁻, ẋ⁻, x⁺, ẋ⁺ (eqs 4.4, 4.5)."""
        v0, x, t = (np.asarray(a, dtype=float) for a in (v0, x, t))
        xm, xd = v0 * np.sinh(t), v0 * np.cosh(t)
        return {"x_minus": xm, "xdot_minus": xd, "x_plus": xm - x, "xdot_plus": xd}

    @staticmethod
    def energy(xh: Any, xdot: Any) -> np.ndarray:
        """Orbital energy H = ẋ²/2 - x²/2 (Sec. 4.1.2), conserved between heel strikes."""
        return 0.5 * np.asarray(xdot) ** 2 - 0.5 * np.asarray(xh) ** 2


# -- closed-form region boundaries (thesis 4.15, 4.18, 4.23), the NLP engine's cross-checks ------
def one_step_band_4_15(v0: float, vt: float, x_max: float, t_min: float = 0.0
                            ) -> tuple[float, float]:
    """Band of C̄_1^x of the LIP (eqs 4.15a-e from 4.11-4.12, with t >= t_min): NaN if empty."""
    with np.errstate(invalid="ignore"):
        a = np.sqrt(x_max**2 - vt**2 + v0**2)     # 4.12a: x in [xm - a, xm + a]
        b = np.sqrt(x_max**2 + vt**2 - v0**2)     # 4.12b: x in [xm - b, xm + b]
    lo = max(np.sqrt(max(vt**2 - v0**2, 0)),      # 4.12c
             np.sqrt(max(v0**2 - vt**2, 0)),      # t >= 0 (4.12e)
             x_max - a, x_max - b)
    hi = min(x_max + a, x_max + b)
    if t_min > 0:  # sinh t >= sinh t_min: x² - 2 v0 sinh(t_min) x + vt² - v0² >= 0
        k = v0 * np.sinh(t_min)
        disc = k**2 - vt**2 + v0**2
        if disc > 0:
            r = k + np.sqrt(disc)
            lo = max(lo, r) if k - np.sqrt(disc) <= lo else lo
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
        return (np.nan, np.nan)
    return float(lo), float(hi)


def inf_step_time_4_18(v0: np.ndarray, x_max: float) -> np.ndarray:
    """Top of C̄_∞^t (eq. 4.18c): t = asinh(x_max / v0)."""
    return np.arcsinh(x_max / np.asarray(v0))


def velocity_bound_4_23(x_max: float, t_min: float) -> float:
    """Right end of C_∞ of the LIP with t >= t_min (eq. 4.23)."""
    return x_max / np.sinh(t_min)
