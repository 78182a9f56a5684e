"""`gaitsynth synthesize`, `robustness` and `pareto`: outputs and one-line errors (exit 2)."""

import json

import pytest

from gaitsynth.studies.cli import main
from gaitsynth.synthesis.pareto import parse_weights, select


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_synthesize_json(capsys, tmp_path):
    f = tmp_path / "s.json"
    code, out, _ = run(capsys, "synthesize", "--resolution", "101", "--json", str(f))
    doc = json.loads(f.read_text())
    assert code == 0 and "nu_x max" in out
    assert set(doc) >= {"nominal", "alpha", "controller", "metrics"}
    assert set(doc["metrics"]) >= {"nu_x_max", "nu_x_max_at", "nu_p_max", "nu_p_max_at", "nu_p_small",
                                   "margin_min", "tcot_nominal"}
    assert doc["nominal"]["p"] == pytest.approx(0.046, abs=5e-4)
    assert doc["controller"]["kind"] == "abs-value+piecewise-pushoff"


def test_robustness_json(capsys):
    code, out, _ = run(capsys, "robustness", "--resolution", "101", "--steps", "300", "--seeds", "1",
                       "--surface-points", "2", "--negative-pushoff", "fail", "--json", "-")
    doc = json.loads(out)
    assert code == 0 and set(doc) >= {"M_v", "M_x", "M_p", "failure_modes", "surface"}
    assert len(doc["surface"]) == 4 and doc["negative_pushoff"] == "fail"


@pytest.mark.parametrize("argv,needle", [
    (["synthesize", "--controller", "best"], "--controller"),
    (["synthesize", "--model", "lip2d"], "--model"),
    (["synthesize", "--controller", "optimal", "--weights", "-1,1,1"], "--weights"),
    (["synthesize", "--controller", "optimal", "--weights", "0,0,0"], "--weights"),
    (["synthesize", "--controller", "optimal", "--weights", "1,2"], "--weights"),
    (["synthesize", "--weights", "1,1,1"], "--weights"),
    (["robustness", "--steps", "0"], "--steps"),
    (["robustness", "--seeds", "0"], "--seeds"),
    (["robustness", "--negative-pushoff", "wrap"], "--negative-pushoff"),
])
def test_bad_input_exits_2(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err


def test_weight_selection():
    front = {"front": [{"margin_min": 0.1, "nu_max": 0.8, "tcot": 0.12},
                       {"margin_min": 0.05, "nu_max": 0.6, "tcot": 0.12}]}
    assert select(front, parse_weights("1,0,0"))["margin_min"] == 0.1
    assert select(front, parse_weights("0,1,0"))["nu_max"] == 0.6
