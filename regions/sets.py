"""Set types of the regions: interval unions on the state axis, extended (state, control) regions
stored as control bands per state sample, two-control surfaces, and boolean grid sets.

All are immutable; operations return new sets.  Intervals are closed (the thesis' open ends such as
C_∞ = (0, 1) differ from their closures by measure zero).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError

__all__ = ["IntervalSet", "ExtendedRegion", "SurfaceRegion", "GridSet", "merge_intervals"]


MERGE_GAP = 1e-9
"""Intervals closer than this are one: a narrower gap is below the boundary NLPs' tolerances (IPOPT
1e-10, replay 1e-7), so it is solver noise (C_1 = {0.3} ∪ [0.3 + 1e-11, 0.82] is [0.3, 0.82])."""


def merge_intervals(intervals: Iterable[Sequence[float]], *, gap: float = 0.0) -> np.ndarray:
    """Sort and merge closed intervals that overlap or are at most ``gap`` apart -> (k, 2) array."""
    arr = np.array([iv for iv in intervals if iv[0] <= iv[1]], dtype=float).reshape(-1, 2)
    if len(arr) == 0:
        return arr
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    out = [arr[0].copy()]
    for lo, hi in arr[1:]:
        if lo <= out[-1][1] + gap:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append(np.array([lo, hi]))
    return np.array(out)


@dataclasses.dataclass(frozen=True)
class IntervalSet:
    """A finite union of closed intervals on the state axis (normalised: sorted and disjoint)."""

    intervals: np.ndarray

    if TYPE_CHECKING:
        # the dataclass __init__ takes any (k, 2) array-like; __post_init__ normalises it to an array
        def __init__(self, intervals: ArrayLike) -> None: ...

    def __post_init__(self) -> None:
        object.__setattr__(self, "intervals", merge_intervals(np.asarray(self.intervals, float).reshape(-1, 2),
                                                              gap=MERGE_GAP))

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def empty(cls) -> IntervalSet:
        return cls(np.empty((0, 2)))

    @classmethod
    def point(cls, v: float) -> IntervalSet:
        return cls([[v, v]])

    @classmethod
    def from_mask(cls, samples: np.ndarray, mask: np.ndarray) -> IntervalSet:
        """Intervals spanned by consecutive True samples (a single True sample gives a point)."""
        samples, mask = np.asarray(samples, float), np.asarray(mask, bool)
        if not mask.any():
            return cls.empty()
        d = np.diff(np.r_[0, mask.astype(np.int8), 0])
        starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
        return cls(np.c_[samples[starts], samples[stops]])

    # -- queries ------------------------------------------------------------------------------
    @property
    def is_empty(self) -> bool:
        return len(self.intervals) == 0

    @property
    def measure(self) -> float:
        """Lebesgue measure μ (total length)."""
        return float(np.sum(self.intervals[:, 1] - self.intervals[:, 0])) if len(self.intervals) else 0.0

    @property
    def bounds(self) -> tuple[float, float]:
        if self.is_empty:
            return (np.nan, np.nan)
        return (float(self.intervals[0, 0]), float(self.intervals[-1, 1]))

    def contains(self, v: Any, *, tol: float = 0.0) -> np.ndarray:
        """Membership of each value (with ``tol`` of slack at the ends)."""
        v = np.asarray(v, dtype=float)
        if self.is_empty:
            return np.zeros(v.shape, bool)
        lo, hi = self.intervals[:, 0], self.intervals[:, 1]
        k = np.clip(np.searchsorted(lo, v + tol, side="right") - 1, 0, len(lo) - 1)
        return (v >= lo[k] - tol) & (v <= hi[k] + tol)

    def issubset(self, other: IntervalSet, *, tol: float = 0.0) -> bool:
        """Whether every interval of this set lies inside one interval of ``other`` (its ends
        widened by ``tol``); the empty set is a subset of every set."""
        if self.is_empty:
            return True
        b = other.intervals
        return all(bool(np.any((lo >= b[:, 0] - tol) & (hi <= b[:, 1] + tol))) for lo, hi in self.intervals)

    def distance_to_boundary(self, v: Any) -> np.ndarray:
        """Distance of each value to the nearest end point (0 on the boundary; inf if empty)."""
        v = np.asarray(v, dtype=float)
        if self.is_empty:
            return np.full(v.shape, np.inf)
        ends = self.intervals.ravel()
        return np.min(np.abs(v[..., None] - ends), axis=-1)

    # -- algebra ------------------------------------------------------------------------------
    def union(self, other: IntervalSet) -> IntervalSet:
        return IntervalSet(np.r_[self.intervals, other.intervals])

    def intersection(self, other: IntervalSet) -> IntervalSet:
        out = []
        for a, b in self.intervals:
            for c, d in other.intervals:
                lo, hi = max(a, c), min(b, d)
                if lo <= hi:
                    out.append((lo, hi))
        return IntervalSet(np.array(out).reshape(-1, 2))

    def difference(self, other: IntervalSet) -> IntervalSet:
        """Closure of ``self \\ other`` (end points shared with ``other`` are kept)."""
        out = []
        for a, b in self.intervals:
            pieces = [(a, b)]
            for c, d in other.intervals:
                nxt = []
                for lo, hi in pieces:
                    if d < lo or c > hi:
                        nxt.append((lo, hi))
                        continue
                    if c > lo:
                        nxt.append((lo, c))
                    if d < hi:
                        nxt.append((d, hi))
                pieces = nxt
            out += [p for p in pieces if p[1] > p[0] or (p[0] == p[1] and not other.contains(p[0]))]
        return IntervalSet(np.array(out).reshape(-1, 2))

    def hausdorff(self, other: IntervalSet) -> float:
        """Largest distance between the end-point sets (0 for equal sets, inf if one is empty)."""
        if self.is_empty or other.is_empty:
            return 0.0 if self.is_empty and other.is_empty else np.inf
        a, b = self.intervals.ravel(), other.intervals.ravel()
        if len(a) != len(b):
            return float(max(np.min(np.abs(a[:, None] - b), 1).max(), np.min(np.abs(b[:, None] - a), 1).max()))
        return float(np.max(np.abs(a - b)))

    def to_list(self) -> list[list[float]]:
        return self.intervals.tolist()

    def __repr__(self) -> str:
        inner = " ∪ ".join(f"[{a:.6g}, {b:.6g}]" for a, b in self.intervals) or "∅"
        return f"IntervalSet({inner})"


@dataclasses.dataclass(frozen=True)
class ExtendedRegion:
    """A region in the (state, control) plane stored per state sample as control bands.

    ``bands[i]`` is a (K, 2) block of [lo, hi] control intervals at state ``v0[i]`` (NaN rows
    unused); several bands per sample keep regions that are not convex in the control direction.
    ``witnesses`` (optional, shape (N, K, 2, d)) holds, for each band end, the full decision
    vector (state, controls) the solver found there, for :func:`regions.nlp.verify`.
    """

    control: str
    v0: np.ndarray
    bands: np.ndarray
    witnesses: np.ndarray | None = None

    def __post_init__(self) -> None:
        v0, bands = np.asarray(self.v0, float), np.asarray(self.bands, float)
        if bands.ndim == 2:
            bands = bands[:, None, :]
        if bands.shape[0] != v0.shape[0] or bands.shape[-1] != 2:
            raise ParameterError(f"bands must have shape (N, K, 2) with N = len(v0); got {bands.shape}",
                                 parameter='bands', allowed='have shape (N, K, 2) with N = len(v0)')
        object.__setattr__(self, "v0", v0)
        object.__setattr__(self, "bands", bands)

    @classmethod
    def empty(cls, control: str, v0: np.ndarray, witness_dim: int | None = None) -> ExtendedRegion:
        n = len(v0)
        wit = None if witness_dim is None else np.full((n, 1, 2, witness_dim), np.nan)
        return cls(control, v0, np.full((n, 1, 2), np.nan), wit)

    @property
    def n_bands(self) -> np.ndarray:
        """Number of (non-empty) bands at each state sample."""
        return np.sum(~np.isnan(self.bands[..., 0]), axis=1)

    @property
    def widths(self) -> np.ndarray:
        """Total control width at each state sample."""
        return np.nansum(self.bands[..., 1] - self.bands[..., 0], axis=1)

    @property
    def measure(self) -> float:
        """Area in the (state, control) plane (trapezoidal rule over the state samples)."""
        return float(np.trapezoid(self.widths, self.v0)) if len(self.v0) > 1 else 0.0

    def envelope(self) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest control per sample (NaN where empty)."""
        with np.errstate(all="ignore"), _quiet():
            return np.nanmin(self.bands[..., 0], axis=1), np.nanmax(self.bands[..., 1], axis=1)

    def projection(self) -> IntervalSet:
        """Projection onto the state axis at the sample resolution (eq. 2.25)."""
        return IntervalSet.from_mask(self.v0, self.n_bands > 0)

    def contains(self, v0: Any, u: Any, *, tol: float = 0.0) -> np.ndarray:
        """Membership at the nearest state sample."""
        v0, u = np.broadcast_arrays(np.asarray(v0, float), np.asarray(u, float))
        i = np.clip(np.searchsorted(self.v0, v0), 0, len(self.v0) - 1)
        j = np.clip(i - 1, 0, None)
        i = np.where(np.abs(self.v0[j] - v0) < np.abs(self.v0[i] - v0), j, i)
        b = self.bands[i]
        return np.any((u[..., None] >= b[..., 0] - tol) & (u[..., None] <= b[..., 1] + tol), axis=-1)

    def union(self, other: ExtendedRegion, *, gap: float = 0.0) -> ExtendedRegion:
        """Per-sample union of band lists (bands overlapping or at most ``gap`` apart merged),
        witnesses carried along."""
        if other.control != self.control or other.v0.shape != self.v0.shape or not np.allclose(other.v0, self.v0):
            raise ParameterError("extended regions must share the control axis and the state samples",
                                 parameter='extended', allowed='share the control axis and the state samples')
        a, b = self.bands, other.bands
        cat = np.concatenate([a, b], axis=1)
        wit = None
        if self.witnesses is not None and other.witnesses is not None:
            wit_cat = np.concatenate([self.witnesses, other.witnesses], axis=1)
        else:
            wit_cat = None
        n, m = cat.shape[:2]
        lo, hi = cat[..., 0], cat[..., 1]
        order = np.argsort(np.where(np.isnan(lo), np.inf, lo), axis=1, kind="stable")   # by lower end, empty last
        rows = np.arange(n)
        # one sweep over the (few) band slots for all samples at once: a band overlapping the
        # last merged one (within ``gap``) extends it, any other starts a new one
        out_lo, out_hi = np.full((n, m), np.nan), np.full((n, m), np.nan)
        k_lo, k_hi = np.zeros((n, m), int), np.zeros((n, m), int)
        count = np.zeros(n, int)
        for j in range(m):
            k = order[:, j]
            a, b = lo[rows, k], hi[rows, k]
            last = np.maximum(count - 1, 0)
            merge = ~np.isnan(a) & (count > 0) & (a <= out_hi[rows, last] + gap)
            grow = merge & (b > out_hi[rows, last])
            out_hi[rows[grow], last[grow]], k_hi[rows[grow], last[grow]] = b[grow], k[grow]
            new = ~np.isnan(a) & ~merge
            r, c = rows[new], count[new]
            out_lo[r, c], out_hi[r, c], k_lo[r, c], k_hi[r, c] = a[new], b[new], k[new], k[new]
            count += new
        K = max(1, int(count.max(initial=0)))
        bands = np.stack([out_lo[:, :K], out_hi[:, :K]], axis=-1)
        if wit_cat is not None:
            lo_w = np.take_along_axis(wit_cat[:, :, 0], k_lo[:, :K, None], axis=1)
            hi_w = np.take_along_axis(wit_cat[:, :, 1], k_hi[:, :K, None], axis=1)
            wit = np.stack([lo_w, hi_w], axis=2)
            wit[count[:, None] <= np.arange(K)] = np.nan          # empty slots carry no witness
        return ExtendedRegion(self.control, self.v0, bands, wit)

    def is_subset_of(self, other: ExtendedRegion, *, tol: float = 1e-7) -> bool:
        """Every band of ``self`` lies inside some band of ``other`` at the same sample."""
        for i in range(len(self.v0)):
            for lo, hi in self.bands[i]:
                if np.isnan(lo):
                    continue
                ob = other.bands[i]
                if not np.any((lo >= ob[:, 0] - tol) & (hi <= ob[:, 1] + tol)):
                    return False
        return True

    def max_difference(self, other: ExtendedRegion) -> float:
        """Largest change of a band end between two regions on the same samples (inf if band counts differ)."""
        if not np.array_equal(self.n_bands, other.n_bands):
            return np.inf
        a, b = np.sort(self.bands, axis=1), np.sort(other.bands, axis=1)
        d = np.abs(a - b)
        return float(np.nanmax(d)) if np.isfinite(d).any() else 0.0

    def to_json(self) -> list[list[list[float]]]:
        return [[[float(lo), float(hi)] for lo, hi in row if not np.isnan(lo)] for row in self.bands]


