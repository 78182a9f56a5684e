"""A controller of (v, v_t): the Ch. 6 controller of Ranger made a function of a commanded target
speed (thesis Sec. 6.5, future work), and closed-loop speed tracking.

Per target v_t of a grid: the nominal gait at v_t (Ranger's rule by default: step size 0.35 at
every speed, p* from the Poincaré map; or the least-TCOT gait), C_n and C̄_∞^x of the target, and
the controller of the thesis family (eqs 6.10, 6.12) designed in them: the slope α with the
largest exact margin to the boundary of C̄_∞^x (the Ch. 6 robustness objective; default) or α of
eq. 6.7 fitted to the minimum-step-time boundary (cvxpy + Clarabel), and the push-off tuning 6.13
with p_0 such that the small-velocity line passes as far above p* as at Ranger's nominal gait;
see :data:`DESIGNS`.  Each design is scored by :func:`controller_metrics` (ν_x, ν_p, the margin to
the boundary of C̄_∞^x, the nominal TCOT).

Two controllers of (v, v_t) are built from these designs:

* :class:`SpeedFamily`: every parameter θ = (x*, p*, α, α_p, p_0, β_p) fitted by a polynomial
  in v_t (least squares, cvxpy + Clarabel); u_x(v, v_t) = x*(v_t) + α(v_t) |v - v_t| and
  u_p(v, v_t) = max(min(p*(v_t) - α_p(v_t)(v - v_t), p_0(v_t) - β_p(v_t) v), 0).
* :class:`SpeedLookup`: the look-up table the thesis describes: the controls of the two
  neighbouring targets' controllers blended linearly in v_t (clamped at the ends).

:func:`track` walks a schedule of commanded speeds (one v_t per step) on the numeric model, with
or without the noise of eq. 6.15 (the random signs of :func:`simulate`); :func:`max_jump` finds
the largest single command change the controller follows without failing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, cast

import cvxpy as cp
import numpy as np

from ..errors import GaitsynthError, ParameterError, check_int
from ..models import IP2D, FailureReason, NominalGait, ranger_nominal
from ..regions import IntervalSet, RegionEngine, RegionSequence, RegionSettings
from ..regions.targets import nominal_gait
from ..results import Result
from .controllers import AbsValueStepSize, Controller, PiecewisePushoff
from .design import (
    THESIS_PUSHOFF_TUNING,
    ControllerMetrics,
    DesignContext,
    controller_metrics,
    fit_step_time_slope,
    max_margin_slope,
    solve_convex,
)
from .objectives import TCOTConstants, step_energy
from .simulate import NEGATIVE_VELOCITY, _SignStream

__all__ = ["SpeedFamily", "SpeedLookup", "TrackingResult", "speed_family", "speed_lookup", "track", "max_jump",
           "step_schedule", "ramp_schedule", "random_schedule", "PARAMS", "RANGER_STEP", "SETTLE_TOL", "DESIGNS"]

PARAMS = ("x_star", "p_star", "alpha", "alpha_p", "p0", "beta_p")
"""The parameters θ of one target's controller (eqs 6.10 and 6.12, v* = v_t)."""

RANGER_STEP = 0.35
"""Ranger's step-size rule (6.2b): the nominal step size at every target speed by default."""

SETTLE_TOL = 0.05
"""Within 5 % of the command: |v - v_t| <= 0.05 v_t."""

DESIGNS = ("optimised", "thesis")
"""How each target's controller is designed: ``"optimised"`` -- the slope α that maximises the
exact margin to C̄_∞^x and the push-off tuning that minimises the worst ν_p over C_∞
(:func:`gaitsynth.synthesis.design.max_margin_slope`); ``"thesis"`` -- α fitted to the
minimum-step-time boundary (eq. 6.7) and the hand tuning 6.13, its small-velocity line as far
above p* as at Ranger's nominal gait."""


