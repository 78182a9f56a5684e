"""n-step model-predictive control of the 3D IP and its closed-loop evaluation (thesis Ch. 5, App. E).

At each midstance the controller solves one CasADi/IPOPT NLP over the controls and event times of
the next n steps (:class:`gaitsynth.regions.plane.multistep.MultiStepNLP`, on the RK4 symbolic model)
to reach the goal at the end of step n -- a terminal equality where feasible, a weighted
least-squares terminal cost otherwise -- applies the first step, and warm-starts the next solve
from the shifted plan.  Where the H-step equality fails, the call falls back on the explicit
controller's action (thesis Sec. 6.5, :mod:`gaitsynth.synthesis.explicit`) where its table covers
the state and the numeric model takes that step, or on a chain of further NLPs
(:attr:`MPCSettings.fallback`), within an optional time budget per call
(:attr:`MPCSettings.deadline_ms`).  The closed loop runs on the numeric ODE model, not on the
controller's own model.  :func:`evaluate_mpc` runs the protocol of ``gaitsynth mpc``: a grid of perturbed initial
states and noisy runs, success, recovery steps and solve times.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import work
from ..errors import ParameterError, check_int, shown
from ..models.ip3d import IP3D, next_footstep
from ..regions.plane.grid import GRID_COMPILE_HORIZON, PlaneGrid, membership_jobs, membership_libraries
from ..regions.plane.multistep import Goal, MultiStepNLP, NLPSpec, Plan
from ..regions.status import SolverStatus
from ..results import Result

if TYPE_CHECKING:
    from .explicit import ExplicitController

__all__ = ["MPC", "MPCSettings", "Run", "run_closed_loop", "within_target", "wrap", "RECOVERY_TOL",
           "EvaluationSettings", "MPCEvaluation", "evaluate_mpc", "evaluate_controller", "start_evaluation"]

CONTROL_SUBSTEPS = 16
"""RK4 substeps per stance phase of the controller's internal model (coarser than the region
NLPs': the closed loop runs on the ODE model and the margin covers the difference)."""
MPC_MARGIN = 1e-3
"""Back-off of the physical constraint rows in the MPC's NLP (model mismatch RK4 vs ODE)."""
AUTO_COMPILE_HORIZON = 3
"""The longest horizon whose NLPs are compiled by default (building C code at ``-O1`` on the split
code takes ~10 s for one step and ~1 min for two here, growing faster than the horizon; longer
ones run interpreted unless ``compiled=True``)."""
COMPARE_N_MAX = 4
"""The n of the C_n an evaluation's ``compare`` computes on its grid (the regions' estimate of C_∞)."""


def _comparison_goal(goal: Goal) -> Goal:
    """The goal of an evaluation's C_n comparison: ``goal`` with heading 0 (the regions are
    relative to the initial heading)."""
    return dataclasses.replace(goal, heading=0.0)


FALLBACKS = ("auto", "chain", "explicit")
"""The values of :attr:`MPCSettings.fallback`."""
EXPLICIT_FROM_HORIZON = 2
"""The shortest horizon whose MPC falls back on the explicit controller with ``fallback="auto"``
(the table's planning horizon).  Measured (``benchmarks/mpc.py``, the heading goal, 2026-12-24):
the explicit fallback keeps the success rate of the NLP chain at horizons 2 and 3 (91.8% and
94.5% against 89.0% and 93.2%; the upright goal at two steps 94.5% either way) and cuts the
two-step MPC's p99 per call from 100-185 ms to 36-47 ms (three runs on a shared machine); at
horizon 1 the one-step equality fails at most calls and the heading-blind table took over
(13.7% against 31.5%)."""
RECOVERY_TOL = 0.05
"""'Back within 5% of the target': |v - v_t| <= 5% of v_t, |γ| and the heading error <= 0.05 rad."""


def wrap(a: float) -> float:
    """Angle in (-π, π]."""
    return float(math.atan2(math.sin(a), math.cos(a)))


def within_target(goal: Goal, gamma: float, v: float, heading: float, tol: float = RECOVERY_TOL
                  ) -> bool:
    """Whether a midstance state is within ``tol`` of the goal (see :data:`RECOVERY_TOL`)."""
    ok = abs(v - goal.speed) <= tol * max(goal.speed, 1.0 if goal.speed == 0 else 0.0) and \
        abs(gamma) <= tol
    if goal.kind == "heading":
        ok = ok and abs(wrap(heading - goal.heading)) <= tol
    return bool(ok)


