"""When a region sequence has reached its limit, and how well its limit is known.

A sequence X_1, X_2, ... (C_n growing, V_n shrinking) names its ∞-step set X_∞ only when one of
these holds (the statuses of :class:`SequenceLimit`):

``"converged"``
    the sequence is stationary: X_{m+1} = X_m end by end from some m on, either exactly (to the
    ends' accuracy: the engine stops stepping only there) or within the tolerance
    :func:`stationary_tolerance` (relative to the narrowest piece, never absolute, so a set
    narrower than the tolerance is not swallowed) with a tail bound d ρ/(1 - ρ) of its last
    changes inside :data:`EXTRAPOLATION_RTOL` of the width (a slow tail within the tolerance
    may still move far: it is otherwise not known);
``"extrapolated"``
    the ends move geometrically and the model is verified on the sequence itself: three
    consecutive ratios of end differences agree in the latest window that still moves, and
    every later set follows the prediction (Koolen's d_N of the capture model, the LIP's ends
    near eq. 4.23), so X_∞'s ends are the geometric limit, with an error bound from the spread
    of the ratios and the ends' accuracy; accepted where that bound is within
    :data:`EXTRAPOLATION_RTOL` of the set's width.  A verified window is evidence, not proof (a
    bottleneck of the dynamics can mimic one): ``n_max="auto"`` never stops on it;
``"bounded"``
    an inner and an outer bound close it: C_n ⊂ C_∞ ⊂ V_∞ ⊂ V_m for a target that is itself
    viable, so C_n = V_m (within the tolerance) proves C_∞ = V_∞ = C_n (:func:`paired_limits`).

Otherwise the status is ``"not_converged"``: ``set`` is ``None`` and the result carries what is
proved, an inner bound (the last C_n) and an outer bound (the last V_m, or the computed state
range).  A sequence whose self-checks failed, or that reached the cut of an unbounded state
range, is not converged whatever its sets do.  Every measure built on X_∞ (μ(C_2)/μ(C_∞), μ(V_∞ \\ C_∞)) is then undefined, and says why.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from .sets import IntervalSet

__all__ = ["SequenceLimit", "stationary_tolerance", "is_stationary", "geometric_limit", "sequence_limit",
           "paired_limits", "exact_tolerance", "RATIO_MAX", "RATIO_SPREAD", "EXTRAPOLATION_RTOL", "END_ACCURACY"]

Status = Literal["converged", "extrapolated", "bounded", "not_converged"]

RATIO_MAX = 0.95
"""The largest ratio of consecutive end differences a geometric tail may have: beyond it the
tail's sum (1/(1 - ρ) times the last difference) amplifies any error in ρ by more than 20, and
algebraic growth (√n, whose ratios creep up to 1) is not told apart from a slow geometric one."""

RATIO_SPREAD = 0.02
"""How far the last three ratios may differ, relative to 1 - ρ (a geometric tail has one ratio;
algebraic growth changes 1 - ρ by ~1/n per step, 5% at n = 20)."""

EXTRAPOLATION_RTOL = 1e-4
"""The largest error bound of an accepted extrapolation, relative to the set's width (and at
least the stationarity tolerance): the LIP with t_st >= 0.5 has ratios 0.7849..0.7855 at n = 20,
its C_∞ end bounded to 5e-5."""

END_ACCURACY = 1e-7
"""The absolute accuracy of a set end found by the boundary NLPs: the replay tolerance of an
accepted point (:class:`~gaitsynth.regions.nlp.NLPSettings` ``verify_tol``; the ends of Koolen's
capture regions come out 1.4e-8 outside the closed form, the error adding up over the steps)."""


@dataclasses.dataclass(frozen=True)
class SequenceLimit:
    """What is known of X_∞ after n steps.

    Attributes
    ----------
    status : {"converged", "extrapolated", "bounded", "not_converged"}
        How the limit is known (module docstring); ``"not_converged"``: it is not.
    set : IntervalSet or None
        X_∞ where it is known, ``None`` otherwise.
    error : float
        A bound on the Hausdorff distance of ``set`` to X_∞ (the tolerance for a stationary
        sequence, the tail bound of an extrapolation, the gap of the closing bounds); NaN when
        the limit is not known.
    inner, outer : IntervalSet or None
        Sets proved to lie inside / to contain X_∞ (``None``: no such bound is known).
    n : int
        The last index computed.
    at : int or None
        The first m with X_m = X_∞ (stationary sequences), ``None`` otherwise.
    reason : str
        One line saying how the limit is known, or why it is not.
    """

    status: Status
    set: IntervalSet | None
    error: float
    inner: IntervalSet | None
    outer: IntervalSet | None
    n: int
    at: int | None
    reason: str

    @property
    def known(self) -> bool:
        """Whether X_∞ is known (stationary, extrapolated with its bound, or closed by bounds)."""
        return self.set is not None

    def to_json(self) -> dict[str, object]:
        """The limit as plain JSON data (sets as lists of [lo, hi])."""
        def listed(s: IntervalSet | None) -> list[list[float]] | None:
            return None if s is None else s.to_list()
        return {"status": self.status, "set": listed(self.set),
                "error": None if not np.isfinite(self.error) else float(self.error),
                "inner": listed(self.inner), "outer": listed(self.outer), "n": self.n, "at": self.at,
                "reason": self.reason}


def stationary_tolerance(a: IntervalSet, b: IntervalSet, tol: float) -> float:
    """The largest change between consecutive sets a and b that counts as none: ``tol`` times
    the narrowest piece's width (so a set narrower than ``tol`` is still resolved, and a narrow
    piece beside a wide one is not swallowed), with a floor of a few rounding errors of the ends
    (so two equal sets compare equal)."""
    widths, ends = [], [0.0]
    for s in (a, b):
        if not s.is_empty:
            widths += [float(hi - lo) for lo, hi in s.intervals]
            ends += [float(np.max(np.abs(s.intervals)))]
    return max(tol * (min(widths) if widths else 0.0), 64 * np.finfo(float).eps * max(ends))


def exact_tolerance(a: IntervalSet, b: IntervalSet, accuracy: float) -> float:
    """The largest change that is no change at all to the ends' accuracy (the engine stops
    stepping a sequence only there: a change within :func:`stationary_tolerance` may be a slow
    tail that still moves far)."""
    return max(accuracy, stationary_tolerance(a, b, 0.0))


def is_stationary(a: IntervalSet, b: IntervalSet, tol: float, *, floor: float = 0.0) -> bool:
    """X_{n+1} = X_n end by end: the same pieces, each end within :func:`stationary_tolerance`
    (or ``floor``, if larger); both empty counts as equal."""
    if a.is_empty or b.is_empty:
        return a.is_empty and b.is_empty
    if len(a.intervals) != len(b.intervals):
        return False
    return bool(np.max(np.abs(a.intervals - b.intervals)) <= max(stationary_tolerance(a, b, tol), floor))


def geometric_limit(ends: np.ndarray, *, accuracy: float = END_ACCURACY) -> tuple[float, float] | None:
    """The limit of a sequence of end points whose differences shrink geometrically, and a
    bound on its error; ``None`` unless the geometric model is verified on the sequence.

    The last four differences d_k = e_{k+1} - e_k must have one sign and exceed the NLP's
    accuracy, and their three ratios ρ_k = d_{k+1}/d_k must lie in (0, RATIO_MAX] and agree
    (1 - ρ within RATIO_SPREAD of each other, relatively).  The limit is e_N + d_N ρ/(1 - ρ)
    with the last ratio ρ; the bound spans the tail sums of ratios widened by the observed
    spread on both sides, plus the ends' accuracy.

    Parameters
    ----------
    ends : ndarray
        e_0, ..., e_N (at least five terms).
    accuracy : float
        Absolute accuracy of each end.

    Returns
    -------
    (limit, error) or None
    """
    e = np.asarray(ends, float)
    if len(e) < 5 or not np.isfinite(e[-5:]).all():
        return None
    d = np.diff(e[-5:])
    if not (np.all(d > 0) or np.all(d < 0)) or np.min(np.abs(d)) <= 100 * accuracy:
        return None
    rho = d[1:] / d[:-1]
    if not (np.all(rho > 0) and np.all(rho <= RATIO_MAX)):
        return None
    gap = 1 - rho
    if (gap.max() - gap.min()) > RATIO_SPREAD * gap.min():
        return None
    spread = float(rho.max() - rho.min())
    hi, lo = min(float(rho.max()) + spread, RATIO_MAX), max(float(rho.min()) - spread, 0.0)
    tail = lambda r: r / (1 - r)
    last = float(rho[-1])
    limit = float(e[-1] + d[-1] * tail(last))
    error = abs(float(d[-1])) * (tail(hi) - tail(lo)) + accuracy * (1 + tail(hi))
    return limit, error


def _window_fit(window: np.ndarray, accuracy: float) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Every end column of five consecutive sets (rows) extrapolated: (limits, ratios, error)."""
    limits, ratios, error = np.empty(window.shape[1]), np.zeros(window.shape[1]), 0.0
    for j in range(window.shape[1]):
        col = window[:, j]
        if np.ptp(col) <= 64 * np.finfo(float).eps * max(1.0, float(np.max(np.abs(col)))):   # an end that does not move
            limits[j] = col[-1]
            continue
        fit = geometric_limit(col, accuracy=accuracy)
        if fit is None:
            return None
        limits[j], err = fit
        d = np.diff(col)
        ratios[j] = d[-1] / d[-2]
        error = max(error, err)
    return limits, ratios, error