def _design(model: IP2D, v_t: float, resolution: int, step: float | None, seq: RegionSequence | None = None,
            design: str = "optimised") -> tuple[NominalGait, Controller, ControllerMetrics | None]:
    """The Ch. 6 controller of one target (``design``: "optimised" or "thesis", see
    :data:`DESIGNS`), and its metrics (None where they cannot be evaluated)."""
    gait = nominal_gait(model, v_t, step=step)
    if seq is None:
        seq = RegionEngine(model, RegionSettings(resolution=resolution)).controllable(IntervalSet.point(gait.v))
    ctx = DesignContext(model, gait, seq)
    alpha = max_margin_slope(ctx, samples=max(41, resolution)) if design == "optimised" else fit_step_time_slope(ctx)[0]
    t = THESIS_PUSHOFF_TUNING
    ref = ranger_nominal(model)
    offset = t["p0"] - t["beta_p"] * ref.v - ref.p        # how far above p* the thesis' small-velocity line is at v*
    p0 = gait.p + t["beta_p"] * gait.v + offset
    ctl = Controller(AbsValueStepSize(v_star=gait.v, x_star=gait.x, alpha_left=alpha, alpha_right=alpha),
                     PiecewisePushoff(v_star=gait.v, p_star=gait.p, alpha_p=t["alpha_p"], p0=p0, beta_p=t["beta_p"]))
    try:
        metrics: ControllerMetrics | None = controller_metrics(ctx, ctl, samples=max(41, resolution))
    except (ValueError, GaitsynthError):
        metrics = None
    return gait, ctl, metrics


def _theta(ctl: Controller) -> np.ndarray:
    s, p = ctl.step, ctl.push
    return np.array([s.x_star, p.p_star, s.alpha_left, p.alpha_p, p.p0, p.beta_p], float)


