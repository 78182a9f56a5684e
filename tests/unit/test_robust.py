"""Robust regions under bounded noise (thesis Sec. 2.2.2, eq. 6.15) and the robustness limit:
zero noise gives the nominal regions, kernels shrink with the noise, the boundary NLPs agree with
the brute-force grid, every noisy outcome of a robust control stays in the kernel."""

import functools
import pickle

import numpy as np
import pytest
from gaitsynth.models.noise import NoisyModel
from gaitsynth.regions.robust_grid import RobustTable, robust_grid_sets
from gaitsynth.regions.sequences import RegionEngine, RegionSettings
from hypothesis import given, settings
from hypothesis import strategies as st

import gaitsynth as gs

RANGER = gs.ranger()
COARSE = gs.regions.GridSettings(state_points=201, control_points=(61, 41))
FINE = gs.regions.GridSettings(state_points=401, control_points=(121, 81))
FINE_CELL = 0.9 / 400


@pytest.fixture(scope="module")
def fine_tables():
    """Robust tables for each noise kind, margins for the largest level used below."""
    return {k: RobustTable.build(RANGER, gs.Noise.of(k, 0.2 if k != "v" else 0.0), FINE) for k in "vxp"}


# --- the noise model -------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, word", [
    (dict(state=-0.1), "state"), (dict(state=float("nan")), "state"), (dict(control={"x": -1}), "control"),
    (dict(control={"x": "a"}), "control"), (dict(pushoff="drop"), "pushoff")])
def test_bad_noise_is_refused_by_name(kwargs, word):
    with pytest.raises(gs.GaitsynthError, match=word):
        gs.Noise(**kwargs)


def test_noise_on_an_unknown_control_names_the_controls():
    with pytest.raises(gs.GaitsynthError, match="x, p"):
        gs.viable(RANGER, noise=gs.Noise(control={"q": 0.1}), resolution=11)


@pytest.mark.parametrize("noise, word", [(gs.Noise(control={"x": 1e6}), "control\\['x'\\]"),
                                         (gs.Noise(state=5.0), "state")])
def test_noise_wider_than_its_box_is_refused_at_once(noise, word):
    for engine in ("nlp", "grid"):
        with pytest.raises(gs.GaitsynthError, match=word):
            gs.viable(RANGER, engine=engine, noise=noise, resolution=11)


def test_a_point_target_cannot_be_held_under_noise():
    with pytest.raises(gs.GaitsynthError, match="band"):
        gs.controllable(RANGER, 0.19, noise=gs.Noise(state=0.01), resolution=11)


def test_noise_scenarios_and_pushoff():
    n = gs.Noise(control={"x": 0.1, "p": 0.05})
    assert n.offsets(RANGER).tolist() == [[0, 0], [-0.1, -0.05], [-0.1, 0.05], [0.1, -0.05], [0.1, 0.05]]
    u = np.array([[0.5, 0.02]])
    assert gs.Noise(control={"p": 0.05}).executed(RANGER, u, np.array([0, -0.05]))[0, 1] == 0.0
    assert gs.Noise(control={"p": 0.05}, pushoff="fail").executed(RANGER, u, np.array([0, -0.05]))[0, 1] < 0
    assert gs.Noise(control={"x": 0.0}).is_zero and gs.Noise.of("x", 0.1).level("x") == 0.1


def test_noisy_model_steps_every_scenario():
    noisy = NoisyModel(RANGER, gs.Noise(control={"x": 0.05}))
    s, u = np.array([[0.3]]), np.array([[0.5, 0.1]])
    ok, succ = noisy.outcomes(s, u)
    every = True
    for k, e in enumerate(noisy.scenario_offsets):
        ref = RANGER.step(s, u + e)
        every &= bool(ref.ok[0])
        assert succ[0, k, 0] == pytest.approx(ref.next_state[0, 0], abs=1e-12)
    assert ok[0] == every and len(noisy.rows) == 3 * len(RANGER.rows)
    g = np.asarray(noisy.symbolic(s[0], u[0])[1]).ravel()         # the CasADi rows: every scenario's
    ref = np.concatenate([RANGER.constraint_values(s, u + e)[0] for e in noisy.scenario_offsets])
    assert g == pytest.approx(ref, abs=1e-10)
    assert pickle.loads(pickle.dumps(noisy)) == noisy


