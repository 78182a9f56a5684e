"""The target speed as an axis (thesis Sec. 6.5, issue #12 part 1): per-target regions against
independent computations, the nominal gaits, the result's round trip and the CLI."""

import json
import math

import numpy as np
import pytest
from gaitsynth.models.ip2d import ode_replay
from gaitsynth.regions.targets import parse_target_range
from gaitsynth.studies.cli import main
from gaitsynth.synthesis.objectives import tcot_step

import gaitsynth as gs

TARGETS = np.linspace(0.15, 0.25, 3).tolist()   # the CLI's --target-range 0.15:0.25 --targets 3
RES = 21


@pytest.fixture(scope="module")
def plane():
    return gs.speed.target_regions(gs.ranger(), TARGETS, n_max=20, resolution=RES)


def test_the_regions_at_each_target_are_those_of_controllable(plane):
    """C_1, C_2, C_∞ and convergence at every target equal gs.controllable of that target alone."""
    model = gs.ranger()
    for k, vt in enumerate(TARGETS):
        seq = gs.controllable(model, vt, n_max=20, resolution=RES)
        for got, want in ((plane.c1[k], seq.sets[1]), (plane.c2[k], seq.sets[2]), (plane.c_inf[k], seq.infinity)):
            assert got.intervals.shape == want.intervals.shape
            np.testing.assert_allclose(got.intervals, want.intervals, atol=1e-9)
        assert plane.converged_at[k] == seq.converged_at
        band = seq.extended_infinity("x")
        np.testing.assert_allclose(plane.c_inf_x[k].bands, band.bands, atol=1e-9, equal_nan=True)
    assert plane.checks == []


@pytest.mark.parametrize("k", [0, 2])
def test_the_regions_agree_with_the_grid_engine(plane, k):
    """The brute-force transition grid reaches the same C_1, C_2, C_∞ to a few of its cells."""
    grid = gs.controllable(gs.ranger(), TARGETS[k], n_max=20, resolution=201, engine="grid")
    cell = 1.0 / 200
    for got, want in ((plane.c1[k], grid.sets[1]), (plane.c2[k], grid.sets[2]), (plane.c_inf[k], grid.infinity)):
        assert got.bounds == pytest.approx(want.bounds, abs=3 * cell)
        assert got.measure == pytest.approx(want.measure, abs=3 * cell)


def test_each_target_lies_in_its_regions_inside_the_viable_set(plane):
    for k, vt in enumerate(TARGETS):
        assert plane.c1[k].contains(vt).all()            # a periodic gait: v_t reaches v_t in one step
        lo, hi = plane.c_inf[k].bounds
        vlo, vhi = plane.viable.bounds
        assert vlo - 1e-6 <= lo and hi <= vhi + 1e-6
    assert np.all((plane.two_step_ratio > 0) & (plane.two_step_ratio <= 1 + 1e-12))


def test_the_nominal_gaits_are_periodic_within_the_limits_and_least_tcot(plane):
    model = gs.ranger()
    for k, vt in enumerate(TARGETS):
        g = plane.nominal[k]
        r = model.step([[vt]], [[g.x, g.p]])
        assert bool(r.ok[0]) and g.v == vt
        assert r.next_state[0, 0] == pytest.approx(vt, abs=1e-12)
        assert ode_replay(vt, g.x, g.p) == pytest.approx(vt, abs=1e-8)      # independent of the closed form
        assert 0 <= g.p <= 0.3 and 0 < g.x <= 0.9 and r.step_time[0] >= 0.4
        assert plane.tcot[k] == pytest.approx(float(tcot_step(g.x, g.p, r.duration[0])), rel=1e-12)
        # a dense brute-force scan of the periodic gaits finds none cheaper
        xs = np.linspace(0.01, 0.9, 3000)
        p = model.pushoff_for(vt, xs, vt)
        s = model.step(np.full((len(xs), 1), vt), np.c_[xs, np.where(p >= 0, p, 0.0)])
        ok = s.ok & (p >= 0)
        assert plane.tcot[k] <= float(np.min(tcot_step(xs[ok], p[ok], s.duration[ok]))) + 1e-12
        lo, hi = plane.x_range[k]
        assert lo <= g.x <= hi and lo == pytest.approx(xs[ok].min(), abs=3e-3) and hi == pytest.approx(xs[ok].max(), abs=3e-3)


