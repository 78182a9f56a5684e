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
* The status is decided at the printed precision (or a finer tolerance: an upper or lower bound
  is compared exactly, an exact value to our computation's accuracy).  A wider tolerance decides
  it only where it is the thesis' own stated bound (``bound=True``); otherwise the wider
  comparison is kept in ``widened`` and reported in the explanation as a what-if.
* One quantity, one claim: a second statement of the thesis of the same quantity is a reference
  (``same_as``: the id of the claim that carries the status); its status is ``"same"`` and it
  is not counted.  :func:`audit` finds two claims with the same computed value that do not say so;
  a value known only on a lattice (``resolution``: a bisection's tolerance, 1/N of a rate over N
  runs) may meet another on it by chance, which is no sign of one quantity.
* ``kind="project"``: a target of this project (an issue's bar, a timing of this machine), not
  a statement of the thesis; reported in a table of its own, outside the thesis tally
  (:func:`tally`).

Checks (statements true by construction, such as a fixed point computed as one) are
:class:`Check` rows, reported separately and not counted as claims.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

__all__ = ["Claim", "Check", "claim", "check", "StudyOutput", "printed_precision", "status_of", "audit", "tally",
           "thesis_claims", "project_targets"]

Status = Literal["reproduced", "differs", "new", "same"]
Comparison = Literal["equal", "at_most", "at_least"]
Kind = Literal["thesis", "project"]
TALLY = ("reproduced", "differs", "new")
"""The statuses counted in the thesis tally (a ``"same"`` reference is not counted)."""
SAME_VALUE_RTOL = 2e-5
"""Two non-integral computed values this close (relative) are one quantity (:func:`audit`)."""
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
class Widened:
    """A comparison wider than the printed precision, reported but not deciding the status.

    Attributes
    ----------
    tolerance : float
        The wider tolerance.
    basis : str
        Why it is wider (e.g. the spread of the data, the bisection's tolerance).
    status : str
        The status the wider comparison would give.
    """

    tolerance: float
    basis: str
    status: Status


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
    kind: Kind = "thesis"
    same_as: str | None = None
    bound: bool = False
    widened: Widened | None = None
    resolution: float | None = None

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
          source: str = "thesis", bound: bool = False, same_as: str | None = None,
          kind: Kind = "thesis", resolution: float | None = None) -> Claim:
    """Build a claim whose status follows from the numbers (module docstring).

    Parameters
    ----------
    thesis : str, int or None
        The cited value as printed (str), a count or exact value (int), or None for a new result.
    tol, basis, rel : float, str, bool
        A tolerance other than the printed precision and why (``rel``: relative to the value).
        Wider than the printed precision it decides the status only with ``bound=True`` (the
        thesis' own stated bound); otherwise the status uses the printed precision and the wider
        comparison goes into ``widened`` and the explanation.
    explain, values : str, dict
        A template formatted with ``values`` and {ours}, {thesis}, {tol}.
    same_as : str, optional
        The id of the claim that carries this quantity's status (a second statement of it).
    kind : {"thesis", "project"}
        ``"project"``: a target of this project, outside the thesis tally.
    resolution : float, optional
        The spacing of the lattice the value is known on (a bisection's tolerance, 1/N of a share
        of N runs or cells): two such values may agree by chance (:func:`audit`).
    """
    ours_f = float(ours)
    if isinstance(thesis, bool):
        raise TypeError("thesis must be a printed number, a count or None")
    widened: Widened | None = None
    if thesis is None:
        value, text, tolerance = None, None, None if tol is None else float(tol)
        why = basis or ""
    else:
        value, text = float(thesis), str(thesis)
        printed = 0.0 if isinstance(thesis, int) else printed_precision(thesis)
        if tol is None:
            tolerance = printed
            why = "an exact count" if isinstance(thesis, int) else "printed precision (half a unit of the last digit)"
        else:
            if not basis:
                raise ValueError(f"claim {id}: a tolerance other than the printed precision needs a basis")
            tolerance, why = float(tol) * (abs(value) if rel else 1.0), basis
        # an exact value (int) is compared to our accuracy, which may not exceed half a unit of it
        limit = printed_precision(text) if isinstance(thesis, int) else printed
        if tolerance > limit * (1 + 1e-12) and not bound:
            widened = Widened(tolerance=tolerance, basis=why,
                              status=status_of(value, ours_f, comparison, tolerance))
            tolerance, why = limit, ("half a unit of the exact value" if isinstance(thesis, int)
                                     else "printed precision (half a unit of the last digit)")
    status: Status = "same" if same_as is not None else status_of(value, ours_f, comparison, tolerance)
    vals = {"ours": ours_f, **({} if value is None else {"thesis": value}),
            **({} if tolerance is None else {"tol": tolerance}), **(values or {})}
    template = explain
    if status == "differs" and not template:
        template = ("computed {ours:.6g}, outside the stated " + COMPARISON_TEXT[comparison]
                    .replace("{thesis}", "{thesis:.6g}").replace("{tol}", "{tol:.2g}")
                    if math.isfinite(ours_f) else "not computed (no finite value)")
    if widened is not None and widened.status != status:
        vals["wide_tol"] = widened.tolerance
        template = ((template + "; " if template else "")
                    + f"a what-if, not the status: with the wider tolerance {{wide_tol:.2g}} ({why_text(widened.basis)}) "
                    f"it would be {widened.status}")
    if same_as is not None:
        template = (f"the same quantity as {same_as} (its status counts once)" + ("; " + template if template else ""))
    return Claim(id=id, section=section, description=description, thesis=value, thesis_text=text, ours=ours_f,
                 comparison=comparison, tolerance=tolerance, basis=why, status=status,
                 explanation=template.format(**vals), template=template, values=vals, source=source,
                 kind=kind, same_as=same_as, bound=bound, widened=widened,
                 resolution=None if resolution is None else float(resolution))


def why_text(basis: str) -> str:
    """A basis as it can stand in an explanation template (braces escaped)."""
    return basis.replace("{", "{{").replace("}", "}}")


def thesis_claims(claims: list[Claim]) -> list[Claim]:
    """The claims of the thesis (not the project's own targets)."""
    return [c for c in claims if c.kind == "thesis"]


def project_targets(claims: list[Claim]) -> list[Claim]:
    """The project's own targets (an issue's bar, a timing of this machine): not thesis claims."""
    return [c for c in claims if c.kind == "project"]


def tally(claims: list[Claim]) -> dict[str, int]:
    """The thesis tally: claims per status, the project's targets and ``"same"`` references left out."""
    counted = [c for c in thesis_claims(claims) if c.same_as is None]
    return {k: sum(c.status == k for c in counted) for k in TALLY}


def _integral(x: float) -> bool:
    return math.isfinite(x) and float(x).is_integer()


def audit(claims: list[Claim]) -> list[str]:
    """What the claims machinery forbids, as messages (none when the table is sound).

    * two claims whose non-integral computed values agree to :data:`SAME_VALUE_RTOL` unless one
      is a ``same_as`` reference to the other (or both to a third), or one of the values is known
      only on a lattice coarser than that (``resolution``);
    * a ``same_as`` naming no claim, or a claim that is itself a reference;
    * a status decided by a tolerance wider than the printed precision (half a unit of an exact
      value) without ``bound`` (the thesis' own bound);
    * a claim whose source is an issue of this project counted as a thesis claim.
    """
    problems = []
    by_id = {c.id: c for c in claims}
    root = {c.id: c.same_as or c.id for c in claims}
    for c in claims:
        if c.same_as is not None:
            target = by_id.get(c.same_as)
            if target is None or target.same_as is not None:
                problems.append(f"{c.id}: same_as {c.same_as!r} names no claim that carries a status")
            if c.status != "same":
                problems.append(f"{c.id}: a reference with a status of its own ({c.status})")
        if c.thesis_text is not None and c.tolerance is not None and not c.bound:
            limit = printed_precision(c.thesis_text)
            if c.tolerance > limit * (1 + 1e-12):
                problems.append(f"{c.id}: tolerance {c.tolerance:.3g} wider than the printed precision {limit:.3g}")
        if c.kind == "thesis" and "issue" in c.source.lower():
            problems.append(f"{c.id}: a project target ({c.source}) in the thesis tally")
    values = [(c.ours, c.id) for c in claims if math.isfinite(c.ours) and not _integral(c.ours)]
    values.sort()
    spacing = {c.id: getattr(c, "resolution", None) or 0.0 for c in claims}
    for (a, ia), (b, ib) in zip(values, values[1:]):
        window = SAME_VALUE_RTOL * max(abs(a), abs(b))
        if abs(a - b) <= window and root[ia] != root[ib] and max(spacing[ia], spacing[ib]) <= window:
            problems.append(f"{ia} and {ib} share the computed value {a:.7g} without same_as")
    return problems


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
