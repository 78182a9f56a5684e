"""An explicit controller for the 3D IP (thesis Sec. 6.5: "the controller is a surface inside the
3D extended controllable region"): the controls (x, z, p) of the next step as a function of the
midstance state (γ, v), so that evaluating it costs microseconds instead of an NLP solve.

Synthesis solves, at every node of a (γ, v) grid inside V_0, the two-step reachability NLP of
the goal (:class:`gaitsynth.regions.plane.multistep.MultiStepNLP`, the two-step MPC's problem: minimum
push-off effort, terminal equality, the least-squares fallback outside C_2) with its physical
constraint rows backed off by a margin, warm-started from the neighbouring node along a
serpentine path so that one branch of solutions is followed.  The first step of each plan is a
point deep inside the extended region C̄_2 (by the margin); the controller interpolates these
first steps bilinearly between the nodes -- a piecewise-bilinear explicit law, as explicit MPC
stores its piecewise-affine one.  (Global polynomial fits were tried and rejected: the plans have
kinks where the push-off reaches 0, and a degree-6 fit missed them by up to 0.1 and failed in
closed loop.)  The 3D IP is symmetric under the mirror z -> -z (γ -> -γ, the step width changes
sign), so only the rows γ >= 0 are solved and the rows γ < 0 whose lean -γ is a node too are
mirrored (:func:`gaitsynth.regions.plane.grid.mirror_partners`; any other row is solved): x and p even, z odd in γ
(solving both halves let the warm starts follow different branches on either side).  The closed loop
(:func:`gaitsynth.synthesis.mpc.evaluate_controller`) is the judge.

For a heading-free goal (``upright`` at v_t, any heading, or ``still``) the law is a function of
(γ, v) alone.  For the goal ``heading`` (upright at v_t and heading φ_t) the heading error
e = φ - φ_t is a third input: the table holds the first steps of the plans from (γ, v) to the
goal at the relative heading -e over a (γ, v, e) grid, interpolated trilinearly.  The mirror maps
(γ, v, e) to (-γ, v, -e), so the rows γ < 0 are the mirror images of the rows γ > 0 with the
error axis reversed where both axes are symmetric.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import ParameterError, check_int
from ..models.ip3d import IP3D
from ..regions.plane.grid import mirror_partners
from ..regions.plane.multistep import Goal, Plan
from ..results import Result

__all__ = ["ExplicitSettings", "ExplicitController", "explicit_controller"]

CONTROL_NAMES = ("x", "z", "p")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ExplicitSettings:
    """Samples of the synthesis and the fit: ``leans`` x ``speeds`` states over ``lean_range`` x
    ``speed_range`` (both ends included; states outside V_0 skipped), the planning ``horizon``
    whose first step is fitted, and the total ``degree`` of the polynomials in (γ, v)."""

    leans: int = 21
    speeds: int = 21
    lean_range: tuple[float, float] = (-0.5, 0.5)
    speed_range: tuple[float, float] = (0.05, 0.85)
    horizon: int = 2
    headings: int = 9
    """Heading-error nodes over [-``heading_range``, ``heading_range``] (a heading goal's third
    input; odd, so that e = 0, the goal's own heading, is a node)."""
    heading_range: float = 0.6
    margin: float = 0.03
    """How far the sampled plans keep off the physical constraint rows (leg forces, impulse,
    reach, rise; :class:`MultiStepNLP`'s ``margin``): the interpolated controls between the
    nodes then stay feasible where they miss a plan by less than that."""

    def __post_init__(self) -> None:
        for name, lo, hi in (("leans", 3, 201), ("speeds", 3, 201), ("horizon", 1, 4)):
            object.__setattr__(self, name, check_int(name, getattr(self, name), lo, hi))
        (g0, g1), (v0, v1) = self.lean_range, self.speed_range
        if not (-1.2 <= g0 < g1 <= 1.2):
            raise ParameterError(f"lean_range must be (lo, hi) with -1.2 <= lo < hi <= 1.2, got {self.lean_range!r}",
                                 parameter='lean_range', allowed='(lo, hi) with -1.2 <= lo < hi <= 1.2')
        if not (0.0 <= v0 < v1 <= 1.0):
            raise ParameterError(f"speed_range must be (lo, hi) with 0 <= lo < hi <= 1, got {self.speed_range!r}",
                                 parameter='speed_range', allowed='(lo, hi) with 0 <= lo < hi <= 1')
        if not 0.0 <= self.margin < 0.1:
            raise ParameterError(f"margin must be in [0, 0.1), got {self.margin!r}", parameter='margin', allowed='in [0, 0.1)')
        object.__setattr__(self, "headings", check_int("headings", self.headings, 3, 41))
        if self.headings % 2 == 0:
            raise ParameterError(f"headings must be odd (e = 0 a node), got {self.headings}", parameter='headings', allowed='odd (e = 0 a node)')
        if not 0.0 < self.heading_range <= 1.6:
            raise ParameterError(f"heading_range must be in (0, 1.6], got {self.heading_range!r}", parameter='heading_range', allowed='in (0, 1.6]')


def _trilinear(table: np.ndarray, gammas: np.ndarray, speeds: np.ndarray, errors: np.ndarray, g: np.ndarray,
               v: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Trilinear interpolation of ``table`` (leans, speeds, errors, k) at (g, v, e), clamped to the grid."""
    out = np.zeros((len(g), table.shape[-1]))
    fk = np.clip((e - errors[0]) / (errors[1] - errors[0]), 0, len(errors) - 1)
    k = np.minimum(fk.astype(int), len(errors) - 2)
    c = (fk - k)[:, None]
    for kk in np.unique(k):
        on = k == kk
        lo = _bilinear(table[:, :, kk], gammas, speeds, g[on], v[on])
        hi = _bilinear(table[:, :, kk + 1], gammas, speeds, g[on], v[on])
        out[on] = (1 - c[on]) * lo + c[on] * hi
    return out


def _bilinear(table: np.ndarray, gammas: np.ndarray, speeds: np.ndarray, g: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of ``table`` (leans, speeds, k) at (g, v), clamped to the grid."""
    fi = np.clip((g - gammas[0]) / (gammas[1] - gammas[0]), 0, len(gammas) - 1)
    fj = np.clip((v - speeds[0]) / (speeds[1] - speeds[0]), 0, len(speeds) - 1)
    i = np.minimum(fi.astype(int), len(gammas) - 2)
    j = np.minimum(fj.astype(int), len(speeds) - 2)
    a, b = (fi - i)[:, None], (fj - j)[:, None]
    return ((1 - a) * (1 - b) * table[i, j] + a * (1 - b) * table[i + 1, j]
            + (1 - a) * b * table[i, j + 1] + a * b * table[i + 1, j + 1])


@dataclasses.dataclass(frozen=True)
class ExplicitController(Result):
    """(x, z, p) of the next step, interpolated bilinearly in the table of planned first steps
    over the (γ, v) grid and clipped to the control box: a piecewise-bilinear explicit law (as
    explicit MPC stores its piecewise-affine one), exact at the nodes.

    Call it as ``ctl.control(γ, v, heading)`` (the closed-loop signature; the heading is not
    used) or on arrays with :meth:`evaluate`.  ``table[i, j]`` holds the controls at
    (``gammas[i]``, ``speeds[j]``), the rows γ < 0 whose lean -γ is a node too the mirror images
    of those rows (x, p even and z odd in γ; :func:`gaitsynth.regions.plane.grid.mirror_partners`),
    the other rows solved; ``mode[i, j]`` how that node was solved (1: terminal equality, 2: least squares, 0:
    outside V_0, filled from the nearest solved node of its lean row); ``log`` collects the
    evaluation times of the closed loop (``solve_s`` per call).
    """

    goal: Goal
    settings: ExplicitSettings
    gammas: np.ndarray
    speeds: np.ndarray
    table: np.ndarray
    mode: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    synthesis_s: float
    errors: np.ndarray | None = None
    """The heading-error nodes of a heading goal's table (None: a law of (γ, v) alone)."""
    log: list[dict[str, object]] = dataclasses.field(default_factory=list, compare=False)

    def evaluate(self, gamma: Any, v: Any, error: Any = 0.0) -> np.ndarray:
        """Controls (..., 3) at midstance states (arrays broadcast); ``error``: the heading
        error φ - φ_t of a heading goal's law (unused otherwise)."""
        if self.errors is not None:
            g, s, e = np.broadcast_arrays(np.asarray(gamma, float), np.asarray(v, float), np.asarray(error, float))
            out = _trilinear(self.table, self.gammas, self.speeds, self.errors, g.ravel(), s.ravel(), e.ravel())
            return np.clip(out, self.lower, self.upper).reshape(*g.shape, 3)
        g, s = np.broadcast_arrays(np.asarray(gamma, float), np.asarray(v, float))
        out = _bilinear(self.table, self.gammas, self.speeds, g.ravel(), s.ravel())
        return np.clip(out, self.lower, self.upper).reshape(*g.shape, 3)

    def control(self, gamma: float, v: float, heading: float = 0.0) -> np.ndarray:
        """The next step's (x, z, p) at one midstance state; the evaluation time is logged."""
        if self.errors is not None:   # trilinear in (γ, v, e): the eight corners of the cell
            t0 = time.perf_counter()
            e = math.atan2(math.sin(heading - self.goal.heading), math.cos(heading - self.goal.heading))
            idx, w = [], []
            for x, nodes in ((gamma, self.gammas), (v, self.speeds), (e, self.errors)):
                f = min(max((x - float(nodes[0])) / float(nodes[1] - nodes[0]), 0.0), len(nodes) - 1.0)
                i = min(int(f), len(nodes) - 2)
                idx.append(i)
                w.append(f - i)
            (i, j, k), (a, b, c) = idx, w
            cube = self.table[i:i + 2, j:j + 2, k:k + 2].reshape(8, 3)
            weights = np.array([(1 - a) * (1 - b) * (1 - c), (1 - a) * (1 - b) * c, (1 - a) * b * (1 - c),
                                (1 - a) * b * c, a * (1 - b) * (1 - c), a * (1 - b) * c, a * b * (1 - c), a * b * c])
            u = np.minimum(np.maximum(weights @ cube, self.lower), self.upper)
            self.log.append({"solve_s": time.perf_counter() - t0, "mode": "explicit"})
            return u
        t0 = time.perf_counter()
        g0, hg = float(self.gammas[0]), float(self.gammas[1] - self.gammas[0])
        v0, hv = float(self.speeds[0]), float(self.speeds[1] - self.speeds[0])
        fi = min(max((gamma - g0) / hg, 0.0), len(self.gammas) - 1.0)
        fj = min(max((v - v0) / hv, 0.0), len(self.speeds) - 1.0)
        i, j = min(int(fi), len(self.gammas) - 2), min(int(fj), len(self.speeds) - 2)
        a, b = fi - i, fj - j
        t = self.table
        u = (1 - a) * ((1 - b) * t[i, j] + b * t[i, j + 1]) + a * ((1 - b) * t[i + 1, j] + b * t[i + 1, j + 1])
        u = np.minimum(np.maximum(u, self.lower), self.upper)
        self.log.append({"solve_s": time.perf_counter() - t0, "mode": "explicit"})
        return u

    __call__ = control

    def covers(self, gamma: float, v: float) -> bool:
        """Whether the table covers the midstance state (γ, v): inside the grid (no clamping to
        its edge) and the four nodes of its cell solved with the terminal equality (``mode`` 1:
        first steps of plans that reach the goal; a least-squares node or one outside V_0 is not
        a plan to interpolate).  A covered state's action is still only the interpolation of
        feasible plans: :class:`gaitsynth.synthesis.mpc.MPC` checks it on the model's step."""
        g, s = self.gammas, self.speeds
        if not (g[0] <= gamma <= g[-1] and s[0] <= v <= s[-1]):
            return False
        i = min(int((gamma - g[0]) / (g[1] - g[0])), len(g) - 2)
        j = min(int((v - s[0]) / (s[1] - s[0])), len(s) - 2)
        return bool(np.all(self.mode[i:i + 2, j:j + 2] == 1))

    def reset(self) -> None:
        """Nothing to forget between runs (the closed-loop protocol's controller interface)."""

    def to_json(self) -> dict[str, Any]:
        """The controller's parameters (the ``controller`` block of ``gaitsynth mpc --controller explicit``)."""
        return {"kind": "explicit", "goal": dataclasses.asdict(self.goal), "horizon_planned": self.settings.horizon,
                "heading_errors": None if self.errors is None else self.errors.tolist(),
                "margin": self.settings.margin, "gammas": self.gammas.tolist(), "speeds": self.speeds.tolist(),
                "table": {name: self.table[..., k].tolist() for k, name in enumerate(CONTROL_NAMES)},
                "nodes": int(self.mode.size), "least_squares_nodes": int(np.sum(self.mode == 2)),
                "outside_v0_nodes": int(np.sum(self.mode == 0)), "synthesis_s": self.synthesis_s}

    def plot(self, ax: Any = None) -> Any:
        """The three control surfaces over (γ, v) as colour maps in one row; returns the Axes array."""
        import matplotlib.pyplot as plt
        if ax is None:
            _, ax = plt.subplots(1, 3, figsize=(11, 3.4), constrained_layout=True)
        g = self.gammas
        for k, a in enumerate(np.ravel(ax)):
            mesh = a.pcolormesh(g, self.speeds, self.table[..., k].T, cmap="viridis", shading="gouraud")
            a.figure.colorbar(mesh, ax=a)
            a.plot(g, np.sqrt(np.clip(np.cos(g), 0, None)), "k--", lw=0.8)
            a.set_title(f"{CONTROL_NAMES[k]}(γ, v)", fontsize=9)
            a.set_xlabel(r"lean $\gamma$")
            a.set_ylabel(r"speed $v$")
        return ax


def _mirrored(table: np.ndarray, mode: np.ndarray, leans: np.ndarray, partner: np.ndarray) -> None:
    """Fill the rows γ < 0 that have a partner -γ (``partner``, :func:`regions.plane.grid.mirror_partners`)
    as its mirror image (x, p even, z odd), in place, and the nodes outside V_0 from the nearest
    solved node of their row."""
    for row in _images(leans, partner):
        table[row] = table[partner[row]] * np.array([1.0, -1.0, 1.0])
        mode[row] = mode[partner[row]]
    for i in range(len(leans)):
        solved = np.flatnonzero(mode[i] > 0)
        for j in np.flatnonzero(mode[i] == 0) if len(solved) else ():
            table[i, j] = table[i, solved[np.argmin(np.abs(solved - j))]]


def _images(leans: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """The rows read as mirror images: γ < 0 with a partner (the rows γ >= 0 are solved)."""
    return np.flatnonzero((leans < 0) & (partner >= 0))


def _speed_nodes(s: ExplicitSettings, target: float) -> np.ndarray:
    """``s.speeds`` evenly spaced speeds over ``s.speed_range``, shifted by less than half a
    spacing (and kept >= 0) so that the goal speed is a node: there the table holds the goal gait
    itself, so the goal is a fixed point of the interpolated law (between nodes it would not be,
    and the closed loop would settle beside it)."""
    lo, hi = s.speed_range
    h = (hi - lo) / (s.speeds - 1)
    nodes = lo + h * np.arange(s.speeds)
    if lo <= target <= hi:
        k = int(np.argmin(np.abs(nodes - target)))
        nodes = nodes + (target - nodes[k])
        if nodes[0] < 0:
            nodes = nodes[1:] if nodes[1] >= 0 else nodes
            nodes = np.append(nodes[nodes >= 0], nodes[-1] + h)[: s.speeds]
    return nodes


def explicit_controller(model: IP3D, goal: Goal | float = 0.3, settings: ExplicitSettings | None = None, *,
                        progress: Callable[[str], None] | None = None) -> ExplicitController:
    """Synthesise the explicit controller (x, z, p)(γ, v) of the 3D IP (of (γ, v, φ - φ_t) for a
    heading goal).

    Parameters
    ----------
    model : IP3D
        The 3D IP (with its limits).
    goal : Goal or float
        ``Goal("upright", v_t)`` (a float: that speed), ``Goal("still")``, or
        ``Goal("heading", v_t, φ_t)``: a law of (γ, v, φ - φ_t) on ``settings.headings`` error
        nodes (the plans to the relative heading -(φ - φ_t)).
    settings : ExplicitSettings, optional
        The (γ, v) grid, the planning horizon and the constraint margin of the plans.
    progress : callable, optional
        Called with a line per lean row.

    Returns
    -------
    ExplicitController
        The table of planned first steps and how each node was solved.

    Raises
    ------
    ParameterError
        For a model other than the 3D IP, or no node solved.
    """
    if not isinstance(model, IP3D):
        raise ParameterError("explicit_controller needs the 3D IP (gaitsynth.IP3D)", parameter='model')
    g = goal if isinstance(goal, Goal) else Goal("upright", float(goal))
    s = settings or ExplicitSettings()
    from .mpc import MPC_MARGIN, MPCSettings
    t0 = time.perf_counter()
    if g.kind == "heading":
        return _heading_law(model, g, s, MPCSettings(margin=max(s.margin, MPC_MARGIN), compiled=False), t0, progress)
    # the MPC's NLPs, backed off further; interpreted: a few hundred solves cost less than building C code
    plans = MPCSettings(margin=max(s.margin, MPC_MARGIN), compiled=False)
    hard = plans.nlp(model, s.horizon, g.kind)
    soft = plans.nlp(model, s.horizon, g.kind, soft=True)
    leans = np.linspace(*s.lean_range, s.leans)
    speeds = _speed_nodes(s, g.speed)
    table = np.zeros((len(leans), len(speeds), 3))
    mode = np.zeros((len(leans), len(speeds)), int)
    above: list[Plan | None] = [None] * len(speeds)
    partner = mirror_partners(model, g, leans)
    for i in np.setdiff1d(np.arange(len(leans)), _images(leans, partner)):   # the others are mirror images
        gam = leans[i]
        order = range(len(speeds)) if i % 2 == 0 else range(len(speeds) - 1, -1, -1)   # serpentine
        prev: Plan | None = None
        for j in order:
            v = float(speeds[j])
            if not model.in_v0(gam, v):
                prev = None
                continue
            plan = None
            for guess in [x for x in (prev, above[j]) if x is not None] + [None]:
                cand = hard.solve((float(gam), v), g, guess)
                if cand.success:
                    plan, mode[i, j] = cand, 1
                    break
            if plan is None:
                plan, mode[i, j] = soft.solve((float(gam), v), g, prev or above[j]), 2
            table[i, j] = plan.controls[0]
            prev = above[j] = plan
        if progress:
            progress(f"explicit controller: lean {gam:+.3f} sampled")
    if not mode.any():
        raise ParameterError("no node of the (γ, v) grid lies in V_0: widen lean_range or speed_range", parameter='lean_range')
    _mirrored(table, mode, leans, partner)
    q = model.params
    lower = np.array([-min(q.x_max, 2.0), -min(q.z_max, 2.0), 0.0])
    upper = np.array([min(q.x_max, 2.0), min(q.z_max, 2.0), min(q.p_max, 5.0)])
    return ExplicitController(g, s, leans, speeds, np.clip(table, lower, upper), mode, lower, upper,
                              round(time.perf_counter() - t0, 3))


def _bounds(model: IP3D) -> tuple[np.ndarray, np.ndarray]:
    """The control box of the table (the model's limits, the step capped at 2)."""
    q = model.params
    return (np.array([-min(q.x_max, 2.0), -min(q.z_max, 2.0), 0.0]),
            np.array([min(q.x_max, 2.0), min(q.z_max, 2.0), min(q.p_max, 5.0)]))


def _heading_law(model: IP3D, goal: Goal, s: ExplicitSettings, plans: Any, t0: float,
                 progress: Callable[[str], None] | None) -> ExplicitController:
    """The table of a heading goal over (γ, v, e), e = φ - φ_t: at each node the first step of the
    plan from (γ, v) to the goal at the relative heading -e (terminal equality, else least
    squares), warm-started from the neighbouring speed, the previous lean row and the previous
    error.  Where the lean and error nodes are symmetric, the rows γ < 0 are the mirror images of
    the rows -γ with the error axis reversed (x, p even, z odd)."""
    hard = plans.nlp(model, s.horizon, "heading")
    soft = plans.nlp(model, s.horizon, "heading", soft=True)
    leans = np.linspace(*s.lean_range, s.leans)
    speeds = _speed_nodes(s, goal.speed)
    errors = np.linspace(-s.heading_range, s.heading_range, s.headings)
    table = np.zeros((len(leans), len(speeds), len(errors), 3))
    mode = np.zeros((len(leans), len(speeds), len(errors)), int)
    symmetric = bool(np.allclose(leans, -leans[::-1], atol=1e-12))
    rows = [i for i in range(len(leans)) if not (symmetric and leans[i] < 0)]
    above: dict[tuple[int, int], Plan] = {}
    for n, i in enumerate(rows):
        gam = float(leans[i])
        side: dict[int, Plan] = {}   # this lean row's plans at the previous error, by speed
        for k, e in enumerate(errors):
            nlp_goal = dataclasses.replace(goal, heading=float(-e))
            order = range(len(speeds)) if (n + k) % 2 == 0 else range(len(speeds) - 1, -1, -1)   # serpentine
            prev: Plan | None = None
            for j in order:
                v = float(speeds[j])
                if not model.in_v0(gam, v):
                    prev = None
                    continue
                near = [x for x in (prev, above.get((j, k)), side.get(j)) if x is not None]
                plan = None
                for guess in near + [None]:
                    cand = hard.solve((gam, v), nlp_goal, guess)
                    if cand.success:
                        plan, mode[i, j, k] = cand, 1
                        break
                if plan is None:
                    plan, mode[i, j, k] = soft.solve((gam, v), nlp_goal, near[0] if near else None), 2
                table[i, j, k] = plan.controls[0]
                prev = above[j, k] = side[j] = plan
        if progress:
            progress(f"explicit controller (heading): lean {gam:+.3f} sampled")
    if not mode.any():
        raise ParameterError("no node of the (γ, v) grid lies in V_0: widen lean_range or speed_range", parameter="lean_range")
    if symmetric:
        for i in np.flatnonzero(leans < 0).tolist():
            table[i] = table[len(leans) - 1 - i, :, ::-1] * np.array([1.0, -1.0, 1.0])
            mode[i] = mode[len(leans) - 1 - i, :, ::-1]
    for i in range(len(leans)):   # the nodes outside V_0: the nearest solved speed of their line
        for k in range(len(errors)):
            solved = np.flatnonzero(mode[i, :, k] > 0)
            for j in np.flatnonzero(mode[i, :, k] == 0).tolist() if len(solved) else ():
                table[i, j, k] = table[i, solved[np.argmin(np.abs(solved - j))], k]
    lower, upper = _bounds(model)
    return ExplicitController(goal, s, leans, speeds, np.clip(table, lower, upper), mode, lower, upper,
                              round(time.perf_counter() - t0, 3), errors)
