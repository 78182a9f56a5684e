"""A region computation checks itself: a coarse run of the brute-force grid engine next to the
boundary NLPs.

The NLP engine's own points are proven: every band end it keeps has a witness step that is
replayed through the model (:func:`~gaitsynth.regions.nlp.verify_points`).  What a replay cannot
see is a state the NLPs *missed*: a piece dropped after a failed solve, a branch no start found.
The grid engine finds those independently: every grid transition is a real step of the model, so
a grid state in X_n lies within snapping distance of the true X_n.  The probe finds the grid states
that lie farther than ``slack`` node spacings outside the NLP's X_n, in runs of at least two
adjacent nodes (grid states snap each successor to the nearest node, so its sets are accurate to
about a node spacing at the boundary, and a lone node is within its resolution — the IP's upright
equilibrium v0 = 0, whose step takes forever, is one; grid sets may also miss thin pieces, which
is why only this direction is checked).

Before it alarms, it refines: for up to ``refine_states`` of those states it searches the
controls finely (a grid and nested zooms) for a step, evaluated exactly by the model, that lands
in the NLP's own X_{n-1}.  Where one exists the state truly belongs to X_n: "the NLPs missed
states" (a message, with the replayed witness).  Where none does, the grid's snapping made the
state look reachable (on a flat map the snapping errors compound over the steps): "the grid is
too coarse here", a note in the log, and the NLP's set stands.

Used by :class:`~gaitsynth.regions.sequences.RegionEngine` on every nominal sequence; the result
goes into the sequence's ``log["probe"]`` and its messages into
:meth:`~gaitsynth.regions.sequences.RegionSequence.check`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from ..errors import ParameterError
from .grid import GridSettings, TransitionTable, grid_sequence
from .one_step import DEFAULT_CAPS
from .sets import IntervalSet

__all__ = ["ProbeSettings", "grid_probe", "distance_outside"]

LANDING_TOL = 1e-7
"""How close (relative) a replayed successor must come to the NLP's X_{n-1} to witness a state."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class ProbeSettings:
    """Nodes of the probe's grid (states, per control axis), the slack in node spacings beyond
    which a grid state outside the NLP's set is a disagreement, and whether to probe at all."""

    state_points: int = 201
    control_points: int = 41
    slack: float = 3.0
    enabled: bool = True
    refine_states: int = 12
    """Far grid states (evenly spread) whose controls are searched finely before an alarm."""

    def __post_init__(self) -> None:
        if self.state_points < 3 or self.control_points < 2:
            raise ParameterError("probe state_points must be >= 3 and control_points >= 2", parameter='probe', allowed='>= 3 and control_points >= 2')
        if not (isinstance(self.refine_states, int) and self.refine_states >= 1):
            raise ParameterError(f"probe refine_states must be an integer >= 1, got {self.refine_states!r}",
                                 parameter='probe', allowed='an integer >= 1')
        if not (math.isfinite(self.slack) and self.slack > 0):
            raise ParameterError(f"probe slack must be a finite number > 0, got {self.slack!r}", parameter='probe', allowed='a finite number > 0')


def distance_outside(points: np.ndarray, region: IntervalSet) -> np.ndarray:
    """Distance of each point to ``region`` (0 inside; inf when the region is empty)."""
    x = np.asarray(points, float)
    if region.is_empty:
        return np.full(x.shape, np.inf)
    lo, hi = region.intervals[:, 0], region.intervals[:, 1]
    d = np.maximum(np.maximum(lo[None, :] - x[:, None], x[:, None] - hi[None, :]), 0.0)
    return d.min(axis=1)


def _runs_of_two(mask: np.ndarray) -> np.ndarray:
    """``mask`` without its isolated True entries: a disagreement must span at least one node
    spacing (two adjacent nodes) to be beyond the probe's resolution."""
    m = np.asarray(mask, bool)
    left = np.r_[False, m[:-1]]
    right = np.r_[m[1:], False]
    return m & (left | right)


