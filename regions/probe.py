"""A region computation checks itself: a coarse run of the brute-force grid engine next to the
boundary NLPs.

The NLP engine's own points are proven: every band end it keeps has a witness step that is
replayed through the model (:func:`~gaitsynth.regions.nlp.verify_points`).  What a replay cannot
see is a state the NLPs *missed*: a piece dropped after a failed solve, a branch no start found.
The grid engine finds those independently: every grid transition is a real step of the model, so
a grid state in X_n lies within snapping distance of the true X_n.  The probe flags the grid states
that lie farther than ``slack`` node spacings outside the NLP's X_n, in runs of at least two
adjacent nodes (grid states snap each successor to the nearest node, so its sets are accurate to
about a node spacing at the boundary, and a lone node is within its resolution — the IP's upright
equilibrium v0 = 0, whose step takes forever, is one; grid sets may also miss thin pieces, which
is why only this direction is checked).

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

from ..errors import GaitsynthError
from .grid import GridSettings, TransitionTable, grid_sequence
from .one_step import DEFAULT_CAPS
from .sets import IntervalSet

__all__ = ["ProbeSettings", "grid_probe", "distance_outside"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class ProbeSettings:
    """Nodes of the probe's grid (states, per control axis), the slack in node spacings beyond
    which a grid state outside the NLP's set is a disagreement, and whether to probe at all."""

    state_points: int = 201
    control_points: int = 41
    slack: float = 3.0
    enabled: bool = True

    def __post_init__(self) -> None:
        if self.state_points < 3 or self.control_points < 2:
            raise GaitsynthError("probe state_points must be >= 3 and control_points >= 2")
        if not (math.isfinite(self.slack) and self.slack > 0):
            raise GaitsynthError(f"probe slack must be a finite number > 0, got {self.slack!r}")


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
    for n in range(1, min(len(g.sets), len(seq.sets))):
        d = np.where(g.sets[n], distance_outside(axis, seq.sets[n]), 0.0)
        far = _runs_of_two(d > s.slack * h)
        outside[str(n)] = int(far.sum())
        worst = max(worst, float(np.max(np.where(np.isfinite(d), d, axis[-1] - axis[0]))))
        if far.any():
            bad = axis[far]
            messages.append(f"grid probe: {int(far.sum())} grid state(s) of {letter}_{n} lie outside the NLP's "
                            f"{letter}_{n} = {seq.sets[n]} by more than {s.slack:g} node spacings "
                            f"({s.slack * h:.3g}), from {bad.min():.6g} to {bad.max():.6g}: the NLPs missed states")
    return {"state_points": s.state_points, "control_points": s.control_points, "spacing": h, "slack": s.slack,
            "compared": len(outside), "outside": outside, "worst_distance": worst,
            "seconds": round(time.perf_counter() - t0, 4), "messages": messages}
