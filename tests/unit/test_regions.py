"""Regions engine: thesis values, closed forms from the equations, witnesses, nestedness,
and agreement with the independent grid engine (moderate resolutions; the full 1001-sample
runs are in tests/integration)."""

import numpy as np
import pytest
from gaitsynth.models import IP2D, LIP2D, ip2d, lip2d, ranger_model
from gaitsynth.regions import (
    GridSettings,
    IntervalSet,
    RegionEngine,
    RegionSettings,
    TransitionTable,
    extended_area_ratios,
    grid_sequence,
    two_step_ratio,
    verify_region,
)

RES = 201   # state samples: 0.005 apart on [0, 1], so v0 = 0.4 is a sample


@pytest.fixture(scope="module")
def ip03():
    eng = RegionEngine(IP2D(), RegionSettings(resolution=RES))
    return eng, eng.controllable(IntervalSet.point(0.3)), eng.viable()


@pytest.fixture(scope="module")
def lip03():
    m = LIP2D(l_max=1.2)
    eng = RegionEngine(m, RegionSettings(resolution=RES, state_max=2.0))
    return eng, eng.controllable(IntervalSet.point(0.3))


def test_ip_one_step_numbers_of_the_thesis(ip03):
    eng, seq, _ = ip03
    v = eng.domain.samples
    i = int(np.argmin(abs(v - 0.4)))
    lo, hi = seq.extended["x"][1].bands[i, 0]
    assert lo == pytest.approx(0.56, abs=0.005) and hi == pytest.approx(1.39, abs=0.005)  # Sec. 3.2.2
    assert seq.sets[1].bounds[1] == pytest.approx(0.82, abs=0.005)                        # max C_1
    assert seq.sets[2].bounds[1] == pytest.approx(0.95, abs=0.005)                        # C_2 ≈ (0, 0.95]
    assert seq.infinity.bounds[0] == pytest.approx(0.0, abs=1e-9)
    assert seq.infinity.bounds[1] == pytest.approx(1.0, abs=1e-5)                         # C_∞ = (0, 1)
    assert seq.converged_at is not None


def test_ip_two_step_claims(ip03):
    _, seq, _ = ip03
    assert two_step_ratio(seq) == pytest.approx(0.95, abs=0.01)
    assert extended_area_ratios(seq, "x")["2"] == pytest.approx(0.95, abs=0.01)           # Sec. 5.1
    assert extended_area_ratios(seq, "p")["2"] == pytest.approx(0.97, abs=0.01)


def test_ip_one_step_band_matches_closed_forms_3_18(ip03):
    eng, seq, _ = ip03
    region = seq.extended["x"][1]
    for i, v0 in enumerate(eng.domain.samples):
        if not 0.01 < v0 < 0.81:
            continue
        lo, hi = ip2d.one_step_band_3_18(v0, 0.3)
        assert region.bands[i, 0, 0] == pytest.approx(lo, abs=1e-6), v0
        assert region.bands[i, 0, 1] == pytest.approx(hi, abs=1e-6), v0


def test_ip_one_step_pushoffs_follow_from_3_18_and_the_map(ip03):
    """C̄_1^p: the push-offs at the ends of the step-size band (3.19a-d)."""
    eng, seq, _ = ip03
    m, region = IP2D(), seq.extended["p"][1]
    for i, v0 in enumerate(eng.domain.samples):
        if not 0.01 < v0 < 0.81:
            continue
        xlo, xhi = ip2d.one_step_band_3_18(v0, 0.3)
        p_top = float(m.pushoff_for(v0, xhi, 0.3))
        p_bot = max(0.0, float(m.pushoff_for(v0, xlo, 0.3)))
        assert region.bands[i, 0, 1] == pytest.approx(p_top, abs=1e-6), v0
        assert region.bands[i, 0, 0] == pytest.approx(p_bot, abs=1e-6), v0


def test_ip_infinite_step_regions_3_20_and_3_21(ip03):
    eng, seq, _ = ip03
    v = eng.domain.samples
    xs = seq.extended["x"][-1]
    ps = seq.extended["p"][-1]
    inside = (v > 0.01) & (v < 0.99)
    np.testing.assert_allclose(xs.bands[inside, 0, 1], ip2d.inf_step_size_3_20(v[inside]), atol=1e-6)
    np.testing.assert_allclose(xs.bands[inside, 0, 0], 0.0, atol=1e-9)
    valid = (v > 0.01) & (v <= 0.8)     # 3.21's range of validity (see the report)
    np.testing.assert_allclose(ps.bands[valid, 0, 1], ip2d.pushoff_corner_3_21(v[valid]), atol=1e-6)
    beyond = (v >= 0.86) & (v < 0.99)   # there 3.15a and 3.15c together allow harder push-offs
    assert np.all(ps.bands[beyond, 0, 1] > ip2d.pushoff_corner_3_21(v[beyond]) + 1e-4)


