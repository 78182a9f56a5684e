"""Brute-force robust regions on a grid: the independent check of the robust NLP engine.

Every (state node, executed control node) transition is evaluated once with the numeric model
and its successor stored as a number (NaN where the step fails).  The control axes reach a margin
beyond the control box, so that a commanded control at the box's edge has its whole noise window
on the grid; an executed control of ``noise.one_sided`` below its box is clipped (or left to fail)
by the noise's push-off rule, as in the simulation.

For a set S of state nodes and noise bounds m, a commanded (state, control) node is *safe* when
for every executed control node within m of it along each noisy axis (a window of
``round(m / spacing)`` nodes each side: every grid point of the noise box, not only its vertices)
the step succeeds and every node nearest a point of [f - m_v, f + m_v] lies in S.  With m = 0
this is the nominal grid engine's rule (the successor's nearest node in S).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import numpy as np
from scipy import ndimage

from ..errors import ParameterError, check_flags
from ..models import StepModel
from ..models.noise import Noise
from .grid import GridSettings, target_mask
from .one_step import DEFAULT_CAPS
from .sets import IntervalSet

__all__ = ["RobustTable", "robust_grid_sets"]


@dataclasses.dataclass(frozen=True)
class RobustTable:
    """Successors of a model on (state nodes) x (control nodes, widened by the noise margins)."""

    model: StepModel
    pushoff: str
    state_axis: np.ndarray
    control_axes: tuple[np.ndarray, ...]
    """The commanded control nodes of each axis."""
    margins: tuple[int, ...]
    """Extra nodes beyond each end of each control axis (the largest noise window)."""
    successor: np.ndarray
    """Shape (states, *widened control axes); NaN where the step fails."""
    seconds: float
    _landing: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = dataclasses.field(
        default_factory=dict, init=False, repr=False, compare=False)
    """The last :meth:`landing` by state noise (a limit's bisection asks for one bound many times)."""

    @classmethod
    def build(cls, model: StepModel, max_noise: Noise, settings: GridSettings | None = None) -> RobustTable:
        """Evaluate every transition, with control margins for noise up to ``max_noise``.

        Parameters
        ----------
        model : StepModel
            A model with a one-dimensional state.
        max_noise : Noise
            The largest control noise the table will be asked about, and the push-off rule.
        settings : GridSettings, optional
            State and control nodes, caps of unbounded axes.

        Returns
        -------
        RobustTable
        """
        if len(model.state_names) != 1:
            raise ParameterError("the robust grid engine needs a one-dimensional state", parameter='model')
        max_noise.check(model)
        s = settings or GridSettings()
        cap = DEFAULT_CAPS.get(model.state_names[0], math.inf) if s.state_max is None else s.state_max
        lo, hi = model.state_box.lo[0], min(model.state_box.hi[0], cap)
        state_axis = np.linspace(lo, hi, s.state_points)
        nc = len(model.control_names)
        cps = s.control_points if isinstance(s.control_points, tuple) else (s.control_points,) * nc
        caps = s.control_max or tuple(DEFAULT_CAPS.get(n, 2.0) for n in model.control_names)
        axes, margins, wide = [], [], []
        for name, a, b, c, m in zip(model.control_names, model.control_box.lo, model.control_box.hi, caps, cps):
            axis = np.linspace(a, b if math.isfinite(b) else c, m)
            d = axis[1] - axis[0]
            r = int(math.ceil(max_noise.level(name) / d - 1e-9)) if d > 0 else 0
            axes.append(axis)
            margins.append(r)
            wide.append(axis[0] + d * np.arange(-r, m + r))
        grid = np.stack(np.meshgrid(*wide, indexing="ij"), -1).reshape(-1, nc)
        executed = max_noise.executed(model, grid, np.zeros(nc))   # the push-off rule on the margins
        succ = np.empty((len(state_axis), len(grid)))
        rows = max(1, s.chunk // len(grid))
        t0 = time.perf_counter()
        for start in range(0, len(state_axis), rows):
            blk = state_axis[start:start + rows, None, None]
            res = model.step(blk, executed[None, :, :], timing=False)
            succ[start:start + rows] = np.where(res.ok, res.next_state[..., 0], np.nan)
        shape = (len(state_axis),) + tuple(len(w) for w in wide)
        return cls(model, max_noise.pushoff, state_axis, tuple(axes), tuple(margins), succ.reshape(shape),
                   time.perf_counter() - t0)

    def reach(self, control: str) -> float:
        """The largest noise on ``control`` the table's margins hold."""
        j = self.model.control_names.index(control)
        axis = self.control_axes[j]
        return (self.margins[j] - 0.5) * (axis[1] - axis[0])

    def windows(self, noise: Noise) -> tuple[int, ...]:
        """Nodes each side of a commanded control that the noise ``noise`` reaches, per axis."""
        out = []
        for name, axis, r in zip(self.model.control_names, self.control_axes, self.margins):
            d = axis[1] - axis[0]
            w = int(round(noise.level(name) / d)) if d > 0 else 0
            if w > r:
                raise ParameterError(f"noise on {name} ({noise.level(name):g}) exceeds the table's margin "
                                     f"({r * d:g}); build the table for the larger noise",
                                     parameter='noise')
            out.append(w)
        return tuple(out)

    def landing(self, state_noise: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The state nodes every transition's successor interval [f - m_v, f + m_v] covers:
        whether it lies on the axis (the step succeeded, the interval inside the state range),
        its first node, one past its last node, and the node count (int32 arrays of the
        successor's shape).  Independent of the target, so computed once per state noise
        (control noise alone: once per table) and kept."""
        m = float(state_noise)
        if m not in self._landing:
            a = self.state_axis
            k_lo, k_hi = self._nearest_node(self.successor - m), self._nearest_node(self.successor + m)
            good = np.isfinite(self.successor) & (k_lo >= 0) & (k_hi <= len(a) - 1)
            lo = np.where(good, k_lo, 0).astype(np.int32)
            end = np.where(good, k_hi + 1, 1).astype(np.int32)
            self._landing.clear()   # one at a time: each takes 1.6 times the table's memory
            self._landing[m] = (good, lo, end, end - lo)
        return self._landing[m]

    def _nearest_node(self, values: np.ndarray) -> np.ndarray:
        """The index of the state node nearest each value (a float array; NaN stays NaN)."""
        a = self.state_axis
        with np.errstate(invalid="ignore"):
            return np.rint((values - a[0]) / (a[1] - a[0]))

    @functools.cached_property
    def _landing_node(self) -> np.ndarray:
        """Without state noise each successor interval is one node: that node per transition
        (int32, the successor's shape; :meth:`landing`'s first node at no state noise, made
        alone: landing keeps four arrays), ``len(state_axis)`` where the step fails or lands off
        the axis (an index past every target: :meth:`_safe_rows` pads the target with False)."""
        n = len(self.state_axis)
        k = self._nearest_node(self.successor)
        good = np.isfinite(self.successor) & (k >= 0) & (k <= n - 1)
        return np.where(good, k, n).astype(np.int32)

    def one_step(self, target: np.ndarray, noise: Noise, rows: np.ndarray | None = None) -> np.ndarray:
        """Mask over (state nodes, commanded control nodes) of the robustly safe commands into
        ``target`` (a state-node mask).  ``rows``: the state nodes to evaluate (indices; the
        other rows are left False, for a caller that knows they hold no safe command); all by
        default."""
        pick = self._rows(rows)
        return self._all_rows(self._safe_rows(target, noise, pick), pick)

    def _rows(self, rows: np.ndarray | None) -> slice | np.ndarray:
        """``rows`` checked (state-node indices), as an index; every row (a slice) for None."""
        if rows is None:
            return slice(None)
        idx = np.asarray(rows)
        n = len(self.state_axis)
        if idx.ndim != 1 or not (idx.size == 0 or np.issubdtype(idx.dtype, np.integer)) or np.any((idx < 0) | (idx >= n)):
            raise ParameterError(f"rows must be a 1-D array of state-node indices in 0..{n - 1}",
                                 parameter='rows', allowed=f'a 1-D array of state-node indices in 0..{n - 1}')
        return idx.astype(np.intp)

    def _all_rows(self, values: np.ndarray, pick: slice | np.ndarray) -> np.ndarray:
        """Row values of ``pick`` placed among all state nodes' rows (the others zero / False)."""
        if isinstance(pick, slice):
            return values
        out = np.zeros((len(self.state_axis),) + values.shape[1:], values.dtype)
        out[pick] = values
        return out

    def _safe_rows(self, target: np.ndarray, noise: Noise, pick: slice | np.ndarray) -> np.ndarray:
        """:meth:`one_step`'s mask on the rows ``pick`` only (a slice or indices)."""
        if noise.pushoff != self.pushoff and any(k in noise.one_sided for k, _ in noise.control):
            raise ParameterError(f"the table was built with pushoff={self.pushoff!r}", parameter='pushoff')
        if noise.state == 0:   # one node per transition: a lookup of the target (the same rule)
            safe = np.r_[np.asarray(target, bool), False][self._landing_node[pick]]
        else:
            good, lo, end, nodes = self.landing(noise.state)
            count = np.r_[0, np.cumsum(target.astype(np.int32))].astype(np.int32)
            safe = good[pick] & (count[end[pick]] - count[lo[pick]] == nodes[pick])
        for j, w in enumerate(self.windows(noise)):
            if w:   # every executed node of the window safe: a running minimum along the axis
                safe = ndimage.minimum_filter1d(safe.view(np.uint8), 2 * w + 1, axis=1 + j,
                                                mode="constant", cval=0).view(bool)
        crop = (slice(None),) + tuple(slice(r, r + len(ax)) for r, ax in zip(self.margins, self.control_axes))
        return safe[crop]


def robust_grid_sets(table: RobustTable, noise: Noise, kind: str, target: IntervalSet | None = None,
                     n_max: int = 50, start: np.ndarray | None = None, keep_feasible: bool = True
                     ) -> tuple[list[np.ndarray], list[np.ndarray], int | None]:
    """Robust K_n (``kind="viable"``, from all nodes or the mask ``start``) or C_n of a target
    band (``"controllable"``, C_n = C_0 ∪ Pre(C_{n-1})) on the grid.

    Once a kernel iteration is nested (K_{n+1} ⊆ K_n) the later steps evaluate only the rows of
    the current set (no state outside it can enter: the same sets, a fraction of the work where
    a kernel shrinks node by node).  ``keep_feasible=False`` keeps no safe masks (the kernel
    alone: a collapsing kernel's steps would otherwise hold one full mask each).

    Returns
    -------
    sets : list of ndarray
        State-node masks X_0, X_1, ...
    feasible : list of ndarray
        The safe (state, commanded controls) masks of X_1, X_2, ... (the extended regions);
        empty with ``keep_feasible=False``.
    converged_at : int or None
        The first n with X_n = X_{n+1}.
    """
    axis = table.state_axis
    if kind == "viable":
        first = np.ones(len(axis), bool) if start is None else np.asarray(start, bool)
    elif kind == "controllable":
        if target is None:
            raise ParameterError("a target band is needed for controllable sets", parameter='target')
        first = target_mask(axis, target)
    else:
        raise ParameterError(f"kind must be 'viable' or 'controllable', got {kind!r}", parameter='kind', allowed="'viable' or 'controllable'")
    sets, feasible = [first], []
    caxes = tuple(range(1, 1 + len(table.control_axes)))
    rows: np.ndarray | None = None
    check_flags(keep_feasible=keep_feasible)
    for n in range(n_max):
        pick = slice(None) if rows is None else rows
        safe = table._safe_rows(sets[-1], noise, pick)
        proj = table._all_rows(np.asarray(safe.any(axis=caxes)), pick)
        if keep_feasible:
            feasible.append(table._all_rows(safe, pick))
        sets.append(proj | sets[0] if kind == "controllable" else proj)
        if np.array_equal(sets[-1], sets[-2]):
            return sets, feasible, n
        if kind == "viable" and not np.any(sets[-1] & ~sets[-2]):
            # K_{n+1} ⊆ K_n, and the one-step map is monotone in its target, so K_{n+2} =
            # Pre(K_{n+1}) ⊆ Pre(K_n) = K_{n+1}: the states outside K_{n+1} hold no safe
            # command and their rows need no evaluation (the same sets, less work)
            rows = np.flatnonzero(sets[-1])
        else:
            rows = None
    return sets, feasible, None
