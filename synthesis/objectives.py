"""Objectives on the extended plane of a model with a nominal gait (thesis Sec. 6.2, App. D.3):
convergence ν (6.5), ν_x (6.6), ν_p (6.11); robustness margins to region boundaries; the
per-step total cost of transport c_1 (D.6) and its minimum over push-offs.

The objectives a controller design trades (:data:`OBJECTIVES`: margin, step sizes, ν, ν_x, steps
to settle, TCOT, guaranteed tolerances) are each defined once here and computed for a batch of
controllers at once by :func:`evaluate_objectives`; a controller that fails where an objective
needs it is infeasible, never skipped."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import GaitsynthError, ParameterError
from ..models import IP2D, NominalGait
from ..regions.sets import ExtendedRegion

__all__ = ["pushoff_interval", "relative_error", "best_relative_error", "TCOTConstants",
           "step_energy", "tcot_step", "min_tcot", "signed_distance", "boundary_polyline", "Objective",
           "OBJECTIVES", "DEFAULT_OBJECTIVES", "check_objectives", "ObjectiveSettings", "ObjectiveValues",
           "design_samples", "closed_loop", "evaluate_objectives", "single_controls"]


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
                raise ParameterError(f"{f.name} must be > 0", parameter=f.name, allowed='> 0')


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


# --------------------------------------------------------------------------------------------
# The objectives of a controller design (Sec. 6.2.3-6.2.5, 6.3, App. D), each named once
# --------------------------------------------------------------------------------------------

Controls = Any
"""A batch of controllers as one function: ``controls(V)`` with V of shape (n, m), row i the
velocities given to controller i, returns the step sizes and push-offs (X, P), both (n, m)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Objective:
    """One objective of a controller design: its name, sense (+1 maximised, -1 minimised), the
    tolerance within which two values count as equal (duplicates, dominance on the front, the
    brute-force check), and what it is (with the thesis equation it comes from).

    The tolerances are below what a designer could tell apart and above the numbers' own
    resolution: 5e-4 in margin and step size (under 1% of the two-slope front's ranges, 0.08
    and 0.1; the margin moves by about 1e-5 between region resolutions 201 and 401), 1e-3 in
    ν, 1e-5 in TCOT (under 1% of its range along the front), half a step in steps to settle,
    twice the guaranteed tolerances' bisection tolerance."""

    name: str
    sense: int
    tol: float
    label: str
    description: str


OBJECTIVES: dict[str, Objective] = {o.name: o for o in (
    Objective(name="margin", sense=1, tol=5e-4, label="worst-case margin to the boundary of $\\bar C_\\infty^x$",
              description="smallest Euclidean distance of (v0, u_x(v0)) to the lower and upper boundary curves of "
                          "C̄_∞^x over the design samples (Sec. 6.2.3, eq. 6.8)"),
    Objective(name="step_max", sense=-1, tol=5e-4, label="largest step $x_{st}$",
              description="largest step size u_x(v0) over the design samples (goal (ii) of Sec. 6.2.5)"),
    Objective(name="step_mean", sense=-1, tol=5e-4, label="mean step $x_{st}$",
              description="mean step size u_x(v0) over the design samples (goal (ii) of Sec. 6.2.5)"),
    Objective(name="nu", sense=-1, tol=1e-3, label=r"worst-case $\nu$ (6.5)",
              description="largest relative error ν (6.5) of the closed loop, with the controller's own push-off, "
                          "over the design samples; a failing step or ν >= 1 makes the controller infeasible"),
    Objective(name="nu_x", sense=-1, tol=1e-3, label=r"worst-case $\nu_x$ (6.6)",
              description="largest ν_x (6.6, best viable push-off for the controller's step size) over the design "
                          "samples; no viable push-off makes the controller infeasible"),
    Objective(name="steps_5", sense=-1, tol=0.5, label="steps to within 5% of $v^*$",
              description="largest number of closed-loop steps from a design sample until |v - v*| <= 5% of v*; "
                          "a failure or not reaching it within settle_steps makes the controller infeasible"),
    Objective(name="tcot", sense=-1, tol=1e-5, label="mean recovery TCOT (D.6)",
              description="mean total cost of transport (D.6) of the noise-free recovery runs; a failed run makes "
                          "the controller infeasible"),
    Objective(name="tcot_nominal", sense=-1, tol=1e-6, label="nominal TCOT (D.6)",
              description="c_1 (D.6) of the controller's step at v* (the same for every controller through the "
                          "nominal gait)"),
    *(Objective(name=f"guaranteed_{k}", sense=1, tol=1e-3, label=f"guaranteed $M_{k}$",
                description=f"guaranteed tolerance M_{k} (closed-loop robust invariant set, eq. 6.15; "
                            "gaitsynth.synthesis.guaranteed); the loop losing the nominal gait makes it infeasible")
      for k in "vxp"),
)}
DEFAULT_OBJECTIVES = ("margin", "step_max", "nu", "tcot")


