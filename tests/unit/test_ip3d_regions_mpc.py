"""3D IP: n-step reachability NLP, (γ, v) regions by two methods, the MPC and the commands."""

import json

import numpy as np
import pytest
from gaitsynth.models import IP3D
from gaitsynth.regions.plane.counting import family_dimensions
from gaitsynth.regions.plane.grid import agreement, controllable_plane, membership
from gaitsynth.regions.plane.multistep import Goal, MultiStepNLP, replay
from gaitsynth.regions.status import SolverStatus
from gaitsynth.studies.cli import main
from gaitsynth.synthesis.mpc import MPC, MPCSettings, run_closed_loop, within_target, wrap

import gaitsynth as gs

MODEL = IP3D()
INTERPRETED = MPCSettings(compiled=False)   # no C build in the unit tests


@pytest.mark.parametrize("goal", [Goal("upright", 0.3), Goal("still"), Goal("heading", 0.3, 0.4)])
def test_plans_replay_to_the_goal_on_the_ode_model(goal):
    n = 2 if goal.kind == "heading" else 1
    plan = MultiStepNLP(MODEL, n, goal.kind).solve((0.1, 0.4), goal)
    assert plan.success
    states, fail, res = replay(MODEL, (0.1, 0.4), plan.controls, goal)
    assert fail == 0 and res < 1e-5
    if goal.kind != "still":   # the last midstance is upright at the goal speed
        assert states[-1][0] == pytest.approx(0.0, abs=1e-3)
        assert states[-1][1] == pytest.approx(goal.speed, abs=1e-4)
    if goal.kind == "heading":
        assert states[-1][2] == pytest.approx(goal.heading, abs=1e-4)


def test_goal_and_solver_arguments_are_validated():
    with pytest.raises(ValueError, match="goal kind"):
        Goal("run")
    with pytest.raises(ValueError, match="goal speed"):
        Goal("upright", 1.5)
    with pytest.raises(ValueError, match="horizon"):
        MultiStepNLP(MODEL, 0)
    with pytest.raises(ValueError, match="extremise"):
        MultiStepNLP(MODEL, 1, extremise="up")
    with pytest.raises(ValueError, match="n_max"):
        membership(MODEL, Goal(), 0, [0.1], [0.3])


def test_the_two_boundary_problems_share_one_solver():
    """max and min v0 differ only in the objective's sign, a parameter of the one NLP: the flipped
    problem reuses the solver and finds the other end of the slice's C_1."""
    upper = MultiStepNLP(MODEL, 1, "upright", extremise="max")
    lower = upper.flipped()
    assert lower.solver is upper.solver and (lower.extremise, upper.extremise) == ("min", "max")
    assert lower.flipped().extremise == "max"
    goal, seed = Goal("upright", 0.3), MultiStepNLP(MODEL, 1, "upright").solve((0.1, 0.5), Goal("upright", 0.3))
    hi, lo = upper.solve((0.1, 0.5), goal, seed), lower.solve((0.1, 0.5), goal, seed)
    assert hi.success and lo.success and lo.v0 < 0.5 < hi.v0
    with pytest.raises(ValueError, match="boundary problems"):
        MultiStepNLP(MODEL, 1).flipped()


def test_near_planar_slice_matches_the_planar_ip_regions():
    """On lean slices next to γ0 = 0 the upright goal's C_1 and C_2 end where the planar IP's do
    (0.8204 and 0.9504 for the target 0.3, thesis Fig. 3.4)."""
    reg = controllable_plane(MODEL, Goal("upright", 0.3), 2, [-0.02, 0.02])
    assert reg.hi[0] == pytest.approx([0.8204, 0.8204], abs=2e-3)
    assert reg.hi[1] == pytest.approx([0.9504, 0.9504], abs=3e-3)
    np.testing.assert_allclose(reg.lo[0], 0.0, atol=1e-6)


def test_one_end_of_the_boundary_problems_is_the_same_end_of_both():
    """``ends=("max",)`` solves the upper bounds only: the same hi as both ends (the lower
    pass's seeds are shared, not repeated), lo left NaN; a bad ``ends`` names the parameter."""
    gammas = [-0.3, 0.3]
    both = controllable_plane(MODEL, Goal("still"), 1, gammas)
    upper = controllable_plane(MODEL, Goal("still"), 1, gammas, ends=("max",))
    np.testing.assert_array_equal(upper.hi, both.hi)
    assert np.isnan(upper.lo).all() and np.isfinite(both.lo).all()
    assert [len(s) for s in upper.statuses[0]] == [1, 1] and [len(s) for s in both.statuses[0]] == [2, 2]
    for bad in ("max", (), ("max", "max"), ("upper",), None, 5, [["max"]]):
        with pytest.raises(ValueError, match="ends must be"):
            controllable_plane(MODEL, Goal("still"), 1, gammas, ends=bad)
    import gaitsynth as gs
    facade = gs.plane_regions(MODEL, Goal("still"), n_max=1, gammas=gammas, method="boundary", ends=("max",))
    np.testing.assert_array_equal(facade.hi, both.hi)
    with pytest.raises(ValueError, match="ends is for method='boundary'"):
        gs.plane_regions(MODEL, Goal("still"), n_max=1, gammas=gammas, speeds=[0.5], ends=("max",))
    with pytest.raises(ValueError, match="ends must be"):
        gs.plane_regions(MODEL, Goal("still"), n_max=1, gammas=gammas, speeds=[0.5], ends=None)


