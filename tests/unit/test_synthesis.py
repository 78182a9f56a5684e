"""Synthesis: controller families, objectives, the thesis controller from the regions, the
closed-loop simulation and its noise thresholds (thesis Ch. 6)."""

import dataclasses

import numpy as np
import pytest
from gaitsynth.models import ranger_model, ranger_nominal
from gaitsynth.synthesis import (
    AbsValueStepSize,
    Controller,
    PiecewiseLinear,
    PiecewisePushoff,
    best_relative_error,
    controller_metrics,
    design_context,
    fit_step_time_slope,
    pushoff_interval,
    relative_error,
    simulate,
    tcot_step,
    thesis_controller,
    threshold,
)
from gaitsynth.synthesis.simulate import NEGATIVE_VELOCITY


@pytest.fixture(scope="module")
def ctx():
    return design_context(resolution=201)


def test_controller_families():
    u = AbsValueStepSize(v_star=0.19, x_star=0.35, alpha_left=0.5, alpha_right=1.0)
    assert u(0.19) == pytest.approx(0.35) and u(0.09) == pytest.approx(0.40) and u(0.29) == pytest.approx(0.45)
    p = PiecewisePushoff(v_star=0.19, p_star=0.046, alpha_p=1.0, p0=0.1, beta_p=0.2)
    v = np.array([0.0, 0.1, 0.19, 0.3, 1.0])
    # eq. 6.12 by hand: min(p* - α_p (v - v*), p0 - β_p v) clipped at 0; at 0 and 0.1 the second
    # branch, at v* the first, and zero for large velocities
    expected = [min(0.046 + 0.19, 0.1), min(0.046 + 0.09, 0.1 - 0.02), 0.046, 0.0, 0.0]
    np.testing.assert_allclose(p(v), expected, atol=1e-15)
    pl = PiecewiseLinear(knots=(0, 0.5, 1), values=(0, 1, 1), monotone=1)
    assert pl(0.25) == pytest.approx(0.5)
    with pytest.raises(ValueError):
        PiecewiseLinear(knots=(0, 1), values=(1, 0), monotone=1)
    assert set(Controller(u, p).to_json()["params"]) == {"alpha_left", "alpha_right", "alpha_p", "p0", "beta_p"}


def test_pushoff_interval_matches_brute_force():
    m = ranger_model()
    rng = np.random.default_rng(0)
    v0, x = rng.uniform(0.05, 0.8, 40), rng.uniform(0.1, 0.9, 40)
    lo, hi = pushoff_interval(m, v0, x)
    P = np.linspace(0, 0.3, 30001)
    for k in range(40):
        ok = m.step(np.full((len(P), 1), v0[k]), np.c_[np.full(len(P), x[k]), P], timing=False).ok
        if not ok.any():
            assert np.isnan(lo[k])
            continue
        assert lo[k] == pytest.approx(P[ok].min(), abs=2e-5) and hi[k] == pytest.approx(P[ok].max(), abs=2e-5)


def test_best_relative_error_is_the_minimum_over_pushoffs(ctx):
    m, g = ctx.model, ctx.gait
    rng = np.random.default_rng(2)
    V, X = rng.uniform(0.02, 0.85, 200), rng.uniform(0.05, 0.9, 200)
    LO, HI = pushoff_interval(m, V, X)
    viable = np.flatnonzero(~np.isnan(LO))[:6]
    assert len(viable) == 6
    for v0, x in zip(V[viable], X[viable]):
        nu = float(best_relative_error(m, g, v0, x))
        lo, hi = pushoff_interval(m, v0, x)
        P = np.linspace(lo, hi, 4001)
        brute = np.nanmin(relative_error(m, g, np.full_like(P, v0), np.full_like(P, x), P))
        assert nu == pytest.approx(brute, abs=1e-3) and nu <= brute + 1e-12


def test_tcot_of_the_nominal_step():
    m, g = ranger_model(), ranger_nominal()
    r = m.step([[g.v]], [[g.x, g.p]])
    assert float(tcot_step(g.x, g.p, r.duration[0])) == pytest.approx(0.12, abs=0.005)   # App. D.3


def test_thesis_controller_from_the_regions(ctx):
    alpha, pts = fit_step_time_slope(ctx)
    assert alpha == pytest.approx(0.82, abs=0.015)               # eq. 6.7
    assert len(pts) > 50
    m = controller_metrics(ctx, thesis_controller(ctx, alpha))
    assert m.nu_x_max < 0.62 + 0.005                              # Sec. 6.2.5
    assert m.nu_p_max < 0.72 + 0.005 and m.nu_p_max_at == pytest.approx(0.12, abs=0.01)
    assert m.nu_p_small < 0.55