@dataclasses.dataclass(frozen=True, kw_only=True)
class MPCSettings:
    """The controller's NLP: RK4 substeps of its internal model, the back-off of the physical
    rows, IPOPT iterations per solve (default 40 up to two steps, 20 more per further step),
    the weight of the intermediate goal residuals, what a call falls back on where the H-step
    NLP fails (``fallback``), a time budget per call (``deadline_ms``), and C-compiled functions (``None``, the
    default: compiled where a C compiler is found and the horizon is at most
    :data:`AUTO_COMPILE_HORIZON` -- built once, cached, see
    :func:`gaitsynth.regions.plane.multistep.compiled_library` -- interpreted with a warning where no
    compiler is found; ``True`` requires it, ``False`` never compiles)."""

    substeps: int = CONTROL_SUBSTEPS
    margin: float = MPC_MARGIN
    max_iter: int | None = None
    stage_weight: float = 1.0
    compiled: bool | None = None
    continuations: int = 3
    """How many times a least-squares solve that IPOPT stopped at its iteration cap is continued
    from its own last iterate (a fresh solve warm-started there), until one converges.  Where the
    cap stops IPOPT midway, its iterate depends chaotically on the last digits of the state and
    the guess: the closed loop's mirror images (γ, v, φ) and (-γ, v, -φ), 1e-10 apart after a
    numeric ODE step, ended 0.50 and 0.47 from the goal and one run was lost (issue #44); the
    continued solves converge to the same plan, mirrored, 1.5e-6 from the goal.  0: no
    continuation (the controller of before)."""

    fallback: str = "auto"
    """What a control call does where the H-step terminal equality fails: ``"chain"``, the NLPs of
    the shorter horizons, the least squares and a fresh start (:meth:`MPC.control`);
    ``"explicit"``, the explicit controller's action
    (:func:`gaitsynth.synthesis.explicit.explicit_controller`, thesis Sec. 6.5) where its table
    covers the state (:meth:`~gaitsynth.synthesis.explicit.ExplicitController.covers`) and the
    numeric model takes the step, the chain only where it does not; ``"auto"`` (the default):
    ``"explicit"`` from :data:`EXPLICIT_FROM_HORIZON` steps on, ``"chain"`` below
    (:meth:`fallback_for`)."""
    deadline_ms: float | None = None
    """A control call's time budget in ms (None: none): no further NLP of the fallbacks is started
    once it has run out, and the call returns the best action found so far (its log entry says
    ``deadline: True``).  A solve already started runs to its end (IPOPT's iteration cap bounds
    it), so a call may overrun the budget by one NLP solve."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "substeps", check_int("substeps", self.substeps, 4))
        object.__setattr__(self, "continuations", check_int("continuations", self.continuations, 0, 20))
        if not isinstance(self.fallback, str) or self.fallback not in FALLBACKS:
            raise ParameterError(f"fallback must be one of {', '.join(map(repr, FALLBACKS))}, got {shown(self.fallback)}",
                                 parameter='fallback', allowed=f"one of {', '.join(map(repr, FALLBACKS))}")
        if self.deadline_ms is not None and not (isinstance(self.deadline_ms, numbers.Real)
                                                 and not isinstance(self.deadline_ms, (bool, np.bool_))
                                                 and 0 < self.deadline_ms < math.inf):
            raise ParameterError(f"deadline_ms must be None or a finite number of ms > 0, got {shown(self.deadline_ms)}",
                                 parameter='deadline_ms', allowed='None or a finite number of ms > 0')
        if not (0 <= self.margin < 0.1):
            raise ParameterError(f"margin must be in [0, 0.1), got {self.margin!r}", parameter='margin', allowed='in [0, 0.1)')
        if self.max_iter is not None:
            object.__setattr__(self, "max_iter", check_int("max_iter", self.max_iter, 1))
        if not (self.stage_weight >= 0 and math.isfinite(self.stage_weight)):
            raise ParameterError(f"stage_weight must be finite and >= 0, got {self.stage_weight!r}",
                                 parameter='stage_weight', allowed='finite and >= 0')

    def fallback_for(self, horizon: int) -> str:
        """The fallback an MPC of ``horizon`` steps uses: ``"chain"`` or ``"explicit"``
        (``"auto"`` resolved by :data:`EXPLICIT_FROM_HORIZON`)."""
        if self.fallback != "auto":
            return self.fallback
        return "explicit" if int(horizon) >= EXPLICIT_FROM_HORIZON else "chain"

    def iterations(self, horizon: int) -> int:
        """IPOPT's iteration cap for a horizon: ``max_iter`` if set, else 40 up to two steps and
        20 more per further step."""
        return self.max_iter if self.max_iter is not None else 40 + 20 * max(0, int(horizon) - 2)

    def nlp(self, model: IP3D, horizon: int, kind: str, *, soft: bool = False) -> MultiStepNLP:
        """The controller's NLP of one horizon and goal kind (terminal equality, or least squares
        with ``soft``).  A step-time limit t_min > 0 is backed off by the margin too
        (:func:`planning_model`)."""
        return self.spec(model, horizon, kind, soft=soft).nlp()

    def spec(self, model: IP3D, horizon: int, kind: str, *, soft: bool = False) -> NLPSpec:
        """The arguments of :meth:`nlp`'s NLP."""
        if not isinstance(model, IP3D):
            raise ParameterError("the MPC needs the 3D IP (gaitsynth.IP3D)", parameter='model')
        horizon = check_int("horizon", horizon, 1)
        compiled = self.compiled if self.compiled is not None or horizon <= AUTO_COMPILE_HORIZON else False
        return NLPSpec(planning_model(model, self.margin), horizon, kind, soft=soft, max_iter=self.iterations(horizon),
                       substeps=self.substeps, margin=self.margin, stage_weight=self.stage_weight, compiled=compiled)

    def libraries(self, model: IP3D, horizon: int, kind: str) -> list[NLPSpec]:
        """The NLPs an :class:`MPC` of ``horizon`` steps builds (the horizon's terminal equality
        and least squares, then those of every shorter horizon, its fallbacks), those compiled
        only (for :func:`~gaitsynth.regions.plane.multistep.prebuild_jobs`)."""
        specs = [self.spec(model, k, kind, soft=soft) for k in range(check_int("horizon", horizon, 1), 0, -1)
                 for soft in (False, True)]
        return [s for s in specs if s.compiled is not False]


def planning_model(model: IP3D, margin: float) -> IP3D:
    """The model a controller plans with: ``model`` with its step-time limit t_min (eq. 3.31)
    raised by ``margin`` where it is > 0.  The NLP bounds its RK4 collision time, which differs
    from the numeric ODE's by more than the step's tolerance: a plan at t_st = t_min was refused
    by the closed loop (failure "step time below its limit") from every state where the limit was
    active, C_1 included (issue #44, p <= 0.25, t_st >= 0.5: no state recovered)."""
    q = model.params
    if not (q.t_min > 0 and margin > 0):
        return model
    return IP3D(**(dataclasses.asdict(q) | {"t_min": q.t_min + margin}))