def test_every_witness_replays_through_the_numeric_model(ip03):
    _, seq, _ = ip03
    for name in ("x", "p"):
        region = seq.extended[name][1]
        ok = verify_region(IP2D(), region, seq.sets[0])
        have = ~np.isnan(region.bands)
        assert ok[have].all()
        later = seq.extended[name][3]
        assert verify_region(IP2D(), later, seq.sets[2])[~np.isnan(later.bands)].all()


def test_nestedness_of_the_sequences(ip03):
    _, seq, viable = ip03
    for n in range(1, seq.n):
        assert seq.sets[n].difference(seq.sets[n + 1]).measure < 1e-9
        for name in ("x", "p"):
            if n >= 1:
                assert seq.extended[name][n].is_subset_of(seq.extended[name][n + 1], tol=1e-7)
    for n in range(viable.n):
        assert viable.sets[n + 1].difference(viable.sets[n]).measure < 1e-9


def test_ip_viable_regions_equal_v0(ip03):
    _, seq, viable = ip03
    assert viable.converged_at == 0                                        # V_n = V_0 (3.24)
    assert viable.infinity.to_list() == [[0.0, 1.0]]
    assert viable.infinity.difference(seq.infinity).measure < 1e-5         # Claim A


def test_lip_thesis_values_and_closed_forms_4_15(lip03):
    eng, seq = lip03
    xm = LIP2D(l_max=1.2).params.x_max
    assert seq.sets[1].bounds[1] == pytest.approx(np.sqrt(xm**2 + 0.09), abs=1e-6)   # 0.73
    assert seq.sets[2].bounds[1] == pytest.approx(0.98, abs=0.01)
    assert seq.truncated and seq.converged_at is None          # the unconstrained LIP grows on
    region = seq.extended["x"][1]
    for i, v0 in enumerate(eng.domain.samples):
        lo, hi = lip2d.one_step_band_4_15(v0, 0.3, xm)
        if not (0.02 < v0 < 0.72) or np.isnan(lo):
            continue
        assert region.bands[i, 0, 0] == pytest.approx(lo, abs=1e-6), v0
        assert region.bands[i, 0, 1] == pytest.approx(hi, abs=1e-6), v0
    big = seq.extended["x"][-1]
    inside = (eng.domain.samples > 0.02) & (eng.domain.samples < seq.sets[-2].bounds[1])
    assert np.all(big.bands[inside, 0, 1] <= 2 * xm + 1e-9)   # bounded by x_st <= 2 x_max (4.18b)
    t = seq.extended["t"][-1]
    mid = (eng.domain.samples > 0.05) & (eng.domain.samples < 1.0)
    np.testing.assert_allclose(t.bands[mid, 0, 1], lip2d.inf_step_time_4_18(eng.domain.samples[mid], xm), atol=1e-6)


def test_lip_with_minimum_step_time_converges_to_4_23():
    m = LIP2D(l_max=1.2, t_min=0.5)
    seq = RegionEngine(m, RegionSettings(resolution=101, n_max=20)).controllable(IntervalSet.point(0.3))
    bound = lip2d.velocity_bound_4_23(m.params.x_max, 0.5)
    assert bound == pytest.approx(1.27, abs=0.005)
    assert seq.last.bounds[1] <= bound + 1e-9
    assert seq.limit.status == "extrapolated"                                # a verified geometric tail
    assert seq.infinity.bounds[1] == pytest.approx(bound, abs=seq.limit.error + 1e-7)
    assert seq.limit.error < 1e-4
    assert seq.sets[2].bounds[1] == pytest.approx(0.82, abs=0.01)          # Sec. 4.2.4


@pytest.mark.parametrize("make,vt", [(lambda: IP2D(p_max=0.25, t_min=0.5), 0.3),
                                     (lambda: ranger_model(), 0.19)])
