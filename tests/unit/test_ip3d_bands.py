"""Issue #44: the band protocol of the 3D controller comparisons, limited actuation, the heading
law and the mirror symmetry of the MPC's closed loop."""

import json

import numpy as np
import pytest
from gaitsynth.models import IP3D
from gaitsynth.regions.plane.grid import PlaneGrid
from gaitsynth.regions.plane.multistep import Goal
from gaitsynth.studies.cli import main
from gaitsynth.synthesis.bands import BandProtocol, band_names, band_of, band_protocol, band_shares, band_table, noise_curve
from gaitsynth.synthesis.explicit import ExplicitSettings, explicit_controller
from gaitsynth.synthesis.mpc import MPC, EvaluationSettings, MPCEvaluation, MPCSettings, evaluate_controller, planning_model, run_closed_loop

from gaitsynth.errors import GaitsynthError
from gaitsynth.results import load, same


def test_mirror_images_of_a_state_are_both_recovered_on_the_heading_goal():
    """The state the 2-step MPC lost on the mirror-symmetric heading goal (issue #44) and its
    mirror image: both recovered, along mirror-image runs (the least squares that stopped at the
    iteration cap is continued to convergence)."""
    model, goal = IP3D(), Goal("heading", 0.3, 0.0)
    ctl = MPC(model, 2, goal, MPCSettings(compiled=False))
    runs = []
    for g0 in (0.38571428571428573, -0.38571428571428573):
        ctl.reset()
        runs.append(run_closed_loop(model, ctl.control, (g0, 0.15, 0.0), goal, steps=12, solve_log=ctl.log))
    assert all(r.success for r in runs)
    mirror = np.array([-1.0, 1.0, -1.0])
    assert np.allclose(runs[0].states, runs[1].states * mirror, atol=1e-5)


def test_continuations_are_checked():
    with pytest.raises(GaitsynthError, match="continuations"):
        MPCSettings(continuations=-1)
    assert MPCSettings(continuations=0).continuations == 0


def _grid(steps, n_max=4, goal=None):
    steps = np.asarray(steps, int)
    return PlaneGrid(goal or Goal("upright", 0.3), n_max, np.linspace(-0.5, 0.5, steps.shape[0]),
                     np.linspace(0.1, 0.9, steps.shape[1]), steps, 0)


def test_bands_are_labelled_by_the_fewest_steps_and_outside_v0_is_left_out():
    assert band_names(4) == ("C_1", "C_2 \\ C_1", "C_3 \\ C_2", "C_4 \\ C_3", "outside C_4")
    assert band_of([-1, 0, 1, 2, 3, 4], 4).tolist() == [-1, 4, 0, 1, 2, 3]
    with pytest.raises(GaitsynthError, match="n_max"):
        band_of([5], 4)
    grid = _grid([[1, 2, -1], [0, 3, 1]])
    p = band_protocol(grid)
    assert p.bands.tolist() == [0, 1, 4, 2, 0]
    assert p.gammas.tolist() == [-0.5, -0.5, 0.5, 0.5, 0.5]
    assert p.speeds.tolist() == [0.1, 0.5, 0.1, 0.5, 0.9]
    assert p.counts().tolist() == [2, 1, 1, 0, 1] == p.available.tolist()
    s = p.settings()
    assert s.initial == tuple(zip(p.gammas, p.speeds)) and not s.compare and s.cell == grid.cell
    with pytest.raises(GaitsynthError, match="no state in V_0"):
        band_protocol(_grid([[-1, -1]]))


def test_a_capped_protocol_thins_the_large_bands_only():
    steps = np.ones((6, 5), int)
    steps[0, 0], steps[5, 4] = 2, 0
    p = band_protocol(_grid(steps), per_band=3)
    assert p.counts().tolist() == [3, 1, 0, 0, 1]
    assert p.available.tolist() == [28, 1, 0, 0, 1]
    with pytest.raises(GaitsynthError, match="per_band"):
        band_protocol(_grid(steps), per_band=0)


def test_shares_per_band_count_the_reference_successes_recovered_too():
    mine = [1, 0, 1, 1, 0, 1]
    ref = [1, 1, 1, 0, 1, 1]
    bands = [0, 0, 1, 1, 2, -1]
    both, r = band_shares(mine, ref, bands, 4)
    assert both.tolist() == [1, 1, 0, 0] and r.tolist() == [2, 1, 1, 0]
    with pytest.raises(GaitsynthError, match="one length"):
        band_shares([1], [1, 0], [0], 2)