class MPC:
    """Receding-horizon controller: ``control(γ, v, heading)`` -> controls (x, z, p) of the next step.

    ``goal.heading`` is absolute (the world frame of the run); each solve gets it relative to the
    current heading.  Each control call's time, status, mode (terminal equality or least
    squares, and in how many steps, or ``explicit``), residual, the NLPs it solved with each
    one's solve time (``nlp_solves``, ``nlp_solve_s``) and whether the deadline cut it
    (``deadline``) are recorded in :attr:`log`.

    Parameters
    ----------
    model : IP3D
        The model the controller plans with (the closed loop runs on its numeric form).
    horizon : int
        Steps planned at each midstance (>= 1).
    goal : Goal
        What to reach at the end of the horizon.
    settings : MPCSettings, optional
        The NLP's settings, the fallback and the deadline.
    explicit : ExplicitController, optional
        The explicit controller of the ``"explicit"`` fallback (:meth:`MPCSettings.fallback_for`
        the horizon); None: synthesised here
        (:func:`gaitsynth.synthesis.explicit.explicit_controller` with its default settings, ~5 s,
        once per process and goal) for the goal's heading-free part, ``upright`` at the goal speed
        (any heading) or ``still``.  Its goal must be that one.  Unused with the ``"chain"``
        fallback.
    """

    def __init__(self, model: IP3D, horizon: int, goal: Goal, settings: MPCSettings | None = None, *,
                 compiled: bool | None = None, explicit: ExplicitController | None = None) -> None:
        if not isinstance(model, IP3D):
            raise ParameterError("the MPC needs the 3D IP (gaitsynth.IP3D)", parameter='model')
        horizon = check_int("horizon", horizon, 1)
        s = settings or MPCSettings()
        if compiled is not None:
            s = dataclasses.replace(s, compiled=compiled)
        self.model, self.horizon, self.goal, self.settings = model, horizon, goal, s
        self.fallback = s.fallback_for(horizon)
        self.explicit: ExplicitController | None = None
        if self.fallback == "explicit":
            from .explicit import ExplicitController
            free = explicit_goal(goal)
            if explicit is None:
                explicit = _explicit_table(model, free)
            elif not isinstance(explicit, ExplicitController):
                raise ParameterError(f"explicit must be an ExplicitController, got {type(explicit).__name__}",
                                     parameter='explicit', allowed='an ExplicitController')
            elif explicit.goal != free:
                raise ParameterError(f"explicit: the explicit controller's goal must be {free.label()} (the MPC's "
                                     f"goal without its heading), got {explicit.goal.label()}",
                                     parameter='explicit', allowed=f"{free.label()} (the MPC's goal without its heading)")
            self.explicit = explicit
        self.hard = s.nlp(model, horizon, goal.kind)
        self.soft = s.nlp(model, horizon, goal.kind, soft=True)
        self._shorter: dict[tuple[int, bool], MultiStepNLP] = {}
        for k in range(self.horizon - 1, 0, -1):   # the fallbacks, built now: no build inside control()
            for soft in (False, True):
                self._horizon_nlp(k, soft)
        self.warm: Plan | None = None
        self.log: list[dict[str, object]] = []

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickled as its arguments (an executor's worker rebuilds the NLPs; the log and the
        current plan are not carried; the explicit controller is, not synthesised again)."""
        return (_rebuilt, (self.model, self.horizon, self.goal, self.settings, self.explicit))

    def reset(self) -> None:
        """Forget the previous plan: a new run starts from a cold guess, so a run does not depend
        on the runs before it (evaluations are order-free and can be split across processes)."""
        self.warm = None

    def _horizon_nlp(self, k: int, soft: bool = False) -> MultiStepNLP:
        """The terminal-equality (or least-squares) NLP of a shorter horizon k < H (those of every
        k < H are built with the MPC: a build on first use landed inside a control call, seconds
        of one step's solve time; the NLPs are shared per process with the MPCs of horizon k)."""
        if (k, soft) not in self._shorter:
            self._shorter[k, soft] = self.settings.nlp(self.model, k, self.goal.kind, soft=soft)
        return self._shorter[k, soft]

    def _first_step_fails(self, gamma: float, v: float, plan: Plan) -> bool:
        """Whether the numeric model fails the plan's first step (a least-squares answer IPOPT
        stopped on need not be a feasible step)."""
        return self._step_fails(gamma, v, self._first(plan))

    def _step_fails(self, gamma: float, v: float, u: np.ndarray) -> bool:
        """Whether the numeric model fails the step with controls ``u`` from (γ, v)."""
        return self.model.step([gamma, v], u, tol=1e-9).failure != 0

    def _first(self, plan: Plan) -> np.ndarray:
        lo, hi = self.hard.lbx[:3], self.hard.ubx[:3]
        return np.clip(plan.controls[0], lo, hi)   # IPOPT may overshoot a bound by ~1e-9

    def _explicit_action(self, gamma: float, v: float) -> np.ndarray | None:
        """The explicit controller's action where its table covers (γ, v) and the numeric model
        takes the step (checked, not assumed); None otherwise (or with the chain fallback)."""
        ctl = self.explicit
        if ctl is None or not ctl.covers(gamma, v):
            return None
        u = np.asarray(ctl.evaluate(gamma, v), float).reshape(3)
        return None if self._step_fails(gamma, v, u) else u

    def control(self, gamma: float, v: float, heading: float = 0.0) -> np.ndarray:
        """The first step of the plan from (γ, v, heading).

        The H-step terminal equality first (warm start: the previous plan shifted; at a run's
        first step the model stepped with a plain gait).  Where IPOPT does not converge, with
        the ``"explicit"`` fallback the explicit controller's action where its table
        covers the state and the numeric model takes that step.  Otherwise the chain: the
        shorter horizons H-1, ..., 1 in turn (a plan that reaches the goal in k < H steps is an
        H-step plan that walks on in the goal gait, so more lookahead never loses a state the
        shorter horizon solves); then the H-step least squares, and where the numeric model fails
        its first step, the least squares of H-1, ..., 1 steps until one's first step is taken
        (each least squares that stops at the iteration cap continued from its iterate,
        :attr:`MPCSettings.continuations`).

        With ``settings.deadline_ms``, no NLP after the first is started once the call's time
        is out: the call returns the best action found so far (:func:`_best`) and logs
        ``deadline: True``."""
        t0 = time.perf_counter()
        budget = None if self.settings.deadline_ms is None else self.settings.deadline_ms * 1e-3
        goal = dataclasses.replace(self.goal, heading=wrap(self.goal.heading - heading))
        guess = _padded(self.warm.shifted() if self.warm is not None else None, self.horizon)
        solved: list[float] = []    # each NLP's solve time
        tried: list[Plan] = []      # each NLP's plan, for the deadline's best so far

        def solve(nlp: MultiStepNLP, start: Plan | None) -> Plan:
            if budget is not None and solved and time.perf_counter() - t0 >= budget:
                raise _DeadlinePassed
            plan = nlp.solve((gamma, v), goal, start)
            solved.append(plan.solve_s)
            tried.append(plan)
            return plan

        def settle(nlp: MultiStepNLP, start: Plan | None) -> Plan:
            """A least-squares solve, continued from its iterate while IPOPT stops at its cap."""
            plan = solve(nlp, start)
            for _ in range(self.settings.continuations):
                if plan.status is not SolverStatus.MAX_ITERATIONS:
                    break
                more = solve(nlp, plan)
                if not more.residual <= plan.residual:
                    break
                plan = more
            return plan

        u: np.ndarray | None = None
        cut = False
        plan = solve(self.hard, guess)
        mode = "terminal equality"
        if not plan.success and (u := self._explicit_action(gamma, v)) is not None:
            mode = "explicit"
        else:
            try:
                plan, mode = self._chain(gamma, v, guess, plan, solve, settle)
            except _DeadlinePassed:
                cut = True
                plan, mode = _best(tried, lambda p: not self._first_step_fails(gamma, v, p))
                mode = f"deadline: {mode}"
        # an explicit action leaves no plan to shift: the next call starts from a cold guess
        self.warm = None if u is not None else plan
        self.log.append({"solve_s": time.perf_counter() - t0, "status": plan.status, "mode": mode,
                         "residual": plan.residual, "nlp_solves": len(solved), "nlp_solve_s": solved,
                         "deadline": cut})
        return u if u is not None else self._first(plan)

    def _chain(self, gamma: float, v: float, guess: Plan | None, plan: Plan,
               solve: Callable[[MultiStepNLP, Plan | None], Plan],
               settle: Callable[[MultiStepNLP, Plan | None], Plan]) -> tuple[Plan, str]:
        """The NLP fallbacks of :meth:`control` after the H-step equality's ``plan``: the plan
        taken and its mode (``solve``: one NLP solve; ``settle``: a least-squares solve continued
        while IPOPT stops at its cap)."""
        mode = "terminal equality"
        for k in range(self.horizon - 1, 0, -1):
            if plan.success:
                break
            short = solve(self._horizon_nlp(k), _padded(guess, k))
            if short.success:
                plan, mode = short, f"terminal equality in {k} step{'s' if k > 1 else ''}"
        if not plan.success:
            # least squares from the same guess; where it does not reach the goal (residual
            # above ~0), the equality once more from a fresh guess
            plan, mode = settle(self.soft, guess), "least squares"
            if guess is not None and not plan.residual < 1e-6:
                fresh = solve(self.hard, None)
                if fresh.success:
                    plan, mode = fresh, "terminal equality"
        if mode == "least squares" and self._first_step_fails(gamma, v, plan):
            for k in range(self.horizon - 1, 0, -1):
                short = settle(self._horizon_nlp(k, soft=True), _padded(guess, k))
                if not self._first_step_fails(gamma, v, short):
                    plan, mode = short, f"least squares in {k} step{'s' if k > 1 else ''}"
                    break
        return plan, mode


class _DeadlinePassed(Exception):
    """A control call's deadline passed before its next NLP (caught inside :meth:`MPC.control`)."""


def _best(plans: Sequence[Plan], takes_first_step: Callable[[Plan], bool]) -> tuple[Plan, str]:
    """The best of the plans a control call solved before its deadline, and its mode: a plan
    that reaches the goal (the first such), else the smallest goal residual among those whose
    first step the numeric model takes, else the smallest residual of all."""
    for p in plans:
        if p.success:
            return p, "terminal equality"
    ranked = sorted(plans, key=lambda p: p.residual if math.isfinite(p.residual) else math.inf)
    for p in ranked:
        if takes_first_step(p):
            return p, "least squares"
    return ranked[0], "least squares"


def explicit_goal(goal: Goal) -> Goal:
    """The heading-free goal of the MPC's explicit fallback: ``still`` for ``still``, otherwise
    ``upright`` at the goal speed (any heading: the explicit controller sees only (γ, v))."""
    return Goal("still") if goal.kind == "still" else Goal("upright", goal.speed)


@functools.lru_cache(maxsize=8)
def _explicit_table(model: IP3D, goal: Goal) -> ExplicitController:
    """The explicit controller of the MPC's fallback, synthesised once per process per model and
    goal (its table is read, never written: the MPC evaluates it, it logs nothing)."""
    from .explicit import explicit_controller
    return explicit_controller(model, goal)


def _rebuilt(model: IP3D, horizon: int, goal: Goal, settings: MPCSettings,
             explicit: ExplicitController | None) -> MPC:
    """An :class:`MPC` from its pickled arguments (:meth:`MPC.__reduce__`)."""
    return MPC(model, horizon, goal, settings, explicit=explicit)


def _padded(plan: Plan | None, n: int) -> Plan | None:
    """A plan cut or extended to n steps (the last step repeated: the goal gait walks on); no
    plan, none."""
    if plan is None:
        return None
    k = len(plan.controls)
    if k == n:
        return plan
    idx = np.minimum(np.arange(n), k - 1)
    return dataclasses.replace(plan, controls=plan.controls[idx].copy(), times=plan.times[idx].copy())


@dataclasses.dataclass(frozen=True)
class Run(Result):
    """One closed-loop run: midstance states (γ, v, heading) from the initial one, the applied
    controls, the footsteps (world X, Z; the first is the initial stance foot), the failure code
    that ended it (0: none), the first step from which it stays within :data:`RECOVERY_TOL` of the
    target to the end of the run (None: never, or it failed) and the solve times."""

    states: np.ndarray
    controls: np.ndarray
    footsteps: np.ndarray
    failure: int
    recovered_at: int | None
    solve_s: np.ndarray

    @property
    def success(self) -> bool:
        return self.failure == 0 and self.recovered_at is not None


def run_closed_loop(model: IP3D, controller: Callable[[float, float, float], np.ndarray],
                    initial: Sequence[float], goal: Goal, *, steps: int = 30,
                    disturbance: Sequence[float] = (0.0, 0.0, 0.0),
                    rng: np.random.Generator | None = None,
                    solve_log: list[dict[str, object]] | None = None) -> Run:
    """Walk ``steps`` steps on the numeric model from ``initial`` = (γ0, v0, heading0).

    After every step the midstance state gets a random push: N(0, σ²) on (γ, v, heading) with
    σ = ``disturbance`` (clipped to keep v >= 0).

    Parameters
    ----------
    model : IP3D
        The model walked on (the numeric ODE step).
    controller : callable
        ``controller(γ, v, heading) -> (x, z, p)``, e.g. :meth:`MPC.control`.
    initial : (float, float, float)
        The initial midstance state (γ0, v0, heading0).
    goal : Goal
        The goal that defines recovery (within :data:`RECOVERY_TOL`).
    steps : int
        Steps to walk.
    disturbance : (float, float, float)
        σ of the pushes after each step.
    rng : numpy.random.Generator, optional
        The source of the pushes.
    solve_log : list, optional
        The controller's log (e.g. ``MPC.log``), from which the solve times are taken.

    Returns
    -------
    Run
        States, controls, footsteps, the failure code, the recovery step and solve times.
    """
    gamma, v, heading = (float(c) for c in initial)
    foot = np.zeros(2)
    states, controls, feet = [(gamma, v, heading)], [], [foot.copy()]
    rng = rng or np.random.default_rng(0)
    n_log = len(solve_log) if solve_log is not None else 0
    failure = 0
    for _ in range(steps):
        u = np.asarray(controller(gamma, v, heading), float)
        r = model.step([gamma, v], u, tol=1e-9)
        if r.failure != 0:
            failure = int(r.failure)
            break
        foot = next_footstep(foot, heading, u)
        gamma, v = float(r.next_state[0]), float(r.next_state[1])
        heading = wrap(heading + float(r.next_state[2]))
        if any(disturbance):
            d = rng.normal(0.0, 1.0, 3) * np.asarray(disturbance, float)
            gamma, v, heading = gamma + d[0], max(v + d[1], 0.0), wrap(heading + d[2])
        controls.append(u)
        feet.append(foot.copy())
        states.append((gamma, v, heading))
    recovered = None
    if failure == 0:   # back within the band and staying there to the end of the run
        inside = [within_target(goal, *s) for s in states]
        recovered = next((k for k in range(len(inside)) if all(inside[k:])), None)
    times = np.array([e["solve_s"] for e in solve_log[n_log:]]) if solve_log is not None else \
        np.zeros(0)
    return Run(np.array(states), np.array(controls).reshape(-1, 3), np.array(feet), failure,
               recovered, times)


@dataclasses.dataclass(frozen=True, kw_only=True)
class EvaluationSettings:
    """The closed-loop protocol: a ``grid`` x ``grid`` set of perturbed initial states (lean in
    [-0.45, 0.45], speed in [0.1, 0.8], cell centres), ``trials`` noisy runs from random states
    with per-step pushes N(0, σ²) on (γ, v, φ), σ = ``disturbance``, ``steps`` steps per run, the
    random ``seed``; ``compare`` adds C_4 of the goal on the same grid (the regions' estimate of
    C_∞), its NLPs compiled to C as ``compare_compiled`` and ``compare_compile_horizon`` say
    (``compiled`` and ``compile_horizon`` of :func:`gaitsynth.regions.plane.grid.membership`: the same
    grid, faster; by default interpreted)."""

    grid: int = 7
    trials: int = 24
    steps: int = 30
    disturbance: tuple[float, float, float] = (0.01, 0.01, 0.01)
    seed: int = 0
    compare: bool = True
    compare_compiled: bool | None = False
    compare_compile_horizon: int = GRID_COMPILE_HORIZON
    initial: tuple[tuple[float, float], ...] | None = None
    """The noise-free runs' initial states (γ0, v0) in place of the grid (e.g. the states of a
    band protocol, :func:`gaitsynth.synthesis.bands.band_protocol`; ``()``: none, the noisy trials
    alone); ``grid`` then only sizes the chunks of noisy trials, and ``compare`` must be off."""
    cell: float | None = None
    """The area each of ``initial``'s states stands for (the recoverable area; None: not an area)."""

    def __post_init__(self) -> None:
        for name in ("grid", "trials", "steps"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), 1))
        if self.initial is not None:
            pts = tuple((float(g), float(v)) for g, v in self.initial)
            if not all(math.isfinite(g) and math.isfinite(v) and v >= 0 for g, v in pts):
                raise ParameterError("initial must be finite (γ0, v0) pairs with v0 >= 0",
                                     parameter='initial', allowed='finite (γ0, v0) pairs with v0 >= 0')
            object.__setattr__(self, "initial", pts)
            if self.compare:
                raise ParameterError("compare (C_4 on the grid) applies to the grid protocol, not to given initial "
                                     "states: set compare=False (a band protocol has its C_n grid)",
                                     parameter='compare')
        if self.cell is not None and not (math.isfinite(self.cell) and self.cell > 0):
            raise ParameterError(f"cell must be a finite area > 0, got {self.cell!r}", parameter='cell', allowed='a finite area > 0')
        if self.compare_compiled not in (True, False, None):
            raise ParameterError(f"compare_compiled must be True, False or None, got {self.compare_compiled!r}",
                                 parameter='compare_compiled', allowed='True, False or None')
        object.__setattr__(self, "compare_compile_horizon", check_int("compare_compile_horizon",
                                                                      self.compare_compile_horizon, 0))
        d = tuple(float(x) for x in self.disturbance)
        if len(d) != 3 or not all(math.isfinite(x) and x >= 0 for x in d):
            raise ParameterError(f"disturbance must be three finite numbers >= 0, got {self.disturbance!r}",
                                 parameter='disturbance', allowed='three finite numbers >= 0')
        object.__setattr__(self, "disturbance", d)

    def libraries(self, model: IP3D, goal: Goal) -> list[NLPSpec]:
        """The compiled NLPs an evaluation with these settings loads besides its controller's:
        those of its C_4 comparison grid (``compare``), for
        :func:`~gaitsynth.regions.plane.multistep.prebuild_jobs`."""
        if not self.compare:
            return []
        return membership_libraries(model, _comparison_goal(goal), COMPARE_N_MAX, compiled=self.compare_compiled,
                                    compile_horizon=self.compare_compile_horizon)


