"""Controller families with room to trade (thesis Sec. 6.2.5-6.2.6): each a frozen parameter
vector with bounds, evaluated in batches by :func:`~gaitsynth.synthesis.objectives.evaluate_objectives`.

- ``abs``: the absolute-value step size with two slopes, x = x* + α_L (v* - v0)_+ + α_R (v0 - v*)_+
  (eq. 6.10 with α_L = α_R), and the thesis push-off (6.12, tuning 6.13);
- ``pwl:K``: a piecewise-linear step size through (v*, x*) and K free knots spread over the design
  range, with the thesis push-off;
- ``abs+pushoff``: the two-slope step size and the piecewise push-off (6.12) with α_p, p_0, β_p free
  (so the breakpoint p* - α_p (v - v*) = p_0 - β_p v is free too).

Every member passes through the nominal gait's step size; a push-off that does not give p* at v*
leaves the nominal gait and is infeasible in the objectives.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import ParameterError, check_int
from .controllers import AbsValueStepSize, Controller, PiecewiseLinear, PiecewisePushoff

__all__ = ["ControllerFamily", "controller_family", "FAMILIES", "ALPHA_BOX", "PUSHOFF_BOX"]

FAMILIES = ("abs", "pwl:K", "abs+pushoff")
ALPHA_BOX = (0.0, 1.5)
"""Bounds of the slopes α_L, α_R of the two-slope step size (the design range's steps stay
below x_max = 0.9 at α = 0.9; larger slopes leave C̄_∞^x there)."""
PUSHOFF_BOX = {"alpha_p": (0.0, 3.0), "p0": (0.0, 0.3), "beta_p": (0.0, 1.0)}
"""Bounds of the push-off parameters of eq. 6.12."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class ControllerFamily:
    """A controller family: parameter names and box, the nominal gait it passes through, the
    knots of ``pwl:K`` and the fixed push-off of ``abs`` and ``pwl:K``."""

    name: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    v_star: float
    x_star: float
    p_star: float
    push: PiecewisePushoff
    knots: tuple[float, ...] = ()

    @property
    def dim(self) -> int:
        return len(self.names)

    def check(self, theta: Any) -> np.ndarray:
        """``theta`` as an (n, dim) array (one vector: n = 1)."""
        t = np.atleast_2d(np.asarray(theta, float))
        if t.shape[1] != self.dim or not np.isfinite(t).all():
            raise ParameterError(f"theta must be finite vectors of {self.dim} parameters ({', '.join(self.names)})",
                                 parameter='theta', allowed=f"finite vectors of {self.dim} parameters ({', '.join(self.names)})")
        return t

    def _pushes(self, t: np.ndarray, V: np.ndarray) -> np.ndarray:
        ap: Any
        p0: Any
        bp: Any
        if self.name == "abs+pushoff":
            ap, p0, bp = (t[:, k, None] for k in (2, 3, 4))
        else:
            ap, p0, bp = self.push.alpha_p, self.push.p0, self.push.beta_p
        return np.maximum(np.minimum(self.p_star - ap * (V - self.v_star), p0 - bp * V), 0.0)

    def _steps(self, t: np.ndarray, V: np.ndarray) -> np.ndarray:
        if self.name != "pwl":
            d = V - self.v_star
            return self.x_star + np.where(d < 0, -t[:, 0, None] * d, t[:, 1, None] * d)
        k, y = self._nodes(t)
        j = np.clip(np.searchsorted(k, V, side="right") - 1, 0, len(k) - 2)
        w = np.clip((V - k[j]) / (k[j + 1] - k[j]), 0.0, 1.0)
        rows = np.arange(len(t))[:, None]
        return (1 - w) * y[rows, j] + w * y[rows, j + 1]

    def _nodes(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = np.asarray(self.knots, float)
        at = int(np.searchsorted(k, self.v_star))
        return np.insert(k, at, self.v_star), np.insert(t, at, self.x_star, axis=1)

    def controls(self, theta: Any) -> Any:
        """The batch of the controllers ``theta`` (n, dim) as one function V (n, m) -> (X, P)."""
        t = self.check(theta)

        def controls(V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            V = np.asarray(V, float)
            return self._steps(t, V), self._pushes(t, V)
        return controls

    def controller(self, theta: Any) -> Controller:
        """The member with parameters ``theta`` as a :class:`Controller`."""
        t = self.check(theta)[0]
        if self.name == "pwl":
            k, y = self._nodes(t[None, :])
            step: Any = PiecewiseLinear(knots=tuple(float(a) for a in k), values=tuple(float(a) for a in y[0]))
        else:
            step = AbsValueStepSize(v_star=self.v_star, x_star=self.x_star, alpha_left=float(t[0]),
                                    alpha_right=float(t[1]))
        push = self.push if self.name != "abs+pushoff" else dataclasses.replace(
            self.push, alpha_p=float(t[2]), p0=float(t[3]), beta_p=float(t[4]))
        return Controller(step, push)

    def params(self, theta: Any) -> dict[str, float]:
        return {n: float(a) for n, a in zip(self.names, self.check(theta)[0])}

    def member(self, controller: Controller) -> np.ndarray | None:
        """The parameters of ``controller`` if it belongs to the family (None otherwise)."""
        step, push = controller.step, controller.push
        if self.name == "pwl" or not isinstance(step, AbsValueStepSize) or not isinstance(push, PiecewisePushoff):
            return None
        theta = [step.alpha_left, step.alpha_right]
        if self.name == "abs+pushoff":
            theta += [push.alpha_p, push.p0, push.beta_p]
        elif push != self.push:
            return None
        return np.asarray(theta, float)

    def sample(self, count: int, seed: int = 0) -> np.ndarray:
        """``count`` parameter vectors spread over the box: a grid for two parameters (the
        smallest square grid with at least ``count`` nodes), a Latin hypercube sample else."""
        count = check_int("count", count, 1)
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        if self.dim == 2:
            k = int(np.ceil(np.sqrt(count)))
            a, b = np.meshgrid(np.linspace(lo[0], hi[0], k), np.linspace(lo[1], hi[1], k), indexing="ij")
            return np.c_[a.ravel(), b.ravel()]
        from scipy.stats import qmc
        u = qmc.LatinHypercube(d=self.dim, seed=seed).random(count)
        return lo + (hi - lo) * u


def controller_family(ctx: Any, spec: str, v_range: tuple[float, float] = (0.02, 0.8)) -> ControllerFamily:
    """The family ``spec`` around the nominal gait of ``ctx``, with the thesis push-off
    (6.12-6.13) where it is fixed.

    ``pwl:K`` places its K knots evenly over the design range ``v_range`` ∩ C_∞ (a knot at v* is
    dropped: the curve passes through (v*, x*) anyway) and bounds each knot's step size by
    C̄_∞^x there (its lower and upper boundary curves).

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions.
    spec : str
        ``abs``, ``pwl:K`` (2 <= K <= 12) or ``abs+pushoff``.
    v_range : (float, float)
        Design range of velocities (for the knots of ``pwl:K``).

    Returns
    -------
    ControllerFamily

    Raises
    ------
    ParameterError
        For an unknown spec or K outside 2..12.
    """
    from .design import thesis_controller
    g = ctx.gait
    push = thesis_controller(ctx, alpha=0.0).push
    base = dict(v_star=float(g.v), x_star=float(g.x), p_star=float(g.p), push=push)
    a_lo, a_hi = ALPHA_BOX
    if spec == "abs":
        return ControllerFamily(name="abs", names=("alpha_left", "alpha_right"), lower=(a_lo, a_lo),
                                upper=(a_hi, a_hi), **base)
    if spec == "abs+pushoff":
        names = ("alpha_left", "alpha_right", *PUSHOFF_BOX)
        return ControllerFamily(name="abs+pushoff", names=names,
                                lower=(a_lo, a_lo, *(b[0] for b in PUSHOFF_BOX.values())),
                                upper=(a_hi, a_hi, *(b[1] for b in PUSHOFF_BOX.values())), **base)
    if spec.startswith("pwl:"):
        try:
            K = int(spec[4:])
        except ValueError:
            K = -1
        if not 2 <= K <= 12:
            raise ParameterError(f"family pwl:K needs an integer K in 2..12, got {spec!r}", parameter='family')
        lo, hi = ctx.c_inf.bounds
        a, b = max(lo, v_range[0]), min(hi, v_range[1])
        knots = np.linspace(a, b, K)
        knots = knots[np.abs(knots - g.v) > 1e-3]
        env_lo, env_hi = ctx.step_region.envelope()
        ylo = np.interp(knots, ctx.step_region.v0, env_lo)
        yhi = np.interp(knots, ctx.step_region.v0, env_hi)
        return ControllerFamily(name="pwl", names=tuple(f"x_at_{k:.3f}" for k in knots),
                                lower=tuple(float(y) for y in ylo), upper=tuple(float(y) for y in yhi),
                                knots=tuple(float(k) for k in knots), **base)
    raise ParameterError(f"family must be one of abs, pwl:K (K in 2..12), abs+pushoff; got {spec!r}",
                         parameter='family', allowed='one of abs, pwl:K (K in 2..12), abs+pushoff')
