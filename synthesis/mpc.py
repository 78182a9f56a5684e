"""n-step model-predictive control of the 3D IP and its closed-loop evaluation (thesis Ch. 5, App. E).

At each midstance the controller solves one CasADi/IPOPT NLP over the controls and event times of
the next n steps (:class:`regions.multistep.MultiStepNLP`, on the RK4 symbolic model) to reach
the goal at the end of step n -- a terminal equality where feasible, a weighted least-squares
terminal cost otherwise -- applies the first step, and warm-starts the next solve from the
shifted plan.  The closed loop runs on the numeric ODE model, not on the controller's own model.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from ..models.ip3d import IP3D
from ..regions.multistep import Goal, MultiStepNLP, Plan

__all__ = ["MPC", "Run", "run_closed_loop", "within_target", "wrap", "RECOVERY_TOL"]

CONTROL_SUBSTEPS = 16
"""RK4 substeps per stance phase of the controller's internal model (coarser than the region
NLPs': the closed loop runs on the ODE model and the margin covers the difference)."""
MPC_MARGIN = 1e-3
"""Back-off of the physical constraint rows in the MPC's NLP (model mismatch RK4 vs ODE)."""
LIBRARY_SIZE = 5000
"""Solved plans an :class:`MPC` keeps (by state) to warm-start the first solve of a new run."""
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


class MPC:
    """Receding-horizon controller: ``control(γ, v, heading)`` -> controls (x, z, p) of the next step.

    ``goal.heading`` is absolute (the world frame of the run); each solve gets it relative to the
    current heading.  Solve times, statuses and whether the soft fallback was used are recorded
    in :attr:`log`.
    """

    def __init__(self, model: IP3D, horizon: int, goal: Goal, *, substeps: int = CONTROL_SUBSTEPS,
                 margin: float = MPC_MARGIN, max_iter: int | None = None, compiled: bool = False
                 ) -> None:
        self.model, self.horizon, self.goal = model, int(horizon), goal
        if max_iter is None:     # per solve: 40 up to two steps, 20 more for each further step
            max_iter = 40 + 20 * max(0, int(horizon) - 2)
        kw = {"substeps": substeps, "margin": margin, "stage_weight": 1.0, "compiled": compiled}
        self.hard = MultiStepNLP(model, horizon, goal.kind, max_iter=max_iter, **kw)
        self.soft = MultiStepNLP(model, horizon, goal.kind, soft=True, max_iter=max_iter, **kw)
        self.warm: Plan | None = None
        self.log: list[dict[str, object]] = []
        self._library: list[tuple[np.ndarray, Plan]] = []

    def reset(self) -> None:
        """Forget the previous plan (a new run); the library of solved plans is kept."""
        self.warm = None

    def _nearest(self, key: np.ndarray) -> Plan | None:
        """The solved plan of the nearest state seen so far (the cold-start guess of a run)."""
        if not self._library:
            return None
        keys = np.array([k for k, _ in self._library])
        return self._library[int(np.argmin(np.sum((keys - key) ** 2, axis=1)))][1]

    def control(self, gamma: float, v: float, heading: float = 0.0) -> np.ndarray:
        goal = dataclasses.replace(self.goal, heading=wrap(self.goal.heading - heading))
        key = np.array([gamma, v, goal.heading])
        guess = self.warm.shifted() if self.warm is not None else self._nearest(key)
        plan = self.hard.solve((gamma, v), goal, guess)
        spent, mode = plan.solve_s, "terminal equality"
        if not plan.success:
            # least squares from the same guess; where it still reaches the goal (residual ~0)
            # that is the equality solution; otherwise a fresh guess for the equality, then the
            # better of the two least-squares answers
            soft = self.soft.solve((gamma, v), goal, guess)
            spent += soft.solve_s
            plan, mode = soft, "least squares"
            if guess is not None and not soft.residual < 1e-6:
                fresh = self.hard.solve((gamma, v), goal, None)
                spent += fresh.solve_s
                if fresh.success:
                    plan, mode = fresh, "terminal equality"
        self.warm = plan
        if plan.success and mode == "terminal equality" and len(self._library) < LIBRARY_SIZE:
            self._library.append((key, plan))
        self.log.append({"solve_s": spent, "status": plan.status, "mode": mode,
                         "residual": plan.residual})
        lo, hi = self.hard.lbx[:3], self.hard.ubx[:3]
        return np.clip(plan.controls[0], lo, hi)   # IPOPT may overshoot a bound by ~1e-9


@dataclasses.dataclass(frozen=True)
class Run:
    """One closed-loop run: midstance states (γ, v, heading) from the initial one, the applied
    controls, the footsteps (world X, Z; the first is the initial stance foot), the failure code
    that ended it (0: none), the first step at which it was back within :data:`RECOVERY_TOL` of
    the target (None: never, or it failed) and the solve times."""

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
        ex = np.array([math.cos(heading), math.sin(heading)])
        ez = np.array([-math.sin(heading), math.cos(heading)])
        foot = foot + u[0] * ex + u[1] * ez
        gamma, v = float(r.next_state[0]), float(r.next_state[1])
        heading = wrap(heading + float(r.next_state[2]))
        if any(disturbance):
            d = rng.normal(0.0, 1.0, 3) * np.asarray(disturbance, float)
            gamma, v, heading = gamma + d[0], max(v + d[1], 0.0), wrap(heading + d[2])
        controls.append(u)
        feet.append(foot.copy())
        states.append((gamma, v, heading))
    recovered = None
    if failure == 0:
        recovered = next((k for k, s in enumerate(states) if within_target(goal, *s)), None)
    times = np.array([e["solve_s"] for e in solve_log[n_log:]]) if solve_log is not None else \
        np.zeros(0)
    return Run(np.array(states), np.array(controls).reshape(-1, 3), np.array(feet), failure,
               recovered, times)