def _extrapolated(sets: list[IntervalSet], grows: bool, domain: tuple[float, float],
                  accuracy: float) -> tuple[IntervalSet, float] | None:
    """The sets' limit from the latest five consecutive sets of one piece count that still move
    beyond the ends' noise floor, where every end has a verified geometric tail
    (:func:`geometric_limit`) and every later set follows the geometric prediction (within the
    bound and the ends' accuracy); the limit must contain the last set (C_n grow) or lie inside
    it (V_n shrink) and stay inside the computed state range.  A latest window that is not
    geometric decides: no earlier window overrides it."""
    if len(sets) < 5 or any(s.is_empty for s in sets[-1:]):
        return None
    count = len(sets[-1].intervals)
    for stop in range(len(sets), 4, -1):
        window = sets[stop - 5:stop]
        if any(s.is_empty or len(s.intervals) != count for s in window):
            break
        ends = np.stack([s.intervals.ravel() for s in window])
        if np.all(np.abs(ends[-1] - ends[-2]) <= 100 * accuracy):   # below the noise floor: no ratio here, look earlier
            continue
        fit = _window_fit(ends, accuracy)
        if fit is None:                 # the latest informative window is not geometric: it decides
            return None
        limits, rho, error = fit
        later = [s.intervals.ravel() for s in sets[stop:]]
        if any(len(e) != len(limits) for e in later):
            return None
        step, base, ok = ends[-1] - ends[-2], ends[-1], True
        for k, e in enumerate(later, start=1):      # e_k = e_0 + d ρ (1 - ρ^k) / (1 - ρ)
            predicted = base + np.where(rho > 0, step * rho * (1 - rho ** k) / np.where(rho > 0, 1 - rho, 1), 0.0)
            ok = ok and bool(np.all(np.abs(e - predicted) <= error + accuracy * (k + 1)))
        if not ok:
            return None
        lo_end, hi_end = limits[0::2], limits[1::2]
        last = sets[-1].intervals
        outward = bool((lo_end <= last[:, 0] + accuracy).all() and (hi_end >= last[:, 1] - accuracy).all())
        inward = bool((lo_end >= last[:, 0] - accuracy).all() and (hi_end <= last[:, 1] + accuracy).all())
        if not (outward if grows else inward) or lo_end.min() < domain[0] - accuracy or hi_end.max() > domain[1] + accuracy:
            return None
        if (hi_end < lo_end).any() or (lo_end[1:] <= hi_end[:-1]).any():   # pieces would cross
            return None
        lo_end, hi_end = np.maximum(lo_end, domain[0]), np.minimum(hi_end, domain[1])
        return IntervalSet(np.stack([lo_end, hi_end], axis=1)), error
    return None


