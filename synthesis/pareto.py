"""Synthesis by multi-objective optimisation: the trade-off a designer chooses from (thesis Sec.
6.2.3-6.2.5, 6.5, App. D, where the thesis resolves it by hand).

A controller family (:mod:`~gaitsynth.synthesis.families`: the two-slope absolute-value step size
6.10, a piecewise-linear step size with K knots, the two-slope step size with the push-off 6.12
free) is optimised over its parameter box for the exact objectives of
:mod:`~gaitsynth.synthesis.objectives` (default: worst-case margin to the boundary of C̄_∞^x, the
largest step, worst-case ν of eq. 6.5, mean recovery TCOT of D.6) by NSGA-II (pymoo): the
optimiser evaluates exactly the numbers it reports, and a controller that fails on a design
sample or in a recovery run is infeasible (a constraint violation), never skipped.  Every
controller evaluated is archived; the front is the archive's feasible non-dominated set with
duplicates (equal within every objective's tolerance) dropped, its hypervolume is taken against
a stated reference point, and a brute-force sample of the family's box, evaluated alike, checks
that no sampled controller dominates a front point by more than the tolerances.  A point that
another archived point dominates by more than the tolerances (:func:`beyond_tolerance`: no
worse beyond the tolerance anywhere, better beyond it somewhere) is dropped as dominated too:
without that, the two-slope family's continuum of α_R would keep every α_L, whose margins and
largest steps differ from their neighbours' only below the tolerances.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import ConvergenceError, ParameterError, check_int
from ..regions.robust import LimitSettings, robustness_limit
from ..results import Result
from .controllers import Controller
from .design import DesignContext, thesis_controller
from .families import ControllerFamily, controller_family
from .objectives import (
    DEFAULT_OBJECTIVES,
    OBJECTIVES,
    ObjectiveSettings,
    ObjectiveValues,
    check_objectives,
    evaluate_objectives,
    single_controls,
)

__all__ = ["ParetoSettings", "ParetoPoint", "BruteForceCheck", "ParetoFront", "pareto_front", "nondominated",
           "hypervolume", "beyond_tolerance", "default_reference", "priorities", "parse_weights", "select", "optimal_controller"]

METHODS = ("nsga2",)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParetoSettings:
    """What is traded and how hard the optimiser and the check work.

    Parameters
    ----------
    family : str
        ``abs``, ``pwl:K`` (K in 2..12) or ``abs+pushoff`` (:func:`controller_family`).
    objectives : tuple of str
        At least two of :data:`~gaitsynth.synthesis.objectives.OBJECTIVES`.
    method : {"nsga2"}
        The multi-objective optimiser (NSGA-II of pymoo).
    evaluation : ObjectiveSettings
        Design range and samples, recovery runs, guaranteed-tolerance resolution.
    population, generations : int
        NSGA-II's population size and number of generations.
    seed : int
        Seed of the optimiser and of the check's sample (families above two parameters).
    check_samples : int
        Controllers of the brute-force check (0: no check).
    reference : tuple of float, optional
        The hypervolume's reference point, one value per objective in its own units (default
        :func:`default_reference`).
    limit : LimitSettings, optional
        With guaranteed objectives: the robustness limit M* each is rated against.
    """

    family: str = "abs"
    objectives: tuple[str, ...] = DEFAULT_OBJECTIVES
    method: str = "nsga2"
    evaluation: ObjectiveSettings = ObjectiveSettings()
    population: int = 100
    generations: int = 60
    seed: int = 0
    check_samples: int = 2000
    reference: tuple[float, ...] | None = None
    limit: LimitSettings | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "objectives", check_objectives(self.objectives))
        m = re.fullmatch(r"abs|abs\+pushoff|pwl:(\d+)", str(self.family))
        if not m or (m.group(1) is not None and not 2 <= int(m.group(1)) <= 12):
            raise ParameterError(f"family must be abs, pwl:K (K in 2..12) or abs+pushoff; got {self.family!r}",
                                 parameter='family', allowed='abs, pwl:K (K in 2..12) or abs+pushoff')
        if self.method not in METHODS:
            raise ParameterError(f"method must be one of {', '.join(METHODS)}; got {self.method!r}",
                                 parameter='method', allowed=f"one of {', '.join(METHODS)}")
        object.__setattr__(self, "population", check_int("population", self.population, 8, 10_000))
        object.__setattr__(self, "generations", check_int("generations", self.generations, 1, 10_000))
        object.__setattr__(self, "seed", check_int("seed", self.seed, 0))
        object.__setattr__(self, "check_samples", check_int("check_samples", self.check_samples, 0, 1_000_000))
        if self.reference is not None:
            ref = tuple(float(r) for r in self.reference)
            if len(ref) != len(self.objectives) or not all(math.isfinite(r) for r in ref):
                raise ParameterError(f"reference must be {len(self.objectives)} finite numbers (one per objective)",
                                     parameter='reference', allowed=f'{len(self.objectives)} finite numbers (one per objective)')
            object.__setattr__(self, "reference", ref)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParetoPoint(Result):
    """One controller: its family, parameters (``params``) and :class:`Controller`, its objectives,
    the collision velocity loss at its largest step (``impact_max``, eq. 3.14), and whether it
    dominates the thesis controller."""

    family: str
    params: dict[str, float]
    controller: Controller
    objectives: dict[str, float]
    impact_max: float
    dominates_thesis: bool = False

    def to_json(self) -> dict[str, Any]:
        return {"params": dict(self.params), "objectives": dict(self.objectives), "impact_max": self.impact_max,
                "dominates_thesis": self.dominates_thesis}


@dataclasses.dataclass(frozen=True, kw_only=True)
class BruteForceCheck(Result):
    """The brute-force check of a front: ``samples`` controllers of the family's box (``theta``)
    evaluated alike (``values``, ``feasible``); how many dominate a front point by more than the
    tolerances (no worse in every objective, better by more than its tolerance in one), how many
    dominate one at all, and how many the front dominates."""

    samples: int
    feasible_count: int
    dominating_front: int
    dominating_front_plain: int
    dominated_by_front: int
    theta: np.ndarray
    values: np.ndarray
    feasible: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {"samples": self.samples, "feasible": self.feasible_count, "dominating_front": self.dominating_front,
                "dominating_front_plain": self.dominating_front_plain, "dominated_by_front": self.dominated_by_front}


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParetoFront(Result):
    """A family's front over ``objectives``: the non-dominated, de-duplicated ``points``; the
    thesis controller evaluated alike, the front points that dominate it and the additive
    ε-indicator (``thesis_epsilon``: the least, over front points, of the largest shortfall of the
    point against the thesis controller in an objective, in units of the front's range; < 0: a
    point beats it by that much in every objective); the knee point; the points chosen by the
    three weightings of :func:`priorities`; the hypervolume against ``reference``; the
    brute-force check; the solver's record."""

    family: str
    objectives: tuple[str, ...]
    points: tuple[ParetoPoint, ...]
    thesis: ParetoPoint
    thesis_in_family: bool
    thesis_dominated_by: tuple[int, ...]
    thesis_epsilon: float
    thesis_nearest: int
    """The front point that attains ``thesis_epsilon`` (the one that beats the thesis controller
    by the most in its worst objective, when it is dominated)."""
    knee: int
    chosen: dict[str, int]
    hypervolume: float
    reference: tuple[float, ...]
    check: BruteForceCheck | None
    solver: dict[str, Any]
    design_range: tuple[float, float]
    settings: ParetoSettings
    limit: dict[str, float] | None = None

    @property
    def front(self) -> list[ParetoPoint]:
        return list(self.points)

    def values(self) -> np.ndarray:
        """The front's objectives (points, objectives) in their own units."""
        return np.array([[q.objectives[n] for n in self.objectives] for q in self.points]).reshape(-1, len(self.objectives))

    def spread(self) -> dict[str, tuple[float, float]]:
        """Each objective's (smallest, largest) value over the front."""
        F = self.values()
        return {n: (float(F[:, k].min()), float(F[:, k].max())) for k, n in enumerate(self.objectives)}

    def document(self) -> dict[str, Any]:
        """The JSON document of ``gaitsynth pareto``."""
        def point(q: ParetoPoint) -> dict[str, Any]:
            doc = q.to_json()
            if self.limit:
                doc["ratios"] = {f"ratio_{k}": q.objectives[f"guaranteed_{k}"] / self.limit[k]
                                 for k in "vxp" if f"guaranteed_{k}" in q.objectives and self.limit.get(k)}
            return doc
        thesis = point(self.thesis)
        thesis.pop("dominates_thesis")
        near = self.points[self.thesis_nearest].objectives
        thesis.update(in_family=self.thesis_in_family, dominated_by=list(self.thesis_dominated_by),
                      epsilon=self.thesis_epsilon, nearest=self.thesis_nearest,
                      gain_of_nearest={n: OBJECTIVES[n].sense * (near[n] - self.thesis.objectives[n])
                                       for n in self.objectives})
        return {"objectives": list(self.objectives),
                "senses": {n: "max" if OBJECTIVES[n].sense > 0 else "min" for n in self.objectives},
                "tolerances": {n: OBJECTIVES[n].tol for n in self.objectives},
                "family": self.family, "points": [point(q) for q in self.points], "thesis": thesis,
                "knee": self.knee, "chosen": dict(self.chosen), "priorities": priorities(self.objectives),
                "hypervolume": self.hypervolume, "reference": dict(zip(self.objectives, self.reference)),
                "spread": {n: list(v) for n, v in self.spread().items()},
                "check": None if self.check is None else self.check.to_json(), "solver": dict(self.solver),
                "design_range": list(self.design_range), "limit": self.limit}

    def plot(self, axes: Any = None) -> Any:
        """Pairwise projections of the front (blue; the knee ringed), the thesis controller (red
        star) and the brute-force sample's feasible controllers (grey); returns the Axes array."""
        import matplotlib.pyplot as plt
        k = len(self.objectives)
        pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
        if axes is None:
            cols = min(3, len(pairs))
            rows = -(-len(pairs) // cols)
            _, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), constrained_layout=True, squeeze=False)
        flat = np.ravel(axes)
        F = self.values()
        t = [self.thesis.objectives[n] for n in self.objectives]
        for ax, (i, j) in zip(flat, pairs):
            if self.check is not None:
                S = self.check.values[self.check.feasible]
                ax.scatter(S[:, i], S[:, j], s=4, c="0.75", label="brute-force sample", zorder=1)
            ax.scatter(F[:, i], F[:, j], s=14, c="tab:blue", label="front", zorder=2)
            ax.scatter(F[self.knee, i], F[self.knee, j], s=80, facecolors="none", edgecolors="k", label="knee", zorder=3)
            ax.plot(t[i], t[j], "r*", ms=13, label="thesis controller", zorder=4)
            ax.set_xlabel(OBJECTIVES[self.objectives[i]].label)
            ax.set_ylabel(OBJECTIVES[self.objectives[j]].label)
        for ax in flat[len(pairs):]:
            ax.set_visible(False)
        flat[0].legend(fontsize=7)
        return axes


