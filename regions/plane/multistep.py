"""n-step reachability of a goal by the 3D IP as one CasADi/IPOPT NLP (thesis App. E, Sec. 2.7).

The decision variables are the controls (x, z, p) of each of the n steps and their event times
(t_c, t_m); the symbolic step of :mod:`models.ip3d` chains the midstance states and accumulates
the heading.  The goal is written on the conserved quantities of the last stance (exact, see the
model's docstring), so the last step needs no rise time:

* ``upright`` -- γ = 0 at speed v_t, any heading (m_goal = 2):  L = 0, E = 1 + v_t²/2;
* ``still``   -- standing upright at rest, Koolen's capture (m_goal = 2):  L = 0, E = 1;
* ``heading`` -- γ = 0, speed v_t and heading φ_t relative to the initial one (m_goal = 3):
  the upright conditions and sin(φ - φ_t) = 0 with cos(φ - φ_t) > 0.

A state is in C_n when the NLP with n steps is feasible (terminal equality) *and* the plan,
replayed through the numeric ODE model, reaches the goal.  The same solver serves the MPC, which
may instead minimise the terminal residual (``soft=True``) where the equality is infeasible.
One solver per (horizon, goal kind, soft) is built once and reused with parameters.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import hashlib
import json
import math
import os
import shutil
import subprocess
import tempfile
import threading
import time
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ... import work
from ...errors import CompilerNotFound, ParameterError, check_flags, check_int
from ...models.ip3d import IP3D
from ...results import Result
from ..status import SolverStatus
from .ccode import OPTIMISED_FLAGS, PIECE_STATEMENTS, split_functions

__all__ = ["GOAL_KINDS", "generate_source", "Goal", "Plan", "StepTimeBounds", "MultiStepNLP", "multistep_nlp", "replay", "goal_residual",
           "compiled_library", "library_key", "cache_dir", "find_compiler", "BUILD_FLAGS", "NLPSpec", "prebuild",
           "prebuild_jobs"]

GOAL_KINDS = ("upright", "still", "heading")
MPC_SUBSTEPS = 24
"""RK4 substeps per stance phase in the NLPs (the replay uses the exact ODE model)."""
T_NLP = 8.0
"""Default longest stance phase in the NLPs (fixed-step RK4 loses accuracy on longer ones)."""
PHYSICAL_ROWS = frozenset({"reach", "force_before", "hip_height", "impulse", "force_after", "rise"})
"""The rows that :class:`MultiStepNLP`'s ``margin`` backs off (the others are exact bounds)."""
GUESS_GAITS = ((0.35, 1.0, 0.08), (0.2, 2.0, 0.15), (0.6, 0.0, 0.05), (0.45, 1.5, 0.25))
"""Plain gaits of the cold initial guesses: (step length at rest, width / sin γ, push-off)."""
BUILD_FLAGS = ("-shared", "-fPIC", *OPTIMISED_FLAGS)
"""How :func:`compiled_library` builds: gcc's first optimisation level on the generated code
split into pieces (:func:`regions.plane.ccode.split_functions`; without the split gcc's register
allocation grows faster than linearly with these unrolled RK4 graphs: the two-step library took
7.4 min at -O1 against 17 s at -O0).  Split, the two-step library builds in about a minute, and
its Hessian of the Lagrangian, most of a solve's time, runs ~2x faster, the constraint Jacobian
~3x, with the same values to the bit (no fused multiply-adds: ``-ffp-contract=off``)."""
MIN_STEP_TIME = 0.1
"""Default shortest step time t_c in the NLPs: excludes the degenerate foot swap (the foot placed
at leg reach, t_c -> 0), whose collision event is singular; C_n is still the union over k <= n
steps."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class StepTimeBounds:
    """The two constraints the 3D NLPs add to the model's own (App. E): every step time
    t_c >= ``min_step_time`` and every stance phase (t_c and the rise time t_m) <= ``max_stance_time``.

    Both are solver safeguards, not physics: the first keeps the collision event away from its
    singular foot swap (t_c -> 0), the second keeps the fixed-step RK4 of the NLPs accurate.
    ``min_step_time=0`` and ``max_stance_time=math.inf`` switch them off (the model's own t_min
    and the replay's stance cap :data:`models.ip3d.T_CAP` still apply).  Either way every plan
    is replayed through the ODE model before it counts, so a bound can only lose states the
    solver would have found, never add wrong ones.
    """

    min_step_time: float = MIN_STEP_TIME
    max_stance_time: float = T_NLP

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_step_time < 5.0:
            raise ParameterError(f"min_step_time must be in [0, 5) (0 switches it off), got {self.min_step_time!r}",
                                 parameter='min_step_time', allowed='in [0, 5) (0 switches it off)')
        if not (self.max_stance_time > max(self.min_step_time, 0.0) and not math.isnan(self.max_stance_time)):
            raise ParameterError(f"max_stance_time must be > min_step_time = {self.min_step_time:g} "
                                 f"(inf switches it off), got {self.max_stance_time!r}",
                                 parameter='max_stance_time', allowed=f'> min_step_time = {self.min_step_time:g} (inf switches it off)')

    @property
    def switched_off(self) -> tuple[str, ...]:
        """The names of the bounds that do not act."""
        return tuple(name for name, off in (("min_step_time", self.min_step_time == 0.0),
                                            ("max_stance_time", math.isinf(self.max_stance_time))) if off)
REPLAY_TOL = 1e-7
"""Constraint tolerance of the replay (the NLP's solution lies on active constraints)."""


@dataclasses.dataclass(frozen=True)
class Goal:
    """A midstance goal of the 3D IP (module docstring); ``heading`` is relative to the initial one."""

    kind: str = "upright"
    speed: float = 0.3
    heading: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in GOAL_KINDS:
            raise ParameterError(f"goal kind must be one of {', '.join(GOAL_KINDS)}; got {self.kind!r}",
                                 parameter='goal', allowed=f"one of {', '.join(GOAL_KINDS)}")
        if not (0.0 <= self.speed <= 0.9) or math.isnan(self.speed):
            raise ParameterError(f"goal speed must be in [0, 0.9], got {self.speed!r}", parameter='goal', allowed='in [0, 0.9]')
        if not abs(self.heading) <= math.pi:
            raise ParameterError(f"goal heading must be in [-pi, pi], got {self.heading!r}", parameter='goal', allowed='in [-pi, pi]')
        if self.kind == "still" and self.speed != 0.0:
            object.__setattr__(self, "speed", 0.0)
        if self.kind == "heading" and self.speed == 0.0:   # at rest a heading means nothing:
            object.__setattr__(self, "kind", "still")      # the thesis' v_t = 0 targets are (i)
            object.__setattr__(self, "heading", 0.0)

    def mirrored(self) -> Goal:
        """The goal seen in the mirror of the sagittal plane, (γ, z, φ) -> (-γ, -z, -φ): the target
        heading -φ_t (the other kinds are their own mirror image)."""
        return dataclasses.replace(self, heading=-self.heading) if self.kind == "heading" else self

    @property
    def restrictions(self) -> int:
        """m_goal of the counting rule 5.1."""
        return 3 if self.kind == "heading" else 2

    def label(self) -> str:
        if self.kind == "still":
            return "stand still"
        if self.kind == "upright":
            return f"upright at v_t = {self.speed:g}, any heading"
        return f"upright at v_t = {self.speed:g}, heading φ_t = {self.heading:g}"


def goal_residual(goal: Goal, energy: Any, momentum: Any, heading: Any) -> list[Any]:
    """Terminal residuals (zero at the goal) from the last stance's E, L and absolute heading."""
    return _residual(goal.kind, energy, momentum, heading, goal.speed, goal.heading)


def _residual(kind: str, energy: Any, momentum: Any, heading: Any, speed: Any, target: Any
              ) -> list[Any]:
    """The goal residuals of the module docstring, numeric or symbolic (speed, target free)."""
    res = [momentum, energy - (1.0 + 0.5 * speed ** 2)]
    if kind == "heading":
        res.append((np.sin if isinstance(heading, float) else ca.sin)(heading - target))
    return res


@dataclasses.dataclass(frozen=True)
class Plan(Result):
    """A solution of :class:`MultiStepNLP`: per-step controls (n, 3) = (x, z, p) and times (n, 2)."""

    controls: np.ndarray
    times: np.ndarray
    success: bool
    status: SolverStatus
    residual: float
    solve_s: float
    iterations: int
    v0: float = math.nan
    """The initial speed (the free one of a boundary problem)."""

    def mirrored(self) -> Plan:
        """The plan from the mirrored state (-γ0, v0): every step width z negated (see
        :meth:`Goal.mirrored`)."""
        return dataclasses.replace(self, controls=self.controls * np.array([1.0, -1.0, 1.0]))

    def shifted(self) -> Plan:
        """The warm start for the next midstance: drop the first step, repeat the last."""
        c = np.vstack([self.controls[1:], self.controls[-1:]])
        t = np.vstack([self.times[1:], self.times[-1:]])
        return dataclasses.replace(self, controls=c, times=t)


class MultiStepNLP:
    """min Σ p_k² + w Σ |f_k|² over n steps subject to all step constraints and the goal."""

    def __init__(self, model: IP3D, horizon: int, goal_kind: str = "upright", *, soft: bool = False,
                 extremise: str | None = None, substeps: int = MPC_SUBSTEPS,
                 max_iter: int = 150, margin: float = 0.0, stage_weight: float = 0.0,
                 compiled: bool | None = False, bounds: StepTimeBounds | None = None) -> None:
        """``extremise='max'|'min'`` frees the initial speed v0 and makes it the objective: the
        boundary of the n-step region along a lean slice γ0 (the boundary problem of Sec. 2.7).
        ``margin`` backs the physical constraint rows (leg forces, impulse, reach, rise) off by
        that much, so that a plan from the RK4 model stays feasible on the exact model (MPC).
        ``stage_weight`` adds the goal residual of every intermediate heel strike to the cost (an
        MPC that would otherwise put the return off to its last step, every step).  ``compiled``
        loads the NLP's functions as C code built by the system compiler (the same plans, several
        times faster solves; the library is cached on disk, see :func:`compiled_library`); ``None``: compiled
        where a C compiler is found and the build works, interpreted otherwise (with a warning
        that says why).  ``bounds``: the
        NLPs' step-time safeguards (:class:`StepTimeBounds`, default t_c >= 0.1, stances <= 8)."""
        horizon = check_int("horizon", horizon, 1)
        if goal_kind not in GOAL_KINDS:
            raise ParameterError(f"goal kind must be one of {', '.join(GOAL_KINDS)}; got {goal_kind!r}",
                                 parameter='goal', allowed=f"one of {', '.join(GOAL_KINDS)}")
        if extremise not in (None, "max", "min"):
            raise ParameterError(f"extremise must be 'max', 'min' or None, got {extremise!r}", parameter='extremise', allowed="'max', 'min' or None")
        self.bounds = bounds = bounds or StepTimeBounds()
        t_hi = bounds.max_stance_time
        if not model.params.t_min < t_hi:
            raise ParameterError(f"t_min must be < {t_hi:g} (the longest stance phase the 3D NLPs consider), "
                                 f"got {model.params.t_min:g}",
                                 parameter='t_min', allowed=f'< {t_hi:g} (the longest stance phase the 3D NLPs consider)')
        self.model, self.horizon, self.goal_kind, self.soft = model, horizon, goal_kind, soft
        self.extremise = extremise
        self.substeps, self.max_iter = substeps, max_iter   # as built (read by benchmarks/grids.py)
        n = self.horizon
        step = model.symbolic_step(substeps)
        q = model.params
        extra = 0 if extremise is None else 1
        w = ca.MX.sym("w", 5 * n + extra)       # per step: x, z, p, t_c, t_m; then v0 if free
        par = ca.MX.sym("par", 4 + extra)        # gamma0, v0, goal speed, goal heading; the sign of v0
        state = ca.vertcat(par[0], par[1] if extremise is None else w[5 * n])
        heading = ca.MX(0)
        cons, lbg, ubg = [], [], []
        cost: Any = 0
        n_rows = len(model.row_names)
        for k in range(n):
            u = w[5 * k: 5 * k + 3]
            tt = w[5 * k + 3: 5 * k + 5]
            out = step(state=state, control=u, times=tt)
            last = k == n - 1
            ev = out["events"][0] if last else out["events"]
            g = out["g"][: n_rows - 1] if last else out["g"]
            cons += [ev, g]
            lbg += [0.0] * ev.numel() + [-ca.inf] * g.numel()
            ubg += [0.0] * ev.numel() + [-margin if name in PHYSICAL_ROWS else 0.0
                                         for name in model.row_names[: g.numel()]]
            cost += u[2] ** 2 + 1e-3 * (u[0] ** 2 + u[1] ** 2)
            res = _residual(goal_kind, out["energy"], out["momentum"],
                            heading + out["heading_post"], par[2], par[3])
            if last:
                if goal_kind == "heading":
                    cons.append(-ca.cos(heading + out["heading_post"] - par[3]))
                    lbg.append(-ca.inf)
                    ubg.append(0.0)
                resv = ca.vertcat(*res)
                if extremise is not None:   # min ±v0: the sign is a parameter, max and min share the solver
                    cost = par[4] * w[5 * n] + 1e-6 * cost
                if soft:
                    cost = 1e4 * ca.sumsqr(resv) + 1e-2 * cost
                else:
                    cons.append(resv)
                    lbg += [0.0] * resv.numel()
                    ubg += [0.0] * resv.numel()
                self._residual = ca.Function("residual", [w, par], [resv])
            else:
                if stage_weight:
                    cost += stage_weight * ca.sumsqr(ca.vertcat(*res))
                nxt = out["next_state"]
                state = nxt[0:2]
                heading = heading + nxt[2]
        lbx, ubx = [], []
        x_hi, z_hi = min(q.x_max, 2.0), min(q.z_max, 2.0)
        for k in range(n):
            lbx += [-x_hi, -z_hi, 0.0, max(q.t_min, bounds.min_step_time), 0.0 if k == n - 1 else 1e-3]
            ubx += [x_hi, z_hi, min(q.p_max, 5.0), t_hi, 0.0 if k == n - 1 else t_hi]
        if extremise is not None:
            lbx.append(0.0)
            ubx.append(1.0)
        self.lbx, self.ubx = np.array(lbx), np.array(ubx)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        opts: dict[str, Any] = {"expand": True, "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "show_eval_warnings": False,
                "ipopt.max_iter": max_iter, "ipopt.tol": 1e-9, "ipopt.acceptable_tol": 1e-7,
                "ipopt.mu_strategy": "adaptive", "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9}
        variant = f"{'_soft' if soft else ''}{'_extremise' if extremise else ''}"
        name = f"ip3d_{n}step_{goal_kind}{variant}"
        problem = {"x": w, "p": par, "f": cost, "g": ca.vertcat(*cons)}
        self.solver = ca.nlpsol(name, "ipopt", problem, opts)
        self.compiled = False
        if compiled or (compiled is None and find_compiler() is not None):
            try:
                # labelled without the goal kind: the upright and still goals differ only in the goal
                # speed, a parameter, so their NLPs share one library (the key tells them apart where
                # the equations differ)
                loaded = _load_compiled(self.solver, name, f"ip3d_{n}step{variant}", library_key(problem, opts),
                                        {k: v for k, v in opts.items() if k != "expand"})
            except (RuntimeError, OSError, subprocess.SubprocessError) as exc:
                if compiled:
                    raise
                warnings.warn(f"gaitsynth: {name} runs interpreted (building its C code failed: {exc})", stacklevel=2)
            else:
                self.solver = loaded
                self.compiled = True
        elif compiled is None:
            _warn_interpreted_once()

    def flipped(self) -> MultiStepNLP:
        """The boundary problem of the other end (``extremise`` 'max' <-> 'min') on the same solver
        (the objective's sign is a parameter of the NLP: building the fine models takes seconds)."""
        if self.extremise is None:
            raise ParameterError("flipped() is for boundary problems (extremise='max' or 'min')", parameter='extremise')
        other = copy.copy(self)
        other.extremise = "min" if self.extremise == "max" else "max"
        return other

    def initial_guess(self, state: tuple[float, float], variant: int = 0) -> np.ndarray:
        """A guess by stepping the numeric model with a plain gait, event times from the replay.
        ``variant`` picks the gait of :data:`GUESS_GAITS` (step length, width as a multiple of
        the lateral hip offset sin γ, push-off)."""
        rows, _ = _guess_rollout(self.model, float(state[0]), float(state[1]), variant % len(GUESS_GAITS),
                                 self.horizon)
        w = np.array(rows, float).ravel()
        w[-1] = 0.0            # the last step ends at its heel strike: no next midstance
        return w

    def solve(self, state: tuple[float, float], goal: Goal,
              guess: Plan | np.ndarray | int | None = None) -> Plan:
        """Solve from the midstance state (γ0, v0) (heading 0 in the local frame) for ``goal``;
        ``guess``: a plan (warm start), a vector, or the index of a cold guess gait."""
        if goal.kind != self.goal_kind:
            raise ParameterError(f"this solver is for goal kind {self.goal_kind!r}, got {goal.kind!r}", parameter='goal')
        if isinstance(guess, Plan):
            x0 = np.column_stack([guess.controls, guess.times]).ravel()
            if self.extremise is not None:
                x0 = np.append(x0, guess.v0)
        elif guess is None or isinstance(guess, int):
            x0 = self.initial_guess(state, guess or 0)
            if self.extremise is not None:
                x0 = np.append(x0, state[1])
        else:
            x0 = np.asarray(guess, float)
        x0 = np.clip(x0, self.lbx, self.ubx)
        par = np.array([state[0], state[1], goal.speed, goal.heading]
                       + ([] if self.extremise is None else [-1.0 if self.extremise == "max" else 1.0]))
        t0 = time.perf_counter()
        sol = self.solver(x0=x0, p=par, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        elapsed = time.perf_counter() - t0
        work.add("nlp_solves")
        stats = self.solver.stats()
        wv = np.asarray(sol["x"]).ravel()
        res = float(np.max(np.abs(np.asarray(self._residual(wv, par)))))
        status = SolverStatus.from_solver(str(stats["return_status"]))
        ok = bool(stats["success"]) or status is SolverStatus.ACCEPTABLE
        body = wv[: 5 * self.horizon].reshape(self.horizon, 5)
        v0 = float(wv[-1]) if self.extremise is not None else float(state[1])
        return Plan(body[:, :3].copy(), body[:, 3:].copy(), ok, status, res,
                    elapsed, int(stats.get("iter_count", -1)), v0)


@functools.lru_cache(maxsize=4096)
def _guess_rollout(model: IP3D, gamma: float, v: float, variant: int, steps: int
                   ) -> tuple[tuple[tuple[float, ...], ...], tuple[float, float]]:
    """The first ``steps`` steps of the guess gait ``variant`` stepped on the numeric model from
    (γ, v): rows (x, z, p, t_c, t_m) and the midstance state reached.  A longer horizon's guess
    extends a shorter one's, so each step is simulated once per state (the region grids try
    horizons 1..n from every state); a failed step keeps the state and guesses t = 0.7."""
    if steps == 0:
        return (), (gamma, v)
    rows, (g, s) = _guess_rollout(model, gamma, v, variant, steps - 1)
    length, width, push = GUESS_GAITS[variant]
    u = np.array([length + 0.4 * s, width * math.sin(g), push])
    r = model.step([g, s], u)
    if r.failure == 0:
        t = (float(r.step_time), float(r.detail["t_m"]))
        g, s = float(r.next_state[0]), float(r.next_state[1])
    else:
        t = (0.7, 0.7)
    return rows + ((*u.tolist(), *t),), (g, s)


@functools.lru_cache(maxsize=32)
def multistep_nlp(model: IP3D, horizon: int, goal_kind: str = "upright", *, soft: bool = False,
                  extremise: str | None = None, substeps: int = MPC_SUBSTEPS, max_iter: int = 150,
                  margin: float = 0.0, stage_weight: float = 0.0, compiled: bool | None = False,
                  bounds: StepTimeBounds | None = None) -> MultiStepNLP:
    """:class:`MultiStepNLP` built once per process and arguments (building one takes about a
    second, its C code longer; a solver keeps no state between solves, so every user of the same
    problem can share it: the region grids and the boundary slices' seeds, each MPC and its
    fallbacks).  For the RK4 models of the MPC (tens of MB each); the fine polishing models of
    long horizons take hundreds of MB and are not kept here."""
    return MultiStepNLP(model, horizon, goal_kind, soft=soft, extremise=extremise, substeps=substeps,
                        max_iter=max_iter, margin=margin, stage_weight=stage_weight, compiled=compiled,
                        bounds=bounds)


@dataclasses.dataclass(frozen=True)
class NLPSpec:
    """The arguments of one :func:`multistep_nlp` call, so that the NLP's users and the job
    that builds its library ahead of them (:func:`prebuild_jobs`) name the same NLP."""

    model: IP3D
    horizon: int
    goal_kind: str = "upright"
    soft: bool = False
    substeps: int = MPC_SUBSTEPS
    max_iter: int = 150
    margin: float = 0.0
    stage_weight: float = 0.0
    compiled: bool | None = False
    bounds: StepTimeBounds | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.model, IP3D):
            raise ParameterError(f"model must be the 3D IP (gaitsynth.IP3D), got {type(self.model).__name__}",
                                 parameter='model', allowed='a gaitsynth.IP3D')
        for name in ("horizon", "substeps", "max_iter"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), 1))
        if self.goal_kind not in GOAL_KINDS:
            raise ParameterError(f"goal kind must be one of {', '.join(GOAL_KINDS)}; got {self.goal_kind!r}",
                                 parameter='goal_kind', allowed=f"one of {', '.join(GOAL_KINDS)}")
        check_flags(soft=self.soft)
        if self.compiled not in (True, False, None) or not isinstance(self.compiled, (bool, type(None))):
            raise ParameterError(f"compiled must be True, False or None, got {self.compiled!r}",
                                 parameter='compiled', allowed='True, False or None')
        for name in ("margin", "stage_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 <= value < math.inf):
                raise ParameterError(f"{name} must be a finite number >= 0, got {value!r}",
                                     parameter=name, allowed='a finite number >= 0')
        if self.bounds is not None and not isinstance(self.bounds, StepTimeBounds):
            raise ParameterError(f"bounds must be None or a StepTimeBounds, got {type(self.bounds).__name__}",
                                 parameter='bounds', allowed='None or a StepTimeBounds')

    def nlp(self) -> MultiStepNLP:
        """The NLP (:func:`multistep_nlp`: built once per process)."""
        return multistep_nlp(self.model, self.horizon, self.goal_kind, soft=self.soft, substeps=self.substeps,
                             max_iter=self.max_iter, margin=self.margin, stage_weight=self.stage_weight,
                             compiled=self.compiled, bounds=self.bounds)


class _Busy(Exception):
    """A library another process is building (:func:`prebuild` does not wait for it)."""


_NO_WAIT = threading.local()
"""``on``: :func:`compiled_library` raises :class:`_Busy` instead of waiting on another
process's build (set by :func:`prebuild` only)."""

_SHARED_LIBRARY_KIND = {"still": "upright"}
"""Goal kinds whose NLPs are those of another kind but for a parameter (the goal speed), so
that they load its library (:class:`MultiStepNLP` labels libraries without the goal kind and
keys them by the graph)."""


def prebuild(spec: NLPSpec) -> str:
    """Build the compiled library of ``spec``'s NLP where it is missing (a job for an
    executor, sent before the jobs that use it, see :func:`prebuild_jobs`); the NLP stays in this
    process's :func:`multistep_nlp` cache, for a later job of this process that needs it.  Never
    waits: a library that another process is building right now is left to it (its users wait
    for it as they always do).  Returns ``"compiled"``, ``"interpreted"`` (not compiled:
    ``compiled=False``, no compiler, or with ``compiled=None`` a failed build, which warns; with
    ``compiled=True`` a failed build raises, as it would for the NLP's users) or ``"busy"``."""
    if spec.compiled is False or find_compiler() is None:
        return "interpreted"
    before = getattr(_NO_WAIT, "on", False)
    _NO_WAIT.on = True
    try:
        return "compiled" if spec.nlp().compiled else "interpreted"
    except _Busy:
        return "busy"
    finally:
        _NO_WAIT.on = before


def prebuild_jobs(specs: Iterable[NLPSpec]) -> list[work.Labelled[str]]:
    """:func:`prebuild` jobs for the distinct libraries of the compiled NLPs among ``specs``,
    the longest horizon first (the jobs build nothing until an executor runs them).

    Sent to a pool before the work that needs them, its workers build different libraries at
    once (every worker's first grid row needs the same one, so without them the workers built
    one library at a time, each waiting on the other's build), and the longest builds, minutes
    each, start first.  A goal kind that shares another's library (the still goal the upright
    one's) gets no job of its own.  On a warm cache each job only builds its NLP (under a
    second for four steps)."""
    by_library: dict[NLPSpec, NLPSpec] = {}
    for s in specs:
        if not isinstance(s, NLPSpec):
            raise ParameterError(f"specs must hold NLPSpec objects, got {type(s).__name__}",
                                 parameter='specs', allowed='an iterable of NLPSpec')
        if s.compiled is not False:
            by_library.setdefault(dataclasses.replace(s, goal_kind=_SHARED_LIBRARY_KIND.get(s.goal_kind, s.goal_kind)), s)
    ordered = sorted(by_library.values(), key=lambda s: -s.horizon)
    return [work.Labelled("NLP library builds", functools.partial(prebuild, s)) for s in ordered]


def library_key(problem: dict[str, Any], options: dict[str, Any] | None = None) -> str:
    """The cache key of an NLP's compiled library: what its generated C code depends on.

    That is the NLP's expression graph (``problem``: the ``x``, ``p``, ``f`` and ``g`` of
    ``casadi.nlpsol``, serialised by CasADi and hashed: the model's equations, the horizon, the
    goal, the cost and the actuator limits written into the constraint rows), the CasADi
    version, the build flags and the ``options`` of ``casadi.nlpsol`` that shape the generated
    functions (all but IPOPT's own ``ipopt.*`` and the printing ones: e.g. ``expand``).  IPOPT's
    options and the variable and constraint bounds (the step-time bounds, the MPC's margin) act
    at run time, so NLPs that differ only there share one library; any change to an equation
    gives a new key, so a stale library is never loaded, while an edit to a docstring builds
    nothing.
    """
    shaping = sorted((k, repr(v)) for k, v in (options or {}).items()
                     if not k.startswith("ipopt.") and k not in _RUN_TIME_OPTIONS)
    graph = ca.Function("nlp", [problem["x"], problem["p"]], [problem["f"], problem["g"]]).serialize()
    return repr((ca.__version__, shaping, BUILD_FLAGS, PIECE_STATEMENTS, hashlib.sha256(graph.encode()).hexdigest()))  # type: ignore[attr-defined]  # not in the casadi stubs


_RUN_TIME_OPTIONS = frozenset({"print_time", "show_eval_warnings"})
"""Options of ``casadi.nlpsol`` besides IPOPT's that leave the generated code as it is."""
_CODEGEN_LOCK = threading.Lock()
"""Code generation changes the process's working folder: one thread at a time."""


def find_compiler() -> str | None:
    """The C compiler the compiled NLPs use: ``$CC``, else ``cc``, else ``gcc`` (None: none found)."""
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


@functools.lru_cache(maxsize=1)
def _warn_interpreted_once() -> None:
    warnings.warn("gaitsynth: no C compiler found (cc, gcc or $CC): the NLPs that would be compiled (the MPC's, "
                  "the one-step region grids') run interpreted, 1.6-2.5x slower", stacklevel=3)


def cache_dir() -> Path:
    """Where compiled NLP libraries live: ``$GAITSYNTH_CACHE/casadi`` (an empty value counts as
    unset; a relative one is taken from the working folder now) or ``~/.cache/gaitsynth/casadi``."""
    root = os.environ.get("GAITSYNTH_CACHE") or Path.home() / ".cache" / "gaitsynth"
    return Path(root).absolute() / "casadi"


def _load_compiled(solver: ca.Function, name: str, label: str, key: str, opts: dict[str, Any]) -> ca.Function:
    """``solver`` from its compiled library (:func:`compiled_library`, built where missing); a
    library removed between finding and loading it (a prune in another process) is built again."""
    library = compiled_library(solver, label, key)
    try:
        return ca.nlpsol(name, "ipopt", str(library), opts)
    except RuntimeError:
        if library.exists():
            raise
    return ca.nlpsol(name, "ipopt", str(compiled_library(solver, label, key)), opts)


def compiled_library(solver: ca.Function, name: str, key: str) -> Path:
    """Generate C code for ``solver``'s functions and build a shared library (:data:`BUILD_FLAGS`),
    cached under :func:`cache_dir` as ``<name>_<hash of key>.so`` (``name``: a label, e.g. the
    horizon; ``key``: :func:`library_key`, which decides what is shared); written to a temporary
    name, then renamed.  Each use refreshes the file's modification time, which is how
    :func:`gaitsynth.cache.prune_libraries` tells a library in use from a stale one.

    Beside each library its build writes ``<library>.sha256`` (its size and SHA-256,
    :func:`library_intact`); a library that does not match it (truncated, overwritten, a build
    record missing or damaged, as for libraries built before the records) is never loaded, which
    would crash the process (SIGBUS) or print CasADi's loader dump: it is built again."""
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    target = cache_dir() / f"{name}_{digest}.so"
    if library_intact(target):
        with contextlib.suppress(OSError):   # a read-only cache is still used
            os.utime(target)
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    compiler = find_compiler()
    if compiler is None:
        raise CompilerNotFound("compiled NLPs need a C compiler (cc or gcc, or $CC); compiled=False runs without one")
    with _build_lock(target, wait=not getattr(_NO_WAIT, "on", False)):   # the workers of a pool build it once
        if not library_intact(target):
            _build(solver, name, compiler, target)
    return target


def library_record(library: Path) -> Path:
    """The build record of a compiled library: ``<library>.sha256``, JSON ``{"bytes", "sha256"}``."""
    return library.with_name(library.name + ".sha256")


def _file_sum(path: Path) -> tuple[int, str]:
    """Size in bytes and SHA-256 (hex) of the file ``path``."""
    with open(path, "rb") as fh:
        return os.fstat(fh.fileno()).st_size, hashlib.file_digest(fh, "sha256").hexdigest()


def record_library(library: Path, record: Path | None = None) -> None:
    """Write the build record of the file ``library`` (its size and SHA-256) to ``record``
    (default :func:`library_record` of ``library``), atomically."""
    from ...io import atomic_write_text
    size, sha = _file_sum(library)
    atomic_write_text(record or library_record(library), json.dumps({"bytes": size, "sha256": sha}) + "\n")


def library_intact(library: Path) -> bool:
    """Whether ``library`` is a plain file whose size and SHA-256 are those its build recorded
    (:func:`library_record`); False for a missing file or record, a damaged record, a mismatch."""
    try:
        record = json.loads(library_record(library).read_text(encoding="utf-8"))
        if not library.is_file() or not isinstance(record, dict) or record.get("bytes") != library.stat().st_size:
            return False
        return bool(_file_sum(library)[1] == record.get("sha256"))
    except (OSError, ValueError):   # missing, unreadable, not UTF-8 or not JSON
        return False


@contextlib.contextmanager
def _build_lock(target: Path, wait: bool = True) -> Iterator[None]:
    """An exclusive lock on ``target``'s lock file (POSIX ``flock``; none where there is none);
    ``wait=False``: raise :class:`_Busy` where another process holds it."""
    try:
        import fcntl
    except ImportError:   # pragma: no cover - not POSIX
        yield
        return
    with open(f"{target}.lock", "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise _Busy(str(target)) from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def generate_source(solver: ca.Function, folder: Path | str, name: str) -> Path:
    """Write the C code of ``solver``'s functions (``generate_dependencies``, as CasADi writes
    it, before :func:`regions.plane.ccode.split_functions`) to ``folder/<name>.c``; returns its path."""
    with _CODEGEN_LOCK:
        cwd = os.getcwd()
        try:
            os.chdir(folder)
            solver.generate_dependencies(f"{name}.c")
        finally:
            os.chdir(cwd)
    return Path(folder) / f"{name}.c"


def _build(solver: ca.Function, name: str, compiler: str, target: Path) -> None:
    """Generate ``solver``'s C code in a temporary folder, compile it and rename it to ``target``."""
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        source = generate_source(solver, tmp, name)
        built = Path(tmp) / f"{name}.so"
        source.write_text(split_functions(source.read_text(encoding="utf-8")), encoding="utf-8")
        subprocess.run([compiler, *BUILD_FLAGS, str(source), "-o", str(built)],
                       check=True, capture_output=True)
        record_library(built, library_record(target))   # the record first: a library never stands unrecorded
        os.replace(built, target)


def replay(model: IP3D, state: tuple[float, float], controls: np.ndarray, goal: Goal
           ) -> tuple[list[tuple[float, float, float]], int, float]:
    """Step the numeric model through a plan's controls from (γ0, v0) at heading 0.

    Returns the midstance states (γ, v, heading) after each completed step, the failure code of
    the first failed step (0: none) and the goal residual (max-abs, from the last heel strike's
    E, L and heading; NaN if a step failed).  A last step that reaches the stand-still goal has no
    midstance in finite time (the upright rest is approached asymptotically) and counts as done.
    """
    gamma, v, heading = float(state[0]), float(state[1]), 0.0
    states: list[tuple[float, float, float]] = []
    controls = np.atleast_2d(controls)
    for k, u in enumerate(controls):
        r = model.step([gamma, v], u, tol=REPLAY_TOL)
        d = {key: float(val) for key, val in r.detail.items()}
        last = k == len(controls) - 1
        if last and np.isfinite(d["energy"]):
            res = float(np.max(np.abs(goal_residual(goal, d["energy"], d["momentum"],
                                                    heading + d["heading_post"]))))
            if r.failure == 0 or (goal.kind == "still" and r.failure == model.Failure.NO_MIDSTANCE
                                  and res < 1e-6):
                if r.failure == 0:
                    states.append((float(r.next_state[0]), float(r.next_state[1]),
                                   heading + float(r.next_state[2])))
                return states, 0, res
        if r.failure != 0:
            return states, int(r.failure), math.nan
        gamma, v = float(r.next_state[0]), float(r.next_state[1])
        heading += float(r.next_state[2])
        states.append((gamma, v, heading))
    return states, 0, math.nan
