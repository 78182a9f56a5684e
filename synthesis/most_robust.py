"""The most robust controller of the thesis family: the two-slope step size (6.10) with the
piecewise push-off (6.12), tuned to maximise the *guaranteed* tolerance of one noise kind (the
closed-loop robust invariant set of :mod:`~gaitsynth.synthesis.guaranteed`), not a proxy of it.

The guaranteed tolerance is a piecewise-constant function of the five parameters (it is found by
bisection on a cell partition), so the search is derivative-free: Nelder-Mead (scipy) from the
thesis tuning and from the best few of a Latin-hypercube sample of the parameter box, on a
coarse partition; the winner is re-evaluated on the fine one.  Every controller keeps the nominal
gait as its fixed point (the curves pass through (θ̇*, x*, p*)).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
from scipy import optimize, stats

from ..errors import ParameterError, check_int
from ..models.noise import PushoffRule
from ..results import Result
from .controllers import Controller
from .design import DesignContext, thesis_controller
from .guaranteed import GuaranteedTolerance, GuaranteeSettings, NominalLost, guaranteed_tolerance

__all__ = ["MostRobustSettings", "MostRobust", "most_robust_controller", "PARAMETER_BOX"]

PARAMETER_BOX: dict[str, tuple[float, float]] = {
    "alpha_left": (0.0, 3.0), "alpha_right": (0.0, 2.0), "alpha_p": (0.0, 3.0), "p0": (0.0, 0.3), "beta_p": (0.0, 1.0)}
"""Search box of the family's parameters (slopes of 6.10, the push-off tuning of 6.12)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class MostRobustSettings:
    """Effort of the search.

    Parameters
    ----------
    search : GuaranteeSettings
        The (coarse) guaranteed-tolerance evaluation inside the search.
    final : GuaranteeSettings
        The evaluation of the winner and of the thesis controller.
    samples : int
        Latin-hypercube samples of the parameter box.
    starts : int
        The best samples that start a Nelder-Mead search (besides the thesis tuning).
    max_evaluations : int
        Nelder-Mead evaluations per start.
    seed : int
        Seed of the sample.
    """

    search: GuaranteeSettings = GuaranteeSettings(cells=800, tol=5e-4)
    final: GuaranteeSettings = GuaranteeSettings(cells=4000)
    samples: int = 32
    starts: int = 3
    max_evaluations: int = 150
    seed: int = 0

    def __post_init__(self) -> None:
        for name, low in (("samples", 0), ("starts", 0), ("max_evaluations", 1)):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low))


@dataclasses.dataclass(frozen=True, kw_only=True)
class MostRobust(Result):
    """The most robust controller found for one noise kind, with the thesis controller's
    tolerance for comparison and the number of closed-loop evaluations.  ``log["nominal_lost"]``
    counts the evaluated parameters whose closed loop loses the nominal gait without noise (scored
    0: no noise is tolerated), ``log["nominal_lost_params"]`` lists them with the reason; any
    other error of an evaluation propagates."""

    kind: str
    pushoff: str
    controller: Controller
    guaranteed: GuaranteedTolerance
    thesis: GuaranteedTolerance
    evaluations: int
    settings: MostRobustSettings
    log: dict[str, Any]

    @property
    def gain(self) -> float:
        """Guaranteed tolerance of the found controller over the thesis controller's."""
        return self.guaranteed.m / self.thesis.m if self.thesis.m > 0 else float("inf")


def _controller(base: Controller, theta: np.ndarray) -> Controller:
    names = list(PARAMETER_BOX)
    lo = np.array([b[0] for b in PARAMETER_BOX.values()])
    hi = np.array([b[1] for b in PARAMETER_BOX.values()])
    t = dict(zip(names, np.clip(theta, lo, hi)))
    return Controller(base.step.with_params(t["alpha_left"], t["alpha_right"]),
                      base.push.with_params(t["alpha_p"], t["p0"], t["beta_p"]))