@dataclasses.dataclass(frozen=True, kw_only=True)
class MPCEvaluation(Result):
    """The closed-loop evaluation of one horizon: success rates (grid and noisy runs together, and
    each), the median steps to recover (of the successful runs), solve times per step (median,
    p99, all of them in ``solve_ms``), how many solves fell back to least squares, the
    recoverable area of the grid and C_4's area on the same grid, the success map and every run."""

    horizon: int
    goal: Goal
    settings: EvaluationSettings
    success_rate: float
    grid_success_rate: float
    noisy_success_rate: float
    steps_to_recover_median: float | None
    solve_ms_median: float
    solve_ms_p99: float
    solves: int
    least_squares_solves: int
    recoverable_area: float
    controllable_area: float | None
    recovered_outside_controllable: int | None
    leans: np.ndarray
    speeds: np.ndarray
    success_map: np.ndarray
    solve_ms: np.ndarray
    runs: tuple[Run, ...]
    fallback_calls: int | None = None
    """Control calls that solved more than one NLP (the H-step equality failed: shorter horizons,
    least squares, a fresh start); None for a controller that solves none."""
    one_solve_ms_p99: float | None = None
    """The 99th percentile of the solve time over the calls that solved one NLP (the tail
    without the fallbacks)."""
    nlp_solve_ms_median: float | None = None
    """The median time of one NLP solve, over every NLP the calls solved (the equalities, the
    shorter horizons, the least squares: a call with fallbacks counts each of its solves)."""
    nlp_solve_ms_p99: float | None = None
    """The 99th percentile of one NLP solve's time, over every NLP the calls solved."""

    def document(self) -> dict[str, object]:
        """The JSON document of ``gaitsynth mpc`` (scalars and the success map; no runs)."""
        s = self.settings
        doc: dict[str, object] = {
            "horizon": self.horizon, "goal": dataclasses.asdict(self.goal), "trials": s.trials,
            "grid_runs": int(self.success_map.size), "steps": s.steps, "disturbance": list(s.disturbance),
            "success_rate": self.success_rate, "grid_success_rate": self.grid_success_rate,
            "noisy_success_rate": self.noisy_success_rate,
            "steps_to_recover_median": self.steps_to_recover_median,
            "solve_ms_median": self.solve_ms_median, "solve_ms_p99": self.solve_ms_p99,
            "solves": self.solves, "least_squares_solves": self.least_squares_solves,
            "recoverable_area": self.recoverable_area, "leans": self.leans.tolist(),
            "speeds": self.speeds.tolist(), "success_map": self.success_map.tolist(),
            "controllable_area": self.controllable_area,
        }
        if self.fallback_calls is not None:
            doc.update(fallback_calls=self.fallback_calls, one_solve_ms_p99=self.one_solve_ms_p99)
        if self.nlp_solve_ms_p99 is not None:
            doc.update(nlp_solve_ms_median=self.nlp_solve_ms_median, nlp_solve_ms_p99=self.nlp_solve_ms_p99)
        if self.recovered_outside_controllable is not None:
            doc["recovered_outside_controllable"] = self.recovered_outside_controllable
        if self.horizon == 0:     # an explicit controller: its times are evaluations, not solves
            doc.update(controller="explicit", eval_ms_median=self.solve_ms_median, eval_ms_p99=self.solve_ms_p99)
        else:
            doc["controller"] = "mpc"
        return doc

    def recovered(self) -> np.ndarray:
        """Success per run, grid runs first (row by row), then the noisy ones, in the protocol's
        order: runs of two evaluations with the same settings compare one to one."""
        return np.array([r.success for r in self.runs], bool)

    def plot(self, ax: Any = None) -> Any:
        """The success map over the initial (lean, speed) grid; returns the Axes."""
        from ..regions.plotting import axes_or_new
        ax = axes_or_new(ax, (4.0, 3.6))
        if self.success_map.ndim == 1:   # given initial states: one marker each
            ax.scatter(self.leans, self.speeds, c=self.success_map.astype(float), cmap="RdYlGn", vmin=0, vmax=1,
                       s=40, edgecolors="k", linewidths=0.4)
        else:
            ax.pcolormesh(self.leans, self.speeds, self.success_map.T.astype(float), cmap="RdYlGn", vmin=0, vmax=1,
                          shading="nearest")
        name = f"horizon {self.horizon}" if self.horizon else "explicit controller"
        ax.set_title(f"{name}: {100 * self.grid_success_rate:.0f}% recovered")
        ax.set_xlabel(r"initial lean $\gamma_0$")
        ax.set_ylabel(r"initial speed $v_0$")
        return ax


