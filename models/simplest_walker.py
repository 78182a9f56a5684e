"""The passive simplest walker (Garcia et al. 1998; foot mass -> 0, non-dimensional; thesis Sec.
3.3, App. A).

θ is the stance-leg angle from the slope normal, φ the angle between the legs, γ the slope:
θ'' = sin(θ - γ), φ'' = θ'' + θ'² sin φ - cos(θ - γ) sin φ.  Heel strike when φ - 2θ = 0 with the
stance leg past the normal (θ < 0), crossing upwards; the downward crossing near φ = 0 mid-step is
the swing foot scuffing and is ignored; then θ⁺ = -θ⁻, φ⁺ = -2θ⁻, θ'⁺ = cos(2θ⁻) θ'⁻, φ'⁺ = cos(2θ⁻)(1 - cos 2θ⁻) θ'⁻.
The step map acts on the state just after heel strike (θ, θ'); there are no controls.

Two integrators behind one :meth:`SimplestWalker.step`: ``method="ode"`` (scipy's solve_ivp with
events, the reference) and ``method="rk4"``, a vectorised fixed-step RK4 with event location by
cubic Hermite interpolation, for basins on grids (agreement tested).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ..errors import ParameterError
from .base import Box, FailureReason, Model, Row, StepResult, check_limit

__all__ = ["SimplestWalker", "WalkerParams", "WalkerFailure", "WalkerStep"]


class WalkerFailure(FailureReason):
    SUCCESS = 0, "no failure"
    FELL_FORWARD = 1, "falls forward: the hip reaches the ground (|θ - γ| >= π/2)"
    FELL_BACKWARD = 2, "falls backward: the stance leg turns back before heel strike"
    NO_HEEL_STRIKE = 3, "no heel strike within the time limit"


@dataclasses.dataclass(frozen=True, kw_only=True)
class WalkerParams:
    """Slope γ (radians), 0 < γ < π/4."""

    slope: float = 0.009

    def __post_init__(self) -> None:
        g = check_limit("slope", self.slope, low=0.0, strict=True, allow_inf=False)
        if g >= math.pi / 4:
            raise ParameterError(f"slope must be > 0 and < π/4, got {self.slope!r}", parameter='slope', allowed='> 0 and < π/4')
        object.__setattr__(self, "slope", g)


@dataclasses.dataclass(frozen=True)
class WalkerStep(StepResult):
    """:class:`StepResult` of the walker (``step_time`` and ``duration`` are the step period),
    with the pre-collision state (θ⁻, θ'⁻) and θ' at midstance (θ = γ)."""

    pre_collision: np.ndarray | None = None
    midstance_velocity: np.ndarray | None = None

    @property
    def period(self) -> np.ndarray:
        return self.duration


def _rhs(y: np.ndarray, g: float) -> np.ndarray:
    th, thd, ph, phd = y
    thdd = np.sin(th - g)
    return np.array([thd, thdd, phd, thdd + thd**2 * np.sin(ph) - np.cos(th - g) * np.sin(ph)])


def collision(theta: Any, thetadot: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The heel-strike transition (θ⁺, θ'⁺, φ⁺, φ'⁺) from (θ⁻, θ'⁻)."""
    th, thd = np.asarray(theta, float), np.asarray(thetadot, float)
    c = np.cos(2 * th)
    return -th, c * thd, -2 * th, c * (1 - c) * thd


class SimplestWalker(Model):
    """The step map of the simplest walker on slope γ (see module docstring), on the common model
    protocol: state (θ, θ') just after heel strike, no controls."""

    name: ClassVar[str] = "simplest_walker"
    state_names: ClassVar[tuple[str, ...]] = ("theta", "thetadot")
    control_names: ClassVar[tuple[str, ...]] = ()
    Failure: ClassVar[type[FailureReason]] = WalkerFailure
    Params: ClassVar[type] = WalkerParams
    params: WalkerParams

    @property
    def slope(self) -> float:
        return self.params.slope

    @property
    def state_box(self) -> Box:
        return Box(self.state_names, (-math.pi / 2, -math.inf), (math.pi / 2, math.inf))

    @property
    def control_box(self) -> Box:
        return Box((), (), ())

    @property
    def rows(self) -> tuple[Row, ...]:
        """Path conditions of the step (checked along the integration, not in closed form)."""
        F = WalkerFailure
        return (Row("hip_above_ground", F.FELL_FORWARD), Row("moves_forward", F.FELL_BACKWARD),
                Row("heel_strike", F.NO_HEEL_STRIKE))

    @staticmethod
    def start(theta: Any, thetadot: Any) -> np.ndarray:
        """Full state just after heel strike: φ = 2θ, φ' = (1 - cos 2θ) θ' (from the transition)."""
        th, thd = np.asarray(theta, float), np.asarray(thetadot, float)
        return np.array([th, thd, 2 * th, (1 - np.cos(2 * th)) * thd])

    def step(self, state: Any, control: Any = None, *, tol: float = 0.0, method: str = "ode",
             dt: float = 0.005, t_max: float | None = None) -> WalkerStep:
        """Steps from post-collision states ``(..., 2)`` = (θ, θ'); ``control`` must be empty.

        ``method="ode"``: solve_ivp (rtol = atol = 1e-12) with events, one state at a time (the
        reference; ``t_max`` default 20).  ``method="rk4"``: all states at once by fixed-step RK4
        with step ``dt`` (``t_max`` default 12)."""
        s = np.asarray(state, float)
        if s.shape[-1:] != (2,):
            raise ParameterError(f"state must be (theta, thetadot) on the last axis, got shape {s.shape}",
                                 parameter='state', allowed='(theta, thetadot) on the last axis')
        if control is not None and np.size(control) != 0:
            raise ParameterError("the simplest walker has no controls", parameter='controls')
        if method == "rk4":
            return self._step_rk4(s[..., 0], s[..., 1], dt=dt, t_max=12.0 if t_max is None else t_max)
        if method != "ode":
            raise ParameterError(f"method must be 'ode' or 'rk4', got {method!r}", parameter='method', allowed="'ode' or 'rk4'")
        flat = s.reshape(-1, 2)
        parts = [self._step_ode(float(a), float(b), 20.0 if t_max is None else t_max) for a, b in flat]
        lead = s.shape[:-1]
        nxt, pre = (np.array([p[k] for p in parts]).reshape(lead + (2,)) for k in (0, 3))
        fail, period, mid = (np.array([p[k] for p in parts]).reshape(lead) for k in (1, 2, 4))
        return WalkerStep(nxt, fail.astype(np.int16), period, period.copy(), WalkerFailure, None, pre, mid)

    def _step_ode(self, theta: float, thetadot: float, t_max: float
                  ) -> tuple[np.ndarray, int, float, np.ndarray, float]:
        """One step with solve_ivp: (next state, failure code, period, pre-collision, midstance θ')."""
        g = self.slope
        y0 = self.start(theta, thetadot)
        opts = dict(method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
        ground = lambda t, y: math.cos(y[0] - g)
        ground.terminal = True  # type: ignore[attr-defined]  # solve_ivp event attribute
        back = lambda t, y: y[1]                      # θ' turns positive: falls backward
        back.terminal, back.direction = True, 1  # type: ignore[attr-defined]  # solve_ivp event attributes
        past = lambda t, y: y[0]                      # phase 1: until the stance leg is past the normal
        past.terminal, past.direction = True, -1  # type: ignore[attr-defined]  # solve_ivp event attributes
        sol = solve_ivp(lambda t, y: _rhs(y, g), (0, t_max), y0, events=(past, ground, back), **opts)
        mid = self._midstance(sol, g)
        nan2 = np.full(2, np.nan)

        def failed(sol: Any) -> int:
            return int(WalkerFailure.FELL_FORWARD if sol.t_events[1].size else (
                WalkerFailure.FELL_BACKWARD if sol.t_events[2].size else WalkerFailure.NO_HEEL_STRIKE))

        if not sol.t_events[0].size:
            return nan2, failed(sol), math.nan, nan2, mid
        t1 = sol.t_events[0][0]
        strike = lambda t, y: y[2] - 2 * y[0]         # phase 2: heel strike, crossing upwards
        strike.terminal, strike.direction = True, 1  # type: ignore[attr-defined]  # solve_ivp event attributes
        sol = solve_ivp(lambda t, y: _rhs(y, g), (t1, t_max), sol.y_events[0][0],
                        events=(strike, ground, back), **opts)
        if sol.t_events[0].size:
            t = sol.t_events[0][0]
            th, thd = sol.y_events[0][0][:2]
            nth, nthd, _, _ = collision(th, thd)
            return np.array([nth, nthd]), 0, float(t), np.array([th, thd]), mid
        return nan2, failed(sol), math.nan, nan2, mid

    @staticmethod
    def _midstance(sol: Any, g: float) -> float:
        """θ' when the stance leg passes the vertical (θ = γ); NaN if it does not."""
        t, th = sol.t, sol.y[0]
        k = np.flatnonzero(np.diff(np.sign(th - g)) != 0)
        if len(k) == 0:
            return float("nan")
        f = lambda s: sol.sol(s)[0] - g
        tm = brentq(f, t[k[0]], t[k[0] + 1], xtol=1e-14)
        return float(sol.sol(tm)[1])

    def _step_rk4(self, theta: np.ndarray, thetadot: np.ndarray, *, dt: float, t_max: float) -> WalkerStep:
        """Vectorised step: fixed-step RK4 over all states at once; heel strike located inside the
        step where φ - 2θ changes sign (past the scuffing angle) by cubic Hermite interpolation and
        bisection."""
        g = self.slope
        th0, thd0 = np.broadcast_arrays(np.asarray(theta, float), np.asarray(thetadot, float))
        shape = th0.shape
        y = self.start(th0.ravel(), thd0.ravel())
        n = y.shape[1]
        alive = np.ones(n, bool)
        failure = np.zeros(n, np.int8)
        out = np.full((2, n), np.nan)
        pre = np.full((2, n), np.nan)
        period = np.full(n, np.nan)
        mid = np.full(n, np.nan)
        t = 0.0
        f = _rhs(y, g)
        while alive.any() and t < t_max:
            idx = np.flatnonzero(alive)
            ya, fa = y[:, idx], f[:, idx]
            k2 = _rhs(ya + 0.5 * dt * fa, g)
            k3 = _rhs(ya + 0.5 * dt * k2, g)
            k4 = _rhs(ya + dt * k3, g)
            yb = ya + dt / 6 * (fa + 2 * k2 + 2 * k3 + k4)
            fb = _rhs(yb, g)
            # midstance: θ crosses γ downwards
            cross = (ya[0] - g > 0) & (yb[0] - g <= 0)
            if cross.any():
                s = (ya[0, cross] - g) / (ya[0, cross] - yb[0, cross])
                mid[idx[cross]] = ya[1, cross] + s * (yb[1, cross] - ya[1, cross])
            ga, gb = ya[2] - 2 * ya[0], yb[2] - 2 * yb[0]
            hit = (yb[0] < 0) & (ga < 0) & (gb >= 0)           # upward crossing: heel strike
            fell = np.cos(yb[0] - g) <= 0
            backward = yb[1] > 0
            if hit.any():
                s = _hermite_root(ya[:, hit], fa[:, hit], yb[:, hit], fb[:, hit], dt)
                ys = _hermite(ya[:, hit], fa[:, hit], yb[:, hit], fb[:, hit], dt, s)
                rows = idx[hit]
                pre[:, rows] = ys[:2]
                nth, nthd, _, _ = collision(ys[0], ys[1])
                out[0, rows], out[1, rows] = nth, nthd
                period[rows] = t + s * dt
                alive[rows] = False
            bad = ~hit & (fell | backward)
            failure[idx[bad & fell]] = WalkerFailure.FELL_FORWARD
            failure[idx[bad & ~fell]] = WalkerFailure.FELL_BACKWARD
            alive[idx[bad]] = False
            y[:, idx], f[:, idx] = yb, fb
            t += dt
        failure[alive] = WalkerFailure.NO_HEEL_STRIKE
        r = lambda a: a.reshape(shape)
        return WalkerStep(np.stack([r(out[0]), r(out[1])], -1), r(failure).astype(np.int16), r(period),
                          r(period).copy(), WalkerFailure, None, np.stack([r(pre[0]), r(pre[1])], -1), r(mid))


def _hermite(ya: np.ndarray, fa: np.ndarray, yb: np.ndarray, fb: np.ndarray, h: float,
             s: np.ndarray) -> np.ndarray:
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * ya + h10 * h * fa + h01 * yb + h11 * h * fb


def _hermite_root(ya: np.ndarray, fa: np.ndarray, yb: np.ndarray, fb: np.ndarray, h: float,
                  iters: int = 50) -> np.ndarray:
    """s in [0, 1] where φ - 2θ of the Hermite interpolant vanishes (bisection)."""
    lo, hi = np.zeros(ya.shape[1]), np.ones(ya.shape[1])
    g_lo = ya[2] - 2 * ya[0]
    for _ in range(iters):
        m = 0.5 * (lo + hi)
        ym = _hermite(ya, fa, yb, fb, h, m)
        gm = ym[2] - 2 * ym[0]
        same = np.sign(gm) == np.sign(g_lo)
        lo, hi = np.where(same, m, lo), np.where(same, hi, m)
        g_lo = np.where(same, gm, g_lo)
    return 0.5 * (lo + hi)