def _tail_error(sets: list[IntervalSet], at: int, accuracy: float, *, still: float | None = None) -> float:
    """A bound on how far X_∞ lies from X_{at+1} where X_{at+1} = X_at only within the tolerance:
    the tail sum d ρ/(1 - ρ) of each end's last change d with the ratio ρ of its last two changes
    (an end that did not move by more than ``still``, default the accuracy: the ends' accuracy);
    NaN where a change does not shrink."""
    if at < 1 or at + 1 >= len(sets) or len({len(sets[k].intervals) for k in (at - 1, at, at + 1)}) != 1:
        return float("nan")
    e = np.stack([sets[k].intervals.ravel() for k in (at - 1, at, at + 1)])
    d1, d2 = e[1] - e[0], e[2] - e[1]
    out = accuracy
    for a, b in zip(d1, d2):
        if abs(b) <= (accuracy if still is None else still):
            continue
        rho = b / a if a != 0 else np.inf
        if not 0 < rho < 1:
            return float("nan")
        out = max(out, abs(b) * rho / (1 - rho) + accuracy)
    return float(out)


def _exact_error(sets: list[IntervalSet], accuracy: float) -> float:
    """The error of a sequence that stopped changing to the ends' accuracy: that accuracy where
    its last move was a jump (finite convergence), else the tail of moves below the accuracy
    (:func:`_tail_error` at the last move; 1/(1 - RATIO_MAX) times the accuracy where the moves
    do not shrink)."""
    moved = [k for k in range(1, len(sets)) if not is_stationary(sets[k - 1], sets[k], 0.0)]
    if not moved:
        return accuracy
    m = moved[-1]
    if m < 2 or not is_stationary(sets[m - 1], sets[m], 0.0, floor=exact_tolerance(sets[m - 1], sets[m], accuracy)):
        return accuracy                       # a jump, then nothing: the fixed point itself
    tail = _tail_error(sets, m - 1, accuracy, still=0.0)
    return tail if np.isfinite(tail) else accuracy / (1 - RATIO_MAX)