# --- zero noise = the nominal regions ----------------------------------------------------------

def test_robust_grid_at_zero_noise_is_the_nominal_grid():
    table = RobustTable.build(RANGER, gs.Noise(), COARSE)
    masks, _, conv = robust_grid_sets(table, gs.Noise(), "viable", n_max=30)
    nominal = gs.viable(RANGER, engine="grid", grid=COARSE)
    assert gs.same(gs.regions.IntervalSet.from_mask(table.state_axis, masks[-1]), nominal.infinity)
    band = gs.regions.IntervalSet([[0.15, 0.25]])
    masks, _, _ = robust_grid_sets(table, gs.Noise(), "controllable", band, n_max=30)
    nominal = gs.controllable(RANGER, (0.15, 0.25), engine="grid", grid=COARSE)
    for n in range(1, len(nominal.sets)):
        assert gs.same(gs.regions.IntervalSet.from_mask(table.state_axis, masks[min(n, len(masks) - 1)]), nominal.sets[n])


def test_a_kept_landing_is_the_landing_of_a_fresh_table():
    """RobustTable.landing keeps the node ranges of the last state noise: asking for other noises
    in turn gives what a fresh table gives, and the safe mask is the rule of the module
    docstring (every node of [f - m_v, f + m_v] in the target, nearest node rounding)."""
    kept = RobustTable.build(RANGER, gs.Noise.of("x", 0.05), COARSE)
    rng = np.random.default_rng(3)
    a = kept.state_axis
    h = a[1] - a[0]
    for noise in (gs.Noise.of("v", 0.02), gs.Noise.of("x", 0.03), gs.Noise.of("v", 0.02), gs.Noise.of("v", 0.005)):
        target = rng.random(len(a)) < 0.9
        fresh = RobustTable.build(RANGER, gs.Noise.of("x", 0.05), COARSE)
        assert np.array_equal(kept.one_step(target, noise), fresh.one_step(target, noise))
        good, lo, end, nodes = kept.landing(noise.state)
        f = kept.successor[good]
        assert np.array_equal(lo[good], np.rint((f - noise.state - a[0]) / h))
        assert np.array_equal(end[good] - 1, np.rint((f + noise.state - a[0]) / h)) and np.all(nodes[good] >= 1)
        assert not np.any(good & ~np.isfinite(kept.successor))


def _safe_by_the_rule(table, target, noise):
    """The safe mask of the module docstring's rule, written out: every node of [f - m_v, f + m_v]
    in the target (from :meth:`RobustTable.landing`), then every executed node of the noise window."""
    good, lo, end, nodes = table.landing(noise.state)
    count = np.r_[0, np.cumsum(target)]
    safe = good & (count[end] - count[lo] == nodes)
    for j, w in enumerate(table.windows(noise)):
        shifted = [np.roll(safe, -k, axis=1 + j) for k in range(-w, w + 1)]
        safe = np.logical_and.reduce(shifted)        # the margins keep the rolled-in ends out of the crop
    crop = (slice(None),) + tuple(slice(r, r + len(ax)) for r, ax in zip(table.margins, table.control_axes))
    return safe[crop]


@settings(max_examples=20, deadline=None)
@given(kind=st.sampled_from("vxp"), m=st.floats(0.0, 0.05), density=st.floats(0.3, 1.0), seed=st.integers(0, 99))
def test_one_step_follows_the_rule_on_every_row_and_on_chosen_rows(kind, m, density, seed):
    """The one-node lookup (no state noise) and the node counts (state noise) give the rule's safe
    mask; asked for some rows, those rows are the same and the others False."""
    table = _coarse_tables()[kind]
    noise = gs.Noise.of(kind, m)
    rng = np.random.default_rng(seed)
    target = rng.random(len(table.state_axis)) < density
    expected = _safe_by_the_rule(table, target, noise)
    assert np.array_equal(table.one_step(target, noise), expected)
    rows = np.flatnonzero(rng.random(len(table.state_axis)) < 0.5)
    picked = table.one_step(target, noise, rows)
    assert np.array_equal(picked[rows], expected[rows])
    assert not np.delete(picked, rows, axis=0).any()