def _controls(theta: np.ndarray, v: np.ndarray, v_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """u_x and u_p of eqs 6.10 / 6.12 with θ (6, n) at (v, v_t), vectorised."""
    xs, ps, a, ap, p0, bp = theta
    x = xs + a * np.abs(v - v_t)
    p = np.maximum(np.minimum(ps - ap * (v - v_t), p0 - bp * v), 0.0)
    return x, p


def _targets(model: Any, targets: Any) -> np.ndarray:
    if not isinstance(model, IP2D):
        raise ParameterError(f"speed control needs the 2D IP (gs.IP2D, gs.ranger()); got {type(model).__name__}", parameter='speed')
    try:
        t = np.asarray(targets, float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"targets must be numbers, got {targets!r}", parameter='targets', allowed='numbers') from None
    if not 1 <= len(t) <= 101 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ParameterError(f"targets must be 1..101 finite, strictly increasing speeds, got {targets!r}",
                             parameter='targets', allowed='1..101 finite, strictly increasing speeds')
    return t


@dataclasses.dataclass(frozen=True)
class SpeedLookup(Result):
    """The thesis' look-up table of fixed-target controllers (Sec. 6.5): at a command v_t between
    the nodes ``targets[i] <= v_t <= targets[i+1]`` the controls are
    (1 - w) u_i(v) + w u_{i+1}(v), w = (v_t - targets[i]) / (targets[i+1] - targets[i]); below
    the first node and above the last the end controller is used.  ``controllers[i]`` is the Ch. 6
    controller designed for ``targets[i]``, ``metrics[i]`` its :class:`ControllerMetrics`."""

    model: Any
    targets: np.ndarray
    controllers: list[Controller]
    metrics: list[ControllerMetrics | None]
    kind: str = "lookup"

    def control(self, v: Any, v_t: Any) -> tuple[np.ndarray, np.ndarray]:
        """Step size and push-off at midstance velocity v and command v_t (broadcast)."""
        v, vt = np.broadcast_arrays(np.asarray(v, float), np.asarray(v_t, float))
        t = self.targets
        if len(t) == 1:
            return self.controllers[0](v)
        c = np.clip(vt, t[0], t[-1])
        i = np.clip(np.searchsorted(t, c, side="right") - 1, 0, len(t) - 2)
        w = (c - t[i]) / (t[i + 1] - t[i])
        xs = np.stack([ctl(v)[0] for ctl in self.controllers])
        ps = np.stack([ctl(v)[1] for ctl in self.controllers])
        take = lambda a, j: np.take_along_axis(a, j[None], 0)[0]
        return (1 - w) * take(xs, i) + w * take(xs, i + 1), (1 - w) * take(ps, i) + w * take(ps, i + 1)

    def to_json(self) -> dict[str, Any]:
        """The ``"lookup"`` block of ``gaitsynth synthesize --target-range``."""
        return {"kind": self.kind, "targets": self.targets.tolist(),
                "interpolation": "controls blended linearly in v_t between the two neighbouring targets' "
                                 "controllers, the end controllers outside the nodes",
                "controllers": {f"{v:.10g}": c.to_json()["params"] | {"v_star": float(v)}
                                for v, c in zip(self.targets, self.controllers)},
                "metrics": {f"{v:.10g}": None if m is None else m.record()
                            for v, m in zip(self.targets, self.metrics)}}


@dataclasses.dataclass(frozen=True)
class SpeedFamily(Result):
    """A controller of (v, v_t) whose parameters vary smoothly with the command v_t.

    ``designed[k]`` holds θ (``PARAMS``: x*, p*, α, α_p, p_0, β_p) of the Ch. 6 controller
    designed for ``targets[k]`` (``controllers[k]``, with ``gaits[k]`` and ``metrics[k]``);
    ``coef[j]`` the coefficients c_0..c_d of θ_j(v_t) = Σ_i c_i v_t^i, a least-squares fit
    (cvxpy + Clarabel) of degree ``degree`` (at most K - 1), ``residual[j]`` the largest
    |θ_j(targets[k]) - designed[k, j]|.  ``step`` is the nominal step size rule (None: the
    least-TCOT gait), ``resolution`` the state samples of each target's regions, ``design`` how
    each target's controller was designed (:data:`DESIGNS`)."""

    model: Any
    targets: np.ndarray
    degree: int
    designed: np.ndarray
    coef: np.ndarray
    residual: np.ndarray
    controllers: list[Controller]
    gaits: list[NominalGait]
    metrics: list[ControllerMetrics | None]
    step: float | None
    resolution: int
    kind: str = "family"
    design: str = "optimised"

    def theta(self, v_t: Any) -> np.ndarray:
        """θ(v_t), shape (6,) + shape of v_t."""
        vt = np.asarray(v_t, float)
        powers = np.stack([vt ** i for i in range(self.degree + 1)])     # (d+1,) + shape
        return np.tensordot(self.coef, powers, axes=(1, 0))

    def control(self, v: Any, v_t: Any) -> tuple[np.ndarray, np.ndarray]:
        """Step size and push-off at midstance velocity v and command v_t (broadcast)."""
        v, vt = np.broadcast_arrays(np.asarray(v, float), np.asarray(v_t, float))
        return _controls(self.theta(vt), v, vt)

    def controller_at(self, v_t: float) -> Controller:
        """The fixed-target controller θ(v_t) of eqs 6.10 and 6.12 (v* = v_t)."""
        xs, ps, a, ap, p0, bp = (float(q) for q in self.theta(float(v_t)))
        return Controller(AbsValueStepSize(v_star=float(v_t), x_star=xs, alpha_left=a, alpha_right=a),
                          PiecewisePushoff(v_star=float(v_t), p_star=ps, alpha_p=ap, p0=p0, beta_p=bp))

    def lookup(self, nodes: int = 5) -> SpeedLookup:
        """The look-up table on ``nodes`` (1..K) of the family's targets, both ends included
        (the designs are reused, nothing is recomputed)."""
        nodes = check_int("nodes", nodes, 1, len(self.targets))
        idx = np.unique(np.round(np.linspace(0, len(self.targets) - 1, nodes)).astype(int))
        return SpeedLookup(self.model, self.targets[idx], [self.controllers[i] for i in idx],
                           [self.metrics[i] for i in idx])

    def to_json(self) -> dict[str, Any]:
        """The ``"controller"`` block of ``gaitsynth synthesize --target-range``."""
        keys = [f"{v:.10g}" for v in self.targets]
        return {"kind": self.kind,
                "form": "u_x = x_star(v_t) + alpha(v_t) |v - v_t|; u_p = max(min(p_star(v_t) - alpha_p(v_t) (v - v_t), "
                        "p0(v_t) - beta_p(v_t) v), 0); theta(v_t) = sum_i coef[i] v_t^i",
                "degree": self.degree, "params": list(PARAMS),
                "coef": {n: self.coef[j].tolist() for j, n in enumerate(PARAMS)},
                "residual": {n: float(self.residual[j]) for j, n in enumerate(PARAMS)},
                "designed": {k: dict(zip(PARAMS, map(float, row))) for k, row in zip(keys, self.designed)},
                "nominal": {k: {"v": g.v, "x": g.x, "p": g.p} for k, g in zip(keys, self.gaits)},
                "step_rule": "least TCOT" if self.step is None else f"step size {self.step:g}",
                "design": self.design,
                "metrics": {k: None if m is None else m.record() for k, m in zip(keys, self.metrics)}}


def _fit(targets: np.ndarray, values: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares polynomial coefficients (P, d+1) of each column of ``values`` (K, P), by
    cvxpy + Clarabel, and the largest residual per column."""
    A = np.stack([targets ** i for i in range(degree + 1)], 1)
    coef = np.zeros((values.shape[1], degree + 1))
    for j in range(values.shape[1]):
        y = values[:, j]
        if np.ptp(y) <= 1e-12 * max(1.0, float(np.abs(y).max())):   # constant (to rounding): no solve
            coef[j, 0] = float(np.mean(y))
            continue
        c = cp.Variable(degree + 1)
        solve_convex(cp.Problem(cp.Minimize(cp.sum_squares(A @ c - y))), f"the fit of column {j} over the targets")
        coef[j] = cast(np.ndarray, c.value)
    return coef, np.abs(A @ coef.T - values).max(0)


def speed_family(model: IP2D, targets: Any, *, degree: int = 2, resolution: int = 41,
                 step: float | None = RANGER_STEP, sequences: Sequence[RegionSequence] | None = None,
                 design: str = "optimised") -> SpeedFamily:
    """The controller family u(v, v_t) fitted to the Ch. 6 controllers of a grid of targets.

    Parameters
    ----------
    model : IP2D
        The 2D IP with its limits (``gs.ranger()``).
    targets : array_like
        The design targets v_t (1..101, strictly increasing).
    degree : int
        Polynomial degree of each parameter in v_t (0..5; lowered to K - 1 for K targets).
    resolution : int
        State samples of each target's regions (>= 3).
    step : float or None
        The nominal step size at every target (Ranger's 0.35 by default); None: the step size
        of least TCOT (:func:`nominal_gait`).
    sequences : sequence of RegionSequence, optional
        Each target's C_n sequence with its witnesses, to design on instead of computing it
        (e.g. those :func:`target_regions` appends to its ``sequences``); their targets must be
        the targets.
    design : {"optimised", "thesis"}
        How each target's controller is designed (:data:`DESIGNS`).

    Returns
    -------
    SpeedFamily

    Raises
    ------
    ParameterError
        For a model other than the 2D IP, bad targets, degree or resolution, or a target
        without a periodic gait or step-time boundary to fit α to.
    """
    t = _targets(model, targets)
    degree, resolution = check_int("degree", degree, 0, 5), check_int("resolution", resolution, 3)
    if design not in DESIGNS:
        raise ParameterError(f"design must be one of {', '.join(DESIGNS)}; got {design!r}",
                             parameter='design', allowed=f"one of {', '.join(DESIGNS)}")
    if sequences is not None:
        seqs = list(sequences)
        if len(seqs) != len(t) or not all(isinstance(q, RegionSequence) and q.target.bounds == (v, v)
                                          for q, v in zip(seqs, t)):
            raise ParameterError("sequences must hold one RegionSequence per target, with that target",
                                 parameter='sequences', allowed='hold one RegionSequence per target, with that target')
    designs = [_design(model, float(v), resolution, step, None if sequences is None else seqs[k], design)
               for k, v in enumerate(t)]
    theta = np.array([_theta(d[1]) for d in designs])
    d = min(degree, len(t) - 1)
    coef, res = _fit(t, theta, d)
    return SpeedFamily(model, t, d, theta, coef, res, [x[1] for x in designs], [x[0] for x in designs],
                       [x[2] for x in designs], None if step is None else float(step), resolution,
                       design=design)


def speed_lookup(model: IP2D, targets: Any, *, resolution: int = 41, step: float | None = RANGER_STEP,
                 design: str = "optimised") -> SpeedLookup:
    """The thesis' look-up table: the Ch. 6 controllers of a few targets (3-5 in the thesis'
    description), blended linearly in v_t.

    Parameters
    ----------
    model : IP2D
        The 2D IP with its limits (``gs.ranger()``).
    targets : array_like
        The node targets (1..101, strictly increasing).
    resolution : int
        State samples of each target's regions (>= 3).
    step : float or None
        The nominal step size (Ranger's 0.35 by default; None: least TCOT).
    design : {"optimised", "thesis"}
        How each node's controller is designed (:data:`DESIGNS`).

    Returns
    -------
    SpeedLookup

    Raises
    ------
    ParameterError
        As :func:`speed_family`.
    """
    fam = speed_family(model, targets, degree=0, resolution=resolution, step=step, design=design)
    return fam.lookup(len(fam.targets))


# -- schedules ------------------------------------------------------------------------------------
def _speeds(*vals: Any) -> None:
    for v in vals:
        if not (isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"commanded speeds must be finite and > 0, got {v!r}", parameter='commanded', allowed='finite and > 0')


def _count(name: str, n: Any, low: int = 1) -> int:
    return check_int(name, n, low, 100_000)


def step_schedule(levels: Sequence[float], hold: int = 40) -> np.ndarray:
    """Commanded speeds holding each of ``levels`` for ``hold`` steps.

    Parameters
    ----------
    levels : sequence of float
        The speeds, in order (> 0).
    hold : int
        Steps per level (>= 1).

    Returns
    -------
    numpy.ndarray
        One v_t per step, ``len(levels) * hold`` of them.

    Raises
    ------
    ParameterError
        For no levels, a speed <= 0 or non-finite, or hold < 1.
    """
    if len(levels) == 0:
        raise ParameterError("levels must hold at least one speed", parameter='levels', allowed='hold at least one speed')
    _speeds(*levels)
    return np.repeat(np.asarray(levels, float), _count("hold", hold))


def ramp_schedule(lo: float, hi: float, ramp: int = 60, hold: int = 30) -> np.ndarray:
    """Hold ``lo``, ramp linearly to ``hi`` over ``ramp`` steps, hold ``hi``, ramp back, hold ``lo``.

    Parameters
    ----------
    lo, hi : float
        The speeds (> 0).
    ramp : int
        Steps of each ramp (>= 1).
    hold : int
        Steps of each hold (>= 1).

    Returns
    -------
    numpy.ndarray
        One v_t per step (3 holds and 2 ramps).

    Raises
    ------
    ParameterError
        For speeds <= 0 or non-finite, or counts < 1.
    """
    _speeds(lo, hi)
    r, h = _count("ramp", ramp), _count("hold", hold)
    up = np.linspace(lo, hi, r + 2)[1:-1]
    return np.r_[np.full(h, lo), up, np.full(h, hi), up[::-1], np.full(h, lo)].astype(float)


def random_schedule(lo: float, hi: float, commands: int = 8, hold: int = 30, *, seed: int = 0) -> np.ndarray:
    """``commands`` speeds drawn uniformly from [lo, hi] (the first is ``lo``), each held ``hold`` steps.

    Parameters
    ----------
    lo, hi : float
        The range (0 < lo <= hi).
    commands : int
        Number of commands (>= 1).
    hold : int
        Steps per command (>= 1).
    seed : int
        Seed of the draw.

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    ParameterError
        For a bad range or counts.
    """
    _speeds(lo, hi)
    if lo > hi:
        raise ParameterError(f"random_schedule needs lo <= hi, got {lo!r} > {hi!r}", parameter='lo', allowed='<= hi')
    n = _count("commands", commands)
    levels = np.r_[lo, np.random.default_rng(seed).uniform(lo, hi, n - 1)]
    return np.repeat(levels, _count("hold", hold))


# -- closed loop ----------------------------------------------------------------------------------
Control = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _walk(model: IP2D, control: Control, sched: np.ndarray, v0: np.ndarray, noise: tuple[float, float, float],
          rng: np.random.Generator | None, c: TCOTConstants
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closed loop of n runs (schedules (n, N)): velocities (n, N+1, NaN after a failure), the
    failing step (-1: none), reason, energy and distance."""
    n, N = sched.shape
    v = v0.astype(float).copy()
    hist = np.full((n, N + 1), np.nan)
    hist[:, 0] = v
    alive = np.ones(n, bool)
    fail = np.full(n, -1)
    reason = np.array([""] * n, dtype=object)
    energy, dist = np.zeros(n), np.zeros(n)
    mv, mx, mp = noise
    signs = _SignStream([rng], n, steps=N) if rng is not None else (lambda: np.zeros((3, n)))
    for k in range(N):
        sign = signs()
        vt = v + sign[0] * mv
        neg = alive & (vt < 0)
        fail[neg], reason[neg], alive[neg] = k, NEGATIVE_VELOCITY, False
        idx = np.flatnonzero(alive)
        if len(idx) == 0:
            break
        x, p = control(vt[idx], sched[idx, k])
        x = x + sign[1, idx] * mx
        p = np.maximum(p + sign[2, idx] * mp, 0.0)
        r = model.step(vt[idx, None], np.c_[x, p])
        bad = ~r.ok
        if bad.any():
            rows = idx[bad]
            fail[rows], alive[rows] = k, False
            reason[rows] = [cast(Callable[[int], FailureReason], model.Failure)(int(f)).message for f in r.failure[bad]]
        good = idx[~bad]
        v[good] = r.next_state[~bad, 0]
        hist[good, k + 1] = v[good]
        energy[good] += step_energy(p[~bad], r.duration[~bad], c)
        dist[good] += x[~bad]
    return hist, fail, reason.astype(str), energy, dist


@dataclasses.dataclass(frozen=True)
class TrackingResult(Result):
    """One closed-loop run of a commanded schedule (:func:`track`).

    ``velocity[k]`` is the midstance velocity before step k (unperturbed; NaN after a failure),
    ``schedule[k]`` the command at step k; ``fail_step`` the failing step (-1: none) and
    ``reason``.  A command is a maximal run of equal v_t (a ramp commands every step);
    ``settle[i]`` is the number of steps after command i (from the second command on) until
    |v - v_t| <= 5 % v_t (0: already there; -1: not before the next command or the end).
    ``tracking_error`` is the mean |v - v_t| over the steps from the first step within 5 % of its
    command to the end of the run (NaN if none); ``tcot`` the run's total cost of transport
    (energy of D.6 over M g l × distance)."""

    controller: str
    schedule: np.ndarray
    velocity: np.ndarray
    fail_step: int
    reason: str
    settle: np.ndarray
    tracking_error: float
    tcot: float
    noise: tuple[float, float, float]
    seed: int | None

    @property
    def failed(self) -> bool:
        return self.fail_step >= 0

    @property
    def settle_median(self) -> float:
        """Median steps to within 5 % over the commands that got there (NaN if none)."""
        s = self.settle[self.settle >= 0]
        return float(np.median(s)) if len(s) else math.nan

    def summary(self) -> dict[str, Any]:
        """failures (0/1), the failing step, steps_to_5pct_median, unsettled commands, tracking_error, tcot."""
        f = lambda a: None if not math.isfinite(a) else float(a)
        return {"failures": int(self.failed), "fail_step": None if not self.failed else int(self.fail_step),
                "reason": self.reason or None, "steps_to_5pct_median": f(self.settle_median),
                "unsettled": int(np.sum(self.settle < 0)), "commands": int(len(self.settle)),
                "tracking_error": f(self.tracking_error), "tcot": f(self.tcot)}


def _settle(sched: np.ndarray, vel: np.ndarray) -> np.ndarray:
    change = np.flatnonzero(np.abs(np.diff(sched)) > 1e-12) + 1
    ends = np.r_[change[1:], len(sched)]
    out = []
    for k, e in zip(change, ends):
        seg = vel[k:e + 1]
        within = np.flatnonzero(np.abs(seg - sched[k]) <= SETTLE_TOL * sched[k])
        out.append(int(within[0]) if len(within) else -1)
    return np.array(out, int)


def _as_control(controller: Any) -> tuple[str, Control]:
    if isinstance(controller, (SpeedFamily, SpeedLookup)):
        return controller.kind, controller.control
    if callable(getattr(controller, "control", None)):
        return str(getattr(controller, "kind", type(controller).__name__)), controller.control
    raise ParameterError(f"controller must be a SpeedFamily or SpeedLookup (with control(v, v_t)), got {controller!r}",
                         parameter='controller', allowed='a SpeedFamily or SpeedLookup (with control(v, v_t))')


def _noise(noise: Any) -> tuple[float, float, float]:
    if noise is None:
        return (0.0, 0.0, 0.0)
    try:
        m = tuple(float(a) for a in noise)
    except (TypeError, ValueError):
        raise ParameterError(f"noise must be (m_v, m_x, m_p), got {noise!r}", parameter='noise', allowed='(m_v, m_x, m_p)') from None
    if len(m) != 3 or not all(math.isfinite(a) and a >= 0 for a in m):
        raise ParameterError(f"noise must be three finite magnitudes >= 0 (m_v, m_x, m_p), got {noise!r}",
                             parameter='noise', allowed='three finite magnitudes >= 0 (m_v, m_x, m_p)')
    return (m[0], m[1], m[2])


def track(model: IP2D, controller: Any, schedule: Any, *, noise: Any = None, seed: int = 0,
          v_init: float | None = None, constants: TCOTConstants | None = None) -> TrackingResult:
    """Walk a schedule of commanded speeds in closed loop on the model's numeric step.

    At every midstance θ̃0 = θ0 + μ_v, x = u_x(θ̃0, v_t) + μ_x, p = max(u_p(θ̃0, v_t) + μ_p, 0)
    with μ = ±m of random sign (eq. 6.15; the signs drawn as :func:`simulate` draws them).

    Parameters
    ----------
    model : IP2D
        The model walked on.
    controller : SpeedFamily or SpeedLookup
        The controller of (v, v_t).
    schedule : array_like
        One commanded speed per step (> 0).
    noise : (float, float, float), optional
        The magnitudes (m_v, m_x, m_p); None: noise-free.
    seed : int
        Seed of the random signs (unused without noise).
    v_init : float, optional
        The first midstance velocity (default: the first command).
    constants : TCOTConstants, optional
        Energy constants of App. D.3 (Ranger's by default).

    Returns
    -------
    TrackingResult

    Raises
    ------
    ParameterError
        For a bad controller, schedule or noise.
    """
    kind, control = _as_control(controller)
    sched = np.asarray(schedule, float).ravel()
    if len(sched) == 0 or not np.all(np.isfinite(sched)) or np.any(sched <= 0):
        raise ParameterError("schedule must be a non-empty array of finite speeds > 0",
                             parameter='schedule', allowed='a non-empty array of finite speeds > 0')
    m = _noise(noise)
    noisy = any(a > 0 for a in m)
    rng = np.random.default_rng(seed) if noisy else None
    c = constants or TCOTConstants()
    v0 = np.array([sched[0] if v_init is None else float(v_init)])
    hist, fail, reason, energy, dist = _walk(model, control, sched[None], v0, m, rng, c)
    vel = hist[0]
    err = np.abs(vel[:-1] - sched)
    first = np.flatnonzero(err <= SETTLE_TOL * sched)
    walked = np.isfinite(err)
    track_err = float(np.mean(err[first[0]:][walked[first[0]:]])) if len(first) else math.nan
    with np.errstate(all="ignore"):
        tcot = float(energy[0] / (c.mass * c.gravity * c.leg * dist[0])) if dist[0] > 0 else math.nan
    return TrackingResult(kind, sched, vel, int(fail[0]), str(reason[0]), _settle(sched, vel), track_err, tcot,
                          m, int(seed) if noisy else None)


def max_jump(model: IP2D, controller: Any, lo: float, hi: float, *, starts: int = 5, hold: int = 40,
             tol: float = 1e-3) -> float:
    """The largest single command change Δ the controller follows without failing (noise-free).

    Δ survives when every run does: from each of ``starts`` speeds a in [lo, hi - Δ] walking
    ``hold`` steps settled at v_t = a, then ``hold`` steps at a + Δ (a jump up), and the same
    from b in [lo + Δ, hi] down to b - Δ.  The largest surviving Δ in [0, hi - lo] by bisection
    to ``tol`` (assuming a surviving Δ makes every smaller one survive); ``hi - lo`` when the
    largest jump in the range survives.

    Parameters
    ----------
    model : IP2D
        The model walked on.
    controller : SpeedFamily or SpeedLookup
        The controller of (v, v_t).
    lo, hi : float
        The range of commands (0 < lo <= hi).
    starts : int
        Start speeds per direction (1..101).
    hold : int
        Steps before and after the jump (1..10000).
    tol : float
        Bisection tolerance (> 0).

    Returns
    -------
    float
        The largest jump; 0.0 if even the smallest one tested (``tol``) fails.

    Raises
    ------
    ParameterError
        For a bad range, counts or tolerance.
    """
    kind, control = _as_control(controller)
    _speeds(lo, hi)
    if lo > hi:
        raise ParameterError(f"max_jump needs lo <= hi, got {lo!r} > {hi!r}", parameter='max_jump')
    if not 1 <= _count("starts", starts) <= 101 or not 1 <= _count("hold", hold) <= 10_000:
        raise ParameterError("starts must be in 1..101 and hold in 1..10000", parameter='starts', allowed='in 1..101 and hold in 1..10000')
    if not (isinstance(tol, (int, float)) and tol > 0):
        raise ParameterError(f"tol must be > 0, got {tol!r}", parameter='tol', allowed='> 0')
    c = TCOTConstants()

    def survives(d: float) -> bool:
        a = np.linspace(lo, hi - d, starts)
        b = np.linspace(lo + d, hi, starts)
        frm, to = np.r_[a, b], np.r_[a + d, b - d]
        sched = np.c_[np.repeat(frm[:, None], hold, 1), np.repeat(to[:, None], hold, 1)]
        return bool(np.all(_walk(model, control, sched, frm, (0.0, 0.0, 0.0), None, c)[1] < 0))

    span = float(hi - lo)
    if survives(span):
        return span
    a, b = 0.0, span
    while b - a > tol:
        m = 0.5 * (a + b)
        a, b = (m, b) if survives(m) else (a, m)
    return a
