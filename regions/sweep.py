"""Band ends at fixed states by a sweep of one control, for models with an interval control.

For a model with one state, two controls (u, q) and no events whose feasible q at a fixed state
and u form one interval [q_lo(u), q_hi(u)] in closed form (``StepModel.interval_control``:
the IP's push-off, the LIP's step time), the four band ends of Ĉ̄(T) at a state v (eq. 2.11, one target interval
[a, b]) are one-dimensional problems in u:

* the u band: min and max of u over the feasible set {u : q_lo(u) <= q_hi(u)};
* the q band: min of q_lo(u) and max of q_hi(u) over the same set.

Each is searched on a grid of u (the global part: every branch the grid resolves), then the
best local minima of the grid values (up to ``CANDIDATES``, those that refinement could still
make the best; for the u band the first or last feasible point) are refined by nested grids,
each ``FINE`` times finer than the last, down to the rounding of u, and the best refined one is
kept.  The
best point so far is always on the next grid, so a value never gets worse, and the nested grids
converge to a kink, a smooth extremum or the edge of the feasible set alike.  Two local optima
whose values differ by less than the grid's resolution are told apart only after refinement,
which is why several are refined.

The boundary NLPs solve the same problems locally from starts; the tests hold both methods to
each other.  Witnesses carry the control the interval gives (its middle for u ends, the extreme
for q ends); the caller replays them, and solves by NLP the samples the sweep did not find (a
feasible set thinner than the grid spacing, after a finer sweep) or whose witness does not
replay.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..models import StepModel

__all__ = ["SweptBands", "sweepable", "swept_bands", "POINTS", "FINE", "LEVELS", "CANDIDATES"]

POINTS = 513
"""Grid points of the swept control over its range (spacing 4e-3 for the IP's step size)."""

FINE = 4
"""Each nested grid spans two spacings of the last with 2 * FINE + 1 points."""

LEVELS = 20
"""Nested grids: the spacing falls by FINE**LEVELS (4e-3 -> 4e-15 for the IP)."""

CANDIDATES = 4
"""Local minima of the grid values refined per sample and objective (the best ones)."""


@dataclasses.dataclass(frozen=True)
class SweptBands:
    """The band ends of the sweep at states ``v`` for one target interval: per control, the
    witnesses (n, 3) of its lower and upper ends (state, u, q; NaN where none) and where they
    exist."""

    v: np.ndarray
    ends: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]

    @property
    def found(self) -> np.ndarray:
        """Samples where every control's band was found."""
        return np.logical_and.reduce([e[1] & e[3] for e in self.ends.values()])

    def take(self, rows: np.ndarray) -> SweptBands:
        """The same at the samples ``rows``."""
        return SweptBands(self.v[rows], {k: (e[0][rows], e[1][rows], e[2][rows], e[3][rows])
                                         for k, e in self.ends.items()})

    def replaced(self, rows: np.ndarray, other: SweptBands) -> SweptBands:
        """These bands with the samples ``rows`` taken from ``other`` (at those samples)."""
        ends = {}
        for k, e in self.ends.items():
            w_min, ok_min, w_max, ok_max = (a.copy() for a in e)
            for a, b in zip((w_min, ok_min, w_max, ok_max), other.ends[k]):
                a[rows] = b
            ends[k] = (w_min, ok_min, w_max, ok_max)
        return SweptBands(self.v, ends)


def sweepable(model: StepModel) -> bool:
    """Whether ``model`` has the structure the sweep needs: one state, two controls, no events,
    and an interval control, the second control (:meth:`StepModel.has_interval_control`)."""
    return (model.has_interval_control() and len(model.state_names) == 1
            and len(model.control_names) == 2 and not model.event_names
            and model.control_names[1] == model.interval_control)


