"""A model of your own: the builder (gs.step_model), its checks (gs.models.check_model), the rimless
wheel against its closed form, and each trap of issue #45 raising a GaitsynthError naming the fix
or giving the right answer."""

import dataclasses
import json
import math
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
from gaitsynth.regions.probe import ProbeSettings, grid_probe
from gaitsynth.studies.cli import main
from scipy.optimize import brentq

import gaitsynth as gs

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def _rimless():
    sys.path.insert(0, str(EXAMPLES))
    try:
        import rimless
    finally:
        sys.path.pop(0)
    return rimless


def _model_lines(path: Path) -> int:
    """Lines of the model in examples/rimless.py: from the decorator to the return's end."""
    text = path.read_text().splitlines()
    start = next(i for i, line in enumerate(text) if line.startswith("@gs.step_model"))
    end = next(i for i in range(start, len(text)) if text[i].strip().startswith("rows={"))
    return end - start + 1


# -- the rimless wheel ----------------------------------------------------------------------------
def test_rimless_example_is_fifteen_lines_and_matches_the_closed_form():
    assert _model_lines(EXAMPLES / "rimless.py") <= 15
    rimless = _rimless()
    m = rimless.RimlessWheel()
    top = math.sqrt(3 * math.cos(m.params.slope + m.params.alpha_min) - 2)
    v = gs.viable(m, resolution=101, n_max=6)
    assert v.check() == [] and v.converged_at is not None
    for n in range(1, len(v.sets)):
        (lo, hi), = v.sets[n].intervals
        assert abs(hi - top) < 1e-8 and abs(lo) < 1e-8


def test_rimless_one_step_controllable_set_matches_its_closed_form():
    rimless = _rimless()
    m = rimless.RimlessWheel()
    p, wt = m.params, 0.5
    g = p.slope

    def w0sq(a):            # the state from which alpha lands on wt (inverted map)
        return (wt ** 2 + 2 * (1 - math.cos(a - g))) / math.cos(2 * a) ** 2 - 2 * (1 - math.cos(g + a))

    alphas = np.linspace(p.alpha_min, p.alpha_max, 2001)
    assert np.all(np.diff([w0sq(a) for a in alphas]) > 0)          # monotone: the ends are at the extremes
    lo = math.sqrt(w0sq(p.alpha_min))
    a_fly = brentq(lambda a: w0sq(a) - (3 * math.cos(g + a) - 2), p.alpha_min, p.alpha_max, xtol=1e-15)
    hi = math.sqrt(w0sq(a_fly))                                     # the flight row caps the upper end
    c = gs.controllable(m, wt, resolution=101, n_max=2)
    (clo, chi), = c.sets[1].intervals
    assert abs(clo - lo) < 1e-8 and abs(chi - hi) < 1e-8


def test_the_builder_generates_enum_rows_params_and_boxes():
    rimless = _rimless()
    m = rimless.RimlessWheel(slope=0.05)
    assert [f.name for f in m.Failure] == ["SUCCESS", "STATE", "CONTROL", "UPHILL", "FLIES", "STALLS"]
    assert m.row_names == ("omega_min", "omega_max", "alpha_min", "alpha_max", "uphill", "flies", "stalls")
    assert m.control_box.lo == (0.2,) and m.control_box.hi == (0.5,) and m.state_box.hi == (1.0,)
    assert isinstance(m, gs.models.StepModel) and m == rimless.RimlessWheel(slope=0.05) and m != rimless.RimlessWheel()
    r = m.step([[0.99], [0.5]], [[0.2], [0.1]])
    assert r.reasons()[0].name == "FLIES" and r.reasons()[1].name == "CONTROL"
    with pytest.raises(gs.GaitsynthError, match=r"slope must be a finite number in \[0, 0.5\], got -1"):
        rimless.RimlessWheel(slope=-1)
    with pytest.raises(gs.GaitsynthError, match="alpha_min <= alpha <= alpha_max are empty"):
        rimless.RimlessWheel(alpha_min=0.6, alpha_max=0.5)
    with pytest.raises(gs.GaitsynthError, match="does not apply"):
        rimless.RimlessWheel(gain=1)


