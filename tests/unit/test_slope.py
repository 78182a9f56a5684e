"""The IP on a slope and parameter axes (#13 part 3): the slope model reduces exactly to the level
one, agrees with an ODE replay with events, and its regions over the slope axis agree with the
grid engine and with the level regions at slope 0."""

import json
import math

import numpy as np
import pytest
from gaitsynth.models.ip2d import ode_replay
from gaitsynth.regions.parameters import parse_axis
from gaitsynth.studies.cli import main
from hypothesis import given, settings
from hypothesis import strategies as st

import gaitsynth as gs

RANGER = {"p_max": 0.3, "t_min": 0.4, "x_max": 0.9}


def test_slope_zero_is_the_level_model_exactly():
    rng = np.random.default_rng(3)
    s = rng.uniform(0, 1, (2000, 1))
    u = np.c_[rng.uniform(0, 2, 2000), rng.uniform(0, 0.5, 2000)]
    a, b = gs.IP2D(), gs.IP2D(slope=0.0)
    assert a == b
    ra, rb = a.step(s, u), b.step(s, u)
    assert np.array_equal(ra.next_state, rb.next_state, equal_nan=True) and np.array_equal(ra.failure, rb.failure)
    tiny = gs.IP2D(slope=1e-12).step(s, u)       # the slope branch tends to the level map
    ok = ra.ok & tiny.ok
    assert ok.sum() > 300 and (tiny.ok == ra.ok).mean() > 0.99
    np.testing.assert_allclose(tiny.next_state[ok], ra.next_state[ok], atol=1e-9)


@settings(max_examples=12, deadline=None)
@given(slope=st.floats(-0.15, 0.15), v0=st.floats(0.15, 0.85), x=st.floats(0.3, 1.2), p=st.floats(0.0, 0.25))
def test_slope_map_matches_an_ode_replay(slope, v0, x, p):
    r = gs.IP2D(slope=slope).step([[v0]], [[x, p]])
    if r.ok[0]:
        assert r.next_state[0, 0] == pytest.approx(ode_replay(v0, x, p, slope), abs=1e-8)
    else:
        _failure_confirmed(int(r.failure[0]), slope, v0, x, p)


def _failure_confirmed(reason, slope, v0, x, p):
    """A failed step of the unconstrained slope model (the draws lie in V_0, 0 <= x <= 2, p >= 0)
    fails by a constraint of the step, confirmed by energy where that is closed-form:
    θ̇²/2 + cos θ is conserved in stance (θ̈ = sin θ)."""
    assert reason in (6, 7, 9, 10), reason          # flight before/after collision, no midstance
    phi = math.asin(x / 2)
    th_minus = phi + slope
    v_minus2 = v0**2 + 2 * (1 - math.cos(th_minus))
    if reason == 6:          # leg tension cos θ - θ̇² < 0 at heel strike (its smallest along the stance)
        assert math.cos(th_minus) - v_minus2 < 1e-9
    if reason == 9:          # after the collision the energy does not reach θ = 0
        th_plus = th_minus - 2 * phi
        v_plus = math.sqrt(v_minus2) * math.cos(2 * phi) + p * math.sin(2 * phi)
        assert th_plus >= 0 or v_plus <= 0 or v_plus**2 + 2 * (math.cos(th_plus) - 1) < 1e-9


def test_most_slope_steps_are_compared_with_the_ode():
    """The hypothesis test above compares only the feasible steps: on fixed draws most are, and
    every failure is one the step's constraints give."""
    rng = np.random.default_rng(11)
    draws = np.c_[rng.uniform(-0.15, 0.15, 60), rng.uniform(0.15, 0.85, 60), rng.uniform(0.3, 1.2, 60),
                  rng.uniform(0, 0.25, 60)]
    compared = 0
    for slope, v0, x, p in draws:
        r = gs.IP2D(slope=float(slope)).step([[v0]], [[x, p]])
        if r.ok[0]:
            assert r.next_state[0, 0] == pytest.approx(ode_replay(v0, x, p, slope), abs=1e-8)
            compared += 1
        else:
            _failure_confirmed(int(r.failure[0]), slope, v0, x, p)
    assert compared >= 20, compared


def test_downhill_gives_energy_uphill_takes_it():
    """At zero push-off a downhill step gains speed that an uphill step loses (same x, v0)."""
    v = [gs.IP2D(slope=g).step([[0.4]], [[0.4, 0.0]]).next_state[0, 0] for g in (-0.05, 0.0, 0.05)]
    assert v[0] < v[1] < v[2]


def test_slope_is_validated():
    for bad in (0.6, -0.6, float("nan"), "steep"):
        with pytest.raises(gs.GaitsynthError, match="slope"):
            gs.IP2D(slope=bad)


def test_slope_axis_regions_against_the_grid_engine_and_the_level_ones():
    values = [-0.1, 0.0, 0.05]
    res = gs.regions.parameter_regions(gs.ranger(), "slope", values, 0.19, n_max=20, resolution=5)
    assert res.checks == []
    assert list(res.fatal) == [True, False, False]            # uphill 0.1 rad: no gait under Ranger's limits
    assert res.holds_target[1] and res.holds_target[2]
    level = gs.viable(gs.ranger(), n_max=20, resolution=5)
    assert res.viable[1].bounds == pytest.approx(level.infinity.bounds, abs=1e-9)
    for k, g in enumerate(values):
        grid = gs.viable(gs.IP2D(slope=g, **RANGER), n_max=30, engine="grid", resolution=201)
        h = float(np.diff(grid.domain.samples)[0])
        if res.viable[k].is_empty:
            assert grid.infinity.is_empty or grid.infinity.measure <= 2 * h
        else:
            assert res.viable[k].bounds == pytest.approx(grid.infinity.bounds, abs=2 * h)
    doc = res.to_json()
    assert doc["fatal"] == [-0.1] and doc["target_outside_viable"] == [-0.1]


def test_parameter_regions_save_and_load(tmp_path):
    res = gs.regions.parameter_regions(gs.ranger(), "slope", [0.0], 0.19, n_max=3, resolution=11)
    path = res.save(tmp_path / "axis.json")
    assert gs.same(gs.load(path), res)


@pytest.mark.parametrize("text", ["slope", "slope:a:b:3", "slope:0.1:-0.1:3", "slope:0:1:0", "slope:0:1:1000",
                                  "slope:nan:1:3"])
def test_bad_axes(text):
    with pytest.raises(gs.GaitsynthError, match="param-axis"):
        parse_axis(text)


def test_cli_parameter_axis(capsys, tmp_path):
    out = tmp_path / "axis.json"
    code = main(["regions", "--model", "ranger", "--param-axis", "slope:-0.1:0.05:2", "--resolution", "5",
                 "--n-max", "20", "--json", str(out), "--plot", str(tmp_path)])
    text, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["parameter"] == "slope" and doc["values"] == [-0.1, 0.05] and doc["fatal"] == [-0.1]
    assert (tmp_path / "fig-ranger-slope-axis.png").exists() and "fatal" in text
    code = main(["regions", "--model", "ranger", "--param-axis", "bogus:0:1:2"])
    _, err = capsys.readouterr()
    assert code == 2 and "parameter must be one of" in err
    code = main(["regions", "--model", "ranger", "--param-axis", "slope:0:0.9:2"])
    _, err = capsys.readouterr()
    assert code == 2 and "slope must be in" in err