def test_given_initial_states_are_checked():
    with pytest.raises(GaitsynthError, match="compare"):
        EvaluationSettings(initial=((0.0, 0.3),))
    with pytest.raises(GaitsynthError, match="initial"):
        EvaluationSettings(initial=((0.0, -0.3),), compare=False)
    with pytest.raises(GaitsynthError, match="cell"):
        EvaluationSettings(initial=(), compare=False, cell=-1.0)


@pytest.mark.parametrize("argv, needle", [
    (["--noise-levels", "0.2,0.1"], "--noise-levels"),
    (["--noise-levels", "a"], "--noise-levels"),
    (["--per-band", "5"], "--protocol bands"),
    (["--protocol", "bands", "--band-resolution", "2"], "--band-resolution"),
    (["--protocol", "bands", "--band-n-max", "9"], "--band-n-max"),
    (["--p-max", "-1"], "--p-max"),
    (["--t-min", "9"], "--t-min"),
    (["--protocol", "bands", "--initial", "0,0.3"], "--initial"),
])
def test_bad_band_and_limit_flags_exit_2_with_one_line(argv, needle, capsys):
    assert main(["mpc", "--horizon", "1", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_the_mpc_command_runs_the_band_protocol_with_limits(capsys):
    assert main(["mpc", "--horizon", "1", "--no-compiled", "--protocol", "bands", "--band-resolution", "3",
                 "--band-n-max", "1", "--trials", "1", "--steps", "3", "--noise-levels", "0,0.5", "--p-max", "0.25",
                 "--t-min", "0.5", "--executor", "serial", "--quiet", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    proto = doc["protocol"]
    assert proto["bands"] == ["C_1", "outside C_1"]
    assert doc["grid_runs"] == len(proto["states"]) == sum(proto["per_band"])
    assert sum(proto["success"]) == sum(sum(r) for r in [doc["success_map"]])
    assert doc["params"]["p_max"] == 0.25 and doc["params"]["t_min"] == 0.5
    assert doc["noise_curve"]["sigmas"] == [0.0, 0.5] and doc["noise_curve"]["trials"] == 1


def test_the_heading_law_takes_the_heading_error_as_its_third_input():
    model = IP3D()
    s = ExplicitSettings(leans=5, speeds=5, headings=3, heading_range=0.2, lean_range=(-0.2, 0.2),
                         speed_range=(0.2, 0.4))
    ctl = explicit_controller(model, Goal("heading", 0.3, 0.0), s)
    assert ctl.table.shape == (5, 5, 3, 3) and ctl.errors.tolist() == [-0.2, 0.0, 0.2]
    # the input is the error φ - φ_t: a goal turned by 0.5 sees the heading 0.6 as the error 0.1
    turned = explicit_controller(model, Goal("heading", 0.3, 0.5), s)
    assert np.allclose(turned.control(0.05, 0.3, 0.6), turned.evaluate(0.05, 0.3, 0.1))
    assert np.allclose(turned.table, ctl.table)   # the plans depend on the relative heading only
    # the mirror (γ, e) -> (-γ, -e): x, p even, z odd
    a, b = ctl.control(0.13, 0.27, 0.07), ctl.control(-0.13, 0.27, -0.07)
    assert np.allclose(a * [1, -1, 1], b)
    assert not np.allclose(ctl.control(0.13, 0.27, 0.07), ctl.control(0.13, 0.27, -0.07))
    # at the goal (γ, v, e) = (0, v_t, 0) the law is the goal gait: a fixed point
    r = model.step([0.0, 0.3], ctl.control(0.0, 0.3, 0.0), tol=1e-9)
    assert r.failure == 0 and np.allclose(r.next_state, [0.0, 0.3, 0.0], atol=1e-6)


def test_the_noise_curve_runs_the_same_trials_for_every_controller_and_sigma():
    model, goal = IP3D(), Goal("upright", 0.3)
    ctl = explicit_controller(model, goal, ExplicitSettings(leans=5, speeds=5))
    twin = explicit_controller(model, goal, ExplicitSettings(leans=5, speeds=5))
    curve = noise_curve(model, {"a": (ctl, 0), "b": (twin, 0)}, goal, (0.0, 0.3), trials=3, steps=6, seed=2)
    assert curve.success.shape == (2, 2) and np.array_equal(curve.success[0], curve.success[1])
    alone = evaluate_controller(model, ctl, goal, EvaluationSettings(initial=(), trials=3, steps=6, seed=2,
                                                                     disturbance=(0.3,) * 3, compare=False))
    assert curve.success[0, 1] == round(alone.noisy_success_rate * 3)
    assert np.isnan(alone.grid_success_rate) and alone.success_map.size == 0
    with pytest.raises(GaitsynthError, match="sigmas"):
        noise_curve(model, {"a": (ctl, 0)}, goal, (-0.1,))


def test_a_band_table_counts_success_per_band_on_the_protocol_states():
    model, goal = IP3D(), Goal("upright", 0.3)
    ctl = explicit_controller(model, goal, ExplicitSettings(leans=5, speeds=5))
    steps = np.array([[1, 1, 0], [1, 2, -1]])
    grid = PlaneGrid(goal, 2, np.array([-0.1, 0.1]), np.array([0.25, 0.35, 0.9]), steps, 0)
    proto = band_protocol(grid)
    ev = evaluate_controller(model, ctl, goal, proto.settings(EvaluationSettings(trials=1, steps=20)))
    ok = proto.success(ev)
    table = band_table(proto, {"explicit": ev})
    assert table.runs.tolist() == [3, 1, 1]
    assert table.success[0].tolist() == [int(ok[proto.bands == k].sum()) for k in range(3)]
    assert table.success.sum() == ev.success_map.sum() and len(ok) == 5
    assert same(MPCEvaluation.from_dict(ev.to_dict()), ev) and same(BandProtocol.from_dict(proto.to_dict()), proto)
    with pytest.raises(GaitsynthError, match="protocol"):
        proto.success(evaluate_controller(model, ctl, goal, EvaluationSettings(grid=2, trials=1, steps=2,
                                                                               compare=False)))


def test_the_mpc_plans_off_an_active_step_time_limit():
    """With t_st >= 0.5 every one-step plan at the limit was refused by the numeric model (its
    collision time differs from the NLP's RK4 one): the MPC plans with t_min backed off."""
    free = IP3D()
    assert planning_model(free, 1e-3) is free
    limited = IP3D(p_max=0.25, t_min=0.5)
    assert planning_model(limited, 1e-3).params.t_min == pytest.approx(0.501)
    assert planning_model(limited, 1e-3).params.p_max == 0.25
    goal = Goal("upright", 0.3)
    ctl = MPC(limited, 1, goal, MPCSettings(compiled=False))
    run = run_closed_loop(limited, ctl.control, (-0.3, 0.5, 0.0), goal, steps=4, solve_log=ctl.log)
    assert run.failure == 0 and run.success


def test_the_heading_law_per_call_is_its_array_form(tmp_path):
    s = ExplicitSettings(leans=5, speeds=5, headings=3, heading_range=0.2, lean_range=(-0.2, 0.2),
                         speed_range=(0.2, 0.4))
    ctl = explicit_controller(IP3D(), Goal("heading", 0.3, 0.1), s)
    rng = np.random.default_rng(1)
    for g, v, e in zip(rng.uniform(-0.3, 0.3, 20), rng.uniform(0.1, 0.5, 20), rng.uniform(-0.3, 0.3, 20)):
        assert np.allclose(ctl.control(g, v, e + 0.1), ctl.evaluate(g, v, e), atol=1e-12)
    back = load(ctl.save(tmp_path / "law"))
    assert np.array_equal(back.errors, ctl.errors) and np.array_equal(back.table, ctl.table)
    assert np.allclose(back.control(0.05, 0.3, 0.2), ctl.control(0.05, 0.3, 0.2))
    assert ctl.to_json()["heading_errors"] == ctl.errors.tolist()


def test_the_mpc_nlp_is_mirror_symmetric_where_ipopt_converges():
    """The asymmetry of issue #44 is not in the NLP: solved to convergence, the mirrored problem
    (-γ, v) to the heading -φ has the mirrored plan (z negated)."""
    nlp = MPCSettings(compiled=False, max_iter=300).nlp(IP3D(), 2, "heading", soft=True)
    goal = Goal("heading", 0.3, 0.3248)
    a = nlp.solve((0.2927, 0.148), goal, None)
    b = nlp.solve((-0.2927, 0.148), goal.mirrored(), None)
    assert a.status.ok and b.status.ok
    assert np.allclose(a.controls * [1, -1, 1], b.controls, atol=1e-5) and abs(a.residual - b.residual) < 1e-8