def test_builder_declarations_are_checked():
    with pytest.raises(gs.GaitsynthError, match=r"must be <lambda>\(ops, p, v, u\)"):
        gs.step_model(name="m", state={"v": (0, 1)}, controls={"u": (0, 1)}, failures={"x": "x"})(
            lambda ops, p, v: None)
    with pytest.raises(gs.GaitsynthError, match="'u_max' is no declared parameter"):
        gs.step_model(name="m", state={"v": (0, 1)}, controls={"u": (0, "u_max")}, failures={"x": "x"})
    with pytest.raises(gs.GaitsynthError, match="other than success, state and control"):
        gs.step_model(name="m", state={"v": (0, 1)}, failures={"state": "x"})

    @gs.step_model(name="m", state={"v": (0, 1)}, failures={"falls": "falls"})
    def Unknown(ops, p, v):
        return gs.models.Outcome(next_state=v, rows={"fals": -v})
    with pytest.raises(gs.GaitsynthError, match="fals, which is no declared failure"):
        Unknown()

    @gs.step_model(name="m", state={"v": (0, 1)}, failures={"falls": "falls"})
    def NoEncode(ops, p, v):
        return gs.models.Outcome(next_state=v, successor=v * v, rows={"falls": -v})
    with pytest.raises(gs.GaitsynthError, match="a successor needs encode="):
        NoEncode()


# -- the traps ------------------------------------------------------------------------------------
class _Fail(gs.models.FailureReason):
    SUCCESS = 0, "no failure"
    STATE = 1, "state outside V_0"
    CONTROL = 2, "control outside U"
    STALLS = 3, "stalls"


@dataclasses.dataclass(frozen=True, kw_only=True)
class _NoParams:
    """No parameters."""


class _HandWritten(gs.models.StepModel):
    """The old protocol: a hand-written model (a shrinking speed map with a boost u)."""

    name = "hand"
    state_names = ("v",)
    control_names = ("u",)
    Failure = _Fail
    Params = _NoParams
    rows_declared = 5
    squared = True

    @property
    def state_box(self):
        return gs.models.Box(("v",), (0.0,), (1.0,))

    @property
    def control_box(self):
        return gs.models.Box(("u",), (0.0,), (0.2,))

    @property
    def rows(self):
        return (gs.models.Row("v_min", _Fail.STATE), gs.models.Row("v_max", _Fail.STATE), gs.models.Row("u_min", _Fail.CONTROL),
                gs.models.Row("u_max", _Fail.CONTROL), gs.models.Row("stalls", _Fail.STALLS))[:self.rows_declared]

    def _equations(self, ops, state, control, *, timing=True, events=()):
        (v,), (u,) = state, control
        v1sq = 0.8 * v * v + u - 0.01
        return gs.models.Equations(next_state=[ops.sqrt(ops.fmax(v1sq, 0))], rows=[-v, v - 1, -u, u - 0.2, -v1sq],
                            step_time=None, duration=None, successor=[v1sq] if self.squared else None)


class _Encoded(gs.models.base.SquaredVelocityEncoding, _HandWritten):
    pass


class _TwoRows(_Encoded):
    rows_declared = 4


class _Plain(_HandWritten):
    squared = False