def sequence_limit(sets: list[IntervalSet], kind: str, tol: float, *, domain: tuple[float, float],
                   truncated: bool = False, extrapolate: bool = True, accuracy: float = END_ACCURACY,
                   cell: float = 0.0, unsound: str = "") -> SequenceLimit:
    """What one sequence tells of its limit on its own (module docstring).

    Parameters
    ----------
    sets : list of IntervalSet
        X_0, ..., X_n.
    kind : {"controllable", "viable", "strict"}
        C_n grow (the last is an inner bound), V_n shrink (the last is an outer bound); strict
        sets are not nested (no bound).
    tol : float
        The relative stationarity tolerance (:func:`stationary_tolerance`).
    domain : (float, float)
        The computed state range (an outer bound of any set, and a bound on extrapolation).
    truncated : bool
        The sets reached the cut of an unbounded state range (they may grow on).
    extrapolate : bool
        Whether ends may be extrapolated (exact NLP ends; ``False`` for the grid engine, whose
        ends are quantised to a cell).
    accuracy : float
        The absolute accuracy of the ends (the NLPs' replay tolerance).
    cell : float
        The ends' quantum (the grid engine's state spacing; 0 for the NLPs): a grid sequence's
        limit is the grid's fixed point, its error one cell per step to it (each step's preimage
        may lose a cell; an estimate, not a proved bound).
    unsound : str
        Why the sets themselves are in doubt (failed solves or self-checks; empty: none): the
        limit is then not known.

    Returns
    -------
    SequenceLimit
        ``"converged"`` where X_{m+1} = X_m from some m on, exactly (to ``accuracy``) or within
        ``tol`` with a tail bound (:func:`_tail_error`) inside :data:`EXTRAPOLATION_RTOL` of the
        width; ``"extrapolated"`` for a verified geometric tail; else ``"not_converged"``.
    """
    n = len(sets) - 1
    last = sets[-1]
    grows = kind == "controllable"
    inner = last if grows else None
    outer = last if kind == "viable" else (IntervalSet([list(domain)]) if grows else None)
    sym = {"controllable": "C", "viable": "V"}.get(kind, "Ĉ")
    if truncated:
        return SequenceLimit("not_converged", None, float("nan"), inner, None, n, None,
                             f"the sets reached the end of the computed state range ({domain[1]:g}) at n = {n}: "
                             "they may grow on (raise state_max)")
    if unsound:
        return SequenceLimit("not_converged", None, float("nan"), inner, outer, n, None, unsound)
    width = (last.bounds[1] - last.bounds[0]) if not last.is_empty else 0.0
    at = next((m for m in range(n) if all(is_stationary(sets[k], sets[k + 1], tol) for k in range(m, n))), None)
    fit = _extrapolated(sets[1:], grows, domain, accuracy) if extrapolate and kind != "strict" else None
    if fit is not None:
        limit, error = fit
        error = max(error, cell)
        if error <= max(stationary_tolerance(limit, last, tol), EXTRAPOLATION_RTOL * (limit.bounds[1] - limit.bounds[0])):
            return SequenceLimit("extrapolated", limit, error, inner, outer, n, at,
                                 f"geometric tail verified on five consecutive sets; the ends extrapolated to within {error:.2g}")
    if at is not None and at < n:
        exact = is_stationary(sets[n - 1], sets[n], 0.0, floor=exact_tolerance(sets[n - 1], sets[n], accuracy))
        grid = cell * (at + 1)
        error = max(_exact_error(sets, accuracy) if exact else _tail_error(sets, n - 1, accuracy), grid)
        if exact or (np.isfinite(error) and error <= max(stationary_tolerance(last, last, tol), EXTRAPOLATION_RTOL * width)):
            how = ("exactly: the grid's fixed point, its ends within a cell per step" if cell
                   else "exactly" if exact else f"within {tol:g} of the narrowest piece")
            return SequenceLimit("converged", last, error, inner, outer, n, at,
                                 f"{sym}_{at + 1} = {sym}_{at} {how}; X_∞ within {error:.2g}".replace("X", sym))
        return SequenceLimit("not_converged", None, float("nan"), inner, outer, n, None,
                             f"the changes fell within the tolerance at n = {at} but the tail before them shrinks too "
                             "slowly to bound (raise n_max or use n_max='auto')")
    return SequenceLimit("not_converged", None, float("nan"), inner, outer, n, None,
                         f"still changing at n_max = {n} (no stationary tail, no verified geometric tail)")