def test_velocity_noise_threshold_and_failure_mode(ctx):
    ctl = thesis_controller(ctx)

    def survive(mv):
        return ~simulate(ctx.model, ctl, ctx.gait, steps=3000, m_v=mv, seed=0).failed

    M = float(threshold(survive, 0.0, 0.2, tol=5e-4))
    assert M == pytest.approx(0.092, abs=0.003)                   # eq. 6.16a
    above = simulate(ctx.model, ctl, ctx.gait, steps=3000, m_v=np.full(4, M + 0.005), seed=1)
    assert above.failed.all() and set(above.failure_modes()) == {NEGATIVE_VELOCITY}


def test_simulation_options_and_validation(ctx):
    ctl = thesis_controller(ctx)
    r = simulate(ctx.model, ctl, ctx.gait, steps=50, v_init=np.array([0.05, 0.5]), perturb_first=False,
                 keep_history=True)
    assert not r.failed.any() and np.all(np.abs(r.history[-1] - ctx.gait.v) < 0.01)
    big = simulate(ctx.model, ctl, ctx.gait, steps=200, m_p=0.06, seed=0, pushoff="fail")
    assert big.failed
    with pytest.raises(ValueError, match="steps"):
        simulate(ctx.model, ctl, ctx.gait, steps=0)
    with pytest.raises(ValueError, match="pushoff"):
        simulate(ctx.model, ctl, ctx.gait, steps=5, pushoff="wrap")


@pytest.fixture(scope="module")
def front(ctx):
    from gaitsynth.synthesis.objectives import ObjectiveSettings
    from gaitsynth.synthesis.pareto import ParetoSettings, pareto_front
    return pareto_front(ctx, ParetoSettings(population=60, generations=25, check_samples=900,
                                            evaluation=ObjectiveSettings(samples=31)))


def test_objectives_of_a_batch_are_each_controllers_alone(ctx):
    """Issue #39: the objectives of several controllers evaluated in one batch are those each
    gets alone, the recovery TCOT is simulate's, and failures make a controller infeasible."""
    from gaitsynth.synthesis.families import controller_family
    from gaitsynth.synthesis.objectives import ObjectiveSettings, evaluate_objectives, single_controls

    names = ("margin", "step_max", "step_mean", "nu", "nu_x", "steps_5", "tcot", "tcot_nominal")
    s = ObjectiveSettings(samples=31)
    fam = controller_family(ctx, "abs")
    theta = np.array([[0.81, 0.81], [0.5, 0.65], [1.2, 0.7], [0.8, 0.0], [0.8, 1.4]])
    batch = evaluate_objectives(ctx, fam.controls(theta), len(theta), names, s)
    for i, th in enumerate(theta):
        alone = evaluate_objectives(ctx, single_controls(fam.controller(th)), 1, names, s)
        np.testing.assert_allclose(batch.values[i], alone.values[0], rtol=1e-12, equal_nan=True)
        assert batch.feasible[i] == alone.feasible[0]
    thesis = thesis_controller(ctx)
    t = evaluate_objectives(ctx, single_controls(thesis), 1, names, s)
    rec = simulate(ctx.model, thesis, ctx.gait, steps=10, v_init=np.array(s.recovery_from), perturb_first=False)
    assert t.row(0)["tcot"] == pytest.approx(float(rec.tcot.mean()), rel=1e-12)
    assert t.feasible[0] and t.row(0)["nu_x"] <= 0.62 + 0.01                     # ν_x < 0.62 (Sec. 6.2.5)
    assert t.row(0)["step_max"] == pytest.approx(thesis.step(design_samples_end(ctx, s)), abs=1e-12)
    # α_R = 0 leaves C̄_∞^x on the fast side, α_R = 1.4 steps past x_max: infeasible, not skipped
    assert batch.feasible[:3].all() and not batch.feasible[3:].any() and (batch.failures[3:] > 0).all()
    # the collision's velocity loss at the largest step, 1 - cos 2φ with x = 2 sin φ (3.14), is x²/2
    np.testing.assert_allclose(batch.impact_max, batch.values[:, 1] ** 2 / 2, rtol=1e-12)
    with pytest.raises(ValueError, match="objectives must be at least two distinct names"):
        evaluate_objectives(ctx, fam.controls(theta), len(theta), ("margin", "speed"), s)


def design_samples_end(ctx, s):
    from gaitsynth.synthesis.objectives import design_samples
    v = design_samples(ctx, s)
    return float(v[-1])


