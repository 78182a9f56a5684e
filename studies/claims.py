"""Claims of the reproduction report: a thesis statement, our computed value, and a verdict."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

__all__ = ["Claim", "claim", "StudyOutput"]

Status = Literal["reproduced", "differs", "new"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Claim:
    """One quantitative statement: ``thesis`` is the thesis' value (or None for a new result),
    ``ours`` the value computed here, ``tolerance`` the allowed |ours - thesis|."""

    id: str
    section: str
    description: str
    thesis: float | str | None
    ours: float | str
    tolerance: float | None
    status: Status
    explanation: str = ""

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def claim(id: str, section: str, description: str, thesis: float | None, ours: float, *,
          tol: float | None = None, rel: bool = False, explanation: str = "",
          expect_differs: bool = False, upper: bool = False) -> Claim:
    """Build a claim; the status follows from the numbers: |ours - thesis| <= tol, or with
    ``upper`` (a thesis statement "less than thesis") ours <= thesis + tol.  ``expect_differs``
    marks a thesis statement we show to be wrong or of limited validity (it needs an
    explanation)."""
    if thesis is None:
        return Claim(id=id, section=section, description=description, thesis=None,
                     ours=float(ours), tolerance=tol, status="new", explanation=explanation)
    bound = None if tol is None else (tol * abs(thesis) if rel else tol)
    ok = bound is not None and math.isfinite(float(ours)) and (
        float(ours) <= thesis + bound if upper else abs(float(ours) - thesis) <= bound)
    status: Status = "reproduced" if ok and not expect_differs else "differs"
    if status == "differs" and not explanation:
        explanation = "computed value outside the tolerance of the thesis value"
    return Claim(id=id, section=section, description=description, thesis=float(thesis),
                 ours=float(ours), tolerance=bound, status=status, explanation=explanation)


@dataclasses.dataclass(frozen=True)
class StudyOutput:
    """What a study hands to the report: figures (id -> path, caption), claims, arrays, metadata."""

    name: str
    chapter: str
    summary: str
    figures: list[tuple[str, str, str]]
    claims: list[Claim]
    arrays: dict[str, Any]
    meta: dict[str, Any]
