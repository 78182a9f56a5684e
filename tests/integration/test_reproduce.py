"""End to end: `gaitsynth reproduce --quick` writes the report, figures, claims, checks and results;
every status is the one the printed thesis value gives (checked by rounding, not by the rule that
set it), no two claims share a computed value, the project's targets are apart, the report names
its commit, and explanations are formatted from computed values."""

import json
import math
import re
import types
from decimal import Decimal

import pytest
from gaitsynth.studies.claims import audit
from gaitsynth.studies.cli import main

# a number typed into an explanation template (three or more decimals, or a percentage; the
# placeholders are removed first); equation and section numbers such as 3.15a have two decimals
TYPED_NUMBER = re.compile(r"(?<![\w.{])\d*\.\d{3,}|\d+(\.\d+)?%")


def _independent_status(c):
    """The status from the thesis value as printed (``thesis_text``), by rounding for an equality at
    the printed precision and by Decimal arithmetic otherwise; None for a claim it cannot judge."""
    if c["same_as"] is not None:
        return "same"
    if c["thesis_text"] is None:
        return "new"
    ours = c["ours"]
    if ours is None or not math.isfinite(ours):
        return "differs"
    text = c["thesis_text"]
    printed = Decimal(text)
    if c["comparison"] == "equal" and "printed precision" in c["basis"]:
        rounded = Decimal(repr(ours)).quantize(printed, rounding="ROUND_HALF_EVEN")
        return "reproduced" if rounded == printed else "differs"
    d, tol = Decimal(repr(ours)), Decimal(repr(c["tolerance"]))
    ok = {"equal": abs(d - printed) <= tol, "at_most": d <= printed + tol, "at_least": d >= printed - tol}
    return "reproduced" if ok[c["comparison"]] else "differs"


