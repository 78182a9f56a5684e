"""The public API: one import, typed results that save and load with equal contents, targets in
any form, errors that name the parameter, and invariants that results check themselves."""

import dataclasses
import json
import warnings

import numpy as np
import pytest
from gaitsynth.regions.plane.counting import family_dimensions

import gaitsynth as gs


def round_trip(obj, tmp_path):
    """save -> load (by the type and by the generic loader) and to_dict -> from_dict."""
    path = obj.save(tmp_path / type(obj).__name__)
    doc = json.loads(path.read_text())                     # strict JSON, with the version
    assert doc["gaitsynth"] == gs.__version__ and doc["type"] == type(obj).__name__
    for back in (type(obj).load(path), gs.load(tmp_path / type(obj).__name__),
                 type(obj).from_dict(obj.to_dict())):
        assert type(back) is type(obj) and gs.same(back, obj)
    return type(obj).load(path)


@pytest.fixture(scope="module")
def ip_regions():
    return gs.controllable(gs.IP2D(), 0.3, resolution=61, n_max=4)


@pytest.fixture(scope="module")
def ctx():
    return gs.design_context(gs.ranger(), resolution=101)


def test_region_sequences_round_trip(ip_regions, tmp_path):
    back = round_trip(ip_regions, tmp_path)
    assert back.model == gs.IP2D() and back.settings == ip_regions.settings
    assert back.extended_infinity("x").measure == ip_regions.extended_infinity("x").measure
    viable = gs.viable(gs.LIP2D(t_min=0.5), resolution=31, n_max=3, state_max=1.5)
    round_trip(viable, tmp_path)
    grid = gs.controllable(gs.ranger(), 0.19, engine="grid", resolution=101)
    assert round_trip(grid, tmp_path).engine == "grid"


def test_same_sees_a_difference(ip_regions):
    other = dataclasses.replace(ip_regions, converged_at=(ip_regions.converged_at or 0) + 1)
    assert not gs.same(other, ip_regions)
    bands = ip_regions.extended["x"][1].bands.copy()
    bands[5, 0, 0] += 1e-12
    ext = dict(ip_regions.extended, x=[None, dataclasses.replace(ip_regions.extended["x"][1], bands=bands)])
    assert not gs.same(dataclasses.replace(ip_regions, extended=ext), ip_regions)


def test_controller_results_round_trip(ctx, tmp_path):
    ctl = gs.thesis_controller(ctx)
    round_trip(ctx, tmp_path)
    m = gs.controller_metrics(ctx, ctl, samples=41)
    assert round_trip(m, tmp_path).nu_x_max == m.nu_x_max and m.samples == 39
    sim = gs.simulate(ctx.model, ctl, ctx.gait, steps=20, m_v=np.array([0.0, 0.05, 0.3]), keep_history=True)
    assert round_trip(sim, tmp_path).failure_modes() == sim.failure_modes()
    rob = gs.robust.robustness(ctx, ctl, gs.robust.RobustnessSettings(steps=100, seeds=1, surface_points=2, tol=2e-3))
    assert round_trip(rob, tmp_path).surface.shape == (4, 3)
    front = gs.pareto_front(ctx, gs.synthesis.ParetoSettings(population=12, generations=3, check_samples=30,
                                                   evaluation=gs.synthesis.ObjectiveSettings(samples=11)))
    back = round_trip(front, tmp_path)
    assert back.document() == front.document()


