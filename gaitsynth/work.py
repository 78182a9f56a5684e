"""How much work this process has done: NLP solves and model steps simulated.

The benchmarks report these next to the seconds (a faster run that does less work is a different
claim from a faster solver).  Counted where the work happens: every IPOPT/SQP call of the
boundary, multi-step and stepping-stone NLPs (one per point of a batched solve) and every step
evaluated by a model's ``step`` (one per state-control pair).  Per process: an executor's workers
count their own.
"""

from __future__ import annotations

__all__ = ["add", "counts"]

_COUNTS = {"nlp_solves": 0, "simulations": 0}


def add(kind: str, n: int = 1) -> None:
    """Count ``n`` more of ``kind`` (``"nlp_solves"`` or ``"simulations"``)."""
    _COUNTS[kind] += int(n)


def counts() -> dict[str, int]:
    """The counts so far in this process (a copy)."""
    return dict(_COUNTS)
