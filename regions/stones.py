"""Stepping stones (thesis Sec. 2.5.1 iii, 2.5.2 iv): a 2D model walking on a terrain of allowed
foothold intervals, with the stance-foot position as a state coordinate.

The state at midstance is (s, v): the stance-foot position s on the ground and the flat model's
midstance speed v.  A step with the controls u (the step length ``x`` among them) maps v by the
flat model's step unchanged and moves the foot to s + x; it is feasible iff the flat step is
feasible and s + x lies on a stone.  For the 2D IP (and Ranger's proxy) ``x`` = -2 sin θ_sw is
the horizontal distance between the feet at heel strike on level ground (eq. 3.3); for the LIP
it is the horizontal distance of the new foot ahead of the old one (x⁺ = x⁻ - x, eq. 4.5).  Both
models step forward only (x >= 0).

The goal "reach stone k" is the set C_0 = {(s, v): s on stone k, v in the goal speed set}: a
target speed or band if one is given, otherwise the flat model's V_∞ (the robot can keep walking
from there on flat ground; exact for a goal stone unbounded ahead, i.e. crossing the terrain).
C_n = C_0 ∪ {states with a feasible step into C_{n-1}}, and every initial state stands on a stone
(V_0 = stones × the flat V_0).

Two engines compute C_n on speed slices:

* ``"nlp"`` (the plane engine): for every slice v0, every n and every stone sequence
  (j_0, ..., j_n = goal) that the step lengths can reach, two NLPs minimise and maximise s0
  subject to the chained flat steps (the model's symbolic step map), the footholds
  s0 + x_1 + ... + x_k on stone j_k and the last speed in the goal set; one IPOPT solver per n
  serves every slice and sequence (bounds and parameters change), warm-started from the
  neighbouring slice and from feasible numeric roll-outs.  Every solution is replayed through
  the numeric model before it is accepted; failures are recorded, not dropped.  The union of the
  per-sequence intervals [min s0, max s0] over sequences and k <= n is C_n on the slice.  A
  sequence's feasible s0 set need not be an interval (the set of step-length sums whose
  footholds fit is not convex in general), so every interval also gets witnesses at its
  interior points :data:`INTERIOR` (s0 pinned, solved and replayed); an interior point without
  one fails :meth:`SteppingStones.check` (``log["interior_unverified"]``).
* ``"grid"``: the brute-force engine on the (s, v) grid.  The step-length axis is sampled at
  multiples of the s spacing, so the foot moves exactly by whole nodes; the speed successor is
  the nearest speed node (as in :mod:`regions.grid`).  Beyond the last finite end of the
  terrain, states are the same for every s (uniform ground ahead, forward steps), so a foot past
  the end of the grid is placed on its last node, which lies beyond that end.

With the NLP engine a coarse grid run is compared with the NLP's sets away from their boundaries
(:func:`agreement`); a state the grid reaches and the NLPs miss fails :meth:`SteppingStones.check`
(the other way round is the grid's resolution: it snaps successors to speed nodes).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Literal

import casadi as ca
import numpy as np

from .. import work
from ..errors import ParameterError, check_int
from ..models import StepModel
from ..results import Result
from .grid import GridSettings, TransitionTable, target_mask
from .nlp import NLPSettings, ipopt_options
from .one_step import MAX_STATE_RANGE, Domain, make_domain
from .sets import IntervalSet
from .status import SolverStatus

__all__ = ["Terrain", "SteppingStones", "stepping_stones", "agreement", "MAX_STONES"]

MAX_STONES = 32
"""The most stones a terrain takes (the NLP engine enumerates stone sequences)."""
MAX_SEQUENCES = 4000
"""The most stone sequences the NLP engine solves per slice (all n together)."""
ROLLOUTS = 600
"""Numeric roll-outs per slice and n that seed the NLPs."""


# -- terrain ---------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Terrain:
    """Allowed foothold intervals ("stones") [a_k, b_k] on the ground, sorted and disjoint with a
    gap between neighbours; a_0 may be -inf and the last b may be inf.  Stones are numbered from
    0 along the walking direction.

    Parameters
    ----------
    stones : sequence of (a, b)
        The stones, a < b, in increasing order with b_k < a_{k+1}.
    """

    stones: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        try:
            pairs = tuple((float(a), float(b)) for a, b in self.stones)
        except (TypeError, ValueError):
            raise ParameterError(f"terrain must be a sequence of (lo, hi) stones, got {self.stones!r}",
                                 parameter='terrain', allowed='a sequence of (lo, hi) stones') from None
        if not pairs:
            raise ParameterError("terrain must have at least one stone", parameter='terrain', allowed='have at least one stone')
        if len(pairs) > MAX_STONES:
            raise ParameterError(f"terrain takes at most {MAX_STONES} stones, got {len(pairs)}", parameter='terrain')
        for k, (a, b) in enumerate(pairs):
            if math.isnan(a) or math.isnan(b):
                raise ParameterError(f"terrain stone {k} has a NaN end", parameter='terrain')
            if not a < b or a == math.inf or b == -math.inf:
                raise ParameterError(f"terrain stone {k} must have lo < hi (lo < inf, hi > -inf), got {a:g}:{b:g}",
                                     parameter='terrain', allowed='have lo < hi (lo < inf, hi > -inf)')
            for v in (a, b):
                if math.isfinite(v) and abs(v) > MAX_STATE_RANGE:
                    raise ParameterError(f"terrain ends must be inf or at most {MAX_STATE_RANGE:g} in size, got {v:g}",
                                         parameter='terrain', allowed=f'inf or at most {MAX_STATE_RANGE:g} in size')
            if k and not pairs[k - 1][1] < a:
                raise ParameterError(f"terrain stones must be sorted with a gap between them; stone {k} "
                                     f"({a:g}:{b:g}) does not start after stone {k - 1} ends ({pairs[k - 1][1]:g})",
                                     parameter='terrain', allowed='sorted with a gap between them')
        object.__setattr__(self, "stones", pairs)

    @classmethod
    def parse(cls, text: str) -> Terrain:
        """A terrain from ``"lo:hi,lo:hi,..."`` (e.g. ``"0:0.6,0.9:1.4,1.8:inf"``).

        Parameters
        ----------
        text : str
            Comma-separated stones ``lo:hi``; ``inf`` and ``-inf`` are allowed as ends.

        Returns
        -------
        Terrain

        Raises
        ------
        ParameterError
            For text that is not such a list, or stones that are not sorted and disjoint.
        """
        if not isinstance(text, str) or not text.strip():
            raise ParameterError(f"terrain must be stones LO:HI separated by commas, got {text!r}",
                                 parameter='terrain', allowed='stones LO:HI separated by commas')
        stones = []
        for piece in text.split(","):
            parts = piece.strip().split(":")
            if len(parts) != 2:
                raise ParameterError(f"terrain stones must be LO:HI, got {piece!r}", parameter='terrain', allowed='LO:HI')
            try:
                a, b = (float(p) for p in parts)
            except ValueError:
                raise ParameterError(f"terrain stones must be LO:HI with numbers (or inf), got {piece!r}",
                                     parameter='terrain', allowed='LO:HI with numbers (or inf)') from None
            stones.append((a, b))
        return cls(tuple(stones))

    def __str__(self) -> str:
        return ",".join(f"{a:g}:{b:g}" for a, b in self.stones)

    @property
    def n_stones(self) -> int:
        return len(self.stones)

    @property
    def intervals(self) -> IntervalSet:
        """The stones as an interval set."""
        return IntervalSet(np.array(self.stones, float))

    def contains(self, s: Any, tol: float = 0.0) -> np.ndarray:
        """Whether each foot position lies on a stone (``tol`` of slack at the ends)."""
        return self.stone_of(s, tol) >= 0

    def stone_of(self, s: Any, tol: float = 0.0) -> np.ndarray:
        """The index of the stone under each position (-1 in a gap)."""
        s = np.asarray(s, float)
        out = np.full(s.shape, -1, int)
        for k, (a, b) in enumerate(self.stones):
            out[(s >= a - tol) & (s <= b + tol) & (out < 0)] = k
        return out

    @property
    def finite_ends(self) -> list[float]:
        return [v for ab in self.stones for v in ab if math.isfinite(v)]

    def default_range(self, reach: float) -> tuple[float, float]:
        """The s range shown and computed: from the first stone's start (or ``reach`` before the
        first finite end) to a little past the last finite end."""
        ends = self.finite_ends
        if not ends:
            return (0.0, 1.0)
        lo, hi = min(ends), max(ends)
        pad = 0.1 * max(hi - lo, reach, 1e-3)
        start = self.stones[0][0] if math.isfinite(self.stones[0][0]) else lo - reach
        return (float(start), float(hi + pad))


# -- result ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class SteppingStones(Result):
    """C_1..C_n_max of a stepping-stone goal in the (s, v) plane.

    ``bounds[n - 1, j]`` holds the intervals of s of C_n on the speed slice ``speeds[j]`` (a (K, 2)
    block, NaN rows unused), clipped to the computed s range; ``steps_needed[i, j]`` is the
    smallest n >= 1 with (s_axis[i], speeds[j]) in C_n (C_n ⊃ C_0, so states of the goal set count
    1), 0 where none within n_max, -1 off the stones (outside V_0).  ``solver_failures`` are the
    NLPs that ended without a verified solution for a reason other than detected infeasibility,
    as (n, v0, stone sequence, bound, status); ``agreement`` the grid cross-check of an NLP run.
    """

    model: Any
    terrain: Terrain
    goal_stone: int
    target: IntervalSet
    target_given: bool
    engine: str
    n_max: int
    speeds: np.ndarray
    s_range: tuple[float, float]
    s_axis: np.ndarray
    steps_needed: np.ndarray
    bounds: np.ndarray
    solver_failures: tuple[tuple[int, float, str, str, str], ...] = ()
    log: dict[str, Any] = dataclasses.field(default_factory=dict)
    agreement: dict[str, int] | None = None

    # -- queries -------------------------------------------------------------------------------
    def region(self, n: int, j: int) -> IntervalSet:
        """C_n on the speed slice ``speeds[j]`` as an interval set of s."""
        self._n(n)
        b = self.bounds[n - 1, j]
        return IntervalSet(b[~np.isnan(b[:, 0])])

    def regions(self, n: int) -> list[IntervalSet]:
        return [self.region(n, j) for j in range(len(self.speeds))]

    def _n(self, n: int) -> None:
        if not (isinstance(n, (int, np.integer)) and 1 <= n <= self.n_max):
            raise ParameterError(f"n must be in 1..{self.n_max}, got {n!r}", parameter='n', allowed=f'in 1..{self.n_max}')

    def mask(self, n: int) -> np.ndarray:
        """(s_axis, speeds) membership in C_n."""
        self._n(n)
        return (self.steps_needed >= 1) & (self.steps_needed <= n)

    def area(self, n: int) -> float:
        """μ(C_n) in the (s, v) plane inside the s range: the trapezoid rule over the speed
        slices of the exact s measures (NLP engine), or counting cells (grid engine)."""
        self._n(n)
        if self.engine == "grid":
            hs = float(self.s_axis[1] - self.s_axis[0]) if len(self.s_axis) > 1 else 0.0
            hv = float(self.speeds[1] - self.speeds[0]) if len(self.speeds) > 1 else 0.0
            return float(self.mask(n).sum() * hs * hv)
        widths = np.array([self.region(n, j).measure for j in range(len(self.speeds))])
        return float(np.trapezoid(widths, self.speeds)) if len(self.speeds) > 1 else 0.0

    def speed_projection(self, n: int) -> np.ndarray:
        """Which speed slices hold some state of C_n."""
        self._n(n)
        return ~np.all(np.isnan(self.bounds[n - 1, :, :, 0]), axis=1)

    @property
    def converged_at(self) -> int | None:
        """The smallest m < n_max with C_m = C_{m+1} (on the slices, to 1e-9), else None."""
        for m in range(1, self.n_max):
            if all(self.region(m, j).hausdorff(self.region(m + 1, j)) <= 1e-9 for j in range(len(self.speeds))):
                return m
        return None

    def check(self, tol: float = 1e-7) -> list[str]:
        """Failed invariants as messages (empty: all hold): C_{n-1} ⊂ C_n on every slice, C_n on
        the stones, every interior point of the NLP intervals with a witness of its own, and (NLP
        engine with a cross-check) no state away from the boundaries that the grid engine reaches
        and the NLPs miss (see :func:`agreement`)."""
        out = []
        stones = self.terrain.intervals
        for j, v in enumerate(self.speeds):
            for n in range(1, self.n_max + 1):
                cur = self.region(n, j)
                if n > 1 and not self.region(n - 1, j).issubset(cur, tol=tol):
                    out.append(f"C_{n - 1} not inside C_{n} at v0 = {v:.4g}")
                if not cur.issubset(stones, tol=tol):
                    out.append(f"C_{n} leaves the stones at v0 = {v:.4g}: {cur}")
        gaps = self.log.get("interior_unverified") or []
        if gaps:
            n, v, seq, s0 = gaps[0]
            out.append(f"{len(gaps)} interior point(s) of the NLP intervals have no witness of their own (the stone "
                       f"sequence's feasible s0 set may not be an interval), e.g. C_{n} at v0 = {v:.4g}, s0 = {s0:.4g} "
                       f"(stones {seq})")
        if self.agreement is not None and self.agreement.get("grid_only", 0) > 0:
            a = self.agreement
            out.append(f"the grid engine reaches {a['grid_only']} states away from the boundaries that the NLP sets miss "
                       f"(of {a['agree'] + a['grid_only'] + a['nlp_only']} compared)")
        return out

    # -- output --------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """The plane-regions schema (``steps_needed``, ``controllable``, ``area``) plus the
        terrain, the goal, the solver failures and the checks."""
        return {
            "model": self.model.name, "terrain": {"text": str(self.terrain), "stones": [list(_finite_or_str(ab)) for ab in self.terrain.stones]},
            "goal_stone": self.goal_stone, "target": self.target.to_list(), "target_given": self.target_given,
            "engine": self.engine, "n_max": self.n_max, "state_names": ["s0", "v0"],
            "speeds": self.speeds.tolist(), "s_range": list(self.s_range), "s_axis": self.s_axis.tolist(),
            "steps_needed": self.steps_needed.tolist(),
            "controllable": {str(n): [self.region(n, j).to_list() for j in range(len(self.speeds))]
                             for n in range(1, self.n_max + 1)},
            "area": {str(n): self.area(n) for n in range(1, self.n_max + 1)},
            "converged_at": self.converged_at,
            "solver_failures": [list(f) for f in self.solver_failures],
            "agreement": self.agreement, "solver": {k: v for k, v in self.log.items()},
            "checks": self.check(),
        }

    def plot(self, ax: Any = None) -> Any:
        """The fewest steps to the goal over the (s, v) plane, the stones drawn along the s axis
        (gaps shaded, the goal stone marked); returns the Axes."""
        import matplotlib.pyplot as plt
        from matplotlib.colors import BoundaryNorm, ListedColormap

        from .plotting import axes_or_new
        ax = axes_or_new(ax, (6.0, 4.0))
        colours = ["0.8", "white"] + [plt.get_cmap("viridis", self.n_max)(k) for k in range(self.n_max)]
        cmap = ListedColormap(colours)
        norm = BoundaryNorm(np.arange(-1.5, self.n_max + 1.5), cmap.N)
        ax.pcolormesh(self.s_axis, self.speeds, self.steps_needed.T, cmap=cmap, norm=norm, shading="nearest")
        for n in range(1, self.n_max + 1):
            ax.plot([], [], "s", color=colours[n + 1], label=f"$C_{n}$" + (rf" \ $C_{{{n - 1}}}$" if n > 1 else ""))
        lo, hi = self.s_range
        edge = [lo] + [v for ab in self.terrain.stones for v in ab if lo < v < hi] + [hi]
        vmin = float(self.speeds[0]) - 0.5 * (float(self.speeds[1] - self.speeds[0]) if len(self.speeds) > 1 else 0.05)
        for a, b in zip(edge[:-1], edge[1:]):
            mid = 0.5 * (a + b)
            k = int(self.terrain.stone_of(mid))
            if k < 0:
                ax.axvspan(a, b, color="0.55", alpha=0.35, lw=0)
            else:
                ax.plot([a, b], [vmin, vmin], "-", color="tab:red" if k == self.goal_stone else "k", lw=5,
                        solid_capstyle="butt", clip_on=False)
        ax.plot([], [], "s", color="0.55", alpha=0.35, label="gap")
        ax.set_xlim(lo, hi)
        ax.set_xlabel(r"stance foot $s_0$")
        ax.set_ylabel(r"midstance speed $v_0$")
        tgt = "V_∞" if not self.target_given else ", ".join(f"{a:g}" if a == b else f"[{a:g}, {b:g}]"
                                                             for a, b in self.target.intervals)
        ax.set_title(f"{self.model.name}: reach stone {self.goal_stone} (speed in {tgt})", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        return ax


def _finite_or_str(ab: tuple[float, float]) -> tuple[Any, Any]:
    return tuple(v if math.isfinite(v) else ("inf" if v > 0 else "-inf") for v in ab)  # type: ignore[return-value]


def _pack(sets: Sequence[Sequence[IntervalSet]]) -> np.ndarray:
    """(n, slices) interval sets -> (n, slices, K, 2) NaN-padded."""
    K = max([1] + [len(s.intervals) for row in sets for s in row])
    out = np.full((len(sets), len(sets[0]) if sets else 0, K, 2), np.nan)
    for n, row in enumerate(sets):
        for j, s in enumerate(row):
            out[n, j, : len(s.intervals)] = s.intervals
    return out


def _steps_from_sets(sets: Sequence[Sequence[IntervalSet]], terrain: Terrain, s_axis: np.ndarray) -> np.ndarray:
    steps = np.zeros((len(s_axis), len(sets[0])), int)
    for n in range(len(sets), 0, -1):
        for j, s in enumerate(sets[n - 1]):
            steps[s.contains(s_axis, tol=1e-12), j] = n
    steps[~terrain.contains(s_axis, tol=1e-12), :] = -1
    return steps


# -- model helpers ---------------------------------------------------------------------------
def _encoding(model: StepModel) -> Literal["identity", "square"]:
    """The model's state encoding as a symbolic rule (identity, or v·|v| of the squared-velocity
    models), found by evaluating it."""
    probe = np.array([[0.3], [0.7]])
    e = np.asarray(model.encode_state(probe), float)
    if np.allclose(e, probe):
        return "identity"
    if np.allclose(e, probe**2):
        return "square"
    raise ParameterError(f"{model.name}: stepping stones need a state encoding that is the identity or v²", parameter='model')


def _check_model(model: Any) -> int:
    if not isinstance(model, StepModel) or len(model.state_names) != 1:
        raise ParameterError("stepping stones need a StepModel with a one-dimensional state (IP2D, LIP2D, ranger())", parameter='model')
    if "x" not in model.control_names:
        raise ParameterError(f"stepping stones need a step-length control 'x'; {model.name} has {model.control_names}", parameter='model')
    if model.control_box.lo[model.control_names.index("x")] < 0:
        raise ParameterError("stepping stones need forward steps (x >= 0)", parameter='model')
    return model.control_names.index("x")


# -- the NLP engine --------------------------------------------------------------------------
class _ChainNLP:
    """Extremise s0 over n chained flat steps from a fixed v0 (parameters: v0 and the sign of the
    objective); footholds and the goal speed set enter as constraint bounds."""

    def __init__(self, model: StepModel, n: int, domain: Domain, settings: NLPSettings) -> None:
        self.model, self.n, self.domain, self.settings = model, n, domain, settings
        nc, ne = len(model.control_names), len(model.event_names)
        self.nc, self.ne = nc, ne
        self.xi = model.control_names.index("x")
        self.block = nc + ne + 1     # controls, events, the speed after the step (not for the last)
        self.dim = 1 + n * self.block - 1
        w = ca.SX.sym("w", self.dim)
        p = ca.SX.sym("p", 2)       # v0, objective sign
        square = _encoding(model) == "square"
        enc = (lambda v: v * v) if square else (lambda v: v)
        g: list[Any] = []
        v = p[0]
        X: Any = 0
        for k in range(n):
            o = 1 + k * self.block
            u, e = w[o:o + nc], w[o + nc:o + nc + ne]
            eq = model.symbolic_parts(ca.vertcat(v, u, e))
            succ = (eq.successor if eq.successor is not None else eq.next_state)[0]
            g += list(eq.rows) + list(eq.residuals)
            if k < n - 1:
                v = w[o + nc + ne]
                g.append(succ - enc(v))
            else:
                g.append(succ)
            X = X + u[self.xi]
            g.append(w[0] + X)
        self.n_rows = len(model.rows) + ne
        self.solver = ca.nlpsol(f"stones_{model.name.replace('-', '_')}_{n}", "ipopt",
                                {"x": w, "p": p, "f": p[1] * w[0], "g": ca.vertcat(*g)},
                                ipopt_options(settings, settings.tol, settings.max_iter))
        self.enc = enc

    def bounds(self, seq: Sequence[int], terrain: Terrain, s_range: tuple[float, float],
               goal: tuple[float, float]) -> tuple[np.ndarray, ...]:
        d, n = self.domain, self.n
        a0, b0 = terrain.stones[seq[0]]
        lbx, ubx = [max(a0, s_range[0])], [min(b0, s_range[1])]
        lbg: list[float] = []
        ubg: list[float] = []
        e_lo, e_hi = (self.enc(goal[0]), self.enc(goal[1]))
        for k in range(n):
            lbx += list(d.control_lo) + list(d.event_lo)
            ubx += list(d.control_hi) + list(d.event_hi)
            if k < n - 1:
                lbx.append(d.state_lo)
                ubx.append(d.state_hi)
            lbg += [-np.inf] * len(self.model.rows) + [0.0] * self.ne
            ubg += [0.0] * (len(self.model.rows) + self.ne)
            lbg.append(0.0 if k < n - 1 else e_lo)
            ubg.append(0.0 if k < n - 1 else e_hi)
            a, b = terrain.stones[seq[k + 1]]
            lbg.append(a)
            ubg.append(b)
        return tuple(np.array(z, float) for z in (lbx, ubx, lbg, ubg))

    def solve(self, v0: float, sign: float, x0: np.ndarray, bnds: tuple[np.ndarray, ...]
              ) -> tuple[np.ndarray, SolverStatus]:
        lbx, ubx, lbg, ubg = bnds
        r = self.solver(x0=np.clip(x0, lbx, ubx), p=[v0, sign], lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        work.add("nlp_solves")
        st = self.solver.stats()
        return np.clip(np.array(r["x"]).ravel(), lbx, ubx), SolverStatus.from_solver(st["return_status"])

    def controls(self, w: np.ndarray) -> np.ndarray:
        """(n, nc) controls of a decision vector."""
        return np.array([w[1 + k * self.block: 1 + k * self.block + self.nc] for k in range(self.n)])


def _replay(model: StepModel, terrain: Terrain, seq: Sequence[int], v0: float, s0: float, controls: np.ndarray,
            goal: tuple[float, float], tol: float) -> bool:
    """The witness through the numeric model: every step feasible, every foothold on its stone,
    the last speed in the goal set (in the model's encoding), all within ``tol``."""
    if not _on(terrain, seq[0], s0, tol):
        return False
    xi = model.control_names.index("x")
    v, s = v0, s0
    for k, u in enumerate(controls):
        res = model.step([[v]], [u], tol=tol, timing=False)
        if not bool(res.ok[0]):
            return False
        s += float(u[xi])
        if not _on(terrain, seq[k + 1], s, tol):
            return False
        v = float(res.next_state[0, 0])
    e = float(model.encode_state(np.array([[v]]))[0, 0])
    lo, hi = (float(model.encode_state(np.array([[g]]))[0, 0]) for g in goal)
    return lo - tol <= e <= hi + tol


def _on(terrain: Terrain, k: int, s: float, tol: float) -> bool:
    a, b = terrain.stones[k]
    return a - tol <= s <= b + tol


def _sequences(terrain: Terrain, goal: int, n: int, reach: tuple[float, float],
               s_range: tuple[float, float]) -> list[tuple[int, ...]]:
    """Stone sequences (j_0, ..., j_n = goal) that steps of length in ``reach`` can follow from a
    start inside ``s_range`` (interval propagation of the footholds)."""
    out = []
    for head in itertools.product(range(goal + 1), repeat=n):
        seq = head + (goal,)
        if any(seq[k] > seq[k + 1] for k in range(n)):
            continue
        a, b = terrain.stones[seq[0]]
        lo, hi = max(a, s_range[0]), min(b, s_range[1])
        ok = lo <= hi
        for j in seq[1:]:
            if not ok:
                break
            a, b = terrain.stones[j]
            lo, hi = max(lo + reach[0], a), min(hi + reach[1], b)
            ok = lo <= hi
        if ok:
            out.append(seq)
    return out


def _rollouts(model: StepModel, domain: Domain, v0: float, n: int, rng: np.random.Generator,
              count: int = ROLLOUTS, tries: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random feasible n-step roll-outs from v0: controls (R, n, nc), speeds after each step (R, n)
    and the alive mask (R,)."""
    nc = len(model.control_names)
    lo, hi = domain.control_lo, domain.seed_hi
    U = np.zeros((count, n, nc))
    V = np.full((count, n), np.nan)
    v = np.full(count, v0)
    alive = np.ones(count, bool)
    for k in range(n):
        cand = lo + (hi - lo) * rng.random((count, tries, nc))
        res = model.step(np.broadcast_to(v[:, None, None], (count, tries, 1)), cand, timing=False)
        ok = res.ok & alive[:, None]
        pick = np.argmax(ok, axis=1)
        alive &= ok.any(axis=1)
        U[:, k] = cand[np.arange(count), pick]
        v = np.where(alive, res.next_state[np.arange(count), pick, 0], v0)
        V[:, k] = v
    return U, V, alive


def _seeds(nlp: _ChainNLP, seq: Sequence[int], terrain: Terrain, s_range: tuple[float, float],
           goal: tuple[float, float], roll: tuple[np.ndarray, np.ndarray, np.ndarray], keep: int = 2) -> list[np.ndarray]:
    """The roll-outs nearest to feasible for ``seq`` (foothold violation + goal distance in the
    encoding) as decision vectors."""
    U, V, alive = roll
    if not alive.any():
        return []
    U, V = U[alive], V[alive]
    X = np.cumsum(U[:, :, nlp.xi], axis=1)
    a0, b0 = terrain.stones[seq[0]]
    L = np.full(len(U), max(a0, s_range[0]))
    H = np.full(len(U), min(b0, s_range[1]))
    for k, j in enumerate(seq[1:]):
        a, b = terrain.stones[j]
        L, H = np.maximum(L, a - X[:, k]), np.minimum(H, b - X[:, k])
    viol = np.maximum(L - H, 0)
    e = nlp.enc(V[:, -1])
    dist = np.maximum(nlp.enc(goal[0]) - e, 0) + np.maximum(e - nlp.enc(goal[1]), 0)
    order = np.argsort(viol + dist, kind="stable")[:keep]
    out = []
    for r in order:
        lo, hi = L[r], H[r]
        s0 = 0.5 * (lo + hi) if np.isfinite(lo + hi) else (lo if np.isfinite(lo) else hi)
        w = [s0]
        for k in range(nlp.n):
            w += list(U[r, k]) + [0.0] * nlp.ne
            if k < nlp.n - 1:
                w.append(V[r, k])
        out.append(np.array(w, float))
    return out


INTERIOR = (0.25, 0.5, 0.75)
"""Where inside each per-sequence interval [min s0, max s0] a witness is sought (see
:func:`_interior_witness`)."""
PIN = 1e-7
"""Half-width of the box that pins s0 at an interior point (a box, not lbx = ubx: IPOPT's
treatment of fixed variables can misreport a feasible problem as infeasible)."""


def _interior(lo: float, hi: float) -> list[float]:
    """The interior points of [lo, hi] that get a witness of their own (none for a point)."""
    return [lo + q * (hi - lo) for q in INTERIOR] if hi - lo > 4 * PIN else []


def _interior_witness(nlp: _ChainNLP, model: StepModel, terrain: Terrain, seq: Sequence[int], v0: float, s0: float,
                      bnds: tuple[np.ndarray, ...], goal: tuple[float, float], starts: list[np.ndarray],
                      settings: NLPSettings, log: dict[str, Any]) -> bool:
    """Whether the state (s0, v0) inside a sequence's interval has a replayed witness of its own:
    the interval between the extremes is the sequence's feasible set only where that set is
    connected, so the union is trusted only where its interior points check out."""
    lbx, ubx, lbg, ubg = bnds
    lbx, ubx = lbx.copy(), ubx.copy()
    lbx[0], ubx[0] = max(lbx[0], s0 - PIN), min(ubx[0], s0 + PIN)
    for x0 in starts:
        guess = x0.copy()
        guess[0] = s0
        w, status = nlp.solve(v0, 1.0, guess, (lbx, ubx, lbg, ubg))
        log["nlp_solves"] += 1
        if status.ok and _replay(model, terrain, seq, v0, float(w[0]), nlp.controls(w), goal, settings.verify_tol):
            return True
    return False


@functools.lru_cache(maxsize=16)
def _chain(model: StepModel, n: int, domain_key: tuple[float, ...], settings: NLPSettings) -> _ChainNLP:
    domain = make_domain(model, 3, domain_key[0] if domain_key else None)
    return _ChainNLP(model, n, domain, settings)


def _nlp_engine(model: StepModel, terrain: Terrain, goal_stone: int, target: IntervalSet, n_max: int,
                speeds: np.ndarray, s_range: tuple[float, float], state_max: float | None, settings: NLPSettings,
                progress: Callable[[str], None] | None
                ) -> tuple[list[list[IntervalSet]], list[tuple[int, float, str, str, str]], dict[str, Any]]:
    domain = make_domain(model, 3, state_max)
    xi = model.control_names.index("x")
    reach = (float(domain.control_lo[xi]), float(domain.control_hi[xi]))
    rng = np.random.default_rng(0)
    goal_stone_set = IntervalSet([terrain.stones[goal_stone]]).intersection(IntervalSet([s_range]))
    sets: list[list[IntervalSet]] = [[IntervalSet.empty() for _ in speeds] for _ in range(n_max)]
    failures: list[tuple[int, float, str, str, str]] = []
    log: dict[str, Any] = {"nlp_solves": 0, "verified": 0, "infeasible_sequences": 0, "sequences": 0,
                           "seconds": 0.0, "statuses": {}, "interior_checked": 0, "interior_unverified": []}
    seqs = {n: _sequences(terrain, goal_stone, n, reach, s_range) for n in range(1, n_max + 1)}
    total = sum(len(v) for v in seqs.values()) * max(1, len(target.intervals))
    if total > MAX_SEQUENCES:
        raise ParameterError(f"the terrain and n_max give {total} stone sequences per slice (at most {MAX_SEQUENCES}): "
                             "lower n_max or use engine='grid'",
                             parameter='terrain')
    t0 = time.perf_counter()
    warm: dict[tuple[Any, ...], np.ndarray] = {}
    for n in range(1, n_max + 1):
        nlp = _chain(model, n, (state_max,) if state_max is not None else (), settings)
        for j, v0 in enumerate(speeds):
            roll = _rollouts(model, domain, float(v0), n, rng)
            strict = IntervalSet.empty()
            for seq in seqs[n]:
                for g in target.intervals:
                    goal = (float(g[0]), float(g[1]))
                    bnds = nlp.bounds(seq, terrain, s_range, goal)
                    log["sequences"] += 1
                    found: dict[str, float] = {}
                    witness: dict[str, np.ndarray] = {}
                    statuses: dict[str, SolverStatus] = {}
                    seeds = _seeds(nlp, seq, terrain, s_range, goal, roll)
                    max_here: np.ndarray | None = None
                    for bound, sign in (("max", -1.0), ("min", 1.0)):
                        key = (n, seq, goal, bound)
                        starts = ([warm[key]] if key in warm else []) + \
                            ([max_here] if max_here is not None else []) + seeds
                        best: np.ndarray | None = None
                        last = SolverStatus.NOT_RUN
                        for k, x0 in enumerate(starts):
                            w, status = nlp.solve(float(v0), sign, x0, bnds)
                            log["nlp_solves"] += 1
                            log["statuses"][status.value] = log["statuses"].get(status.value, 0) + 1
                            last = status
                            if status.ok and _replay(model, terrain, seq, float(v0), float(w[0]), nlp.controls(w), goal,
                                                     settings.verify_tol):
                                log["verified"] += 1
                                if best is None or sign * w[0] < sign * best[0]:
                                    best = w
                                if k == 0 and key in warm:
                                    break   # the continuation from the neighbouring slice holds
                        statuses[bound] = last
                        if best is not None:
                            found[bound] = float(best[0])
                            witness[bound] = best
                            warm[key] = best
                            if bound == "max":
                                max_here = best
                        else:
                            warm.pop(key, None)
                            if last is not SolverStatus.INFEASIBLE and starts:
                                failures.append((n, float(v0), "-".join(map(str, seq)), bound, last.value))
                    if found:
                        lo = found.get("min", found.get("max"))
                        hi = found.get("max", found.get("min"))
                        assert lo is not None and hi is not None
                        lo, hi = min(lo, hi), max(lo, hi)
                        for s0 in _interior(lo, hi):
                            log["interior_checked"] += 1
                            ok = _interior_witness(nlp, model, terrain, seq, float(v0), s0, bnds, goal,
                                                   list(witness.values()), settings, log)
                            if not ok:
                                log["interior_unverified"].append([n, float(v0), "-".join(map(str, seq)), s0])
                        strict = strict.union(IntervalSet([[lo, hi]]))
                    else:
                        log["infeasible_sequences"] += 1
            prev = sets[n - 2][j] if n > 1 else (goal_stone_set if bool(target.contains(v0)) else IntervalSet.empty())
            sets[n - 1][j] = prev.union(strict)
        if progress:
            progress(f"C_{n} done ({len(seqs[n])} stone sequences)")
    log["seconds"] = round(time.perf_counter() - t0, 3)
    log["failures"] = len(failures)
    return sets, failures, log


# -- the grid engine -------------------------------------------------------------------------
def _grid_engine(model: StepModel, terrain: Terrain, goal_stone: int, target: IntervalSet, n_max: int,
                 s_range: tuple[float, float], state_max: float | None, grid: GridSettings
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """steps_needed on the (s, v) grid: (s_axis, v_axis, steps, log)."""
    t0 = time.perf_counter()
    xi = model.control_names.index("x")
    domain = make_domain(model, 3, state_max)
    caps = tuple(float(h) for h in domain.seed_hi)
    settings = dataclasses.replace(grid, state_max=grid.state_max if grid.state_max is not None else
                                   (state_max if state_max is not None else domain.state_hi), control_max=caps)
    table = TransitionTable.build(model, settings)
    xs = table.control_axes[xi]
    if len(xs) < 2 or not xs[-1] > xs[0]:
        raise ParameterError("the grid's step-length axis needs at least two distinct nodes", parameter='settings')
    h = float(xs[1] - xs[0]) if xs[0] == 0 else float(xs[-1] / max(1, round(xs[-1] / (xs[1] - xs[0]))))
    shifts = np.rint(xs / h).astype(int)
    vaxis = table.state_axes[0]
    nv = len(vaxis)
    ends = terrain.finite_ends
    inner_hi = max(s_range[1], (max(ends) + h) if ends else s_range[1])
    n_s = int(math.floor((inner_hi - s_range[0]) / h + 1e-9)) + 1
    if n_s * len(xs) * nv > 60_000_000:
        raise ParameterError(f"the stepping-stone grid would hold {n_s} x {len(xs)} x {nv} nodes; "
                             "choose fewer step-length or speed points or a shorter s range",
                             parameter='settings')
    s_all = s_range[0] + h * np.arange(n_s)
    # succ: (v, x, rest...) -> reach[j, k, k'] = some other control takes v_k to v_k' with x_j
    succ = np.moveaxis(table.successor, 1 + xi, 1).reshape(nv, len(xs), -1)
    reach = np.zeros((len(xs), nv, nv), np.float32)
    rows = np.broadcast_to(np.arange(nv)[:, None], succ[:, 0, :].shape)
    for j in range(len(xs)):
        idx = succ[:, j, :]
        ok = idx >= 0
        reach[j, rows[ok], idx[ok]] = 1.0
    on = terrain.contains(s_all, tol=1e-9 * max(1.0, h))
    v_ok = np.asarray(model.state_box.contains(vaxis[:, None]), bool)
    V0 = on[:, None] & v_ok[None, :]
    goal = (terrain.stone_of(s_all, tol=1e-9 * max(1.0, h)) == goal_stone)[:, None] & target_mask(vaxis, target)[None, :]
    cur = goal & V0
    steps = np.where(V0, 0, -1)
    dest = np.minimum(np.arange(n_s)[:, None] + shifts[None, :], n_s - 1)     # (s, x): foot after the step
    for n in range(1, n_max + 1):
        shifted = cur.astype(np.float32)[dest]                                 # (s, x, v')
        new = np.tensordot(shifted, reach, axes=([1, 2], [0, 2])) > 0           # (s, v)
        nxt = goal | (new & V0)
        steps[(steps == 0) & nxt] = n
        cur = nxt
    keep = s_all <= s_range[1] + 1e-9 * max(1.0, h)
    log = {"engine": "grid", "transitions": table.n_transitions, "s_spacing": h,
           "seconds": round(time.perf_counter() - t0, 3)}
    return s_all[keep], vaxis, steps[keep], log


def agreement(nlp: SteppingStones, grid: SteppingStones, n: int, margin: float | None = None) -> dict[str, int]:
    """Compare C_n of the NLP engine with the grid engine's at the grid node nearest each (s
    sample, speed slice) of the NLP result, skipping states near a boundary: within ``margin`` in s
    (default three grid s spacings) of an NLP boundary or of a stone's end, on a slice whose
    neighbour slices differ there, or where the grid's membership changes within three speed
    nodes.

    Parameters
    ----------
    nlp, grid : SteppingStones
        Results of the two engines for the same model, terrain and goal.
    n : int
        The set C_n compared.
    margin : float, optional
        Distance in s from a boundary within which states are skipped.

    Returns
    -------
    dict
        Counts ``agree``, ``grid_only`` (grid states the NLPs miss: a failure of the NLP engine),
        ``nlp_only`` (NLP states the grid misses: the grid's snapping of successors to speed
        nodes under-resolves thin control bands, as for a point target) and ``near_boundary``.
    """
    hs = float(grid.s_axis[1] - grid.s_axis[0]) if len(grid.s_axis) > 1 else 0.0
    m = 3 * hs if margin is None else margin
    member = grid.mask(n)
    agree = grid_only = nlp_only = near = 0
    regions = nlp.regions(n)
    for j, v in enumerate(nlp.speeds):
        k = int(np.argmin(np.abs(grid.speeds - v)))
        neighbours = [regions[i] for i in (j - 1, j + 1) if 0 <= i < len(regions)]
        for s in nlp.s_axis:
            if not bool(nlp.terrain.contains(s)):
                continue
            inside = bool(regions[j].contains(s))
            i = int(np.argmin(np.abs(grid.s_axis - s)))
            if abs(grid.s_axis[i] - s) > hs:
                continue
            if (any(bool(regions[j].contains(s + d)) != inside for d in (-m, m))
                    or any(bool(r.contains(s)) != inside for r in neighbours)
                    or not all(bool(nlp.terrain.contains(s + d)) for d in (-m, m))
                    or len({bool(member[i, q]) for q in range(max(0, k - 3), min(len(grid.speeds), k + 4))}) > 1):
                near += 1
            elif inside == bool(member[i, k]):
                agree += 1
            elif inside:
                nlp_only += 1
            else:
                grid_only += 1
    return {"agree": agree, "grid_only": grid_only, "nlp_only": nlp_only, "near_boundary": near}


# -- the public function ---------------------------------------------------------------------
def _flat_viable(model: StepModel, state_max: float | None) -> IntervalSet:
    from .api import viable
    from .probe import ProbeSettings
    seq = viable(model, n_max="auto", resolution=41, state_max=state_max, probe=ProbeSettings(enabled=False))
    return seq.infinity   # ConvergenceError where V_∞ is not reached


def stepping_stones(model: StepModel, terrain: Terrain | str, goal_stone: int | None = None, target: Any = None, *,
                    n_max: int = 3, speeds: Any = None, engine: Literal["nlp", "grid"] = "nlp",
                    s_range: tuple[float, float] | None = None, state_max: float | None = None,
                    s_points: int = 201, grid: GridSettings | None = None, cross_check: bool = True,
                    nlp: NLPSettings | None = None, progress: Callable[[str], None] | None = None) -> SteppingStones:
    """The n-step controllable regions C_1..C_n_max of a stepping-stone goal in the (s, v) plane
    (thesis Sec. 2.5.1 iii, 2.5.2 iv): the stance-foot position s and the midstance speed v from
    which the model reaches ``goal_stone`` (with its speed in ``target``) within n steps, every
    foothold on a stone.

    Parameters
    ----------
    model : StepModel
        A 2D model with a step-length control ``x`` (:class:`IP2D`, :class:`LIP2D`, ``ranger()``).
    terrain : Terrain or str
        The stones, e.g. ``"0:0.6,0.9:1.4,1.8:inf"``; numbered from 0.
    goal_stone : int, optional
        The stone to reach (default: the last one, i.e. cross the terrain).
    target : float, (lo, hi) or IntervalSet, optional
        The speed set at the goal midstance; default the flat model's V_∞ (computed by
        :func:`gaitsynth.viable`), from which it can walk on.
    n_max : int
        The largest number of steps.
    speeds : array_like, optional
        The speed slices (NLP engine; default 21 cell centres of the speed range).
    engine : {"nlp", "grid"}
        Boundary NLPs per slice and stone sequence (witnesses replayed), or the brute-force grid.
    s_range : (float, float), optional
        The s range computed and shown (default: the terrain's finite ends, a little beyond).
    state_max : float, optional
        End of the speed range for models with an unbounded one (the LIP; default 2).
    s_points : int
        Samples of s for ``steps_needed`` of the NLP engine.
    grid : GridSettings, optional
        Speed nodes and control nodes of the grid engine (and of the NLP engine's cross-check);
        the step-length nodes set the s spacing.  Default 101 speeds, 101 step lengths and 41 nodes of
        the other control.

    cross_check : bool
        With the NLP engine, also run the grid engine and compare (``agreement``; a
        disagreement fails :meth:`SteppingStones.check`).
    nlp : NLPSettings, optional
        IPOPT tolerance, iteration cap and the replay tolerance.
    progress : callable, optional
        Called with a line per finished n.

    Returns
    -------
    SteppingStones
        ``steps_needed``, ``region(n, j)``, ``area(n)``, ``to_json()``, ``plot()``, ``check()``;
        a failed invariant is also reported as a ``RuntimeWarning``.

    Raises
    ------
    ParameterError
        For a model without a forward step-length control, a bad terrain, goal stone, target,
        n_max, speeds or s range.
    """
    import warnings
    _check_model(model)
    terr = terrain if isinstance(terrain, Terrain) else Terrain.parse(terrain)
    if goal_stone is None:
        goal_stone = terr.n_stones - 1
    goal_stone = check_int("goal_stone", goal_stone, 0, terr.n_stones - 1,
                           note=f" (the terrain has {terr.n_stones} stones, numbered from 0)")
    n_max = check_int("n_max", n_max, 1, 12)
    if engine not in ("nlp", "grid"):
        raise ParameterError(f"engine must be 'nlp' or 'grid', got {engine!r}", parameter='engine', allowed="'nlp' or 'grid'")
    s_points = check_int("s_points", s_points, 3, 100_001)
    domain = make_domain(model, 3, state_max)
    xi = model.control_names.index("x")
    if s_range is None:
        rng = terr.default_range(float(domain.control_hi[xi]))
    else:
        try:
            rng = (float(s_range[0]), float(s_range[1]))
        except (TypeError, ValueError, IndexError):
            raise ParameterError(f"s_range must be a pair (lo, hi), got {s_range!r}", parameter='s_range', allowed='a pair (lo, hi)') from None
        if not (all(math.isfinite(v) and abs(v) <= MAX_STATE_RANGE for v in rng) and rng[0] < rng[1]):
            raise ParameterError(f"s_range must be finite with lo < hi, got {s_range!r}", parameter='s_range', allowed='finite with lo < hi')
    from .api import as_target
    from .sequences import check_target
    given = target is not None
    tgt = as_target(target) if given else _flat_viable(model, state_max)
    if tgt.is_empty:
        raise ParameterError(f"{model.name} has no viable speed (V_∞ = ∅): no goal speed to walk on from", parameter='model')
    check_target(model, domain, tgt)
    gs_ = grid or GridSettings(state_points=101, control_points=tuple(101 if c == "x" else 41 for c in model.control_names))
    if engine == "grid":
        s_axis, vaxis, steps, log = _grid_engine(model, terr, goal_stone, tgt, n_max, rng, state_max, gs_)
        sets = [[IntervalSet.from_mask(s_axis, (steps[:, j] >= 1) & (steps[:, j] <= n)) for j in range(len(vaxis))]
                for n in range(1, n_max + 1)]
        res = SteppingStones(model, terr, goal_stone, tgt, given, "grid", n_max, vaxis, rng, s_axis, steps,
                             _pack(sets), (), log, None)
    else:
        lo, hi = domain.state_lo, domain.state_hi
        K = 21
        vs = lo + (hi - lo) * (np.arange(K) + 0.5) / K if speeds is None else np.asarray(speeds, float)
        if vs.ndim != 1 or len(vs) < 1 or not np.isfinite(vs).all() or np.any(np.diff(vs) <= 0) \
                or vs[0] < lo or vs[-1] > hi or len(vs) > 10_001:
            raise ParameterError(f"speeds must be increasing finite speeds in [{lo:g}, {hi:g}] (at most 10001)",
                                 parameter='speeds', allowed=f'increasing finite speeds in [{lo:g}, {hi:g}] (at most 10001)')
        settings = nlp or NLPSettings()
        sets, failures, log = _nlp_engine(model, terr, goal_stone, tgt, n_max, vs, rng, state_max,
                                          settings, progress)
        s_axis = np.linspace(rng[0], rng[1], int(s_points))
        steps = _steps_from_sets(sets, terr, s_axis)
        res = SteppingStones(model, terr, goal_stone, tgt, given, "nlp", n_max, vs, rng, s_axis, steps,
                             _pack(sets), tuple(failures), log, None)
        if cross_check:
            g_axis, g_v, g_steps, g_log = _grid_engine(model, terr, goal_stone, tgt, n_max, rng, state_max, gs_)
            g_sets = [[IntervalSet.from_mask(g_axis, (g_steps[:, j] >= 1) & (g_steps[:, j] <= n))
                       for j in range(len(g_v))] for n in range(1, n_max + 1)]
            g = SteppingStones(model, terr, goal_stone, tgt, given, "grid", n_max, g_v, rng, g_axis, g_steps,
                               _pack(g_sets), (), g_log, None)
            counts = {"agree": 0, "grid_only": 0, "nlp_only": 0, "near_boundary": 0}
            for n in range(1, n_max + 1):
                for k, v in agreement(res, g, n).items():
                    counts[k] += v
            res = dataclasses.replace(res, agreement=counts)
    for message in res.check():
        warnings.warn(f"stepping-stone invariant failed: {message}", RuntimeWarning, stacklevel=2)
    return res