def test_3d_and_walker_results_round_trip(tmp_path):
    model = gs.IP3D()
    grid = gs.plane_regions(model, gs.mpc.Goal("still"), n_max=1, gammas=[-0.3, 0.3], speeds=[0.3, 0.95])
    assert round_trip(grid, tmp_path).steps.tolist() == grid.steps.tolist()
    bnd = gs.plane_regions(model, gs.mpc.Goal("still"), n_max=1, gammas=[-0.3, 0.3], method="boundary")
    assert isinstance(round_trip(bnd, tmp_path).statuses[0][0][0], gs.regions.SolverStatus)
    ev = gs.mpc.evaluate_mpc(model, 2, gs.mpc.Goal("heading", 0.3, 0.0),
                         gs.mpc.EvaluationSettings(grid=1, trials=1, steps=2, compare=False),
                         mpc=gs.mpc.MPCSettings(compiled=False))
    back = round_trip(ev, tmp_path)
    assert back.document() == ev.document() and isinstance(back.runs[0], gs.mpc.Run)
    (gait, *_) = gs.walker.passive_gaits(0.009)
    round_trip(gait, tmp_path)
    basin = gs.walker.passive_basin(0.004, resolution=5, steps=2)
    assert round_trip(basin, tmp_path).area == basin.area
    for row in family_dimensions(model)[:1]:
        round_trip(row, tmp_path)


def test_targets_in_any_form_give_the_same_regions():
    ip = gs.IP2D()
    a = gs.controllable(ip, 0.3, resolution=41, n_max=1)
    b = gs.controllable(ip, (0.3, 0.3), resolution=41, n_max=1)
    c = gs.controllable(ip, gs.regions.IntervalSet.point(0.3), resolution=41, n_max=1)
    assert a.sets[1].to_list() == b.sets[1].to_list() == c.sets[1].to_list()
    band = gs.controllable(ip, [(0.2, 0.25), (0.3, 0.35)], resolution=41, n_max=1)
    assert band.target.measure == pytest.approx(0.1)


def test_both_engines_through_the_facade_agree():
    ip = gs.ranger()
    nlp = gs.controllable(ip, 0.19, resolution=201)
    grid = gs.controllable(ip, 0.19, resolution=201, engine="grid")
    h = 1 / 200
    assert nlp.infinity.hausdorff(grid.infinity) <= 2 * h
    assert abs(nlp.extended_infinity("x").measure - grid.extended_infinity("x").measure) < 0.02


@pytest.mark.parametrize("call, needle", [
    (lambda: gs.controllable(gs.IP2D(), 1.5), "target must lie in V_0"),
    (lambda: gs.controllable(gs.IP2D(), (0.5, 0.2)), "lo <= hi"),
    (lambda: gs.controllable(gs.IP2D(), float("nan")), "NaN"),
    (lambda: gs.controllable(gs.IP2D(), "fast"), "target"),
    (lambda: gs.viable(gs.IP2D(), n_max=0), "n_max"),
    (lambda: gs.viable(gs.IP2D(), resolution=2), "resolution"),
    (lambda: gs.viable(gs.IP2D(), engine="magic"), "engine"),
    (lambda: gs.viable(gs.IP2D(), controls=("q",)), "controls"),
    (lambda: gs.viable(gs.IP3D()), "one-dimensional"),
    (lambda: gs.IP2D(p_max=-1), "p_max"),
    (lambda: gs.IP2D(q_max=1), "q_max does not apply"),
    (lambda: gs.ranger(t_min=float("nan")), "t_min"),
    (lambda: gs.mpc.Goal("upright", 2.0), "goal speed"),
    (lambda: gs.robust.RobustnessSettings(steps=0), "steps"),
    (lambda: gs.mpc.MPCSettings(margin=-1), "margin"),
    (lambda: gs.mpc.EvaluationSettings(disturbance=(0.1, float("inf"), 0)), "disturbance"),
    (lambda: gs.mpc.EvaluationSettings(compare_compile_horizon=-1), "compare_compile_horizon"),
    (lambda: gs.mpc.EvaluationSettings(compare_compiled="yes"), "compare_compiled"),  # type: ignore[arg-type]
    (lambda: gs.plane_regions(gs.IP3D(), 0.3, method="boundary", cold_guesses=2), "cold_guesses is for method='grid'"),
    (lambda: gs.plane_regions(gs.IP3D(), 0.3, method="boundary", compile_horizon=3), "compile_horizon is for"),
    (lambda: gs.walker.passive_basin(0.05), "no stable"),
    (lambda: gs.design_context(gs.LIP2D()), "IP2D"),
    (lambda: gs.load("/nonexistent/result"), "no saved result"),
])
def test_bad_arguments_raise_gaitsynth_errors(call, needle):
    with pytest.raises(gs.GaitsynthError, match=needle) as info:
        call()
    assert isinstance(info.value, ValueError)


