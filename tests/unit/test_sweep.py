"""The sweep of regions.sweep: the closed-form intervals of the IP's push-off and the LIP's step
time against the numeric step,
the sweep's band ends against the boundary NLPs and dense scans, and its place in the engine
(witnesses replay, fallbacks counted, the NLP path kept)."""

import math

import numpy as np
import pytest
from gaitsynth.models import IP2D, LIP2D, Bounded, IP2DParams
from gaitsynth.models.ip2d import inf_step_size_3_20
from gaitsynth.regions import IntervalSet, NLPSettings, RegionEngine, RegionSettings, verify_region
from gaitsynth.regions.sweep import sweepable, swept_bands
from hypothesis import given, settings
from hypothesis import strategies as st

LIMITS = [IP2DParams(), IP2DParams(p_max=0.3, t_min=0.4, x_max=0.8), IP2DParams(slope=0.1),
          IP2DParams(slope=-0.2, p_max=0.5)]


def _interval_is_exact(model, rng, v0, x, a, b, q_range):
    """The model's control_interval against its numeric step: a value of the interval control
    clearly inside [q_lo, q_hi] makes a feasible step landing in [a, b], one clearly outside
    does not.  Half the values are drawn over ``q_range``, half within 1e-3 of q_lo."""
    n = len(v0)
    lo, hi = model.control_interval(v0[:, None], x[:, None], a, b)
    q = np.where(rng.random(n) < 0.5, rng.uniform(*q_range, n), np.where(np.isfinite(lo), lo, 0) + rng.normal(0, 1e-3, n))
    r = model.step(v0[:, None], np.c_[x, q], timing=False)
    v1 = r.next_state[:, 0]
    feasible = r.ok & (v1 >= a - 1e-12) & (v1 <= b + 1e-12)
    tol = 1e-9
    assert feasible.any()   # not vacuous (the narrowest limits leave ~0.5% of the points feasible)
    assert not (((q >= lo + tol) & (q <= hi - tol)) & ~feasible).any()
    assert not (((q < lo - tol) | (q > hi + tol) | (lo > hi)) & feasible).any()


@settings(max_examples=60, deadline=None)
@given(k=st.integers(0, len(LIMITS) - 1), seed=st.integers(0, 2**31 - 1))
def test_pushoff_interval_is_exactly_the_feasible_pushoffs(k, seed):
    """Every row of 3.15, 3.31, x <= x_max and the slope's rows (IP2D.pushoff_interval)."""
    rng = np.random.default_rng(seed)
    n = 4000
    a = rng.uniform(0, 1, n)
    _interval_is_exact(IP2D(LIMITS[k]), rng, rng.uniform(0, 1, n), rng.uniform(0, 2, n), a,
                       a + rng.uniform(0, 0.3, n), (-0.1, 2.0))


LIP_LIMITS = [{}, {"l_max": 1.2}, {"l_max": 1.2, "t_min": 0.5}, {"t_min": 0.3}, {"l_max": 1.05, "t_min": 0.2}]


@settings(max_examples=40, deadline=None)
@given(k=st.integers(0, len(LIP_LIMITS) - 1), seed=st.integers(0, 2**31 - 1))
def test_lip_step_time_interval_is_exactly_the_feasible_step_times(k, seed):
    """The same for the LIP's step time (4.10-4.12, 4.21), v0 = 0 and x = 0 among the points."""
    rng = np.random.default_rng(seed)
    n = 4000
    v0, x = rng.uniform(0, 2, n), rng.uniform(0, 3, n)
    v0[:100], x[100:200] = 0.0, 0.0
    a = rng.uniform(0, 2, n)
    _interval_is_exact(LIP2D(**LIP_LIMITS[k]), rng, v0, x, a, a + rng.uniform(0, 0.5, n), (-0.1, 3.0))


def test_pushoff_interval_at_zero_step_size_is_no_pushoff():
    """x = 0: p = 0 and v1 = v0, inside the target or not."""
    lo, hi = IP2D().pushoff_interval(np.array([0.3, 0.3]), np.zeros(2), np.array([0.2, 0.4]), np.array([0.35, 0.5]))
    assert lo[0] == hi[0] == 0.0 and hi[1] < lo[1]