@dataclasses.dataclass(frozen=True)
class _RunJob:
    """One closed-loop run of an evaluation: from a grid state (γ0, v0, heading0), or the noisy
    trial ``trial`` (its initial state and pushes drawn from the seed and the trial number)."""

    initial: tuple[float, float, float] | None = None
    trial: int | None = None

    def __post_init__(self) -> None:
        if (self.initial is None) == (self.trial is None):
            raise ValueError("a run starts from a grid state or is a noisy trial, not both or neither")


def _run_chunk(model: IP3D, ctl: Any, goal: Goal, s: EvaluationSettings, jobs: list[_RunJob]
               ) -> tuple[list[Run], list[dict[str, object]]]:
    """Run ``jobs`` with ``ctl`` (reset before each); returns the runs and the log entries they added."""
    start = len(ctl.log)
    runs = []
    for job in jobs:
        ctl.reset()
        if job.initial is not None:
            runs.append(run_closed_loop(model, ctl.control, job.initial, goal, steps=s.steps,
                                        solve_log=ctl.log))
            continue
        rng = np.random.default_rng([s.seed, int(job.trial or 0)])
        while True:
            s0 = (rng.uniform(-0.45, 0.45), rng.uniform(0.1, 0.8), rng.uniform(-0.3, 0.3))
            if model.in_v0(s0[0], s0[1]):
                break
        runs.append(run_closed_loop(model, ctl.control, s0, goal, steps=s.steps, disturbance=s.disturbance,
                                    rng=rng, solve_log=ctl.log))
    return runs, ctl.log[start:]


