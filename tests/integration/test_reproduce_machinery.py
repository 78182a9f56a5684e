"""The main job's machinery: cache reuse (whatever the spelling of --out, a bad cache file
recomputed), identical results across executors, Ctrl-C and resume."""

import json
import os
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from gaitsynth.studies.cache import cache_path
from gaitsynth.studies.cli import main
from gaitsynth.studies.reproduce import code_version, reproduce


def _values(path):
    return [(c["id"], c["ours"], c["status"]) for c in json.loads(path.read_text())]


def test_second_run_reuses_the_cache(tmp_path):
    logs = []
    reproduce(tmp_path, quick=True, only=["models"], log=logs.append)
    t0 = time.perf_counter()
    reproduce(tmp_path, quick=True, only=["models"], log=logs.append)
    assert any("cached" in line for line in logs) and time.perf_counter() - t0 < 5
    reproduce(tmp_path, quick=True, only=["models"], use_cache=False, log=logs.append)
    assert sum("cached" in line for line in logs) == 1


def test_a_study_says_where_its_cpu_time_went(tmp_path):
    reproduce(tmp_path, quick=True, only=["models"], executor="serial", log=lambda _: None)
    doc = json.loads((tmp_path / "results" / "models.json").read_text())
    cpu = doc["job_cpu_s"]
    assert cpu["models (outside its jobs)"] > 0 and all(v >= 0 for v in cpu.values())
    assert sum(cpu.values()) <= doc["seconds"] + 0.05     # single-threaded here: CPU within wall time


@pytest.mark.parametrize("first", ["absolute", "relative"])
def test_any_spelling_of_out_reuses_the_cache(tmp_path, monkeypatch, capsys, first):
    """#16: --out /abs/D then --out D (or the reverse) failed in the report; D from elsewhere missed."""
    (tmp_path / "elsewhere").mkdir()
    spellings = [str(tmp_path / "D"), "D"] if first == "absolute" else ["D", str(tmp_path / "D")]
    runs = [(tmp_path, spellings[0]), (tmp_path, spellings[1]), (tmp_path / "elsewhere", "../D")]
    for k, (cwd, out) in enumerate(runs):
        monkeypatch.chdir(cwd)
        assert main(["reproduce", "--quick", "--only", "models", "--executor", "serial", "--out", out]) == 0
        assert ("models: cached" in capsys.readouterr().out) == (k > 0), (cwd, out)
    assert "](figures/fig-maps.png)" in (tmp_path / "D" / "report.md").read_text()


def _cache_file(out):
    return cache_path(out, "models", {"mode": "quick", "code_version": code_version()})


@pytest.mark.parametrize("leftover", ["wrong-shape JSON", "pickle left by an older gaitsynth"])
def test_a_bad_cache_file_is_recomputed(tmp_path, leftover):
    """#16: a valid pickle of the wrong shape in the cache gave a traceback."""
    logs = []
    reproduce(tmp_path, quick=True, only=["models"], executor="serial", log=logs.append)
    path = _cache_file(tmp_path)
    if leftover == "wrong-shape JSON":
        path.write_text(json.dumps(["not a study", 1.0]))
    else:                     # the old cache's name, a pickle that unpacks but holds no study
        path.with_suffix(".pkl").write_bytes(pickle.dumps(("not a study", 1.0)))
        path.unlink(missing_ok=True)
    for _ in range(2):        # recomputed (and the cache rewritten), then reused
        reproduce(tmp_path, quick=True, only=["models"], executor="serial", log=logs.append)
    assert [line.split(" ")[1] for line in logs if line.startswith("models:")] == ["1", "1", "cached"]
    assert _cache_file(tmp_path).read_text().startswith('{"format"')


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["process", "dask"])
def test_executors_give_the_same_claims(tmp_path, executor):
    if executor == "dask":
        pytest.importorskip("dask.distributed")
    serial, other = tmp_path / "serial", tmp_path / executor
    reproduce(serial, quick=True, only=["models"], log=lambda _: None)
    reproduce(other, quick=True, only=["models"], executor=executor, workers=2, log=lambda _: None)
    assert _values(serial / "claims.json") == _values(other / "claims.json")


@pytest.mark.slow
def test_interrupt_then_resume(tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "gaitsynth.studies.cli", "reproduce", "--quick", "--out", str(out),
                             "--only", "models", "controller"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env,
                            # as from a terminal: SIGINT not ignored (background jobs inherit SIG_IGN)
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / "cache").glob("models-*.json")):
        time.sleep(0.2)
    time.sleep(1.0)                       # now inside the controller study
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err
    assert not list(out.rglob("*.tmp")) and not list(out.rglob(".*.tmp"))
    for f in (out / "results").glob("*.json"):
        json.loads(f.read_text())         # every file present is complete
    logs = []
    reproduce(out, quick=True, only=["models"], log=logs.append)
    assert logs[0].startswith("models: cached")


def test_reproduce_bad_input_exits_2(capsys):
    assert main(["reproduce", "--only", "nothing"]) == 2
    assert "--only" in capsys.readouterr().err
    assert main(["reproduce", "--workers", "0"]) == 2
    assert main(["reproduce", "--scheduler", "tcp://127.0.0.1:1"]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["process", "dask"])
def test_mpc_evaluation_is_the_same_on_every_executor(executor):
    """Every run starts from a reset controller and the trials are seeded: splitting the runs
    across processes (or a dask cluster) changes nothing."""
    from gaitsynth.studies.reproduce import make_executor

    import gaitsynth as gs
    if executor == "dask":
        pytest.importorskip("dask.distributed")
    model, goal = gs.IP3D(), gs.mpc.Goal("heading", 0.3, 0.0)
    proto = gs.mpc.EvaluationSettings(grid=2, trials=3, steps=4, compare=False)
    interpreted = gs.mpc.MPCSettings(compiled=False)
    serial = gs.mpc.evaluate_mpc(model, 1, goal, proto, mpc=interpreted)
    with make_executor(executor, 2) as ex:
        split = gs.mpc.evaluate_mpc(model, 1, goal, proto, mpc=interpreted, executor=ex)
    assert np.array_equal(serial.success_map, split.success_map)
    assert serial.solves == split.solves == sum(len(r.solve_s) for r in serial.runs)   # a failing step is solved too
    for a, b in zip(serial.runs, split.runs, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.controls, b.controls)