@pytest.mark.parametrize("at", range(4))
def test_a_nan_input_gives_no_interval(at):
    """A NaN state, step size or target end: no feasible control (lo <= hi is false)."""
    args = [0.3, 0.5, 0.2, 0.35]
    args[at] = math.nan
    for lo, hi in (IP2D().pushoff_interval(*args), LIP2D().step_time_interval(*args)):
        assert not lo <= hi


def test_which_models_are_swept():
    assert sweepable(IP2D()) and sweepable(IP2D(p_max=0.2, t_min=0.5, slope=0.05))
    assert sweepable(LIP2D()) and sweepable(LIP2D(l_max=1.2, t_min=0.5))

    class Steeper(IP2D):   # equations of its own: the IP's push-off interval no longer applies
        def _equations(self, ops, state, control, **kw):
            return super()._equations(ops, state, control, **kw)

    assert not sweepable(Steeper())
    assert sweepable(Bounded(IP2D(), v_min=0.1)) and not sweepable(Bounded(Steeper(), v_max=0.9))
    with pytest.raises(ValueError, match="bands"):
        NLPSettings(bands="grid")


def test_several_local_optima_are_told_apart_after_refinement():
    """At v0 = 0.8275, target [0, 1], the largest push-off has two local maxima whose grid values
    differ by less than the grid resolves (x ~ 0.494 and x ~ 0.8925, the edge of 3.15b); the
    sweep refines both and keeps the larger, the value of a 1e-7 dense scan."""
    model = IP2D()
    out = swept_bands(model, np.array([0.8275]), 0.0, 1.0, 0.0, 2.0, ("p",))
    w_max = out.ends["p"][2][0]
    xs = np.linspace(0.89, 0.895, 50001)
    lo, hi = model.pushoff_interval(0.8275, xs, 0.0, 1.0)
    dense = np.max(np.where(lo <= hi, hi, -np.inf))
    assert w_max[2] >= dense - 1e-12 and w_max[2] - dense <= 1e-6
    assert abs(w_max[1] - 0.8925) < 1e-3


@pytest.fixture(scope="module")
def both_ways():
    """The IP's controllable set of 0.3, the limited IP's of [0.4, 0.5] and the limited LIP's
    of 0.3, swept and by NLP."""
    out = {}
    for key, model, target, state_max in (
            ("ip", IP2D(), IntervalSet.point(0.3), None),
            ("limited", IP2D(p_max=0.25, t_min=0.5), IntervalSet([[0.4, 0.5]]), None),
            ("lip", LIP2D(l_max=1.2, t_min=0.5), IntervalSet.point(0.3), 1.4),
            ("bounded", Bounded(IP2D(), v_min=0.15, v_max=0.9), IntervalSet.point(0.3), None)):
        for bands in ("sweep", "nlp"):
            eng = RegionEngine(model, RegionSettings(resolution=101, n_max=8, state_max=state_max,
                                                     nlp=NLPSettings(bands=bands)))
            out[key, bands] = eng.controllable(target)
    return out


@pytest.mark.parametrize("key", ["ip", "limited", "lip", "bounded"])
def test_sweep_and_boundary_nlps_agree(both_ways, key):
    """Two independent methods on one set: the same C_n, band ends within 1e-6 wherever both
    have a band (the NLPs' ends sit within their constraint tolerance), witnesses that replay.
    Where they differ by more than rounding, the NLP's witness is the one off: it replays only
    within the tolerance (checked by hand on the 401-sample sets of six IP and four LIP cases)."""
    swept, nlp = both_ways[key, "sweep"], both_ways[key, "nlp"]
    assert swept.log["swept"] > 0 and nlp.log["swept"] == 0
    assert swept.log["nlp_solves"] < nlp.log["nlp_solves"] / 5
    assert len(swept.sets) == len(nlp.sets)
    for a, b in zip(swept.sets, nlp.sets):
        assert a.hausdorff(b) <= 1e-9
    for name in swept.model.control_names:
        for n in range(1, len(swept.sets)):
            ra, rb = swept.extended[name][n], nlp.extended[name][n]
            assert ra.bands.shape == rb.bands.shape
            assert (np.isnan(ra.bands) == np.isnan(rb.bands)).all()
            # at v0 = 0 the LIP's NLP end sits at its constraint tolerance (x ~ 3e-5, v1² ~ -1e-9)
            moving = ra.v0 > 0
            assert np.nanmax(np.abs(ra.bands - rb.bands)[moving]) <= 1e-6, (name, n)
            assert verify_region(swept.model, ra, swept.sets[n - 1])[~np.isnan(ra.bands)].all()