def test_controller_families_as_parameter_boxes(ctx):
    from gaitsynth.synthesis.families import controller_family

    thesis = thesis_controller(ctx)
    fam = controller_family(ctx, "abs")
    assert fam.names == ("alpha_left", "alpha_right") and fam.member(thesis) is not None
    v = np.linspace(0.02, 0.8, 7)[None, :]
    for spec, theta in (("abs", [0.3, 0.7]), ("pwl:4", [0.5, 0.45, 0.6, 0.7]), ("abs+pushoff", [0.3, 0.7, 1.5, 0.12, 0.3])):
        f = controller_family(ctx, spec)
        X, P = f.controls(np.array([theta]))(v)
        x, p = f.controller(theta)(v[0])
        np.testing.assert_allclose(X[0], x, rtol=1e-12)
        np.testing.assert_allclose(P[0], p, rtol=1e-12)
        assert float(f.controller(theta).step(ctx.gait.v)) == pytest.approx(ctx.gait.x)   # through (v*, x*)
        assert f.sample(100).shape[1] == f.dim
    assert controller_family(ctx, "abs+pushoff").member(thesis) is not None
    assert controller_family(ctx, "pwl:4").member(thesis) is None
    for bad in ("pwl:1", "pwl:x", "spline"):
        with pytest.raises(ValueError, match="family"):
            controller_family(ctx, bad)


def test_pareto_front_is_a_trade_off(ctx, front):
    """Issue #39: the front is not degenerate (its margins spread and the largest step grows with
    them), no brute-force controller of the box dominates a front point beyond the tolerances,
    no front point dominates another, and the thesis controller is evaluated alike."""
    from gaitsynth.synthesis.objectives import OBJECTIVES, ObjectiveSettings, evaluate_objectives, single_controls
    from gaitsynth.synthesis.pareto import _minimised, beyond_tolerance, nondominated

    F = front.values()
    margin, step = F[:, 0], F[:, 1]
    assert len(front.points) >= 5 and np.ptp(margin) >= 0.02          # not one shared margin
    assert np.ptp(step) >= 0.02 and np.corrcoef(margin, step)[0, 1] > 0.5   # robustness costs step size
    assert nondominated(_minimised(F, front.objectives)).all()
    tol = np.array([OBJECTIVES[n].tol for n in front.objectives])
    Fm = _minimised(F, front.objectives)
    assert not beyond_tolerance(Fm, Fm, tol).any()                     # nor within the tolerances
    for i in range(len(Fm)):                                           # no duplicates within the tolerances
        assert not (np.abs(np.delete(Fm, i, 0) - Fm[i]) <= tol).all(1).any()
    chk = front.check
    assert chk.samples >= 900 and chk.dominating_front == 0 and chk.dominated_by_front > 0
    t = evaluate_objectives(ctx, single_controls(thesis_controller(ctx)), 1, front.objectives, ObjectiveSettings(samples=31))
    assert front.thesis.objectives == t.row(0) and front.thesis_in_family
    for i in front.thesis_dominated_by:
        assert front.points[i].dominates_thesis
        assert (Fm[i] <= _minimised(t.values, front.objectives)[0]).all()
    assert (front.thesis_epsilon < 0) == bool(front.thesis_dominated_by)
    if front.thesis_dominated_by:                    # the nearest point beats it by ε in its worst objective
        assert front.thesis_nearest in front.thesis_dominated_by
    assert 0 < front.hypervolume and set(front.chosen) == {"robustness first", "small steps first", "balanced"}
    doc = front.document()
    assert set(doc) >= {"objectives", "points", "thesis", "hypervolume", "check", "solver"}
    assert set(doc["check"]) >= {"samples", "dominating_front", "dominated_by_front"}
    assert set(doc["points"][0]) >= {"params", "objectives", "dominates_thesis"}


def test_select_follows_the_weights(front):
    from gaitsynth.synthesis.pareto import select

    F = front.values()
    assert select(front, {"margin": 1.0}).objectives["margin"] == F[:, 0].max()
    assert select(front, {"step_max": 1.0}).objectives["step_max"] == F[:, 1].min()
    assert select(front, [0, 0, 1, 0]).objectives["nu"] == F[:, 2].min()
    for bad, match in (({"speed": 1.0}, "not on the front"), ([1, 2], "4 numbers"), ({"margin": -1.0}, ">= 0")):
        with pytest.raises(ValueError, match=match):
            select(front, bad)


