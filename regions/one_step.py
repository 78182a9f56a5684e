"""The strict extended one-step map Ĉ̄(T) (eq. 2.11) of a target T, computed by the NLP engine.

For each interval [a, b] of T: the projection hull comes from two NLPs that minimise and maximise
the state (the step's successor constrained to [a, b]); then, at every state sample inside the
hull, two NLPs per control give the ends of its band.  Bands of several target intervals are
united per sample, so a union that is not convex in the control direction keeps several bands.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..models import StepModel
from .nlp import BoundaryNLP, verify_points
from .sets import ExtendedRegion, IntervalSet
from .sweep import POINTS, SweptBands, sweepable, swept_bands

__all__ = ["Domain", "OneStepRegion", "make_domain", "one_step", "seed_candidates",
           "DEFAULT_CAPS", "NLP_CAPS", "MAX_STATE_RANGE"]

DEFAULT_CAPS = {"v0": 2.0, "x": 2.0, "p": 1.0, "t": 3.0}
"""Finite ends for unbounded axes: the LIP's velocity range, and the push-off and step-time
ranges searched for starting points and by the grid engine."""

HULL_FALLBACK = True
"""Take a projection hull from the state samples when its NLP fails (rather than drop the piece);
counted in the solver log as ``hull_fallbacks``."""

MAX_STATE_RANGE = 1e6
"""The largest end of a computed state range (non-dimensional speed).  Beyond it the boundary
NLPs' absolute tolerances (1e-10) and the band areas stop meaning anything in double precision;
the LIP's hull NLPs were measured to fail from a range of 1e7 on."""

MAX_STEP_MAGNITUDE = 5e3
"""The largest size of the terms a step's successor is the difference of (a model's
``magnitude_note``): beyond it their rounding, eps·M² > 5.5e-9, swamps the NLPs' tolerance
1e-10 (measured on the LIP with l_max = 1e6 at 1001 samples: t_min = 8 and 8.5, M = 3.0e3 and
4.9e3, in 7 s; t_min = 9, M = 8.1e3, still running after 300 s, its boundary NLPs failing and
retried point by point; t_min = 11, M = 6e4, for hours)."""

MIN_REACH = 1e-6
"""The narrowest part of the state range, relative to its length, that may be able to step
(a model's ``stepping_reach``); a limit that leaves less is refused (:func:`make_domain`).
1e-6 is the default convergence tolerance of the sets."""

NLP_CAPS = {"t": 12.0}
"""Ends of unbounded control axes inside the NLPs (a model may add its own through a method
``nlp_control_caps(state_hi)``, as the LIP does for its step size with long legs).  The LIP's step time only grows without bound
as v0 -> 0 (t <= asinh(x_max / v0), eq. 4.18c); capping it at 12 leaves out v0 < 1e-5 and keeps
the hull NLPs from running off to t = inf.  Other unbounded axes (the IP's push-off) stay open:
their constraints bound them."""


