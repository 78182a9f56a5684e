"""The claims machinery (studies/claims.py, studies/report.py): the status is decided at the
printed precision or the thesis' own bound, a wider tolerance is a what-if; one quantity, one
claim (a second statement is a ``same_as`` reference, not counted); the project's own targets are
tabled apart; :func:`audit` finds what breaks these rules."""

import json
import types

import pytest
from gaitsynth.studies.claims import StudyOutput, audit, claim, printed_precision, tally
from gaitsynth.studies.report import write_report


def test_a_wider_tolerance_is_a_what_if_not_the_status():
    # ctl-alpha's numbers: |0.8104 - 0.82| = 0.0096 > 0.005, "passing" only on the data's spread
    c = claim("a", "6.2.3", "slope", "0.82", 0.8104, tol=0.0142, basis="the spread of the data")
    assert c.status == "differs"
    assert c.tolerance == pytest.approx(0.005) and "printed precision" in c.basis
    assert c.widened is not None and c.widened.status == "reproduced" and c.widened.tolerance == pytest.approx(0.0142)
    assert "what-if" in c.explanation and "the spread of the data" in c.explanation
    assert not audit([c])


def test_the_thesis_own_bound_decides():
    c = claim("b", "1", "a value the thesis bounds itself", "0.82", 0.8104, tol=0.0142, basis="Sec. 1: within 0.02",
              bound=True)
    assert c.status == "reproduced" and c.widened is None and c.tolerance == pytest.approx(0.0142)
    assert not audit([c])


def test_a_finer_tolerance_is_kept():
    # an upper bound compared exactly, an exact value to the NLP's accuracy
    assert claim("c", "1", "bound", "0.62", 0.6201, comparison="at_most", tol=0, basis="a bound").status == "differs"
    c = claim("d", "1", "exact", 0, 3e-7, tol=1e-6, basis="the NLP's accuracy")
    assert c.status == "reproduced" and c.widened is None
    # an exact value (int) may be compared to half a unit at most: a wider one is a what-if
    wide = claim("e", "1", "exact", 2, 2.7, tol=1.0, basis="loose")
    assert wide.status == "differs" and wide.tolerance == 0.5 and wide.widened is not None


def test_audit_finds_a_tolerance_wider_than_printed():
    ok = claim("a", "1", "x", "0.82", 0.82)
    forged = types.SimpleNamespace(**{**ok.to_json(), "tolerance": 0.05})
    assert any("wider than the printed precision" in p for p in audit([forged]))
    assert printed_precision("0.82") == pytest.approx(0.005)


def test_one_quantity_one_claim():
    a = claim("lipt-bound", "4.2.4", "C_inf end", "1.27", 1.272935)
    b = claim("lipt-vinf-max", "4.2.4", "V_inf end", "1.27", 1.272941)       # 5e-6 relative: the same quantity
    problems = audit([a, b])
    assert problems and "share the computed value" in problems[0]
    ref = claim("lipt-vinf-max", "4.2.4", "V_inf end", "1.27", 1.272941, same_as="lipt-bound")
    assert ref.status == "same" and "lipt-bound" in ref.explanation
    assert not audit([a, ref])
    assert tally([a, ref]) == {"reproduced": 1, "differs": 0, "new": 0}
    # a reference to nothing, or to a reference, is refused; counts (integers) are not values shared
    assert audit([ref])
    assert audit([a, ref, claim("x", "1", "y", None, 1.272941, same_as="lipt-vinf-max")])
    assert not audit([claim("n1", "1", "count", 0, 0.0), claim("n2", "1", "count", 0, 0.0)])


def test_project_targets_are_not_thesis_claims(tmp_path):
    thesis = claim("t", "1", "a thesis value", "0.82", 0.82)
    target = claim("p", "6.5", "a bar of an issue", "0.1", 0.05, comparison="at_most", tol=0, basis="the bar",
                   source="issue #12", kind="project")
    second = claim("t2", "2", "the same value stated again", "0.82", 0.82, same_as="t")
    assert audit([thesis, target, second]) == []
    assert any("project target" in p for p in audit([claim("q", "6.5", "bar", "0.1", 0.05, source="issue #12")]))
    study = StudyOutput("s", "Ch. 1", "summary", [], [thesis, target, second], {}, {})
    counts = write_report(tmp_path, [study], {"version": "x", "commit": "abc1234", "mode": "quick"})
    assert counts == {"reproduced": 1, "differs": 0, "new": 0}
    assert [c["id"] for c in json.loads((tmp_path / "claims.json").read_text())] == ["t", "t2"]
    assert [c["id"] for c in json.loads((tmp_path / "targets.json").read_text())] == ["p"]
    md = (tmp_path / "report.md").read_text()
    assert "**Claims: 1 distinct**" in md and "same as t" in md
    head, _, tail = md.partition("## Project targets")
    assert "| p |" in tail and "| p |" not in head
    assert "Audit of the claims table" not in md


def test_the_report_lists_what_the_audit_finds(tmp_path):
    a = claim("a", "1", "x", "1.27", 1.272935)
    b = claim("b", "1", "y", "1.27", 1.272935)
    write_report(tmp_path, [StudyOutput("s", "Ch. 1", "", [], [a, b], {}, {})], {"mode": "quick"})
    assert "a and b share the computed value" in (tmp_path / "report.md").read_text()