# ---------------------------------------------------------------------------------------------
# dominance, hypervolume, choice
# ---------------------------------------------------------------------------------------------

def _minimised(values: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Objectives turned into minimisation (maximised ones negated)."""
    return -np.asarray([OBJECTIVES[n].sense for n in names], float) * np.asarray(values, float)


def nondominated(F: np.ndarray, chunk: int = 512) -> np.ndarray:
    """Mask of the rows of F (minimised objectives) that no other row dominates."""
    F = np.asarray(F, float)
    keep = np.ones(len(F), bool)
    for a in range(0, len(F), chunk):
        blk = F[a:a + chunk]
        le = np.all(F[None, :, :] <= blk[:, None, :], axis=-1)
        lt = np.any(F[None, :, :] < blk[:, None, :], axis=-1)
        keep[a:a + chunk] = ~np.any(le & lt, axis=1)
    return keep


def beyond_tolerance(F: np.ndarray, G: np.ndarray, tol: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Mask of the rows of F (minimised) that some row of G dominates by more than the
    tolerances: no worse than the F row plus ``tol`` in every objective and better than it by
    more than ``tol`` in at least one (a point that trades a difference below the tolerance in
    one objective for a real loss in another is dominated)."""
    out = np.zeros(len(F), bool)
    for a in range(0, len(F), chunk):
        blk = F[a:a + chunk, None, :]
        out[a:a + chunk] = np.any(np.all(G[None] <= blk + tol, axis=-1) & np.any(G[None] < blk - tol, axis=-1), axis=1)
    return out


def _dedupe(F: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """Indices of the rows kept when rows equal within ``tol`` in every objective are merged
    (the first of each group in lexicographic order)."""
    order = np.lexsort(F.T[::-1])
    kept: list[int] = []
    for i in order:
        if not kept or not (np.abs(F[kept] - F[i]) <= tol).all(1).any():
            kept.append(int(i))
    return np.array(sorted(kept), int)


def default_reference(ctx: DesignContext, names: Sequence[str], s: ObjectiveSettings) -> tuple[float, ...]:
    """The hypervolume's reference point: margin 0 and guaranteed tolerances 0 (no robustness),
    steps at the model's largest step x_max, ν and ν_x at 1 (no convergence), steps to settle at
    ``settle_steps``, TCOT at 1.5 times the nominal gait's c_1 (D.6)."""
    from .objectives import tcot_step
    g = ctx.gait
    nom = ctx.model.step([[g.v]], [[g.x, g.p]])
    tcot_ref = 1.5 * float(tcot_step(g.x, g.p, nom.duration[0]))
    x_max = float(ctx.model.control_box.hi[0])
    table = {"margin": 0.0, "step_max": x_max, "step_mean": x_max, "nu": 1.0, "nu_x": 1.0,
             "steps_5": float(s.settle_steps), "tcot": tcot_ref, "tcot_nominal": tcot_ref,
             "guaranteed_v": 0.0, "guaranteed_x": 0.0, "guaranteed_p": 0.0}
    return tuple(table[n] for n in names)


def hypervolume(values: np.ndarray, names: Sequence[str], reference: Sequence[float]) -> float:
    """The hypervolume (pymoo) dominated by the points ``values`` (their own units and senses)
    and bounded by ``reference``; points not better than the reference in every objective add
    nothing."""
    from pymoo.indicators.hv import HV
    F = _minimised(np.atleast_2d(values), names)
    ref = _minimised(np.asarray(reference, float)[None, :], names)[0]
    F = F[(F < ref).all(1)]
    return float(HV(ref_point=ref)(F)) if len(F) else 0.0


def priorities(names: Sequence[str]) -> dict[str, dict[str, float]]:
    """The three stated weightings :func:`select` is reported with: robustness first (margin and
    guaranteed tolerances weighted 3), small steps first (step sizes weighted 3), balanced (all
    1); every other objective weighs 1."""
    def w(first: tuple[str, ...]) -> dict[str, float]:
        return {n: 3.0 if n in first else 1.0 for n in names}
    return {"robustness first": w(("margin", "guaranteed_v", "guaranteed_x", "guaranteed_p")),
            "small steps first": w(("step_max", "step_mean")), "balanced": w(())}


def _weights(front: ParetoFront, weights: Mapping[str, float] | Sequence[float]) -> np.ndarray:
    if isinstance(weights, Mapping):
        bad = [n for n in weights if n not in front.objectives]
        if bad:
            raise ParameterError(f"weights name objectives not on the front: {', '.join(bad)} "
                                 f"(the front's: {', '.join(front.objectives)})",
                                 parameter='weights')
        w = np.array([float(weights.get(n, 0.0)) for n in front.objectives])
    else:
        w = np.asarray(weights, float)
        if w.shape != (len(front.objectives),):
            raise ParameterError(f"weights must be {len(front.objectives)} numbers, one per objective "
                                 f"({', '.join(front.objectives)})",
                                 parameter='weights', allowed=f"{len(front.objectives)} numbers, one per objective ({', '.join(front.objectives)})")
    if not np.isfinite(w).all() or (w < 0).any() or w.sum() == 0:
        raise ParameterError("weights must be >= 0 and not all zero", parameter='weights', allowed='>= 0 and not all zero')
    return w


def _normalised(F: np.ndarray) -> np.ndarray:
    """Minimised objectives scaled to [0, 1] over the rows (0 best; a constant column 0)."""
    span = np.ptp(F, axis=0)
    return (F - F.min(0)) / np.where(span > 0, span, 1.0)


def select(front: ParetoFront, weights: Mapping[str, float] | Sequence[float]) -> ParetoPoint:
    """The front point with the best weighted score: every objective scaled to [0, 1] over the
    front (1 best), weighted and summed.

    Parameters
    ----------
    front : ParetoFront
        The front (:func:`pareto_front`).
    weights : mapping or sequence of float
        Objective -> weight (objectives left out weigh 0), or one weight per objective of the
        front in its order; >= 0, not all zero.

    Returns
    -------
    ParetoPoint

    Raises
    ------
    ParameterError
        For an empty front, weights naming objectives not on the front, the wrong number of
        weights, or negative / all-zero weights.
    """
    return front.points[_select_index(front, weights)]


def _select_index(front: ParetoFront, weights: Mapping[str, float] | Sequence[float]) -> int:
    if not front.points:
        raise ParameterError("the front is empty", parameter='front')
    w = _weights(front, weights)
    z = 1.0 - _normalised(_minimised(front.values(), front.objectives))
    return int(np.argmax(z @ w))


def parse_weights(text: str | None) -> dict[str, float]:
    """``"w_margin,w_nu,w_tcot"`` (non-negative, not all zero) -> the weights of margin, ν and
    TCOT; default 1,1,1."""
    if text is None:
        return {"margin": 1.0, "nu": 1.0, "tcot": 1.0}
    try:
        w = tuple(float(t) for t in text.split(","))
    except ValueError:
        raise ParameterError(f"--weights must be three numbers w_margin,w_nu,w_tcot; got {text!r}",
                             parameter='--weights', allowed='three numbers w_margin,w_nu,w_tcot') from None
    if len(w) != 3 or any(not np.isfinite(x) or x < 0 for x in w) or sum(w) == 0:
        raise ParameterError(f"--weights must be three numbers >= 0, not all zero (w_margin,w_nu,w_tcot); got {text!r}",
                             parameter='--weights', allowed='three numbers >= 0')
    return dict(zip(("margin", "nu", "tcot"), w))


# ---------------------------------------------------------------------------------------------
# the optimiser and the check
# ---------------------------------------------------------------------------------------------

def _evaluate(ctx: DesignContext, fam: ControllerFamily, theta: np.ndarray, s: ParetoSettings,
              chunk: int = 2000) -> ObjectiveValues:
    """The objectives of the family members ``theta``, in chunks."""
    parts = []
    needs_one_by_one = any(n.startswith("guaranteed_") for n in s.objectives)
    for a in range(0, len(theta), chunk):
        t = theta[a:a + chunk]
        ctls = [fam.controller(r) for r in t] if needs_one_by_one else None
        parts.append(evaluate_objectives(ctx, fam.controls(t), len(t), s.objectives, s.evaluation, ctls))
    return ObjectiveValues(names=s.objectives, values=np.concatenate([p.values for p in parts]),
                           feasible=np.concatenate([p.feasible for p in parts]),
                           failures=np.concatenate([p.failures for p in parts]),
                           impact_max=np.concatenate([p.impact_max for p in parts]))


def _nsga2(ctx: DesignContext, fam: ControllerFamily, s: ParetoSettings,
           progress: Callable[[str], None]) -> tuple[np.ndarray, ObjectiveValues, dict[str, Any]]:
    """NSGA-II (pymoo) over the family's box; every evaluated controller archived.  Infeasibility
    is a constraint (its failure count), the objectives are minimised in their exact values."""
    import pymoo
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    archive_t: list[np.ndarray] = []
    archive_v: list[ObjectiveValues] = []
    generation = [0]

    class _Problem(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=fam.dim, n_obj=len(s.objectives), n_ieq_constr=1,
                             xl=np.asarray(fam.lower), xu=np.asarray(fam.upper))

        def _evaluate(self, x: np.ndarray, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
            ov = _evaluate(ctx, fam, np.asarray(x, float), s)
            archive_t.append(np.asarray(x, float))
            archive_v.append(ov)
            F = _minimised(ov.values, s.objectives)
            out["F"] = np.where(np.isfinite(F), F, 1e6)
            out["G"] = np.where(ov.feasible, -1.0, 1.0 + ov.failures)[:, None]
            generation[0] += 1
            if generation[0] % 10 == 0:
                progress(f"NSGA-II generation {generation[0]}/{s.generations}")

    t0 = time.perf_counter()
    minimize(_Problem(), NSGA2(pop_size=s.population), ("n_gen", s.generations), seed=s.seed, verbose=False)
    theta = np.concatenate(archive_t)
    ov = ObjectiveValues(names=s.objectives, values=np.concatenate([a.values for a in archive_v]),
                         feasible=np.concatenate([a.feasible for a in archive_v]),
                         failures=np.concatenate([a.failures for a in archive_v]),
                         impact_max=np.concatenate([a.impact_max for a in archive_v]))
    solver = {"method": "nsga2", "library": f"pymoo {pymoo.__version__}", "population": s.population,
              "generations": s.generations, "evaluations": int(len(theta)), "feasible": int(ov.feasible.sum()),
              "seed": s.seed, "seconds": round(time.perf_counter() - t0, 2)}
    return theta, ov, solver


def _check(ctx: DesignContext, fam: ControllerFamily, s: ParetoSettings, front_min: np.ndarray,
           progress: Callable[[str], None]) -> BruteForceCheck:
    """The brute-force check (module docstring) against the front ``front_min`` (minimised)."""
    theta = fam.sample(s.check_samples, s.seed)
    progress(f"brute-force check: {len(theta)} controllers")
    ov = _evaluate(ctx, fam, theta, s)
    S = _minimised(ov.values, s.objectives)[ov.feasible]
    tol = np.array([OBJECTIVES[n].tol for n in s.objectives])
    beyond = plain = 0
    covered = np.zeros(len(S), bool)
    for a in range(0, len(S), 256):
        blk = S[a:a + 256]
        no_worse = (blk[:, None, :] <= front_min[None, :, :]).all(-1)
        plain += int((no_worse & (blk[:, None, :] < front_min[None, :, :]).any(-1)).any(1).sum())
        beyond += int((no_worse & (blk[:, None, :] < front_min[None, :, :] - tol).any(-1)).any(1).sum())
        le = (front_min[None, :, :] <= blk[:, None, :]).all(-1)
        covered[a:a + 256] = (le & (front_min[None, :, :] < blk[:, None, :]).any(-1)).any(1)
    return BruteForceCheck(samples=len(theta), feasible_count=int(ov.feasible.sum()), dominating_front=beyond,
                           dominating_front_plain=plain, dominated_by_front=int(covered.sum()), theta=theta,
                           values=ov.values, feasible=ov.feasible)


def pareto_front(ctx: DesignContext, s: ParetoSettings | None = None,
                 progress: Callable[[str], None] = lambda _: None) -> ParetoFront:
    """The Pareto front of a controller family over exact objectives (module docstring).

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions (:func:`~gaitsynth.synthesis.design.design_context`).
    s : ParetoSettings, optional
        Family, objectives, optimiser effort, brute-force check.
    progress : callable, optional
        Called with a line per stage.

    Returns
    -------
    ParetoFront

    Raises
    ------
    ParameterError
        For bad settings, or when no controller the optimiser tried is feasible.
    """
    s = s or ParetoSettings()
    ev = s.evaluation
    fam = controller_family(ctx, s.family, ev.v_range)
    names = s.objectives
    tol = np.array([OBJECTIVES[n].tol for n in names])
    theta, ov, solver = _nsga2(ctx, fam, s, progress)
    ok = np.flatnonzero(ov.feasible)
    if not len(ok):
        raise ConvergenceError(f"no feasible controller of the family {s.family} among {len(theta)} tried "
                             "(every one leaves C̄_∞^x or fails on a design sample)")
    F = _minimised(ov.values[ok], names)
    nd = ok[nondominated(F)]
    Fn = _minimised(ov.values[nd], names)
    sharp = nd[~beyond_tolerance(Fn, Fn, tol)]
    keep = sharp[_dedupe(_minimised(ov.values[sharp], names), tol)]
    solver.update(archive_nondominated=int(len(nd)), within_tolerance=int(len(sharp)), front=int(len(keep)))
    front_min = _minimised(ov.values[keep], names)

    progress("evaluate the thesis controller")
    thesis_ctl = thesis_controller(ctx)
    tv = evaluate_objectives(ctx, single_controls(thesis_ctl), 1, names, ev, [thesis_ctl])
    t_min = _minimised(tv.values, names)[0]
    beats = (front_min <= t_min).all(1) & (front_min < t_min).any(1) if tv.feasible[0] else np.ones(len(keep), bool)
    span = np.ptp(front_min, axis=0)
    span = np.where(span > 0, span, 1.0)
    shortfall = np.max((front_min - t_min) / span, axis=1)
    nearest = int(np.argmin(shortfall))
    eps_thesis = float(shortfall[nearest]) if tv.feasible[0] else float("-inf")
    member = fam.member(thesis_ctl)
    thesis_params = fam.params(member) if member is not None else thesis_ctl.to_json()["params"]
    thesis = ParetoPoint(family=s.family if member is not None else "abs", params=thesis_params,
                         controller=thesis_ctl, objectives=tv.row(0), impact_max=float(tv.impact_max[0]))
    points = tuple(ParetoPoint(family=s.family, params=fam.params(theta[i]), controller=fam.controller(theta[i]),
                               objectives=ov.row(int(i)), impact_max=float(ov.impact_max[i]),
                               dominates_thesis=bool(b)) for i, b in zip(keep, beats))
    knee = int(np.argmin(np.linalg.norm(_normalised(front_min), axis=1)))
    reference = s.reference or default_reference(ctx, names, ev)
    hv = hypervolume(ov.values[keep], names, reference)
    limit = None
    if s.limit is not None and any(n.startswith("guaranteed_") for n in names):
        limit = {}
        for n in names:
            if n.startswith("guaranteed_"):
                progress(f"robustness limit M*_{n[-1]}")
                limit[n[-1]] = robustness_limit(ctx.model, n[-1], nominal=ctx.gait.v, settings=s.limit).M_star
    check = _check(ctx, fam, s, front_min, progress) if s.check_samples else None
    lo, hi = ctx.c_inf.bounds
    front = ParetoFront(family=s.family, objectives=names, points=points, thesis=thesis,
                        thesis_in_family=member is not None,
                        thesis_dominated_by=tuple(int(i) for i in np.flatnonzero(beats)) if tv.feasible[0] else (),
                        thesis_epsilon=eps_thesis, thesis_nearest=nearest, knee=knee, chosen={}, hypervolume=hv,
                        reference=tuple(float(r) for r in reference), check=check, solver=solver,
                        design_range=(max(lo, ev.v_range[0]), min(hi, ev.v_range[1])), settings=s, limit=limit)
    chosen = {k: _select_index(front, w) for k, w in priorities(names).items()}
    return dataclasses.replace(front, chosen=chosen)


def optimal_controller(ctx: DesignContext, weights: Mapping[str, float] | Sequence[float] | None = None,
                       s: ParetoSettings | None = None,
                       progress: Callable[[str], None] = lambda _: None) -> ParetoPoint:
    """The front point :func:`select` picks with ``weights`` (default: margin, ν and TCOT weighted
    1), from a front computed without the brute-force check (by default with a lighter NSGA-II,
    60 × 30).

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions.
    weights : mapping or sequence of float, optional
        Weights of the front's objectives (:func:`select`).
    s : ParetoSettings, optional
        Family, objectives and optimiser effort (``check_samples`` is not used).
    progress : callable, optional
        Called with a line per stage.

    Returns
    -------
    ParetoPoint
    """
    quick = dataclasses.replace(s or ParetoSettings(population=60, generations=30), check_samples=0)
    return select(pareto_front(ctx, quick, progress), weights if weights is not None else parse_weights(None))