def test_simulate_with_several_seeds_is_each_seed_alone(ctx):
    """One batch of k seeds (leading axis) gives every run exactly its seed's signs."""
    ctl = thesis_controller(ctx)
    levels = np.array([[0.03, 0.08, 0.2]])
    both = simulate(ctx.model, ctl, ctx.gait, steps=300, m_v=levels, m_x=0.01, seed=[4, 9], keep_history=True)
    for j, seed in enumerate((4, 9)):
        alone = simulate(ctx.model, ctl, ctx.gait, steps=300, m_v=levels[0], m_x=0.01, seed=seed, keep_history=True)
        np.testing.assert_array_equal(both.failed[j], alone.failed)
        np.testing.assert_array_equal(both.history[:, j], alone.history)
        np.testing.assert_array_equal(both.tcot[j], alone.tcot)
    with pytest.raises(ValueError, match="seed"):
        simulate(ctx.model, ctl, ctx.gait, steps=5, m_v=np.zeros(3), seed=[1, 2])


def test_joint_thresholds_are_the_kind_by_kind_bisections(ctx):
    """M_v, M_x, M_p from one batched bisection equal one bisection per kind over one scalar run
    per seed (the algorithm before the batching)."""
    from gaitsynth.synthesis.robustness import NOISE_BRACKETS, simulated_thresholds

    ctl = thesis_controller(ctx)

    def alone(kind):
        def survive(m):
            return all(not simulate(ctx.model, ctl, ctx.gait, steps=150, seed=s, **{f"m_{kind}": m}).failed
                       for s in range(2))
        return float(threshold(lambda m: np.asarray(survive(float(m))), 0.0, NOISE_BRACKETS[kind], tol=1e-3))

    assert simulated_thresholds(ctx, ctl, steps=150, seeds=2, tol=1e-3) == {k: alone(k) for k in "vxp"}


def test_several_controllers_in_one_batch_are_each_alone(ctx):
    """simulate with a sequence of controllers (``assign``: each run's) gives each run what a
    batch of its controller alone gives it, and the thresholds of several controllers from one
    bisection are each controller's own; assign is checked."""
    from gaitsynth.synthesis.robustness import simulated_thresholds, simulated_thresholds_of

    thesis = thesis_controller(ctx)
    wide = dataclasses.replace(thesis, step=dataclasses.replace(thesis.step, alpha_left=0.5 * thesis.step.alpha_left,
                                                                alpha_right=2.0 * thesis.step.alpha_right))
    ctls = [thesis, wide]
    m_v = np.array([[0.0, 0.02, 0.08], [0.01, 0.05, 0.2]])                 # (controller, runs)
    both = simulate(ctx.model, ctls, ctx.gait, steps=200, m_v=m_v, m_x=0.01, seed=3, keep_history=True,
                    assign=np.array([[0], [1]]))
    for j, ctl in enumerate(ctls):     # the same batch (the same signs) walked by one controller
        same = simulate(ctx.model, ctl, ctx.gait, steps=200, m_v=m_v, m_x=0.01, seed=3, keep_history=True)
        np.testing.assert_array_equal(both.failed[j], same.failed[j])
        np.testing.assert_array_equal(both.history[:, j], same.history[:, j])
        np.testing.assert_array_equal(both.tcot[j], same.tcot[j])
    assert not np.array_equal(both.history[:, 0], both.history[:, 1], equal_nan=True)   # two different loops
    joint = simulated_thresholds_of(ctx, ctls, steps=150, seeds=2, tol=1e-3)
    assert joint == [simulated_thresholds(ctx, c, steps=150, seeds=2, tol=1e-3) for c in ctls]
    assert joint[0] != joint[1]
    for bad, match in ((dict(assign=None), "needs assign"), (dict(assign=np.array([0, 2, 0])), "indices in 0..1"),
                       (dict(assign=np.array([0.0, 1.0, 0.0])), "indices"), (dict(assign=np.zeros(4, int)), "broadcast")):
        with pytest.raises(ValueError, match=match):
            simulate(ctx.model, ctls, ctx.gait, steps=5, m_v=np.zeros(3), **bad)
    with pytest.raises(ValueError, match="assign is for a sequence"):
        simulate(ctx.model, thesis, ctx.gait, steps=5, m_v=np.zeros(3), assign=np.zeros(3, int))
    for bad in ([], thesis):
        with pytest.raises(ValueError, match="sequence of at least one controller"):
            simulated_thresholds_of(ctx, bad, steps=5)


def test_threshold_bisects_each_element_in_its_own_bracket():
    limits = np.array([0.013, 0.05, 0.5])
    joint = threshold(lambda m: m <= limits, 0.0, np.array([0.3, 0.3, 0.2]), tol=1e-3, shape=(3,))
    alone = [float(threshold(lambda m, c=c: np.asarray(m <= c), 0.0, hi, tol=1e-3)) for c, hi in zip(limits, (0.3, 0.3, 0.2))]
    np.testing.assert_array_equal(joint, alone)
    assert joint[2] == 0.2                                  # hi survives: hi