@settings(max_examples=12, deadline=None)
@given(kind=st.sampled_from("vxp"), m=st.floats(0.0, 0.1), start=st.floats(0.0, 0.5))
def test_kernel_iteration_on_the_kernels_rows_is_the_full_iteration(kind, m, start):
    """Once K_{n+1} ⊆ K_n, robust_grid_sets evaluates only the rows of K_{n+1}: the kernels and the
    safe masks are those of the iteration that evaluates every row, step for step."""
    table = _coarse_tables()[kind]
    noise = gs.Noise.of(kind, m)
    first = table.state_axis >= start
    sets, feasible, conv = robust_grid_sets(table, noise, "viable", n_max=60, start=first)
    full, safe = [first], []
    for _ in range(len(sets) - 1):
        safe.append(table.one_step(full[-1], noise))
        full.append(safe[-1].any(axis=(1, 2)))
    assert len(sets) == len(full) and all(np.array_equal(a, b) for a, b in zip(sets, full))
    assert all(np.array_equal(a, b) for a, b in zip(feasible, safe))
    assert (conv is not None) == np.array_equal(full[-1], full[-2])
    alone, none, conv_alone = robust_grid_sets(table, noise, "viable", n_max=60, start=first, keep_feasible=False)
    assert none == [] and conv_alone == conv and all(np.array_equal(a, b) for a, b in zip(alone, sets, strict=True))


@pytest.mark.parametrize("rows", [[-1], [10_000], [[0, 1]], [0.5]])
def test_rows_outside_the_state_nodes_are_refused_by_name(rows):
    table = _coarse_tables()["x"]
    with pytest.raises(gs.GaitsynthError, match="rows must be .* 0..200"):
        table.one_step(np.ones(len(table.state_axis), bool), gs.Noise.of("x", 0.01), np.array(rows))


def test_keep_feasible_must_be_a_flag():
    with pytest.raises(gs.GaitsynthError, match="keep_feasible"):
        robust_grid_sets(_coarse_tables()["x"], gs.Noise.of("x", 0.01), "viable", keep_feasible="no")


@functools.cache
def _coarse_tables():
    return {k: RobustTable.build(RANGER, gs.Noise.of(k, 0.1), COARSE) for k in "vxp"}


@pytest.mark.slow
def test_robust_nlp_at_vanishing_noise_is_the_nominal_nlp():
    """1e-9 noise on each kind goes through the scenario rows / the eroded target, and gives the
    nominal V_∞ and C_n of a band (the scenario code path, not the zero shortcut)."""
    rs = RegionSettings(resolution=11, n_max=10)
    band = gs.regions.IntervalSet([[0.15, 0.25]])
    nominal_v = RegionEngine(RANGER, rs).viable(controls=("x",))
    nominal_c = RegionEngine(RANGER, rs).controllable(band, controls=("x",))
    for kind in "x":
        v = RegionEngine(RANGER, rs, gs.Noise.of(kind, 1e-9)).viable(controls=("x",))
        assert v.infinity.hausdorff(nominal_v.infinity) < 1e-6, kind
    for kind in "v":
        c = RegionEngine(RANGER, rs, gs.Noise.of(kind, 1e-9)).controllable(band, controls=("x",))
        for n in (1, 2):
            assert c.sets[n].hausdorff(nominal_c.sets[n]) < 1e-6, (kind, n)


# --- nestedness and the two engines ------------------------------------------------------------