def most_robust_controller(ctx: DesignContext, kind: str, *, pushoff: PushoffRule = "clip",
                           settings: MostRobustSettings | None = None) -> MostRobust:
    """The controller of the thesis family with the largest guaranteed tolerance to ``kind``.

    Parameters
    ----------
    ctx : DesignContext
        Model and nominal gait (:func:`gaitsynth.design_context`).
    kind : {"v", "x", "p"}
        The noise kind maximised.
    pushoff : {"clip", "fail"}
        The rule for a noisy push-off below zero.
    settings : MostRobustSettings, optional
        Search and final resolutions, starts, evaluations.

    Returns
    -------
    MostRobust
        The controller, its guaranteed tolerance (fine partition), the thesis controller's.

    Raises
    ------
    ParameterError
        For an unknown noise kind or push-off rule.
    """
    s = settings or MostRobustSettings()
    if kind not in ("v", "x", "p"):
        raise ParameterError(f"kind must be one of v, x, p; got {kind!r}", parameter='kind', allowed='one of v, x, p')
    if pushoff not in ("clip", "fail"):
        raise ParameterError(f"pushoff must be 'clip' or 'fail', got {pushoff!r}", parameter='pushoff', allowed="'clip' or 'fail'")
    t0 = time.perf_counter()
    base = thesis_controller(ctx)
    model, nominal = ctx.model, ctx.gait.v
    count = 0
    start = np.array([base.step.alpha_left, base.step.alpha_right, base.push.alpha_p, base.push.p0, base.push.beta_p])
    lo = np.array([b[0] for b in PARAMETER_BOX.values()])
    hi = np.array([b[1] for b in PARAMETER_BOX.values()])
    lost: list[dict[str, Any]] = []

    def tolerance(theta: np.ndarray, gs_settings: GuaranteeSettings) -> float:
        nonlocal count
        count += 1
        try:
            return guaranteed_tolerance(model, _controller(base, theta), kind, nominal, pushoff=pushoff,
                                        settings=gs_settings).m
        except NominalLost as e:       # no noise at all is tolerated: 0, recorded; any other error propagates
            lost.append({"params": dict(zip(PARAMETER_BOX, np.clip(theta, lo, hi).tolist())), "reason": str(e)})
            return 0.0

    starts = [start]
    if s.samples:
        sample = lo + (hi - lo) * stats.qmc.LatinHypercube(d=len(lo), seed=s.seed).random(s.samples)
        scores = np.array([tolerance(q, s.search) for q in sample])
        starts += [sample[k] for k in np.argsort(-scores, kind="stable")[:s.starts]]
    best_theta, best = start, tolerance(start, s.search)
    for x0 in starts:
        res = optimize.minimize(lambda th: -tolerance(th, s.search), x0, method="Nelder-Mead",
                                options={"maxfev": s.max_evaluations, "xatol": 1e-3, "fatol": 1e-5,
                                         "initial_simplex": _simplex(x0, lo, hi)})
        if -res.fun > best:
            best, best_theta = -float(res.fun), np.clip(res.x, lo, hi)
    ctl = _controller(base, best_theta)
    final = guaranteed_tolerance(model, ctl, kind, nominal, pushoff=pushoff, settings=s.final)
    thesis = guaranteed_tolerance(model, base, kind, nominal, pushoff=pushoff, settings=s.final)
    if final.m < thesis.m:       # the coarse search's winner is worse on the fine partition
        ctl, final = base, thesis
    log = {"seconds": round(time.perf_counter() - t0, 3), "search_best": best, "starts": len(starts),
           "nominal_lost": len(lost), "nominal_lost_params": lost}
    return MostRobust(kind=kind, pushoff=pushoff, controller=ctl, guaranteed=final, thesis=thesis,
                      evaluations=count, settings=s, log=log)


def _simplex(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A start simplex of 15% of the box along each parameter, kept inside the box."""
    pts = [x0]
    for j in range(len(x0)):
        q = x0.copy()
        step = 0.15 * (hi[j] - lo[j])
        q[j] = x0[j] + step if x0[j] + step <= hi[j] else x0[j] - step
        pts.append(q)
    return np.array(pts)
