"""The robustness limit of a model (thesis Sec. 2.2.2 carried to its end): the largest bounded
noise for which *any* controller can keep walking.

The robust viability kernel K(m) is the largest set of states from which some control keeps
every noisy outcome inside it (:func:`gaitsynth.viable` with ``noise``).  It shrinks as m grows
(more noise, fewer safe controls), so two thresholds exist per noise kind:

* ``M_star``: the largest m with K(m) non-empty: above it no controller survives worst-case
  noise of that size from anywhere;
* ``M_star_nominal``: the largest m with the nominal gait's state in K(m): above it no
  controller survives it from the nominal gait.

Both are found by one bisection that updates both brackets at every evaluation.  Every kernel
after the first is iterated from the kernel of the largest noise known to leave it non-empty (a
superset of K(m) that the robust one-step map only shrinks), which is exact and cuts the
iterations.  A kernel iteration that has not converged within ``n_max`` steps decides nothing
and counts as empty (the reported thresholds stay lower bounds); such evaluations are counted.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from ..errors import ConvergenceError, ParameterError, check_int
from ..models import StepModel
from ..models.noise import Noise, PushoffRule
from ..results import Result
from .grid import GridSettings
from .nlp import NLPSettings
from .one_step import DEFAULT_CAPS
from .robust_grid import RobustTable, robust_grid_sets
from .sequences import RegionEngine, RegionSettings
from .sets import IntervalSet

__all__ = ["LimitSettings", "RobustnessLimit", "KernelAt", "robustness_limit", "kernel_evaluator"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class LimitSettings:
    """How the limit is computed.

    Parameters
    ----------
    engine : {"nlp", "grid"}
        Robust boundary NLPs (kernel ends exact; the interior sampled at ``resolution`` states
        for gaps) or the brute-force robust grid (``grid`` nodes).
    resolution : int
        State samples of the NLP engine's bands (the kernel's ends come from the hull NLPs).
    controls : tuple of str
        The controls whose bands the NLP engine samples (one suffices for the projection).
    n_max : int
        Largest number of kernel iterations per noise level.
    tol : float
        Width of the final brackets.
    bracket : float, optional
        Upper end of the search (default: half the width of the state box for ``v``, of the
        control's box otherwise); doubled up to four times while the kernel is still non-empty.
    grid : GridSettings, optional
        Nodes of the grid engine (default 401 states, 181 x 121 controls).
    nlp : NLPSettings, optional
        Settings of the boundary NLPs.
    sweep : int
        Extra kernels at evenly spaced levels in (0, M*) after the bisection (the picture of
        the kernel shrinking to the limit; 0 for none).
    """

    engine: Literal["nlp", "grid"] = "nlp"
    resolution: int = 41
    controls: tuple[str, ...] | None = None
    n_max: int = 200
    tol: float = 1e-4
    bracket: float | None = None
    grid: GridSettings | None = None
    nlp: NLPSettings | None = None
    sweep: int = 8

    def __post_init__(self) -> None:
        object.__setattr__(self, "sweep", check_int("sweep", self.sweep, 0))
        if self.engine not in ("nlp", "grid"):
            raise ParameterError(f"engine must be 'nlp' or 'grid', got {self.engine!r}", parameter='engine', allowed="'nlp' or 'grid'")
        object.__setattr__(self, "resolution", check_int("resolution", self.resolution, 3))
        object.__setattr__(self, "n_max", check_int("n_max", self.n_max, 1))
        if not (isinstance(self.tol, (int, float)) and math.isfinite(self.tol) and self.tol > 0):
            raise ParameterError(f"tol must be a finite number > 0, got {self.tol!r}", parameter='tol', allowed='a finite number > 0')
        if self.bracket is not None and not (math.isfinite(self.bracket) and self.bracket > 0):
            raise ParameterError(f"bracket must be a finite number > 0, got {self.bracket!r}", parameter='bracket', allowed='a finite number > 0')


@dataclasses.dataclass(frozen=True)
class KernelAt:
    """One evaluation: the kernel K(m), whether its iteration converged, and after how many steps."""

    m: float
    kernel: IntervalSet
    converged: bool
    steps: int


@dataclasses.dataclass(frozen=True, kw_only=True)
class RobustnessLimit(Result):
    """The robustness limit of one noise kind (see the module docstring).

    ``bracket`` and ``bracket_nominal`` hold the last (non-empty, empty) noise levels of each
    bisection: the thresholds lie inside them, ``M_star`` and ``M_star_nominal`` are their
    lower ends (levels at which the kernel was computed and found non-empty / to contain the
    nominal state).  ``evaluations`` are all the kernels computed, by noise level.
    """

    kind: str
    pushoff: str
    M_star: float
    M_star_nominal: float | None
    nominal: float | None
    bracket: tuple[float, float]
    bracket_nominal: tuple[float, float] | None
    evaluations: list[KernelAt]
    undecided: int
    """Evaluations whose iteration did not converge within ``n_max`` (counted as empty)."""
    model: Any
    settings: LimitSettings
    log: dict[str, Any]

    def kernel(self, m: float | None = None) -> IntervalSet:
        """The computed kernel at the evaluated level nearest ``m`` (default: at ``M_star``)."""
        target = self.M_star if m is None else m
        best = min(self.evaluations, key=lambda e: abs(e.m - target))
        return best.kernel

    def plot(self, ax: Any = None) -> Any:
        """The kernels K(m) as horizontal bars against m (the kernel shrinking to the limit),
        with M* and M*_nominal marked; returns the Axes."""
        from .plotting import axes_or_new, state_label
        ax = axes_or_new(ax)
        done = sorted((e for e in self.evaluations if e.converged), key=lambda e: e.m)
        if done and all(len(e.kernel.intervals) <= 1 for e in done):   # one interval each: a band
            m = np.array([e.m for e in done])
            ends = np.array([e.kernel.intervals[0] if len(e.kernel.intervals) else (np.nan, np.nan) for e in done])
            ax.fill_between(m, ends[:, 0], ends[:, 1], color="C0", alpha=0.35, step="pre", lw=0)
        for e in sorted(self.evaluations, key=lambda e: e.m):
            for lo, hi in e.kernel.intervals:
                ax.plot([e.m, e.m], [lo, hi], "-", color="C0" if e.converged else "0.6", lw=1.5)
        ax.axvline(self.M_star, color="C3", ls="--", label=f"$M^*_{self.kind}$ = {self.M_star:.4f}")
        if self.M_star_nominal is not None and self.nominal is not None:
            ax.axvline(self.M_star_nominal, color="C2", ls=":", label=f"nominal kept to {self.M_star_nominal:.4f}")
            ax.axhline(self.nominal, color="k", lw=0.6)
        ax.set_xlabel(f"noise bound $m_{self.kind}$")
        ax.set_ylabel(state_label(self.model))
        ax.set_title(f"robust viability kernel K(m), noise on {self.kind}")
        ax.legend(fontsize=8)
        return ax


def _default_bracket(model: StepModel, kind: str) -> float:
    if kind == "v":
        lo, hi = model.state_box.lo[0], model.state_box.hi[0]
        hi = min(hi, DEFAULT_CAPS.get(model.state_names[0], hi))
        return 0.5 * (hi - lo)
    j = model.control_names.index(kind)
    lo, hi = model.control_box.lo[j], model.control_box.hi[j]
    hi = hi if math.isfinite(hi) else DEFAULT_CAPS.get(kind, 2.0)
    return 0.5 * (hi - lo)


def kernel_evaluator(model: StepModel, kind: str, pushoff: PushoffRule, settings: LimitSettings,
                     top: float) -> tuple[Callable[[float, IntervalSet | None], KernelAt], Callable[[], dict[str, Any]]]:
    """A function m, start -> K(m) (iterated from ``start``, default the whole state range) for
    one engine, and a function returning the solver totals so far."""
    totals: dict[str, Any] = {"nlp_solves": 0, "failures": 0, "infeasible": 0, "transitions": 0}
    if settings.engine == "grid":
        gsettings = settings.grid or GridSettings(state_points=401, control_points=(181, 121))
        tables: list[RobustTable] = []

        def table_for(m: float) -> RobustTable:
            """The table, rebuilt with a wider margin when a larger noise is asked for."""
            if not tables or (kind != "v" and m > tables[0].reach(kind)):
                tables[:] = [RobustTable.build(model, Noise.of(kind, max(m, top), pushoff=pushoff), gsettings)]
                totals["transitions"] += int(tables[0].successor.size)
                # the grid resolves a noise bound to one node spacing of the noisy axis
                axis = tables[0].state_axis if kind == "v" else tables[0].control_axes[model.control_names.index(kind)]
                totals["noise_resolution"] = float(axis[1] - axis[0])
            return tables[0]

        def grid_kernel(m: float, start: IntervalSet | None) -> KernelAt:
            table = table_for(m)
            axis = table.state_axis
            sets, _, conv = robust_grid_sets(table, Noise.of(kind, m, pushoff=pushoff), "viable", n_max=settings.n_max,
                                             start=None if start is None else start.contains(axis, tol=1e-12),
                                             keep_feasible=False)
            return KernelAt(m, IntervalSet.from_mask(axis, sets[-1]), conv is not None, len(sets) - 1)
        return grid_kernel, lambda: dict(totals)

    rs = RegionSettings(resolution=settings.resolution, n_max=settings.n_max, nlp=settings.nlp or NLPSettings())
    controls = settings.controls or model.control_names[:1]

    def nlp_kernel(m: float, start: IntervalSet | None) -> KernelAt:
        eng = RegionEngine(model, rs, Noise.of(kind, m, pushoff=pushoff))
        seq = eng.viable(controls=controls, start=start)
        for key in ("nlp_solves", "failures", "infeasible"):
            totals[key] += int(seq.log.get(key, 0))
        return KernelAt(m, seq.last, seq.converged_at is not None, seq.n)
    return nlp_kernel, lambda: dict(totals)


def robustness_limit(model: StepModel, kind: str, *, nominal: float | None = None,
                     pushoff: PushoffRule = "clip", settings: LimitSettings | None = None,
                     progress: Callable[[str], None] | None = None) -> RobustnessLimit:
    """The largest noise of one kind that any controller of ``model`` can survive.

    Parameters
    ----------
    model : StepModel
        A model with a one-dimensional state (Ranger's IP: ``gs.ranger()``).
    kind : {"v", "x", "p"} or a control name
        Noise on the state (6.15a) or on one control (6.15b-c).
    nominal : float, optional
        The nominal gait's state (e.g. Ranger's θ̇* = 0.19); gives ``M_star_nominal``.
    pushoff : {"clip", "fail"}
        A noisy push-off below zero is clipped to zero or is a failure.
    settings : LimitSettings, optional
        Engine, resolution, iterations, tolerance, bracket.
    progress : callable, optional
        Called with a line per evaluated noise level.

    Returns
    -------
    RobustnessLimit
        M*, M*_nominal, their brackets, every kernel computed, the solver totals.

    Raises
    ------
    ParameterError
        For an unknown noise kind, a nominal state outside the state box, or a kernel still
        non-empty at 16 times the bracket.
    """
    s = settings or LimitSettings()
    if not isinstance(model, StepModel) or len(model.state_names) != 1:
        raise ParameterError("model must be a StepModel with a one-dimensional state",
                             parameter='model', allowed='a StepModel with a one-dimensional state')
    if kind != "v" and kind not in model.control_names:
        raise ParameterError(f"kind must be 'v' or one of the controls {', '.join(model.control_names)}; got {kind!r}",
                             parameter='kind', allowed=f"'v' or one of the controls {', '.join(model.control_names)}")
    if pushoff not in ("clip", "fail"):
        raise ParameterError(f"pushoff must be 'clip' or 'fail', got {pushoff!r}", parameter='pushoff', allowed="'clip' or 'fail'")
    if nominal is not None and not (model.state_box.lo[0] <= nominal <= model.state_box.hi[0]):
        raise ParameterError(f"nominal must lie in the state box [{model.state_box.lo[0]:g}, {model.state_box.hi[0]:g}]; "
                             f"got {nominal!r}",
                             parameter='nominal', allowed=f'lie in the state box [{model.state_box.lo[0]:g}, {model.state_box.hi[0]:g}]')
    say = progress or (lambda _: None)
    t0 = time.perf_counter()
    hi = s.bracket or _default_bracket(model, kind)
    evaluate, totals = kernel_evaluator(model, kind, pushoff, s, hi)
    evaluations: list[KernelAt] = []
    undecided = 0

    def run(m: float, start: IntervalSet | None) -> tuple[bool, bool]:
        nonlocal undecided
        k = evaluate(m, start)
        evaluations.append(k)
        undecided += int(not k.converged)
        alive = k.converged and not k.kernel.is_empty
        holds = alive and nominal is not None and bool(k.kernel.contains(nominal, tol=1e-12))
        say(f"m_{kind} = {m:.6g}: K = {k.kernel} after {k.steps} steps{'' if k.converged else ' (not converged)'}")
        return alive, holds

    alive0, holds0 = run(0.0, None)
    if not alive0:
        raise ParameterError(f"{model.name} has an empty viability kernel without noise", parameter='model')
    for _ in range(5):
        alive, _ = run(hi, _start(evaluations, 0.0))
        if not alive:
            break
        hi *= 2
    else:
        raise ConvergenceError(f"the kernel is still non-empty at m_{kind} = {hi / 2:g}; give a larger bracket")
    b1 = [0.0, hi]
    b2: list[float] | None = [0.0, hi] if nominal is not None and holds0 else None
    while (b1[1] - b1[0] > s.tol) or (b2 is not None and b2[1] - b2[0] > s.tol):
        pick = b1 if b2 is None or b1[1] - b1[0] >= b2[1] - b2[0] else b2
        m = 0.5 * (pick[0] + pick[1])
        alive, holds = run(m, _start(evaluations, m))
        if alive:
            b1[0] = max(b1[0], m)
        else:
            b1[1] = min(b1[1], m)
        if b2 is not None:
            if holds:
                b2[0] = max(b2[0], m)
            else:
                b2[1] = min(b2[1], m)
            b1[0] = max(b1[0], b2[0])
    for m in np.linspace(0.0, b1[0], s.sweep + 2)[1:-1]:
        run(float(m), _start(evaluations, float(m)))
    log = {**totals(), "seconds": round(time.perf_counter() - t0, 3), "engine": s.engine}
    return RobustnessLimit(kind=kind, pushoff=pushoff, M_star=b1[0], nominal=nominal,
                           M_star_nominal=None if b2 is None else b2[0], bracket=(b1[0], b1[1]),
                           bracket_nominal=None if b2 is None else (b2[0], b2[1]),
                           evaluations=sorted(evaluations, key=lambda e: e.m), undecided=undecided,
                           model=model, settings=s, log=log)


def _start(evaluations: list[KernelAt], m: float) -> IntervalSet | None:
    """The kernel of the largest evaluated noise <= m that converged non-empty: a superset of
    K(m) to iterate from."""
    below = [e for e in evaluations if e.m <= m and e.converged and not e.kernel.is_empty]
    return max(below, key=lambda e: e.m).kernel if below else None

