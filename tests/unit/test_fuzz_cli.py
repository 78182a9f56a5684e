"""Fuzzing the command line (#16): random flag values, random CSV bytes and random model limits
end in exit status 0 with valid JSON or 2 with one line, never a traceback, within a time budget;
the regions of random limits agree with their closed forms and with the grid probe."""

import json
import math
import time
import warnings

import numpy as np
import pytest
from gaitsynth.studies.cli import build_parser, main
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gaitsynth as gs

HOSTILE = ["nan", "NaN", "inf", "-inf", "+inf", "1e309", "-1e309", "1e308", "-1", "-0", "0", "",
           " ", "1e-320", "9" * 40, "0x10", "1_000", "½", "١٢", "🦶", "None", "--", "-", "1,2", "1:2:3",
           "~0", "~nosuchuser/x", "~\x00", "a\x00b"]
"""Values a hostile user types; most are invalid for every flag, some are valid for a few."""

QUICK = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def typed_flags():
    """(command, flag, action) for every flag whose value the parser converts or checks."""
    out = []
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name, parser in sub.choices.items():
        for action in parser._actions:
            if action.option_strings and action.type is not None:
                out.append((name, action.option_strings[0], action))
    return out


FLAGS = typed_flags()


def test_every_command_has_typed_flags():
    assert {c for c, _, _ in FLAGS} >= {"step", "regions", "robustness", "robust-kernel", "pareto", "passive",
                                        "mpc", "reproduce"}


@pytest.mark.parametrize("command,flag,action", FLAGS, ids=[f"{c} {f}" for c, f, _ in FLAGS])
@QUICK
@given(value=st.one_of(st.sampled_from(HOSTILE), st.text(max_size=6),
                       st.floats(allow_nan=True, allow_infinity=True).map(repr)))
def test_flag_values_are_checked_or_refused_in_one_line(command, flag, action, value):
    """The flag's checker either accepts the text (a finite number unless the flag allows inf,
    inside its stated range) or refuses it with a message that names the flag."""
    import argparse
    try:
        parsed = action.type(value)
    except argparse.ArgumentTypeError as exc:
        assert flag in str(exc) and "\n" not in str(exc)
        return
    if isinstance(parsed, float):
        assert not math.isnan(parsed)
    if isinstance(parsed, int) and not isinstance(parsed, bool):
        assert abs(parsed) < 10**9    # every size flag has an upper bound


def _run(capsys, argv, budget=60.0):
    t0 = time.perf_counter()
    code = main(argv)
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert code in (0, 2), (argv, code, err)
    assert "Traceback" not in err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err
    assert elapsed < budget, f"{argv} took {elapsed:.1f} s"
    return code, out, err


NUMBERS = st.one_of(st.sampled_from(HOSTILE), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.floats(-3, 3).map(lambda v: f"{v:.6g}"))


@QUICK
@given(model=st.sampled_from(["ip2d", "lip2d", "ranger", "ip3d"]), v0=NUMBERS, x=NUMBERS, u=NUMBERS,
       limit=st.sampled_from(["--p-max", "--t-min", "--x-max", "--l-max", "--z-max"]), limit_value=NUMBERS)
def test_step_never_tracebacks_and_writes_valid_json(capsys, model, v0, x, u, limit, limit_value):
    control = "--t" if model == "lip2d" else "--p"
    argv = ["step", "--model", model, "--v0", v0, "--x", x, control, u, limit, limit_value, "--json", "-"]
    if model == "ip3d":
        argv += ["--z", "0.1"]
    code, out, _ = _run(capsys, argv, budget=30)
    if code == 0:
        doc = json.loads(out)
        assert len(doc["steps"]) == 1


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=300))
def test_random_csv_bytes(capsys, tmp_path_factory, data):
    path = tmp_path_factory.mktemp("csv") / "in.csv"
    path.write_bytes(data)
    code, out, _ = _run(capsys, ["step", "--model", "ip2d", "--input", str(path), "--json", "-"], budget=30)
    if code == 0:
        json.loads(out)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=st.sampled_from(["v0,x,p", "\ufeffv0,x,p", "p,x,v0", "v0,x", "v0,x,p,q", "V0,X,P"]),
       rows=st.lists(st.tuples(NUMBERS, NUMBERS, NUMBERS), max_size=4))
def test_random_csv_rows(capsys, tmp_path_factory, header, rows):
    path = tmp_path_factory.mktemp("csv") / "in.csv"
    path.write_text(header + "\n" + "\n".join(",".join(r) for r in rows) + "\n", encoding="utf-8")
    code, out, _ = _run(capsys, ["step", "--model", "ip2d", "--input", str(path), "--json", "-"], budget=30)
    if code == 0:
        doc = json.loads(out)
        assert len(doc["steps"]) == len(rows)


LIMIT = st.one_of(st.sampled_from(["0", "1e-9", "1e308", "inf", "nan", "-1", ""]),
                  st.floats(0.0, 3.0).map(lambda v: f"{v:.4g}"))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(model=st.sampled_from(["ip2d", "lip2d", "ranger"]), flag=st.sampled_from(["--p-max", "--t-min", "--x-max",
                                                                                 "--l-max"]), value=LIMIT)
def test_regions_of_random_limits_end_cleanly(capsys, model, flag, value):
    code, out, err = _run(capsys, ["regions", "--model", model, flag, value, "--resolution", "11", "--n-max", "2",
                                   "--json", "-"], budget=120)
    if code == 0:
        doc = json.loads(out)
        assert doc["checks"] == [], doc["checks"]


@settings(max_examples=6, deadline=None)
@given(l_max=st.floats(1.05, 3.0), target=st.floats(0.05, 0.6))
def test_unconstrained_lip_matches_its_closed_form(l_max, target):
    """C_n = [0, sqrt(v_t² + n x_max²)] (eqs 4.15-4.18, no step-time limit) for random legs and targets."""
    model = gs.LIP2D(l_max=l_max)
    x_max = model.params.x_max
    state_max = 0.5 + math.sqrt(target**2 + 3 * x_max**2)
    seq = gs.controllable(model, target, n_max=3, resolution=21, state_max=state_max)
    for n in (1, 2, 3):
        assert seq.sets[n].bounds[1] == pytest.approx(math.sqrt(target**2 + n * x_max**2), abs=1e-6)
    assert seq.check() == []


@settings(max_examples=6, deadline=None)
@given(p_max=st.floats(0.0, 0.4), t_min=st.floats(0.0, 1.2), x_max=st.floats(0.3, 1.5))
def test_limited_ip_regions_agree_with_the_grid_probe(p_max, t_min, x_max):
    """Random actuator limits: the invariants hold and the grid engine reaches no state the NLPs miss."""
    model = gs.IP2D(p_max=p_max, t_min=t_min, x_max=x_max)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        v = gs.viable(model, n_max=4, resolution=21)
        c = gs.controllable(model, 0.3, n_max=4, resolution=21)
    assert v.check() == [] and c.check() == []
    assert np.all([not s.is_empty for s in v.sets[:1]])