@pytest.mark.parametrize("kind, levels", [("v", (0.0, 0.1, 0.25, 0.3, 0.35)), ("x", (0.0, 0.03, 0.1, 0.15, 0.2)),
                                          ("p", (0.0, 0.02, 0.05, 0.08, 0.12))])
def test_kernels_are_nested_in_the_noise(fine_tables, kind, levels):
    table = fine_tables[kind]
    if kind == "v":
        table = RobustTable.build(RANGER, gs.Noise(), FINE)
    kernels = [robust_grid_sets(table, gs.Noise.of(kind, m), "viable", n_max=100)[0][-1] for m in levels]
    for bigger, smaller in zip(kernels, kernels[1:]):
        assert not np.any(smaller & ~bigger)
    assert kernels[0].sum() > kernels[-1].sum()


@pytest.mark.parametrize("noise", [gs.Noise(state=0.3), gs.Noise(control={"x": 0.1}), gs.Noise(control={"p": 0.05}),
                                   gs.Noise(control={"p": 0.05}, pushoff="fail")], ids=lambda n: n.label())
def test_nlp_kernel_agrees_with_the_grid_within_a_cell(noise):
    nlp = gs.viable(RANGER, resolution=21, controls=["x"], noise=noise)
    grid = gs.viable(RANGER, engine="grid", grid=FINE, noise=noise)
    assert not nlp.infinity.is_empty and nlp.converged_at is not None and nlp.log["failures"] == 0
    assert nlp.infinity.hausdorff(grid.infinity) <= 1.01 * FINE_CELL
    assert nlp.noise == noise and grid.noise == noise and nlp.check() == []


@pytest.mark.parametrize("noise", [gs.Noise(state=0.03), gs.Noise(control={"p": 0.02})], ids=lambda n: n.label())
def test_robust_controllable_band_agrees_with_the_grid(noise):
    nlp = gs.controllable(RANGER, (0.15, 0.25), resolution=21, controls=["x"], noise=noise, n_max=6)
    grid = gs.controllable(RANGER, (0.15, 0.25), engine="grid", grid=FINE, noise=noise, n_max=6)
    nominal = gs.controllable(RANGER, (0.15, 0.25), resolution=21, controls=["x"], n_max=6)
    for n in (1, 2):
        assert nlp.sets[n].hausdorff(grid.sets[n]) <= 1.01 * FINE_CELL, n
        ends = nlp.sets[n].intervals
        assert nominal.sets[n].contains(np.linspace(ends[0, 0], ends[-1, 1], 50), tol=1e-6).all()
    assert nlp.sets[1].measure < nominal.sets[1].measure


@settings(max_examples=15, deadline=None)
@given(m=st.floats(0.0, 0.12), kind=st.sampled_from("xp"), rule=st.sampled_from(["clip", "fail"]))
def test_every_noisy_outcome_of_a_safe_command_stays_in_the_grid_kernel(fine_tables, m, kind, rule):
    """The kernel's defining property, replayed: for safe (state, command) nodes, every executed
    control of the noise window succeeds and lands in the kernel."""
    table = fine_tables[kind] if rule == "clip" else RobustTable.build(
        RANGER, gs.Noise.of(kind, 0.12, pushoff="fail"), COARSE)
    noise = gs.Noise.of(kind, m, pushoff=rule)
    masks, feasible, conv = robust_grid_sets(table, noise, "viable", n_max=100)
    kernel, safe = masks[-1], feasible[-1]
    assert conv is not None
    axis = table.state_axis
    rng = np.random.default_rng(0)
    idx = np.argwhere(safe)
    for i, a, b in idx[rng.choice(len(idx), size=min(40, len(idx)), replace=False)] if len(idx) else []:
        u = np.array([table.control_axes[0][a], table.control_axes[1][b]])
        j = 0 if kind == "x" else 1
        w = table.windows(noise)[j]
        h = table.control_axes[j][1] - table.control_axes[j][0]
        for e in np.arange(-w, w + 1) * h:
            off = np.zeros(2)
            off[j] = e
            res = RANGER.step(axis[i:i + 1], noise.executed(RANGER, u[None], off), tol=1e-12)  # x + e may be 0.9 + 1e-16
            assert res.ok[0]
            k = int(np.rint((res.next_state[0, 0] - axis[0]) / (axis[1] - axis[0])))
            assert kernel[k]