def check_objectives(names: Any) -> tuple[str, ...]:
    """``names`` (a sequence or a comma-separated string) validated against :data:`OBJECTIVES`."""
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    names = tuple(names)
    bad = [n for n in names if n not in OBJECTIVES]
    if bad or len(names) < 2 or len(set(names)) != len(names):
        raise ParameterError(f"objectives must be at least two distinct names among {', '.join(OBJECTIVES)}; "
                             f"got {', '.join(names) or 'none'}",
                             parameter='objectives', allowed=f"at least two distinct names among {', '.join(OBJECTIVES)}")
    return names


@dataclasses.dataclass(frozen=True, kw_only=True)
class ObjectiveSettings:
    """Where and how the objectives are evaluated.

    Parameters
    ----------
    v_range : (float, float)
        Design range of midstance velocities (intersected with C_∞).
    samples : int
        Design samples over it (v* dropped).
    recovery_from : tuple of float
        Initial velocities of the recovery runs (``tcot``).
    recovery_steps : int
        Steps of each recovery run.
    settle_band : float
        Relative band around v* of ``steps_5``.
    settle_steps : int
        Largest number of steps ``steps_5`` waits.
    guarantee : GuaranteeSettings, optional
        Resolution of the guaranteed tolerances (default: 1000 cells, tol 5e-4).
    """

    v_range: tuple[float, float] = (0.02, 0.8)
    samples: int = 61
    recovery_from: tuple[float, ...] = (0.05, 0.1, 0.3, 0.5)
    recovery_steps: int = 10
    settle_band: float = 0.05
    settle_steps: int = 60
    guarantee: Any = None

    def __post_init__(self) -> None:
        from ..errors import check_int
        lo, hi = self.v_range
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
            raise ParameterError(f"v_range must be 0 <= lo < hi, got {self.v_range!r}", parameter='v_range', allowed='0 <= lo < hi')
        object.__setattr__(self, "samples", check_int("samples", self.samples, 5, 100_000))
        object.__setattr__(self, "recovery_steps", check_int("recovery_steps", self.recovery_steps, 1, 10_000))
        object.__setattr__(self, "settle_steps", check_int("settle_steps", self.settle_steps, 1, 10_000))
        if not self.recovery_from or any(not (v > 0) for v in self.recovery_from):
            raise ParameterError(f"recovery_from must be velocities > 0, got {self.recovery_from!r}",
                                 parameter='recovery_from', allowed='velocities > 0')
        if not 0 < self.settle_band < 1:
            raise ParameterError(f"settle_band must be in (0, 1), got {self.settle_band!r}", parameter='settle_band', allowed='in (0, 1)')
        if self.guarantee is None:
            from .guaranteed import GuaranteeSettings
            object.__setattr__(self, "guarantee", GuaranteeSettings(cells=1000, tol=5e-4))


@dataclasses.dataclass(frozen=True, kw_only=True)
class ObjectiveValues:
    """The objectives of n controllers: ``values`` (n, len(names)) in their own units and senses
    (NaN where undefined), ``feasible`` (inside C̄_∞^x at every design sample, the nominal gait
    kept, no failing step or run that a requested objective needs), ``failures`` (what makes a
    controller infeasible, counted: design samples outside C̄_∞^x, with a failing step or with
    ν >= 1 (no contraction, Sec. 6.2.2), failed runs, 1 for a nominal gait not kept; 0 for a
    feasible one), and ``impact_max``: the collision's relative velocity loss
    1 - cos 2φ = x²/2 at the largest step (eq. 3.14 with φ = asin(x/2))."""

    names: tuple[str, ...]
    values: np.ndarray
    feasible: np.ndarray
    failures: np.ndarray
    impact_max: np.ndarray

    def row(self, i: int) -> dict[str, float]:
        return {n: float(self.values[i, k]) for k, n in enumerate(self.names)}


