"""`gaitsynth step`: outputs, CSV input, and one-line errors with exit status 2."""

import json
import subprocess
import sys

import numpy as np
import pytest
from gaitsynth.models import IP2D, LIP2D
from gaitsynth.studies.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_single_step_table_and_json(capsys, tmp_path):
    code, out, err = run(capsys, "step", "--model", "ip2d", "--v0", "0.3", "--x", "0.5", "--p", "0.05")
    assert code == 0 and "ok" in out and err == ""
    target = tmp_path / "s.json"
    code, _, _ = run(capsys, "step", "--model", "ip2d", "--v0", "0.3", "--x", "0.5", "--p", "0.05",
                     "--json", str(target))
    doc = json.loads(target.read_text())
    assert doc["model"] == "ip2d" and doc["params"]["p_max"] is None  # inf -> null
    (s,) = doc["steps"]
    ref = IP2D().step([0.3], [0.5, 0.05])
    assert s["v1"] == pytest.approx(ref.next_state[0]) and s["failure"] is None
    assert s["step_time"] == pytest.approx(ref.step_time) and s["duration"] == pytest.approx(ref.duration)


def test_failed_step_is_not_an_error(capsys):
    code, out, _ = run(capsys, "step", "--model", "ranger", "--v0", "0.3", "--x", "0.5", "--p", "0.5",
                       "--json", "-")
    s = json.loads(out)["steps"][0]
    assert code == 0 and s["v1"] is None and "p <= p_max" in s["failure"]


def test_csv_input_matches_the_library(capsys, tmp_path):
    rng = np.random.default_rng(0)
    rows = np.c_[rng.uniform(0, 1.2, 500), rng.uniform(0, 1.5, 500), rng.uniform(0, 1, 500)]
    f = tmp_path / "in.csv"
    f.write_text("t,v0,x\n" + "\n".join(f"{c},{a},{b}" for a, b, c in rows))
    code, out, _ = run(capsys, "step", "--model", "lip2d", "--t-min", "0.2", "--input", str(f), "--json", "-")
    assert code == 0
    steps = json.loads(out)["steps"]
    ref = LIP2D(t_min=0.2).step(rows[:, :1], rows[:, 1:])
    got = np.array([np.nan if s["v1"] is None else s["v1"] for s in steps])
    np.testing.assert_allclose(got, ref.next_state[:, 0], equal_nan=True)
    assert [s["failure"] for s in steps] == [None if r is None else r.message for r in ref.reasons()]