# --- the robustness limit ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def v_limit():
    return gs.robust.robustness_limit(RANGER, "v", nominal=0.19,
                               settings=gs.robust.LimitSettings(engine="grid", grid=COARSE, tol=1e-3))


def test_limit_brackets_the_last_nonempty_kernel(v_limit):
    lim = v_limit
    assert lim.bracket[0] == lim.M_star < lim.bracket[1] <= lim.M_star + 1e-3
    assert not lim.kernel().is_empty and lim.undecided == 0
    above = [e for e in lim.evaluations if e.m >= lim.bracket[1]]
    assert above and all(e.kernel.is_empty for e in above)
    assert lim.M_star_nominal is not None and lim.M_star_nominal <= lim.M_star
    assert lim.kernel(lim.M_star_nominal).contains(0.19)


def test_limit_round_trips(v_limit, tmp_path):
    path = v_limit.save(tmp_path / "limit")
    back = gs.robust.RobustnessLimit.load(path)
    assert gs.same(back, v_limit) and gs.same(back.kernel(), v_limit.kernel())


def test_limit_refuses_bad_arguments():
    with pytest.raises(gs.GaitsynthError, match="kind"):
        gs.robust.robustness_limit(RANGER, "q")
    with pytest.raises(gs.GaitsynthError, match="nominal"):
        gs.robust.robustness_limit(RANGER, "v", nominal=5.0)
    with pytest.raises(gs.GaitsynthError, match="pushoff"):
        gs.robust.robustness_limit(RANGER, "p", pushoff="drop")  # type: ignore[arg-type]
    with pytest.raises(gs.GaitsynthError, match="engine"):
        gs.robust.LimitSettings(engine="fast")  # type: ignore[arg-type]


@pytest.mark.slow
def test_nlp_and_grid_limits_agree():
    """M*_v by the boundary NLPs and by the brute-force grid (401 states): within a grid cell."""
    nlp = gs.robust.robustness_limit(RANGER, "v", settings=gs.robust.LimitSettings(resolution=11, tol=2e-3))
    grid = gs.robust.robustness_limit(RANGER, "v", settings=gs.robust.LimitSettings(engine="grid", grid=FINE, tol=2e-3))
    assert abs(nlp.M_star - grid.M_star) <= 2e-3 + FINE_CELL
    assert nlp.log["nlp_solves"] > 0 and "failures" in nlp.log   # failures are counted, not dropped


# --- a controller against the limit ------------------------------------------------------------

@pytest.fixture(scope="module")
def thesis():
    ctx = gs.design_context(RANGER, resolution=101)
    return ctx, gs.thesis_controller(ctx)


@pytest.fixture(scope="module")
def coarse_limits():
    return {k: gs.robust.robustness_limit(RANGER, k, nominal=0.19,
                                   settings=gs.robust.LimitSettings(engine="grid", grid=COARSE, tol=1e-3)) for k in "vp"}


@pytest.mark.parametrize("kind", ["v", "p"])
def test_guaranteed_tolerance_never_exceeds_the_limit(thesis, coarse_limits, kind):
    ctx, ctl = thesis
    g = gs.robust.guaranteed_tolerance(ctx.model, ctl, kind, ctx.gait.v, settings=gs.robust.GuaranteeSettings(cells=1000))
    lim = coarse_limits[kind]
    assert 0 < g.m <= lim.bracket_nominal[1] + 2 * 0.9 / 200
    assert g.invariant.contains(ctx.gait.v) and g.bracket[1] - g.bracket[0] <= 1e-4
    # the closed-loop set is a robust viable set: it lies in the kernel K(m) (to a grid cell)
    kernel = gs.viable(RANGER, engine="grid", grid=COARSE, noise=gs.Noise.of(kind, g.m)).infinity
    lo, hi = g.invariant.intervals[0, 0], g.invariant.intervals[-1, 1]
    assert kernel.contains(np.linspace(lo, hi, 200), tol=2 * 0.9 / 200).all()