def evaluate_mpc(model: IP3D, horizon: int, goal: Goal, settings: EvaluationSettings | None = None, *,
                 mpc: MPCSettings | None = None, progress: Callable[[str], None] | None = None,
                 executor: Executor | None = None) -> MPCEvaluation:
    """Closed-loop evaluation of the ``horizon``-step MPC on the numeric model.

    Parameters
    ----------
    model : IP3D
        The 3D IP.
    horizon : int
        Steps planned per solve.
    goal : Goal
        The goal (its heading is the world heading of the runs).
    settings : EvaluationSettings, optional
        Grid, trials, steps, disturbance, seed, comparison with C_4.
    mpc : MPCSettings, optional
        The controller's NLP settings.
    progress : callable, optional
        Called with a line per lean row of the grid.
    executor : concurrent.futures.Executor, optional
        Splits the runs across processes (see :func:`evaluate_controller`; same result).

    Returns
    -------
    MPCEvaluation
        Success: no failure in ``steps`` steps and back within 5% of the goal
        (:data:`RECOVERY_TOL`).

    Raises
    ------
    ParameterError
        For a horizon < 1 or a model other than the 3D IP.
    """
    horizon = check_int("horizon", horizon, 1)
    return evaluate_controller(model, MPC(model, horizon, goal, mpc), goal, settings, horizon=horizon,
                               progress=progress, executor=executor)


