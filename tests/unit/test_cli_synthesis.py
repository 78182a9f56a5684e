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
    assert doc["nominal"]["p"] == pytest.approx(0.046, abs=5e-4)              # eq. 6.2c
    assert doc["controller"]["kind"] == "abs-value+piecewise-pushoff"
    import gaitsynth as gs  # the same numbers from the library
    from gaitsynth.io import to_jsonable
    ctx = gs.design_context(resolution=101)
    lib = gs.controller_metrics(ctx, gs.thesis_controller(ctx))
    assert doc["metrics"] == to_jsonable(lib.record())
    assert doc["alpha"] == doc["controller"]["params"]["alpha_left"] == doc["controller"]["params"]["alpha_right"]


def test_robustness_json(capsys):
    code, out, _ = run(capsys, "robustness", "--resolution", "101", "--steps", "300", "--seeds", "1",
                       "--surface-points", "2", "--pushoff", "fail", "--json", "-")
    doc = json.loads(out)
    assert code == 0 and doc["pushoff"] == "fail"
    import gaitsynth as gs  # the same numbers from the library
    ctx = gs.design_context(resolution=101)
    lib = gs.robust.robustness(ctx, gs.thesis_controller(ctx), gs.robust.RobustnessSettings(steps=300, seeds=1, surface_points=2,
                                                                            pushoff="fail"))
    assert (doc["M_v"], doc["M_x"], doc["M_p"]) == (lib.M_v, lib.M_x, lib.M_p)
    assert doc["failure_modes"] == lib.failure_modes
    from gaitsynth.io import to_jsonable
    assert doc["surface"] == to_jsonable(lib.surface)


@pytest.mark.parametrize("argv,needle", [
    (["synthesize", "--controller", "best"], "--controller"),
    (["synthesize", "--model", "lip2d"], "--model"),
    (["synthesize", "--controller", "optimal", "--weights", "-1,1,1"], "--weights"),
    (["synthesize", "--controller", "optimal", "--weights", "0,0,0"], "--weights"),
    (["synthesize", "--controller", "optimal", "--weights", "1,2"], "--weights"),
    (["synthesize", "--weights", "1,1,1"], "--weights"),
    (["robustness", "--steps", "0"], "--steps"),
    (["robustness", "--seeds", "0"], "--seeds"),
    (["robustness", "--pushoff", "wrap"], "--pushoff"),
    # caps that bound the run (issue #16: 1e7 steps x 1000 seeds x 200² surface points ran for years)
    (["robustness", "--steps", "20001"], "--steps"),
    (["robustness", "--seeds", "101"], "--seeds"),
    (["robustness", "--surface-points", "21"], "--surface-points"),
    (["robustness", "--steps", "20000", "--seeds", "6"], "--steps x --seeds"),
])
def test_bad_input_exits_2(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err


def test_weight_selection():
    from gaitsynth.synthesis.pareto import ParetoFront, ParetoPoint

    import gaitsynth as gs

    def point(margin, nu):
        step = gs.synthesis.AbsValueStepSize(v_star=0.19, x_star=0.35, alpha_left=0.8, alpha_right=0.8)
        push = gs.synthesis.PiecewisePushoff(v_star=0.19, p_star=0.046, alpha_p=1.0, p0=0.1, beta_p=0.2)
        return ParetoPoint(family="abs", params={"alpha_left": 0.8, "alpha_right": 0.8},
                           controller=gs.synthesis.Controller(step, push),
                           objectives={"margin": margin, "step_max": 0.8, "nu": nu, "tcot": 0.12}, impact_max=0.32)

    pts = (point(0.1, 0.8), point(0.05, 0.6))
    front = ParetoFront(family="abs", objectives=("margin", "step_max", "nu", "tcot"), points=pts, thesis=pts[0],
                        thesis_in_family=True, thesis_dominated_by=(), thesis_epsilon=0.0, thesis_nearest=0, knee=0, chosen={},
                        hypervolume=0.0, reference=(0.0, 0.9, 1.0, 0.2), check=None, solver={},
                        design_range=(0.02, 0.8), settings=gs.synthesis.ParetoSettings())
    assert select(front, parse_weights("1,0,0")).objectives["margin"] == 0.1
    assert select(front, parse_weights("0,1,0")).objectives["nu"] == 0.6


def test_optimal_controller_is_chosen_without_the_robustness_evaluation(capsys, monkeypatch):
    """Issue #16: `robustness --controller optimal` evaluated the whole Pareto front (thresholds,
    guaranteed tolerances, robustness limits: minutes) only to choose by margin, ν and TCOT."""
    import gaitsynth.synthesis.pareto as pareto

    def forbidden(*args, **kwargs):
        raise AssertionError("the choice of the optimal controller evaluated robustness")

    for name in ("robustness_limit", "_check"):
        monkeypatch.setattr(pareto, name, forbidden)
    code, out, _ = run(capsys, "robustness", "--controller", "optimal", "--resolution", "101", "--steps", "50",
                       "--seeds", "1", "--surface-points", "2", "--json", "-")
    assert code == 0 and json.loads(out)["steps"] == 50


def test_optimal_controller_is_the_full_fronts_choice():
    from gaitsynth.synthesis.pareto import optimal_controller, pareto_front

    import gaitsynth as gs

    ctx = gs.design_context(resolution=101)
    s = gs.synthesis.ParetoSettings(population=20, generations=5, check_samples=50,
                          evaluation=gs.synthesis.ObjectiveSettings(samples=21))
    full = pareto_front(ctx, s)
    assert full.check is not None and full.check.samples == 64
    for weights in ({"margin": 1.0, "nu": 1.0, "tcot": 1.0}, {"margin": 1.0}, {"nu": 1.0, "tcot": 0.2}):
        quick = optimal_controller(ctx, weights, s)
        assert quick.controller == select(full, weights).controller


def test_pareto_json_and_plot(capsys, tmp_path):
    f = tmp_path / "front.json"
    code, out, _ = run(capsys, "pareto", "--resolution", "101", "--samples", "11", "--population", "16",
                       "--generations", "3", "--check-samples", "40", "--json", str(f), "--plot", str(tmp_path / "figs"))
    assert code == 0 and "brute force: 49 controllers" in out and "thesis controller:" in out
    doc = json.loads(f.read_text())
    assert doc["objectives"] == ["margin", "step_max", "nu", "tcot"]
    assert doc["check"]["samples"] == 49 and set(doc["check"]) >= {"dominating_front", "dominated_by_front"}
    p = doc["points"][0]
    assert set(p["params"]) == {"alpha_left", "alpha_right"} and set(p["objectives"]) == set(doc["objectives"])
    assert isinstance(p["dominates_thesis"], bool) and doc["hypervolume"] >= 0 and doc["solver"]["method"] == "nsga2"
    assert (tmp_path / "figs" / "fig-pareto.png").stat().st_size > 0
    code, out, _ = run(capsys, "pareto", "--resolution", "101", "--samples", "11", "--population", "8",
                       "--generations", "1", "--check-samples", "0", "--family", "pwl:3",
                       "--objectives", "margin,step_mean", "--json", "-")
    doc = json.loads(out)
    assert code == 0 and doc["check"] is None and len(doc["points"][0]["params"]) == 3
    assert doc["thesis"]["in_family"] is False
