"""The explicit 3D controller (issue #12 parts 4-5): its table, symmetry, goal gait, closed loop,
the shared evaluation protocol, the MPC's lookahead fallback and the command."""

import json

import numpy as np
import pytest
from gaitsynth.regions.status import SolverStatus
from gaitsynth.studies.cli import main
from gaitsynth.synthesis.mpc import _padded

import gaitsynth as gs

MODEL = gs.IP3D()
GOAL = gs.mpc.Goal("upright", 0.3)
INTERPRETED = gs.mpc.MPCSettings(compiled=False, fallback="chain")   # no C build; the NLP fallbacks tested here
SMALL = gs.mpc.ExplicitSettings(leans=7, speeds=9, lean_range=(-0.3, 0.3), speed_range=(0.15, 0.6))


@pytest.fixture(scope="module")
def ctl():
    return gs.mpc.explicit_controller(MODEL, GOAL, SMALL)


def test_the_goal_speed_is_a_node_and_the_goal_gait_is_a_fixed_point(ctl):
    assert np.min(np.abs(ctl.speeds - GOAL.speed)) < 1e-12 and np.min(np.abs(ctl.gammas)) < 1e-12
    assert np.allclose(np.diff(ctl.speeds), np.diff(ctl.speeds)[0])
    u = ctl.control(0.0, GOAL.speed)
    step = MODEL.step([0.0, GOAL.speed], u)
    assert step.failure == 0
    # to the accuracy of the plans' RK4 model (16 substeps per stance; the step here is the ODE's)
    assert step.next_state[0] == pytest.approx(0.0, abs=1e-6) and step.next_state[1] == pytest.approx(0.3, abs=1e-4)


def test_the_mirrored_rows_walk_as_mirror_images_on_the_ode_model(ctl):
    """The rows γ < 0 are copied from γ > 0 (x, p even, z odd): checked against the ODE model, not
    the table: the copied first step from (-γ, v) fails where the solved one from (γ, v) fails and
    otherwise lands on the mirror image of its successor."""
    checked = 0
    for i in np.flatnonzero(ctl.gammas > 1e-12):
        (k,) = np.flatnonzero(np.abs(ctl.gammas + ctl.gammas[i]) < 1e-12)
        for j in range(len(ctl.speeds)):
            if ctl.mode[i, j] == 0:
                continue
            v = float(ctl.speeds[j])
            plus = MODEL.step([float(ctl.gammas[i]), v], ctl.table[i, j])
            minus = MODEL.step([float(ctl.gammas[k]), v], ctl.table[k, j])
            assert minus.failure == plus.failure, (i, j)
            if plus.failure == 0:
                assert minus.next_state[0] == pytest.approx(-plus.next_state[0], abs=1e-9)
                assert minus.next_state[1] == pytest.approx(plus.next_state[1], abs=1e-9)
                checked += 1
    assert checked >= 5


def test_the_table_is_inside_the_control_box(ctl):
    g = np.linspace(-0.3, 0.3, 13)
    v = np.linspace(0.15, 0.6, 11)
    G, V = np.meshgrid(g, v, indexing="ij")
    U = ctl.evaluate(G, V)
    assert (U >= ctl.lower - 1e-12).all() and (U <= ctl.upper + 1e-12).all()
    # the scalar path of the closed loop and the vectorised one agree
    assert np.allclose(ctl.control(0.13, 0.41), ctl.evaluate(0.13, 0.41))
    assert ctl.mode.shape == (7, 9) and set(np.unique(ctl.mode)) <= {0, 1, 2}