def evaluate_controller(model: IP3D, ctl: Any, goal: Goal, settings: EvaluationSettings | None = None, *,
                        horizon: int = 0, progress: Callable[[str], None] | None = None,
                        executor: Executor | None = None) -> MPCEvaluation:
    """The closed-loop protocol of :func:`evaluate_mpc` for any controller of the 3D IP.

    Parameters
    ----------
    model : IP3D
        The 3D IP (the runs use its numeric model).
    ctl : object
        The controller: ``ctl.control(γ, v, heading) -> (x, z, p)``, ``ctl.reset()`` between runs
        and ``ctl.log``, a list to which every call appends ``{"solve_s": seconds, "mode": ...}``
        (an :class:`MPC` or a :class:`gaitsynth.synthesis.explicit.ExplicitController`).
    goal : Goal
        The goal (its heading is the world heading of the runs).
    settings : EvaluationSettings, optional
        Grid, trials, steps, disturbance, seed, comparison with C_4.
    horizon : int
        The horizon reported (0: not a receding-horizon controller).
    progress : callable, optional
        Called with a line per lean row of the grid.
    executor : concurrent.futures.Executor, optional
        Runs the lean rows and chunks of noisy trials in parallel (a process pool or a dask
        client's executor; ``ctl`` must pickle).  Every run starts from ``ctl.reset()`` and the
        trials are seeded by (seed, trial), so the result is that of the serial default.

    Returns
    -------
    MPCEvaluation
        As for :func:`evaluate_mpc`; ``solve_ms`` are the controller's times per call.
    """
    s = settings or EvaluationSettings()
    label = f"horizon {horizon}" if horizon else "explicit controller"
    jobs, finish = _evaluation_jobs(model, ctl, goal, s, horizon, executor)
    leans = [row[0][0] for row in _initial_rows(s)]
    return finish(work.run_jobs(executor, jobs, None if progress is None else
                                lambda k: progress(f"{label}: lean {leans[k - 1]:+.2f} done") if k <= len(leans) else None))


def start_evaluation(model: IP3D, ctl: Any, goal: Goal, settings: EvaluationSettings | None = None, *,
                     horizon: int = 0, executor: Executor | None = None) -> work.Later[MPCEvaluation]:
    """:func:`evaluate_controller` started now (its runs sent to ``executor`` at once) and read
    later (``.result()``), so that the runs go on beside the caller's other work.

    Parameters
    ----------
    model, ctl, goal, settings, horizon, executor
        As for :func:`evaluate_controller` (for an MPC, ``MPC(model, horizon, goal, settings)``
        and its horizon).  Serially (``executor`` None) the runs wait for ``.result()``.

    Returns
    -------
    gaitsynth.work.Later
        ``.result()`` is the :class:`MPCEvaluation` that :func:`evaluate_controller` returns
        with the same arguments.
    """
    jobs, finish = _evaluation_jobs(model, ctl, goal, settings or EvaluationSettings(), horizon, executor)
    return work.Later(work.start_jobs(executor, jobs), finish)


def _evaluation_axes(grid: int) -> tuple[np.ndarray, np.ndarray]:
    """The initial leans and speeds of an evaluation's grid runs."""
    return (-0.45 + (np.arange(grid) + 0.5) * 0.9 / grid, 0.1 + (np.arange(grid) + 0.5) * 0.7 / grid)


