"""Claims of the reproduction report: a statement, the value it cites, our computed value, and a
status that follows from the numbers and the claim's stated comparison, never set by hand.

* ``thesis`` is the cited value as printed (a string: its printed precision sets the default
  tolerance, half a unit of the last printed digit) or a count (an int, compared exactly).  A
  wider tolerance must say why (``basis``).
* ``comparison`` is what the source states: ``"equal"``, ``"at_most"`` (the source gives an upper
  bound, e.g. "ν < 0.62") or ``"at_least"`` (a lower bound).
* An explanation is a template formatted with computed values (``explain`` and ``values``);
  a claim that differs without one gets a generated explanation from its numbers.
* ``source`` names whose number it is when not the thesis' own (e.g. Garcia et al. as cited).

Checks (statements true by construction, such as a fixed point computed as one) are
:class:`Check` rows, reported separately and not counted as claims.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

__all__ = ["Claim", "Check", "claim", "check", "StudyOutput", "printed_precision", "status_of"]

Status = Literal["reproduced", "differs", "new"]
Comparison = Literal["equal", "at_most", "at_least"]
COMPARISON_TEXT = {"equal": "= {thesis} ± {tol}", "at_most": "<= {thesis} + {tol}", "at_least": ">= {thesis} - {tol}"}


def printed_precision(text: str) -> float:
    """Half a unit of the last printed digit of a number as printed ("0.82" -> 0.005, "1" -> 0.5)."""
    t = text.strip().lstrip("+-")
    mantissa = t.lower().split("e")[0]
    exponent = int(t.lower().split("e")[1]) if "e" in t.lower() else 0
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 0.5 * 10.0 ** (exponent - decimals)


def status_of(thesis: float | None, ours: float, comparison: Comparison, tolerance: float | None) -> Status:
    """The status a claim's numbers give (the rule :func:`claim` applies; tests re-apply it)."""
    if thesis is None:
        return "new"
    if tolerance is None or not math.isfinite(ours):
        return "differs"
    if comparison == "equal":
        ok = abs(ours - thesis) <= tolerance
    elif comparison == "at_most":
        ok = ours <= thesis + tolerance
    else:
        ok = ours >= thesis - tolerance
    return "reproduced" if ok else "differs"


@dataclasses.dataclass(frozen=True, kw_only=True)
class Claim:
    """One quantitative statement with its computed status (see the module docstring)."""

    id: str
    section: str
    description: str
    thesis: float | None
    thesis_text: str | None
    ours: float
    comparison: Comparison
    tolerance: float | None
    basis: str
    status: Status
    explanation: str
    template: str
    values: dict[str, float]
    source: str

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Check:
    """A consistency check of the computation (true by construction when the code is right)."""

    id: str
    description: str
    value: float
    tolerance: float
    passed: bool

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def check(id: str, description: str, value: float, tol: float) -> Check:
    """A check that ``|value| <= tol``."""
    return Check(id=id, description=description, value=float(value), tolerance=float(tol),
                 passed=bool(math.isfinite(value) and abs(value) <= tol))


def claim(id: str, section: str, description: str, thesis: str | int | None, ours: float, *,
          tol: float | None = None, basis: str | None = None, rel: bool = False,
          comparison: Comparison = "equal", explain: str = "", values: dict[str, float] | None = None,
          source: str = "thesis") -> Claim:
    """Build a claim whose status follows from the numbers (module docstring).

    ``thesis``: the cited value as printed (str), a count (int), or None for a new result.
    ``tol`` widens (or sets) the tolerance and needs ``basis``; with ``rel`` it is relative.
    ``explain``: a template formatted with ``values`` and {ours}, {thesis}, {tol}.
    """
    ours_f = float(ours)
    if isinstance(thesis, bool):
        raise TypeError("thesis must be a printed number, a count or None")
    if thesis is None:
        value, text, tolerance = None, None, None if tol is None else float(tol)
        why = basis or ""
    elif isinstance(thesis, int):
        value, text = float(thesis), str(thesis)
        tolerance = float(tol) if tol is not None else 0.0
        why = basis or "an exact count"
    else:
        value, text = float(thesis), thesis
        if tol is None:
            tolerance, why = printed_precision(thesis), "printed precision (half a unit of the last digit)"
        else:
            if not basis:
                raise ValueError(f"claim {id}: a tolerance other than the printed precision needs a basis")
            tolerance, why = float(tol) * (abs(value) if rel else 1.0), basis
    status = status_of(value, ours_f, comparison, tolerance)
    vals = {"ours": ours_f, **({} if value is None else {"thesis": value}),
            **({} if tolerance is None else {"tol": tolerance}), **(values or {})}
    template = explain
    if status == "differs" and not template:
        template = ("computed {ours:.6g}, outside the stated " + COMPARISON_TEXT[comparison]
                    .replace("{thesis}", "{thesis:.6g}").replace("{tol}", "{tol:.2g}")
                    if math.isfinite(ours_f) else "not computed (no finite value)")
    return Claim(id=id, section=section, description=description, thesis=value, thesis_text=text, ours=ours_f,
                 comparison=comparison, tolerance=tolerance, basis=why, status=status,
                 explanation=template.format(**vals), template=template, values=vals, source=source)


@dataclasses.dataclass(frozen=True)
class StudyOutput:
    """What a study hands to the report: figures (id -> path, caption), claims, checks, arrays,
    metadata."""

    name: str
    chapter: str
    summary: str
    figures: list[tuple[str, str, str]]
    claims: list[Claim]
    arrays: dict[str, Any]
    meta: dict[str, Any]
    checks: list[Check] = dataclasses.field(default_factory=list)
