"""End to end: `gaitsynth reproduce --quick` writes the report, figures, claims and results."""

import json

import pytest
from gaitsynth.studies.cli import main


@pytest.mark.slow
def test_reproduce_quick_end_to_end(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    claims = json.loads((out / "claims.json").read_text())
    assert len(claims) >= 30
    for c in claims:
        assert set(c) >= {"id", "section", "description", "thesis", "ours", "tolerance", "status"}
        assert c["status"] in {"reproduced", "differs", "new"}
        if c["status"] == "differs":
            assert c["explanation"], c["id"]
    by_id = {c["id"]: c for c in claims}
    assert by_id["ip-3.21-range"]["status"] == "differs"       # the thesis formula's limited range
    for cid in ("ranger-pstar", "ctl-alpha", "ctl-nu-x", "ctl-nu-p", "rob-Mv", "rob-Mx", "rob-Mp",
                "sw-lp-theta", "sw-sp-theta", "sw-basin-ratio"):
        assert by_id[cid]["status"] == "reproduced", cid
    # every disagreement with the thesis is one we have investigated and explained in the report
    known_differs = {"ip-3.21-range", "rec-005-five", "rec-mp-07", "sw-loses-stability",
                     "e-c1-nontrivial"}
    assert {c["id"] for c in claims if c["status"] == "differs"} <= known_differs
    figures = sorted(p.name for p in (out / "figures").glob("fig-*.png"))
    for fid in ("3.2", "3.3", "3.4", "3.5", "3.6", "4.1", "4.2", "4.3", "4.4", "4.5", "4.6", "4.7",
                "6.2", "C.1", "C.2", "C.3", "C.4", "6.3a", "6.3b", "6.4", "6.5", "6.6a", "6.6b",
                "6.7a", "6.7b", "6.8", "D.2", "3.7", "pareto", "passive-gaits", "E-C1", "E-Cn",
                "ip3d-mpc-success", "ip3d-mpc-times", "ip3d-mpc-footsteps"):
        assert f"fig-{fid}.png" in figures
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(figures)
    assert (out / "report.md").exists() and (out / "results" / "regions.npz").exists()
    assert (out / "results" / "controller.json").exists()
    # two steps recover (almost) what three do; the acceptance bar 0.95 is met on the full study's
    # 7x7 grid and in benchmarks/mpc.py -- the quick grid has only 9 states
    assert by_id["e-mpc-2v3"]["ours"] >= 0.85
    assert by_id["e-planar-c2"]["status"] == "reproduced"  # the 3D IP's planar slices are the 2D IP
    meta = json.loads((out / "results" / "regions.json").read_text())
    assert meta["version"] and meta["solver"]["nlp_solves"] > 0
    assert not list(out.rglob("*.tmp"))                        # atomic writes leave nothing behind