def test_a_cold_restart_state_is_solved_once():
    """The boundary problems' seed plans are cached per (γ0, speed): the second request for the
    same state returns the first plan without solving again."""
    from gaitsynth.regions.plane.grid import _seed

    class Counting:
        def __init__(self):
            self.nlp, self.calls = MultiStepNLP(MODEL, 1, "still", max_iter=80), 0

        def solve(self, state, goal, guess=None):
            self.calls += 1
            return self.nlp.solve(state, goal, guess)

    seed, seeds = Counting(), {}
    first = _seed(seed, Goal("still"), 0.3, 0.45, seeds)
    calls = seed.calls
    assert first.success and calls >= 1
    assert _seed(seed, Goal("still"), 0.3, 0.45, seeds) is first and seed.calls == calls
    _seed(seed, Goal("still"), -0.3, 0.45, seeds)
    assert seed.calls > calls


def test_grid_and_boundary_methods_agree():
    goal = Goal("still")
    gammas = np.array([-0.3, 0.3])
    reg = controllable_plane(MODEL, goal, 1, gammas)
    grid = membership(MODEL, goal, 1, gammas, np.array([0.2, 0.5, 0.95]))
    check = agreement(reg, grid, 1)
    assert check["disagree"] == 0 and check["agree"] >= 4
    assert grid.steps[:, 2].tolist() == [0, 0] and grid.area(1) > 0


def test_counting_rule_matches_the_jacobian_ranks():
    rows = family_dimensions(MODEL)
    assert [r.jacobian_rank for r in rows] == [2, 3, 3, 5]
    for r in rows:
        assert r.rule_family_dimension == r.family_dimension and r.agrees


def test_two_step_mpc_recovers_on_the_numeric_model():
    goal = Goal("heading", 0.3, 0.0)
    mpc = MPC(MODEL, 2, goal, INTERPRETED)
    run = run_closed_loop(MODEL, mpc.control, (0.2, 0.5, 0.3), goal, steps=8, solve_log=mpc.log)
    assert run.success and run.recovered_at is not None and run.recovered_at <= 4
    assert run.footsteps.shape == (9, 2) and len(run.solve_s) == 8
    assert within_target(goal, *run.states[-1])
    assert wrap(3 * np.pi) == pytest.approx(np.pi)


