"""The point-foot LIP of Koolen et al.'s N-step capturability (IJRR 2012) as a step model: capture
regions as controllable regions of the goal "come to a stop" (thesis Sec. 2.6.5, Ch. 5).

Non-dimensional (ω = 1).  The Poincaré section is at touchdown; the state ``r`` is the
instantaneous capture point relative to the new stance foot.  During stance ṙ = r, so
r(t) = r0 e^t; a step of ground length ``s`` (|s| <= step_max) after the stance time ``t``
(t >= t_min = Δt_s) gives

    r1 = r0 e^t - s.

The robot has stopped when r = 0 (the capture point on the stance foot: it can stand there
forever), so C_0 = {0} and C_N is Koolen's N-step capture region.  Closed form (their Sec. 5 with
a point foot): C_N = [-d_N, d_N], d_0 = 0, d_N = (d_{N-1} + step_max) e^{-t_min}, so
d_∞ = step_max / (e^{t_min} - 1); :func:`capture_radius` evaluates it.  V_∞ = C_∞ (a state with
|r| > d_∞ diverges whatever the steps).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any, ClassVar

from ..errors import ParameterError
from .base import Box, Equations, FailureReason, Row, StepModel, check_limit

__all__ = ["LIPCapture", "CaptureFailure", "CaptureParams", "capture_radius"]


class CaptureFailure(FailureReason):
    SUCCESS = 0, "no failure"
    STATE = 1, "capture point outside the computed range |r| <= r_max"
    STEP_TOO_LONG = 2, "step longer than its limit: |s| <= step_max"
    STEP_TIME_LIMIT = 3, "stance time below its limit: t >= t_min"


@dataclasses.dataclass(frozen=True, kw_only=True)
class CaptureParams:
    """Step length limit ``step_max`` (Koolen's l_max), minimum stance time ``t_min`` > 0
    (their Δt_s; ω = 1), and the end ``r_max`` of the computed range of r (default: twice d_∞,
    or d_∞ + 1 if that is larger)."""

    step_max: float = 0.8
    t_min: float = 0.3
    r_max: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "step_max", check_limit("step_max", self.step_max, low=0.0, strict=True,
                                                         allow_inf=False))
        object.__setattr__(self, "t_min", check_limit("t_min", self.t_min, low=0.0, strict=True, allow_inf=False))
        if self.r_max is not None:
            object.__setattr__(self, "r_max", check_limit("r_max", self.r_max, low=0.0, strict=True,
                                                          allow_inf=False))
        elif not math.isfinite(self.range_end):
            t_low = math.log1p(2 * self.step_max / sys.float_info.max) * (1 + 1e-3)
            raise ParameterError(f"t_min must be >= {t_low:.3g} with step_max = {self.step_max:g}, got "
                                 f"{self.t_min:g}: the capture radius d_∞ = S/(e^T - 1) overflows",
                                 parameter='t_min', allowed=f'>= {t_low:.3g} with step_max = {self.step_max:g}')

    @property
    def range_end(self) -> float:
        """The computed range |r| <= r_max."""
        if self.r_max is not None:
            return self.r_max
        d_inf = capture_radius(math.inf, self.step_max, self.t_min)
        return max(2 * d_inf, d_inf + 1.0)   # inf where d_∞ overflows (refused at construction)


def capture_radius(n: float, step_max: float, t_min: float) -> float:
    """Koolen et al.'s d_N for the point-foot LIP (ω = 1): C_N = [-d_N, d_N].

    d_N = step_max e^{-t_min} (1 - e^{-N t_min}) / (1 - e^{-t_min}), the solution of
    d_N = (d_{N-1} + step_max) e^{-t_min}, d_0 = 0.

    Parameters
    ----------
    n : float
        The number of steps N >= 0 (``math.inf`` for d_∞ = step_max / (e^{t_min} - 1)).
    step_max : float
        The step-length limit (Koolen's l_max).
    t_min : float
        The minimum stance time Δt_s > 0.

    Returns
    -------
    float
        d_N.
    """
    # q (1 - q^N) / (1 - q) with q = e^{-t_min}, as (1 - e^{-N t_min}) / (e^{t_min} - 1) in expm1:
    # exact to rounding for a t_min so small that 1 - q is 0 (e.g. 1e-300), inf where it overflows
    head = 1.0 if math.isinf(n) else -math.expm1(-n * t_min)
    den = math.expm1(t_min)
    return step_max * head / den if den > 0 else math.inf


class LIPCapture(StepModel):
    """The point-foot LIP stepping to a stop: state r, controls step length s and stance time t."""

    name: ClassVar[str] = "lip-capture"
    state_names: ClassVar[tuple[str, ...]] = ("r",)
    control_names: ClassVar[tuple[str, ...]] = ("s", "t")
    Failure: ClassVar[type[FailureReason]] = CaptureFailure
    Params: ClassVar[type] = CaptureParams
    params: CaptureParams

    def range_limit_error(self, limit: float) -> ParameterError:
        """Why the state range |r| <= r_max exceeds ``limit`` (the regions engine's largest range)
        and which limit brings it inside: r_max = 2 d_∞ = 2 step_max / (e^t_min - 1) by default."""
        P = self.params
        if P.r_max is not None:
            return ParameterError(f"r_max must be <= {limit:g}, got {P.r_max:g}", parameter="r_max", allowed=f"<= {limit:g}")
        t_low = math.log1p(2 * P.step_max / limit) * (1 + 1e-3)   # rounded up: the value shown is enough
        return ParameterError(f"t_min must be >= {t_low:.3g} with step_max = {P.step_max:g}, got {P.t_min:g}: its capture "
                              f"radius d_∞ = S/(e^T - 1) = {P.range_end / 2:.3g} makes the computed range |r| <= 2 d_∞ "
                              f"exceed {limit:g}", parameter="t_min", allowed=f">= {t_low:.3g}")

    @property
    def state_box(self) -> Box:
        r = self.params.range_end
        return Box(self.state_names, (-r,), (r,))

    @property
    def control_box(self) -> Box:
        P = self.params
        return Box(self.control_names, (-P.step_max, P.t_min), (P.step_max, math.inf))

    @property
    def rows(self) -> tuple[Row, ...]:
        F = CaptureFailure
        return (Row("r_min", F.STATE), Row("r_max", F.STATE), Row("s_min", F.STEP_TOO_LONG),
                Row("s_max", F.STEP_TOO_LONG), Row("t_min", F.STEP_TIME_LIMIT))

    def _equations(self, ops: Any, state: Any, control: Any, *, timing: bool = True,
                   events: Any = ()) -> Equations:
        (r,) = state
        s, t = control
        P = self.params
        R = P.range_end
        r1 = r * ops.exp(t) - s
        rows = [-R - r, r - R, -P.step_max - s, s - P.step_max, P.t_min - t]
        return Equations([r1], rows, t, t)
