"""The target speed as an extra axis (thesis Sec. 6.5, future work): the regions C_1, C_2, C_∞
and C̄_∞^x of every target v_t on a grid of speeds, i.e. the (v0, v_t) plane, with the nominal
gait of each target computed rather than assumed.

The target stays constant from step to step, so the extended state (v0, v_t) decomposes into one
1D problem per target: the plane is the union over v_t of C_n(v_t) × {v_t}.  Each target's
regions come from the NLP engine (the same computation as :func:`gaitsynth.controllable`),
self-checked against the model's V_∞; the targets run through an optional executor.

The nominal gait at v_t is a one-step periodic gait (v_t, x, p) with v_t -> v_t.  By default it is
the step size x minimising the total cost of transport c_1 (eq. D.6, Ranger's constants of App.
D.3) over the feasible periodic gaits, p = p*(v_t, x) from the Poincaré map; a fixed ``step``
picks that step size instead (Ranger's own rule: x = 0.35 whatever the speed).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from .. import work
from ..errors import ParameterError, check_int
from ..models import IP2D, NominalGait, StepModel
from ..results import Result
from .sequences import RegionEngine, RegionSequence, RegionSettings
from .sets import ExtendedRegion, IntervalSet

__all__ = ["TargetRegions", "target_regions", "nominal_gait", "parse_target_range", "MAX_TARGETS",
           "MIN_TCOT_RULE"]

MAX_TARGETS = 101
"""The most targets one call computes (each is a full C_n sequence)."""

MIN_TCOT_RULE = "min-tcot"
"""The default rule: the periodic gait of least TCOT (D.6) over step sizes."""

SCAN_POINTS = 401
"""Step sizes scanned per target before the bounded refinement of the TCOT minimum."""


def _periodic(model: IP2D, v: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """p*(v, x) making (v, x) periodic, whether that step is feasible, and c_1 of it (inf where not)."""
    from ..synthesis.objectives import tcot_step
    x = np.atleast_1d(np.asarray(x, float))
    p = np.asarray(model.pushoff_for(v, x, v), float)
    good = np.isfinite(p) & (p >= 0)
    pp = np.where(good, p, 0.0)
    r = model.step(np.full((len(x), 1), v), np.c_[x, pp])
    ok = good & r.ok & np.isfinite(r.duration)
    with np.errstate(all="ignore"):
        cost = np.where(ok, tcot_step(x, pp, np.where(ok, r.duration, 1.0)), np.inf)
    return p, ok, cost


def _gait(model: IP2D, v_t: float, step: float | None) -> tuple[NominalGait, float, float, float]:
    """The nominal gait at v_t, its c_1 and the range [x_lo, x_hi] of feasible periodic step sizes."""
    if not isinstance(model, IP2D):
        raise ParameterError(f"the nominal gait needs the 2D IP (gs.IP2D, gs.ranger()); got {type(model).__name__}", parameter='model')
    v = float(v_t)
    x_top = float(model.control_box.hi[0])
    xs = np.linspace(x_top / SCAN_POINTS, x_top, SCAN_POINTS)
    _, ok, cost = _periodic(model, v, xs)
    x_lo, x_hi = (float(xs[ok].min()), float(xs[ok].max())) if ok.any() else (math.nan, math.nan)
    if step is not None:
        try:
            s = float(step)
        except (TypeError, ValueError):
            s = math.nan
        p, ok1, c1 = _periodic(model, v, np.array([s]))
        if not (math.isfinite(s) and ok1[0]):
            where = f"[{x_lo:.4g}, {x_hi:.4g}]" if ok.any() else "none"
            raise ParameterError(f"no feasible push-off makes the step size {step!r} a periodic gait at v_t = {v:g} "
                                 f"of {model!r} (feasible step sizes there: {where})",
                                 parameter='v_t')
        return NominalGait(v=v, x=s, p=float(p[0])), float(c1[0]), x_lo, x_hi
    if not ok.any():
        raise ParameterError(f"no periodic gait of {model!r} walks at v_t = {v:g} (no step size with a feasible "
                             "push-off and a finite step time)",
                             parameter='v_t')
    k = int(np.argmin(cost))
    a, b = xs[max(k - 1, 0)], xs[min(k + 1, len(xs) - 1)]
    best_x, best_c = float(xs[k]), float(cost[k])
    if b > a:
        res = minimize_scalar(lambda z: float(_periodic(model, v, np.array([z]))[2][0]), bounds=(a, b),
                              method="bounded", options={"xatol": 1e-10})
        if np.isfinite(res.fun) and res.fun < best_c:
            best_x, best_c = float(res.x), float(res.fun)
    p, _, _ = _periodic(model, v, np.array([best_x]))
    return NominalGait(v=v, x=best_x, p=float(p[0])), best_c, x_lo, x_hi


def nominal_gait(model: IP2D, v_t: float, *, step: float | None = None) -> NominalGait:
    """The nominal one-step periodic gait of the 2D IP at the speed ``v_t`` (v_t -> v_t).

    Parameters
    ----------
    model : IP2D
        The IP with its limits (e.g. ``gs.ranger()``).
    v_t : float
        The midstance speed of the gait.
    step : float, optional
        A fixed step size (Ranger's rule: 0.35 at every speed).  By default the step size is
        the one minimising the total cost of transport c_1 (eq. D.6, Ranger's constants) over
        the feasible periodic gaits at v_t: a scan of 401 step sizes refined by a bounded
        scalar minimisation.

    Returns
    -------
    NominalGait
        (v_t, x, p) with p the push-off solving the Poincaré map 3.14 for v0 = v1 = v_t.

    Raises
    ------
    ParameterError
        For a model other than the 2D IP, or where no periodic gait (or none with the given
        step size) satisfies the model's limits at v_t.
    """
    return _gait(model, _check_speed(model, v_t), step)[0]


def _check_speed(model: StepModel, v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ParameterError(f"target speeds must be numbers, got {v!r}", parameter='target', allowed='numbers') from None
    lo, hi = model.state_box.lo[0], model.state_box.hi[0]
    if not (math.isfinite(f) and lo <= f <= hi):
        raise ParameterError(f"target speeds must be finite and inside the state range [{lo:g}, {hi:g}], got {v!r}",
                             parameter='target', allowed=f'finite and inside the state range [{lo:g}, {hi:g}]')
    return f


def parse_target_range(text: str, k: int = 11) -> np.ndarray:
    """``LO:HI`` -> ``k`` targets from LO to HI, both ends included.

    Parameters
    ----------
    text : str
        The range, e.g. ``0.1:0.3``.
    k : int
        The number of targets (1..101; 1 only with LO = HI).

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    ParameterError
        For a malformed range, LO > HI, non-finite ends, or k outside 1..101.
    """
    parts = text.split(":")
    try:
        lo, hi = (float(s) for s in parts) if len(parts) == 2 else (math.nan, math.nan)
    except ValueError:
        lo = hi = math.nan
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ParameterError(f"target-range must be LO:HI with finite numbers, got {text!r}", parameter='target-range')
    if lo > hi:
        raise ParameterError(f"target-range needs LO <= HI, got {text!r}", parameter='target-range')
    if not isinstance(k, (int, np.integer)) or not 1 <= k <= MAX_TARGETS or (k == 1 and lo != hi) or (k > 1 and lo == hi):
        raise ParameterError(f"targets must be in 1..{MAX_TARGETS} (1 exactly when LO = HI), got {k!r} for {text!r}",
                             parameter='targets', allowed=f'in 1..{MAX_TARGETS} (1 exactly when LO = HI)')
    return np.linspace(lo, hi, int(k))


@dataclasses.dataclass(frozen=True)
class TargetRegions(Result):
    """C_1, C_2, C_∞ and C̄_∞^x of each target speed: the (v0, v_t) plane (thesis Sec. 6.5).

    ``targets[k]`` is v_t; ``nominal[k]`` its periodic gait, chosen by ``rule`` (``"min-tcot"`` or
    ``"step=X"``), ``tcot[k]`` the gait's c_1 (D.6) and ``x_range[k]`` the range of step sizes
    with a feasible periodic gait at v_t; ``c1``, ``c2``, ``c_inf`` the regions, ``c_inf_x`` the
    extended region C̄_∞^x (state, step size) without the solver witnesses; ``converged_at[k]``
    the n where C_n stopped changing (-1: not by ``n_max``, C_∞ is then C_n_max); ``viable`` the
    model's V_∞; ``checks`` the failed self-checks of every sequence (empty: all hold).
    """

    model: Any
    targets: np.ndarray
    rule: str
    nominal: list[NominalGait]
    tcot: np.ndarray
    x_range: np.ndarray
    c1: list[IntervalSet]
    c2: list[IntervalSet]
    c_inf: list[IntervalSet]
    c_inf_x: list[ExtendedRegion]
    converged_at: np.ndarray
    viable: IntervalSet
    n_max: int
    resolution: int
    checks: list[str]
    log: dict[str, Any]

    @property
    def keys(self) -> list[str]:
        """The targets as the JSON keys (``f"{v_t:.10g}"``)."""
        return [f"{v:.10g}" for v in self.targets]

    @property
    def two_step_ratio(self) -> np.ndarray:
        """μ(C_2) / μ(C_∞) per target (NaN where C_∞ has measure zero)."""
        m2 = np.array([s.measure for s in self.c2])
        mi = np.array([s.measure for s in self.c_inf])
        with np.errstate(all="ignore"):
            return np.where(mi > 0, m2 / np.where(mi > 0, mi, 1.0), np.nan)

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``gaitsynth synthesize --target-range`` (sets as lists of [lo, hi])."""
        regions = {k: {"C_1": a.to_list(), "C_2": b.to_list(), "inf": c.to_list(),
                       "converged_at": None if n < 0 else int(n)}
                   for k, a, b, c, n in zip(self.keys, self.c1, self.c2, self.c_inf, self.converged_at)}
        nominal = {k: {"v": g.v, "x": g.x, "p": g.p, "tcot": float(t), "rule": self.rule,
                       "x_range": [float(r[0]), float(r[1])]}
                   for k, g, t, r in zip(self.keys, self.nominal, self.tcot, self.x_range)}
        ratio = [None if not np.isfinite(r) else float(r) for r in self.two_step_ratio]
        rule = ("the step size of least TCOT c_1 (eq. D.6, Ranger's constants) among the feasible periodic gaits at v_t"
                if self.rule == MIN_TCOT_RULE else f"the fixed step size {self.rule.partition('=')[2]}")
        return {"targets": self.targets.tolist(), "regions": regions, "nominal": nominal,
                "nominal_rule": rule + "; p solves the Poincaré map 3.14 for v0 = v1 = v_t",
                "two_step_ratio": dict(zip(self.keys, ratio)), "viable": self.viable.to_list(),
                "n_max": self.n_max, "resolution": self.resolution, "checks": self.checks,
                "controller": None,
                "note": "regions and nominal gaits per target only; the controller of (v, v_t), its look-up "
                        "table and tracking are gs.speed.speed_family, gs.speed.speed_lookup and gs.speed.track (the CLI's "
                        "--target-range fills them in)"}

    def plot(self, ax: Any = None) -> Any:
        """The (v0, v_t) plane: per target row C_∞ (light), C_2 (darker), C_1 (darkest), and the
        diagonal v0 = v_t of the targets themselves; returns the Axes."""
        from .plotting import axes_or_new
        ax = axes_or_new(ax)
        t = self.targets
        half = float(np.min(np.diff(t))) / 2 if len(t) > 1 else 0.01
        for k, v in enumerate(t):
            for sets, color, label in ((self.c_inf, "#c6dbef", "C_∞"), (self.c2, "#6baed6", "C_2"),
                                       (self.c1, "#08519c", "C_1")):
                for j, (lo, hi) in enumerate(sets[k].intervals):
                    ax.fill_between([lo, hi], v - half, v + half, color=color, lw=0,
                                    label=label if k == 0 and j == 0 else None)
        ax.plot(t, t, "--", color="C1", lw=1.2, label="v0 = v_t")
        ax.set_xlabel("v0 (midstance speed)")
        ax.set_ylabel("v_t (target speed)")
        ax.legend(fontsize=7, loc="best")
        return ax


def _one_target(model: StepModel, v_t: float, settings: RegionSettings, viable: RegionSequence
                ) -> tuple[IntervalSet, IntervalSet, IntervalSet, ExtendedRegion, int, list[str], int, RegionSequence]:
    """C_1, C_2, C_∞, C̄_∞^x, convergence, failed checks, NLP solves and the sequence of one target."""
    engine = RegionEngine(model, settings)
    seq = engine.controllable(IntervalSet.point(v_t))
    checks = [f"v_t = {v_t:g}: {m}" for m in seq.check(viable=viable)]
    ext = seq.extended_infinity("x")
    # C_∞ where it is known, else the last set (converged_at -1 says which)
    return (seq.sets[1], seq.sets[2] if len(seq.sets) > 2 else seq.sets[-1], seq.infinity if seq.limit.known else seq.last,
            dataclasses.replace(ext, witnesses=None), -1 if seq.converged_at is None else int(seq.converged_at),
            checks, int(engine.log.nlp_solves), seq)


def target_regions(model: IP2D, targets: Any, *, n_max: int = 20, resolution: int = 41, step: float | None = None,
                   executor: Executor | None = None, progress: Callable[[int], None] | None = None,
                   sequences: list[RegionSequence] | None = None) -> TargetRegions:
    """C_1, C_2, C_∞ and C̄_∞^x of each target speed, with each target's nominal gait: the
    (v0, v_t) plane of thesis Sec. 6.5 (the target as an extra, constant state).

    Parameters
    ----------
    model : IP2D
        The 2D IP with its limits (``gs.ranger()`` for Ranger).
    targets : array_like
        The target speeds v_t (1..101 distinct finite values in the state range).
    n_max : int
        The largest n of each C_n sequence (>= 2).
    resolution : int
        State samples of each sequence's extended regions (>= 3).
    step : float, optional
        A fixed step size for every nominal gait (default: the least-TCOT step size, see
        :func:`nominal_gait`).
    executor : concurrent.futures.Executor, optional
        Runs the targets (serial by default; results are identical across executors).
    progress : callable, optional
        Called with the number of targets done.
    sequences : list, optional
        If given, each target's full :class:`RegionSequence` (with the solver witnesses) is
        appended to it, e.g. for :func:`gaitsynth.speed_family` to design on.

    Returns
    -------
    TargetRegions

    Raises
    ------
    ParameterError
        For bad targets, n_max < 2 or resolution < 3, or a target with no periodic gait.
    """
    if not isinstance(model, IP2D):
        raise ParameterError(f"target_regions needs the 2D IP (gs.IP2D, gs.ranger()); got {type(model).__name__}", parameter='model')
    n_max = check_int("n_max", n_max, 2, 200, note=" (C_2 is part of the result)")
    resolution = check_int("resolution", resolution, 3)
    try:
        raw = np.asarray(targets, float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"targets must be numbers, got {targets!r}", parameter='targets', allowed='numbers') from None
    if not 1 <= len(raw) <= MAX_TARGETS:
        raise ParameterError(f"targets must hold 1..{MAX_TARGETS} speeds, got {len(raw)}",
                             parameter='targets', allowed=f'hold 1..{MAX_TARGETS} speeds')
    vals = np.array([_check_speed(model, v) for v in raw])
    if len(np.unique(vals)) != len(vals):
        raise ParameterError("targets must be distinct", parameter='targets', allowed='distinct')
    gaits = [_gait(model, float(v), step) for v in vals]   # every target's gait before any region work
    settings = RegionSettings(n_max=n_max, resolution=resolution)
    engine = RegionEngine(model, settings)
    viable = engine.viable()
    checks = [f"viable: {m}" for m in viable.check()]
    args = [(model, float(v), settings, viable) for v in vals]
    out = work.run_jobs(executor, [functools.partial(_one_target, *a) for a in args], progress)
    if sequences is not None:
        sequences.extend(o[7] for o in out)
    return TargetRegions(model, vals, MIN_TCOT_RULE if step is None else f"step={float(step):g}",
                         [g[0] for g in gaits], np.array([g[1] for g in gaits]),
                         np.array([[g[2], g[3]] for g in gaits]).reshape(len(vals), 2),
                         [o[0] for o in out], [o[1] for o in out], [o[2] for o in out], [o[3] for o in out],
                         np.array([o[4] for o in out], int), viable.infinity, n_max, resolution,   # ConvergenceError: no V_∞
                         checks + [c for o in out for c in o[5]],
                         {"nlp_solves": int(engine.log.nlp_solves) + sum(o[6] for o in out)})
