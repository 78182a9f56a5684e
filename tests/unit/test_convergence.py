"""When a region sequence names its limit (issue #38, items 1-4): stationary, a verified geometric
tail with its bound, closed by bounds, or not converged with its inner and outer bounds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from gaitsynth.models.lip_capture import capture_radius
from gaitsynth.regions.convergence import geometric_limit, is_stationary, paired_limits, sequence_limit
from gaitsynth.regions.plane.grid import membership
from gaitsynth.regions.plane.multistep import Goal, StepTimeBounds
from gaitsynth.studies.cli import main
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gaitsynth as gs


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# -- the pieces --------------------------------------------------------------------------------
def test_a_geometric_sequence_is_extrapolated_within_its_bound():
    q = math.exp(-0.3)
    e = np.array([capture_radius(n, 0.8, 0.3) for n in range(1, 8)])
    limit, error = geometric_limit(e)
    assert abs(limit - capture_radius(math.inf, 0.8, 0.3)) <= error
    assert error < 1e-6 and q < 1


@pytest.mark.parametrize("ends", [np.sqrt(np.arange(20, 26)),            # grows like √n: no limit
                                  0.3 + 0.004 * np.arange(6),             # grows linearly
                                  1 - 1 / np.arange(20, 26),              # algebraic, ratios creep to 1
                                  np.r_[0.1, 0.2, 0.25, 0.27, 0.28, 0.28]])  # stops: a zero difference
def test_tails_that_are_not_geometric_are_not_extrapolated(ends):
    assert geometric_limit(ends) is None


def test_stationarity_is_relative_to_the_set_size():
    tiny = gs.regions.IntervalSet([[0.3 - 3e-7, 0.3 + 3e-7]])
    wider = gs.regions.IntervalSet([[0.3 - 6e-7, 0.3 + 6e-7]])
    assert not is_stationary(tiny, wider, 1e-6)        # an absolute 1e-6 had called these equal
    big = gs.regions.IntervalSet([[0.0, 1.0]])
    assert is_stationary(big, gs.regions.IntervalSet([[0.0, 1.0 + 5e-7]]), 1e-6)
    assert is_stationary(gs.regions.IntervalSet.point(0.3), gs.regions.IntervalSet.point(0.3), 1e-6)


def test_a_growing_sequence_without_a_limit_reports_bounds_not_a_limit():
    sets = [gs.regions.IntervalSet.point(0.3)] + [gs.regions.IntervalSet([[0.3 - 0.01 * n, 0.3 + 0.01 * n]]) for n in range(1, 21)]
    lim = sequence_limit(sets, "controllable", 1e-6, domain=(0.0, 1.0))
    assert lim.status == "not_converged" and lim.set is None and np.isnan(lim.error)
    assert lim.inner is not None and lim.outer is not None
    assert lim.inner.to_list() == sets[-1].to_list() and lim.outer.to_list() == [[0.0, 1.0]]


def test_bounds_that_meet_close_the_limit():
    c = sequence_limit([gs.regions.IntervalSet.point(0.3)] + [gs.regions.IntervalSet([[0.3 - 0.1 * n, 0.3 + 0.1 * n]]) for n in (1, 2)],
                       "controllable", 1e-6, domain=(0.0, 1.0))
    v = sequence_limit([gs.regions.IntervalSet([[0.0, 1.0]]), gs.regions.IntervalSet([[0.1, 0.5]]), gs.regions.IntervalSet([[0.1, 0.5]])],
                       "viable", 1e-6, domain=(0.0, 1.0))
    assert v.status == "converged"
    c_closed, _ = paired_limits(c, v, 1e-6, target_viable=True)
    assert c_closed.status == "bounded" and c_closed.set is not None
    assert c_closed.set.bounds == pytest.approx((0.1, 0.5), abs=1e-15)
    c_open, _ = paired_limits(c, v, 1e-6, target_viable=False)     # without a viable target: nothing proved
    assert c_open.status == "not_converged"


# -- the cases of the issue ----------------------------------------------------------------------
def test_koolen_c_infinity_is_the_limit_to_1e_6():
    c = gs.controllable(gs.LIPCapture(step_max=0.8, t_min=0.3), 0.0, n_max=20, resolution=41)
    d_inf = capture_radius(math.inf, 0.8, 0.3)
    assert c.limit.status == "extrapolated"
    assert c.infinity.bounds == pytest.approx((-d_inf, d_inf), abs=1e-6)
    assert c.last.bounds[1] < d_inf - 1e-3          # C_20 itself is 5.7e-3 short


def test_an_unconverged_c_infinity_is_not_reported(capsys, tmp_path):
    path = tmp_path / "r.json"
    code, out, _ = run_cli(capsys, "regions", "--model", "ip2d", "--p-max", "0.05", "--n-max", "20",
                           "--resolution", "51", "--json", str(path))
    doc = json.loads(path.read_text())
    assert code == 0 and "WARNING: C_∞ not reached" in out
    assert doc["controllable"]["inf"] is None and doc["limit"]["status"] == "not_converged"
    assert doc["limit"]["inner"] == doc["controllable"]["20"] and doc["limit"]["outer"] == [[0.0, 1.0]]
    assert all(doc["claims"][k] is None for k in ("two_step_ratio", "viable_not_controllable"))
    assert set(doc["claims_undefined"]) >= {"two_step_ratio", "viable_not_controllable"}


@pytest.mark.slow
def test_n_max_auto_goes_on_until_c_infinity_is_reached(capsys, tmp_path):
    path = tmp_path / "r.json"
    code, out, _ = run_cli(capsys, "regions", "--model", "ip2d", "--p-max", "0.05", "--resolution", "51",
                           "--json", str(path))
    doc = json.loads(path.read_text())
    assert code == 0 and "WARNING" not in out
    assert doc["limit"]["status"] == "converged" and doc["controllable"]["inf"] == [[0.0, 1.0]]
    assert 30 <= doc["converged_at"] <= 40          # 36 at 1001 samples (the issue's --n-max 60 run)


@pytest.mark.parametrize("argv", [("--model", "lip2d", "--l-max", "1.0000001"),
                                  ("--model", "lip-capture", "--step-max", "1e-6"),
                                  ("--model", "lip-capture", "--step-max", "1e-9")])
def test_sets_narrower_than_the_nlps_resolve_are_refused(capsys, argv):
    code, _, err = run_cli(capsys, "regions", *argv, "--resolution", "21", "--n-max", "3")
    last = err.strip().splitlines()[-1]
    assert code == 2 and "Traceback" not in err and last.startswith("gaitsynth: error:")
    assert "narrower than the boundary NLPs resolve" in last


def test_a_looser_ip3d_safeguard_keeps_the_default_grids_states():
    ip = gs.IP3D()
    goal = Goal("upright", 0.3)
    kw = {"gammas": np.linspace(-0.45, 0.45, 3), "speeds": np.linspace(0.1, 0.8, 3), "compiled": False}
    default = membership(ip, goal, 1, **kw)
    loose = membership(ip, goal, 1, bounds=StepTimeBounds(min_step_time=0.0), **kw)
    assert not default.lost_to(loose).any()
    assert loose.area(1) >= default.area(1)
    assert loose.undecided == int((loose.steps == 0).sum())


# -- properties over random limits ---------------------------------------------------------------
limits = st.fixed_dictionaries({"p_max": st.sampled_from([0.05, 0.1, 0.25, math.inf]),
                                "t_min": st.sampled_from([0.0, 0.3, 0.5]),
                                "x_max": st.sampled_from([0.3, 0.6, math.inf])})


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(limits, st.sampled_from(["p_max", "t_min", "x_max"]))
def test_every_reported_limit_is_known_and_loosening_never_shrinks(lim, loosen):
    strict_model = gs.IP2D(**lim)
    looser = dict(lim)
    looser[loosen] = {"p_max": 2 * lim["p_max"], "x_max": 2 * lim["x_max"], "t_min": lim["t_min"] / 2}[loosen]
    if looser == lim:                 # t_min = 0 and p_max, x_max = inf cannot be loosened: tighten the base instead
        strict_model = gs.IP2D(**{**lim, loosen: {"p_max": 0.1, "x_max": 0.3, "t_min": 0.5}[loosen]})
    kw = {"n_max": 6, "resolution": 21}
    for model in (strict_model, gs.IP2D(**looser)):
        for seq in (gs.viable(model, **kw), gs.controllable(model, 0.3, **kw)):
            L = seq.limit
            if L.known:       # stationary, or extrapolated / closed with a finite bound
                assert L.set is not None and np.isfinite(L.error) and L.status != "not_converged"
                if L.status == "converged":
                    assert is_stationary(seq.sets[L.at], seq.last, 1e-6)
            else:
                with pytest.raises(gs.ConvergenceError):
                    seq.infinity  # noqa: B018
                assert L.inner is not None or L.outer is not None
    h = 1 / 20
    a, b = gs.controllable(strict_model, 0.3, **kw), gs.controllable(gs.IP2D(**looser), 0.3, **kw)
    for n in range(1, min(a.n, b.n) + 1):
        assert a.sets[n].issubset(b.sets[min(n, b.n)], tol=1e-6), (n, a.sets[n], b.sets[n])
    va, vb = gs.viable(strict_model, **kw), gs.viable(gs.IP2D(**looser), **kw)
    assert va.last.issubset(vb.last, tol=h)
