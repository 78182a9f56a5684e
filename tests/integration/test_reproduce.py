"""End to end: `gaitsynth reproduce --quick` writes the report, figures, claims, checks and results;
every status is the one its numbers give, every explanation is formatted from computed values."""

import json
import re

import pytest
from gaitsynth.studies.claims import status_of
from gaitsynth.studies.cli import main

# a number typed into an explanation template (three or more decimals, or a percentage; the
# placeholders are removed first); equation and section numbers such as 3.15a have two decimals
TYPED_NUMBER = re.compile(r"(?<![\w.{])\d*\.\d{3,}|\d+(\.\d+)?%")


@pytest.mark.slow
def test_reproduce_quick_end_to_end(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    claims = json.loads((out / "claims.json").read_text())
    assert len(claims) >= 60
    ids = [c["id"] for c in claims]
    assert len(ids) == len(set(ids)), "a claim is counted twice"
    for c in claims:
        # the status is the one the numbers and the stated comparison give
        ours = c["ours"] if c["ours"] is not None else float("nan")
        assert c["status"] == status_of(c["thesis"], ours, c["comparison"], c["tolerance"]), c["id"]
        if c["thesis"] is not None and c["tolerance"] is not None:
            assert c["basis"], c["id"]
        if c["status"] == "differs":
            assert c["explanation"], c["id"]
        # explanations are templates formatted with computed values, no number typed in
        values = {k: (float("nan") if v is None else v) for k, v in c["values"].items()}
        assert c["explanation"] == c["template"].format(**values), c["id"]
        assert not TYPED_NUMBER.search(re.sub(r"\{[^}]*\}", "", c["template"])), (c["id"], c["template"])
    by_id = {c["id"]: c for c in claims}
    for cid in ("ctl-nu-x", "rob-Mp", "rob-Mp-fail", "rec-mp-07", "sw-loses-stability-A", "sweep-cinf-ip"):
        assert cid in by_id
    assert by_id["rec-mp-07"]["comparison"] == "at_least"      # a lower bound in the thesis
    for cid in ("robust-Mstar-v", "robust-Mstar-x", "robust-Mstar-p", "robust-Mstar-p-fail", "robust-thesis-ratio-v",
                "pareto-spread-margin", "pareto-hypervolume", "pareto-thesis-position", "pareto-price-of-robustness"):
        assert cid in by_id, cid
    assert by_id["pareto-check-dominating"]["ours"] == 0                 # no sampled controller beats the front
    assert by_id["pareto-spread-margin"]["ours"] >= 0.02 and by_id["pareto-size"]["ours"] >= 5
    for cid in ("e-explicit-share-of-mpc2", "e-explicit-eval-ms", "e-mpc-lookahead", "e-limited-upright-c2",
                "capture-3d-two-step-ratio", "target-two-step-min"):
        assert cid in by_id, cid
    for study in ("models", "regions", "controller", "pareto", "robust", "passive", "ip3d"):
        doc = json.loads((out / "results" / f"{study}.json").read_text())
        assert all(chk["passed"] for chk in doc["checks"]), (study, doc["checks"])
    # the regions study's plan (sent to the pool up front) names every sequence its sections use
    assert json.loads((out / "results" / "regions.json").read_text())["unplanned_sequences"] == []
    figures = sorted(p.name for p in (out / "figures").glob("fig-*.png"))
    for fid in ("3.2", "3.3", "3.4", "3.5", "3.6", "4.1", "4.2", "4.3", "4.4", "4.5", "4.6", "4.7",
                "6.2", "C.1", "C.2", "C.3", "C.4", "6.3a", "6.3b", "6.4", "6.5", "6.5-bigger-steps", "6.6a",
                "6.6b", "6.7a", "6.7b", "6.8", "D.2", "3.7", "5.1-targets", "pareto", "passive-gaits", "E-C1",
                "E-Cn", "ip3d-mpc-success", "ip3d-mpc-times", "ip3d-mpc-footsteps", "robust-kernel", "target-plane",
                "E-Cn-limited", "ip3d-explicit-vs-mpc", "capture-3d-regions", "stepping-stones"):
        assert f"fig-{fid}.png" in figures
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(figures)
    report = (out / "report.md").read_text()
    assert f"**Claims: {len(claims)} distinct**" in report
    assert (out / "results" / "regions.npz").exists() and (out / "results" / "controller.json").exists()
    meta = json.loads((out / "results" / "regions.json").read_text())
    assert meta["version"] and meta["solver"]["nlp_solves"] > 0
    assert not list(out.rglob("*.tmp"))                        # atomic writes leave nothing behind
