"""The passive simplest walker: Garcia et al.'s fixed points, the two integrators, the axes
mapping, the basin, and the `gaitsynth passive` command."""

import json

import numpy as np
import pytest
from gaitsynth.models.simplest_walker import SimplestWalker, WalkerParams
from gaitsynth.models.walker_gaits import from_thesis_axes, gaits, to_thesis_axes
from gaitsynth.studies.cli import main
from gaitsynth.studies.passive_walker import ip_yardstick

import gaitsynth as gs

# Garcia, Chatterjee, Ruina, Coleman (1998), gamma = 0.009, from their published code ("to 1e-10")
GARCIA_LONG = (0.20031090049483, -0.19983247291764)
GARCIA_SHORT_THETA = 0.19393736960624


@pytest.fixture(scope="module")
def g9():
    return {g.kind: g for g in gaits(0.009)}


def test_fixed_points_match_garcia(g9):
    lp, sp = g9["long-period"], g9["short-period"]
    assert lp.theta == pytest.approx(GARCIA_LONG[0], abs=1e-6)
    assert lp.thetadot == pytest.approx(GARCIA_LONG[1], abs=1e-6)
    assert sp.theta == pytest.approx(GARCIA_SHORT_THETA, abs=1e-6)
    assert lp.stable and not sp.stable
    # the Floquet multipliers again from the other integrator (vectorised RK4, central differences)
    for g in (lp, sp):
        w, z, h = SimplestWalker(slope=0.009), np.array([g.theta, g.thetadot]), 1e-6
        cols = [(w.step(z + h * e, method="rk4", dt=0.001).next_state - w.step(z - h * e, method="rk4", dt=0.001).next_state)
                / (2 * h) for e in np.eye(2)]
        other = np.sort(np.abs(np.linalg.eigvals(np.column_stack(cols))))
        np.testing.assert_allclose(np.sort(np.abs(g.multipliers)), other, rtol=1e-3)


def test_vectorised_integrator_agrees_with_solve_ivp():
    w = SimplestWalker(slope=0.006)
    rng = np.random.default_rng(0)
    th, thd = rng.uniform(0.15, 0.22, 40), rng.uniform(-0.22, -0.15, 40)
    states = np.c_[th, thd]
    many = w.step(states, method="rk4", dt=0.005)
    ode = w.step(states)
    np.testing.assert_array_equal(ode.failure, many.failure)
    ok = ode.ok
    assert ok.sum() >= 5 and (~ok).sum() >= 5     # both outcomes compared
    np.testing.assert_allclose(many.next_state[ok], ode.next_state[ok], atol=1e-6)
    np.testing.assert_allclose(many.period[ok], ode.period[ok], atol=1e-6)


def test_thesis_axes_round_trip():
    v, x = np.array([0.05, 0.2, 0.4]), np.array([0.3, 0.5, 0.7])
    th, thd = from_thesis_axes(v, x, 0.004)
    v2, x2 = to_thesis_axes(th, thd, 0.004)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    np.testing.assert_allclose(x2, x, atol=1e-12)


def test_basin_is_a_small_fraction_of_the_ip_region():
    """The basin's area converges with the grid: at 25 and 49 points per axis it agrees within the
    area of its boundary cells, and it is a fraction of a percent of the IP's C̄_∞^x (thesis text:
    0.6%, Sec. 3.3)."""
    coarse = gs.walker.passive_basin(0.004, resolution=25, steps=25)
    fine = gs.walker.passive_basin(0.004, resolution=49, steps=25)
    ip_area = ip_yardstick(fine).extended_infinity("x").measure
    boundary_cells = np.sum(coarse.basin ^ np.roll(coarse.basin, 1, axis=0)) + np.sum(coarse.basin ^ np.roll(coarse.basin, 1, axis=1))
    assert 0 < coarse.area and abs(coarse.area - fine.area) <= boundary_cells * coarse.cell
    assert 0.003 < fine.area / ip_area < 0.009


def test_slope_validation_and_no_gait_answer(capsys):
    with pytest.raises(ValueError, match="slope"):
        WalkerParams(slope=0.0)
    with pytest.raises(ValueError, match="slope"):
        WalkerParams(slope=1.0)
    assert main(["passive", "--slope", "0.05", "--resolution", "5", "--steps", "2", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["basin_area"] is None and "no stable" in doc["note"]


@pytest.mark.parametrize("argv", [["--slope", "0"], ["--slope", "-0.1"], ["--slope", "0.8"],
                                  ["--slope", "0.004", "--resolution", "2"]])
def test_passive_bad_input_exits_2(capsys, argv):
    assert main(["passive", *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--" in err


@pytest.fixture
def newton_budget(monkeypatch):
    """Count the Newton solves of the continuation, failing fast past ``limit`` (the old fixed
    0.0005 steps needed about 1400 per gait to reach γ = 0.7 and ran for minutes)."""
    import gaitsynth.models.walker_gaits as wg

    calls, limit, solve = [], 150, wg.find_gait

    def counted(*args, **kwargs):
        calls.append(args[0].slope)
        assert len(calls) <= limit, f"more than {limit} Newton solves"
        return solve(*args, **kwargs)

    monkeypatch.setattr(wg, "find_gait", counted)
    return calls


def test_passive_at_a_steep_slope_ends_in_seconds(capsys, newton_budget):
    """Issue #16: `gaitsynth passive --slope 0.7` ran forever (1400 continuation steps per gait)."""
    assert main(["passive", "--slope", "0.7", "--resolution", "5", "--steps", "2", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [g["kind"] for g in doc["gaits"]] == ["long-period", "short-period"] and doc["basin_area"] is None
    w = SimplestWalker(slope=0.7)
    for g in doc["gaits"]:                      # true fixed points of the step map, not budget leftovers
        z = np.array([g["theta"], g["thetadot"]])
        np.testing.assert_allclose(w.step(z).next_state, z, atol=1e-9)
    assert len(newton_budget) < 150


@pytest.mark.parametrize("slope,expected", [
    # the same branches continued in fixed small steps in γ (0.002 up to 0.369; the old 0.0005 down to 0.0001)
    (0.369, {"long-period": (0.6369405240590376, -0.28341309113820884),
             "short-period": (0.58204941811502, -0.3835797733893454)}),
    (0.0001, {"long-period": (0.045049148, -0.0469792271), "short-period": (0.0437890075, -0.0476579903)}),
])
def test_adaptive_continuation_stays_on_its_branch(slope, expected, newton_budget):
    found = {g.kind: (g.theta, g.thetadot) for g in gaits(slope)}
    for kind, z in expected.items():
        assert found[kind] == pytest.approx(z, abs=1e-9)


def test_continuation_budget_ends_with_a_slope_error(capsys, monkeypatch):
    import gaitsynth.models.walker_gaits as wg
    monkeypatch.setattr(wg, "MAX_SOLVES", 3)
    with pytest.raises(gs.GaitsynthError, match="slope 0.3"):
        gaits(0.3)
    assert main(["passive", "--slope", "0.3"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--slope 0.3" in err


@pytest.mark.parametrize("argv,needle", [
    (["--resolution", "402"], "--resolution"), (["--steps", "2001"], "--steps"),
    (["--resolution", "401", "--steps", "41"], "--resolution² x --steps"),
])
def test_passive_caps_bound_the_basin_work(capsys, argv, needle):
    """The basin's cost grows as resolution² x steps: 2001² x 10000 (allowed before) took days."""
    assert main(["passive", "--slope", "0.004", *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err