class _quiet:
    """Silence numpy's all-NaN-slice warnings in envelope computations."""

    def __enter__(self) -> None:
        import warnings
        self._cm = warnings.catch_warnings()
        self._cm.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc: Any) -> None:
        self._cm.__exit__(*exc)


@dataclasses.dataclass(frozen=True)
class SurfaceRegion:
    """A two-control extended region (state × control_a × control_b, as App. C.3): for each
    (state, control_a) grid node the band [lower, upper] of control_b (NaN where empty)."""

    controls: tuple[str, str]
    v0: np.ndarray
    a: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @property
    def measure(self) -> float:
        """Volume (trapezoidal rule on the (state, control_a) grid)."""
        h = np.nan_to_num(self.upper - self.lower, nan=0.0)
        return float(np.trapezoid(np.trapezoid(h, self.a, axis=1), self.v0))

    def projection(self, axis: str) -> np.ndarray:
        """Boolean mask of the (state, control_a) nodes with a non-empty band."""
        return ~np.isnan(self.lower)


@dataclasses.dataclass(frozen=True)
class GridSet:
    """A boolean set on a regular grid of any dimension (``axes[d]`` are the node coordinates)."""

    axes: tuple[np.ndarray, ...]
    mask: np.ndarray

    def __post_init__(self) -> None:
        axes = tuple(np.asarray(a, float) for a in self.axes)
        mask = np.asarray(self.mask, bool)
        if mask.shape != tuple(len(a) for a in axes):
            raise ParameterError(f"mask shape {mask.shape} does not match the axes", parameter='mask')
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "mask", mask)

    @property
    def cell_volume(self) -> float:
        return float(np.prod([a[1] - a[0] if len(a) > 1 else 1.0 for a in self.axes]))

    @property
    def measure(self) -> float:
        return float(self.mask.sum()) * self.cell_volume

    def index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest-node index of each point (last axis = coordinates) and whether it is on the grid
        (within half a cell of the grid range); off-grid points get index 0 and False."""
        pts = np.asarray(points, float)
        idx, inside = [], np.ones(pts.shape[:-1], bool)
        for d, a in enumerate(self.axes):
            h = a[1] - a[0] if len(a) > 1 else 1.0
            k = np.rint((pts[..., d] - a[0]) / h)
            ok = np.isfinite(k) & (k >= 0) & (k <= len(a) - 1)
            inside &= ok
            idx.append(np.where(ok, k, 0).astype(np.intp))
        return np.stack(idx, axis=-1), inside

    def contains(self, points: np.ndarray) -> np.ndarray:
        idx, inside = self.index(points)
        return inside & self.mask[tuple(np.moveaxis(idx, -1, 0))]

    def union(self, other: GridSet) -> GridSet:
        return GridSet(self.axes, self.mask | other.mask)

    def intersection(self, other: GridSet) -> GridSet:
        return GridSet(self.axes, self.mask & other.mask)

    def projection(self, axis: int = 0) -> np.ndarray:
        """Mask over ``axes[axis]``: nodes with any True along the other axes."""
        others = tuple(d for d in range(self.mask.ndim) if d != axis)
        return np.asarray(self.mask.any(axis=others)) if others else self.mask