def test_results_check_their_invariants(ip_regions):
    assert ip_regions.check() == []
    broken = dataclasses.replace(ip_regions, sets=[ip_regions.sets[0], ip_regions.sets[2], ip_regions.sets[1],
                                                   *ip_regions.sets[3:]])
    assert any("not nested" in m for m in broken.check())
    empty = gs.regions.IntervalSet.empty()
    no_target = dataclasses.replace(ip_regions, sets=[ip_regions.sets[0], empty, *ip_regions.sets[2:]])
    assert any("target" in m for m in no_target.check())


def test_failed_invariants_warn(monkeypatch):
    from gaitsynth.regions import api
    monkeypatch.setattr(gs.regions.RegionSequence, "check", lambda self, tol=None: ["sets not nested at n = 2"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api.controllable(gs.IP2D(), 0.3, resolution=21, n_max=1)
    assert any("invariant failed" in str(w.message) for w in caught)


def test_solver_statuses_are_an_enum(ip_regions):
    assert set(ip_regions.log["statuses"]) <= {s.value for s in gs.regions.SolverStatus}
    assert gs.regions.SolverStatus.from_solver("Solve_Succeeded").ok
    assert gs.regions.SolverStatus.from_solver("Infeasible_Problem_Detected") is gs.regions.SolverStatus.INFEASIBLE
    assert not gs.regions.SolverStatus.from_solver("Something_New").ok


def test_every_model_follows_one_protocol():
    for model in (gs.IP2D(), gs.LIP2D(), gs.ranger(), gs.IP3D(), gs.SimplestWalker()):
        assert isinstance(model, gs.models.Model)
        assert model.Failure(0).name == "SUCCESS" and all(m.message for m in model.Failure)
        assert len(set(model.row_names)) == len(model.row_names) > 0
        assert len(model.next_state_names) >= len(model.state_names)
    r = gs.IP3D().step([0.1, 0.4], [0.5, 0.2, 0.1])
    assert r.failure == 0 and r.next_state.shape == (3,)
    w = gs.SimplestWalker(slope=0.009).step([0.2, -0.2])
    assert isinstance(w, gs.models.StepResult) and w.failure_enum is gs.models.WalkerFailure


def test_the_facade_is_short_and_its_namespaces_resolve():
    import types

    import gaitsynth as gs
    assert len(gs.__all__) <= 40
    for name in gs.__all__:
        assert hasattr(gs, name), name
    for ns in ("models", "regions", "synthesis", "mpc", "speed", "stones", "capture", "robust", "cache", "walker", "biped"):
        module = getattr(gs, ns)
        assert isinstance(module, types.ModuleType) and module.__doc__, ns
        missing = [n for n in module.__all__ if not hasattr(module, n)]
        assert missing == [], (ns, missing)


def test_solver_logs_add_and_round_trip_their_summary():
    import gaitsynth as gs
    Log = gs.regions.SolverLog
    seq = gs.controllable(gs.IP2D(), 0.3, n_max=2, resolution=21)
    log = Log.from_summary(seq.log)
    assert log.summary() == {k: v for k, v in seq.log.items() if k in log.summary()}
    twice = log + log
    assert twice.nlp_solves == 2 * log.nlp_solves and twice.statuses == log.statuses + log.statuses
    assert (Log() + log).summary() == log.summary()


def test_region_settings_presets():
    import gaitsynth as gs
    q, t = gs.regions.RegionSettings.quick(), gs.regions.RegionSettings.thesis()
    assert (q.resolution, q.n_max, t.resolution, t.n_max) == (201, 20, 1001, 20)
    assert gs.regions.RegionSettings.quick(n_max=5).n_max == 5
    from gaitsynth.studies.thesis_regions import RegionsStudySettings
    assert RegionsStudySettings().resolution == t.resolution and RegionsStudySettings.quick().resolution == q.resolution