@dataclasses.dataclass(frozen=True)
class Domain:
    """The computational box: state samples, the state range, the control boxes, and the bounds
    of the model's events (empty for models without events)."""

    samples: np.ndarray
    state_lo: float
    state_hi: float
    control_lo: np.ndarray
    control_hi: np.ndarray
    seed_hi: np.ndarray
    event_lo: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    event_hi: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))

    @property
    def box(self) -> IntervalSet:
        return IntervalSet([[self.state_lo, self.state_hi]])

    def decision_bounds(self, v_lo: Any, v_hi: Any | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the decision vectors w = (state, control, events), one row per state bound
        (``v_hi`` defaults to ``v_lo``: the state fixed)."""
        lo = np.atleast_1d(np.asarray(v_lo, float))
        hi = lo if v_hi is None else np.atleast_1d(np.asarray(v_hi, float))
        n = len(lo)
        rep = lambda a: np.tile(a, (n, 1))
        return (np.c_[lo, rep(self.control_lo), rep(self.event_lo)],
                np.c_[hi, rep(self.control_hi), rep(self.event_hi)])


def make_domain(model: StepModel, resolution: int, state_max: float | None = None) -> Domain:
    """Sample the (1-D) state box of ``model``; an unbounded box is cut at ``state_max``."""
    if len(model.state_names) != 1:
        raise ParameterError(f"{model.name}: the interval engine needs a one-dimensional state", parameter='model')
    if resolution < 3:
        raise ParameterError(f"resolution must be >= 3, got {resolution}", parameter='resolution', allowed='>= 3')
    lo, hi = model.state_box.lo[0], model.state_box.hi[0]
    # a default cap only for an unbounded end: a finite box is the model's own range, never cut by a name
    cap = ((DEFAULT_CAPS.get(model.state_names[0], math.inf) if not math.isfinite(hi) else math.inf)
           if state_max is None else float(state_max))
    if not math.isfinite(min(hi, cap)):
        raise ParameterError(f"{model.name}: the state range is unbounded; give state_max", parameter='model')
    if state_max is None and min(hi, cap) > MAX_STATE_RANGE and hasattr(model, "range_limit_error"):
        raise model.range_limit_error(MAX_STATE_RANGE)   # the model's own range: its limits say why
    if not (lo < cap and min(hi, cap) <= MAX_STATE_RANGE):
        raise ParameterError(f"state_max must be in ({lo:g}, {MAX_STATE_RANGE:g}], got {state_max}",
                             parameter='state_max', allowed=f'in ({lo:g}, {MAX_STATE_RANGE:g}]')
    hi = min(hi, cap)
    clo = np.array(model.control_box.lo, float)
    caps = {**NLP_CAPS, **getattr(model, "nlp_control_caps", lambda _: {})(hi)}
    chi = np.array([min(h, caps.get(n, h)) if n in caps and (not math.isfinite(h) or n not in NLP_CAPS) else h
                    for h, n in zip(model.control_box.hi, model.control_names)])
    for name, a, b in zip(model.control_names, clo, chi):
        if not a <= b:
            limit = f"{name}_min" if name in NLP_CAPS else name
            raise ParameterError(f"{limit} must be <= {b:g} (the end of the computed {name} range), got {a:g}",
                                 parameter=limit, allowed=f'<= {b:g} (the end of the computed {name} range)')
    _check_reach(model, lo, hi)
    note = (model.magnitude_note(hi, MAX_STEP_MAGNITUDE)
            if isinstance(model, StepModel) and model.own_closed_forms() else None)
    if note:
        raise ParameterError(note, parameter='model')
    seed_hi = np.array([h if math.isfinite(h) else DEFAULT_CAPS.get(n, 1.0)
                        for h, n in zip(chi, model.control_names)])
    ev = model.event_box
    return Domain(np.linspace(lo, hi, resolution), lo, hi, clo, chi, seed_hi,
                  np.array(ev.lo, float), np.array(ev.hi, float))


def _check_reach(model: StepModel, lo: float, hi: float) -> None:
    """Refuse a step-time limit that leaves only a sliver of the state range able to step.

    A model with ``stepping_reach()`` bounds, from its equations, the states from which any
    step meets its limits (V_1 lies in [lo, reach]).  Where that sliver is narrower than
    :data:`MIN_REACH` of the range, the regions are below what the NLPs resolve: every boundary
    problem fails and is retried point by point, for hours (ip2d at t_min = 19).  The message
    names the largest t_min that leaves a resolvable region (``t_min_for_reach``).
    """
    if not (isinstance(model, StepModel) and model.own_closed_forms()):
        return
    reach = model.stepping_reach()
    width = MIN_REACH * (hi - lo)
    if reach is None or reach - lo >= width:
        return
    t_ok = model.t_min_for_reach(lo + width) * (1 - 1e-3)   # rounded down: the value shown is allowed
    state = model.state_names[0]
    who = f"only {state} <= {reach:.3g} can" if reach > 0 else f"no {state} > 0 (in double precision) can"
    raise ParameterError(f"t_min must be <= {t_ok:.3g} with these limits, got {model.params.t_min:g}: {who} take "
                         f"a step that long ({model.reach_reason}), a sliver narrower than {MIN_REACH:g} of the "
                         f"computed range [{lo:g}, {hi:g}], below what the region NLPs resolve",
                         parameter='t_min', allowed=f'<= {t_ok:.3g} with these limits')


@dataclasses.dataclass(frozen=True)
class OneStepRegion:
    """Ĉ̄(T): its projection C(T) \\ ... onto the state axis and its extended regions per control."""

    projection: IntervalSet
    extended: dict[str, ExtendedRegion]


def seed_candidates(model: StepModel, domain: Domain, lo: float, hi: float, *,
                    points: int = 25, keep: int = 6) -> np.ndarray:
    """Feasible steps on a coarse (state × controls) grid whose successors come nearest [lo, hi]
    (in the model's encoding): starting points for the NLPs, best first."""
    axes = [np.linspace(domain.state_lo, domain.state_hi, points)]
    axes += [np.linspace(a, b, points) for a, b in zip(domain.control_lo, domain.seed_hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))
    res = model.step(grid[:, :1], grid[:, 1:], timing=False)
    enc = model.encode_state
    nxt = enc(res.next_state[:, 0])
    dist = np.maximum(enc(lo) - nxt, 0) + np.maximum(nxt - enc(hi), 0)
    dist = np.where(res.ok, dist, np.inf)
    order = np.argsort(dist, kind="stable")[:keep]
    return _with_events(grid, res)[order[np.isfinite(dist[order])]]


def _with_events(w: np.ndarray, res: Any) -> np.ndarray:
    """Decision vectors (state, control) completed by the events the numeric step found."""
    if res.events is None:
        return w
    ev = res.events.reshape(len(w), -1)
    return np.c_[w, np.where(np.isnan(ev), 0.0, ev)]   # no event (failed step): any start, clipped later


def one_step(nlp: BoundaryNLP, domain: Domain, target: IntervalSet,
             controls: tuple[str, ...] | None = None) -> OneStepRegion:
    """Compute Ĉ̄(target): the projection hull(s) and the control bands at the state samples."""
    model = nlp.model
    controls = model.control_names if controls is None else controls
    dim = nlp.dim
    samples = domain.samples
    ext = {k: ExtendedRegion.empty(k, samples, dim) for k in controls}
    projection = IntervalSet.empty()
    for a, b in target.intervals:
        lo_t, hi_t = np.array([a]), np.array([b])
        seeds = seed_candidates(model, domain, a, b)
        if len(seeds) == 0:
            seeds = np.r_[[domain.state_lo], domain.control_lo, 0.5 * (domain.event_lo + domain.event_hi)][None, :]
        (box_lo,), (box_hi,) = domain.decision_bounds(domain.state_lo, domain.state_hi)
        e = np.zeros(dim)
        e[0] = 1.0
        failures = nlp.log.failures
        swept = _sweep(nlp, domain, a, b, controls)
        w_lo, ok_lo = nlp.solve(e, box_lo, box_hi, lo_t, hi_t, seeds[0], seeds=seeds[1:],
                                purpose=f"hull min state, target [{a:.6g}, {b:.6g}]")
        w_hi, ok_hi = nlp.solve(-e, box_lo, box_hi, lo_t, hi_t, seeds[0], seeds=seeds[1:],
                                purpose=f"hull max state, target [{a:.6g}, {b:.6g}]")
        hull_failed = nlp.log.failures != failures
        if swept is not None and swept.found.any():
            # the outermost swept bands start a second pair (a hull NLP from the seeds can stop
            # short of states the sweep reached); the more extreme end is kept
            hit = np.flatnonzero(swept.found)
            first = swept.ends[controls[0]][0]
            for sign, start, best in ((1.0, first[hit[0]], (w_lo, ok_lo)), (-1.0, first[hit[-1]], (w_hi, ok_hi))):
                with nlp.log.second_start():
                    w2, ok2 = nlp.solve(sign * e, box_lo, box_hi, lo_t, hi_t, start,
                                        purpose=f"hull {'min' if sign > 0 else 'max'} state from the sweep, "
                                                f"target [{a:.6g}, {b:.6g}]")
                if not ok2[0]:   # the first start's answer stands
                    continue
                if not best[1][0] or sign * w2[0, 0] < sign * best[0][0, 0]:
                    best[0][:], best[1][:] = w2, ok2
        exact = bool(ok_lo[0] and ok_hi[0])
        if not exact:
            if not hull_failed or not HULL_FALLBACK:   # infeasible: no state reaches it
                continue
            # a hull NLP failed (not infeasible): take the hull from the samples instead of
            # dropping the piece, and say so in the log
            nlp.log.hull_fallbacks += 1
            if not ok_lo[0]:
                w_lo = np.r_[domain.state_lo, seeds[0][1:]][None, :]
            if not ok_hi[0]:
                w_hi = np.r_[domain.state_hi, seeds[0][1:]][None, :]
        v_lo, v_hi = float(w_lo[0, 0]), float(w_hi[0, 0])
        inside_hull = (samples >= v_lo) & (samples <= v_hi)
        if swept is not None:
            inside_hull |= swept.found   # a replayed band outside the hull: the hull NLP stopped short
            thin = np.flatnonzero(inside_hull & ~swept.found)
            if len(thin):   # bands thinner than the grid spacing (at the hull's ends): a finer sweep
                dense = _sweep(nlp, domain, a, b, controls, thin, points=DENSE * POINTS)
                assert dense is not None
                swept = swept.replaced(thin, dense)
        inside = np.flatnonzero(inside_hull)
        piece_mask = np.zeros(len(samples), bool)
        if len(inside):
            piece_mask = _bands_at(nlp, domain, ext, controls, inside, lo_t, hi_t,
                                   w_lo[0], w_hi[0], seeds, None if swept is None else swept.take(inside))
        piece = IntervalSet.from_mask(samples, piece_mask)
        if piece.is_empty:
            piece = IntervalSet([[v_lo, v_hi]]) if exact else piece
        else:  # exact outer ends from the hull NLPs; inner gaps at the sample resolution
            iv = piece.intervals.copy()
            if ok_lo[0]:
                iv[0, 0] = min(iv[0, 0], v_lo)
            if ok_hi[0]:
                iv[-1, 1] = max(iv[-1, 1], v_hi)
            piece = IntervalSet(iv)
        projection = projection.union(piece)
    return OneStepRegion(projection, ext)


def _swept(nlp: BoundaryNLP, domain: Domain) -> bool:
    """Whether the bands of ``nlp``'s model come from the sweep: the settings ask for it, the
    model has the structure, and the interval control is not pinned (p_max = 0: with a point
    target a band is a point in u, which no grid meets)."""
    return (nlp.settings.bands == "sweep" and sweepable(nlp.model)
            and bool(domain.control_lo[1] < domain.control_hi[1]))


DENSE = 16
"""Samples inside a projection hull where the sweep found no band are swept again on a grid
this many times finer (bands thinner than the grid spacing, near the hull's ends)."""


def _sweep(nlp: BoundaryNLP, domain: Domain, a: float, b: float, controls: tuple[str, ...],
           rows: np.ndarray | None = None, points: int = POINTS) -> SweptBands | None:
    """The sweep's bands at the samples ``rows`` (default: all) for the target [a, b]
    (``regions.sweep``, ``points`` grid points), their witnesses replayed (an end whose witness
    does not replay counts as not found); None where the settings or the model leave the bands
    to the NLPs."""
    model = nlp.model
    if not _swept(nlp, domain):
        return None
    v = domain.samples if rows is None else domain.samples[rows]
    swept = swept_bands(model, v, a, b, float(domain.control_lo[0]), float(domain.control_hi[0]),
                        controls, q_box=(float(domain.control_lo[1]), float(domain.control_hi[1])),
                        points=points)
    for w_min, ok_min, w_max, ok_max in swept.ends.values():
        for w, ok in ((w_min, ok_min), (w_max, ok_max)):
            ok[ok] = verify_points(model, w[ok], np.array([[a]]), np.array([[b]]), nlp.settings.verify_tol)
            w[~ok] = np.nan
    return swept


def _bands_at(nlp: BoundaryNLP, domain: Domain, ext: dict[str, ExtendedRegion],
              controls: tuple[str, ...], inside: np.ndarray, lo_t: np.ndarray, hi_t: np.ndarray,
              w_lo: np.ndarray, w_hi: np.ndarray, seeds: np.ndarray,
              swept: SweptBands | None = None) -> np.ndarray:
    """Band ends of every control at the samples ``inside``; unites them into ``ext`` in place.
    Ends the sweep ``swept`` (at the same samples) found are taken as they are; the others are
    solved by NLP.  Returns the mask of samples where a band was found."""
    model, dim = nlp.model, nlp.dim
    v = domain.samples[inside]
    n = len(v)
    span = max(w_hi[0] - w_lo[0], 1e-300)
    frac = ((v - w_lo[0]) / span)[:, None]
    guess = w_lo[None, :] * (1 - frac) + w_hi[None, :] * frac
    guess[:, 0] = v
    lbx, ubx = domain.decision_bounds(v)
    lo, hi = np.tile(lo_t, (n, 1)), np.tile(hi_t, (n, 1))
    found = np.zeros(len(domain.samples), bool)
    searched: dict[bytes, tuple[np.ndarray, _Candidates]] = {}   # per row set: discovery rows, candidates

    def extremise(rows: np.ndarray, c: np.ndarray, purpose: str) -> tuple[np.ndarray, np.ndarray]:
        """The NLPs at the samples ``rows`` (discovery samples among them, computed once per row set)."""
        key = rows.tobytes()
        if key not in searched:
            disc = _discovery_rows(len(rows))
            searched[key] = disc, _candidates(model, domain, v[rows][disc], lo_t, hi_t)
        disc, cand = searched[key]
        return _extremise(nlp, c, v[rows], lbx[rows], ubx[rows], lo[rows], hi[rows], guess[rows], seeds,
                          purpose, disc, cand)

    for name in controls:
        j = 1 + model.control_names.index(name)
        ends = []
        for sign in (1.0, -1.0):
            c = np.zeros(dim)
            c[j] = sign
            purpose = f"band {'min' if sign > 0 else 'max'} {name}"
            if swept is None:
                ends.append(extremise(np.arange(n), c, purpose))
                continue
            w, ok = (a.copy() for a in (swept.ends[name][:2] if sign > 0 else swept.ends[name][2:]))
            nlp.log.swept += int(ok.sum())
            rest = np.flatnonzero(~ok)
            if len(rest):   # not on the sweep's grid, or its witness does not replay: the NLPs
                nlp.log.sweep_fallbacks += len(rest)
                w[rest], ok[rest] = extremise(rest, c, purpose)
            ends.append((w, ok))
        (wmin, okmin), (wmax, okmax) = ends
        both = okmin & okmax
        bands = np.full((len(domain.samples), 1, 2), np.nan)
        wit = np.full((len(domain.samples), 1, 2, dim), np.nan)
        rows = inside[both]
        bands[rows, 0, 0], bands[rows, 0, 1] = wmin[both, j], wmax[both, j]
        wit[rows, 0, 0], wit[rows, 0, 1] = wmin[both], wmax[both]
        ext[name] = ext[name].union(ExtendedRegion(name, domain.samples, bands, wit))
        found[rows] = True
    return found


def _extremise(nlp: BoundaryNLP, c: np.ndarray, v: np.ndarray, lbx: np.ndarray,
               ubx: np.ndarray, lo: np.ndarray, hi: np.ndarray, guess: np.ndarray,
               seeds: np.ndarray, purpose: str, disc: np.ndarray, cand: _Candidates, *,
               starts_per_sample: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Minimise c·w at every state sample, guarding against local optima.

    A first batch starts from ``guess``.  Then a multi-start at the sparse subset ``disc`` of the
    samples ("discovery", from the control-grid steps ``cand`` at those samples) looks for better
    branches; where it finds one, its solution is carried to every sample (from the nearest
    discovery samples on both sides, then from each sample's neighbours), keeping whatever
    improves the objective.  Where it only solves samples the first batch left unsolved, those
    solutions go to their neighbours alone (a full sweep there found nothing in the IP, LIP and
    Ranger sets: bit-identical bands; a fifth fewer solves in the IP set).
    """
    n = len(v)
    w, ok = nlp.solve(c, lbx, ubx, lo, hi, guess, purpose=purpose)
    bad = np.flatnonzero(~ok)
    if len(bad) and ok.any():  # retry failures from the nearest solved neighbour
        good = np.flatnonzero(ok)
        near = good[np.abs(good[None, :] - bad[:, None]).argmin(1)]
        g2 = w[near].copy()
        g2[:, 0] = v[bad]
        w[bad], ok[bad] = nlp.solve(c, lbx[bad], ubx[bad], lo[bad], hi[bad], g2, seeds=seeds,
                                    purpose=f"{purpose} retry")
    obj = np.where(ok, w @ c, np.inf)

    def improve(cand_rows: np.ndarray, starts: np.ndarray, *, alone: bool = False) -> np.ndarray:
        """Solve the rows ``cand_rows`` from ``starts``; keep what improves; the mask of rows changed."""
        g = starts.copy()
        g[:, 0] = v[cand_rows]
        wc, okc = nlp.solve(c, lbx[cand_rows], ubx[cand_rows], lo[cand_rows], hi[cand_rows], g,
                            purpose=f"{purpose} branch", retry=False, batch=not alone)
        val = np.where(okc, wc @ c, np.inf)
        changed = np.zeros(n, bool)
        for k in np.flatnonzero(val < obj[cand_rows] - 1e-10):  # rows may repeat: keep the best
            r = cand_rows[k]
            if val[k] < obj[r] - 1e-10:
                w[r], ok[r], obj[r], changed[r] = wc[k], True, val[k], True
        return changed

    # discovery: at sparse samples, start from the control-grid points whose successors come
    # nearest the target and whose objective is most extreme
    if len(disc) == 0:
        return w, ok
    starts = _discovery_starts(cand, c, starts_per_sample)
    rows = np.repeat(disc, starts.shape[1])
    starts = starts.reshape(-1, starts.shape[-1])
    # a sample's bins may pick the same grid point twice: solve each distinct start once
    first = np.sort(np.unique(np.c_[rows, starts], axis=0, return_index=True)[1])
    rows, starts = rows[first], starts[first]
    unsolved = ~np.isfinite(obj)
    found = improve(rows, starts, alone=True)
    if not found.any():
        return w, ok
    before = w.copy()
    if (found & ~unsolved).any():
        # a better branch: carry it to every sample from the nearest discovery samples, then
        # from neighbours (the first round tries every row from each neighbour)
        for side in (np.searchsorted(disc, np.arange(n), side="right") - 1,
                     np.searchsorted(disc, np.arange(n), side="left")):
            src = disc[np.clip(side, 0, len(disc) - 1)]
            has = ok[src]
            if has.any():
                improve(np.flatnonzero(has), w[src[has]])
        sources = np.ones(n, bool)
    else:
        # discovery beat no solved sample (no better branch in sight); it only solved samples
        # that the first batch left unsolved (the IP's v0 = 0): their neighbours try them
        sources = found
    # neighbour rounds: each tries the rows whose neighbour changed since the last one (the
    # others would start where they started before)
    moved_since = {1: sources.copy(), -1: sources.copy()}
    for _ in range(3):
        changed = np.zeros(n, bool)
        for shift in (1, -1):
            src = np.clip(np.arange(n) - shift, 0, n - 1)
            has = ok[src] & (src != np.arange(n)) & moved_since[shift][src]
            moved_since[shift] = np.zeros(n, bool)
            if has.any():
                step = improve(np.flatnonzero(has), w[src[has]])
                changed |= step
                for s in moved_since.values():
                    s |= step
        if not changed.any():
            break
    moved = np.flatnonzero(ok & np.any(w != before, axis=1))
    if len(moved):  # polish: exploration may accept feasible points that are not yet optimal
        wp, okp = nlp.solve(c, lbx[moved], ubx[moved], lo[moved], hi[moved], w[moved],
                            purpose=f"{purpose} polish")
        keep = okp & (wp @ c <= obj[moved] + 1e-12)
        w[moved[keep]] = wp[keep]
    return w, ok


DISCOVERY_POINTS = 8
"""Samples of a band at which the extremisations look for other branches (evenly spread)."""


def _discovery_rows(n: int, points: int = DISCOVERY_POINTS) -> np.ndarray:
    """The discovery samples among ``n``: ``points`` evenly spread indices (fewer if n is small)."""
    return np.unique(np.linspace(0, n - 1, min(n, points)).round().astype(int)) if n else np.zeros(0, int)


@dataclasses.dataclass(frozen=True)
class _Candidates:
    """Steps from the discovery samples' states over a grid of the controls, shared by every
    objective of a band: their decision vectors ``w`` (samples, grid, dim; with the events), the
    grid ``ctrl`` and the distance ``dist`` of their successors from the target (inf where the
    step fails)."""

    w: np.ndarray
    ctrl: np.ndarray
    dist: np.ndarray


def _candidates(model: StepModel, domain: Domain, v: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                *, points: int = 41) -> _Candidates:
    """The control-grid steps from the states ``v`` and their successors' distance from [lo, hi]."""
    axes = [np.linspace(a, b, points) for a, b in zip(domain.control_lo, domain.seed_hi)]
    ctrl = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))
    m = len(ctrl)
    w = np.c_[np.repeat(v, m), np.tile(ctrl, (len(v), 1))]
    res = model.step(w[:, :1], w[:, 1:], timing=False)
    w = _with_events(w, res)
    enc = model.encode_state
    nxt = enc(res.next_state[:, 0])
    lo, hi = np.ravel(lo), np.ravel(hi)
    dist = np.maximum(enc(lo) - nxt, 0) + np.maximum(nxt - enc(hi), 0)
    dist = np.where(res.ok, dist, np.inf).reshape(len(v), m)
    return _Candidates(w.reshape(len(v), m, -1), ctrl, dist)


def _discovery_starts(cand: _Candidates, c: np.ndarray, k: int, *,
                      near_fraction: float = 0.05) -> np.ndarray:
    """For each discovery sample, ``k`` starting points (shape (samples, k, dim)): among the
    feasible control-grid points, the ``near_fraction`` whose successors come nearest the target,
    binned by a control that the objective does not weigh, and the one with the lowest c·w in each bin."""
    ctrl, dist = cand.ctrl, cand.dist
    n_v, m = dist.shape
    obj = (cand.w.reshape(n_v * m, -1) @ c).reshape(n_v, m)   # as one flat product (bit-stable)
    out = np.repeat(cand.w[:, :1], k, axis=1).copy()
    n_near = max(k, int(near_fraction * m))
    for i in range(n_v):
        finite = np.flatnonzero(np.isfinite(dist[i]))
        if len(finite) == 0:
            out[i] = cand.w[i, np.linspace(0, m - 1, k).astype(int)]
            continue
        near = finite[np.argsort(dist[i, finite], kind="stable")[:n_near]]
        # bin the near points by a control the objective does not weigh; the best of each bin
        # gives starts in different basins
        free = [d for d in range(ctrl.shape[1]) if c[1 + d] == 0] or [0]
        key = ctrl[near, free[0]]
        edges = np.quantile(key, np.linspace(0, 1, k + 1))
        picks = []
        for b in range(k):
            inbin = near[(key >= edges[b]) & (key <= edges[b + 1])]
            if len(inbin):
                picks.append(inbin[np.argmin(obj[i, inbin])])
        picks = np.r_[picks, np.full(k - len(picks), near[np.argmin(obj[i, near])])].astype(int)
        out[i] = cand.w[i, picks[:k]]
    return out


def close_gaps(nlp: BoundaryNLP, domain: Domain, region: ExtendedRegion, target: IntervalSet,
               *, tol: float = 1e-9) -> ExtendedRegion:
    """Check every gap between two bands of ``region`` (an extended region of ``target``): from
    the upper band's lower-end witness minimise the control inside the gap, and from the lower
    band's upper-end witness maximise it, with the successor in each interval of ``target``.
    Where the solutions cross the gap it was an artifact of local optima at band ends and the
    bands merge; otherwise the band ends move to what the solver reached.
    """
    model, dim = nlp.model, nlp.dim
    j = 1 + model.control_names.index(region.control)
    bands = region.bands.copy()
    wit = None if region.witnesses is None else region.witnesses.copy()
    for i in np.flatnonzero(region.n_bands > 1):
        v = region.v0[i]
        for k in range(region.bands.shape[1] - 1):
            g_lo, g_hi = bands[i, k, 1], bands[i, k + 1, 0]
            if np.isnan(g_lo) or np.isnan(g_hi) or g_hi <= g_lo:
                continue
            (lbx,), (ubx,) = domain.decision_bounds(v)
            lbx[j], ubx[j] = g_lo, g_hi
            for sign, start in ((1.0, None if wit is None else wit[i, k + 1, 0]),
                                (-1.0, None if wit is None else wit[i, k, 1])):
                if start is None or np.isnan(start).any():
                    continue
                c = np.zeros(dim)
                c[j] = sign
                for a, b in target.intervals:
                    w, ok = nlp.solve(c, lbx, ubx, [a], [b], start, purpose="gap check")
                    if not ok[0]:
                        continue
                    u = w[0, j]
                    if sign > 0 and u < bands[i, k + 1, 0]:
                        bands[i, k + 1, 0] = u
                        if wit is not None:
                            wit[i, k + 1, 0] = w[0]
                    if sign < 0 and u > bands[i, k, 1]:
                        bands[i, k, 1] = u
                        if wit is not None:
                            wit[i, k, 1] = w[0]
    merged = ExtendedRegion(region.control, region.v0, bands, wit)
    # re-normalise: overlapping or touching bands merge
    merged = merged.union(ExtendedRegion.empty(region.control, region.v0,
                                               None if wit is None else dim), gap=tol)
    if _swept(nlp, domain):
        # the sweep's ends are global on its grid and exact: a dip there is the band's shape,
        # and an NLP from a neighbour only "improves" it within the constraint tolerance
        return merged
    return _repair_dips(nlp, domain, merged, target)


def _repair_dips(nlp: BoundaryNLP, domain: Domain, region: ExtendedRegion, target: IntervalSet,
                 *, passes: int = 10) -> ExtendedRegion:
    """Outer band ends that are worse than the mean of both neighbours (a dip) are re-solved from
    the neighbours' witnesses against the whole target; improvements are kept and passed on."""
    if region.witnesses is None or len(region.v0) < 3:
        return region
    model, dim = nlp.model, nlp.dim
    j = 1 + model.control_names.index(region.control)
    bands, wit = region.bands.copy(), region.witnesses.copy()
    single = region.n_bands == 1
    for end, sign in ((0, 1.0), (1, -1.0)):      # lower ends are minimised, upper ends maximised
        c = np.zeros(dim)
        c[j] = sign
        for _ in range(passes):
            e = sign * bands[:, 0, end]
            mid = 0.5 * (e[:-2] + e[2:])
            dip = np.flatnonzero(single[1:-1] & single[:-2] & single[2:] & (e[1:-1] > mid + 1e-9)) + 1
            if len(dip) == 0:
                break
            improved = False
            candidates = (0.5 * (wit[dip - 1, 0, end] + wit[dip + 1, 0, end]),
                          wit[dip - 1, 0, end], wit[dip + 1, 0, end])
            for start_points in candidates:     # between both neighbours, then each of them
                starts = start_points.copy()
                starts[:, 0] = region.v0[dip]
                lbx, ubx = domain.decision_bounds(region.v0[dip])
                for a, b in target.intervals:
                    w, ok = nlp.solve(c, lbx, ubx, np.full((len(dip), 1), a), np.full((len(dip), 1), b),
                                      starts, purpose="dip repair", batch=len(dip) > 16)
                    better = ok & (sign * w[:, j] < sign * bands[dip, 0, end] - 1e-12)
                    rows = dip[better]
                    bands[rows, 0, end], wit[rows, 0, end] = w[better, j], w[better]
                    improved |= bool(better.any())
            if not improved:
                break
    return ExtendedRegion(region.control, region.v0, bands, wit)
