"""Claim measures of thesis Sec. 2.3: two-step controllability (Claim B) and viable-is-controllable
(Claim A), on computed region sequences."""

from __future__ import annotations

from .sequences import RegionSequence

__all__ = ["two_step_ratio", "extended_area_ratios", "viable_not_controllable"]


def two_step_ratio(seq: RegionSequence) -> float:
    """μ(C_2) / μ(C_∞) (Claim B); NaN when μ(C_∞) = 0, or when C_∞ is not known
    (:attr:`RegionSequence.limit`; a sequence still changing at n_max)."""
    if not seq.limit.known:
        return float("nan")
    total = seq.infinity.measure
    return seq.sets[min(2, seq.n)].measure / total if total > 0 else float("nan")


def extended_area_ratios(seq: RegionSequence, control: str) -> dict[str, float]:
    """μ(C̄_n^u) / μ(C̄_∞^u) for n = 1..N, keyed "1", "2", ... and "inf"."""
    regions = seq.extended[control]
    total = regions[-1].measure  # type: ignore[union-attr]
    out = {str(n): (r.measure / total if total > 0 else float("nan"))
           for n, r in enumerate(regions) if r is not None}
    out["inf"] = 1.0 if total > 0 else float("nan")
    return out


def viable_not_controllable(viable: RegionSequence, controllable: RegionSequence) -> float:
    """μ(V_∞ \\ C_∞) (Claim A: small when viable is controllable); NaN when either limit is not
    known."""
    if not (viable.limit.known and controllable.limit.known):
        return float("nan")
    return viable.infinity.difference(controllable.infinity).measure
