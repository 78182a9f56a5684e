"""A controller of (v, v_t) and closed-loop speed tracking (thesis Sec. 6.5, issue #12 parts 2-3):
the family reproduces its design targets, the look-up table its nodes, noise-free schedules
walk without a failure, seeded runs repeat, results round-trip, and the CLI fills its blocks."""

import json

import numpy as np
import pytest
from gaitsynth.regions import RegionEngine, RegionSettings
from gaitsynth.studies.cli import main
from gaitsynth.synthesis.objectives import pushoff_interval, signed_distance
from gaitsynth.synthesis.speed_control import PARAMS, _design

import gaitsynth as gs
from gaitsynth.io import dumps

TARGETS = [0.1, 0.2, 0.3]
RES = 11
NOISE = (0.02, 0.01, 0.01)
V = np.linspace(0.02, 0.8, 157)


@pytest.fixture(scope="module")
def family():
    return gs.speed.speed_family(gs.ranger(), TARGETS, resolution=RES)


@pytest.fixture(scope="module")
def thesis_family():
    return gs.speed.speed_family(gs.ranger(), TARGETS, resolution=RES, design="thesis")


@pytest.fixture(scope="module")
def lookup(family):
    return family.lookup(3)


def schedules():
    return {"steps": gs.speed.step_schedule([0.1, 0.3, 0.2, 0.1], 40), "ramp": gs.speed.ramp_schedule(0.1, 0.3, 60, 30),
            "random": gs.speed.random_schedule(0.1, 0.3, 8, 30, seed=0)}


def test_each_target_gets_the_ch6_design_by_the_thesis_rules(thesis_family):
    """θ per target: Ranger's step size, p* periodic at v_t, α from the boundary fit, the 6.13 tuning."""
    model, rules = gs.ranger(), thesis_family
    assert rules.design == "thesis" and rules.to_json()["design"] == "thesis"
    for k, vt in enumerate(TARGETS):
        g = rules.gaits[k]
        assert g.v == vt and g.x == 0.35
        assert model.step([[vt]], [[g.x, g.p]]).next_state[0, 0] == pytest.approx(vt, abs=1e-9)
        row = dict(zip(PARAMS, rules.designed[k]))
        assert row["p_star"] == g.p and row["alpha_p"] == 1.0 and row["beta_p"] == 0.2
        assert 0.5 < row["alpha"] < 1.2
        assert row["p0"] - 0.2 * vt > row["p_star"]          # the small-velocity line above p* at v*
        assert rules.metrics[k] is not None
    _, ctl, _ = _design(model, 0.2, RES, 0.35, design="thesis")
    assert gs.same(ctl, rules.controllers[1])


def test_the_optimised_design_does_at_least_as_well_on_its_objectives(family, thesis_family):
    """The default design: per target, the slope α whose curve has the fewest samples outside
    C̄_∞^x or without a push-off that makes the step and then the largest margin to its boundary
    (no slope of a fine scan does better), the nominal gait kept, at least the thesis rules'
    share inside on the same regions, and the same push-off rule."""
    model, rules = gs.ranger(), thesis_family
    assert family.design == "optimised"
    for k, vt in enumerate(TARGETS):
        g, ctl, opt, thr = family.gaits[k], family.controllers[k], family.metrics[k], rules.metrics[k]
        assert opt is not None and thr is not None
        x, p = ctl(np.array([vt]))
        assert x[0] == pytest.approx(g.x, abs=1e-12) and p[0] == pytest.approx(g.p, abs=1e-12)   # fixed point kept
        assert opt.inside_fraction >= thr.inside_fraction
        assert ctl.push == rules.controllers[k].push          # the same push-off rule (6.13)
        ctx = gs.synthesis.DesignContext(model, g, _regions(model, vt))
        v = np.linspace(*ctx.c_inf.bounds, 41)[1:-1]
        v = v[np.abs(v - vt) > 1e-9]
        slopes = np.linspace(0, 3, 601)[:, None]          # every slope's curve in one vectorised call
        xs = g.x + slopes * np.abs(v - vt)
        vs = np.broadcast_to(v, xs.shape)
        d = signed_distance(np.c_[vs.ravel(), xs.ravel()], ctx.step_region).reshape(xs.shape)
        no_push = np.isnan(pushoff_interval(model, vs, xs)[0])
        scan = list(zip((np.sum(d < 0, axis=1) + no_push.sum(axis=1)).tolist(), d.min(axis=1).tolist()))
        x = ctl.step(v)
        mine = int(np.sum(signed_distance(np.c_[v, x], ctx.step_region) < 0) + np.isnan(pushoff_interval(model, v, x)[0]).sum())
        fewest = min(b for b, _ in scan)
        assert mine == fewest and max(m for b, m in scan if b == fewest) <= opt.margin_min + 1e-6