def test_trap1_a_successor_without_its_encoding_is_refused_naming_encode_state():
    with pytest.raises(gs.GaitsynthError, match="encode_state.*SquaredVelocityEncoding"):
        gs.viable(_HandWritten(), resolution=21, n_max=2)
    with pytest.raises(gs.GaitsynthError, match="encode_state"):
        gs.models.check_model(_HandWritten())
    # the same model with the encoding, and the old protocol without a successor, work unchanged
    good = gs.viable(_Encoded(), resolution=41, n_max=3)
    plain = gs.viable(_Plain(), resolution=41, n_max=3)
    assert good.check() == [] and plain.check() == []
    np.testing.assert_allclose(good.infinity.intervals, plain.infinity.intervals, atol=1e-6)
    assert gs.models.check_model(_Encoded()).encoding_error < 1e-12


def test_trap3_fewer_rows_than_equations_names_the_fix_not_an_index_error():
    with pytest.raises(gs.GaitsynthError, match=r"returned 5 expression\(s\) for rows but the model declares 4: return one gs.models.Row"):
        _TwoRows().step([[0.5]], [[0.1]])
    with pytest.raises(gs.GaitsynthError, match="declares 4"):
        gs.models.check_model(_TwoRows())


def test_trap4_symbolic_without_timing_gives_nan_times():
    out = _Encoded().symbolic([0.5], [0.1])
    assert float(out[0]) == pytest.approx(math.sqrt(0.8 * 0.25 + 0.1 - 0.01), abs=1e-12)
    assert math.isnan(float(out[2])) and math.isnan(float(out[3]))


def test_trap5_saved_user_model_records_its_file_and_an_unimportable_one_loads_as_a_refused_spec(tmp_path):
    script = tmp_path / "mywheel.py"
    src = (EXAMPLES / "rimless.py").read_text().replace("sys.exit(main())",
                                                        "gs.viable(RimlessWheel(), resolution=21, n_max=2).save(sys.argv[1])")
    script.write_text(src)
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "v")], capture_output=True, text=True, timeout=300,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"})
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((tmp_path / "v.json").read_text())
    assert doc["data"]["model"]["__model__"] == f"{script.resolve()}:RimlessWheel"
    seq = gs.load(tmp_path / "v")                               # the file is loaded again by its path
    assert type(seq.model).__name__ == "RimlessWheel" and seq.model.params.slope == 0.1
    script.rename(tmp_path / "moved.py")
    with pytest.warns(UserWarning, match="could not be rebuilt.*ModelSpec"):
        lost = gs.load(tmp_path / "v")
    assert isinstance(lost.model, gs.results.ModelSpec) and gs.same(lost.infinity, seq.infinity)
    with pytest.raises(gs.GaitsynthError, match=r"ModelSpec.*pass the class, e.g. spec.rebuild\(RimlessWheel\)"):
        gs.viable(lost.model, resolution=21)
    rebuilt = lost.model.rebuild(_rimless().RimlessWheel)
    assert rebuilt == _rimless().RimlessWheel()


def test_trap6_a_model_without_controls_has_regions():
    @gs.step_model(name="passive-rimless", state={"omega": (0, 1)}, params={"slope": 0.1, "alpha": 0.3},
                   failures={"flies": "leaves the ground", "stalls": "rolls back"}, encode="square")
    def Passive(ops, p, omega):
        c = ops.cos(p.slope + p.alpha)
        before = omega ** 2 + 2 * (1 - c)
        after = ops.cos(2 * p.alpha) ** 2 * before - 2 * (1 - ops.cos(p.alpha - p.slope))
        return gs.models.Outcome(next_state=ops.sqrt(ops.fmax(after, 0)), successor=after,
                          rows={"flies": before - c, "stalls": -after})

    m = Passive()
    assert m.control_names == () and gs.models.check_model(m).successful > 0
    top = math.sqrt(3 * math.cos(0.4) - 2)
    # from rest the step gains energy here (cos²0.6·2(1 − cos 0.4) > 2(1 − cos 0.2)): V_∞ = [0, top]
    assert math.cos(0.6) ** 2 * 2 * (1 - math.cos(0.4)) > 2 * (1 - math.cos(0.2))
    v = gs.viable(m, resolution=51, n_max=4)
    assert v.extended == {} and v.model is m
    (lo, hi), = v.infinity.intervals
    assert abs(hi - top) < 1e-8 and abs(lo) < 1e-8
    g = gs.viable(m, engine="grid", resolution=51, n_max=4)
    assert abs(g.infinity.intervals[-1, 1] - top) <= 1 / 50
    with pytest.raises(gs.GaitsynthError, match="controls must be None"):
        gs.viable(m, controls=("u",), resolution=21)