def test_guaranteed_tolerance_is_compared_with_the_random_sign_simulation(thesis):
    """Survival against every noise sequence implies survival against random signs, so the
    guaranteed value is at most the simulated one (here they are close: the thesis controller's
    worst case is a steady push in one direction, which random signs find)."""
    ctx, ctl = thesis
    g = gs.robust.guaranteed_tolerance(ctx.model, ctl, "v", ctx.gait.v, settings=gs.robust.GuaranteeSettings(cells=1000))
    sim = gs.robust.simulated_threshold(ctx, ctl, "v", steps=2000, seeds=2)
    assert g.m <= sim + 2e-4
    assert not gs.simulate(ctx.model, ctl, ctx.gait, steps=2000, m_v=g.m).failed


def test_closed_loop_invariant_set_maps_into_itself(thesis):
    ctx, ctl = thesis
    noise = gs.Noise(control={"x": 0.05})
    inv = gs.robust.closed_loop_invariant(ctx.model, ctl, noise, gs.robust.GuaranteeSettings(cells=2000))
    v = np.linspace(inv.intervals[0, 0], inv.intervals[0, 1], 301)
    x, p = ctl(v)
    for e in (-0.05, -0.02, 0.0, 0.03, 0.05):
        res = RANGER.step(v[:, None], np.c_[x + e, p])
        assert res.ok.all() and inv.contains(res.next_state[:, 0], tol=1e-9).all()


def test_guaranteed_tolerance_round_trips_and_refuses_bad_input(thesis, tmp_path):
    ctx, ctl = thesis
    g = gs.robust.guaranteed_tolerance(ctx.model, ctl, "p", ctx.gait.v, settings=gs.robust.GuaranteeSettings(cells=500))
    assert gs.same(gs.robust.GuaranteedTolerance.load(g.save(tmp_path / "g")), g)
    with pytest.raises(gs.GaitsynthError, match="kind"):
        gs.robust.guaranteed_tolerance(ctx.model, ctl, "q", 0.19)
    with pytest.raises(gs.GaitsynthError, match="nominal"):
        gs.robust.guaranteed_tolerance(ctx.model, ctl, "v", 3.0)
    with pytest.raises(gs.GaitsynthError, match="cells"):
        gs.robust.GuaranteeSettings(cells=2)


def test_the_most_robust_controller_beats_the_thesis_one_within_the_limit(thesis, coarse_limits, tmp_path):
    ctx, _ = thesis
    best = gs.robust.most_robust_controller(ctx, "v", settings=gs.robust.MostRobustSettings(
        samples=4, max_evaluations=40, search=gs.robust.GuaranteeSettings(cells=500, tol=1e-3),
        final=gs.robust.GuaranteeSettings(cells=1000)))
    assert best.guaranteed.m >= best.thesis.m and best.gain >= 1
    assert best.guaranteed.m <= coarse_limits["v"].bracket_nominal[1] + 2 * 0.9 / 200
    x, p = best.controller(np.array([ctx.gait.v]))                   # still through the nominal gait
    assert x[0] == pytest.approx(ctx.gait.x) and p[0] == pytest.approx(ctx.gait.p)
    sim = gs.robust.simulated_threshold(ctx, best.controller, "v", steps=1000, seeds=2)
    assert best.guaranteed.m <= sim + 5e-4          # every noise sequence survived includes random signs
    assert gs.same(gs.load(best.save(tmp_path / "best")), best)


