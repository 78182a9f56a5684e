"""Controller families for the 2D IP (thesis Sec. 6.2): absolute-value step size (6.10) with
optional different slopes, piecewise push-off (6.12), and general monotone piecewise-linear
curves.  Each is a frozen dataclass, vectorised in the state, with its parameter vector exposed
(``params`` / ``with_params``) for optimisation."""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np

from ..errors import ParameterError

__all__ = ["Curve", "AbsValueStepSize", "PiecewisePushoff", "PiecewiseLinear", "Controller"]


class Curve(Protocol):
    kind: str

    def __call__(self, v0: Any) -> np.ndarray: ...

    @property
    def params(self) -> dict[str, float]: ...


@dataclasses.dataclass(frozen=True, kw_only=True)
class AbsValueStepSize:
    """x = x* + α_left (v* - v0) for v0 < v*, x* + α_right (v0 - v*) above (eq. 6.10 when the
    slopes are equal)."""

    v_star: float
    x_star: float
    alpha_left: float
    alpha_right: float
    kind: str = "abs-value"

    def __post_init__(self) -> None:
        for name in ("alpha_left", "alpha_right"):
            if not np.isfinite(getattr(self, name)):
                raise ParameterError(f"{name} must be finite", parameter=name, allowed='finite')

    def __call__(self, v0: Any) -> np.ndarray:
        d = np.asarray(v0, float) - self.v_star
        return self.x_star + np.where(d < 0, -self.alpha_left * d, self.alpha_right * d)

    @property
    def params(self) -> dict[str, float]:
        return {"alpha_left": self.alpha_left, "alpha_right": self.alpha_right}

    def with_params(self, alpha_left: float, alpha_right: float) -> AbsValueStepSize:
        return dataclasses.replace(self, alpha_left=float(alpha_left), alpha_right=float(alpha_right))


@dataclasses.dataclass(frozen=True, kw_only=True)
class PiecewisePushoff:
    """p = max(min(p* - α_p (v0 - v*), p_0 - β_p v0), 0) (eq. 6.12)."""

    v_star: float
    p_star: float
    alpha_p: float
    p0: float
    beta_p: float
    kind: str = "piecewise-pushoff"

    def __call__(self, v0: Any) -> np.ndarray:
        v = np.asarray(v0, float)
        return np.maximum(np.minimum(self.p_star - self.alpha_p * (v - self.v_star),
                                     self.p0 - self.beta_p * v), 0.0)

    @property
    def params(self) -> dict[str, float]:
        return {"alpha_p": self.alpha_p, "p0": self.p0, "beta_p": self.beta_p}

    def with_params(self, alpha_p: float, p0: float, beta_p: float) -> PiecewisePushoff:
        return dataclasses.replace(self, alpha_p=float(alpha_p), p0=float(p0), beta_p=float(beta_p))


@dataclasses.dataclass(frozen=True, kw_only=True)
class PiecewiseLinear:
    """A piecewise-linear curve through (knots[i], values[i]); constant beyond the ends.
    ``monotone`` (+1, -1 or 0) is checked at construction."""

    knots: tuple[float, ...]
    values: tuple[float, ...]
    monotone: int = 0
    kind: str = "piecewise-linear"

    def __post_init__(self) -> None:
        k, v = np.asarray(self.knots, float), np.asarray(self.values, float)
        if k.shape != v.shape or len(k) < 2 or np.any(np.diff(k) <= 0):
            raise ParameterError("knots must be increasing and match values (at least two)",
                                 parameter='knots', allowed='increasing and match values (at least two)')
        if self.monotone and np.any(self.monotone * np.diff(v) < -1e-15):
            raise ParameterError("values are not monotone in the required direction", parameter='values')

    def __call__(self, v0: Any) -> np.ndarray:
        return np.interp(np.asarray(v0, float), self.knots, self.values)

    @property
    def params(self) -> dict[str, float]:
        return {f"y{i}": float(y) for i, y in enumerate(self.values)}


@dataclasses.dataclass(frozen=True)
class Controller:
    """A step-size curve u_x and a push-off curve u_p of the midstance velocity (eq. 6.4)."""

    step: Any
    push: Any

    def __call__(self, v0: Any) -> tuple[np.ndarray, np.ndarray]:
        return self.step(v0), self.push(v0)

    def to_json(self) -> dict[str, Any]:
        return {"kind": f"{self.step.kind}+{self.push.kind}",
                "params": {**self.step.params, **self.push.params}}