def paired_limits(controllable: SequenceLimit, viable: SequenceLimit, tol: float, *,
                  target_viable: bool) -> tuple[SequenceLimit, SequenceLimit]:
    """Both limits with the bounds the other sequence proves: for a viable target (one inside V_∞,
    e.g. a gait that repeats itself) C_n ⊂ C_∞ ⊂ V_∞ ⊂ V_m, so the last V_m bounds C_∞ from
    outside and the last C_n bounds V_∞ from inside; where they meet (within the tolerance) both
    limits are known (status ``"bounded"``).  Without a viable target the limits are returned
    as they are."""
    if not target_viable:
        return controllable, viable
    c_in = controllable.set if controllable.known else controllable.inner
    v_out = viable.set if viable.known else viable.outer
    if c_in is None or v_out is None:
        return controllable, viable
    c_outer = v_out if controllable.outer is None or v_out.measure <= controllable.outer.measure else controllable.outer
    c, v = dataclasses.replace(controllable, outer=c_outer), dataclasses.replace(viable, inner=c_in)
    if not c.known and is_stationary(c_in, v_out, tol):
        gap = c_in.hausdorff(v_out)
        c = dataclasses.replace(c, status="bounded", set=c_in, error=gap,
                                reason=f"C_{c.n} meets the outer bound V_{viable.n} ⊃ V_∞ ⊃ C_∞ (gap {gap:.2g})")
    if not v.known and is_stationary(c_in, v_out, tol):
        gap = c_in.hausdorff(v_out)
        v = dataclasses.replace(v, status="bounded", set=v_out, error=gap,
                                reason=f"V_{viable.n} meets the inner bound C_{controllable.n} ⊂ C_∞ ⊂ V_∞ (gap {gap:.2g})")
    return c, v
