"""The MPC's explicit-controller fallback and its per-call deadline (issue #43, item 2): the
explicit action is taken only where the table covers the state and the numeric model takes the
step; elsewhere the NLP chain runs; a deadline returns an action and says it cut the call."""

import dataclasses
import json
import pickle

import numpy as np
import pytest
from gaitsynth.models.ip3d import IP3D
from gaitsynth.regions.plane.multistep import Goal
from gaitsynth.regions.status import SolverStatus
from gaitsynth.studies.cli import main
from gaitsynth.synthesis.explicit import ExplicitSettings, explicit_controller
from gaitsynth.synthesis.mpc import MPC, MPCSettings, explicit_goal

from gaitsynth.errors import GaitsynthError

MODEL = IP3D()
GOAL = Goal("upright", 0.3)
SMALL = ExplicitSettings(leans=5, speeds=5, lean_range=(-0.3, 0.3), speed_range=(0.15, 0.6))
EXPLICIT = MPCSettings(compiled=False, fallback="explicit")
CHAIN = MPCSettings(compiled=False, fallback="chain")


@pytest.fixture(scope="module")
def table():
    return explicit_controller(MODEL, GOAL, SMALL)


def _failing(monkeypatch, *nlps):
    """Make the NLPs report a failure (the solve still runs: its plan is what IPOPT stopped on)."""
    for nlp in nlps:
        real = nlp.solve
        monkeypatch.setattr(nlp, "solve", lambda state, goal, guess=None, real=real: dataclasses.replace(
            real(state, goal, guess), success=False, status=SolverStatus.MAX_ITERATIONS))


def test_a_failed_equality_takes_the_explicit_action_the_model_steps(monkeypatch, table):
    mpc = MPC(MODEL, 2, GOAL, EXPLICIT, explicit=table)
    _failing(monkeypatch, mpc.hard)
    state = (0.1, 0.4)
    assert table.covers(*state)
    checked = []
    real = mpc._step_fails
    monkeypatch.setattr(mpc, "_step_fails", lambda g, v, u: checked.append(np.array(u)) or real(g, v, u))
    u = mpc.control(*state)
    entry = mpc.log[-1]
    assert entry["mode"] == "explicit" and entry["nlp_solves"] == 1 and entry["deadline"] is False
    np.testing.assert_allclose(u, table.evaluate(*state).ravel(), atol=0)
    # the action was checked on the numeric model's step before it was taken, and it steps
    assert len(checked) == 1 and np.array_equal(checked[0], u)
    assert MODEL.step(list(state), u, tol=1e-9).failure == 0
    assert mpc.warm is None   # no plan to shift: the next call starts cold


def test_an_explicit_action_the_model_refuses_goes_to_the_chain(monkeypatch, table):
    """A table whose every node is a zero step (the model falls: failure 6) covers the state but
    its action is refused by the step check: the chain answers, with a step the model takes."""
    bad = dataclasses.replace(table, table=np.zeros_like(table.table))
    assert MODEL.step([0.1, 0.4], bad.evaluate(0.1, 0.4).ravel(), tol=1e-9).failure != 0
    mpc = MPC(MODEL, 2, GOAL, EXPLICIT, explicit=bad)
    _failing(monkeypatch, mpc.hard)
    u = mpc.control(0.1, 0.4)
    assert mpc.log[-1]["mode"] == "terminal equality in 1 step" and mpc.log[-1]["nlp_solves"] == 2
    assert MODEL.step([0.1, 0.4], u, tol=1e-9).failure == 0


def test_an_uncovered_state_goes_to_the_chain(monkeypatch, table):
    state = (0.4, 0.4)   # beyond the table's leans (-0.3..0.3)
    assert not table.covers(*state)
    mpc = MPC(MODEL, 2, GOAL, EXPLICIT, explicit=table)
    _failing(monkeypatch, mpc.hard)
    taken = []
    monkeypatch.setattr(mpc, "_explicit_action", lambda g, v, real=mpc._explicit_action: taken.append(
        real(g, v)) or taken[-1])
    mpc.control(*state)
    assert taken == [None] and mpc.log[-1]["mode"] != "explicit" and mpc.log[-1]["nlp_solves"] >= 2
    # a cell with a node not solved by the terminal equality is not covered either
    marked = dataclasses.replace(table, mode=table.mode.copy())
    marked.mode[2, 2] = 2
    assert table.covers(0.05, 0.4) and not marked.covers(0.05, 0.4)
    assert not table.covers(float("nan"), 0.4) and not table.covers(0.0, 0.7)