def test_nodes_hold_replayable_first_steps(ctl):
    """At a node in C_2 the tabulated first step is feasible on the ODE model and its successor
    reaches the goal in one more step (by a fresh 1-step NLP, replayed)."""
    from gaitsynth.regions.plane.multistep import MultiStepNLP, replay
    one = MultiStepNLP(MODEL, 1, "upright")
    checked = 0
    for i, j in [(4, 3), (5, 5), (6, 2)]:
        if ctl.mode[i, j] != 1:
            continue
        state = (float(ctl.gammas[i]), float(ctl.speeds[j]))
        step = MODEL.step(list(state), ctl.table[i, j])
        assert step.failure == 0
        nxt = (float(step.next_state[0]), float(step.next_state[1]))
        plan = one.solve(nxt, GOAL)
        assert plan.success
        _, fail, res = replay(MODEL, nxt, plan.controls, GOAL)
        assert fail == 0 and res < 1e-5
        checked += 1
    assert checked >= 2


def test_closed_loop_and_the_shared_protocol(ctl, tmp_path):
    proto = gs.mpc.EvaluationSettings(grid=2, trials=2, steps=20, compare=False)
    ev = gs.mpc.evaluate_controller(MODEL, ctl, GOAL, proto)
    doc = ev.document()
    assert doc["controller"] == "explicit" and doc["horizon"] == 0
    assert doc["eval_ms_median"] == ev.solve_ms_median and doc["solves"] > 0
    assert ev.recovered().shape == (6,) and ev.success_rate > 0.5
    # the same runs for every controller: the noisy trials start from the same states
    again = gs.mpc.evaluate_controller(MODEL, ctl, GOAL, proto)
    assert [r.states[0].tolist() for r in again.runs] == [r.states[0].tolist() for r in ev.runs]
    path = tmp_path / "ctl"
    ctl.save(path)
    back = gs.load(path)
    assert np.array_equal(back.table, ctl.table) and back.goal == ctl.goal
    assert np.allclose(back.control(0.1, 0.33), ctl.control(0.1, 0.33))