def test_a_fixed_step_gives_rangers_own_gait():
    """step=0.35 at v_t = 0.19 is the nominal gait of eq. 6.2 (p* ≈ 0.046)."""
    g = gs.speed.nominal_gait(gs.ranger(), 0.19, step=0.35)
    ref = gs.models.ranger_nominal()
    assert (g.v, g.x) == (ref.v, ref.x) and g.p == pytest.approx(ref.p, abs=1e-14)
    best = gs.speed.nominal_gait(gs.ranger(), 0.19)
    assert 0.35 < best.x <= 0.9      # the least-TCOT step at Ranger's speed is longer than Ranger's


@pytest.mark.parametrize("vt", [0.0, 1.0])
def test_no_periodic_gait_is_an_error(vt):
    with pytest.raises(gs.GaitsynthError, match="periodic gait"):
        gs.speed.nominal_gait(gs.ranger(), vt)


@pytest.mark.parametrize("targets,match", [
    ([], "1..101"), (np.linspace(0.1, 0.3, 102), "1..101"), ([0.2, math.nan], "finite"), ([1.5], "state range"),
    ([0.2, 0.2], "distinct"), ("fast", "numbers"), ([0.0], "periodic gait"),
])
def test_bad_targets_are_refused(targets, match):
    with pytest.raises(gs.GaitsynthError, match=match):
        gs.speed.target_regions(gs.ranger(), targets, resolution=5)


def test_bad_settings_are_refused():
    with pytest.raises(gs.GaitsynthError, match="n_max"):
        gs.speed.target_regions(gs.ranger(), [0.2], n_max=1)
    with pytest.raises(gs.GaitsynthError, match="resolution"):
        gs.speed.target_regions(gs.ranger(), [0.2], resolution=2)
    with pytest.raises(gs.GaitsynthError, match="2D IP"):
        gs.speed.target_regions(gs.LIP2D(), [0.2])
    with pytest.raises(gs.GaitsynthError, match="step"):
        gs.speed.nominal_gait(gs.ranger(), 0.2, step=0.95)


@pytest.mark.parametrize("text,k,ok", [("0.1:0.3", 11, True), ("0.2:0.2", 1, True), ("0.3:0.1", 3, False),
                                       ("0.1:0.3", 1, False), ("0.2:0.2", 3, False), ("0.1:0.3", 102, False),
                                       ("0.1", 3, False), ("a:b", 3, False), ("nan:0.3", 3, False)])
def test_parse_target_range(text, k, ok):
    if ok:
        v = parse_target_range(text, k)
        assert len(v) == k and v[0] == float(text.split(":")[0]) and v[-1] == float(text.split(":")[1])
    else:
        with pytest.raises(gs.GaitsynthError):
            parse_target_range(text, k)


def test_json_and_save_load_round_trip(plane, tmp_path):
    doc = plane.to_json()
    assert doc["targets"] == TARGETS and set(doc["regions"]) == {"0.15", "0.2", "0.25"}
    assert set(doc["regions"]["0.2"]) == {"C_1", "C_2", "inf", "converged_at"}
    assert doc["regions"]["0.2"]["C_2"] == plane.c2[1].to_list()
    assert set(doc["nominal"]["0.2"]) >= {"v", "x", "p", "rule"} and doc["nominal"]["0.2"]["rule"] == "min-tcot"
    assert doc["controller"] is None and "speed_family" in doc["note"] and "TCOT" in doc["nominal_rule"]
    json.loads(json.dumps(doc, allow_nan=False))
    plane.save(tmp_path / "plane")
    back = gs.load(tmp_path / "plane")
    assert isinstance(back, gs.speed.TargetRegions) and gs.same(back, plane)
    assert back.to_json() == doc


def test_plot_returns_axes(plane):
    import matplotlib
    matplotlib.use("Agg")
    ax = plane.plot()
    assert ax.get_ylabel().startswith("v_t")
    import matplotlib.pyplot as plt
    plt.close(ax.figure)


def test_cli_target_range(capsys, tmp_path, plane):
    """The CLI's JSON is the library's (the module's plane: the same targets, n_max and resolution)."""
    code = main(["synthesize", "--model", "ranger", "--target-range", "0.15:0.25", "--targets", "3", "--resolution",
                 str(RES), "--json", "-", "--plot", str(tmp_path)])
    out, _ = capsys.readouterr()
    doc = json.loads(out)
    assert code == 0 and doc["targets"] == [0.15, 0.2, 0.25] and doc["checks"] == []
    lib = json.loads(json.dumps(plane.to_json()))
    assert doc["regions"] == lib["regions"] and doc["nominal"] == lib["nominal"]
    assert doc["two_step_ratio"] == lib["two_step_ratio"] and doc["model"] == "ranger"
    assert (tmp_path / "fig-target-plane.png").stat().st_size > 0