def _initial_rows(s: EvaluationSettings) -> list[list[tuple[float, float]]]:
    """The noise-free runs' initial states (γ0, v0) by lean row: the grid's rows, or
    ``s.initial`` cut where the lean changes."""
    if s.initial is None:
        leans, speeds = _evaluation_axes(s.grid)
        return [[(float(g), float(v)) for v in speeds] for g in leans]
    rows: list[list[tuple[float, float]]] = []
    for g, v in s.initial:
        if rows and rows[-1][-1][0] == g:
            rows[-1].append((g, v))
        else:
            rows.append([(g, v)])
    return rows


def _evaluation_jobs(model: IP3D, ctl: Any, goal: Goal, s: EvaluationSettings, horizon: int,
                     executor: Executor | None) -> tuple[list[Callable[[], Any]], Callable[[list[Any]], MPCEvaluation]]:
    """The run chunks of an evaluation (one per lean row of the initial states, then the noisy
    trials a grid row's count at a time) and the function that makes the evaluation of their
    results."""
    grid = s.grid
    leans, speeds = _evaluation_axes(grid)
    rows = [[_RunJob(initial=(g, v, float(goal.heading))) for g, v in row] for row in _initial_rows(s)]
    # the noisy trials in chunks of one grid row: a generator per trial, so every controller meets
    # the same states and pushes whichever process runs it
    trials = list(range(s.trials))
    chunks = rows + [[_RunJob(trial=t) for t in trials[i:i + grid]] for i in range(0, s.trials, grid)]
    name = f"closed-loop runs: {type(ctl).__name__}" + (f", horizon {horizon}" if horizon else "") + f", {goal.kind}"
    jobs: list[Callable[[], Any]] = [work.Labelled(name, functools.partial(_run_chunk, model, ctl, goal, s, chunk))
                                     for chunk in chunks]
    compare = None
    if s.compare:   # C_4 of the goal on the same grid: its lean rows go with the runs
        region_jobs, compare = membership_jobs(model, _comparison_goal(goal), COMPARE_N_MAX, leans, speeds, None,
                                               compiled=s.compare_compiled, compile_horizon=s.compare_compile_horizon)
        # filed under a label of their own: not with the study grid of the same goal kind
        jobs += [work.Labelled(f"{work.label(job)}, the MPC's comparison",
                               job.job if isinstance(job, work.Labelled) else job) for job in region_jobs]
    return jobs, functools.partial(_evaluation, ctl, goal, s, horizon, executor is not None, len(chunks), compare)


def _evaluation(ctl: Any, goal: Goal, s: EvaluationSettings, horizon: int, pooled: bool, n_chunks: int,
                compare: Callable[[list[Any]], PlaneGrid] | None, results: list[Any]) -> MPCEvaluation:
    """The evaluation of the jobs' ``results`` (see :func:`evaluate_controller`): the run chunks'
    (``n_chunks``; ``pooled``: they ran in other processes) and C_4's rows, assembled by
    ``compare``."""
    done = results[:n_chunks]
    grid = s.grid
    leans, speeds = _evaluation_axes(grid)
    n_grid = grid * grid
    cell = 0.9 / grid * 0.7 / grid
    if s.initial is not None:   # given states: a flat map, their leans and speeds
        n_grid = len(s.initial)
        leans, speeds = (np.array([p[k] for p in s.initial], float) for k in (0, 1))
        cell = math.nan if s.cell is None else s.cell
    if pooled:   # the workers' controllers logged their solves: this one's log gets them
        for _, chunk_log in done:
            ctl.log.extend(chunk_log)
    runs = [r for chunk_runs, _ in done for r in chunk_runs]
    grid_runs, noisy_runs = runs[:n_grid], runs[n_grid:]
    success = np.array([r.success for r in grid_runs], bool)
    if s.initial is None:
        success = success.reshape(grid, grid)
    noisy_ok = sum(r.success for r in noisy_runs)
    recover_steps = [int(r.recovered_at) for r in runs if r.success]
    log = [e for _, chunk_log in done for e in chunk_log]
    times = np.array([e["solve_s"] for e in log]) * 1e3
    # an MPC's calls log each NLP's solve time; an explicit controller's log none
    counted = len(log) > 0 and all("nlp_solve_s" in e for e in log)
    solve_times = [list(e["nlp_solve_s"]) for e in log] if counted else []
    per_call = np.array([len(t) for t in solve_times])
    each = np.array([t for ts in solve_times for t in ts], float) * 1e3
    controllable = outside = None
    if compare is not None:
        inside = compare(results[n_chunks:]).mask(COMPARE_N_MAX)
        controllable = float(inside.sum() * cell)
        outside = int(np.sum(success & ~inside))
    return MPCEvaluation(
        horizon=int(horizon), goal=goal, settings=s,
        success_rate=float((success.sum() + noisy_ok) / (success.size + s.trials)),
        grid_success_rate=float(success.mean()) if success.size else math.nan,
        noisy_success_rate=float(noisy_ok / s.trials),
        steps_to_recover_median=float(np.median(recover_steps)) if recover_steps else None,
        solve_ms_median=float(np.median(times)), solve_ms_p99=float(np.percentile(times, 99)),
        solves=int(len(times)), least_squares_solves=int(sum(str(e["mode"]).startswith("least squares") for e in log)),
        recoverable_area=float(success.sum() * cell), controllable_area=controllable,
        recovered_outside_controllable=outside, leans=leans, speeds=speeds, success_map=success,
        solve_ms=times, runs=tuple(runs),
        fallback_calls=int(np.sum(per_call > 1)) if counted else None,
        one_solve_ms_p99=float(np.percentile(times[per_call == 1], 99)) if counted and np.any(per_call == 1) else None,
        nlp_solve_ms_median=float(np.median(each)) if each.size else None,
        nlp_solve_ms_p99=float(np.percentile(each, 99)) if each.size else None)