def _regions(model, vt):
    return RegionEngine(model, RegionSettings(resolution=RES)).controllable(gs.regions.IntervalSet.point(vt))


def test_family_walks_at_its_targets_by_the_step_map(family):
    """Against the model's step map (not the fit): at each node the family's (x*, p*) is a periodic
    gait at v_t, between the nodes the interpolated one is periodic to the fit's accuracy, and its
    closed loop settles at the commanded speed."""
    model = gs.ranger()
    for vt in (0.1, 0.15, 0.2, 0.25, 0.3):
        th = dict(zip(PARAMS, family.theta(vt)))
        nxt = model.step([[vt]], [[th["x_star"], th["p_star"]]]).next_state[0, 0]
        assert abs(nxt - vt) <= (1e-9 if vt in TARGETS else 2e-4), vt
        ctl, v = family.controller_at(vt), vt + 0.02
        for _ in range(60):
            x, p = ctl(np.array([v]))
            v = model.step([[v]], [[x[0], p[0]]]).next_state[0, 0]
        assert abs(v - vt) <= (1e-9 if vt in TARGETS else 5e-4), vt
    for k, vt in enumerate(TARGETS):
        x, p = family.control(V, vt)
        xd, pd = family.controllers[k](V)
        np.testing.assert_allclose(x, xd, atol=1e-9)
        np.testing.assert_allclose(p, pd, atol=1e-9)
        xa, pa = family.controller_at(vt)(V)
        np.testing.assert_allclose(xa, xd, atol=1e-9)
        np.testing.assert_allclose(pa, pd, atol=1e-9)


def test_family_with_a_lower_degree_states_its_residual():
    fam = gs.speed.speed_family(gs.ranger(), [0.1, 0.15, 0.2, 0.25, 0.3], degree=1, resolution=RES)
    assert fam.degree == 1
    fitted = np.array([fam.theta(v) for v in fam.targets])
    np.testing.assert_allclose(np.abs(fitted - fam.designed).max(0), fam.residual, atol=1e-12)
    assert fam.residual[PARAMS.index("p_star")] > 0               # p*(v_t) is not linear
    assert fam.residual[PARAMS.index("x_star")] == 0


def test_lookup_equals_its_nodes_exactly_and_blends_between(family, lookup):
    assert list(lookup.targets) == TARGETS
    for k, vt in enumerate(TARGETS):
        x, p = lookup.control(V, vt)
        xd, pd = lookup.controllers[k](V)
        assert np.array_equal(x, xd) and np.array_equal(p, pd)
    x, p = lookup.control(V, 0.125)
    (x0, p0), (x1, p1) = lookup.controllers[0](V), lookup.controllers[1](V)
    np.testing.assert_allclose(x, 0.75 * x0 + 0.25 * x1, atol=1e-15)
    np.testing.assert_allclose(p, 0.75 * p0 + 0.25 * p1, atol=1e-15)
    for outside, end in ((0.05, 0), (0.4, 2)):                      # clamped at the ends
        assert np.array_equal(lookup.control(V, outside)[0], lookup.controllers[end](V)[0])
    assert gs.same(gs.speed.speed_lookup(gs.ranger(), TARGETS, resolution=RES), lookup)


def test_noise_free_schedules_walk_without_a_failure(family, lookup):
    model = gs.ranger()
    for ctl in (family, lookup):
        for name, sched in schedules().items():
            r = gs.speed.track(model, ctl, sched)
            assert not r.failed and r.fail_step == -1, (ctl.kind, name, r.reason)
            assert np.isfinite(r.velocity).all() and r.tracking_error < 0.03 and 0 < r.tcot < 1
    r = gs.speed.track(model, family, schedules()["steps"])          # each step command is reached
    assert len(r.settle) == 3 and (r.settle >= 0).all() and r.settle.max() <= 10
    assert abs(r.velocity[-1] - 0.1) < 1e-3


