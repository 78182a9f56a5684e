"""Brute-force grid engine: the independent cross-check of the NLP engine, for any dimension.

States and controls are sampled on regular grids; every transition (state node × control node) is
evaluated once with the vectorised numeric model and stored as the index of the state node nearest
its successor.  A failed step, or a successor more than half a cell outside the state grid, is
stored as -1 (leaving the grid counts as failure, never as success).  Sets of states are boolean
masks over the state nodes; a point target is the cell of its nearest node.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Literal

import numpy as np

from ..errors import ParameterError
from ..models import StepModel
from .one_step import DEFAULT_CAPS, MAX_STATE_RANGE
from .sets import ExtendedRegion, GridSet, IntervalSet

__all__ = ["GridSettings", "TransitionTable", "GridSequence", "grid_sequence", "bands_from_mask",
           "target_mask"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class GridSettings:
    """Nodes per state axis and per control axis, caps of unbounded axes, and the chunk size."""

    state_points: int = 1001
    control_points: int | tuple[int, ...] = 201
    state_max: float | None = None
    control_max: tuple[float, ...] | None = None
    chunk: int = 1_000_000

    def __post_init__(self) -> None:
        cp = self.control_points if isinstance(self.control_points, tuple) else (self.control_points,)
        if self.state_points < 3 or min(cp) < 2:
            raise ParameterError("state_points must be >= 3 and control_points >= 2",
                                 parameter='state_points', allowed='>= 3 and control_points >= 2')


MAX_TRANSITIONS = 2_000_000_000
"""The largest transition table built (int32 successors: 8 GB)."""


def _check_axes(model: StepModel, state_axes: tuple[np.ndarray, ...],
                control_axes: tuple[np.ndarray, ...]) -> None:
    """Refuse an absurd state range, an empty control axis or a table beyond memory."""
    for name, ax in zip(model.state_names, state_axes):
        if not abs(ax[-1]) <= MAX_STATE_RANGE:
            raise ParameterError(f"state_max must be <= {MAX_STATE_RANGE:g}, got {ax[-1]:g} (the {name} axis)",
                                 parameter='state_max', allowed=f'<= {MAX_STATE_RANGE:g}')
    for name, ax in zip(model.control_names, control_axes):
        if not ax[0] <= ax[-1]:
            raise ParameterError(f"{name}_min must be <= {ax[-1]:g} (the end of the grid's {name} axis), "
                                 f"got {ax[0]:g}",
                                 parameter=f'{name}_min')
    size = math.prod(len(a) for a in state_axes) * math.prod(len(a) for a in control_axes)
    if size > MAX_TRANSITIONS:
        raise ParameterError(f"the grid would hold {size:.3g} transitions (state_points × control_points); "
                             f"at most {MAX_TRANSITIONS:.3g}",
                             parameter='settings')


@dataclasses.dataclass(frozen=True)
class TransitionTable:
    """Successor node index of every (state node, control node) pair; -1 where the step fails."""

    model_name: str
    state_axes: tuple[np.ndarray, ...]
    control_axes: tuple[np.ndarray, ...]
    control_names: tuple[str, ...]
    successor: np.ndarray
    seconds: float

    @property
    def n_transitions(self) -> int:
        return int(self.successor.size)

    @property
    def transitions_per_second(self) -> float:
        return self.n_transitions / self.seconds if self.seconds > 0 else math.inf

    @classmethod
    def build(cls, model: StepModel, settings: GridSettings | None = None) -> TransitionTable:
        s = settings or GridSettings()
        ns, nc = len(model.state_names), len(model.control_names)
        cap = DEFAULT_CAPS.get(model.state_names[0], math.inf) if s.state_max is None else s.state_max
        state_axes = tuple(
            np.linspace(lo, min(hi, cap), s.state_points)
            for lo, hi in zip(model.state_box.lo, model.state_box.hi))
        cps = s.control_points if isinstance(s.control_points, tuple) else (s.control_points,) * nc
        caps = s.control_max or tuple(DEFAULT_CAPS.get(n, 2.0) for n in model.control_names)
        control_axes = tuple(
            np.linspace(lo, hi if math.isfinite(hi) else c, m)
            for lo, hi, c, m in zip(model.control_box.lo, model.control_box.hi, caps, cps))
        _check_axes(model, state_axes, control_axes)
        grid_states = GridSet(state_axes, np.ones([len(a) for a in state_axes], bool))
        S = np.stack(np.meshgrid(*state_axes, indexing="ij"), -1).reshape(-1, ns)
        U = np.stack(np.meshgrid(*control_axes, indexing="ij"), -1).reshape(-1, nc)
        flat_shape = [len(a) for a in state_axes]
        succ = np.empty((len(S), len(U)), np.int32)
        rows = max(1, s.chunk // len(U))
        t0 = time.perf_counter()
        for start in range(0, len(S), rows):
            blk = S[start:start + rows]
            res = model.step(blk[:, None, :], U[None, :, :], timing=False)
            if ns == 1:  # direct nearest-node index (the common case, kept fast)
                a = state_axes[0]
                k = np.rint((res.next_state[..., 0] - a[0]) * ((len(a) - 1) / (a[-1] - a[0])))
                good = res.ok & (k >= 0) & (k <= len(a) - 1)
                succ[start:start + rows] = np.where(good, k, -1)
                continue
            idx, inside = grid_states.index(res.next_state)
            flat = np.ravel_multi_index(tuple(np.moveaxis(idx, -1, 0)), flat_shape)
            succ[start:start + rows] = np.where(res.ok & inside, flat, -1)
        seconds = time.perf_counter() - t0
        shape = tuple(len(a) for a in state_axes) + tuple(len(a) for a in control_axes)
        return cls(model.name, state_axes, control_axes, model.control_names,
                   succ.reshape(shape), seconds)

    def one_step(self, target: np.ndarray) -> np.ndarray:
        """Mask of the (state, control) nodes whose step lands in ``target`` (a state-node mask)."""
        flat = target.ravel()
        return (self.successor >= 0) & flat[np.maximum(self.successor, 0)]

    def extended_mask(self, feasible: np.ndarray, control: str) -> np.ndarray:
        """Project a (state, controls) mask onto (state, one control)."""
        ns = len(self.state_axes)
        k = self.control_names.index(control)
        others = tuple(ns + d for d in range(len(self.control_axes)) if d != k)
        return np.asarray(feasible.any(axis=others)) if others else feasible


def target_mask(axis: np.ndarray, target: IntervalSet) -> np.ndarray:
    """State nodes in the target; an interval narrower than a cell keeps its nearest node."""
    mask = target.contains(axis)
    h = axis[1] - axis[0]
    for lo, hi in target.intervals:
        k = int(np.clip(np.rint((0.5 * (lo + hi) - axis[0]) / h), 0, len(axis) - 1))
        if hi - lo < h:
            mask[k] = True
    return mask


def bands_from_mask(state_axis: np.ndarray, control_axis: np.ndarray, mask: np.ndarray,
                    control: str) -> ExtendedRegion:
    """Bands = runs of True along the control axis, ends at the node values."""
    n = len(state_axis)
    runs = []
    for i in range(n):
        d = np.diff(np.r_[0, mask[i].astype(np.int8), 0])
        starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
        runs.append(np.c_[control_axis[starts], control_axis[stops]])
    K = max(1, max(len(r) for r in runs))
    bands = np.full((n, K, 2), np.nan)
    for i, r in enumerate(runs):
        bands[i, : len(r)] = r
    return ExtendedRegion(control, state_axis, bands)


@dataclasses.dataclass(frozen=True)
class GridSequence:
    """A region sequence on the grid: state masks and (state, control) masks per n."""

    kind: Literal["controllable", "viable", "strict"]
    sets: list[np.ndarray]
    extended: dict[str, list[np.ndarray | None]]
    converged_at: int | None
    table: TransitionTable

    def interval_set(self, n: int) -> IntervalSet:
        return IntervalSet.from_mask(self.table.state_axes[0], self.sets[n])

    def extended_region(self, control: str, n: int) -> ExtendedRegion:
        k = self.table.control_names.index(control)
        m = self.extended[control][n]
        assert m is not None, f"no extended mask at n = {n} (defined for n >= 1)"
        return bands_from_mask(self.table.state_axes[0], self.table.control_axes[k], m, control)


def grid_sequence(table: TransitionTable, kind: Literal["controllable", "viable", "strict"],
                  target: IntervalSet | None = None, n_max: int = 20) -> GridSequence:
    """C_n (non-incremental, C_n = C_0 ∪ Ĉ(C_{n-1})), V_n, or Ĉ_n on the grid."""
    axis = table.state_axes[0]
    if kind == "viable":
        first = np.ones(len(axis), bool)
    else:
        if target is None:
            raise ParameterError("a target is needed for controllable and strict sequences", parameter='target')
        first = target_mask(axis, target)
    sets: list[np.ndarray] = [first]
    ext: dict[str, list[np.ndarray | None]] = {k: [None] for k in table.control_names}
    conv = None
    ns_axes = tuple(range(1, table.successor.ndim))
    for _ in range(n_max):
        feas = table.one_step(sets[-1])
        proj = np.asarray(feas.any(axis=ns_axes))       # (state,): the state axis is never reduced
        nxt = (proj | sets[0]) if kind == "controllable" else proj
        for k in ext:
            ext[k].append(table.extended_mask(feas, k))
        sets.append(nxt)
        if np.array_equal(sets[-1], sets[-2]):
            conv = len(sets) - 2
            break
    return GridSequence(kind, sets, ext, conv, table)