def test_swept_top_of_the_infinite_step_region_is_the_closed_form_3_20(both_ways):
    seq = both_ways["ip", "sweep"]
    v = seq.domain.samples
    hi = seq.extended["x"][-1].envelope()[1]
    inside = (v > 0.02) & (v < 0.98) & ~np.isnan(hi)
    assert inside.sum() > 80
    assert np.max(np.abs(hi[inside] - inf_step_size_3_20(v[inside]))) <= 1e-12


def test_the_sweep_finds_states_a_hull_nlp_missed():
    """Uphill (γ = -0.1, p_max = 0.5) the hull NLP of the target {0.3} stops at v0 ~ 0.35, yet
    from v0 = 0.22 the step x = 0.85 with the push-off that lands at 0.3 is feasible: the swept
    C_1 holds it, with a witness that replays."""
    model = IP2D(slope=-0.1, p_max=0.5)
    p = float(model.pushoff_interval(0.22, 0.85, 0.3, 0.3)[0])
    r = model.step(np.array([[0.22]]), np.array([[0.85, p]]))
    assert r.ok[0] and math.isclose(r.next_state[0, 0], 0.3, abs_tol=1e-12)
    seq = RegionEngine(model, RegionSettings(resolution=201, n_max=2)).controllable(IntervalSet.point(0.3))
    assert seq.sets[1].contains(np.array([0.22]))[0]
    region = seq.extended["x"][1]
    assert verify_region(model, region, seq.sets[0])[~np.isnan(region.bands)].all()
    assert not np.isnan(region.bands[np.argmin(np.abs(region.v0 - 0.22))]).any()


def test_the_sweep_never_narrows_a_projection_hull():
    """The hull NLPs still start from the seed candidates; the outermost swept bands only add a
    second start.  Uphill Ranger (γ = -0.1) at 11 samples: V_1 = [0.2247, 0.8931] either way (a
    hull NLP started from the outermost swept sample alone stopped at 0.2585, which the grid
    probe flagged)."""
    from gaitsynth.models import ranger_model
    sets = [RegionEngine(ranger_model(slope=-0.1), RegionSettings(resolution=11, nlp=NLPSettings(bands=bands)))
            .viable().sets[1] for bands in ("sweep", "nlp")]
    assert sets[0].hausdorff(sets[1]) <= 1e-9
    assert sets[0].bounds[0] < 0.235


def test_a_failed_second_hull_start_is_counted_apart():
    """The unconstrained LIP (l_max = 4, target 0.1, 11 samples): the hull NLP restarted from the
    outermost swept band hits its iteration cap, the first start's hull stands, and the log
    counts it under second_start_failures, not failures."""
    from gaitsynth import controllable
    seq = controllable(LIP2D(l_max=4.0), 0.1, n_max=2, resolution=11, state_max=5.0)
    assert seq.log["failures"] == 0 and seq.log["failed_points"] == []
    assert seq.log["second_start_failures"] >= 1


def test_a_second_start_moves_its_failures_apart():
    """SolverLog.second_start: failures and infeasible ends inside the block are counted under
    second_start_failures, the failed points they added are dropped, the solves stay counted."""
    from gaitsynth.regions.nlp import SolverLog
    log = SolverLog(nlp_solves=3, failures=1, infeasible=2, failed_points=[{"at": 0}])
    with log.second_start():
        log.nlp_solves += 2
        log.failures += 1
        log.infeasible += 1
        log.failed_points.append({"at": 1})
    assert (log.nlp_solves, log.failures, log.infeasible, log.second_start_failures) == (5, 1, 2, 2)
    assert log.failed_points == [{"at": 0}]