def _local_minima(val: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The grid points worth refining in each row of ``val``: (row, index) pairs, rows sorted,
    of the row's best point and of those of its ``k`` smallest local minima (no greater than
    their neighbours) that could still beat it.  Refinement moves a point by less than one
    spacing, which changes its value by about the difference to a neighbour; a local minimum is
    kept where its value less three times its larger neighbour difference reaches the best
    value (an isolated feasible point, with no finite neighbour, always).  Rows without a finite
    point give none."""
    pad = np.pad(val, ((0, 0), (1, 1)), constant_values=np.inf)
    left, right = pad[:, :-2], pad[:, 2:]
    rows, cols = np.nonzero((val <= left) & (val <= right) & np.isfinite(val))
    if len(rows) == 0:
        return rows, cols
    top = val[rows, cols]
    order = np.lexsort((top, rows))                     # by row, best first
    rows, cols, top = rows[order], cols[order], top[order]
    head = np.r_[True, rows[1:] != rows[:-1]]
    first = np.flatnonzero(head)
    rank = np.arange(len(rows)) - np.repeat(first, np.diff(np.r_[first, len(rows)]))
    best = np.repeat(top[first], np.diff(np.r_[first, len(rows)]))
    with np.errstate(invalid="ignore"):
        diff = np.fmax(np.abs(left[rows, cols] - top), np.abs(right[rows, cols] - top))
        reach = np.where(np.isfinite(diff), 3 * diff, np.inf)
        keep = (rank < k) & (top - reach <= best)
    keep |= head
    return rows[keep], cols[keep]


def swept_bands(model: StepModel, v: np.ndarray, lo: float, hi: float, u_lo: float, u_hi: float,
                controls: tuple[str, ...], *, q_box: tuple[float, float] = (-np.inf, np.inf),
                points: int = POINTS, levels: int = LEVELS, fine: int = FINE,
                candidates: int = CANDIDATES) -> SweptBands:
    """The band ends of ``controls`` at the states ``v`` for the target [lo, hi], the swept
    control (the first) in [u_lo, u_hi], the interval control in ``q_box`` (the NLPs' box of it,
    e.g. the LIP's step time capped at 12; see module docstring)."""
    v = np.asarray(v, float)
    n = len(v)
    names = model.control_names

    def interval(state: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q_lo, q_hi = model.control_interval(state, u, lo, hi)
        return np.maximum(q_lo, q_box[0]), np.minimum(q_hi, q_box[1])

    def objective(j: int, sign: float, u: np.ndarray, q_lo: np.ndarray, q_hi: np.ndarray) -> np.ndarray:
        """What the sweep minimises for the end ``sign`` of control ``j``: ±u (j = 0), q_lo or
        -q_hi; +inf where no interval control is feasible."""
        val = sign * u if j == 0 else (q_lo if sign > 0 else -q_hi)
        return np.where(q_lo <= q_hi, val, np.inf)

    def values(j: int, sign: float, u: np.ndarray, state: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q_lo, q_hi = interval(state[:, None, None], u[..., None])
        return objective(j, sign, u, q_lo, q_hi), q_lo, q_hi

    grid = np.linspace(u_lo, u_hi, points)
    step0 = (u_hi - u_lo) / (points - 1)
    offsets = np.linspace(-1.0, 1.0, 2 * fine + 1)
    q_lo0, q_hi0 = interval(v[:, None, None], grid[None, :, None])
    feasible0 = q_lo0 <= q_hi0
    ends: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
    for name in controls:
        j = names.index(name)
        pair: list[np.ndarray] = []
        for sign in (1.0, -1.0):
            if j == 0:   # the end of u's range: the first (last) feasible grid point
                owner = np.flatnonzero(feasible0.any(axis=1))
                start = feasible0[owner].argmax(axis=1) if sign > 0 else \
                    points - 1 - feasible0[owner, ::-1].argmax(axis=1)
            else:
                owner, start = _local_minima(objective(j, sign, grid[None, :], q_lo0, q_hi0), candidates)
            w = np.full((n, 3), np.nan)
            ok = np.zeros(n, bool)
            if len(owner) == 0:
                pair += [w, ok]
                continue
            state = v[owner]
            u, h = grid[start], step0
            rows = np.arange(len(u))
            for _ in range(levels):
                trial = np.clip(u[:, None] + h * offsets[None, :], u_lo, u_hi)
                val, _, _ = values(j, sign, trial, state)
                u = trial[rows, np.argmin(val, axis=1)]
                h /= fine
            val, q_lo, q_hi = (a[:, 0] for a in values(j, sign, u[:, None], state))
            # the best refined candidate of each sample (owner is sorted; each sample has one)
            order = np.lexsort((val, owner))
            best = order[np.r_[0, np.flatnonzero(np.diff(owner[order])) + 1]]
            sample, u, q_lo, q_hi = owner[best], u[best], q_lo[best], q_hi[best]
            q = 0.5 * (q_lo + q_hi) if j == 0 else (q_lo if sign > 0 else q_hi)
            good = q_lo <= q_hi
            w[sample[good]] = np.c_[v[sample[good]], u[good], q[good]]
            ok[sample[good]] = True
            pair += [w, ok]
        ends[name] = (pair[0], pair[1], pair[2], pair[3])
    return SweptBands(v, ends)
