"""How well a controller of (v, v_t) follows commanded speeds (thesis Sec. 6.5, future work): its
runs on step, ramp and random schedules of target speeds, noise-free and noisy, aggregated in a
typed :class:`TrackingReport`; :data:`TRACKING_SETUP` says how."""

from __future__ import annotations

import dataclasses
import math
import statistics
from typing import Any

from ..errors import ParameterError
from ..models import IP2D
from ..models.ranger import ranger_model
from ..results import Result
from .speed_control import max_jump, ramp_schedule, random_schedule, step_schedule, track

__all__ = ["TrackingReport", "speed_tracking", "TRACKING_SETUP", "NOISE", "SEEDS", "MAX_JUMP_TOL"]

NOISE = (0.02, 0.01, 0.01)
"""(m_v, m_x, m_p) of the noisy runs (eq. 6.15): about 22 %, 12 % and 37 % of the thesis'
M_v = 0.092, M_x = 0.082, M_p = 0.027."""

SEEDS = (0, 1, 2)
MAX_JUMP_TOL = 1e-3
"""The bisection tolerance of the largest command step (``max_jump``)."""

TRACKING_SETUP = {
    "schedules": {"steps": "LO, HI, (LO+HI)/2, LO, 40 steps each", "ramp": "30 steps at LO, 60 up to HI, 30 at HI, "
                  "60 down, 30 at LO", "random": "8 commands uniform in [LO, HI] (seed 0, the first LO), 30 steps each"},
    "noise": {"m_v": NOISE[0], "m_x": NOISE[1], "m_p": NOISE[2], "seeds": list(SEEDS)},
    "runs": "each schedule noise-free and with the noise for each seed; both controllers on the same runs",
    "steps_to_5pct_median": "median over the commands of the steps and random schedules of the steps until "
                            "|v - v_t| <= 5% v_t (commands not reached before the next one left out, counted in "
                            "unsettled)",
    "tracking_error": "mean over the runs where it is defined (tracking_error_runs of runs: a run never within 5% has "
                      "none) of the mean |v - v_t| from the first step within 5% to the end, or to the failure of a run "
                      "that fails (failed_runs: they count only the steps before it)",
    "tcot": "mean over the runs where it is defined (tcot_runs of runs) of the run's total cost of transport, a failed "
            "run's over the steps before its failure",
    "failed_runs": "runs (noise-free and noisy) with a failing step",
    "max_jump": "the largest command step (up and down, 5 starts each, 40 steps before and after) in [LO, HI] "
                "without a failure, noise-free, by bisection to 1e-3; max_jump_saturated: the whole range",
}


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrackingReport(Result):
    """The tracking runs of one controller of (v, v_t) in [lo, hi], aggregated (:data:`TRACKING_SETUP`).

    Attributes
    ----------
    failures, noise_free_failures : int
        Failing steps over all runs, and over the noise-free runs.
    runs, failed_runs : int
        Runs made (each schedule noise-free and once per seed with noise), and those with a failure.
    steps_to_5pct_median : float or None
        Median steps until |v - v_t| <= 5 % v_t over the commands of the step and random
        schedules (None where no command was reached); ``unsettled`` commands not reached.
    tracking_error, tcot : float or None
        Means over the ``tracking_error_runs`` / ``tcot_runs`` runs where each is defined.
    max_jump : float
        The largest command step followed without a failure (noise-free); ``max_jump_saturated``:
        it is the whole range (a lower bound then).
    per_run : tuple of dict
        Each run's summary (:meth:`TrackingResult.summary`) with its ``schedule`` and ``seed``.
    """

    failures: int
    noise_free_failures: int
    runs: int
    steps_to_5pct_median: float | None
    unsettled: int
    tracking_error: float | None
    tracking_error_runs: int
    tcot: float | None
    tcot_runs: int
    failed_runs: int
    max_jump: float
    max_jump_saturated: bool
    per_run: tuple[dict[str, Any], ...]

    def to_json(self) -> dict[str, Any]:
        """The report as the ``tracking`` entry of ``gaitsynth synthesize --target-range``."""
        return {f.name: (list(self.per_run) if f.name == "per_run" else getattr(self, f.name)) for f in dataclasses.fields(self)}


def speed_tracking(controller: Any, lo: float, hi: float, *, model: IP2D | None = None) -> TrackingReport:
    """The tracking runs of a controller of (v, v_t) in [lo, hi] (:data:`TRACKING_SETUP`).

    Parameters
    ----------
    controller : SpeedFamily or SpeedLookup
        A controller with ``control(v, v_t)``.
    lo, hi : float
        The commanded speeds' range, lo <= hi.
    model : IP2D, optional
        The model walked (default Ranger's, ``gs.ranger()``).

    Returns
    -------
    TrackingReport

    Raises
    ------
    ParameterError
        For lo > hi.
    """
    if not lo <= hi:
        raise ParameterError(f"lo must be <= hi, got {lo!r} > {hi!r}", parameter="lo", allowed="<= hi")
    model = model if model is not None else ranger_model()
    mid = 0.5 * (lo + hi)
    schedules = {"steps": step_schedule([lo, hi, mid, lo], 40), "ramp": ramp_schedule(lo, hi, 60, 30),
                 "random": random_schedule(lo, hi, 8, 30, seed=0)}
    runs: list[dict[str, Any]] = []
    settle: list[int] = []
    errors: list[float] = []
    tcots: list[float] = []
    for name, sched in schedules.items():
        for noise, seed in [(None, None)] + [(NOISE, s) for s in SEEDS]:
            r = track(model, controller, sched, noise=noise, seed=0 if seed is None else seed)
            runs.append({"schedule": name, "seed": seed, **r.summary()})
            if name != "ramp":
                settle += [int(s) for s in r.settle if s >= 0]
            if math.isfinite(r.tracking_error):
                errors.append(r.tracking_error)
            if math.isfinite(r.tcot):
                tcots.append(r.tcot)
    jump = max_jump(model, controller, lo, hi, tol=MAX_JUMP_TOL)
    return TrackingReport(
        failures=sum(r["failures"] for r in runs), noise_free_failures=sum(r["failures"] for r in runs if r["seed"] is None),
        runs=len(runs), steps_to_5pct_median=float(statistics.median(settle)) if settle else None,
        unsettled=sum(r["unsettled"] for r in runs if r["schedule"] != "ramp"),
        tracking_error=float(statistics.fmean(errors)) if errors else None, tracking_error_runs=len(errors),
        tcot=float(statistics.fmean(tcots)) if tcots else None, tcot_runs=len(tcots),
        failed_runs=sum(bool(r["failures"]) for r in runs), max_jump=float(jump),
        max_jump_saturated=bool(jump >= hi - lo), per_run=tuple(runs))
