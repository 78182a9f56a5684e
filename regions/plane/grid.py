"""n-step controllable regions of the 3D IP in the (γ0, v0) plane (thesis App. E, Sec. 2.7).

Each region C_n is stored per lean slice γ0 as a speed interval [lo, hi] (NaN: empty) found by
the boundary problems of :class:`regions.multistep.MultiStepNLP` (extremise v0 subject to an
n-step plan that reaches the goal), swept outward from the middle slice with warm starts from the
neighbour and cold restarts where that fails.  Every boundary point keeps its witness plan, which
is replayed through the numeric ODE model before it is accepted; C_n is the union over k <= n
(rule 2.19), so the intervals are widened by those of C_{n-1}.

The second method is :func:`membership`: the feasibility NLPs at the fixed states of a grid
(fewest steps k <= n_max per state), each success replayed; :func:`agreement` compares the two.
The grid method also serves goals whose slices are not intervals (the heading-specific ones).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np

from ... import work
from ...errors import ParameterError, check_flags, check_int
from ...models.ip3d import IP3D
from ...results import Result
from ..status import SolverStatus
from .multistep import GUESS_GAITS, REPLAY_TOL, Goal, MultiStepNLP, NLPSpec, Plan, StepTimeBounds, multistep_nlp, replay

__all__ = ["PlaneRegions", "PlaneGrid", "controllable_plane", "membership", "start_membership", "membership_jobs",
           "membership_libraries", "agreement", "mirror_partners", "solved_rows"]

RESTART_SPEEDS = (0.15, 0.45, 0.75)
"""Initial speeds of the cold restarts of a boundary problem."""
POLISH_SUBSTEPS = 128
"""RK4 substeps of the polishing solve: a boundary found on the coarse NLP model is re-solved on
this finer one (a few warm iterations) so that its active constraints hold in the ODE replay."""
RESIDUAL_TOL = 1e-5
"""Goal residual a replayed witness must reach (E, L and heading of the last heel strike)."""
GRID_COMPILE_HORIZON = 1
"""The longest horizon whose coarse feasibility NLPs a membership grid with ``compiled=None``
compiles to C unless ``compile_horizon`` says otherwise.  The C code runs the same operations as
CasADi's virtual machine, so the plans are identical.  Built unoptimised (``-O0``), the one-step
NLP took ~4 s to build and made a one-step grid ~1.6x faster, and the two- to four-step ones
(~20, ~55 and ~95 s to build) solved 1.6-2.8x faster.  Built at ``-O1`` on the split code
(:data:`regions.plane.multistep.BUILD_FLAGS`) the builds take ~4x longer (one step ~10 s, two
~1 min, four ~5 min, per goal kind and limits of the actuation: the parameters are constants of
the code) and the solves are ~2x faster again (the full heading grid's 4-step rows 2.3x): worth it
for a large grid or one run again (the libraries are cached), not for a small one-off grid."""


@dataclasses.dataclass(frozen=True)
class PlaneRegions(Result):
    """C_1..C_n_max of one goal: ``lo``/``hi`` (n_max, len(gammas)) speed bounds, NaN = empty;
    ``statuses[n - 1][i]`` the solver outcomes of the accepted (or last tried) solves of slice i
    (upper bound, then lower); ``failures`` the slices where no witness survived its replay, as
    (n, γ0, bound, status); ``mirrored_slices`` the slices whose first boundary (n = 1, the first
    end solved) was read from their mirror image (:func:`mirror_partners`) instead of solved."""

    goal: Goal
    gammas: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    statuses: tuple[tuple[tuple[SolverStatus, ...], ...], ...]
    failures: tuple[tuple[int, float, str, SolverStatus], ...]
    witnesses: tuple[tuple[Plan | None, ...], ...]
    mirrored_slices: int = 0

    @property
    def n_max(self) -> int:
        return int(self.lo.shape[0])

    def area(self, n: int) -> float:
        """μ(C_n) in the (γ0, v0) plane by the trapezoid rule over the slices."""
        width = np.nan_to_num(self.hi[n - 1] - self.lo[n - 1], nan=0.0)
        return float(np.trapezoid(np.clip(width, 0, None), self.gammas))

    def contains(self, n: int, gamma: float, v0: float) -> bool:
        """Whether (γ0, v0) lies in C_n, interpolating the bounds between slices."""
        lo = np.interp(gamma, self.gammas, np.nan_to_num(self.lo[n - 1], nan=np.inf))
        hi = np.interp(gamma, self.gammas, np.nan_to_num(self.hi[n - 1], nan=-np.inf))
        return bool(lo <= v0 <= hi)

    def to_json(self) -> dict[str, object]:
        return {
            "goal": dataclasses.asdict(self.goal), "gammas": self.gammas.tolist(),
            "controllable": {str(n + 1): {"lo": _nan_none(self.lo[n]), "hi": _nan_none(self.hi[n])}
                             for n in range(self.n_max)},
            "area": {str(n): self.area(n) for n in range(1, self.n_max + 1)},
            "solver_failures": [[n, g, b, s.value] for n, g, b, s in self.failures],
            "mirrored_slices": self.mirrored_slices,
        }

    def plot(self, ax: Any = None, n: int | None = None) -> Any:
        """The speed interval of C_n per lean slice (all n by default); returns the Axes."""
        from ..plotting import axes_or_new
        ax = axes_or_new(ax)
        for k in ([n] if n is not None else range(self.n_max, 0, -1)):
            ax.fill_between(self.gammas, self.lo[k - 1], self.hi[k - 1], where=np.isfinite(self.lo[k - 1]),
                            alpha=0.5, label=f"$C_{k}$")
        ax.set_xlabel(r"lean $\gamma_0$")
        ax.set_ylabel(r"speed $v_0$")
        ax.set_title(self.goal.label(), fontsize=9)
        ax.legend(fontsize=7)
        return ax


def _nan_none(a: np.ndarray) -> list[float | None]:
    return [None if not np.isfinite(x) else float(x) for x in a]


def _verified(model: IP3D, goal: Goal, gamma: float, plan: Plan) -> bool:
    """A converged boundary plan whose replay from (γ0, v0) reaches the goal."""
    return bool(plan.success and np.isfinite(plan.v0)
                and _replayed(model, goal, (gamma, max(plan.v0, 0.0)), plan))


def _seed(seed: MultiStepNLP, goal: Goal, gamma: float, speed: float,
          seeds: dict[tuple[float, float], Plan]) -> Plan:
    """The feasible plan of the interior state (γ0, speed) a cold restart starts from (each cold
    guess gait in turn until one converges), solved once per state: the upper and lower boundary
    problems of a slice restart from the same states, and the solves are deterministic."""
    key = (gamma, speed)
    if key not in seeds:
        for variant in range(len(GUESS_GAITS)):
            inner = seed.solve((gamma, speed), goal, variant)
            if inner.success:
                break
        seeds[key] = inner
    return seeds[key]


def _boundary(model: IP3D, nlp: MultiStepNLP, fine: MultiStepNLP, seed: MultiStepNLP, goal: Goal,
              gamma: float, warm: Plan | None, seeds: dict[tuple[float, float], Plan]
              ) -> tuple[Plan | None, SolverStatus]:
    """The verified extreme speed on one slice: warm start first, then cold restarts from the
    feasible plans of interior states (speeds :data:`RESTART_SPEEDS`, see :func:`_seed`); each
    converged coarse solution is polished on the fine model before its replay."""
    best: Plan | None = None
    status = SolverStatus.NOT_RUN
    starts: list[Plan | float] = ([warm] if warm is not None else []) + list(RESTART_SPEEDS)
    for start in starts:
        if isinstance(start, float):
            inner = _seed(seed, goal, gamma, start, seeds)
            if not inner.success:
                status = inner.status
                continue
            start = dataclasses.replace(inner, v0=start)
            cold = True
        else:
            cold = False
        plan = nlp.solve((gamma, start.v0), goal, start)
        if plan.success:
            plan = fine.solve((gamma, plan.v0), goal, plan)
        status = plan.status
        if _verified(model, goal, gamma, plan):
            better = best is None or ((plan.v0 > best.v0) if nlp.extremise == "max"
                                      else (plan.v0 < best.v0))
            if better:
                best = plan
            if not cold:
                break   # the warm start converged to a verified point: trust the continuation
    return best, (best.status if best is not None else status)


def _image(model: IP3D, goal: Goal, gamma: float, solved: tuple[Plan | None, SolverStatus] | None
           ) -> tuple[Plan | None, SolverStatus] | None:
    """The boundary of slice ``gamma`` as the mirror image of its partner's (``solved``: the
    partner's plan and status, None where it has none yet): the mirrored witness where it
    passes the replay every witness passes, the partner's failure where it has no witness;
    None (solve the slice) otherwise."""
    if solved is None:
        return None
    plan, status = solved
    if plan is None:
        return None, status
    image = plan.mirrored()
    return (image, status) if _verified(model, goal, gamma, image) else None


def checked_ends(ends: Any) -> tuple[str, ...]:
    """``ends`` of :func:`controllable_plane` as a tuple, or an error naming it."""
    try:
        out = tuple(ends) if not isinstance(ends, str) else ()
    except TypeError:
        out = ()
    if not out or any(e not in ("max", "min") for e in out) or len(set(out)) < len(out):
        raise ParameterError(f"ends must be 'max' and/or 'min' (a sequence, each once), got {ends!r}",
                             parameter='ends', allowed="'max' and/or 'min' (a sequence, each once)")
    return out


def controllable_plane(model: IP3D, goal: Goal, n_max: int = 4,
                       gammas: Sequence[float] | np.ndarray | None = None,
                       progress: Callable[[str], None] | None = None,
                       bounds: StepTimeBounds | None = None,
                       ends: Sequence[str] = ("max", "min"), *, mirror: bool = True) -> PlaneRegions:
    """C_1..C_n_max of ``goal`` on the lean slices ``gammas`` (default 24 in [-0.6, 0.6]);
    ``bounds``: the NLPs' step-time safeguards (:class:`regions.multistep.StepTimeBounds`);
    ``ends``: the boundary problems solved, ``"max"`` (upper speed bound ``hi``) and/or
    ``"min"`` (``lo``); an end not asked for stays NaN (and so does the area).  ``mirror``: where
    the model and the goal are mirror-symmetric (:func:`mirror_partners`), a slice whose mirror
    image -γ0 the sweep (from the middle slice outward, the upper side first) solved already
    takes its bounds, statuses and mirrored witness, which is replayed like every witness (and
    the slice solved where the replay fails); ``False`` solves every slice.

    An even count keeps γ0 = 0 off the grid: there v0 -> 0 is the upright equilibrium, which
    never falls, so the lower bound is an infimum no finite plan attains."""
    n_max = check_int("n_max", n_max, 1)
    g = np.linspace(-0.6, 0.6, 24) if gammas is None else np.asarray(gammas, float)
    if g.ndim != 1 or len(g) < 2 or np.any(np.diff(g) <= 0) or np.any(np.abs(g) >= math.pi / 2):
        raise ParameterError("gammas must be increasing lean angles in (-pi/2, pi/2), at least two",
                             parameter='gammas', allowed='increasing lean angles in (-pi/2, pi/2), at least two')
    ends = checked_ends(ends)
    check_flags(mirror=mirror)
    lo = np.full((n_max, len(g)), np.nan)
    hi = np.full((n_max, len(g)), np.nan)
    statuses: list[tuple[tuple[SolverStatus, ...], ...]] = []
    failures: list[tuple[int, float, str, SolverStatus]] = []
    witnesses: list[tuple[Plan | None, ...]] = []
    mid = int(np.argmin(np.abs(g)))
    order = [list(range(mid, len(g))), list(range(mid - 1, -1, -1))]
    partner = _partners(model, goal, g, mirror)
    mirrored, first = 0, next(b for b in ("max", "min") if b in ends)
    for n in range(1, n_max + 1):
        row_status: list[tuple[SolverStatus, ...]] = [() for _ in g]
        row_wit: list[Plan | None] = [None for _ in g]
        upper = MultiStepNLP(model, n, goal.kind, extremise="max", bounds=bounds)
        upper_fine = MultiStepNLP(model, n, goal.kind, extremise="max", substeps=POLISH_SUBSTEPS, bounds=bounds)
        seed_nlp = multistep_nlp(model, n, goal.kind, max_iter=80, bounds=bounds)
        seeds: dict[tuple[float, float], Plan] = {}
        problems = {"max": (upper, upper_fine, hi), "min": (upper.flipped(), upper_fine.flipped(), lo)}
        for bound in ("max", "min"):
            if bound not in ends:
                continue
            nlp, fine, target = problems[bound]
            seed: Plan | None = None
            done: dict[int, tuple[Plan | None, SolverStatus]] = {}
            for path in order:
                warm = seed
                for i in path:
                    image = _image(model, goal, float(g[i]), done.get(int(partner[i])) if partner[i] != i else None)
                    if image is not None:    # the mirror image of a slice solved already
                        plan, status = image
                        mirrored += n == 1 and bound == first
                    else:
                        plan, status = _boundary(model, nlp, fine, seed_nlp, goal, float(g[i]), warm, seeds)
                    done[i] = plan, status
                    row_status[i] = row_status[i] + (status,)
                    if plan is None:
                        failures.append((n, float(g[i]), bound, status))
                    else:
                        target[n - 1, i] = max(plan.v0, 0.0)
                        row_wit[i] = row_wit[i] or plan
                    warm = plan
                    if i == mid:
                        seed = plan
        if n > 1:   # C_n = C_{n-1} ∪ C_1(C_{n-1}) (2.19)
            hi[n - 1] = np.fmax(hi[n - 1], hi[n - 2])
            lo[n - 1] = np.fmin(lo[n - 1], lo[n - 2])
        statuses.append(tuple(row_status))
        witnesses.append(tuple(row_wit))
        if progress:
            progress(f"{goal.label()}: C_{n} area {float(np.trapezoid(np.nan_to_num(hi[n-1]-lo[n-1]), g)):.4f}")
    return PlaneRegions(goal, g, lo, hi, tuple(statuses), tuple(failures), tuple(witnesses), int(mirrored))


@dataclasses.dataclass(frozen=True)
class PlaneGrid(Result):
    """Membership of grid states in C_1..C_n_max: ``steps[i, j]`` is the fewest steps k <= n_max
    of a replay-verified plan from (gammas[i], speeds[j]) to the goal, 0 where the solvers found
    none, -1 outside V_0.  A state with no plan is *undecided* (:attr:`undecided`), not proved
    outside: the NLPs are local and no certificate of infeasibility is computed, so μ(C_n) by
    :meth:`area` is an inner bound (only -1, outside V_0, is proved outside).  ``unresolved``
    counts those of them where some solve ended in a failure other than a locally detected
    infeasibility (a local solver's "don't know"; a state proved outside V_1 by
    :func:`takes_no_step` is not solved and not counted);
    ``mirrored_rows`` the lean rows read from their mirror image instead of solved
    (:func:`mirror_partners`; their unresolved points are counted again)."""

    goal: Goal
    n_max: int
    gammas: np.ndarray
    speeds: np.ndarray
    steps: np.ndarray
    unresolved: int
    mirrored_rows: int = 0

    @property
    def cell(self) -> float:
        return float(np.mean(np.diff(self.gammas)) * np.mean(np.diff(self.speeds)))

    def mask(self, n: int) -> np.ndarray:
        return (self.steps >= 1) & (self.steps <= n)

    @property
    def undecided(self) -> int:
        """States in V_0 with no plan within n_max steps: not shown to be in C_n_max (not proved outside
        either, but for those :func:`takes_no_step` proves outside V_1: their steps stay 0, so that a
        grid's arrays do not depend on the rule)."""
        return int((self.steps == 0).sum())

    def lost_to(self, looser: PlaneGrid) -> np.ndarray:
        """The monotonicity self-check against a grid of looser limits (the same goal and
        states): the states with a plan of k steps here and none of k or fewer steps there.  A plan
        within the stricter limits is within the looser ones, so every such state is one the
        looser grid's solvers missed (an empty mask: monotone)."""
        if self.steps.shape != looser.steps.shape or self.n_max != looser.n_max:
            raise ParameterError("lost_to needs grids of the same states and n_max", parameter='looser')
        return (self.steps >= 1) & ((looser.steps == 0) | (looser.steps > self.steps))

    def area(self, n: int) -> float:
        """μ(C_n) by counting cells (each grid state stands for one cell)."""
        return float(self.mask(n).sum() * self.cell)

    def united(self, other: PlaneGrid) -> tuple[PlaneGrid, int]:
        """This grid with the plans of ``other`` taken in: per state the fewest steps of either.

        For an ``other`` whose every plan is a plan here: the same goal and states with a model
        of tighter limits (limits only remove plans, so a plan replay-verified within them is
        one without them).  The grid method gives lower bounds on C_n, and so does the union.

        Parameters
        ----------
        other : PlaneGrid
            The grid of the same goal on the same states, ``n_max`` at most this one's.

        Returns
        -------
        (PlaneGrid, int)
            The united grid and how many states it changed (plans this grid's solvers missed).

        Raises
        ------
        ParameterError
            For grids of another goal, other states or a longer horizon.
        """
        if (other.goal != self.goal or other.n_max > self.n_max or not np.array_equal(other.gammas, self.gammas)
                or not np.array_equal(other.speeds, self.speeds)):
            raise ParameterError("united() takes a grid of the same goal on the same states, n_max at most "
                                 f"{self.n_max}",
                                 parameter='other')
        better = (other.steps >= 1) & (self.steps != -1) & ((self.steps == 0) | (other.steps < self.steps))
        return dataclasses.replace(self, steps=np.where(better, other.steps, self.steps)), int(better.sum())

    def to_json(self) -> dict[str, object]:
        return {"goal": dataclasses.asdict(self.goal), "gammas": self.gammas.tolist(),
                "speeds": self.speeds.tolist(), "steps_needed": self.steps.tolist(),
                "area": {str(n): self.area(n) for n in range(1, self.n_max + 1)},
                "unresolved_points": self.unresolved, "undecided_points": self.undecided,
                "mirrored_rows": self.mirrored_rows}

    def plot(self, ax: Any = None) -> Any:
        """The fewest steps to the goal per grid cell (C_n is the union of the colours up to n),
        grey outside V_0; returns the Axes."""
        from matplotlib.colors import BoundaryNorm, ListedColormap

        from ..plotting import axes_or_new
        ax = axes_or_new(ax, (5.0, 4.0))
        import matplotlib.pyplot as plt
        colours = ["0.55", "white"] + [plt.get_cmap("viridis", self.n_max)(k) for k in range(self.n_max)]
        cmap = ListedColormap(colours)
        norm = BoundaryNorm(np.arange(-1.5, self.n_max + 1.5), cmap.N)
        ax.pcolormesh(self.gammas, self.speeds, self.steps.T, cmap=cmap, norm=norm, shading="nearest")
        for n in range(1, self.n_max + 1):
            ax.plot([], [], "s", color=colours[n + 1], label=f"$C_{n}$" + (rf" \ $C_{{{n - 1}}}$" if n > 1 else ""))
        ax.plot([], [], "s", color="0.55", label="outside $V_0$")
        g = np.linspace(self.gammas[0], self.gammas[-1], 200)
        ax.plot(g, np.sqrt(np.cos(g)), "k--", lw=0.8)
        ax.set_xlabel(r"lean $\gamma_0$")
        ax.set_ylabel(r"speed $v_0$")
        ax.set_title(self.goal.label(), fontsize=9)
        return ax


def membership(model: IP3D, goal: Goal, n_max: int, gammas: Sequence[float] | np.ndarray,
               speeds: Sequence[float] | np.ndarray, progress: Callable[[str], None] | None = None,
               executor: Executor | None = None, bounds: StepTimeBounds | None = None, *,
               compiled: bool | None = False, mirror: bool = True, compile_horizon: int = GRID_COMPILE_HORIZON,
               cold_guesses: int = len(GUESS_GAITS), outer_bound: bool = True) -> PlaneGrid:
    """The grid method: for each state the feasibility NLPs with k = 1..n_max steps (warm-started
    from the neighbouring state's plan along the speed axis, then from each cold guess gait of
    :data:`regions.multistep.GUESS_GAITS` until one succeeds), each success replayed
    through the ODE model (polished on the fine RK4 model first where the coarse plan fails its
    replay).  Lean rows are independent jobs: ``executor`` (e.g. a process pool or a dask
    client's executor) runs them in parallel; serial by default.  ``bounds``: the NLPs'
    step-time safeguards (:class:`regions.multistep.StepTimeBounds`).  ``compiled``: the
    coarse NLPs as C code (the same plans, faster; see :class:`regions.multistep.MultiStepNLP`):
    ``False`` (the default) never, ``True`` every horizon, ``None`` the horizons up to
    ``compile_horizon`` (default :data:`GRID_COMPILE_HORIZON`) where a C compiler is found.
    ``cold_guesses``: how many of the cold guess gaits a state tries per horizon (1 to
    ``len(GUESS_GAITS)``, default all; fewer is faster where states outside dominate and the
    later gaits find nothing the first ones miss, e.g. the 3D study's one-step heading grids
    with two: see :class:`studies.ip3d_study.Ip3dSettings`).  ``mirror``: where the model and the
    goal are mirror-symmetric (:func:`mirror_partners`), of two leans ±γ0 on the grid the row of
    the later one is the earlier one's mirror image, not solved (half the work on a symmetric
    grid; :attr:`PlaneGrid.mirrored_rows` says how many); ``False`` solves every row.
    ``outer_bound``: skip the solves at the states proved outside V_1 (:func:`takes_no_step`: with
    a step-time limit, the states whose first stance ends in flight before it); the same ``steps``
    (they stay 0), fewer solves; they are not counted in ``unresolved`` (they are decided);
    ``False`` solves them.

    Nestedness (C_n ⊆ C_{n+1}, thesis Sec. 2.2: C_n is reaching the target in n *or fewer* steps,
    rule 2.19) is how a state is decided: the horizons are tried in increasing order and the first
    with a verified plan is its fewest steps, so a member of C_k is never solved for a longer
    horizon and :meth:`PlaneGrid.mask` counts it in every C_n, n >= k.  For the walking goals its
    k-step plan walked on in the goal gait (a fixed point of the step map) is also a plan of
    k + 1 steps; for standing still the union is the definition."""
    jobs, finish = membership_jobs(model, goal, n_max, gammas, speeds, bounds, compiled=compiled, mirror=mirror,
                                   compile_horizon=compile_horizon, cold_guesses=cold_guesses,
                                   outer_bound=outer_bound)
    g = np.asarray(gammas, float)
    solved = solved_rows(model, goal, g, mirror)
    return finish(work.run_jobs(executor, jobs, None if progress is None else
                                lambda k: progress(f"{goal.label()}: lean {g[solved[k - 1]]:+.3f} done")))


def start_membership(model: IP3D, goal: Goal, n_max: int, gammas: Sequence[float] | np.ndarray,
                     speeds: Sequence[float] | np.ndarray, executor: Executor | None = None,
                     bounds: StepTimeBounds | None = None, *, compiled: bool | None = False,
                     mirror: bool = True, compile_horizon: int = GRID_COMPILE_HORIZON,
                     cold_guesses: int = len(GUESS_GAITS), outer_bound: bool = True) -> work.Later[PlaneGrid]:
    """:func:`membership` started now (its lean rows sent to ``executor`` at once) and read
    later (``.result()``): a caller with other work lets the rows run beside it.  The same grid."""
    jobs, finish = membership_jobs(model, goal, n_max, gammas, speeds, bounds, compiled=compiled, mirror=mirror,
                                   compile_horizon=compile_horizon, cold_guesses=cold_guesses,
                                   outer_bound=outer_bound)
    return work.Later(work.start_jobs(executor, jobs), finish)


def membership_jobs(model: IP3D, goal: Goal, n_max: int, gammas: Sequence[float] | np.ndarray,
                    speeds: Sequence[float] | np.ndarray, bounds: StepTimeBounds | None, *,
                    compiled: bool | None = False, mirror: bool = True, compile_horizon: int = GRID_COMPILE_HORIZON,
                    cold_guesses: int = len(GUESS_GAITS), outer_bound: bool = True
                    ) -> tuple[list[Callable[[], tuple[list[int], int]]], Callable[[list[Any]], PlaneGrid]]:
    """The lean-row jobs of a membership grid and the function that assembles their results
    (for a caller that sends them with jobs of its own, e.g. an MPC evaluation's C_4 comparison);
    ``mirror``, ``compiled``, ``compile_horizon``, ``cold_guesses`` and ``outer_bound`` as in
    :func:`membership` (a row read from its mirror image has no job)."""
    n_max = check_int("n_max", n_max, 1)
    compile_horizon = _compile_horizon(compiled, compile_horizon)
    cold_guesses = check_int("cold_guesses", cold_guesses, 1, len(GUESS_GAITS), note=" (the guess gaits)")
    check_flags(mirror=mirror, outer_bound=outer_bound)
    g, v = np.asarray(gammas, float), np.asarray(speeds, float)
    limits = ", ".join(f"{f.name} {getattr(model.params, f.name):g}" for f in dataclasses.fields(model.params)
                       if getattr(model.params, f.name) != f.default)
    name = f"membership grid rows: {goal.kind}, n <= {n_max}" + (f", {limits}" if limits else "")
    partner = _partners(model, goal, g, mirror)
    solved = _first_of_pairs(partner)
    jobs: list[Callable[[], tuple[list[int], int]]] = [
        work.Labelled(name, functools.partial(_membership_row, model, goal, n_max, float(g[i]), v,
                                              bounds or StepTimeBounds(), compiled, compile_horizon, cold_guesses,
                                              outer_bound=outer_bound))
        for i in solved]

    def finish(rows: list[Any]) -> PlaneGrid:
        by_lean = dict(zip(solved, rows))
        each = [by_lean[_solved_partner(i, partner, by_lean)] for i in range(len(g))]
        out = np.array([r for r, _ in each], int).reshape(len(g), len(v))
        return PlaneGrid(goal, n_max, g, v, out, int(sum(u for _, u in each)), len(g) - len(solved))

    return jobs, finish


def _solved_partner(i: int, partner: np.ndarray, solved: Any) -> int:
    """The solved row whose result row ``i`` takes: itself, or along its partners (a repeated
    lean's partner may be a copy itself; each step goes to a smaller index)."""
    while i not in solved:
        i = int(partner[i])
    return i


def solved_rows(model: IP3D, goal: Goal, gammas: Sequence[float] | np.ndarray, mirror: bool = True) -> list[int]:
    """The indices of the lean rows a membership grid solves.

    Parameters
    ----------
    model, goal
        As for :func:`membership`.
    gammas : array_like
        The grid's leans, in its order.
    mirror : bool
        Whether mirror images are read instead of solved.

    Returns
    -------
    list of int
        All indices, or with ``mirror`` those without a partner earlier in the order
        (:func:`mirror_partners`): of two leans ±γ0 the earlier is solved, the later is its image.
    """
    return _first_of_pairs(_partners(model, goal, np.asarray(gammas, float), mirror))


def _partners(model: IP3D, goal: Goal, gammas: np.ndarray, mirror: bool) -> np.ndarray:
    """:func:`mirror_partners`, or none at all (-1 each) without ``mirror``."""
    return mirror_partners(model, goal, gammas) if mirror else np.full(len(gammas), -1)


def _first_of_pairs(partner: np.ndarray) -> list[int]:
    """The indices without a partner earlier in the order (the rows solved)."""
    return [i for i in range(len(partner)) if not 0 <= partner[i] < i]


def mirror_partners(model: IP3D, goal: Goal, gammas: Sequence[float] | np.ndarray) -> np.ndarray:
    """For each lean γ0 of ``gammas`` the index of the lean -γ0 among them (the first such; itself
    at γ0 = 0), or -1.

    The 3D IP's equations commute with the mirror of the sagittal plane, (γ, z, φ) -> (-γ, -z,
    -φ) (:attr:`gaitsynth.models.ip3d.IP3D.mirror_symmetric`): a plan from (γ0, v0) mirrored is a
    plan from (-γ0, v0) to the mirrored goal (:meth:`regions.multistep.Goal.mirrored`), so for a
    goal that is its own mirror image (upright at any heading, still, heading φ_t = 0) the two
    slices have the same membership and boundaries.

    Parameters
    ----------
    model : IP3D
        The model (no partners where ``model.mirror_symmetric`` is False).
    goal : Goal
        The goal (no partners where ``goal.mirrored() != goal``).
    gammas : array_like
        The leans.

    Returns
    -------
    numpy.ndarray of int
        The partner index per lean, -1 where -γ0 is not among the leans (to 1e-12).
    """
    g = np.asarray(gammas, float)
    out = np.full(len(g), -1)
    if not (model.mirror_symmetric and goal.mirrored() == goal):
        return out
    for i, gam in enumerate(g):
        with np.errstate(invalid="ignore"):   # a NaN or infinite lean has no partner
            near = np.flatnonzero(np.abs(g + gam) <= 1e-12)
        if near.size:
            out[i] = int(near[0])
    return out


def _membership_row(model: IP3D, goal: Goal, n_max: int, gam: float, speeds: np.ndarray,
                    bounds: StepTimeBounds, compiled: bool | None, compile_horizon: int, cold_guesses: int,
                    outer_bound: bool = True) -> tuple[list[int], int]:
    """Fewest steps per speed on one lean row, and how many states stayed undecided.

    With safeguards looser than the defaults (``bounds`` admits every plan that
    :class:`StepTimeBounds` ``()`` admits) a state left without a plan is tried once more with
    the default safeguards' solvers: a plan feasible under the stricter bounds is feasible under
    the looser ones (and is replayed all the same), so loosening a safeguard never loses a state
    the default grid has (issue #38: ``--min-step-time 0`` had dropped (±0.514, 0.643))."""
    solvers, fine = _row_solvers(model, goal.kind, bounds, compiled, compile_horizon)
    default = StepTimeBounds()
    stricter = (None if bounds == default or not looser_than(bounds, default)
                else _row_solvers(model, goal.kind, default, compiled, compile_horizon))
    out = [0] * len(speeds)
    unresolved = 0
    warm: list[Plan | None] = [None] * n_max
    for j, speed in enumerate(speeds):
        state = (gam, float(speed))
        if not model.in_v0(gam, speed):
            out[j] = -1
            continue
        if outer_bound and takes_no_step(model, gam, float(speed)):
            continue   # outside V_1: no plan passes its replay, so no solve can change the row (0, not doubtful)
        doubtful = False
        for k in range(n_max):
            guesses: list[Plan | int] = [prev] if (prev := warm[k]) is not None else []
            for guess in guesses + list(range(cold_guesses)):
                plan = solvers[k].solve(state, goal, guess)
                if not plan.success:
                    doubtful |= plan.status is not SolverStatus.INFEASIBLE
                    continue
                ok = _replayed(model, goal, state, plan)
                if not ok:
                    plan = fine[k].solve(state, goal, plan)
                    ok = plan.success and _replayed(model, goal, state, plan)
                if ok:
                    warm[k] = plan
                    out[j] = k + 1
                    break
            if out[j]:
                break
        if stricter is not None and out[j] != 1:   # none found, or more steps than a stricter plan may need
            found = _plan_steps(model, goal, state, n_max if out[j] == 0 else out[j] - 1, stricter, cold_guesses)
            out[j] = found if found else out[j]
        unresolved += int(out[j] == 0 and doubtful)
    return out, unresolved


OUTER_MARGIN = 1e-6
"""How far before the shortest step time ``t_min`` a state's latest heel strike must come for
:func:`takes_no_step` (the replay's own integration gives it to ~1e-10)."""


def takes_no_step(model: IP3D, gamma: float, v: float) -> bool:
    """Whether the midstance state (γ, v) is proved outside V_1 of ``model``'s limits, hence
    outside every C_n (n >= 1; thesis Sec. 2.2: a state of C_n takes at least one step): its
    first stance -- the same for every control until the heel strike -- reaches flight or the
    ground before the shortest step time ``t_min`` (:meth:`gaitsynth.models.ip3d.IP3D.latest_strike`,
    integrated with the replay's tolerance), so the replay (:func:`regions.multistep.replay`)
    fails the first step of every plan: with a strike before ``t_min`` for the step-time limit,
    after it for the flight or the fall.  Never true without a step-time limit (``t_min`` 0).
    No solve at such a state can give a verified plan, and a failed solve changes nothing in
    its row (only a verified plan is a warm start), so a grid that skips them has the same
    ``steps`` as one that solves them (``outer_bound`` of :func:`membership`)."""
    t_min = model.params.t_min
    if t_min <= REPLAY_TOL + OUTER_MARGIN:
        return False
    return model.latest_strike(gamma, v, tol=REPLAY_TOL) < t_min - REPLAY_TOL - OUTER_MARGIN


def looser_than(bounds: StepTimeBounds, other: StepTimeBounds) -> bool:
    """Whether every plan within ``other``'s safeguards is within ``bounds``'."""
    return bounds.min_step_time <= other.min_step_time and bounds.max_stance_time >= other.max_stance_time


def _plan_steps(model: IP3D, goal: Goal, state: tuple[float, float], n_max: int,
                row_solvers: tuple[_OnDemand, _OnDemand], cold_guesses: int) -> int:
    """The fewest steps of a replay-verified plan the given solvers find from ``state`` with the
    cold guesses (0: none)."""
    solvers, fine = row_solvers
    for k in range(n_max):
        for guess in range(cold_guesses):
            plan = solvers[k].solve(state, goal, guess)
            if not plan.success:
                continue
            if _replayed(model, goal, state, plan) or ((plan := fine[k].solve(state, goal, plan)).success
                                                       and _replayed(model, goal, state, plan)):
                return k + 1
    return 0


class _OnDemand:
    """The k-step solvers of a grid, each built on first use (``self[k - 1]``): a grid whose
    states all need one step never builds the longer horizons, and one whose coarse plans all
    replay never builds a fine solver (the fine four-step one takes ~14 s to build)."""

    def __init__(self, build: Callable[[int], MultiStepNLP]) -> None:
        self._build = build
        self._built: dict[int, MultiStepNLP] = {}

    def __getitem__(self, k: int) -> MultiStepNLP:
        if k not in self._built:
            self._built[k] = self._build(k + 1)
        return self._built[k]


@functools.lru_cache(maxsize=8)
def _row_solvers(model: IP3D, kind: str, bounds: StepTimeBounds, compiled: bool | None, compile_horizon: int
                 ) -> tuple[_OnDemand, _OnDemand]:
    """The k-step feasibility solvers (coarse, fine) of a goal kind, built once per process and
    only when first needed (the coarse ones through :func:`multistep_nlp`'s cache, as
    :class:`NLPSpec` spells them; the fine ones, hundreds of MB each for long horizons, only here,
    where this cache lets them go).  ``compiled`` and ``compile_horizon`` as in
    :func:`membership`: only coarse ones."""
    return (_OnDemand(lambda k: _coarse_spec(model, kind, k, bounds, compiled, compile_horizon).nlp()),
            _OnDemand(lambda k: MultiStepNLP(model, k, kind, max_iter=40, substeps=POLISH_SUBSTEPS, bounds=bounds)))


def _coarse_spec(model: IP3D, kind: str, k: int, bounds: StepTimeBounds, compiled: bool | None,
                 compile_horizon: int) -> NLPSpec:
    """The k-step coarse feasibility NLP of a grid's rows (compiled as :func:`membership` says)."""
    c = compiled if compiled is not None else (None if k <= compile_horizon else False)
    return NLPSpec(model, k, kind, max_iter=80, bounds=bounds, compiled=c)


def _compile_horizon(compiled: bool | None, compile_horizon: int) -> int:
    """``compile_horizon`` checked, and the one the row solvers are cached under: it acts with
    ``compiled=None`` only (one cache entry otherwise); ``compiled`` checked too."""
    compile_horizon = check_int("compile_horizon", compile_horizon, 0)
    if compiled not in (True, False, None):
        raise ParameterError(f"compiled must be True, False or None, got {compiled!r}", parameter='compiled', allowed='True, False or None')
    return compile_horizon if compiled is None else GRID_COMPILE_HORIZON


def membership_libraries(model: IP3D, goal: Goal, n_max: int, *, bounds: StepTimeBounds | None = None,
                         compiled: bool | None = False, compile_horizon: int = GRID_COMPILE_HORIZON
                         ) -> list[NLPSpec]:
    """The compiled NLPs the rows of :func:`membership` load, for the arguments of the same
    names: one per horizon 1..``n_max`` that is compiled (for
    :func:`~gaitsynth.regions.plane.multistep.prebuild_jobs`).  Rows with ``bounds`` looser than
    the defaults load the default bounds' NLPs too; those share these libraries (bounds act at
    run time)."""
    n_max = check_int("n_max", n_max, 1)
    compile_horizon = _compile_horizon(compiled, compile_horizon)
    specs = [_coarse_spec(model, goal.kind, k, bounds or StepTimeBounds(), compiled, compile_horizon)
             for k in range(1, n_max + 1)]
    return [s for s in specs if s.compiled is not False]


def _replayed(model: IP3D, goal: Goal, state: tuple[float, float], plan: Plan) -> bool:
    _, fail, res = replay(model, state, plan.controls, goal)
    return fail == 0 and res < RESIDUAL_TOL


def agreement(regions: PlaneRegions, grid: PlaneGrid, n: int, margin: float = 0.02
              ) -> dict[str, int]:
    """Compare the grid method with the boundary intervals of C_n, ignoring points within
    ``margin`` (in speed) of a boundary: counts of agreeing and disagreeing points."""
    agree = disagree = skipped = 0
    member = grid.mask(n)
    for i, gam in enumerate(grid.gammas):
        for j, v in enumerate(grid.speeds):
            if grid.steps[i, j] < 0:
                continue
            near = any(regions.contains(n, gam, v + d) != regions.contains(n, gam, v)
                       for d in (-margin, margin))
            if near:
                skipped += 1
            elif regions.contains(n, gam, v) == bool(member[i, j]):
                agree += 1
            else:
                disagree += 1
    return {"agree": agree, "disagree": disagree, "near_boundary": skipped}