def test_step_command_for_ip3d(tmp_path, capsys):
    csv = tmp_path / "s.csv"
    csv.write_text("v0,gamma0,x,z,p\n0.4,0.1,0.5,0.2,0.1\n0.4,0.0,0.5,0.0,-1\n")
    assert main(["step", "--model", "ip3d", "--input", str(csv), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    a, b = doc["steps"]
    ref = MODEL.step([0.1, 0.4], [0.5, 0.2, 0.1])                 # the library, (gamma0, v0) order
    assert a["v1"] == pytest.approx(float(ref.next_state[1]), abs=1e-12) and a["failure"] is None
    assert a["gamma1"] == pytest.approx(float(ref.next_state[0]), abs=1e-12)
    assert {"gamma1", "phi1", "step_time", "duration"} <= set(a)
    assert b["v1"] is None and "push-off" in b["failure"]


@pytest.mark.parametrize("argv, needle", [
    (["mpc", "--horizon", "0"], "--horizon must be in 1..10"),
    (["mpc", "--horizon", "2", "--trials", "0"], "--trials must be in 1..100000"),
    (["mpc", "--horizon", "2", "--initial", "0.2,1.5"], "outside V_0"),
    (["mpc", "--horizon", "2", "--model", "ip2d"], "--model must be ip3d"),
    (["step", "--model", "ip3d", "--v0", "0.3", "--x", "0.5", "--z", "0", "--p", "0", "--l-max", "2"],
     "--l-max does not apply"),
    (["regions", "--model", "ip3d", "--target", "0.1:0.2"], "one speed"),
])
def test_bad_ip3d_input_exits_2_with_one_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_mpc_command_single_run(capsys):
    assert main(["mpc", "--horizon", "2", "--initial", "0.1,0.45", "--steps", "6", "--no-compiled", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["success"] and len(doc["footsteps"]) == 7


def test_regions_command_for_ip3d(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["regions", "--model", "ip3d", "--goal", "still", "--resolution", "3",
                 "--n-max", "1", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["goal"]["kind"] == "still" and len(doc["steps_needed"]) == 3
    assert doc["area"]["1"] > 0 and "controllable" in doc


def test_membership_through_a_process_pool_matches_serial():
    import concurrent.futures as cf
    goal = Goal("still")
    args = (MODEL, goal, 1, np.array([-0.3, 0.3]), np.array([0.3, 0.95]))
    from gaitsynth import work
    before = work.counts()
    serial = membership(*args, mirror=False)          # two rows, two jobs (not one and its image)
    middle = work.counts()
    with cf.ProcessPoolExecutor(2) as pool:
        pooled = membership(*args, executor=pool, mirror=False)
    after = work.counts()
    assert np.array_equal(serial.steps, pooled.steps)
    # the workers' NLP solves are counted here, as the serial ones are (their replayed steps too;
    # fewer of them: forked workers inherit the guess rollouts the serial run cached)
    assert after["nlp_solves"] - middle["nlp_solves"] == middle["nlp_solves"] - before["nlp_solves"] > 0
    assert after["simulations"] > middle["simulations"]


def test_started_work_is_the_work_run_at_once():
    """start_membership / start_evaluation through a pool give what membership /
    evaluate_controller give serially."""
    import concurrent.futures as cf

    from gaitsynth.regions.plane.grid import start_membership
    from gaitsynth.synthesis.mpc import EvaluationSettings, evaluate_controller, start_evaluation
    goal = Goal("upright", 0.3)
    args = (MODEL, goal, 1, np.array([-0.2, 0.2]), np.array([0.3, 0.5]))
    protocol = EvaluationSettings(grid=2, trials=1, steps=3)   # C_4 on the runs' grid too
    serial = membership(*args)
    ctl = MPC(MODEL, 1, goal, MPCSettings(compiled=False))
    run = evaluate_controller(MODEL, ctl, goal, protocol, horizon=1)
    with cf.ProcessPoolExecutor(2) as pool:
        grid = start_membership(*args, executor=pool)
        later = start_evaluation(MODEL, MPC(MODEL, 1, goal, MPCSettings(compiled=False)), goal, protocol,
                                 horizon=1, executor=pool)
        pooled, ev = grid.result(), later.result()
    assert np.array_equal(serial.steps, pooled.steps)
    assert np.array_equal(run.recovered(), ev.recovered()) and run.solves == ev.solves == 15
    for a, b in zip(run.runs, ev.runs):
        np.testing.assert_allclose(a.states, b.states, atol=1e-12)
    # every call solved at least one NLP; the calls beyond one are counted, the same either way
    assert run.fallback_calls == ev.fallback_calls is not None and 0 <= ev.fallback_calls <= ev.solves
    assert run.one_solve_ms_p99 is not None and run.one_solve_ms_p99 <= run.solve_ms.max()
    # each call's NLP solve times: as many as it solved, together within the call's time
    assert len(ctl.log) == run.solves
    for e in ctl.log:
        assert len(e["nlp_solve_s"]) == e["nlp_solves"] >= 1 and sum(e["nlp_solve_s"]) <= e["solve_s"]
    each = np.array([t for e in ctl.log for t in e["nlp_solve_s"]]) * 1e3
    assert run.nlp_solve_ms_median == pytest.approx(np.median(each), rel=1e-12)
    assert run.nlp_solve_ms_p99 == pytest.approx(np.percentile(each, 99), rel=1e-12) and ev.nlp_solve_ms_p99 is not None
    assert {"nlp_solve_ms_median", "nlp_solve_ms_p99"} <= set(ev.document())
    c4 = membership(MODEL, goal, 4, run.leans, run.speeds).mask(4)
    assert run.controllable_area == ev.controllable_area == pytest.approx(c4.sum() * 0.45 * 0.35, abs=1e-15)
    assert run.recovered_outside_controllable == ev.recovered_outside_controllable == \
        int(np.sum(run.success_map & ~c4))


def test_a_grid_takes_in_the_plans_of_a_tighter_one():
    """PlaneGrid.united: per state the fewest steps of either (outside V_0 stays outside), the
    count of states it changed, and grids of another goal, other states or a longer horizon refused."""
    from gaitsynth.regions.plane.grid import PlaneGrid

    from gaitsynth.errors import GaitsynthError
    goal, g, v = Goal("upright", 0.3), np.array([-0.1, 0.1]), np.array([0.2, 0.4, 0.6])
    free = PlaneGrid(goal, 4, g, v, np.array([[0, 2, -1], [3, 0, 1]]), 1)
    tight = PlaneGrid(goal, 3, g, v, np.array([[1, 3, -1], [2, 0, 1]]), 0)
    both, changed = free.united(tight)
    assert both.steps.tolist() == [[1, 2, -1], [2, 0, 1]] and changed == 2
    assert both.area(4) >= max(free.area(4), tight.area(3)) and both.n_max == 4
    for bad in (PlaneGrid(Goal("still"), 3, g, v, tight.steps, 0), PlaneGrid(goal, 5, g, v, tight.steps, 0),
                PlaneGrid(goal, 3, g + 0.01, v, tight.steps, 0)):
        with pytest.raises(GaitsynthError, match="same goal on the same states"):
            free.united(bad)


def test_goals_depend_only_on_the_relative_heading():
    goal = Goal("heading", 0.3, 0.0)
    a = MPC(MODEL, 2, goal, INTERPRETED).control(0.1, 0.45, 0.0)
    b = MPC(MODEL, 2, Goal("heading", 0.3, 0.7), INTERPRETED).control(0.1, 0.45, 0.7)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_step_time_bounds_are_parameters_that_switch_off():
    import math

    from gaitsynth.regions.plane.multistep import StepTimeBounds
    for bad in ({"min_step_time": -0.1}, {"min_step_time": float("nan")}, {"max_stance_time": 0.0},
                {"max_stance_time": float("nan")}, {"min_step_time": 0.5, "max_stance_time": 0.4}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            StepTimeBounds(**bad)
    off = StepTimeBounds(min_step_time=0.0, max_stance_time=math.inf)
    assert off.switched_off == ("min_step_time", "max_stance_time") and StepTimeBounds().switched_off == ()
    nlp = MultiStepNLP(MODEL, 2, "upright", bounds=off)
    assert nlp.lbx[3] == 0.0 and math.isinf(nlp.ubx[3]) and math.isinf(nlp.ubx[4])
    default = MultiStepNLP(MODEL, 2, "upright")
    assert default.lbx[3] == 0.1 and default.ubx[3] == 8.0
    assert MultiStepNLP(IP3D(t_min=9.0), 1, bounds=StepTimeBounds(max_stance_time=12.0)).lbx[3] == 9.0
    # without the safeguards the solver may only find more states (every plan is replayed)
    goal = Goal("still")
    with_bounds = membership(MODEL, goal, 1, [0.2], [0.05, 0.3, 0.6])
    without = membership(MODEL, goal, 1, [0.2], [0.05, 0.3, 0.6], bounds=off)
    assert np.all(without.mask(1) >= with_bounds.mask(1)) and with_bounds.mask(1).any()


def test_limited_actuation_regions_lie_inside_the_unlimited_ones():
    limited = IP3D(p_max=0.25, t_min=0.5)
    goal = Goal("upright", 0.3)
    gam, speeds = [0.1], [0.1, 0.5, 0.9]
    free, lim = membership(MODEL, goal, 2, gam, speeds), membership(limited, goal, 2, gam, speeds)
    for n in (1, 2):
        assert not np.any(lim.mask(n) & ~free.mask(n))
    assert lim.mask(2).sum() < free.mask(2).sum()       # the fast state needs more than the limits allow


@pytest.mark.parametrize("argv,needle", [
    (["regions", "--model", "ip2d", "--min-step-time", "0.2"], "--min-step-time applies only to --model ip3d"),
    (["regions", "--model", "lip2d", "--max-stance-time", "3"], "--max-stance-time applies only"),
    (["regions", "--model", "ip2d", "--compiled"], "--compiled applies only to --model ip3d"),
    (["regions", "--model", "lip2d", "--no-mirror"], "--no-mirror applies only to --model ip3d"),
    (["regions", "--model", "ip2d", "--cold-guesses", "2"], "--cold-guesses applies only to --model ip3d"),
    (["regions", "--model", "ip3d", "--cold-guesses", "0"], "--cold-guesses must be in 1..4"),
    (["regions", "--model", "ip3d", "--cold-guesses", "5"], "--cold-guesses must be in 1..4"),
    (["regions", "--model", "ip3d", "--min-step-time", "-1"], "--min-step-time must be >= 0"),
    (["regions", "--model", "ip3d", "--min-step-time", "2", "--max-stance-time", "1", "--resolution", "3"],
     "--max-stance-time must be > min_step_time = 2"),
    (["regions", "--model", "ip3d", "--t-min", "5", "--max-stance-time", "4", "--resolution", "3"],
     "--t-min must be < 4"),
])
def test_step_time_bound_flags_are_checked(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_regions_command_switches_the_bounds_off(capsys):
    argv = ["regions", "--model", "ip3d", "--resolution", "3", "--n-max", "1", "--goal", "still",
            "--min-step-time", "0", "--max-stance-time", "inf", "--json", "-"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["nlp_bounds"] == {"min_step_time": 0.0, "max_stance_time": None}
    assert doc["area"]["1"] > 0


@pytest.mark.parametrize("argv", [
    ["regions", "--model", "ip3d", "--resolution", "3", "--n-max", "1", "--compiled"],
    ["mpc", "--horizon", "1", "--grid", "2", "--trials", "1", "--compiled"],
])
def test_compiled_without_a_compiler_is_a_usage_error(argv, monkeypatch, capsys):
    from gaitsynth.regions.plane import multistep
    monkeypatch.setattr(multistep, "find_compiler", lambda: None)
    monkeypatch.setattr(gs.cache, "find_compiler", lambda: None)   # as the command sees it
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "--compiled needs a C compiler" in err and len(err.splitlines()) == 1


def test_the_regions_command_gives_the_same_grid_compiled_or_not(capsys):
    from gaitsynth.regions.plane import multistep
    if multistep.find_compiler() is None:
        pytest.skip("no C compiler")
    argv = ["regions", "--model", "ip3d", "--resolution", "3", "--n-max", "1", "--goal", "still", "--json", "-"]
    docs = []
    for flag in ("--no-compiled", "--compiled"):
        assert main([*argv, flag]) == 0
        docs.append(json.loads(capsys.readouterr().out))
    assert docs[0]["steps_needed"] == docs[1]["steps_needed"] and docs[0]["area"]["1"] > 0


def test_the_nlps_compile_by_default_and_fall_back_with_a_warning(monkeypatch):
    """``compiled=None`` (the MPC's default): interpreted, with a warning that says so, where no C
    compiler is found or the build fails; ``compiled=True`` with a failing build raises."""
    from gaitsynth.regions.plane import multistep
    monkeypatch.setattr(multistep, "find_compiler", lambda: None)
    multistep._warn_interpreted_once.cache_clear()
    with pytest.warns(UserWarning, match="no C compiler found"):
        nlp = MultiStepNLP(MODEL, 1, "upright", compiled=None)
    assert not nlp.compiled
    monkeypatch.setattr(multistep, "find_compiler", lambda: "/usr/bin/cc")

    def broken(*_args):
        raise RuntimeError("cc: not working")

    monkeypatch.setattr(multistep, "compiled_library", broken)
    with pytest.warns(UserWarning, match="building its C code failed: cc: not working"):
        nlp = MultiStepNLP(MODEL, 1, "upright", compiled=None)
    assert not nlp.compiled and nlp.solve((0.1, 0.4), Goal("upright", 0.3)).success
    with pytest.raises(RuntimeError, match="not working"):
        MultiStepNLP(MODEL, 1, "upright", compiled=True)
    assert MPCSettings().compiled is None


def test_a_compiled_library_is_keyed_by_the_nlps_equations(monkeypatch):
    """NLPs that differ only in what acts at run time (IPOPT's iterations, the bounds, the MPC's
    margin) share one library; a change to an equation (a limit written into a row, the RK4
    substeps, the horizon, the stage weight of the intermediate steps in the cost, the heading
    goal's row) gives a new one."""
    from gaitsynth.regions.plane import multistep
    from gaitsynth.regions.plane.multistep import StepTimeBounds
    keys: list[str] = []
    names: list[str] = []
    monkeypatch.setattr(multistep, "find_compiler", lambda: "/usr/bin/cc")

    def recorded(_solver, name, key):
        keys.append(key)
        names.append(name)
        raise OSError("no build here")

    monkeypatch.setattr(multistep, "compiled_library", recorded)
    variants = [dict(), dict(max_iter=7), dict(margin=1e-3), dict(bounds=StepTimeBounds(min_step_time=0.2)),
                dict(model=IP3D(p_max=0.25)), dict(substeps=16), dict(horizon=2), dict(horizon=2, stage_weight=1.0)]
    for v in variants:
        v = dict(v)
        with pytest.warns(UserWarning, match="no build here"):
            MultiStepNLP(v.pop("model", MODEL), v.pop("horizon", 1), "upright", compiled=None, **v)
    assert keys[1] == keys[2] == keys[3] == keys[0]
    assert len(set(keys[:1] + keys[4:])) == 5
    assert multistep.BUILD_FLAGS[-1] in keys[0]
    # the still goal is the upright one at speed 0 (a parameter): one library; heading has its own
    for kind in ("still", "heading"):
        with pytest.warns(UserWarning, match="no build here"):
            MultiStepNLP(MODEL, 1, kind, compiled=None)
    assert (names[-2], keys[-2]) == (names[0], keys[0]) and keys[-1] != keys[0]


def test_long_horizons_are_not_compiled_by_default(monkeypatch):
    from gaitsynth.regions.plane import multistep
    from gaitsynth.synthesis.mpc import AUTO_COMPILE_HORIZON
    seen = []
    monkeypatch.setattr(multistep.MultiStepNLP, "__init__", lambda self, *a, **k: seen.append(k["compiled"]))
    multistep.multistep_nlp.cache_clear()   # built NLPs are shared per process: build these afresh
    try:
        MPCSettings().nlp(MODEL, AUTO_COMPILE_HORIZON, "upright")
        MPCSettings().nlp(MODEL, AUTO_COMPILE_HORIZON + 1, "upright")
        MPCSettings(compiled=True).nlp(MODEL, AUTO_COMPILE_HORIZON + 1, "upright")
    finally:
        multistep.multistep_nlp.cache_clear()   # the stand-ins built here must not be shared
    assert seen == [None, False, True]


def test_grid_solvers_are_built_only_when_a_state_needs_them():
    # states in C_1 whose coarse plans replay: no longer horizon and no fine solver is built
    # (the fine four-step one alone takes seconds to build)
    import importlib
    plane = importlib.import_module("gaitsynth.regions.plane.grid")
    from gaitsynth.regions.plane.multistep import StepTimeBounds
    model = IP3D(p_max=3.0)                                 # a model of its own: a fresh solver cache
    grid = membership(model, Goal("upright", 0.3), 4, [0.05], [0.3, 0.35])
    assert grid.steps.tolist() == [[1, 1]]
    coarse, fine = plane._row_solvers(model, "upright", StepTimeBounds(), False,   # the grid's (interpreted)
                                      plane.GRID_COMPILE_HORIZON)
    assert sorted(coarse._built) == [0] and sorted(fine._built) == []


def test_a_compiled_grid_is_the_interpreted_grid(monkeypatch, tmp_path):
    """The one-step NLP as C code (built once into a fresh cache) gives the same grid, state for
    state, as CasADi's virtual machine: the C code runs the same operations in the same order."""
    from gaitsynth.regions.plane import multistep
    if multistep.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("GAITSYNTH_CACHE", str(tmp_path))
    model = IP3D(p_max=2.9)                                 # a model of its own: fresh solver caches
    goal, leans, speeds = Goal("heading", 0.3, 0.3), [-0.2, 0.05, 0.3], [0.25, 0.35, 0.6]
    interpreted = membership(model, goal, 1, leans, speeds)
    compiled = membership(model, goal, 1, leans, speeds, compiled=True)
    assert np.array_equal(interpreted.steps, compiled.steps) and interpreted.unresolved == compiled.unresolved
    assert 0 < compiled.area(1) and len(list((tmp_path / "casadi").glob("*.so"))) == 1
    with pytest.raises(Exception, match="compiled must be True, False or None"):
        membership(model, goal, 1, leans, speeds, compiled="yes")  # type: ignore[arg-type]
    import gaitsynth as gs
    with pytest.raises(gs.GaitsynthError, match="compiled is for method='grid'"):
        gs.plane_regions(model, 0.3, method="boundary", compiled=True)


def test_nlps_that_share_a_library_keep_their_own_run_time_settings(monkeypatch, tmp_path):
    """The still goal loads the library the upright goal built (the same equations); with its own
    margin and iteration cap it solves as the interpreted NLP with those settings does."""
    from gaitsynth.regions.plane import multistep
    if multistep.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("GAITSYNTH_CACHE", str(tmp_path))
    model = IP3D(p_max=2.8)
    assert MultiStepNLP(model, 1, "upright", compiled=True).compiled
    shared = MultiStepNLP(model, 1, "still", compiled=True, margin=2e-3, max_iter=5)
    assert shared.compiled and len(list((tmp_path / "casadi").glob("*.so"))) == 1
    own = MultiStepNLP(model, 1, "still", compiled=False, margin=2e-3, max_iter=5)
    assert np.array_equal(shared.ubg, own.ubg) and own.ubg.min() == -2e-3
    capped = 0
    for state in [(0.05, 0.3), (0.2, 0.5), (-0.1, 0.2), (0.3, 0.8)]:
        a, b = shared.solve(state, Goal("still"), 0), own.solve(state, Goal("still"), 0)
        assert (a.status, a.iterations) == (b.status, b.iterations) and a.iterations <= 5
        assert np.allclose(a.controls, b.controls, atol=1e-9)
        capped += a.status is SolverStatus.MAX_ITERATIONS
    assert 0 < capped < 4           # the cap of 5 acts (these states need 4-7 iterations)


def test_a_grid_compiles_its_one_step_nlps_only_by_default(monkeypatch):
    """``compiled=None``: the horizons up to GRID_COMPILE_HORIZON where a compiler is found (None
    passed on), the longer ones interpreted (False)."""
    from gaitsynth.regions.plane import grid as plane
    from gaitsynth.regions.plane.multistep import NLPSpec, StepTimeBounds
    seen = []
    monkeypatch.setattr(NLPSpec, "nlp", lambda spec: seen.append((spec.horizon, spec.compiled)))
    coarse, _ = plane._row_solvers.__wrapped__(MODEL, "upright", StepTimeBounds(), None, plane.GRID_COMPILE_HORIZON)
    for k in range(3):
        coarse[k]
    assert plane.GRID_COMPILE_HORIZON == 1 and seen == [(1, None), (2, False), (3, False)]
    seen.clear()   # compile_horizon moves the cut; compiled=True/False overrides it
    for compiled, horizon, expected in ((None, 2, [None, None, False]), (None, 0, [False] * 3),
                                        (False, 3, [False] * 3), (True, 0, [True] * 3)):
        coarse, _ = plane._row_solvers.__wrapped__(MODEL, "upright", StepTimeBounds(), compiled, horizon)
        for k in range(3):
            coarse[k]
        assert [c for _, c in seen] == expected
        seen.clear()


def test_compile_horizon_is_checked_and_reaches_the_row_jobs():
    from gaitsynth.regions.plane import grid as plane

    from gaitsynth.errors import GaitsynthError
    leans, speeds = [0.1], [0.5]
    with pytest.raises(GaitsynthError, match="compile_horizon"):
        plane.membership_jobs(MODEL, Goal("upright", 0.3), 2, leans, speeds, None, compile_horizon=-1)
    jobs, _ = plane.membership_jobs(MODEL, Goal("upright", 0.3), 2, leans, speeds, None, compiled=None,
                                    compile_horizon=2)
    assert jobs[0].job.args[-3:-1] == (None, 2)


def test_mirror_partners_pair_the_leans_of_a_symmetric_goal_only():
    from gaitsynth.regions.plane.grid import mirror_partners
    leans = np.array([-0.4, -0.1, 0.0, 0.1, 0.25])
    assert mirror_partners(MODEL, Goal("upright", 0.3), leans).tolist() == [-1, 3, 2, 1, -1]
    assert mirror_partners(MODEL, Goal("heading", 0.3, 0.0), leans).tolist() == [-1, 3, 2, 1, -1]
    assert mirror_partners(MODEL, Goal("heading", 0.3, 0.6), leans).tolist() == [-1] * 5   # its image is -0.6
    assert Goal("heading", 0.3, 0.6).mirrored() == Goal("heading", 0.3, -0.6)
    assert Goal("still").mirrored() == Goal("still")

    class Lopsided(IP3D):
        mirror_symmetric = False
    assert mirror_partners(Lopsided(), Goal("still"), leans).tolist() == [-1] * 5
    for call in (membership, controllable_plane):
        with pytest.raises(ValueError, match="mirror must be True or False"):
            call(MODEL, Goal("still"), 1, [0.1, 0.2], *([[0.3]] if call is membership else []), mirror="no")


def test_a_mirrored_grid_is_the_solved_grid():
    """The rows of -γ0 read from their mirror image are the rows solved (the 3D IP is symmetric,
    test_ip3d.test_mirror_symmetry), with the undecided points of both counted."""
    from gaitsynth import work
    goal, leans, speeds = Goal("upright", 0.3), np.array([-0.3, 0.0, 0.3]), np.array([0.3, 0.95])
    before = work.counts()["nlp_solves"]
    solved = membership(MODEL, goal, 1, leans, speeds, mirror=False)
    middle = work.counts()["nlp_solves"]
    mirrored = membership(MODEL, goal, 1, leans, speeds)
    after = work.counts()["nlp_solves"]
    assert np.array_equal(mirrored.steps, solved.steps) and mirrored.unresolved == solved.unresolved
    assert (mirrored.mirrored_rows, solved.mirrored_rows) == (1, 0)
    assert 0 < after - middle < middle - before
    assert mirrored.to_json()["mirrored_rows"] == 1
    lines: list[str] = []
    membership(MODEL, goal, 1, leans, speeds, progress=lines.append)
    assert lines == ["upright at v_t = 0.3, any heading: lean -0.300 done",
                     "upright at v_t = 0.3, any heading: lean +0.000 done"]


def test_mirrored_boundary_slices_are_the_solved_ones():
    goal, leans = Goal("still"), np.array([-0.3, 0.3])
    solved = controllable_plane(MODEL, goal, 1, leans, mirror=False)
    mirrored = controllable_plane(MODEL, goal, 1, leans)
    np.testing.assert_allclose(mirrored.hi, solved.hi, atol=1e-6)
    np.testing.assert_allclose(mirrored.lo, solved.lo, atol=1e-6)
    assert mirrored.statuses == solved.statuses
    assert (mirrored.mirrored_slices, solved.mirrored_slices) == (1, 0)
    assert mirrored.to_json()["mirrored_slices"] == 1
    left, right = mirrored.witnesses[0]
    assert left is not None and right is not None
    np.testing.assert_array_equal(right.controls, left.controls * [1, -1, 1])   # the image of the plan
    assert replay(MODEL, (0.3, right.v0), right.controls, goal)[1] == 0         # and a plan there


def test_the_regions_command_mirrors_the_rows_of_a_symmetric_goal(capsys):
    argv = ["regions", "--model", "ip3d", "--resolution", "4", "--n-max", "1", "--goal", "still", "--json", "-"]
    docs = []
    for extra in ([], ["--no-mirror"]):
        assert main(argv + extra) == 0
        docs.append(json.loads(capsys.readouterr().out))
    assert docs[0]["steps_needed"] == docs[1]["steps_needed"]
    assert (docs[0]["mirrored_rows"], docs[1]["mirrored_rows"]) == (2, 0)
    assert docs[0]["cold_guesses"] == 4


@pytest.fixture
def tried_guesses(monkeypatch):
    """The guesses the NLP solves get, in order: a cold guess gait's index, or "warm" for a plan."""
    from gaitsynth.regions.plane import multistep
    tried: list[object] = []
    real = multistep.MultiStepNLP.solve

    def solve(self, state, goal, guess=None):
        tried.append(guess if isinstance(guess, int) else "warm")
        return real(self, state, goal, guess)

    monkeypatch.setattr(multistep.MultiStepNLP, "solve", solve)
    return tried


def test_the_regions_command_passes_its_cold_guesses_on(capsys, tried_guesses):
    tried = tried_guesses
    argv = ["regions", "--model", "ip3d", "--resolution", "3", "--n-max", "1", "--goal", "heading", "--heading",
            "1.2", "--json", "-", "--cold-guesses", "1"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["cold_guesses"] == 1
    assert tried and set(tried) <= {0, "warm"}


def test_the_row_jobs_and_the_mpc_comparison_pass_their_compile_settings_on(monkeypatch):
    from gaitsynth.regions.plane import grid as plane
    from gaitsynth.synthesis.mpc import EvaluationSettings, _evaluation_jobs

    from gaitsynth import work
    seen = []
    real = plane._row_solvers

    def spy(*args):
        seen.append(args[-2:])
        return real(*args)

    monkeypatch.setattr(plane, "_row_solvers", spy)
    membership(MODEL, Goal("upright", 0.3), 1, [0.3], [0.5], compiled=None, compile_horizon=0)
    assert seen == [(None, 0)]
    ctl = MPC(MODEL, 1, Goal("upright", 0.3), MPCSettings(compiled=False))
    for compiled, horizon, expected in ((None, 3, (None, 3)), (False, 3, (False, plane.GRID_COMPILE_HORIZON))):
        s = EvaluationSettings(grid=2, trials=1, steps=2, compare_compiled=compiled, compare_compile_horizon=horizon)
        jobs, _ = _evaluation_jobs(MODEL, ctl, Goal("upright", 0.3), s, 1, None)
        assert jobs[-1].job.args[-3:-1] == expected       # the C_4 comparison's row jobs come last
        assert work.label(jobs[-1]) == "membership grid rows: upright, n <= 4, the MPC's comparison"


def test_a_mirrored_witness_is_replayed_and_a_repeated_lean_is_read_once():
    """A model that claims the symmetry but fails every step leaning right: the image of the left
    slice's witness fails its replay, so that slice is solved (and fails) instead of copied; a
    grid whose leans repeat reads each repeat from the row solved."""
    import dataclasses

    from gaitsynth.models import IP3DFailure
    bad = next(f for f in IP3DFailure if f not in (IP3DFailure.SUCCESS, IP3DFailure.NO_MIDSTANCE))

    class Lying(IP3D):
        def step(self, state, control, **kw):
            r = super().step(state, control, **kw)
            right = np.asarray(state, float)[..., 0] > 0
            return dataclasses.replace(r, failure=np.where(right, int(bad), r.failure).astype(r.failure.dtype))

    goal = Goal("still")
    reg = controllable_plane(Lying(), goal, 1, [-0.3, 0.3], ends=("max",))
    assert np.isfinite(reg.hi[0, 0]) and np.isnan(reg.hi[0, 1]) and reg.mirrored_slices == 0
    assert [f[:3] for f in reg.failures] == [(1, 0.3, "max")]
    grid = membership(MODEL, goal, 1, [0.3, -0.3, 0.3], [0.5])
    assert grid.steps.tolist() == [[1], [1], [1]] and grid.mirrored_rows == 2


def test_cold_guesses_caps_the_cold_starts_per_state_and_horizon(tried_guesses):
    from gaitsynth.regions.plane import grid as plane

    from gaitsynth.errors import GaitsynthError
    goal = Goal("heading", 0.3, 1.2)                         # a thin band: most states outside
    tried = tried_guesses
    speeds = [0.2, 0.3]
    every = membership(MODEL, goal, 1, [0.3], speeds)
    assert sorted(set(tried) - {"warm"}) == [0, 1, 2, 3]
    tried.clear()
    first = membership(MODEL, goal, 1, [0.3], speeds, cold_guesses=1)
    assert set(tried) <= {0, "warm"} and tried.count(0) == len(speeds)
    assert first.steps.tolist() == every.steps.tolist()
    for bad in (0, 5, 1.5, True):
        with pytest.raises(GaitsynthError, match="cold_guesses"):
            plane.membership_jobs(MODEL, goal, 1, [0.3], speeds, None, cold_guesses=bad)
