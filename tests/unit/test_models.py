"""Foundations: numeric vs symbolic forms, ODE replay, failure reasons, energy, Ranger's gait."""

import math

import numpy as np
import pytest
from gaitsynth.models import IP2D, LIP2D, IP2DParams, LIP2DParams, make_model, ranger_model, ranger_nominal
from gaitsynth.models.base import CASADI, NUMPY
from gaitsynth.models.ip2d import GAUSS_LEGENDRE_NODES, limit_row_nodes, step_time
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from tests.conftest import feasible_steps, sample_box

RTOL = dict(rtol=1e-12, atol=1e-12)


def test_numeric_and_symbolic_agree(model):
    rng = np.random.default_rng(1)
    s, u = sample_box(model, 300, rng)
    s = np.maximum(s, 1e-3)  # the symbolic step time divides by v0
    res = model.step(s, u)
    g_num = model.constraint_values(s, u)
    f = model.symbolic
    for k in range(len(s)):
        nxt, g, t, dur = (np.asarray(o, dtype=float).ravel() for o in f(s[k], u[k]))
        np.testing.assert_allclose(g, g_num[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(t[0], res.step_time[k], rtol=1e-12, atol=1e-12)
        if res.ok[k]:
            np.testing.assert_allclose(nxt, res.next_state[k], rtol=0, atol=1e-12)
            np.testing.assert_allclose(dur[0], res.duration[k], rtol=1e-12, atol=1e-12)


def test_step_time_quadrature_matches_closed_form_down_to_tiny_velocities():
    v0 = np.array([1e-4, 1e-3, 0.01, 0.1, 0.5, 1.0])
    x = np.array([1.2, 1.4, 1.0, 0.5, 1.5, 0.8])
    import casadi as ca
    vs, xs = ca.SX.sym("v"), ca.SX.sym("x")
    f = ca.Function("t", [vs, xs], [step_time(CASADI, vs, xs)])
    exact = step_time(NUMPY, v0, x)
    quad = np.array([float(f(a, b)) for a, b in zip(v0, x)])
    np.testing.assert_allclose(quad, exact, rtol=1e-13)
    assert step_time(NUMPY, np.array([0.0]), np.array([0.5]))[0] == math.inf
    assert step_time(NUMPY, np.array([0.0]), np.array([0.0]))[0] == 0.0


@pytest.mark.parametrize("t_min", [0.1, 0.25, 0.4, 0.5, 0.8, 1.0, 1.5, 3.0])
def test_step_time_limit_row_keeps_the_exact_feasible_set(t_min):
    """The t_min row's quadrature (limit_row_nodes) is exact to 1e-14 wherever the row can be
    active (quadrature interval U < t_min) and >= t_min wherever U >= t_min, as the exact t_st."""
    import casadi as ca
    nodes = limit_row_nodes(t_min)
    assert 2 <= nodes <= GAUSS_LEGENDRE_NODES
    vs, xs = ca.SX.sym("v"), ca.SX.sym("x")
    V, X = (a.ravel() for a in np.meshgrid(np.geomspace(1e-4, 1.0, 300), np.linspace(1e-4, 1.9999, 300)))
    quad = np.asarray(ca.Function("t", [vs, xs], [step_time(CASADI, vs, xs, nodes=nodes)]).map(len(V))(V, X)).ravel()
    exact = step_time(NUMPY, V, X)
    c = np.sqrt(1 - X * X / 4)
    upper = np.arcsinh(2 * (X / (4 * np.sqrt((1 + c) / 2))) / V)
    short = upper < t_min
    assert short.any()
    np.testing.assert_allclose(quad[short], exact[short], rtol=1e-14)
    assert np.all(quad[~short] >= t_min) and np.all(exact[~short] >= t_min)


@pytest.mark.parametrize("bad", [0.0, -0.4, math.nan, math.inf])
def test_limit_row_nodes_refuses_a_limit_that_is_not_one(bad):
    from gaitsynth.errors import GaitsynthError
    with pytest.raises(GaitsynthError, match="^t_min must be finite and > 0"):
        limit_row_nodes(bad)


def test_limited_ip_rows_agree_with_the_numeric_model_near_the_limit():
    """Symbolic and numeric t_min rows of the limited IP agree where the limit is close to active."""
    model = IP2D(p_max=0.25, t_min=0.5, x_max=1.0)
    f = model.symbolic
    row = [r.name for r in model.rows].index("t_min")
    v0 = np.linspace(0.05, 1.0, 40)
    for x in (0.2, 0.5, 0.9):
        u = np.c_[np.full_like(v0, x), np.full_like(v0, 0.1)]
        g_num = model.constraint_values(v0[:, None], u)[:, row]
        g_sym = np.array([float(np.asarray(f([a], b)[1])[row, 0]) for a, b in zip(v0, u)])
        near = np.abs(g_num) < 0.3
        assert near.any()
        np.testing.assert_allclose(g_sym[near], g_num[near], rtol=0, atol=1e-13)
        assert np.all((g_sym <= 0) == (g_num <= 0))


def _ip_replay(v0, x, p):
    """Re-simulate one IP step: θ'' = sin θ, collision law 3.4 / 3.8, to the next midstance."""
    phi = math.asin(x / 2)
    rhs = lambda t, y: [y[1], math.sin(y[0])]
    hit = lambda t, y: y[0] - phi
    hit.terminal, hit.direction = True, 1
    a = solve_ivp(rhs, (0, 200), [0.0, v0], events=hit, method="DOP853", **RTOL)
    t_st, (th, thd) = a.t_events[0][0], a.y_events[0][0]
    th_sw = -th                                             # 3.4
    thd_plus = thd * math.cos(2 * th_sw) - p * math.sin(2 * th_sw)   # 3.8
    mid = lambda t, y: y[0]
    mid.terminal, mid.direction = True, 1
    b = solve_ivp(rhs, (0, 200), [th_sw, thd_plus], events=mid, method="DOP853", **RTOL)
    return b.y_events[0][0][1], t_st, t_st + b.t_events[0][0]


def _lip_replay(v0, x, t):
    """Re-simulate one LIP step: x'' = x (4.3), heel strike at time t with 4.5, to midstance."""
    rhs = lambda _, y: [y[1], y[0]]
    a = solve_ivp(rhs, (0, t), [0.0, v0], method="DOP853", **RTOL)
    xh, xd = a.y[:, -1]
    mid = lambda _, y: y[0]
    mid.terminal, mid.direction = True, 1
    b = solve_ivp(rhs, (0, 200), [xh - x, xd], events=mid, method="DOP853", **RTOL)
    return b.y_events[0][0][1], t, t + b.t_events[0][0]


@pytest.mark.parametrize("make,replay", [
    (lambda: IP2D(), _ip_replay),
    (lambda: IP2D(p_max=0.25, t_min=0.5), _ip_replay),
    (lambda: LIP2D(), _lip_replay),
    (lambda: LIP2D(t_min=0.5), _lip_replay),
])
def test_ode_replay_of_random_feasible_steps(make, replay):
    model = make()
    s, u = feasible_steps(model, 25, np.random.default_rng(7))
    res = model.step(s, u)
    for k in range(len(s)):
        v1, t_st, dur = replay(s[k, 0], *u[k])
        assert abs(v1 - res.next_state[k, 0]) < 1e-8
        assert abs(t_st - res.step_time[k]) < 1e-8
        assert abs(dur - res.duration[k]) < 1e-8


ISOLATION_MODELS = {
    "ip2d": IP2D(), "ip2d-pmax": IP2D(p_max=0.25), "ip2d-tmin": IP2D(t_min=0.5),
    "ip2d-xmax": IP2D(x_max=1.0), "lip2d": LIP2D(), "lip2d-tmin": LIP2D(t_min=0.5),
    "lip2d-unbounded": LIP2D(l_max=float("inf")),
}
# Reasons that provably cannot fail alone in a model: x < 0 is a backward step, which always
# means flight after push-off (IP, 3.15a) or a step behind the hip (LIP, 4.12c); an IP step
# x > 2 also exceeds x_max < 2; a LIP step x > 2 x_max cannot keep both legs within l_max
# (4.12a and 4.12b together force x <= 2 x_max).
IMPLIED = {"ip2d-xmax": {"STEP_SIZE_RANGE"}, "lip2d": {"STEP_SIZE_RANGE"},
           "lip2d-tmin": {"STEP_SIZE_RANGE"}, "lip2d-unbounded": {"STEP_SIZE_RANGE"}}


@pytest.mark.parametrize("key", sorted(ISOLATION_MODELS))
def test_each_failure_reason_comes_from_exactly_its_constraint(key):
    """For every reason, some step violates only its rows (others satisfied or undefined)."""
    model = ISOLATION_MODELS[key]
    s, u = sample_box(model, 200_000, np.random.default_rng(3), margin=0.15)
    g = model.constraint_values(s, u)
    res = model.step(s, u)
    codes = np.array([int(r.reason) for r in model.rows])
    violated = g > 0
    reasons = {r.reason for r in model.rows if r.reason.name not in IMPLIED.get(key, ())}
    for reason in reasons:
        mine = codes == int(reason)
        only = violated[:, mine].any(1) & ~violated[:, ~mine].any(1) & ~np.isnan(g[:, mine]).any(1)
        assert only.any(), f"no step violates only {reason.name}"
        assert np.all(res.failure[only] == int(reason))
        assert str(reason) == reason.message


def test_successful_steps_have_no_violated_row(model):
    s, u = sample_box(model, 5000, np.random.default_rng(4))
    res = model.step(s, u)
    g = model.constraint_values(s, u)
    assert np.all((g <= 0).all(1) == res.ok)
    assert np.all(np.isnan(res.next_state[~res.ok]))
    assert np.all(np.isfinite(res.next_state[res.ok]))


def test_ip_collision_states_match_an_ode_integration():
    """θ̇⁻ of eq. 3.12 against an independent integration of θ'' = sin θ from midstance to the
    collision angle; the push-off adds at most p²/2 before the plastic impact removes energy."""
    from scipy.integrate import solve_ivp
    model = IP2D()
    s, u = feasible_steps(model, 20, np.random.default_rng(5))
    v0, x, p = s[:, 0], u[:, 0], u[:, 1]
    c = model.collision_states(v0, x, p)
    for k in range(len(v0)):
        hit = lambda t, y, k=k: y[0] - c["theta_minus"][k]
        hit.terminal, hit.direction = True, 1
        sol = solve_ivp(lambda t, y: [y[1], np.sin(y[0])], (0, 100), [0.0, v0[k]], events=hit,
                        rtol=1e-12, atol=1e-12, method="DOP853")
        assert sol.y_events[0][0][1] == pytest.approx(c["thetadot_minus"][k], abs=1e-9)
    v1 = model.step(s, u).next_state[:, 0]
    assert np.all(model.energy(0.0, v1) <= model.energy(0.0, v0) + 0.5 * p**2 + 1e-14)


def test_lip_collision_states_match_an_ode_integration():
    """x⁻, ẋ⁻ of eq. 4.10 against an integration of ẍ = x from midstance for the step time."""
    from scipy.integrate import solve_ivp
    model = LIP2D()
    s, u = feasible_steps(model, 20, np.random.default_rng(6))
    c = model.collision_states(s[:, 0], u[:, 0], u[:, 1])
    for k in range(len(s)):
        sol = solve_ivp(lambda t, y: [y[1], y[0]], (0, u[k, 1]), [0.0, s[k, 0]], rtol=1e-12, atol=1e-12,
                        method="DOP853")
        np.testing.assert_allclose(sol.y[:, -1], [c["x_minus"][k], c["xdot_minus"][k]], atol=1e-9)


def test_ranger_nominal_gait_is_a_fixed_point():
    model = ranger_model()
    gait = ranger_nominal(model)
    assert gait.p == pytest.approx(0.046, abs=5e-4)  # thesis eq. 6.2c
    res = model.step([gait.v], [gait.x, gait.p])
    assert res.ok.all()
    assert res.next_state[0] == pytest.approx(gait.v, abs=1e-14)
    assert res.step_time >= model.params.t_min


def test_inverse_controls_reproduce_the_target():
    ip, lip = IP2D(), LIP2D()
    s, u = feasible_steps(ip, 100, np.random.default_rng(8))
    v1 = ip.step(s, u).next_state[:, 0]
    np.testing.assert_allclose(ip.pushoff_for(s[:, 0], u[:, 0], v1), u[:, 1], atol=1e-10)
    s, u = feasible_steps(lip, 100, np.random.default_rng(9))
    v1 = lip.step(s, u).next_state[:, 0]
    np.testing.assert_allclose(lip.step_time_for(s[:, 0], u[:, 0], v1), u[:, 1], atol=1e-9)


@pytest.mark.parametrize("bad", [dict(p_max=-1), dict(p_max=float("nan")), dict(t_min=-0.1),
                                 dict(t_min=float("inf")), dict(x_max=0), dict(x_max="a")])
def test_ip_params_validate(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=name):
        IP2DParams(**bad)


@pytest.mark.parametrize("bad", [dict(l_max=1.0), dict(l_max=0.5), dict(l_max=float("nan")), dict(t_min=-1)])
def test_lip_params_validate(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        LIP2DParams(**bad)


def test_make_model_rejects_unknown_names_and_foreign_limits():
    with pytest.raises(ValueError, match="model must be one of"):
        make_model("ip3dd")
    with pytest.raises(ValueError, match="l_max does not apply"):
        make_model("ip2d", l_max=1.5)
    assert make_model("ranger", p_max=None).params.p_max == 0.3


def test_models_pickle_and_compare_by_parameters():
    import pickle
    m = IP2D(p_max=0.3)
    _ = m.symbolic  # build the CasADi function, which must not travel
    m2 = pickle.loads(pickle.dumps(m))
    assert m2 == m and hash(m2) == hash(m)
    assert float(m2.symbolic([0.3], [0.5, 0.05])[0]) == pytest.approx(float(m.symbolic([0.3], [0.5, 0.05])[0]))


@settings(max_examples=200, deadline=None)
@given(v0=st.floats(0.05, 0.95), x=st.floats(0.05, 1.2), f1=st.floats(0, 1), f2=st.floats(0, 1))
def test_ip_map_is_increasing_in_pushoff(v0, x, f1, f2):
    """Two push-offs inside the viable interval at (v0, x): both steps succeed and the larger
    push-off gives the larger successor (the map 3.14 is increasing in p)."""
    from gaitsynth.synthesis.objectives import pushoff_interval
    model = IP2D()
    lo, hi = (float(a) for a in pushoff_interval(model, v0, x))
    assume(np.isfinite(lo) and hi - lo > 1e-6)
    p1, p2 = lo + min(f1, f2) * (hi - lo), lo + max(f1, f2) * (hi - lo)
    r = model.step([[v0], [v0]], [[x, p1], [x, p2]], tol=1e-9)
    assert r.ok.all()
    assert r.next_state[0, 0] <= r.next_state[1, 0] + 1e-15


@settings(max_examples=200, deadline=None)
@given(v0=st.floats(0.05, 1.5), x=st.floats(0.05, 1.3), t1=st.floats(0, 1.5), t2=st.floats(0, 1.5))
def test_lip_map_is_increasing_in_step_time(v0, x, t1, t2):
    """Eq. 4.11 where it is defined (v1² > 0 at both times): the later step gives the larger v1."""
    model = LIP2D()
    v1 = model.poincare_map([[v0], [v0]], [[x, min(t1, t2)], [x, max(t1, t2)]])[:, 0]
    sq = v0 ** 2 + 2 * v0 * x * np.sinh(np.array([min(t1, t2), max(t1, t2)])) - x ** 2
    assume(np.all(sq > 1e-9))
    assert np.all(np.isfinite(v1)) and v1[0] <= v1[1] + 1e-15