def test_limited_ip_and_ranger_are_two_step_controllable(make, vt):
    seq = RegionEngine(make(), RegionSettings(resolution=101)).controllable(IntervalSet.point(vt))
    assert seq.converged_at is not None and seq.converged_at <= 2           # C_2 = C_∞ (3.33, 6.3)
    assert seq.extended_converged_at is not None and seq.extended_converged_at <= 3


def _end_sensitivity(model, region, k, end, du=1e-6):
    """|∂v1/∂u_k| at each band end's witness (central difference on the numeric map); tiny where
    the successor does not depend on the control."""
    w = region.witnesses[:, 0, end]
    ns = len(model.state_names)
    up, dn = w.copy(), w.copy()
    up[:, ns + k] += du
    dn[:, ns + k] -= du
    f = lambda q: model.poincare_map(q[:, :ns], q[:, ns:ns + len(model.control_names)])[:, 0]
    with np.errstate(all="ignore"):
        sens = np.abs(f(up) - f(dn)) / (2 * du)
    return np.where(np.isfinite(sens) & (sens > 1e-9), sens, 1e-9)


@pytest.mark.parametrize("make,target,state_max", [
    (lambda: IP2D(), IntervalSet.point(0.3), None),
    (lambda: IP2D(), IntervalSet([[0.0, 0.05]]), None),
    (lambda: IP2D(p_max=0.25, t_min=0.5), IntervalSet([[0.4, 0.5]]), None),
    (lambda: LIP2D(l_max=1.2, t_min=0.5), IntervalSet.point(0.3), 1.4),
])
def test_nlp_and_grid_engines_agree(make, target, state_max):
    """Both engines on the same model and target: sets within a few state cells, extended
    regions within a few control cells (the grid's point target is one cell wide)."""
    model = make()
    eng = RegionEngine(model, RegionSettings(resolution=101, n_max=6, state_max=state_max))
    seq = eng.controllable(target)
    tab = TransitionTable.build(model, GridSettings(state_points=101, control_points=(161, 161),
                                                    state_max=state_max))
    grid = grid_sequence(tab, "controllable", target, n_max=6)
    h_state = tab.state_axes[0][1] - tab.state_axes[0][0]
    for n in (2, 3):
        n_g = min(n, len(grid.sets) - 1)
        a, b = seq.sets[min(n, seq.n)].bounds, grid.interval_set(n_g).bounds
        assert abs(a[1] - b[1]) <= 3 * h_state and abs(a[0] - b[0]) <= 3 * h_state
        for k, name in enumerate(model.control_names):
            h_u = tab.control_axes[k][1] - tab.control_axes[k][0]
            nlp_r = seq.extended[name][min(n, seq.n)]
            grid_r = grid.extended_region(name, n_g)
            lo_a, hi_a = nlp_r.envelope()
            lo_b, hi_b = grid_r.envelope()
            both = ~np.isnan(lo_a) & ~np.isnan(lo_b)
            assert both.sum() > 10
            # the grid rounds successors to the nearest node: a band end that the target sets can
            # move by half a state cell over the successor's sensitivity to the control, one that a
            # constraint row sets by a control cell; every sample must agree within that bound
            # (outward: the grid beyond the NLP's end); inward a thin wedge of the feasible controls
            # narrower than a grid cell of the other control can be missed, so there at most a tenth
            # of the samples may fall short by more than the bound
            # the successor's target is C_{n-1}, which the engines know to within their distance d
            d_prev = seq.sets[min(n - 1, seq.n)].hausdorff(grid.interval_set(min(n - 1, len(grid.sets) - 1)))
            for end, nlp_end, grid_end in ((0, lo_a, lo_b), (1, hi_a, hi_b)):
                # (a first-order estimate, doubled: the map is curved over such shifts)
                tol_u = 2 * h_u + 2 * (0.5 * h_state + d_prev) / _end_sensitivity(model, nlp_r, k, end)
                outward = (nlp_end - grid_end) if end == 0 else (grid_end - nlp_end)
                assert not (both & (outward > tol_u)).any(), (name, n, end, nlp_r.v0[both & (outward > tol_u)][:5])
                short = both & (-outward > tol_u)
                assert short.sum() <= 0.1 * both.sum(), (name, n, end, short.sum(), both.sum())
            # areas where the grid's caps of unbounded axes (the LIP's t <= 3) do not bind
            v = nlp_r.v0
            keep = both & (v >= 0.1)
            area_a = np.trapezoid(np.where(keep, nlp_r.widths, 0), v)
            area_b = np.trapezoid(np.where(keep, grid_r.widths, 0), v)
            assert abs(area_a - area_b) <= 0.05 * area_a
    # exact third check: dense brute force at a few samples with exact set membership
    rng = np.random.default_rng(0)
    n = min(3, seq.n)
    for name in model.control_names:
        region = seq.extended[name][n]
        rows = np.flatnonzero(region.n_bands == 1)
        for i in rng.choice(rows, size=min(4, len(rows)), replace=False):
            lo_bf, hi_bf = _brute_force_band(model, eng.domain, region.v0[i], name, seq.sets[n - 1])
            span = eng.domain.seed_hi - eng.domain.control_lo
            h = 3 * span.max() / 1200   # brute-force spacing of both control axes, a few cells
            assert region.bands[i, 0, 0] <= lo_bf + 1e-9 and region.bands[i, 0, 1] >= hi_bf - 1e-9
            assert lo_bf - region.bands[i, 0, 0] <= h and region.bands[i, 0, 1] - hi_bf <= h