def grid_probe(seq: Any, settings: ProbeSettings | None = None) -> dict[str, Any]:
    """Compare a nominal sequence of the NLP engine with a coarse grid-engine run of the same model.

    Parameters
    ----------
    seq : RegionSequence
        A controllable, viable or strict sequence (its ``model``, ``target`` and ``domain``).
    settings : ProbeSettings, optional
        The probe's grid and slack.

    Returns
    -------
    dict
        ``{"state_points", "control_points", "spacing", "slack", "compared", "outside",
        "worst_distance", "seconds", "messages"}``: ``outside[n]`` counts the grid states of X_n
        farther than ``slack`` spacings from the NLP's X_n (in runs of two or more);
        ``worst_distance`` is the largest distance of any grid state of any X_n (lone ones
        included); ``messages`` is empty when they agree.
    """
    s = settings or ProbeSettings()
    model, dom = seq.model, seq.domain
    t0 = time.perf_counter()
    caps = tuple(float(h) if math.isfinite(h) else DEFAULT_CAPS.get(name, 2.0)
                 for h, name in zip(dom.control_hi, model.control_names))
    table = TransitionTable.build(model, GridSettings(state_points=s.state_points, control_points=s.control_points,
                                                      state_max=dom.state_hi, control_max=caps))
    target = None if seq.kind == "viable" else seq.target
    g = grid_sequence(table, seq.kind, target, n_max=max(1, seq.n))
    axis = table.state_axes[0]
    h = float(axis[1] - axis[0])
    outside: dict[str, int] = {}
    worst = 0.0
    messages = []
    letter = {"controllable": "C", "viable": "V", "strict": "Ĉ"}[seq.kind]
    refined: dict[str, int] = {}
    coarse: dict[str, int] = {}
    notes = []
    lo_u = np.asarray(dom.control_lo, float)
    hi_u = np.minimum(np.asarray(caps, float), np.where(np.isfinite(dom.control_hi), dom.control_hi, np.inf))
    for n in range(1, min(len(g.sets), len(seq.sets))):
        d = np.where(g.sets[n], distance_outside(axis, seq.sets[n]), 0.0)
        far = _runs_of_two(d > s.slack * h)
        worst = max(worst, float(np.max(np.where(np.isfinite(d), d, axis[-1] - axis[0]))))
        if not far.any():
            outside[str(n)] = 0
            continue
        # refine before alarming: search the controls of each far state finely, the step evaluated
        # exactly (no snapping), for a landing in the NLP's own X_{n-1}
        picked = _spread(np.flatnonzero(far), s.refine_states)
        found = [_witness(model, float(axis[i]), seq.sets[n - 1], lo_u, hi_u) for i in picked]
        refined[str(n)] = len(picked)
        hits = [(float(axis[i]), w) for i, w in zip(picked, found) if w is not None]
        bad = axis[far]
        prev = f"{letter}_{n - 1}" if n > 1 or seq.kind == "viable" else "the target"
        if hits:
            outside[str(n)] = int(far.sum())
            x, (u, y) = hits[0]
            controls = ", ".join(f"{c} = {v:.9g}" for c, v in zip(model.control_names, u))
            messages.append(f"grid probe: {int(far.sum())} grid state(s) of {letter}_{n} lie outside the NLP's "
                            f"{letter}_{n} = {seq.sets[n]} by more than {s.slack:g} node spacings ({s.slack * h:.3g}), "
                            f"from {bad.min():.6g} to {bad.max():.6g}; replayed exactly, {len(hits)} of the {len(picked)} "
                            f"refined have a step into {prev} = {seq.sets[n - 1]} (from {x:.9g} with {controls} to "
                            f"{y:.9g}): the NLPs missed states")
        else:
            outside[str(n)] = 0
            coarse[str(n)] = int(far.sum())
            notes.append(f"grid probe: {int(far.sum())} grid state(s) of {letter}_{n} from {bad.min():.6g} to "
                         f"{bad.max():.6g} lie outside the NLP's {letter}_{n}, but none of the {len(picked)} refined has a "
                         f"step into {prev} = {seq.sets[n - 1]} when the step is evaluated exactly: the grid is too "
                         "coarse here (its snapping to nodes compounds over the steps), the NLP's set stands")
    return {"state_points": s.state_points, "control_points": s.control_points, "spacing": h, "slack": s.slack,
            "compared": len(outside), "outside": outside, "worst_distance": worst, "refined": refined,
            "coarse": coarse, "seconds": round(time.perf_counter() - t0, 4), "messages": messages, "notes": notes}


def _spread(idx: np.ndarray, k: int) -> np.ndarray:
    """At most ``k`` of the indices, evenly spread, both ends included."""
    if len(idx) <= k:
        return idx
    return idx[np.unique(np.round(np.linspace(0, len(idx) - 1, k)).astype(int))]


def _witness(model: Any, x: float, landing: IntervalSet, lo: np.ndarray, hi: np.ndarray, *,
             points: int = 41, keep: int = 4, levels: int = 10) -> tuple[np.ndarray, float] | None:
    """A control with which the step from state ``x`` succeeds and lands in ``landing`` (within
    :data:`LANDING_TOL`), found by a control grid of ``points`` per axis and ``levels`` nested
    zooms (factor 8) around the ``keep`` best; ``(control, successor)`` or ``None``."""
    nc = len(lo)
    if nc == 0 or landing.is_empty:
        return None

    def score(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        res = model.step(np.full((len(u), 1), x), u)
        y = res.next_state[:, 0]
        dist = np.where(res.ok, distance_outside(np.nan_to_num(y, nan=0.0), landing), np.inf)
        return dist, y

    axes = [np.linspace(a, b, points) for a, b in zip(lo, hi)]
    u = np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=-1)
    width = (hi - lo) / (points - 1)
    for _ in range(levels + 1):
        dist, y = score(u)
        best = int(np.argmin(dist))
        if dist[best] <= LANDING_TOL * (1 + abs(y[best])):
            return u[best], float(y[best])
        order = np.argsort(dist)[:keep]
        centres = u[order[np.isfinite(dist[order])]]
        if not len(centres):
            return None
        offs = np.stack([m.ravel() for m in np.meshgrid(*[np.linspace(-w, w, points) for w in width], indexing="ij")], -1)
        u = np.clip((centres[:, None, :] + offs[None]).reshape(-1, nc), lo, hi)
        width = width / 8
    return None