def design_samples(ctx: Any, s: ObjectiveSettings) -> np.ndarray:
    """The design samples: ``s.samples`` velocities over the design range ∩ C_∞, v* dropped."""
    lo, hi = ctx.c_inf.bounds
    a, b = max(lo, s.v_range[0]), min(hi, s.v_range[1])
    if not b > a:
        raise ParameterError(f"v_range {s.v_range!r} does not meet C_∞ = [{lo:g}, {hi:g}]", parameter='v_range')
    v = np.linspace(a, b, s.samples)
    return v[np.abs(v - ctx.gait.v) > 1e-3]


def _margins(region: ExtendedRegion, v: np.ndarray, X: np.ndarray, chunk: int = 4000) -> np.ndarray:
    """Signed distance of every (v_j, X[i, j]) to the boundary curves of ``region`` (n, m)."""
    pts = np.c_[np.broadcast_to(v, X.shape).ravel(), X.ravel()]
    out = np.concatenate([signed_distance(pts[i:i + chunk], region) for i in range(0, len(pts), chunk)])
    return out.reshape(X.shape)


def closed_loop(model: IP2D, controls: Controls, v_init: np.ndarray, steps: int,
                c: TCOTConstants | None = None, *, band: tuple[float, float] | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free closed loops of a batch of controllers (6.4), vectorised: ``v_init`` (n, m),
    row i walked by controller i.  Returns per run whether it failed, its TCOT over the steps
    (eq. D.6: total energy over M g l times the distance) and, with ``band`` = (v*, width), the
    first step after which |v - v*| <= width (-1 if never)."""
    shape = np.shape(v_init)
    v = np.array(v_init, float).ravel()            # flat working copies (never views of the input)
    alive = np.ones(v.size, bool)
    energy, dist = np.zeros(v.size), np.zeros(v.size)
    settled = np.full(v.size, -1)
    if band is not None:
        settled[np.abs(v - band[0]) <= band[1]] = 0
    c = c or TCOTConstants()
    for k in range(steps):
        idx = np.flatnonzero(alive)
        if not len(idx):
            break
        X, P = (np.asarray(a, float).ravel() for a in controls(v.reshape(shape)))
        x, p = X[idx], np.maximum(P[idx], 0.0)
        res = model.step(v[idx, None], np.c_[x, p])
        alive[idx[~res.ok]] = False
        good = idx[res.ok]
        v[good] = res.next_state[res.ok, 0]
        energy[good] += step_energy(p[res.ok], res.duration[res.ok], c)
        dist[good] += x[res.ok]
        if band is not None:
            now = alive & (settled < 0) & (np.abs(v - band[0]) <= band[1])
            settled[now] = k + 1
    with np.errstate(all="ignore"):
        cost = energy / (c.mass * c.gravity * c.leg * dist)
    return ~alive.reshape(shape), cost.reshape(shape), settled.reshape(shape)


def evaluate_objectives(ctx: Any, controls: Controls, n: int, names: Any = DEFAULT_OBJECTIVES,
                        s: ObjectiveSettings | None = None, controllers: Any = None) -> ObjectiveValues:
    """Every requested objective of n controllers of the model ``ctx.model`` with its nominal
    gait (a :class:`~gaitsynth.synthesis.design.DesignContext`), computed exactly on the design
    samples (see :data:`OBJECTIVES`).

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions.
    controls : callable
        The batch of controllers (:data:`Controls`).
    n : int
        How many controllers the batch holds.
    names : sequence of str
        Objectives among :data:`OBJECTIVES`.
    s : ObjectiveSettings, optional
        Design range, samples, recovery runs.
    controllers : sequence of callable, optional
        The same controllers one by one (v -> (x, p)); needed only for ``guaranteed_*``.

    Returns
    -------
    ObjectiveValues

    Raises
    ------
    ParameterError
        For unknown or fewer than two objectives, a design range that misses C_∞, or guaranteed
        objectives without ``controllers``.
    """
    names = check_objectives(names)
    s = s or ObjectiveSettings()
    g, model = ctx.gait, ctx.model
    v = design_samples(ctx, s)
    V = np.broadcast_to(v, (n, len(v)))
    X, P = (np.asarray(a, float) for a in controls(V))
    margin = _margins(ctx.step_region, v, X)
    xs, ps = (np.asarray(a, float) for a in controls(np.full((n, 1), g.v)))
    kept = (np.abs(xs[:, 0] - g.x) <= 1e-9) & (np.abs(ps[:, 0] - g.p) <= 1e-9)   # the nominal gait kept
    feasible = np.ones(n, bool)
    nu = relative_error(model, g, V, X, np.maximum(P, 0.0))
    # a failing step, a sample outside C̄_∞^x, no contraction (ν >= 1: unstable, Sec. 6.2.2), the gait lost
    fails = (np.nan_to_num(nu, nan=np.inf) >= 1.0).sum(axis=1) + (margin < 0).sum(axis=1) + (~kept).astype(int)
    cols: dict[str, np.ndarray] = {
        "margin": margin.min(axis=1), "step_max": X.max(axis=1), "step_mean": X.mean(axis=1),
        "nu": np.where(fails == 0, np.nanmax(np.where(np.isnan(nu), -np.inf, nu), axis=1), np.nan)}
    if "nu_x" in names:
        nx = best_relative_error(model, g, V, X)
        bad = np.isnan(nx).sum(axis=1)
        fails = fails + bad
        cols["nu_x"] = np.where(bad == 0, np.nanmax(np.where(np.isnan(nx), -np.inf, nx), axis=1), np.nan)
    if "tcot" in names:
        r0 = np.broadcast_to(np.asarray(s.recovery_from, float), (n, len(s.recovery_from)))
        failed, cost, _ = closed_loop(model, controls, r0, s.recovery_steps)
        fails = fails + failed.sum(axis=1)
        cols["tcot"] = np.where(failed.any(axis=1), np.nan, cost.mean(axis=1))
    if "steps_5" in names:
        failed, _, settled = closed_loop(model, controls, V, s.settle_steps, band=(g.v, s.settle_band * g.v))
        bad = failed | (settled < 0)
        fails = fails + bad.sum(axis=1)
        cols["steps_5"] = np.where(bad.any(axis=1), np.nan, settled.max(axis=1).astype(float))
    if "tcot_nominal" in names:
        nom = model.step(np.full((n, 1), g.v), np.c_[xs[:, 0], ps[:, 0]])
        cols["tcot_nominal"] = np.where(nom.ok, tcot_step(xs[:, 0], ps[:, 0], nom.duration), np.nan)
    kinds = [n_[-1] for n_ in names if n_.startswith("guaranteed_")]
    if kinds:
        from .guaranteed import guaranteed_tolerance
        if controllers is None or len(controllers) != n:
            raise ParameterError("the guaranteed tolerances need the controllers one by one (controllers=)", parameter='controllers')
        for k in kinds:
            m = np.full(n, np.nan)
            for i, ctl in enumerate(controllers):
                if feasible[i] and fails[i] == 0:
                    try:
                        m[i] = guaranteed_tolerance(model, ctl, k, g.v, settings=s.guarantee).m
                    except GaitsynthError:      # the closed loop loses the nominal gait without noise
                        fails[i] += 1
            cols[f"guaranteed_{k}"] = m
    values = np.column_stack([cols[n_] for n_ in names])
    feasible &= (fails == 0) & np.isfinite(values).all(axis=1)
    step_max = cols["step_max"]
    with np.errstate(invalid="ignore"):
        impact = 1.0 - np.cos(2.0 * np.arcsin(np.clip(step_max / 2.0, -1.0, 1.0)))
    return ObjectiveValues(names=names, values=values, feasible=feasible, failures=fails.astype(int),
                           impact_max=impact)


def single_controls(controller: Any) -> Controls:
    """One controller (v -> (x, p)) as a batch (:data:`Controls`) of one (or of many rows)."""
    def controls(V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, p = controller(np.asarray(V, float))
        return np.broadcast_to(x, np.shape(V)), np.broadcast_to(p, np.shape(V))
    return controls