@pytest.mark.parametrize("argv,flag", [
    (["--target-range", "0.3:0.1"], "--target-range"), (["--target-range", "0.1"], "--target-range"),
    (["--target-range", "x:y"], "--target-range"), (["--target-range", "nan:0.2"], "--target-range"),
    (["--target-range", "0.1:0.3", "--targets", "1"], "--targets"),
    (["--target-range", "0.1:0.3", "--targets", "102"], "--targets"),
    (["--target-range", "0.1:0.3", "--targets", "0"], "--targets"),
    (["--target-range", "0.2:0.2", "--targets", "3"], "--targets"),
    (["--target-range", "0.1:1.5", "--targets", "2"], "--target-range"),
    (["--target-range", "0.1:0.3", "--n-max", "1"], "--n-max"),
    (["--targets", "3"], "--targets"), (["--n-max", "3"], "--n-max"), (["--design", "thesis"], "--design"),
    (["--executor", "serial"], "--executor"), (["--workers", "1"], "--workers"),
    (["--target-range", "0.1:0.3", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler applies only to --executor dask"),
    (["--target-range", "0.1:0.3", "--controller", "optimal"], "--target-range"),
])
def test_cli_bad_flags_exit_2_in_one_line(capsys, argv, flag):
    code = main(["synthesize", *argv, "--json", "-"])
    _, err = capsys.readouterr()
    assert code == 2 and flag in err and len(err.strip().splitlines()) == 1, err


def test_the_readme_numbers_at_rangers_speed():
    """README: at 0.19 the least-TCOT gait is x = 0.666, p = 0.137 (c_1 = 0.101); Ranger's x = 0.35 costs 0.117."""
    model = gs.ranger()
    best, fixed = gs.speed.nominal_gait(model, 0.19), gs.speed.nominal_gait(model, 0.19, step=0.35)
    assert best.x == pytest.approx(0.666, abs=5e-4) and best.p == pytest.approx(0.137, abs=5e-4)
    cost = [float(tcot_step(g.x, g.p, model.step([[g.v]], [[g.x, g.p]]).duration[0])) for g in (best, fixed)]
    assert cost[0] == pytest.approx(0.101, abs=5e-4) and cost[1] == pytest.approx(0.117, abs=5e-4)


def test_the_study_claims(plane):
    """The controller study's target claims (new results): the two-step ratio and the trends of C_∞ and C_1."""
    from gaitsynth.studies.claims import status_of
    from gaitsynth.studies.ranger_controller import target_claims
    by_id = {c.id: c for c in target_claims(plane)}
    assert set(by_id) == {"target-two-step-min", "target-cinf-upper-trend", "target-c1-upper-trend"}
    assert by_id["target-two-step-min"].ours == pytest.approx(float(np.min(plane.two_step_ratio)))
    top = [c.bounds[1] for c in plane.c_inf]
    assert by_id["target-cinf-upper-trend"].ours == pytest.approx(float(np.polyfit(TARGETS, top, 1)[0]), abs=1e-12)
    assert by_id["target-c1-upper-trend"].ours > 0            # C_1 reaches faster states for faster targets
    for c in by_id.values():
        assert c.status == "new" == status_of(None, c.ours, c.comparison, c.tolerance)
        assert c.explanation == c.template.format(**c.values)


def test_an_executor_gives_the_same_regions(plane):
    """Targets run through an executor give what the serial loop gives (one target, the middle one)."""
    from concurrent.futures import ThreadPoolExecutor
    done = []
    with ThreadPoolExecutor(1) as pool:
        one = gs.speed.target_regions(gs.ranger(), [TARGETS[1]], n_max=20, resolution=RES, executor=pool, progress=done.append)
    assert done == [1]
    assert gs.same(one.c1[0], plane.c1[1]) and gs.same(one.c2[0], plane.c2[1]) and gs.same(one.c_inf[0], plane.c_inf[1])
    assert gs.same(one.c_inf_x[0], plane.c_inf_x[1]) and gs.same(one.nominal[0], plane.nominal[1])