def test_seeded_runs_repeat_and_both_controllers_see_the_same_noise(family, lookup):
    model, sched = gs.ranger(), schedules()["random"]
    a = gs.speed.track(model, family, sched, noise=NOISE, seed=3)
    b = gs.speed.track(model, family, sched, noise=NOISE, seed=3)
    c = gs.speed.track(model, family, sched, noise=NOISE, seed=4)
    assert gs.same(a, b) and not np.array_equal(a.velocity, c.velocity)
    # at a node command the two controllers coincide (to the fit residual): the same seed, the same run
    node = gs.speed.step_schedule([0.2], 80)
    np.testing.assert_allclose(gs.speed.track(model, family, node, noise=NOISE, seed=5).velocity,
                               gs.speed.track(model, lookup, node, noise=NOISE, seed=5).velocity, atol=1e-9)
    assert a.noise == NOISE and a.seed == 3 and gs.speed.track(model, family, sched).seed is None


def test_a_large_noise_fails_and_says_where(family):
    r = gs.speed.track(gs.ranger(), family, gs.speed.step_schedule([0.2], 200), noise=(0.3, 0.0, 0.0), seed=0)
    assert r.failed and 0 <= r.fail_step < 200 and r.reason
    assert np.isnan(r.velocity[r.fail_step + 1:]).all() and r.summary()["failures"] == 1


def test_settle_counts_steps_to_within_5_percent(family):
    r = gs.speed.track(gs.ranger(), family, gs.speed.step_schedule([0.2, 0.3], 30))
    k = 30 + int(r.settle[0])
    assert abs(r.velocity[k] - 0.3) <= 0.05 * 0.3 < abs(r.velocity[k - 1] - 0.3)


def test_max_jump(family, lookup):
    model = gs.ranger()
    for ctl in (family, lookup):
        assert gs.speed.max_jump(model, ctl, 0.1, 0.3) == pytest.approx(0.2)       # the whole range is followed
        assert gs.speed.max_jump(model, ctl, 0.2, 0.2) == 0.0
    j = gs.speed.max_jump(model, lookup, 0.05, 0.7, tol=1e-2)                     # clamped beyond its nodes
    assert 0 < j < 0.65


def test_results_round_trip(tmp_path, family, lookup):
    r = gs.speed.track(gs.ranger(), lookup, schedules()["steps"], noise=NOISE, seed=1)
    for obj, cls in ((family, gs.speed.SpeedFamily), (lookup, gs.speed.SpeedLookup), (r, gs.speed.TrackingResult)):
        back = cls.load(obj.save(tmp_path / cls.__name__))
        assert gs.same(back, obj)
    back = gs.speed.SpeedFamily.load(tmp_path / "SpeedFamily")
    np.testing.assert_array_equal(back.control(V, 0.17)[1], family.control(V, 0.17)[1])
    doc = json.loads(dumps(family.to_json()))          # how every JSON is written (NaN -> null)
    assert set(doc["coef"]) == set(PARAMS) and set(doc["designed"]) == {"0.1", "0.2", "0.3"}


@pytest.mark.parametrize("call,match", [
    (lambda: gs.speed.speed_family(gs.ranger(), [0.2, 0.1]), "increasing"),
    (lambda: gs.speed.speed_family(gs.ranger(), [0.1, 0.2], degree=6), "degree"),
    (lambda: gs.speed.speed_family(gs.IP3D(), [0.1, 0.2]), "2D IP"),
    (lambda: gs.speed.step_schedule([0.1, -0.2]), "> 0"),
    (lambda: gs.speed.step_schedule([], 3), "at least one"),
    (lambda: gs.speed.ramp_schedule(0.1, 0.3, 0), "ramp"),
    (lambda: gs.speed.random_schedule(0.3, 0.1), "lo <= hi"),
    (lambda: gs.speed.speed_family(gs.ranger(), [0.1, 0.2], sequences=[]), "sequences"),
])
def test_bad_inputs_raise(call, match):
    with pytest.raises(gs.GaitsynthError, match=match):
        call()


