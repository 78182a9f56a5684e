"""The main job's machinery: cache reuse, identical results across executors, Ctrl-C and resume."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from gaitsynth.studies.cli import main
from gaitsynth.studies.reproduce import reproduce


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
    while time.time() < deadline and not list((out / "cache").glob("models-*.pkl")):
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
