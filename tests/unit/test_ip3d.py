"""The 3D IP: planar equivalence with the 2D IP, symbolic vs numeric, failure reasons, invariants."""

import math

import numpy as np
import pytest
from gaitsynth.models import IP2D, IP3D, IP3DFailure, make_model
from gaitsynth.models.ip3d import SYMBOLIC_SUBSTEPS
from hypothesis import given, settings
from hypothesis import strategies as st

F = IP3DFailure


def test_planar_steps_reproduce_ip2d():
    rng = np.random.default_rng(3)
    v0 = rng.uniform(0.05, 0.95, 60)
    x = rng.uniform(0.05, 1.6, 60)
    p = rng.uniform(0.0, 0.6, 60)
    two = IP2D().step(v0[:, None], np.column_stack([x, p]))
    three = IP3D().step(np.column_stack([np.zeros(60), v0]), np.column_stack([x, np.zeros(60), p]))
    ok2, ok3 = two.failure == 0, three.failure == 0
    assert ok2.sum() > 15 and (~ok2).sum() > 5
    assert np.array_equal(ok2, ok3)
    np.testing.assert_allclose(three.next_state[ok3, 1], two.next_state[ok2, 0], atol=1e-8)
    np.testing.assert_allclose(three.next_state[ok3, [0]], 0.0, atol=1e-8)   # stays upright
    np.testing.assert_allclose(three.next_state[ok3, 2], 0.0, atol=1e-8)     # and straight
    np.testing.assert_allclose(three.step_time[ok3], two.step_time[ok2], atol=1e-8)
    np.testing.assert_allclose(three.duration[ok3], two.duration[ok2], atol=1e-8)


def test_symbolic_step_agrees_with_the_ode_to_1e_7():
    m = IP3D()
    rng = np.random.default_rng(5)
    f = m.symbolic
    checked = 0
    for _ in range(40):
        s = np.array([rng.uniform(-0.4, 0.4), rng.uniform(0.1, 0.8)])
        u = np.array([rng.uniform(0.2, 1.0), rng.uniform(-0.5, 0.5), rng.uniform(0.0, 0.3)])
        r = m.step(s, u)
        if r.failure != 0:
            continue
        times = np.array([float(r.step_time), float(r.detail["t_m"])])
        out = f(s, u, times)
        np.testing.assert_allclose(np.asarray(out[0]).ravel(), r.next_state, atol=1e-7)
        np.testing.assert_allclose(np.asarray(out[1]).ravel(), 0.0, atol=1e-7)   # events hold
        assert float(out[3]) == pytest.approx(float(r.detail["energy"]), abs=1e-7)
        assert float(out[4]) == pytest.approx(float(r.detail["momentum"]), abs=1e-7)
        assert np.all(np.asarray(out[2]) <= 1e-7)                               # rows feasible
        checked += 1
    assert checked >= 15 and SYMBOLIC_SUBSTEPS >= 100


def test_conserved_quantities_give_the_next_midstance():
    m = IP3D()
    r = m.step([0.15, 0.45], [0.55, 0.25, 0.08])
    g1, v1, _ = r.next_state
    e, lm = float(r.detail["energy"]), float(r.detail["momentum"])
    assert v1 ** 2 == pytest.approx(2 * (e - math.cos(g1)), abs=1e-9)
    assert v1 * math.sin(g1) == pytest.approx(lm, abs=1e-9)


CASES = [
    ({}, [0.0, 0.0], [0.5, 0.0, 0.0], F.NO_COLLISION),
    ({}, [0.0, 1.05], [0.5, 0.0, 0.1], F.STATE),
    ({}, [0.0, -0.1], [0.5, 0.0, 0.1], F.STATE),
    ({}, [0.0, 0.4], [0.5, 0.0, -0.1], F.NEGATIVE_PUSHOFF),
    ({"p_max": 0.05}, [0.0, 0.4], [0.5, 0.0, 0.1], F.PUSHOFF_LIMIT),
    ({"x_max": 0.3}, [0.0, 0.4], [0.5, 0.0, 0.1], F.STEP_LENGTH_LIMIT),
    ({"z_max": 0.1}, [0.0, 0.4], [0.5, 0.2, 0.1], F.STEP_WIDTH_LIMIT),
    ({}, [0.3, 0.4], [0.0, 0.3, 0.1], F.FOOT_IN_REACH),
    ({}, [0.012, 0.903], [-0.14, 0.897, 0.374], F.FLIGHT_BEFORE_COLLISION),
    ({"t_min": 1.0}, [0.0, 0.4], [0.5, 0.0, 0.1], F.STEP_TIME_LIMIT),
    ({}, [0.254, 0.511], [0.324, 0.577, 0.364], F.FLIGHT_AFTER_PUSHOFF),
    ({}, [0.25, 0.266], [0.713, 0.961, 1.154], F.FLIGHT_AFTER_COLLISION),
    ({}, [0.0, 0.1], [1.0, 0.0, 0.0], F.NO_MIDSTANCE),
]


@pytest.mark.parametrize("limits, state, control, reason", CASES)
def test_every_failure_reason_is_reachable(limits, state, control, reason):
    r = IP3D(**limits).step(state, control)
    assert r.reasons() == [reason]
    assert np.isnan(r.next_state).all()


def test_the_cases_cover_every_reason():
    assert {case[3] for case in CASES} == set(F) - {F.SUCCESS}


@settings(max_examples=25, deadline=None)
@given(st.floats(-0.4, 0.4), st.floats(0.1, 0.8), st.floats(0.2, 1.0), st.floats(-0.5, 0.5),
       st.floats(0.0, 0.3))
def test_mirror_symmetry(gamma, v, x, z, p):
    m = IP3D()
    a = m.step([gamma, v], [x, z, p])
    b = m.step([-gamma, v], [x, -z, p])
    assert a.failure == b.failure
    if a.failure == 0:
        np.testing.assert_allclose(b.next_state, a.next_state * np.array([-1, 1, -1]), atol=1e-8)


def test_parameters_are_validated():
    with pytest.raises(ValueError, match="z_max"):
        IP3D(z_max=0.0)
    with pytest.raises(ValueError, match="p_max"):
        IP3D(p_max=-1.0)
    with pytest.raises(ValueError, match="l_max does not apply"):
        make_model("ip3d", l_max=1.5)
    with pytest.raises(ValueError, match="state must be"):
        IP3D().step([0.3], [0.5, 0.0, 0.1])
    assert isinstance(make_model("ip3d", x_max=1.0), IP3D)