def test_track_rejects_bad_noise_and_schedules(family):
    for kw in ({"noise": (0.1, 0.1)}, {"noise": (-0.1, 0, 0)}, {"schedule": []}, {"schedule": [0.1, np.nan]}):
        args = {"schedule": [0.2] * 3, **kw}
        with pytest.raises(gs.GaitsynthError):
            gs.speed.track(gs.ranger(), family, args.pop("schedule"), **args)
    with pytest.raises(gs.GaitsynthError, match="controller"):
        gs.speed.track(gs.ranger(), object(), [0.2])


def test_cli_fills_controller_lookup_and_tracking(capsys, tmp_path, family, lookup):
    path = tmp_path / "t.json"
    code = main(["synthesize", "--model", "ranger", "--target-range", "0.1:0.3", "--targets", "3", "--resolution",
                 str(RES), "--json", str(path)])
    out, _ = capsys.readouterr()
    doc = json.loads(path.read_text())
    assert code == 0 and "note" not in doc
    # designed on the plane's own sequences: the same as the family designed on fresh ones
    assert doc["controller"] == json.loads(dumps(family.to_json()))
    assert doc["lookup"] == json.loads(dumps(lookup.to_json()))
    for kind in ("family", "lookup"):
        t = doc["tracking"][kind]
        assert {"failures", "steps_to_5pct_median", "tracking_error", "tcot", "max_jump"} <= set(t)
        assert t["noise_free_failures"] == 0 and t["runs"] == 12 and t["max_jump"] == pytest.approx(0.2)
        assert any(line.strip().startswith(f"{kind}:") for line in out.splitlines())
    assert "family of degree 2" in out


def test_cli_degree_flag_needs_target_range(capsys):
    assert main(["synthesize", "--degree", "1", "--json", "-"]) == 2
    assert "--degree" in capsys.readouterr().err
    assert main(["synthesize", "--target-range", "0.1:0.3", "--degree", "6", "--json", "-"]) == 2


def test_the_study_claims(family, lookup):
    """The controller study's speed claims (new results): no noise-free failures, the tracking errors, max jump."""
    from gaitsynth.studies.ranger_controller import speed_claims
    tracking = {c.kind: gs.speed.speed_tracking(c, 0.1, 0.3) for c in (family, lookup)}
    for t in tracking.values():   # a typed report that saves as the command's JSON
        assert isinstance(t, gs.speed.TrackingReport) and t.to_json()["runs"] == t.runs == len(t.per_run)
    by_id = {c.id: c for c in speed_claims(tracking, 0.1, 0.3)}
    assert set(by_id) == {f"speed-{k}-{n}" for k in ("family", "lookup")
                          for n in ("noise-free-failures", "tracking-error", "max-jump")}
    for kind in ("family", "lookup"):
        assert by_id[f"speed-{kind}-noise-free-failures"].ours == 0
        # the mean from the runs themselves: over those where it is defined, and the claim says how many
        runs = tracking[kind].per_run
        defined = [r["tracking_error"] for r in runs if r["tracking_error"] is not None and np.isfinite(r["tracking_error"])]
        c = by_id[f"speed-{kind}-tracking-error"]
        assert c.ours == pytest.approx(np.mean(defined))
        assert f"over the {len(defined)} of its {len(runs)} tracking runs" in c.description
        assert c.values["left"] == len(runs) - len(defined)
        assert c.values["failed"] == sum(bool(r["failures"]) for r in runs)
        assert by_id[f"speed-{kind}-max-jump"].ours == pytest.approx(0.2)
    for c in by_id.values():
        assert c.status == "new" and c.thesis is None
        assert c.explanation == c.template.format(**c.values)


def test_a_single_target():
    fam = gs.speed.speed_family(gs.ranger(), [0.2], resolution=RES)
    lk = fam.lookup(1)
    assert fam.degree == 0 and fam.residual.max() == 0
    assert np.array_equal(lk.control(V, 0.25)[1], fam.controllers[0](V)[1])
    r = gs.speed.track(gs.ranger(), lk, gs.speed.step_schedule([0.2], 30))
    assert not r.failed and len(r.settle) == 0 and np.isnan(r.settle_median)
    assert r.summary()["steps_to_5pct_median"] is None and gs.speed.max_jump(gs.ranger(), fam, 0.2, 0.2) == 0.0
