"""Noise thresholds in fewer, larger batches: several bisection rounds per call of the survival
predicate (``threshold(depth=d)``), closed-loop copies that share their random signs
(``simulate(repeats=k)``), and the cheaper sign draws -- each exactly the plain algorithm."""

import importlib

import numpy as np
import pytest
from gaitsynth.synthesis import design_context, simulate, thesis_controller, threshold
from gaitsynth.synthesis.robustness import survival
from gaitsynth.synthesis.simulate import _SignStream
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitsynth.errors import GaitsynthError

simulate_module = importlib.import_module("gaitsynth.synthesis.simulate")   # the package exports the function


@pytest.fixture(scope="module")
def ctx():
    return design_context(resolution=201)


def _predicate(seed: int, shape: tuple[int, ...]):
    """A survival predicate that is not monotone in the level (a fixed random answer per level
    and element): the replayed rounds must pick exactly the brackets plain bisection picks."""
    salt = np.random.default_rng(seed).integers(0, 2**31, size=shape or (1,))

    def run(m: np.ndarray) -> np.ndarray:
        m = np.asarray(m, float)
        bits = np.floor(m * 1e6).astype(np.int64)
        s = salt.reshape(shape + (1,) * (m.ndim - len(shape)))
        return ((bits * 2654435761 + s) % 7) < 4                  # survives for ~4 of 7 levels
    return run


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), depth=st.integers(2, 5), n=st.integers(0, 4),
       tol=st.sampled_from([1e-1, 1e-3, 2e-4, 1e-6]))
def test_rounds_per_call_give_the_plain_bisection(seed, depth, n, tol):
    shape = (n,) if n else ()
    run = _predicate(seed, shape)
    hi = np.linspace(0.1, 0.4, n) if n else 0.3
    plain = threshold(run, 0.0, hi, tol=tol, shape=shape)
    calls = []

    def batched(m):
        calls.append(m.shape)
        return run(m)
    fast = threshold(batched, 0.0, hi, tol=tol, shape=shape, depth=depth)
    np.testing.assert_array_equal(fast, plain)
    assert all(c[:-1] == shape and c[-1] in (1, 2**depth - 1) for c in calls)


def test_copies_share_the_signs_of_their_run(ctx):
    ctl = thesis_controller(ctx)
    levels = np.array([0.0, 0.01, 0.03, 0.06])
    for seed in (3, [0, 1]):
        lead = 2 if isinstance(seed, list) else 1
        together = simulate(ctx.model, ctl, ctx.gait, steps=300, m_v=np.broadcast_to(levels, (lead, 4)),
                            seed=seed, repeats=4)
        for j, m in enumerate(levels):
            alone = simulate(ctx.model, ctl, ctx.gait, steps=300, m_v=np.full(lead, m), seed=seed)
            np.testing.assert_array_equal(together.failed[:, j], alone.failed)
            np.testing.assert_array_equal(together.mean_error[:, j], alone.mean_error)


def test_survival_with_candidates_is_the_plain_predicate(ctx):
    ctl = thesis_controller(ctx)
    fixed = np.array([0.0, 0.02])
    plain = survival(ctx, ctl, steps=200, seeds=2, m_v=fixed, m_p=None)
    both = survival(ctx, ctl, steps=200, seeds=2, m_v=fixed, m_p=None, candidates=True)
    np.testing.assert_array_equal(threshold(plain, 0.0, 0.2, tol=1e-3, shape=(2,)),
                                  threshold(both, 0.0, 0.2, tol=1e-3, shape=(2,), depth=3))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 9), gens=st.integers(1, 3), repeats=st.integers(1, 3),
       block=st.sampled_from([1, 7, 64, 1 << 20]))
def test_signs_are_the_draws_of_choice_step_by_step(seed, k, gens, repeats, block):
    """The signs drawn ahead in blocks are, step by step, those of one rng.choice per step and
    generator, for odd and even draw counts and blocks that end mid-run."""
    old = simulate_module.SIGN_BLOCK_VALUES
    simulate_module.SIGN_BLOCK_VALUES = block
    try:
        stream = _SignStream([np.random.default_rng(seed + g) for g in range(gens)], gens * k * repeats, repeats,
                             steps=None if block == 7 else 23)
        refs = [np.random.default_rng(seed + g) for g in range(gens)]
        for _ in range(23):
            want = np.concatenate([r.choice((-1.0, 1.0), size=(3, k)) for r in refs], axis=1)
            np.testing.assert_array_equal(stream(), np.repeat(want, repeats, axis=1))
    finally:
        simulate_module.SIGN_BLOCK_VALUES = old


def test_bad_depth_and_repeats_say_which(ctx):
    with pytest.raises(GaitsynthError, match="depth must be an integer >= 1"):
        threshold(lambda m: m < 0.1, 0.0, 0.3, depth=0)
    ctl = thesis_controller(ctx)
    with pytest.raises(GaitsynthError, match="last axis must have length 3"):
        simulate(ctx.model, ctl, ctx.gait, steps=5, m_v=np.zeros(4), repeats=3)
    with pytest.raises(GaitsynthError, match=r"with 3 seeds the levels need the shape \(3, \.\.\., 3\)"):
        simulate(ctx.model, ctl, ctx.gait, steps=5, m_v=np.zeros(3), seed=[0, 1, 2], repeats=3)
    for flag in ("tcot", "keep_history", "perturb_first"):
        with pytest.raises(GaitsynthError, match=f"{flag} must be True or False, got 'no'"):
            simulate(ctx.model, ctl, ctx.gait, steps=5, **{flag: "no"})
    for steps in (2.5, True, 0):
        with pytest.raises(GaitsynthError, match="steps must be an integer >= 1"):
            simulate(ctx.model, ctl, ctx.gait, steps=steps)
    with pytest.raises(GaitsynthError, match="repeats must be an integer >= 1"):
        simulate(ctx.model, ctl, ctx.gait, steps=5, repeats=0)


def test_robustness_in_one_bisection_is_each_threshold_alone(ctx):
    """The joint thresholds, the per-seed ones and the failure modes just above each, from one
    batched bisection, equal separate searches (the seeds' runs do not see each other)."""
    from gaitsynth.synthesis.robustness import RobustnessSettings, robustness, simulated_thresholds

    ctl = thesis_controller(ctx)
    s = RobustnessSettings(steps=150, seeds=2, surface_points=2, per_seed=True, tol=1e-3)
    rb = robustness(ctx, ctl, s)
    joint = simulated_thresholds(ctx, ctl, steps=150, seeds=2, tol=1e-3)
    alone = [simulated_thresholds(ctx, ctl, steps=150, seeds=[seed], tol=1e-3) for seed in (0, 1)]
    assert (rb.M_v, rb.M_x, rb.M_p) == (joint["v"], joint["x"], joint["p"])
    assert rb.per_seed == {k: (alone[0][k], alone[1][k]) for k in "vxp"}
    for kind in "vxp":
        above = simulate(ctx.model, ctl, ctx.gait, steps=150, seed=0, **{f"m_{kind}": np.full(8, joint[kind] + 4e-3)})
        found = above.failure_modes()
        assert rb.failure_modes[kind] == (max(found, key=lambda k: found[k]) if found else None)
