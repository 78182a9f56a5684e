"""Never a silent wrong answer (#16): the regions check themselves against a grid probe, hostile
limits end in one line with exit status 2, and outputs are checked before any work."""

import json
import warnings

import numpy as np
import pytest
from gaitsynth.regions import nlp as nlp_module
from gaitsynth.regions import one_step as one_step_module
from gaitsynth.regions.measures import two_step_ratio
from gaitsynth.regions.plane.multistep import MultiStepNLP
from gaitsynth.regions.probe import ProbeSettings, distance_outside
from gaitsynth.regions.sequences import RegionEngine, RegionSettings
from gaitsynth.studies.cli import build_parser, flag_message, main

import gaitsynth as gs


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def fresh_solvers():
    """Solvers are built once per (model, settings) and cached: build them anew under a patch,
    and drop the patched ones afterwards."""
    nlp_module._problem.cache_clear()
    yield
    nlp_module._problem.cache_clear()


def _without_constraint_tolerances(original):
    def options(settings, tol, iters, **kw):
        out = original(settings, tol, iters, **kw)
        out.pop("ipopt.constr_viol_tol")
        out.pop("ipopt.acceptable_constr_viol_tol")
        return out
    return options


def test_the_probe_catches_defect_1_with_its_fix_reverted(monkeypatch, fresh_solvers):
    """IPOPT's default constraint tolerances and no hull fallback: the NLPs drop C_1's piece
    (C_1 = {0.3} for the LIP with l_max 3), and the grid probe says so."""
    monkeypatch.setattr(nlp_module, "ipopt_options", _without_constraint_tolerances(nlp_module.ipopt_options))
    monkeypatch.setattr(one_step_module, "HULL_FALLBACK", False)
    model = gs.LIP2D(l_max=3.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        seq = gs.controllable(model, 0.3, n_max=2, resolution=41)
    assert seq.sets[1].measure < 1e-9                      # the wrong answer ...
    messages = seq.check()
    assert any("grid probe" in m and "C_1" in m for m in messages)   # ... is caught
    assert seq.log["probe"]["outside"]["1"] > 0
    assert any("grid probe" in str(w.message) for w in caught)


def test_a_failed_hull_nlp_falls_back_to_the_samples(monkeypatch, fresh_solvers):
    """With the tolerance fix reverted but the fallback on, the hull comes from the samples: the
    answer is right (C_1 = sqrt(v_t² + x_max²) capped at the range) and the log counts it."""
    monkeypatch.setattr(nlp_module, "ipopt_options", _without_constraint_tolerances(nlp_module.ipopt_options))
    seq = gs.controllable(gs.LIP2D(l_max=3.0), 0.3, n_max=2, resolution=41)
    assert seq.log["hull_fallbacks"] >= 1
    assert seq.sets[1].bounds[1] == pytest.approx(2.0) and seq.sets[1].bounds[0] < 1e-3
    assert not seq.check()


def test_probe_agrees_on_correct_regions():
    for seq in (gs.controllable(gs.IP2D(p_max=0.1, t_min=0.7), 0.3, n_max=6, resolution=61),
                gs.viable(gs.LIP2D(t_min=0.5), n_max=6, resolution=61)):
        probe = seq.log["probe"]
        assert probe["messages"] == [] and probe["compared"] >= 1
        assert probe["worst_distance"] <= probe["slack"] * probe["spacing"]


def test_probe_can_be_switched_off():
    eng = RegionEngine(gs.IP2D(), RegionSettings(n_max=2, resolution=21,
                                                            probe=ProbeSettings(enabled=False)))
    assert "probe" not in eng.viable().log


def test_pinned_pushoff_keeps_the_ip_viable():
    """p_max = 0 pins the push-off; IPOPT's default treatment of fixed variables reported the
    feasible hull NLPs infeasible and gave V_1 = ∅.  Small steps lose little energy: V_∞ = V_0."""
    v = gs.viable(gs.IP2D(p_max=0.0), n_max=3, resolution=41)
    assert v.infinity.bounds == pytest.approx((0.0, 1.0)) and not v.check()
    grid = gs.viable(gs.IP2D(p_max=0.0), n_max=3, resolution=41, engine="grid")
    assert grid.infinity.bounds == pytest.approx((0.0, 1.0))


def test_gaps_below_the_solver_tolerance_are_merged():
    s = gs.regions.IntervalSet([[0.3, 0.3], [0.3 + 1.4e-11, 0.82]])
    assert s.to_list() == [[0.3, 0.82]]
    assert len(gs.regions.IntervalSet([[0.3, 0.3], [0.3 + 1e-6, 0.82]]).intervals) == 2


def test_distance_outside():
    s = gs.regions.IntervalSet([[0, 1], [2, 3]])
    np.testing.assert_allclose(distance_outside(np.array([-1, 0.5, 1.5, 1.9, 4]), s), [1, 0, 0.5, 0.1, 1])
    assert np.isinf(distance_outside(np.array([0.0]), gs.regions.IntervalSet.empty())).all()


def test_limits_beyond_the_computed_ranges_are_refused():
    with pytest.raises(gs.GaitsynthError, match="t_min must be <= 12"):
        gs.controllable(gs.LIP2D(t_min=20), 0.3, n_max=2, resolution=21)
    with pytest.raises(gs.GaitsynthError, match="state_max must be in"):
        gs.viable(gs.LIP2D(), state_max=1e308, n_max=2, resolution=21)
    with pytest.raises(gs.GaitsynthError, match="t_min must be < 8"):
        MultiStepNLP(gs.IP3D(t_min=9), 1)


def test_absurd_limits_are_refused_and_long_legs_compute():
    """A finite limit above 1e6 is refused (its constants broke the NLPs: C_1 = {0.3} for
    l_max = 1e308); l_max = inf (no limit) gives the unconstrained LIP's regions, C_1 = [0, S],
    in seconds (the step size is capped inside the NLPs where it cannot change the sets)."""
    with pytest.raises(gs.GaitsynthError, match=r"l_max must be > 1 and <= 1e\+06, or inf"):
        gs.LIP2D(l_max=1e308)
    assert gs.LIP2D(l_max=1e6).params.x_max == pytest.approx(1e6)
    seq = gs.controllable(gs.LIP2D(l_max=float("inf")), 0.3, n_max=2, resolution=21)
    assert seq.sets[1].bounds == pytest.approx((0.0, 2.0), abs=1e-4) and not seq.check()


@pytest.mark.parametrize("argv,needle", [
    (["regions", "--model", "lip2d", "--t-min", "20"], "--t-min must be <= 12"),
    (["regions", "--model", "ip3d", "--t-min", "9", "--resolution", "3", "--n-max", "1"], "--t-min must be < 8"),
    (["regions", "--model", "lip2d", "--state-max", "1e308"], "--state-max must be <="),
    (["step", "--model", "lip2d", "--l-max", "1e308", "--v0", "0.5", "--x", "0.9", "--t", "0.7"], "--l-max must be"),
    (["regions", "--model", "ip2d", "--state-max", "3"], "--state-max applies only"),
    (["regions", "--model", "ip3d", "--strict"], "--strict does not apply"),
    (["mpc", "--horizon", "2", "--seed", "99999999999"], "--seed"),
    (["regions", "--model", "ip3d", "--goal", "still", "--heading", "-3.14"], "--heading applies only"),
    (["regions", "--model", "ip3d", "--goal", "still", "--target", "0.3"], "--target does not apply"),
    (["pareto", "--family", "pwl:13"], "--family: family must be abs, pwl:K (K in 2..12)"),
    (["pareto", "--objectives", "margin,step_max,speed"], "--objectives: objectives must be at least two"),
    (["pareto", "--method", "eps"], "--method must be one of nsga2"),
    (["mpc", "--horizon", "1", "--initial", "0,0,0", "--plot", "figs"], "--plot applies to the evaluation"),
    (["regions", "--model", "ip2d", "--json", ""], "--json must name a file"),
    (["regions", "--model", "ip2d", "--plot", ""], "--plot must name a folder"),
    (["reproduce", "--out", ""], "--out must name a folder"),
    (["regions", "--model", "ip2d", "--json", "/proc/x.json"], "--json needs a folder it can write into"),
])
def test_hostile_flags_end_in_one_line(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_outputs_are_checked_before_the_work(capsys, tmp_path):
    afile = tmp_path / "a-file"
    afile.write_text("x")
    code, _, err = run(capsys, "regions", "--model", "ip2d", "--plot", str(afile), "--json", str(tmp_path / "r.json"))
    assert code == 2 and "is a file" in err and not (tmp_path / "r.json").exists()
    code, _, err = run(capsys, "robust-kernel", "--model", "ranger", "--noise", "v", "--plot", str(tmp_path))
    assert code == 2 and "is a folder" in err
    code, _, err = run(capsys, "regions", "--model", "ip2d", "--json", str(afile / "x.json"))
    assert code == 2 and "is a file" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]     # no probe files left behind


def test_target_outside_the_viable_set_is_refused(capsys):
    """t_min = 8 leaves the IP only speeds v0 <= 5.7e-4 (V_∞ near its upright equilibrium): the
    target 0.3 is not viable, so 'C_∞ = {0.3}' would contradict C ⊂ V.  (t_min = 14 leaves a V_1
    of 1.4e-6, narrower than the NLPs resolve, and t_min = 100 a sliver refused from the step
    time's closed form: test_fuzz_hostile.)"""
    code, _, err = run(capsys, "regions", "--model", "ip2d", "--t-min", "8", "--resolution", "41", "--n-max", "3")
    assert code == 2 and "--target" in err and "outside V_∞" in err


def test_regions_json_reports_the_probe(capsys):
    code, out, _ = run(capsys, "regions", "--model", "ip2d", "--resolution", "41", "--n-max", "2", "--json", "-")
    doc = json.loads(out)
    assert code == 0 and doc["checks"] == [] and doc["solver"]["hull_fallbacks"] == 0


def test_a_parameter_error_is_reported_with_the_commands_flag():
    parser = build_parser()
    err = gs.ParameterError("t_min must be < 12, got 13", parameter="t_min", allowed="< 12")
    assert flag_message(parser, "regions", err) == "--t-min must be < 12, got 13"
    nested = gs.ParameterError("n_max must be >= 1, got 0", parameter="settings.n_max")
    assert flag_message(parser, "regions", nested) == "--n-max must be >= 1, got 0"
    assert flag_message(parser, "regions", gs.ParameterError("tmin x", parameter="tmin")) == "tmin x"   # no such flag
    assert flag_message(parser, "regions", ValueError("t_min must be ...")) == "t_min must be ..."      # not a ParameterError


def test_controllable_regions_of_a_viable_target_lie_in_the_viable_set():
    import dataclasses
    c = gs.controllable(gs.IP2D(), 0.3, n_max=2, resolution=21)
    v = gs.viable(gs.IP2D(), n_max=2, resolution=21)
    assert c.check(viable=v) == []
    shrunk = dataclasses.replace(v, sets=[v.sets[0], gs.regions.IntervalSet([[0.2, 0.5]])], converged_at=1)
    messages = c.check(viable=shrunk)
    assert any("not inside V_1" in m for m in messages)


def test_an_unconverged_limit_is_not_reported_and_carries_its_bounds():
    c = gs.controllable(gs.IP2D(), 0.99, n_max=3, resolution=11)
    assert c.limit.status == "not_converged" and c.limit.set is None
    assert c.limit.inner == c.sets[3]
    with pytest.raises(gs.ConvergenceError, match="not known"):
        c.infinity  # noqa: B018
    short = gs.controllable(gs.IP2D(), 0.3, n_max=1, resolution=5)
    assert not short.limit.known and np.isnan(two_step_ratio(short))