def test_combined_noise_shrinks_below_each_kind_and_the_engines_agree():
    """All three kinds at once; the control bounds are whole numbers of grid cells (6 and 5) so
    that the grid's noise windows are the noise box; two discretised control axes leave the grid
    up to one and a half state cells inside the NLP boundary."""
    both = gs.Noise(state=0.1, control={"x": 0.045, "p": 0.01875})
    nlp = gs.viable(RANGER, resolution=11, controls=["x"], noise=both)
    grid = gs.viable(RANGER, engine="grid", grid=FINE, noise=both)
    assert nlp.infinity.hausdorff(grid.infinity) <= 1.5 * FINE_CELL
    for single in (gs.Noise(state=0.1), gs.Noise(control={"x": 0.045}), gs.Noise(control={"p": 0.01875})):
        alone = gs.viable(RANGER, engine="grid", grid=FINE, noise=single).infinity
        probe = np.linspace(*grid.infinity.intervals[0], 100)
        assert alone.contains(probe, tol=1e-12).all() and alone.measure >= grid.infinity.measure


@pytest.mark.parametrize("noise", [gs.Noise(control={"x": 0.1}), gs.Noise(control={"p": 0.05}, pushoff="fail")],
                         ids=lambda n: n.label())
def test_nlp_kernel_survives_dense_noise_inside_the_box(noise):
    """The NLPs bound the noise box by its vertices (the map is monotone in each control, 3.14);
    replaying nine noise values per box, inside included, finds a command at every state of the
    kernel whose every outcome succeeds and lands in the kernel."""
    kernel = gs.viable(RANGER, resolution=11, controls=["x"], noise=noise).infinity
    lo, hi = kernel.intervals[0]
    states = np.linspace(lo, hi, 12)[1:-1]
    noisy = NoisyModel(RANGER, noise)
    X, P = np.meshgrid(np.linspace(0, 0.9, 181), np.linspace(0, 0.3, 121), indexing="ij")
    commands = np.c_[X.ravel(), P.ravel()]
    for v in states:
        ok, succ = noisy.outcomes(np.full((len(commands), 1), v), commands, interior=9)
        inside = ok & (succ[..., 0] >= lo - 1e-9).all(-1) & (succ[..., 0] <= hi + 1e-9).all(-1)
        assert inside.any(), v


def test_the_search_records_parameters_that_lose_the_nominal_and_lets_other_errors_through(thesis, monkeypatch):
    """A closed loop that loses the nominal gait without noise scores 0 and is recorded with its
    parameters and reason; any other error of an evaluation is not turned into a tolerance."""
    import gaitsynth.synthesis.most_robust as mr
    from gaitsynth.synthesis.guaranteed import NominalLost
    ctx, _ = thesis
    real = mr.guaranteed_tolerance
    calls, raised = [], []

    def lossy(model, ctl, kind, nominal, **kw):
        calls.append(ctl)
        try:
            if len(calls) in (2, 3):          # two sampled parameter sets made to lose the nominal gait
                raise NominalLost("the controller's closed loop does not keep the nominal state even without noise")
            return real(model, ctl, kind, nominal, **kw)
        except NominalLost:
            raised.append(len(calls))
            raise

    monkeypatch.setattr(mr, "guaranteed_tolerance", lossy)
    small = gs.robust.MostRobustSettings(samples=4, starts=1, max_evaluations=6, search=gs.robust.GuaranteeSettings(cells=300, tol=2e-3),
                                  final=gs.robust.GuaranteeSettings(cells=300, tol=2e-3))
    best = gs.robust.most_robust_controller(ctx, "v", settings=small)
    assert {2, 3} <= set(raised) and best.log["nominal_lost"] == len(raised) == len(best.log["nominal_lost_params"])
    lost = best.log["nominal_lost_params"][0]
    assert set(lost["params"]) == set(mr.PARAMETER_BOX) and "nominal" in lost["reason"]

    def broken(model, ctl, kind, nominal, **kw):
        raise gs.GaitsynthError("the closed loop still holds at m_v = 1; give a larger bracket")

    monkeypatch.setattr(mr, "guaranteed_tolerance", broken)
    with pytest.raises(gs.GaitsynthError, match="larger bracket"):
        gs.robust.most_robust_controller(ctx, "v", settings=small)