def test_bad_arguments_are_refused():
    with pytest.raises(gs.GaitsynthError, match="3D IP"):
        gs.mpc.explicit_controller(gs.IP2D(), GOAL, SMALL)
    for bad in ({"leans": 2}, {"speeds": 10**6}, {"horizon": 0}, {"margin": -0.1}, {"lean_range": (0.3, -0.3)},
                {"speed_range": (0.5, 1.5)}, {"headings": 4}, {"headings": 1}, {"heading_range": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            gs.mpc.ExplicitSettings(**bad)


def test_more_lookahead_falls_back_to_shorter_horizons(monkeypatch):
    """Where the H-step NLP does not converge, the MPC tries H-1, ..., 1 before least squares: a
    state the 2-step MPC solves is never lost by the 3-step one for a solver failure."""
    mpc = gs.mpc.MPC(MODEL, 3, GOAL, INTERPRETED)
    real = mpc.hard.solve

    def failing(state, goal, guess=None):
        plan = real(state, goal, guess)
        import dataclasses
        return dataclasses.replace(plan, success=False, status=SolverStatus.MAX_ITERATIONS)

    monkeypatch.setattr(mpc.hard, "solve", failing)
    u = mpc.control(0.1, 0.4)
    assert mpc.log[-1]["mode"] == "terminal equality in 2 steps"
    step = MODEL.step([0.1, 0.4], u)
    assert step.failure == 0
    plan = gs.mpc.MPC(MODEL, 2, GOAL, INTERPRETED).hard.solve((0.1, 0.4), GOAL)
    assert plan.success
    # the warm start of a shorter plan is padded back to the horizon (the last step repeated)
    padded = _padded(mpc.warm, 3)
    assert padded.controls.shape == (3, 3) and np.array_equal(padded.controls[2], padded.controls[1])



def test_the_fallback_horizons_are_built_with_the_mpc_not_inside_a_control_call(monkeypatch):
    """A build on first use landed in one step's solve time (seconds): every shorter horizon's
    terminal-equality and least-squares NLP exists once the MPC does."""
    import dataclasses
    mpc = gs.mpc.MPC(MODEL, 2, GOAL, INTERPRETED)
    assert sorted(mpc._shorter) == [(1, False), (1, True)]
    builds = []
    real_nlp = gs.mpc.MPCSettings.nlp
    monkeypatch.setattr(gs.mpc.MPCSettings, "nlp", lambda self, *a, **k: builds.append(a) or real_nlp(self, *a, **k))
    real = mpc.hard.solve
    monkeypatch.setattr(mpc.hard, "solve", lambda state, goal, guess=None: dataclasses.replace(
        real(state, goal, guess), success=False, status=SolverStatus.MAX_ITERATIONS))
    mpc.control(0.1, 0.4)
    assert mpc.log[-1]["mode"] == "terminal equality in 1 step" and builds == []


def test_a_least_squares_step_the_model_refuses_falls_back_to_shorter_horizons(monkeypatch):
    """No equality plan converges and the numeric model fails the 2-step least-squares answer's
    first step: the MPC takes the 1-step least squares instead (the step the 1-step MPC takes)."""
    import dataclasses
    mpc = gs.mpc.MPC(MODEL, 2, GOAL, INTERPRETED)
    for nlp in (mpc.hard, mpc._horizon_nlp(1)):
        real = nlp.solve
        monkeypatch.setattr(nlp, "solve", lambda state, goal, guess=None, real=real: dataclasses.replace(
            real(state, goal, guess), success=False, status=SolverStatus.MAX_ITERATIONS))
    checks = []
    real_check = mpc._first_step_fails

    def refuse_two_steps(gamma, v, plan):
        checks.append(len(plan.controls))
        return len(plan.controls) == 2 or real_check(gamma, v, plan)

    monkeypatch.setattr(mpc, "_first_step_fails", refuse_two_steps)
    u = mpc.control(0.1, 0.4)
    assert checks == [2, 1] and mpc.log[-1]["mode"] == "least squares in 1 step"
    one = gs.mpc.MPC(MODEL, 1, GOAL, INTERPRETED)._horizon_nlp(1, soft=True).solve((0.1, 0.4), GOAL)
    np.testing.assert_allclose(u, one.controls[0], atol=1e-9)


def test_the_mpc_command_with_the_explicit_controller(capsys):
    argv = ["mpc", "--controller", "explicit", "--grid", "2", "--trials", "1", "--steps", "8", "--no-compare",
            "--json", "-"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["controller"] == "explicit" and "eval_ms_p99" in doc and doc["goal"]["kind"] == "upright"
    assert "fallback_calls" not in doc and "nlp_solve_ms_p99" not in doc   # an explicit controller solves no NLP
    assert doc["explicit"]["kind"] == "explicit" and len(doc["explicit"]["gammas"]) == 21


@pytest.mark.parametrize("argv,needle", [
    (["mpc", "--controller", "explicit", "--heading-nodes", "4"], "--heading-nodes"),
    (["mpc", "--controller", "explicit", "--table-nodes", "2"], "--table-nodes"),
    (["mpc", "--horizon", "2", "--table-nodes", "9"], "apply to --controller explicit"),
    (["mpc", "--controller", "explicit", "--horizon", "2"], "--horizon applies to --controller mpc"),
    (["mpc", "--controller", "explicit", "--compiled"], "--compiled applies to --controller mpc"),
    (["mpc"], "--horizon is required"),
])
def test_bad_mpc_flags_exit_2_with_one_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_a_lean_row_without_a_mirror_partner_is_solved_not_borrowed():
    """Leans -0.4, -0.2, 0, 0.2: only -0.2 is the image of a node (0.2); -0.4 has no partner and is
    solved (it used to take the nearest row to +0.4, the controls of 0.2)."""
    s = gs.mpc.ExplicitSettings(leans=4, speeds=3, lean_range=(-0.4, 0.2), speed_range=(0.2, 0.4))
    lop = gs.mpc.explicit_controller(MODEL, GOAL, s)
    assert np.allclose(lop.gammas, [-0.4, -0.2, 0.0, 0.2])
    np.testing.assert_array_equal(lop.table[1], lop.table[3] * [1, -1, 1])
    assert (lop.mode[0] > 0).any() and not np.allclose(lop.table[0], lop.table[3] * [1, -1, 1])
