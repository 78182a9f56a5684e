"""Objectives on the extended plane of a model with a nominal gait (thesis Sec. 6.2, App. D.3):
convergence ν (6.5), ν_x (6.6), ν_p (6.11); robustness margins to region boundaries; the
per-step total cost of transport c_1 (D.6) and its minimum over push-offs."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import GaitsynthError
from ..models import IP2D, NominalGait
from ..regions.sets import ExtendedRegion

__all__ = ["pushoff_interval", "relative_error", "best_relative_error", "TCOTConstants",
           "step_energy", "tcot_step", "min_tcot", "signed_distance", "boundary_polyline"]


def pushoff_interval(model: IP2D, v0: Any, x: Any, *, p_cap: float = 1.5, scan: int = 129,
                     iters: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """The interval [p_lo, p_hi] of push-offs with a successful step at (v0, x), vectorised.

    Every push-off constraint of the IP is monotone in p (3.15a, 3.15c and the push-off limit
    bound it from above, reaching the next midstance from below), so the feasible set is an
    interval: a scan finds a feasible p and bisection refines both ends to ~1e-15.  NaN where no
    push-off works."""
    v0, x = np.broadcast_arrays(np.asarray(v0, float), np.asarray(x, float))
    shape = v0.shape
    v, xx = v0.ravel(), x.ravel()
    hi_box = min(model.control_box.hi[1], p_cap)
    grid = np.linspace(0.0, hi_box, scan)
    ok = model.step(np.repeat(v, scan)[:, None], np.c_[np.repeat(xx, scan), np.tile(grid, len(v))],
                    timing=False).ok.reshape(len(v), scan)
    has = ok.any(1)
    k = np.argmax(ok, 1)
    p_in = grid[k]

    def feasible(p: np.ndarray) -> np.ndarray:
        return model.step(v[:, None], np.c_[xx, p], timing=False).ok

    def bisect(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # a feasible, b infeasible
        for _ in range(iters):
            m = 0.5 * (a + b)
            f = feasible(m)
            a, b = np.where(f, m, a), np.where(f, b, m)
        return a

    lo = np.where(feasible(np.zeros_like(v)), 0.0, bisect(p_in, np.zeros_like(v)))
    top = np.full_like(v, hi_box)
    hi = np.where(feasible(top), top, bisect(p_in, top))
    lo, hi = np.where(has, lo, np.nan), np.where(has, hi, np.nan)
    return lo.reshape(shape), hi.reshape(shape)


def relative_error(model: IP2D, gait: NominalGait, v0: Any, x: Any, p: Any) -> np.ndarray:
    """ν = |v1 - v*| / |v0 - v*| (eq. 6.5); NaN where the step fails or v0 = v*."""
    v0, x, p = np.broadcast_arrays(*(np.asarray(a, float) for a in (v0, x, p)))
    r = model.step(v0.ravel()[:, None], np.c_[x.ravel(), p.ravel()], timing=False)
    with np.errstate(all="ignore"):
        nu = np.abs(r.next_state[:, 0] - gait.v) / np.abs(v0.ravel() - gait.v)
    return np.where(np.abs(v0.ravel() - gait.v) > 0, nu, np.nan).reshape(v0.shape)


def best_relative_error(model: IP2D, gait: NominalGait, v0: Any, x: Any) -> np.ndarray:
    """ν_x = min over viable push-offs of ν (eq. 6.6).  The successor grows with p (the map is
    increasing in p), so the best p is the dead-beat push-off clipped to the viable interval."""
    v0, x = np.broadcast_arrays(np.asarray(v0, float), np.asarray(x, float))
    lo, hi = pushoff_interval(model, v0, x)
    with np.errstate(all="ignore"):
        p = np.clip(model.pushoff_for(v0, x, gait.v), lo, hi)
    return relative_error(model, gait, v0, x, p)


@dataclasses.dataclass(frozen=True, kw_only=True)
class TCOTConstants:
    """Ranger's energy constants of App. D.3 (defaults): mass, leg length, electrical overhead
    power, foot-flip work per step, gravity."""

    mass: float = 9.91
    leg: float = 0.96
    overhead_power: float = 5.15
    foot_flip: float = 1.06
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if not getattr(self, f.name) > 0:
                raise GaitsynthError(f"{f.name} must be > 0")


def step_energy(p: Any, duration: Any, c: TCOTConstants | None = None) -> np.ndarray:
    """Energy of one step, E_flip + P_fixed sqrt(l/g) T_st + ½ M g l p² (the numerator of D.6;
    ``duration`` non-dimensional)."""
    c = c or TCOTConstants()
    mgl = c.mass * c.gravity * c.leg
    seconds = np.sqrt(c.leg / c.gravity) * np.asarray(duration, float)
    return c.foot_flip + c.overhead_power * seconds + 0.5 * mgl * np.asarray(p, float) ** 2


def tcot_step(x: Any, p: Any, duration: Any, c: TCOTConstants | None = None) -> np.ndarray:
    """c_1 = (E_flip + P_fixed sqrt(l/g) T_st + ½ M g l p²) / (M g l x_st) (eq. D.6)."""
    c = c or TCOTConstants()
    return step_energy(p, duration, c) / (c.mass * c.gravity * c.leg * np.asarray(x, float))


def min_tcot(model: IP2D, gait: NominalGait, v0: Any, x: Any, *, samples: int = 201,
             c: TCOTConstants | None = None) -> np.ndarray:
    """c_1^min: the smallest c_1 over viable push-offs that bring the velocity closer to v*
    (|v1 - v*| <= |v0 - v*|, App. D.3, Fig. D.2), on ``samples`` push-offs per point."""
    v0, x = np.broadcast_arrays(np.asarray(v0, float), np.asarray(x, float))
    lo, hi = pushoff_interval(model, v0, x)
    t = np.linspace(0, 1, samples)
    P = lo.ravel()[:, None] + (hi - lo).ravel()[:, None] * t
    V = np.repeat(v0.ravel(), samples)
    X = np.repeat(x.ravel(), samples)
    r = model.step(V[:, None], np.c_[X, P.ravel()])
    closer = np.abs(r.next_state[:, 0] - gait.v) <= np.abs(V - gait.v) + 1e-12
    cost = np.where(r.ok & closer, tcot_step(X, P.ravel(), r.duration, c), np.inf).reshape(-1, samples)
    best = cost.min(1)
    return np.where(np.isfinite(best), best, np.nan).reshape(v0.shape)


def boundary_polyline(region: ExtendedRegion) -> np.ndarray:
    """The closed boundary of a single-band extended region as a polyline (K, 2) of (v0, u):
    the lower envelope left to right, then the upper envelope back."""
    lo, hi = region.envelope()
    ok = ~np.isnan(lo)
    v = region.v0[ok]
    return np.r_[np.c_[v, lo[ok]], np.c_[v[::-1], hi[ok][::-1]], [[v[0], lo[ok][0]]]]


def signed_distance(points: np.ndarray, region: ExtendedRegion, *, scale: tuple[float, float] = (1.0, 1.0),
                    curves_only: bool = True) -> np.ndarray:
    """Distance from (v0, u) points to the boundary of ``region`` in the metric with the given
    axis scales, positive inside, negative outside (membership by the region's bands).

    With ``curves_only`` (default) only the lower and upper boundary curves count, not the
    closing segments at the ends of the state range: a controller sets the control, not the
    state (the thesis' margin, Sec. 6.2.3)."""
    if curves_only:
        lo, hi = region.envelope()
        ok = ~np.isnan(lo)
        segs = [np.c_[region.v0[ok], lo[ok]], np.c_[region.v0[ok], hi[ok]]]
        a = np.concatenate([q[:-1] for q in segs]) / np.asarray(scale)
        b = np.concatenate([q[1:] for q in segs]) / np.asarray(scale)
    else:
        poly = boundary_polyline(region) / np.asarray(scale)
        a, b = poly[:-1], poly[1:]
    pts = np.atleast_2d(points) / np.asarray(scale)
    ab = b - a
    L = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    t = np.clip(((pts[:, None, :] - a) * ab).sum(-1) / L, 0, 1)
    proj = a + t[..., None] * ab
    d = np.sqrt(((pts[:, None, :] - proj) ** 2).sum(-1)).min(1)
    raw = np.atleast_2d(points)
    inside = region.contains(raw[:, 0], raw[:, 1], tol=1e-12)
    return np.where(inside, d, -d)