def check_quick_output(out):
    """What a quick reproduction in ``out`` must show (also run by hand on an existing output)."""
    claims = json.loads((out / "claims.json").read_text())
    targets = json.loads((out / "targets.json").read_text())
    assert len(claims) >= 60
    ids = [c["id"] for c in claims + targets]
    assert len(ids) == len(set(ids)), "a claim is counted twice"
    ns = [types.SimpleNamespace(**{**c, "ours": math.nan if c["ours"] is None else c["ours"]}) for c in claims + targets]
    assert audit(ns) == []                   # no shared value, no wide tolerance, no target in the tally
    for c in claims:
        assert c["kind"] == "thesis" and "issue" not in c["source"].lower(), c["id"]
        assert c["status"] == _independent_status(c), (c["id"], c["status"], c["ours"], c["thesis_text"])
        if c["thesis"] is not None and c["tolerance"] is not None:
            assert c["basis"], c["id"]
        if c["status"] == "differs":
            assert c["explanation"], c["id"]
        # explanations are templates formatted with computed values, no number typed in
        values = {k: (float("nan") if v is None else v) for k, v in c["values"].items()}
        assert c["explanation"] == c["template"].format(**values), c["id"]
        assert not TYPED_NUMBER.search(re.sub(r"\{[^}]*\}", "", c["template"])), (c["id"], c["template"])
    by_id = {c["id"]: c for c in claims}
    # one quantity, one claim: the second rule is a what-if, a second statement a reference
    assert "rob-Mp-fail" not in by_id and "fail" in by_id["rob-Mp"]["values"]
    assert "sw-loses-stability-A" not in by_id and by_id["sw-loses-stability"]["thesis_text"] == "0.015"
    assert by_id["lipt-vinf-max"]["same_as"] == "lipt-bound" and by_id["lipt-vinf-max"]["status"] == "same"
    assert by_id["ipvlip-ip-max"]["same_as"] == "lim-cinf-max"
    # thesis values and independent methods
    assert by_id["lipt-bound"]["ours"] == pytest.approx(math.sqrt(1.2**2 - 1) / math.sinh(0.5), abs=1e-3)   # eq. 4.23
    assert by_id["ip-c1-max"]["ours"] == pytest.approx(0.82, abs=0.005)                                    # Sec. 3.2.2
    assert by_id["sweep-two-step-ip"]["status"] == "new"
    assert by_id["ctl-alpha"]["tolerance"] <= 0.005 and by_id["ctl-step-time-distance"]["tolerance"] == 0
    undefined = by_id["ctl-nu-x-undefined"]
    assert undefined["thesis"] == 0 and undefined["status"] == ("reproduced" if undefined["ours"] == 0 else "differs")
    assert by_id["rec-mp-07"]["comparison"] == "at_least"      # a lower bound in the thesis
    for cid in ("robust-Mstar-v", "robust-Mstar-x", "robust-Mstar-p", "robust-Mstar-p-fail", "robust-thesis-ratio-v",
                "pareto-spread-margin", "pareto-hypervolume", "pareto-thesis-position", "pareto-price-of-robustness",
                "e-limited-upright-c2", "capture-3d-two-step-ratio", "target-two-step-min", "ctl-nu-x", "sweep-cinf-ip"):
        assert cid in by_id, cid
    assert by_id["pareto-check-dominating"]["ours"] == 0                 # no sampled controller beats the front
    assert by_id["pareto-spread-margin"]["ours"] >= 0.02 and by_id["pareto-size"]["ours"] >= 5
    # the project's own targets: apart, not in the tally
    target_ids = {c["id"] for c in targets}
    assert {"e-explicit-share-of-mpc2", "e-explicit-eval-ms", "e-mpc-lookahead"} <= target_ids
    # issue #44's band protocol: per goal and limit set, the states MPC-1 loses and the explicit controller's time
    for name in ("upright", "upright-limited", "heading"):
        assert {f"e-bands-{name}-mpc1-lost", f"e-bands-{name}-mpc1-lost-recovered",
                f"e-bands-{name}-explicit-eval-ms"} <= target_ids
    assert all(i.startswith(("e-bands-", "e-noise-")) for i in target_ids
               - {"e-explicit-share-of-mpc2", "e-explicit-eval-ms", "e-mpc-lookahead"})
    assert all(c["kind"] == "project" for c in targets)
    for study in ("models", "regions", "controller", "pareto", "robust", "passive", "ip3d"):
        doc = json.loads((out / "results" / f"{study}.json").read_text())
        assert all(chk["passed"] for chk in doc["checks"]), (study, doc["checks"])
        assert doc["commit"], study                                   # saved results name their commit
    ip3d = json.loads((out / "results" / "ip3d.json").read_text())
    assert "e-limited-inside" not in {chk["id"] for chk in ip3d["checks"]}     # 0 by construction on united grids
    # the regions study's plan (sent to the pool up front) names every sequence its sections use
    assert json.loads((out / "results" / "regions.json").read_text())["unplanned_sequences"] == []
    figures = sorted(p.name for p in (out / "figures").glob("fig-*.png"))
    for fid in ("3.2", "3.3", "3.4", "3.5", "3.6", "4.1", "4.2", "4.3", "4.4", "4.5", "4.6", "4.7",
                "6.2", "C.1", "C.2", "C.3", "C.4", "6.3a", "6.3b", "6.4", "6.5", "6.5-bigger-steps", "6.6a",
                "6.6b", "6.7a", "6.7b", "6.8", "D.2", "3.7", "5.1-targets", "pareto", "passive-gaits", "E-C1",
                "E-Cn", "ip3d-mpc-success", "ip3d-mpc-times", "ip3d-mpc-footsteps", "robust-kernel", "target-plane",
                "E-Cn-limited", "ip3d-explicit-vs-mpc", "capture-3d-regions", "stepping-stones", "ip3d-bands",
                "ip3d-noise"):
        assert f"fig-{fid}.png" in figures
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(figures)
    report = (out / "report.md").read_text()
    counted = [c for c in claims if c["same_as"] is None]
    assert f"**Claims: {len(counted)} distinct**" in report and "## Project targets" in report
    assert "commit unknown" not in report and "Audit of the claims table" not in report
    assert (out / "results" / "regions.npz").exists() and (out / "results" / "controller.json").exists()
    meta = json.loads((out / "results" / "regions.json").read_text())
    assert meta["version"] and meta["solver"]["nlp_solves"] > 0
    assert not list(out.rglob("*.tmp"))                        # atomic writes leave nothing behind


@pytest.mark.slow
def test_reproduce_quick_end_to_end(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    check_quick_output(out)
