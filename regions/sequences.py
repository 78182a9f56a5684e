"""Region sequences of thesis Sec. 2.7: controllable C_n, C̄_n (incremental rules 2.19, 2.24 with the
projection 2.25), viable V_n, V̄_n (2.20-2.22) and strict Ĉ_n (2.6), with convergence detection.

Each sequence is computed by repeated use of one map, the strict extended one-step map Ĉ̄(·),
which is where all model knowledge enters (Sec. 2.7.5).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from ..errors import ConvergenceError, ParameterError
from ..models import StepModel
from ..models.noise import Noise, NoisyModel
from ..results import Result
from .convergence import END_ACCURACY, SequenceLimit, exact_tolerance, is_stationary, sequence_limit
from .grid import GridSettings
from .nlp import BoundaryNLP, NLPSettings, SolverLog
from .one_step import Domain, OneStepRegion, close_gaps, make_domain, one_step
from .probe import ProbeSettings, grid_probe
from .sets import ExtendedRegion, IntervalSet

__all__ = ["auto_steps", "RegionSettings", "RegionSequence", "controllable_sequence", "viable_sequence",
           "strict_sequence", "RegionEngine", "check_target", "select_controls"]

Kind = Literal["controllable", "viable", "strict"]

AUTO_N_MAX = 1000
"""The most steps ``n_max="auto"`` computes (the IP with p_max = 0.05 converges at 36, the LIP
with l_max = 1.01 at ~195)."""

RESOLVABLE = 100
"""The narrowest set the engine computes, in units of the NLPs' replay tolerance
(``NLPSettings.verify_tol``, 1e-7): a C_1 or V_1 narrower than that (but not a point) is refused,
its ends could be off by a sizeable part of its width (Koolen's capture regions with
step_max = 1e-9 came out twice too wide)."""

AUTO_SOLVE_BUDGET = 2_000_000
"""The most NLP solves ``n_max="auto"`` spends before it stops with the sets not converged."""

AUTO_SAMPLE_BUDGET = 2_000_000
"""The most state samples times steps ``n_max="auto"`` keeps (the memory of the sets' extended
regions, ~120 bytes each): 1000 steps at 1001 samples, 20 steps at 100001."""


def auto_steps(resolution: int) -> int:
    """The most steps ``n_max="auto"`` computes at ``resolution`` state samples: :data:`AUTO_N_MAX`,
    fewer where :data:`AUTO_SAMPLE_BUDGET` would be exceeded (at least 5)."""
    return max(5, min(AUTO_N_MAX, AUTO_SAMPLE_BUDGET // max(int(resolution), 1)))


@dataclasses.dataclass(frozen=True, kw_only=True)
class RegionSettings:
    """How far and how finely to compute: n_max steps (``"auto"``: on until the sequence has
    converged, up to :func:`auto_steps` steps and :data:`AUTO_SOLVE_BUDGET` NLP solves), state
    samples, the convergence tolerance (the largest change between consecutive sets, relative to
    the set's size: :func:`~gaitsynth.regions.convergence.stationary_tolerance`; band ends of
    the extended regions: absolute), and the upper end of the state range for models with an
    unbounded one (the LIP), the NLP settings, and the grid probe every nominal sequence is
    checked against (:mod:`gaitsynth.regions.probe`)."""

    n_max: int | Literal["auto"] = 20
    resolution: int = 1001
    tol: float = 1e-6
    state_max: float | None = None
    nlp: NLPSettings = dataclasses.field(default_factory=NLPSettings)
    probe: ProbeSettings = dataclasses.field(default_factory=ProbeSettings)

    @classmethod
    def quick(cls, **overrides: Any) -> RegionSettings:
        """The quick preset: 201 state samples, n_max 20 (``gaitsynth reproduce --quick``'s regions);
        ``overrides`` replace fields."""
        return cls(**{"resolution": 201, "n_max": 20, **overrides})

    @classmethod
    def thesis(cls, **overrides: Any) -> RegionSettings:
        """The thesis' preset: 1001 state samples, n_max 20 (the full reproduction's regions);
        ``overrides`` replace fields."""
        return cls(**{"resolution": 1001, "n_max": 20, **overrides})

    def __post_init__(self) -> None:
        if self.n_max != "auto" and not (isinstance(self.n_max, (int, np.integer)) and self.n_max >= 1):
            raise ParameterError(f"n_max must be an integer >= 1 or 'auto', got {self.n_max!r}",
                                 parameter='n_max', allowed="an integer >= 1 or 'auto'")
        if self.resolution < 3:
            raise ParameterError(f"resolution must be >= 3, got {self.resolution}", parameter='resolution', allowed='>= 3')
        if not self.tol > 0:
            raise ParameterError(f"tol must be > 0, got {self.tol}", parameter='tol', allowed='> 0')

    @property
    def auto(self) -> bool:
        """Whether the number of steps is chosen by the convergence (``n_max="auto"``)."""
        return self.n_max == "auto"

    @property
    def steps(self) -> int:
        """The largest n computed: ``n_max``, or for ``"auto"`` :func:`auto_steps`."""
        return auto_steps(self.resolution) if self.n_max == "auto" else int(self.n_max)


@dataclasses.dataclass(frozen=True)
class RegionSequence(Result):
    """The sets X_0, X_1, ... of one kind, their extended regions per control, and convergence.

    ``sets[n]`` is X_n; ``extended[name][n]`` the extended region of X_n (``None`` at n = 0 for
    controllable and strict sequences, where it is not defined).  ``converged_at`` is the smallest
    m with X_m = X_{m+1} (within ``tol``, relative to the set's size), so X_∞ = X_m; ``None`` when
    the sequence still changed at n_max.  :attr:`limit` says what is known of X_∞ (stationary,
    a verified geometric tail with its error bound, or only an inner and an outer bound), and
    :attr:`infinity` is X_∞ only where it is known.  ``extended_converged_at`` is the same for the extended regions.  ``truncated``:
    the sets reached the cut of an unbounded state range (they may grow on).  ``log`` holds the
    solver statistics; ``model``, ``settings`` and ``engine`` say how the sequence was computed.
    ``noise``: the bounded noise the sets are robust to (thesis Sec. 2.2.2; ``None``: nominal):
    a viable sequence is then the robust viability kernel's iteration K_n(m), a controllable one
    the states from which the target band is reached within n steps whatever the noise.
    """

    kind: Kind
    target: IntervalSet
    sets: list[IntervalSet]
    extended: dict[str, list[ExtendedRegion | None]]
    converged_at: int | None
    extended_converged_at: int | None
    domain: Domain
    log: dict[str, Any]
    truncated: bool = False
    model: StepModel | None = None
    settings: RegionSettings | GridSettings | None = None
    engine: str = "nlp"
    noise: Noise | None = None

    @property
    def n(self) -> int:
        return len(self.sets) - 1

    @property
    def last(self) -> IntervalSet:
        """X_n of the largest n computed (X_∞ only where the sequence converged there)."""
        return self.sets[-1]

    @functools.cached_property
    def limit(self) -> SequenceLimit:
        """What is known of X_∞ (:mod:`gaitsynth.regions.convergence`): stationary, a verified
        geometric tail of the ends with its error bound, or not converged with its bounds."""
        samples = self.domain.samples
        cell = float(np.max(np.diff(samples))) if self.engine == "grid" and len(samples) > 1 else 0.0
        failed = self.check()   # failed solves alone are kept in the log (a retry or a neighbour's start may cover them)
        unsound = f"a self-check failed ({failed[0]})" if failed else ""
        return sequence_limit(self.sets, self.kind, getattr(self.settings, "tol", 1e-6),
                              domain=(self.domain.state_lo, self.domain.state_hi), truncated=self.truncated,
                              extrapolate=self.engine == "nlp", accuracy=_accuracy(self.settings), cell=cell,
                              unsound=unsound)

    @property
    def infinity(self) -> IntervalSet:
        """X_∞, where it is known (:attr:`limit`).

        Raises
        ------
        ConvergenceError
            When the sequence had not converged by n_max (the message gives the bounds).
        """
        lim = self.limit
        if lim.set is None:
            sym = {"controllable": "C", "viable": "V", "strict": "Ĉ"}[self.kind]
            raise ConvergenceError(f"{sym}_∞ is not known: {lim.reason}; {sym}_{self.n} = {self.last}"
                                   + (" lies inside it" if lim.inner is not None else "")
                                   + (f", {lim.outer} contains it" if lim.outer is not None else "")
                                   + " (raise n_max or use n_max='auto'; .last is the last set)")
        return lim.set

    def extended_infinity(self, control: str) -> ExtendedRegion:
        region = self.extended[control][-1]
        if region is None:
            raise ParameterError(f"no extended region for control {control!r}", parameter='control')
        return region

    def growth(self) -> list[tuple[float, float]]:
        """The bounds of every X_n: how the sequence grows or shrinks."""
        return [s.bounds for s in self.sets]

    def check(self, tol: float | None = None, viable: RegionSequence | None = None) -> list[str]:
        """The invariants the sequence must satisfy, as messages for those that fail (empty: all
        hold): nestedness (C_{n-1} ⊂ C_n, V_n ⊂ V_{n-1}), the target inside every C_n, and each
        extended region projecting into its set (up to the sample spacing), and the grid probe's
        verdict where the sequence ran one (``log["probe"]``, see :mod:`gaitsynth.regions.probe`).
        With ``viable`` (the model's V_n) a controllable sequence of a target inside V_∞ is also
        checked to lie in V_∞ (C_n ⊂ V_∞)."""
        h = float(np.max(np.diff(self.domain.samples))) if len(self.domain.samples) > 1 else 0.0
        tol = 1e-9 if tol is None else tol
        failed = []
        for n in range(1, len(self.sets)):
            inner, outer = ((self.sets[n - 1], self.sets[n]) if self.kind == "controllable"
                            else (self.sets[n], self.sets[n - 1]))
            if self.kind != "strict" and not inner.issubset(outer, tol=tol):
                failed.append(f"{self.kind} sets not nested at n = {n}: {inner} not in {outer}")
            if self.kind == "controllable" and not self.target.issubset(self.sets[n], tol=tol):
                failed.append(f"target {self.target} not inside C_{n}")
        for control, regions in self.extended.items():
            for n, region in enumerate(regions):
                if region is None or n >= len(self.sets):
                    continue
                if not region.projection().issubset(self.sets[n], tol=h + tol):
                    failed.append(f"the extended region {n} of {control} projects outside set {n}")
        probe = self.log.get("probe")
        if isinstance(probe, dict):
            failed += list(probe.get("messages", []))
        if viable is not None and self.kind == "controllable" and self.target.issubset(viable.last, tol=h + tol):
            for n in range(1, len(self.sets)):   # a viable target: every C_n lies in V_∞ ⊂ V_m (reached or not)
                if not self.sets[n].issubset(viable.last, tol=h + tol):
                    failed.append(f"C_{n} = {self.sets[n]} not inside V_{viable.n} = {viable.last}")
        return failed

    def plot(self, ax: Any = None, control: str | None = None, ns: Any = None) -> Any:
        """The sets X_n on the state axis (``control=None``) or the extended regions of one
        control; returns the Axes."""
        from .plotting import axes_or_new, plot_extended, plot_sets, state_label
        ax = axes_or_new(ax)
        label = state_label(self.model)
        if control is None:
            return plot_sets(ax, self, ns, state_label=label)
        return plot_extended(ax, self, control, ns, state_label=label)


def _accuracy(settings: Any) -> float:
    """The absolute accuracy of the NLP engine's set ends: its replay tolerance."""
    nlp = getattr(settings, "nlp", None)
    return float(nlp.verify_tol) if isinstance(nlp, NLPSettings) else END_ACCURACY


def check_target(model: StepModel, domain: Domain, target: IntervalSet) -> None:
    """Raise ``GaitsynthError`` unless ``target`` is a non-empty set inside V_0 and the domain."""
    lo, hi = model.state_box.lo[0], model.state_box.hi[0]
    if target.is_empty:
        raise ParameterError("target must not be empty", parameter='target', allowed='not be empty')
    tlo, thi = target.bounds
    if tlo < lo or thi > hi:
        raise ParameterError(f"target must lie in V_0 = [{lo:g}, {hi:g}] of {model.name}; "
                             f"got [{tlo:g}, {thi:g}]",
                             parameter='target', allowed=f'lie in V_0 = [{lo:g}, {hi:g}] of {model.name}')
    if thi > domain.state_hi:
        raise ParameterError(f"target must lie below the computed state range end "
                             f"{domain.state_hi:g} (raise state_max)",
                             parameter='target', allowed=f'lie below the computed state range end {domain.state_hi:g} (raise state_max)')


def select_controls(model: StepModel, controls: tuple[str, ...] | None) -> tuple[str, ...]:
    """The model's controls (``None``) or the given subset, checked."""
    names = model.control_names
    chosen = names if controls is None else tuple(controls)
    bad = [c for c in chosen if c not in names]
    if bad or not chosen:
        raise ParameterError(f"controls must be a non-empty subset of {names}; got {controls!r}",
                             parameter='controls', allowed=f'a non-empty subset of {names}')
    return chosen


class RegionEngine:
    """Holds one model's NLP (built once) and domain, and computes sequences with it.

    With ``noise`` the sequences are robust (Sec. 2.2.2): every step must succeed, and land in
    the next set, for every noise within the bounds.  Control noise enters through the model of
    the noisy step (:class:`~gaitsynth.models.noise.NoisyModel`: all scenarios' rows and
    outcomes), state noise through the landing set (each target interval eroded by m_v).
    Robust controllable sets are computed without the incremental rule 2.24 (the outcomes of
    one step may straddle two pieces of C_{n-1}, so Ĉ of a union is not the union of Ĉs).
    """

    def __init__(self, model: StepModel, settings: RegionSettings | None = None,
                 noise: Noise | None = None) -> None:
        self.model = model
        self.settings = settings or RegionSettings()
        self.noise = None if noise is None or noise.is_zero else noise
        if self.noise is not None:
            self.noise.check(model)
        self.step_model = NoisyModel(model, self.noise) if self.noise and self.noise.control else model
        self.log = SolverLog()
        self.nlp = BoundaryNLP(self.step_model, self.settings.nlp, self.log)
        self.domain = make_domain(self.step_model, self.settings.resolution, self.settings.state_max)

    def check_target(self, target: IntervalSet) -> None:
        check_target(self.model, self.domain, target)
        if self.noise is not None and target.measure <= 0:
            raise ParameterError("under noise the target must be a band (lo, hi) with lo < hi: "
                                 "no noisy step lands on a point",
                                 parameter='target')

    def landing(self, target: IntervalSet) -> IntervalSet:
        """Where a step's (noise-free) successor must land for every noisy one to be in ``target``."""
        if self.noise is None:
            return target
        cut = self.domain.state_hi if np.isinf(self.model.state_box.hi[0]) else None
        return self.noise.landing(target, keep_hi=cut)

    def one_step(self, target: IntervalSet, controls: tuple[str, ...] | None = None) -> Any:
        landing = self.landing(target)
        if landing.is_empty:
            return None
        return one_step(self.nlp, self.domain, landing, controls)

    def _log(self, t0: float) -> dict[str, Any]:
        out = self.log.summary()
        out["wall_seconds"] = round(time.perf_counter() - t0, 4)
        return out

    def _controls(self, controls: tuple[str, ...] | None) -> tuple[str, ...]:
        return select_controls(self.model, controls)

    def controllable(self, target: IntervalSet, progress: Callable[[int], None] | None = None,
                     controls: tuple[str, ...] | None = None) -> RegionSequence:
        """C_n and C̄_n for n = 1..n_max by 2.24/2.25 (with C_n = Ĉ_n ∪ C_{n-1}, eq. 2.8);
        extended regions for ``controls`` (default: all)."""
        self.check_target(target)
        controls = self._controls(controls)
        t0 = time.perf_counter()
        first = self.one_step(target, controls)
        if first is None:
            first = OneStepRegion(IntervalSet.empty(), {k: ExtendedRegion.empty(k, self.domain.samples) for k in controls})
        sets = [target, first.projection.union(target)]
        self._resolvable(sets[1], "C_1")
        ext: dict[str, list[ExtendedRegion | None]] = {k: [None, v] for k, v in first.extended.items()}
        conv = ext_conv = None
        truncated = False
        for n in range(2, self.settings.steps + 1):
            if progress:
                progress(n)
            new = sets[n - 1] if self.noise is not None else sets[n - 1].difference(sets[n - 2])
            acc = _accuracy(self.settings)
            if new.is_empty or is_stationary(sets[n - 2], sets[n - 1], 0.0,
                                             floor=exact_tolerance(sets[n - 2], sets[n - 1], acc)):
                step = None
            else:
                step = self.one_step(new, controls)
            nxt = sets[n - 1] if step is None else sets[n - 1].union(step.projection)
            sets.append(nxt)
            for k in ext:
                prev = ext[k][-1]
                if step is None:
                    ext[k].append(prev)
                else:  # C̄_n = Ĉ̄(C_{n-1}) (2.14), so gaps are checked against C_{n-1}
                    joined = prev.union(step.extended[k])  # type: ignore[union-attr]
                    ext[k].append(close_gaps(self.nlp, self.domain, joined, self.landing(sets[n - 1])))
            conv, ext_conv = self._convergence(sets, ext, conv, ext_conv)
            truncated = self._truncated(sets[-1])
            if truncated:  # the set reached the cut of an unbounded state range: it may grow on
                conv = ext_conv = None
                break
            if conv is not None and ext_conv is not None and self._settled("controllable", sets) or self._over_budget():
                break
        return self._probed(RegionSequence("controllable", target, sets, ext, conv, ext_conv, self.domain,
                                           self._log(t0), truncated=truncated, model=self.model,
                                           settings=self.settings, noise=self.noise))

    def _iterate(self, kind: Kind, first: IntervalSet, progress: Callable[[int], None] | None,
                 controls: tuple[str, ...] | None = None) -> RegionSequence:
        """X_n = proj Ĉ̄(X_{n-1}) with X̄_n = Ĉ̄(X_{n-1}): viable (2.20-2.22) and strict (2.6)."""
        controls = self._controls(controls)
        t0 = time.perf_counter()
        sets = [first]
        ext: dict[str, list[ExtendedRegion | None]] = {k: [None] for k in controls}
        conv = ext_conv = None
        truncated = truncated_viable = False
        for n in range(1, self.settings.steps + 1):
            if progress:
                progress(n)
            step = self.one_step(sets[-1], controls) if not sets[-1].is_empty else None
            for k in ext:
                ext[k].append(close_gaps(self.nlp, self.domain, step.extended[k], self.landing(sets[-1])) if step
                              else ExtendedRegion.empty(k, self.domain.samples))
            sets.append(step.projection if step else IntervalSet.empty())
            truncated_viable = kind == "viable" and self._truncated(sets[-1])
            if n == 1:
                self._resolvable(sets[1], f"{'V' if kind == 'viable' else 'Ĉ'}_1")
            conv, ext_conv = self._convergence(sets, ext, conv, ext_conv)
            truncated = kind == "strict" and self._truncated(sets[-1])
            if truncated:
                conv = ext_conv = None
                break
            if conv is not None and ext_conv is not None and self._settled(kind, sets) or self._over_budget():
                break
        return self._probed(RegionSequence(kind, first, sets, ext, conv, ext_conv, self.domain, self._log(t0),
                                           truncated=truncated or truncated_viable, model=self.model, settings=self.settings,
                                           noise=self.noise))

    def _probed(self, seq: RegionSequence) -> RegionSequence:
        """``seq`` with the grid probe's verdict in its log (nominal sequences; the robust ones
        have no grid counterpart of the same resolution here)."""
        if self.noise is None and self.settings.probe.enabled:
            return dataclasses.replace(seq, log={**seq.log, "probe": grid_probe(seq, self.settings.probe)})
        return seq

    def viable(self, progress: Callable[[int], None] | None = None,
               controls: tuple[str, ...] | None = None, start: IntervalSet | None = None) -> RegionSequence:
        """V_0 (the state box, cut at the domain end) and V_n, V̄_n by 2.21-2.22.  ``start``
        replaces V_0 by a set known to contain V_∞ and to contain its own one-step set (the
        kernel of a smaller noise), from which the iteration converges to the same V_∞."""
        first = self.domain.box if start is None else start.intersection(self.domain.box)
        return self._iterate("viable", first, progress, controls)

    def strict(self, target: IntervalSet, progress: Callable[[int], None] | None = None,
               controls: tuple[str, ...] | None = None) -> RegionSequence:
        """Ĉ_n = Ĉ(Ĉ_{n-1}), Ĉ_0 = C_0 (eq. 2.6): reach the target in exactly n steps."""
        self.check_target(target)
        return self._iterate("strict", target, progress, controls)

    def _resolvable(self, first: IntervalSet, name: str) -> None:
        """Refuse a first set narrower than :data:`RESOLVABLE` times the replay tolerance (a point
        is fine): the tolerances do not scale below it, so the answer would be wrong, not small."""
        if first.is_empty:
            return
        lo, hi = first.bounds
        floor = RESOLVABLE * self.settings.nlp.verify_tol
        if 0 < hi - lo < floor:
            raise ParameterError(f"{name} = [{lo:.9g}, {hi:.9g}] is {hi - lo:.2g} wide, narrower than the boundary NLPs "
                                 f"resolve ({RESOLVABLE} x their replay tolerance verify_tol = "
                                 f"{self.settings.nlp.verify_tol:g}): the limits make the regions too small to compute "
                                 f"(rescale the model, or loosen the limit that makes them so small)",
                                 parameter=name)

    def _over_budget(self) -> bool:
        """With ``n_max="auto"``: the NLP budget is spent."""
        return self.settings.auto and self.log.nlp_solves >= AUTO_SOLVE_BUDGET

    def _settled(self, kind: Kind, sets: list[IntervalSet]) -> bool:
        """Whether to stop where C_n and C̄_n stopped changing within the tolerance: with a given
        n_max yes; with ``n_max="auto"`` only once the sets' limit is known as converged (a slow
        tail within the tolerance may still move far; an extrapolation alone never stops it)."""
        if not self.settings.auto:
            return True
        return sequence_limit(sets, kind, self.settings.tol, domain=(self.domain.state_lo, self.domain.state_hi),
                              accuracy=_accuracy(self.settings), extrapolate=False).status == "converged"

    def _truncated(self, current: IntervalSet) -> bool:
        hi = current.bounds[1]
        return bool(np.isinf(self.model.state_box.hi[0]) and np.isfinite(hi)
                    and hi >= self.domain.state_hi - 1e-9 and len(current.intervals) > 0)

    def _convergence(self, sets: list[IntervalSet], ext: dict[str, list[ExtendedRegion | None]],
                     conv: int | None, ext_conv: int | None) -> tuple[int | None, int | None]:
        n, tol = len(sets) - 1, self.settings.tol
        if conv is None and is_stationary(sets[n - 1], sets[n], tol):
            conv = n - 1
        if ext_conv is None and n >= 2 and all(
                ((prev := e[n - 1]) is not None and (cur := e[n]) is not None and cur.max_difference(prev) <= tol)
                for e in ext.values()):
            ext_conv = n - 1
        return conv, ext_conv


def controllable_sequence(model: StepModel, target: IntervalSet,
                          settings: RegionSettings | None = None) -> RegionSequence:
    return RegionEngine(model, settings).controllable(target)


def viable_sequence(model: StepModel, settings: RegionSettings | None = None) -> RegionSequence:
    return RegionEngine(model, settings).viable()


def strict_sequence(model: StepModel, target: IntervalSet,
                    settings: RegionSettings | None = None) -> RegionSequence:
    return RegionEngine(model, settings).strict(target)