def test_trap8_ops_plot_label_and_help():
    import casadi as ca
    x = np.array([0.3, 1.2])
    for name, f in (("tan", lambda o, a: o.tan(a)), ("log", lambda o, a: o.log(a)), ("exp", lambda o, a: o.exp(a)),
                    ("atan2", lambda o, a: o.atan2(a, 1 - a)), ("fmin", lambda o, a: o.fmin(a, 0.5))):
        s = ca.SX.sym("s")
        sym = ca.Function(name, [s], [f(gs.models.CASADI, s)])
        np.testing.assert_allclose([float(sym(v)) for v in x], f(gs.models.NUMPY, x), rtol=1e-14)
    assert "module docstring" not in gs.models.StepModel.__doc__ and "step_model" in gs.models.StepModel.__doc__
    assert "exp" in gs.models.base._NumpyOps.__doc__ and "atan2" in gs.models.base._NumpyOps.__doc__
    m = _rimless().RimlessWheel()
    ax = gs.viable(m, resolution=21, n_max=2).plot()
    assert ax.get_xlabel() == "omega"
    import matplotlib.pyplot as plt
    plt.close("all")


# -- check_model ----------------------------------------------------------------------------------
def test_check_model_passes_the_built_in_models_and_names_each_fix():
    for m in (gs.IP2D(), gs.LIP2D(), gs.ranger(), gs.LIPCapture()):
        rep = gs.models.check_model(m, samples=64)
        assert rep.successful > 0 and rep.symbolic_error < 1e-8 and rep.bounds_checked >= 4

    class NoBoxRow(_Encoded):
        @property
        def rows(self):
            return (gs.models.Row("v_min", _Fail.STATE), gs.models.Row("u_min", _Fail.CONTROL), gs.models.Row("u_max", _Fail.CONTROL),
                    gs.models.Row("stalls", _Fail.STALLS))

        def _equations(self, ops, state, control, *, timing=True, events=()):
            eq = super()._equations(ops, state, control, timing=timing, events=events)
            return gs.models.Equations(eq.next_state, [eq.rows[0], *eq.rows[2:]], None, None, eq.successor)

    with pytest.raises(gs.GaitsynthError, match=r"state box bound v <= 1 is no row.*Add the row g = v - 1"):
        gs.models.check_model(NoBoxRow())

    class Branches(_Encoded):
        def _equations(self, ops, state, control, *, timing=True, events=()):
            eq = super()._equations(ops, state, control, timing=timing, events=events)
            rows = list(eq.rows)
            rows[4] = rows[4] + (0.0 if ops.symbolic else 0.01)      # a branch on the namespace
            return gs.models.Equations(eq.next_state, rows, None, None, eq.successor)

    with pytest.raises(gs.GaitsynthError, match="row 'stalls' is .* numerically but .* in CasADi.*ops"):
        gs.models.check_model(Branches())


# -- the probe ------------------------------------------------------------------------------------
def test_probe_refines_a_coarse_grid_and_still_alarms_on_missed_states():
    import dataclasses
    m = _rimless().RimlessWheel()
    c = gs.controllable(m, 0.5, resolution=201, n_max=7)
    assert c.check() == []                                       # was: "the NLPs missed states" at C_5
    probe = c.log["probe"]
    assert probe["coarse"] and "too coarse here" in probe["notes"][0] and probe["messages"] == []
    # a C_2 that truly misses states (its lower part cut off) is caught, with a replayed witness
    lo, hi = c.sets[2].intervals[0]
    cut = dataclasses.replace(c, sets=[*c.sets[:2], gs.regions.IntervalSet([[lo + 0.2, hi]]), *c.sets[3:]])
    out = grid_probe(cut, ProbeSettings())
    assert any("C_2" in msg and "the NLPs missed states" in msg and "replayed exactly" in msg for msg in out["messages"])