def test_the_chain_fallback_never_consults_a_table(monkeypatch):
    mpc = MPC(MODEL, 2, GOAL, CHAIN)
    assert mpc.explicit is None
    _failing(monkeypatch, mpc.hard)
    mpc.control(0.1, 0.4)
    assert mpc.log[-1]["mode"] == "terminal equality in 1 step"


def test_the_deadline_returns_an_action_and_flags_the_call(monkeypatch):
    # no deadline: the failed equality goes on to the shorter horizon
    free = MPC(MODEL, 2, GOAL, CHAIN)
    _failing(monkeypatch, free.hard, free._horizon_nlp(1))
    free.control(0.1, 0.4)
    assert free.log[-1]["nlp_solves"] > 1 and free.log[-1]["deadline"] is False
    # a budget shorter than one solve: the first NLP runs, nothing after it
    mpc = MPC(MODEL, 2, GOAL, dataclasses.replace(CHAIN, deadline_ms=1e-3))
    _failing(monkeypatch, mpc.hard, mpc._horizon_nlp(1))
    u = mpc.control(0.1, 0.4)
    entry = mpc.log[-1]
    assert entry["deadline"] is True and entry["nlp_solves"] == 1 and str(entry["mode"]).startswith("deadline")
    assert u.shape == (3,) and np.all(np.isfinite(u))
    assert np.all(u >= mpc.hard.lbx[:3]) and np.all(u <= mpc.hard.ubx[:3])
    # the best so far is the one plan it has (its first step, clipped to the box)
    np.testing.assert_allclose(u, mpc._first(mpc.warm), atol=0)


def test_a_call_that_converges_is_not_flagged_by_a_deadline():
    mpc = MPC(MODEL, 2, GOAL, dataclasses.replace(CHAIN, deadline_ms=1e-3))
    mpc.control(0.1, 0.4)
    assert mpc.log[-1]["mode"] == "terminal equality" and mpc.log[-1]["deadline"] is False


@pytest.mark.parametrize("bad,needle", [
    ({"fallback": "table"}, "fallback"), ({"fallback": None}, "fallback"), ({"fallback": ["chain"]}, "fallback"),
    ({"deadline_ms": 0}, "deadline_ms"), ({"deadline_ms": -5.0}, "deadline_ms"),
    ({"deadline_ms": float("nan")}, "deadline_ms"), ({"deadline_ms": float("inf")}, "deadline_ms"),
    ({"deadline_ms": True}, "deadline_ms"), ({"deadline_ms": "50"}, "deadline_ms"),
])
def test_bad_settings_raise_naming_the_parameter(bad, needle):
    with pytest.raises(ValueError, match=needle) as err:
        MPCSettings(**bad)
    assert isinstance(err.value, GaitsynthError)


def test_an_explicit_controller_of_another_goal_is_refused(table):
    with pytest.raises(GaitsynthError, match="explicit"):
        MPC(MODEL, 2, Goal("upright", 0.5), EXPLICIT, explicit=table)
    with pytest.raises(GaitsynthError, match="explicit"):
        MPC(MODEL, 2, GOAL, EXPLICIT, explicit="table")
    # a heading goal falls back on the table of its heading-free part
    assert explicit_goal(Goal("heading", 0.3, 0.4)) == GOAL and explicit_goal(Goal("still")) == Goal("still")
    MPC(MODEL, 1, Goal("heading", 0.3, 0.4), EXPLICIT, explicit=table)


def test_a_pickled_mpc_carries_its_table(table):
    mpc = MPC(MODEL, 1, GOAL, EXPLICIT, explicit=table)
    back = pickle.loads(pickle.dumps(mpc))
    assert back.settings == mpc.settings and np.array_equal(back.explicit.table, table.table)