def _brute_force_band(model, domain, v0, name, target):
    """Smallest and largest value of control ``name`` over a dense control grid at v0 with the
    step feasible and its successor in ``target`` (exact membership)."""
    axes = [np.linspace(a, b, 1601 if n == name else 1201)
            for a, b, n in zip(domain.control_lo, domain.seed_hi, model.control_names)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))
    r = model.step(np.full((len(grid), 1), v0), grid, timing=False)
    ok = r.ok & target.contains(r.next_state[:, 0])
    vals = grid[ok, model.control_names.index(name)]
    return (vals.min(), vals.max()) if len(vals) else (np.nan, np.nan)


@pytest.mark.parametrize("make,state_max", [(lambda: IP2D(p_max=0.25, t_min=0.5), None),
                                            (lambda: LIP2D(l_max=1.2, t_min=0.5), 1.5)])
def test_viable_and_strict_sequences_agree_with_the_grid(make, state_max):
    model = make()
    eng = RegionEngine(model, RegionSettings(resolution=101, n_max=4, state_max=state_max))
    tab = TransitionTable.build(model, GridSettings(state_points=101, control_points=(161, 161),
                                                    state_max=state_max))
    h = tab.state_axes[0][1] - tab.state_axes[0][0]
    viable = eng.viable()
    g_viable = grid_sequence(tab, "viable", n_max=4)
    for n in (1, 2):
        a, b = viable.sets[n].bounds, g_viable.interval_set(min(n, len(g_viable.sets) - 1)).bounds
        assert abs(a[1] - b[1]) <= 3 * h and abs(a[0] - b[0]) <= 3 * h
    target = IntervalSet([[0.3, 0.4]])
    strict = eng.strict(target)
    g_strict = grid_sequence(tab, "strict", target, n_max=4)
    for n in (1, 2):
        a, b = strict.sets[n].bounds, g_strict.interval_set(min(n, len(g_strict.sets) - 1)).bounds
        assert abs(a[1] - b[1]) <= 3 * h and abs(a[0] - b[0]) <= 3 * h
    # strict n-step sets lie inside the n-step controllable ones (eq. 2.8)
    c = eng.controllable(target)
    for n in (1, 2):
        assert strict.sets[n].difference(c.sets[n]).measure < 1e-6


@pytest.mark.parametrize("l_max, target, state_max", [(1.5, 0.3, 3.0), (2.4, 0.3, 3.0), (3.0, 0.3, 2.0),
                                                      (3.0, 0.5, 4.0), (4.0, 0.1, 5.0)])
def test_unconstrained_lip_regions_follow_the_closed_form_at_any_leg_length(l_max, target, state_max):
    """C_n = [0, sqrt(v_t² + n x_max²)] cut at the state range (issue #16, defect 1: at l_max >= 2.5
    the boundary NLPs stopped at IPOPT's default constraint violation, 1e-4, their points failed
    the 1e-7 replay and C_1 came out as the target alone)."""
    from gaitsynth import controllable
    model = LIP2D(l_max=l_max)
    seq = controllable(model, target, n_max=2, resolution=11, state_max=state_max)
    for n in (1, 2):
        top = min(np.sqrt(target ** 2 + n * model.params.x_max ** 2), state_max)
        assert seq.sets[n].intervals[-1, 1] == pytest.approx(top, abs=1e-6), n
        assert seq.sets[n].intervals[0, 0] <= 1e-5
    assert seq.log["failures"] == 0
