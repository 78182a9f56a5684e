"""`gaitsynth robust-kernel`: the limit, the kernel and the thesis controller against it, and
one-line errors (exit 2) for hostile input."""

import json

import pytest
from gaitsynth.studies.cli import main

import gaitsynth as gs


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow
def test_robust_kernel_json_agrees_with_the_boundary_nlps(capsys, tmp_path):
    # the CLI's grid engine against an independent method: the boundary NLPs' M*_v (the robust
    # study's check), within one grid cell of the state axis and both bisection tolerances
    code, out, _ = run(capsys, "robust-kernel", "--model", "ranger", "--noise", "v", "--engine", "grid",
                       "--tol", "1e-3", "--sim-steps", "300", "--design-resolution", "101", "--json", "-",
                       "--plot", str(tmp_path / "k.png"))
    doc = json.loads(out)
    assert code == 0 and (tmp_path / "k.png").stat().st_size > 0
    assert set(doc) >= {"noise", "M_star", "M_star_nominal", "kernel", "controllers", "solver"}
    model = gs.ranger()
    nlp = gs.robust.robustness_limit(model, "v", nominal=0.19, settings=gs.robust.LimitSettings(resolution=11, tol=1e-3, sweep=0))
    cell = float(model.state_box.hi[0]) / (401 - 1)        # the grid engine's default 401 state nodes
    assert abs(doc["M_star"] - nlp.M_star) <= cell + 2e-3, (doc["M_star"], nlp.M_star)
    assert doc["M_star_nominal"] <= doc["M_star"] and doc["kernel"] and doc["kernel"][0][0] == 0.0
    thesis, best = doc["controllers"]
    # the thesis controller's guaranteed tolerance cannot exceed what any controller can (M*)
    assert thesis["name"] == "thesis" and 0 < thesis["guaranteed"] <= doc["M_star_nominal"]
    assert best["name"] == "most_robust" and thesis["guaranteed"] <= best["guaranteed"] <= doc["M_star_nominal"]
    assert thesis["simulated"] > 0 and set(best["params"]) == {"alpha_left", "alpha_right", "alpha_p", "p0", "beta_p"}


@pytest.mark.parametrize("argv, word", [
    (["--model", "ranger", "--noise", "q"], "--noise"),
    (["--model", "ranger", "--noise", "v", "--m", "-1"], "--m"),
    (["--model", "ranger", "--noise", "v", "--tol", "nan"], "--tol"),
    (["--model", "ip3d", "--noise", "v"], "one-dimensional"),
    (["--model", "lip2d", "--noise", "p"], "--noise p"),
    (["--model", "ranger", "--noise", "v", "--pushoff", "drop"], "--pushoff"),
    (["--model", "ranger", "--noise", "v", "--resolution", "2"], "--resolution"),
    (["--model", "ranger", "--noise", "v", "--resolution", "5000"], "--resolution"),
    (["--model", "ranger", "--noise", "x", "--m", "5"], "--m")])
def test_robust_kernel_refuses_hostile_input_in_one_line(capsys, argv, word):
    code, out, err = run(capsys, "robust-kernel", *argv)
    assert code == 2 and word in err and len(err.strip().splitlines()) == 1 and not out