def test_the_command_takes_the_fallback_and_the_deadline(capsys):
    argv = ["mpc", "--horizon", "1", "--initial", "0.1,0.45", "--steps", "3", "--no-compiled", "--fallback", "chain",
            "--deadline-ms", "1000", "--json", "-"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["success"] in (True, False) and len(doc["solve_ms"]) == 3


@pytest.mark.parametrize("argv,needle", [
    (["mpc", "--horizon", "2", "--fallback", "table"], "--fallback"),
    (["mpc", "--horizon", "2", "--deadline-ms", "0"], "--deadline-ms must be > 0"),
    (["mpc", "--horizon", "2", "--deadline-ms", "inf"], "--deadline-ms must be a finite number"),
    (["mpc", "--controller", "explicit", "--fallback", "chain"], "--fallback applies to --controller mpc"),
    (["mpc", "--controller", "explicit", "--deadline-ms", "20"], "--deadline-ms applies to --controller mpc"),
])
def test_bad_fallback_flags_exit_2_with_one_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_auto_falls_back_on_the_table_from_two_steps_on(table):
    auto = MPCSettings(compiled=False)
    assert auto.fallback == "auto"
    assert [auto.fallback_for(h) for h in (1, 2, 3)] == ["chain", "explicit", "explicit"]
    assert MPC(MODEL, 1, GOAL, auto).explicit is None
    two = MPC(MODEL, 2, GOAL, auto, explicit=table)
    assert two.fallback == "explicit" and two.explicit is table
    # a fallback named is the one used at every horizon
    assert CHAIN.fallback_for(3) == "chain" and EXPLICIT.fallback_for(1) == "explicit"


def _plan(residual, success=False, x=0.3):
    from gaitsynth.regions.plane.multistep import Plan
    return Plan(np.array([[x, 0.1, 0.05]]), np.array([[0.5, 0.0]]), success,
                SolverStatus.SOLVED if success else SolverStatus.MAX_ITERATIONS, residual, 0.01, 10)


def test_the_best_plan_so_far():
    from gaitsynth.synthesis.mpc import _best
    a, b, c = _plan(0.3, x=0.1), _plan(0.01, x=0.2), _plan(float("nan"), x=0.3)
    # no plan reaches the goal: the smallest residual whose first step the model takes
    def best(plans, takes):
        plan, mode = _best(plans, takes)
        return next(i for i, p in enumerate(plans) if p is plan), mode

    assert best([a, b, c], lambda p: True) == (1, "least squares")
    assert best([a, b, c], lambda p: p is not b) == (0, "least squares")
    # none is taken: the smallest residual all the same (NaN last)
    assert best([c, a, b], lambda p: False) == (2, "least squares")
    ok = _plan(0.0, success=True, x=0.4)
    assert best([a, ok, b], lambda p: False) == (1, "terminal equality")


def test_the_evaluation_command_reports_the_fallback(capsys):
    argv = ["mpc", "--horizon", "1", "--grid", "1", "--trials", "1", "--steps", "3", "--no-compiled", "--no-compare",
            "--fallback", "chain", "--deadline-ms", "0.001", "--json", "-"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["fallback"] == "chain" and doc["deadline_ms"] == 0.001 and doc["explicit_calls"] == 0
    assert 0 <= doc["deadline_calls"] <= doc["solves"]


def test_an_evaluation_split_across_processes_is_the_serial_one(table):
    """The MPC pickles with its table (no synthesis in the workers): the runs with the explicit
    fallback are the same whichever process runs them."""
    from concurrent.futures import ProcessPoolExecutor

    from gaitsynth.synthesis.mpc import EvaluationSettings, evaluate_controller
    proto = EvaluationSettings(grid=2, trials=2, steps=4, compare=False)

    def evaluation(executor=None):
        mpc = MPC(MODEL, 2, GOAL, EXPLICIT, explicit=table)
        return evaluate_controller(MODEL, mpc, GOAL, proto, horizon=2, executor=executor), mpc

    serial, a = evaluation()
    with ProcessPoolExecutor(2) as ex:
        split, b = evaluation(ex)
    for r, s in zip(serial.runs, split.runs, strict=True):
        np.testing.assert_array_equal(r.controls, s.controls)
    assert [e["mode"] for e in a.log] == [e["mode"] for e in b.log]