@pytest.mark.parametrize("argv,needle", [
    (["step", "--model", "ip3dx", "--v0", "1", "--x", "1", "--p", "0"], "--model"),
    (["step", "--model", "ip2d", "--p-max", "-1", "--v0", "1", "--x", "1", "--p", "0"], "--p-max"),
    (["step", "--model", "ip2d", "--t-min", "nan", "--v0", "1", "--x", "1", "--p", "0"], "--t-min"),
    (["step", "--model", "lip2d", "--l-max", "1", "--v0", "1", "--x", "1", "--t", "0"], "--l-max"),
    (["step", "--model", "lip2d", "--l-max", "0.9", "--v0", "1", "--x", "1", "--t", "0"], "--l-max"),
    (["step", "--model", "lip2d", "--v0", "1", "--x", "1", "--p", "0"], "--p"),
    (["step", "--model", "ip2d", "--l-max", "1.5", "--v0", "1", "--x", "1", "--p", "0"], "--l-max"),
    (["step", "--model", "ip2d", "--v0", "1", "--x", "1"], "--p"),
    (["step", "--model", "ip2d", "--v0", "abc", "--x", "1", "--p", "0"], "--v0"),
])
def test_bad_arguments_exit_2_with_one_line(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err


@pytest.mark.parametrize("content,needle", [
    ("", "empty"), ("v0,x\n1,2\n", "header"), ("v0,x,p\n", "no rows"),
    ("v0,x,p\n0.1,0.2\n", "row 2"), ("v0,x,p\n0.1,0.2,0.3\n0.1,zz,0.1\n", "row 3, column x"),
    ("v0,x,p\n0.1,nan,0.1\n", "NaN"),
])
def test_malformed_csv_exits_2(capsys, tmp_path, content, needle):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    code, _, err = run(capsys, "step", "--model", "ip2d", "--input", str(f))
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_missing_csv_file_exits_2(capsys, tmp_path):
    code, _, err = run(capsys, "step", "--model", "ip2d", "--input", str(tmp_path / "nope.csv"))
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_console_script_runs_as_a_process():
    r = subprocess.run([sys.executable, "-m", "gaitsynth.studies.cli", "step", "--model", "ip2d", "--v0", "x"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("flag", ["--v0", "--x", "--p"])
@pytest.mark.parametrize("value", ["inf", "-inf", "nan"])
def test_step_refuses_non_finite_values_in_one_line(capsys, flag, value):
    """Issue #16, defect 6: inf was accepted where NaN is refused (and written as null)."""
    argv = {"--v0": "0.3", "--x": "0.3", "--p": "0.1"}
    argv[flag] = value
    code = main(["step", "--model", "ip2d", *[f"{k}={v}" for k, v in argv.items()]])
    out, err = capsys.readouterr()
    assert code == 2 and flag in err and "finite" in err and len(err.strip().splitlines()) == 1 and not out


def test_csv_with_a_byte_order_mark_is_read(capsys, tmp_path, monkeypatch):
    """Issue #16: a UTF-8 BOM (as spreadsheets write it) made the header 'not v0,x,p'."""
    import io
    f = tmp_path / "bom.csv"
    f.write_bytes("\ufeffv0,x,p\n0.3,0.5,0.05\n".encode())
    code, out, err = run(capsys, "step", "--model", "ip2d", "--input", str(f), "--json", "-")
    assert code == 0 and err == "" and json.loads(out)["steps"][0]["v0"] == 0.3
    monkeypatch.setattr(sys, "stdin", io.StringIO("\ufeffp,v0,x\n0.05,0.3,0.5\n"))
    code, out, err = run(capsys, "step", "--model", "ip2d", "--input", "-", "--json", "-")
    assert code == 0 and err == "" and json.loads(out)["steps"][0]["x"] == 0.5


@pytest.mark.parametrize("value", ["inf", "-inf", "Infinity", "nan", "NaN"])
def test_csv_refuses_non_finite_fields_naming_row_and_column(capsys, tmp_path, value):
    """Issue #16: inf in a CSV row was accepted (and its input written as null); the row named is
    the line in the file, blank lines counted."""
    f = tmp_path / "bad.csv"
    f.write_text(f"v0,x,p\n0.3,0.5,0.05\n\n0.3,0.5,{value}\n")
    code, out, err = run(capsys, "step", "--model", "ip2d", "--input", str(f), "--json", "-")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "row 4, column p" in err and "finite" in err


def test_large_csv_is_streamed_to_the_same_json(capsys, tmp_path):
    """Rows are stepped and written a block at a time; the file is byte for byte the document
    written at once (three blocks here)."""
    from gaitsynth.studies.cli.steps_io import BLOCK_ROWS, evaluate_steps

    from gaitsynth.io import dumps

    n = 2 * BLOCK_ROWS + 7
    rows = np.c_[np.linspace(0.05, 1.2, n), np.linspace(1.4, 0.1, n), np.linspace(0, 0.4, n)]
    f, target = tmp_path / "in.csv", tmp_path / "out.json"
    f.write_text("v0,x,p\n" + "\n".join(",".join(map(repr, r)) for r in rows.tolist()) + "\n")
    code, out, _ = run(capsys, "step", "--model", "ip2d", "--input", str(f), "--json", str(target))
    assert code == 0 and f"{n} step(s)" in out
    whole = {"model": "ip2d", "params": {"p_max": None, "t_min": 0.0, "x_max": None, "slope": 0.0},
             "steps": evaluate_steps(IP2D(), rows)}
    assert target.read_text() == dumps(whole)


def test_streamed_json_holds_one_block_in_memory(capsys, tmp_path):
    """The old writer held every record and the whole text (about 2.3 GB for 1e6 rows)."""
    import tracemalloc
    n = 60_000
    f, target = tmp_path / "in.csv", tmp_path / "out.json"
    f.write_text("v0,x,p\n" + "0.3,0.5,0.05\n" * n)
    tracemalloc.start()
    try:
        code = main(["step", "--model", "ip2d", "--input", str(f), "--json", str(target)])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    capsys.readouterr()
    assert code == 0 and len(json.loads(target.read_text())["steps"]) == n
    assert peak < 25e6, f"peak {peak / 1e6:.0f} MB"


def test_interrupted_stream_leaves_the_old_file(capsys, tmp_path, monkeypatch):
    import gaitsynth.studies.cli.steps_io as steps_io
    f, target = tmp_path / "in.csv", tmp_path / "out.json"
    f.write_text("v0,x,p\n" + "0.3,0.5,0.05\n" * 25_000)
    target.write_text("old")
    evaluate = steps_io.evaluate_steps
    blocks = []

    def second_block_fails(model, table):
        blocks.append(len(table))
        if len(blocks) == 2:
            raise KeyboardInterrupt
        return evaluate(model, table)

    monkeypatch.setattr(steps_io, "evaluate_steps", second_block_fails)
    assert main(["step", "--model", "ip2d", "--input", str(f), "--json", str(target)]) == 130
    capsys.readouterr()
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["in.csv", "out.json"]