# -- the CLI --------------------------------------------------------------------------------------
def _cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_runs_a_user_model_by_file_and_by_module(capsys, monkeypatch):
    code, out, err = _cli(capsys, "regions", "--model", str(EXAMPLES / "rimless.py") + ":RimlessWheel", "--target", "0.5",
                          "--param", "slope=0.05", "--resolution", "41", "--n-max", "3", "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["model"] == "rimless" and doc["params"] == {"slope": 0.05, "alpha_min": 0.2, "alpha_max": 0.5}
    assert set(doc) >= {"controllable", "viable", "extended", "area", "claims", "solver", "checks"}
    assert doc["viable"]["inf"][0][1] == pytest.approx(math.sqrt(3 * math.cos(0.25) - 2), abs=1e-8)
    monkeypatch.syspath_prepend(str(EXAMPLES))
    code, out, err = _cli(capsys, "regions", "--model", "rimless:RimlessWheel", "--resolution", "21",
                          "--n-max", "2", "--json", "-")                 # the model's example target
    assert code == 0 and json.loads(out)["model"] == "rimless" and json.loads(out)["target"] == [[0.5, 0.5]]


@pytest.mark.parametrize("argv, message", [
    (["--model", "examples/nowhere.py:X", "--target", "0.5"], "no Python file"),
    (["--model", "examples/rimless.py:Nope", "--target", "0.5"], "has no class 'Nope'"),
    (["--model", "no_such_package.wheels:X"], "cannot import 'no_such_package.wheels'"),
    (["--model", "examples/rimless.py:RimlessWheel", "--target", "0.5", "--param", "slope=abc"], "--param slope must be a number"),
    (["--model", "examples/rimless.py:RimlessWheel", "--target", "0.5", "--param", "gain=1"], "--param gain is no parameter"),
    (["--model", "examples/rimless.py:RimlessWheel", "--target", "0.5", "--param", "slope=2"], "slope must be a finite number in"),
    (["--model", "examples/rimless.py:RimlessWheel", "--target", "0.5", "--p-max", "1"], "--param NAME=VALUE"),
])
def test_cli_user_model_errors_are_one_line(capsys, monkeypatch, argv, message):
    monkeypatch.chdir(ROOT)
    code, out, err = _cli(capsys, "regions", *argv)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_other_commands_refuse_a_user_model(capsys):
    code, _, err = _cli(capsys, "step", "--model", "examples/rimless.py:RimlessWheel", "--v0", "0.5")
    assert code == 2 and "gaitsynth regions only" in err


def test_hand_written_model_of_the_docs_keeps_working():
    src = (ROOT / "docs" / "models.md").read_text()
    block = src.split("```python\n")[-1].split("```")[0]
    assert "gs.models.StepModel" in src
    ns: dict = {}
    exec(textwrap.dedent(src.split("## The protocol, by hand")[1].split("```python\n")[1].split("```")[0]), ns)
    v = gs.viable(ns["MyModel"](), resolution=21, n_max=2)
    assert v.check() == [] and block
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gs.models.check_model(ns["MyModel"]())


def test_rimless_map_matches_an_ode_integration_and_pickles():
    """The wheel's step by integration: θ'' = sin θ (l = g = 1) from midstance to θ = γ + α, the
    impact ω⁺ = cos(2α) ω⁻ (angular momentum about the new foot), θ'' = sin θ from γ − α to 0."""
    import pickle

    from scipy.integrate import solve_ivp
    m = _rimless().RimlessWheel()
    g = m.params.slope
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(12):
        w0, a = rng.uniform(0.05, 0.9), rng.uniform(0.2, 0.5)
        r = m.step([w0], [a])
        if r.failure != 0:
            continue
        f = lambda t, z: [z[1], math.sin(z[0])]
        hit = lambda t, z, a=a: z[0] - (g + a)
        hit.terminal = True
        s1 = solve_ivp(f, (0, 50), [0.0, w0], events=hit, rtol=1e-12, atol=1e-12, method="DOP853")
        w_minus = s1.y_events[0][0][1]
        assert w_minus ** 2 <= math.cos(g + a)                      # on the ground: N = cos θ - ω² >= 0
        up = lambda t, z: z[0]
        up.terminal = True
        s2 = solve_ivp(f, (0, 50), [g - a, math.cos(2 * a) * w_minus], events=up, rtol=1e-12, atol=1e-12, method="DOP853")
        assert float(r.next_state[0]) == pytest.approx(s2.y_events[0][0][1], abs=1e-9)
        checked += 1
    assert checked >= 5
    again = pickle.loads(pickle.dumps(m))
    assert again == m and type(again) is type(m) and again.Failure is m.Failure


def test_cli_runs_a_model_without_controls(capsys, tmp_path):
    (tmp_path / "passive.py").write_text(textwrap.dedent('''
        import gaitsynth as gs

        @gs.step_model(name="passive", state={"omega": (0, 1)}, params={"slope": 0.1, "alpha": 0.3},
                       failures={"flies": "leaves the ground", "stalls": "rolls back"}, encode="square")
        def Passive(ops, p, omega):
            c = ops.cos(p.slope + p.alpha)
            before = omega ** 2 + 2 * (1 - c)
            after = ops.cos(2 * p.alpha) ** 2 * before - 2 * (1 - ops.cos(p.alpha - p.slope))
            return gs.models.Outcome(next_state=ops.sqrt(ops.fmax(after, 0)), successor=after,
                              rows={"flies": before - c, "stalls": -after})
        '''))
    code, out, err = _cli(capsys, "regions", "--model", f"{tmp_path / 'passive.py'}:Passive", "--target", "0.2:0.6",
                          "--resolution", "31", "--n-max", "3", "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["model"] == "passive" and doc["extended"] == {} and doc["checks"] == []
    code, _, err = _cli(capsys, "regions", "--model", f"{tmp_path / 'passive.py'}:Passive", "--resolution", "31")
    assert code == 2 and "--target is required" in err and "target=V" in err
    assert doc["viable"]["inf"][0][1] == pytest.approx(math.sqrt(3 * math.cos(0.4) - 2), abs=1e-8)


def test_parameter_bounds_may_be_infinite_only_where_declared_so():
    @gs.step_model(name="m", state={"v": (0, 1)}, controls={"u": (0, "u_max")}, params={"u_max": (math.inf, 0, None)},
                   failures={"falls": "falls"}, encode="square")
    def Limitless(ops, p, v, u):
        w = 0.5 * v * v + 0.1 * u / (1 + u)
        return gs.models.Outcome(next_state=ops.sqrt(w), successor=w, rows={"falls": -w})

    m = Limitless()
    assert m.control_box.hi == (math.inf,) and m.row_names == ("v_min", "v_max", "u_min", "u_max", "falls")
    assert np.all(m.constraint_values([[0.5]], [[1e9]])[..., 3] < 0)          # the unbounded side's row holds
    assert Limitless(u_max=2.0).control_box.hi == (2.0,)
    slip = _slip_example()
    with pytest.raises(gs.GaitsynthError, match="mass must be a finite number"):
        slip.SLIP(mass=math.inf)


def _slip_example():
    sys.path.insert(0, str(EXAMPLES))
    try:
        import slip
    finally:
        sys.path.pop(0)
    return slip
