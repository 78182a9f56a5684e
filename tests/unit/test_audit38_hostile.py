"""Hostile review of issue #38 (audit-38): wrong limits that exit 0.  Each test states the truth
and how it is known; every one FAILS on 3ddba0f.  Run one at a time (each < 30 s)."""

from __future__ import annotations

import json
import math

import numpy as np
from gaitsynth.models.lip2d import velocity_bound_4_23
from gaitsynth.models.lip_capture import CaptureParams, LIPCapture, capture_radius
from gaitsynth.regions.convergence import sequence_limit
from gaitsynth.studies.cli import main

import gaitsynth as gs


def regions_json(tmp_path, *argv):
    """The regions JSON of a run, or ``None`` where the run was refused (exit status 2)."""
    path = tmp_path / "r.json"
    code = main(["regions", *argv, "--resolution", "51", "--json", str(path)])
    assert code in (0, 2)
    return json.loads(path.read_text()) if code == 0 else None


def honest(limit: dict, truth_hi: float) -> bool:
    """A known limit's upper end is within its stated error of the truth (or it is not known)."""
    if limit["set"] is None:
        return True
    return abs(limit["set"][-1][1] - truth_hi) <= (limit["error"] or 0.0) + 1e-12


def test_a_slow_geometric_tail_is_not_converged_within_its_stated_error():
    # Koolen: rho = e^-0.045 = 0.956 > RATIO_MAX, so no extrapolation; stationarity at 1e-6 x width
    # leaves a tail rho/(1-rho) ~ 22x larger than the stated error.
    m = LIPCapture(CaptureParams(step_max=0.8, t_min=0.045))
    lim = gs.controllable(m, 0.0, n_max="auto", resolution=11).limit
    assert honest(lim.to_json(), capture_radius(math.inf, 0.8, 0.045)), lim


def test_lip_small_t_min_c_infinity_within_its_error_of_eq_4_23(tmp_path):
    d = regions_json(tmp_path, "--model", "lip2d", "--t-min", "0.1", "--state-max", "10")
    assert d is not None
    bound = velocity_bound_4_23(gs.LIP2D(t_min=0.1).params.x_max, 0.1)      # 6.622207
    assert honest(d["limit"], bound), d["limit"]


def test_tiny_capture_regions_do_not_claim_error_zero(tmp_path):
    d = regions_json(tmp_path, "--model", "lip-capture", "--step-max", "2e-5")
    assert d is not None
    assert honest(d["limit"], capture_radius(math.inf, 2e-5, 0.3)), d["limit"]
    assert honest(d["viable_limit"], capture_radius(math.inf, 2e-5, 0.3)), d["viable_limit"]


def test_a_cut_state_range_is_no_outer_bound(tmp_path):
    # LIP with t_min = 0: eq. 4.23 gives no bound, C_inf and V_inf are unbounded; [0, state_max] is the cut.
    d = regions_json(tmp_path, "--model", "lip2d", "--state-max", "5")
    assert d is not None and d["truncated"] and d["limit"]["set"] is None, d["limit"]
    assert d["viable_limit"]["set"] is None or d["viable_limit"]["set"][-1][1] < 5, d["viable_limit"]


def test_two_tiny_pieces_are_not_swallowed(tmp_path):
    d = regions_json(tmp_path, "--model", "lip2d", "--l-max", "1.0000001", "--target", "0.3", "--target", "1.5")
    if d is None:           # refused: the pieces are narrower than the NLPs resolve
        return
    lim = d["limit"]
    # the reported C_inf must contain the proved inner bound C_n
    assert lim["set"] is None or gs.regions.IntervalSet(lim["inner"]).issubset(gs.regions.IntervalSet(lim["set"]), tol=0), lim


def test_a_bounded_limit_has_its_two_step_ratio(tmp_path):
    d = regions_json(tmp_path, "--model", "ip2d", "--p-max", "0.05", "--n-max", "36")
    known = d["limit"]["set"] is not None
    assert (d["claims"]["two_step_ratio"] is not None) == known
    assert known or "two_step_ratio" in d["claims_undefined"]


def test_the_grid_engine_does_not_claim_a_1e_6_error():
    m = LIPCapture(CaptureParams(step_max=0.8, t_min=0.3))
    lim = gs.controllable(m, 0.0, n_max="auto", resolution=101, engine="grid").limit
    assert honest(lim.to_json(), capture_radius(math.inf, 0.8, 0.3)), lim


def test_an_earlier_geometric_window_does_not_override_a_non_geometric_tail():
    e = 1 - 0.5 ** np.arange(1, 15) + 2e-5 * np.arange(1, 15)        # grows 2e-5 a step for ever
    sets = [gs.regions.IntervalSet.point(0.0)] + [gs.regions.IntervalSet([[0.0, x]]) for x in e]
    assert sequence_limit(sets, "controllable", 1e-6, domain=(0.0, 10.0)).set is None


def test_solver_failures_do_not_make_a_converged_point(tmp_path):
    # loosening l_max from 1.2 to 1e6 cannot shrink C_1 = [3.7e-6, 0.728] to {0.3}
    d = regions_json(tmp_path, "--model", "lip2d", "--l-max", "1e6", "--state-max", "1e6")
    assert d is None or d["limit"]["set"] is None or d["limit"]["set"][-1][1] >= 0.728, (d["limit"], d["solver"]["failures"])
