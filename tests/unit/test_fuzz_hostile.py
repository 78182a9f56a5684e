"""The hostile cases of issue #38 (items 5-10), each as a test: a traceback, a hang, a damaged
file or an unclear message found by a hostile user now ends in the right answer or in exit status
2 with one line naming the flag (the CLI) or a GaitsynthError naming the parameter (the library)."""

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from gaitsynth.studies.cli import main

import gaitsynth as gs

ROOT = Path(__file__).resolve().parents[2]


def refused(capsys, *argv, needle="", budget=30.0):
    """Run the CLI on ``argv``: exit status 2, one line on stderr holding ``needle``, no traceback,
    within ``budget`` seconds; returns the line."""
    t0 = time.perf_counter()
    code = main(list(argv))
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert code == 2, (argv, code, out, err)
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert needle in err, err
    assert elapsed < budget, f"{argv} took {elapsed:.1f} s"
    return err.strip()


# -- item 5: tracebacks ------------------------------------------------------------------------

def test_capture_radius_of_a_tiny_stance_time_is_finite_and_exact():
    """d_∞ = S/(e^T - 1) where 1 - e^{-T} rounds to 0 (T = 1e-300): 8e299, not a ZeroDivisionError."""
    assert gs.capture.capture_radius(math.inf, 0.8, 1e-300) == pytest.approx(0.8e300, rel=1e-12)
    assert gs.capture.capture_radius(math.inf, 0.8, 0.3) == pytest.approx(0.8 / math.expm1(0.3), rel=1e-15)
    assert gs.capture.capture_radius(2, 0.8, 0.3) == pytest.approx(0.8 * (math.exp(-0.3) + math.exp(-0.6)), rel=1e-14)
    assert gs.capture.capture_radius(0, 0.8, 1e-300) == 0.0
    with pytest.raises(gs.GaitsynthError, match=r"t_min must be >= .*overflows"):
        gs.LIPCapture(t_min=1e-320)


@pytest.mark.parametrize("argv,needle", [
    (["regions", "--model", "lip-capture", "--t-min", "1e-300"], "--t-min must be >= 1.6e-06"),
    (["robust-kernel", "--model", "lip-capture", "--noise", "v", "--t-min", "1e-300"], "--t-min must be >= 1.6e-06"),
    (["step", "--model", "lip-capture", "--t-min", "1e-320", "--r", "0.1", "--s", "0.2", "--t", "0.5"],
     "--t-min must be >= 8.91e-309"),
    (["regions", "--model", "lip2d", "--t-min", "711"], "--t-min must be <= 12"),
    (["robust-kernel", "--model", "lip2d", "--noise", "v", "--t-min", "1e6"], "--t-min must be <= 12"),
])
def test_degenerate_limits_are_refused_not_tracebacks(capsys, argv, needle):
    refused(capsys, *argv, needle=needle)


def test_a_tiny_stance_time_still_steps(capsys):
    """lip-capture with t_min = 1e-300: one step is evaluated (r1 = r e^t - s)."""
    code = main(["step", "--model", "lip-capture", "--t-min", "1e-300", "--r", "0.1", "--s", "0.2", "--t", "0.5",
                 "--json", "-"])
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert code == 0 and doc["steps"][0]["r_next"] == pytest.approx(0.1 * math.exp(0.5) - 0.2)


def test_ctrl_c_inside_a_weakref_callback_is_delivered_silently():
    """A SIGINT whose KeyboardInterrupt lands in a weakref callback (where Python prints
    'Exception ignored' and drops it) reaches the main program again, with nothing printed."""
    script = (
        "import signal, time, weakref\n"
        "from gaitsynth.regions.nlp import install_interrupt_hooks, sigint_handler\n"
        "install_interrupt_hooks()\n"
        "class A: pass\n"
        "a = A()\n"
        "r = weakref.ref(a, lambda _: sigint_handler(signal.SIGINT, None))\n"
        "try:\n"
        "    del a\n"
        "    time.sleep(20)\n"
        "    print('lost')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted')\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, env=env)
    assert r.stdout.strip() == "interrupted" and "Exception ignored" not in r.stderr, (r.stdout, r.stderr)


# -- item 10: unclear errors ---------------------------------------------------------------------

def test_lip_capture_steps_take_r_s_t_flags(capsys):
    code = main(["step", "--model", "lip-capture", "--r", "0.5", "--s", "0.2", "--t", "0.3", "--json", "-"])
    out, _ = capsys.readouterr()
    assert code == 0 and json.loads(out)["steps"][0]["r_next"] == pytest.approx(0.5 * math.exp(0.3) - 0.2)
    refused(capsys, "step", "--model", "lip-capture", "--s", "0.2", needle="missing --r, --t")


@pytest.mark.parametrize("argv,needle", [
    (["regions", "--model", "lip-capture", "--step-m", "0.2"], "unrecognized arguments: --step-m"),
    (["regions", "--model", "lip-capture", "--s", "0.2"], "unrecognized arguments: --s 0.2"),
    (["regions", "--model", "ip2d", "--res", "11"], "unrecognized arguments: --res"),
    (["regions", "--model", "lip-capture", "--t-min", "1e-10"], "--t-min must be >= 1.6e-06"),
    (["regions", "--model", "lip-capture", "--t-min", "0"], "--t-min must be > 0 and <= 1e+06, got 0.0"),
    (["regions", "--model", "lip-capture", "--t-min", "-0.5"], "--t-min must be > 0 and <= 1e+06, got -0.5"),
    (["regions", "--model", "ip2d", "--t-min", "-0.5"], "--t-min must be >= 0 and <= 1e+06, got -0.5"),
    (["step", "--model", "ip2d", "--v0", "-inf", "--x", "0.3", "--p", "0.1"], "--v0 must be a finite number"),
    (["step", "--model", "ip2d", "--v0", "０.５", "--x", "0.3", "--p", "0.1"], "ASCII digits"),
    (["step", "--model", "ip2d", "--v0", "٣", "--x", "0.3", "--p", "0.1"], "ASCII digits"),
    (["step", "--model", "ip2d", "--v0", "1_000", "--x", "0.3", "--p", "0.1"], "ASCII digits"),
    (["regions", "--model", "ip2d", "--resolution", "1_001"], "ASCII digits"),
    (["regions", "--model", "ip3d", "--no-compiled", "--terrain", "0:1"], "--no-compiled does not combine"),
    (["regions", "--model", "ip2d", "--no-mirror"], "--no-mirror applies only to --model ip3d"),
])
def test_unclear_errors_name_what_was_typed(capsys, argv, needle):
    line = refused(capsys, *argv, needle=needle)
    assert "--state-max" not in line and "--compiled " not in line


def test_a_negative_number_is_a_value_not_a_flag(capsys):
    code = main(["step", "--model", "ip2d", "--v0", "-1e5", "--x", "0.3", "--p", "0.1", "--json", "-"])
    out, _ = capsys.readouterr()
    assert code == 0 and json.loads(out)["steps"][0]["v0"] == -1e5


def test_csv_numbers_are_plain_ascii(capsys, tmp_path):
    path = tmp_path / "in.csv"
    path.write_text("v0,x,p\n0.5,0.3,0.1\n1_000,0.3,0.1\n", encoding="utf-8")
    refused(capsys, "step", "--model", "ip2d", "--input", str(path), needle="row 3, column v0: '1_000'")
    path.write_text("v0,x,p\n٠.٥,0.3,0.1\n", encoding="utf-8")
    refused(capsys, "step", "--model", "ip2d", "--input", str(path), needle="row 2, column v0")


def test_messages_print_plain_numbers():
    with pytest.raises(gs.GaitsynthError) as info:
        gs.IP2D(p_max=np.float64(-5.0))
    assert str(info.value).endswith("got -5.0") and "np." not in str(info.value)
    with pytest.raises(gs.GaitsynthError, match=r"got 2\.5$"):
        gs.errors.check_int("n_max", np.float64(2.5), 1)


def test_a_far_footstep_fails_without_numpy_warnings():
    """A footstep beyond two leg lengths is never struck: NO_COLLISION, no overflow warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = gs.IP3D().step([0.0, 0.5], [0.3, 1e300, 0.1])
    assert int(r.failure) == int(gs.models.ip3d.IP3DFailure.NO_COLLISION)


# -- item 8: damaged result files ---------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Toy(gs.results.Result):
    """A small result with an array (saved to .npz) and a scalar (to .json)."""

    values: np.ndarray
    label: str


def _saved(tmp_path, name="a", values=(1.0, 2.0, 3.0)):
    Toy(values=np.array(values), label=name).save(tmp_path / name)
    return tmp_path / f"{name}.json", tmp_path / f"{name}.npz"


def test_a_saved_pair_round_trips_and_records_its_hash(tmp_path):
    jpath, npath = _saved(tmp_path)
    doc = json.loads(jpath.read_text())
    assert doc["arrays_bytes"] == npath.stat().st_size and len(doc["arrays_sha256"]) == 64
    back = gs.load(tmp_path / "a")
    assert isinstance(back, Toy) and back.values.tolist() == [1.0, 2.0, 3.0] and back.label == "a"


@pytest.mark.parametrize("damage,needle", [
    (lambda j, n: j.write_bytes(j.read_bytes()[: len(j.read_bytes()) // 2]), "not valid JSON"),
    (lambda j, n: j.write_bytes(b""), "is empty"),
    (lambda j, n: j.write_bytes(b"\xff\xfe{\x00"), "not UTF-8"),
    (lambda j, n: j.write_text('{"data": null}'), "holds no result"),
    (lambda j, n: j.write_text("[1, 2]"), "no 'data' member"),
    (lambda j, n: n.write_bytes(n.read_bytes()[:40]), "not the .npz saved with"),
    (lambda j, n: n.unlink(), "is missing"),
    (lambda j, n: (n.unlink(), n.mkdir()), "is missing"),
])
def test_a_damaged_result_names_its_file(tmp_path, damage, needle):
    jpath, npath = _saved(tmp_path)
    damage(jpath, npath)
    with pytest.raises(gs.CorruptFile, match=needle) as info:
        gs.load(tmp_path / "a")
    assert info.value.path in (str(jpath), str(npath)) and info.value.path in str(info.value)
    assert isinstance(info.value, gs.GaitsynthError) and isinstance(info.value, ValueError)


def test_the_pair_is_tied_by_its_hash(tmp_path):
    """a.json beside b's arrays under a's name: refused, not a's fields with b's arrays."""
    _, a_npz = _saved(tmp_path, "a")
    _, b_npz = _saved(tmp_path, "b", values=(7.0, 8.0, 9.0))
    a_npz.write_bytes(b_npz.read_bytes())
    with pytest.raises(gs.CorruptFile, match="not the .npz saved with a.json"):
        gs.load(tmp_path / "a")


def test_an_old_file_without_the_hash_still_loads_but_is_checked(tmp_path):
    """Files saved before the pair hash: loaded (nothing to compare), the archive still checked."""
    jpath, npath = _saved(tmp_path)
    doc = json.loads(jpath.read_text())
    del doc["arrays_sha256"], doc["arrays_bytes"]
    jpath.write_text(json.dumps(doc))
    assert gs.load(jpath).values.tolist() == [1.0, 2.0, 3.0]
    npath.write_bytes(b"PK\x03\x04 garbage")
    with pytest.raises(gs.CorruptFile, match="not a readable .npz"):
        gs.load(jpath)


@pytest.mark.parametrize("path,error,needle", [
    ("", gs.GaitsynthError, "must name a saved result"),
    ("  ", gs.GaitsynthError, "must name a saved result"),
    (None, gs.GaitsynthError, "must name a saved result"),
])
def test_load_of_no_path_is_refused(path, error, needle):
    with pytest.raises(error, match=needle):
        gs.load(path)


def test_load_of_a_folder_names_it(tmp_path):
    (tmp_path / "r.json").mkdir()
    with pytest.raises(gs.CorruptFile, match="is a folder"):
        gs.load(tmp_path / "r")
    with pytest.raises(gs.CorruptFile, match="is a folder") as info:
        gs.load(tmp_path)
    assert info.value.path == str(tmp_path)


# -- item 7: damaged compiled libraries ----------------------------------------------------------

def _tiny_solver():
    import casadi as ca
    x = ca.SX.sym("x")
    return ca.nlpsol("tiny", "ipopt", {"x": x, "f": (x - 1) ** 2})


TINY_OPTS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "no record", "bad record"])
def test_a_damaged_compiled_library_is_built_again(tmp_path, monkeypatch, damage):
    """A truncated library crashed every later run (SIGBUS) and a garbage one printed CasADi's
    loader dump on every run: each is checked against its build record and built again."""
    from gaitsynth.regions.plane import multistep
    if multistep.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("GAITSYNTH_CACHE", str(tmp_path))
    solver, key = _tiny_solver(), f"tiny nlp {damage}"
    path = multistep.compiled_library(solver, "tiny", key)
    good = path.read_bytes()
    assert multistep.library_intact(path)
    record = multistep.library_record(path)
    if damage == "truncated":
        path.write_bytes(good[: len(good) // 3])
    elif damage == "garbage":
        path.write_bytes(os.urandom(len(good)))    # the same size: only the hash tells
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "no record":
        record.unlink()
    else:
        record.write_bytes(b"\xff{")
    assert not multistep.library_intact(path)
    loaded = multistep._load_compiled(solver, "tiny", "tiny", key, TINY_OPTS)   # in this process: no SIGBUS
    assert multistep.library_intact(path) and path.stat().st_size == len(good)
    assert float(loaded(x0=0.0)["x"]) == pytest.approx(1.0)


def test_a_prune_removes_the_build_record(tmp_path, monkeypatch):
    from gaitsynth.regions.plane import multistep
    if multistep.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("GAITSYNTH_CACHE", str(tmp_path))
    path = multistep.compiled_library(_tiny_solver(), "tiny", "tiny nlp prune")
    assert [lib.name for lib in gs.cache.prune_libraries().libraries] == [path.name]
    assert sorted(p.name for p in path.parent.iterdir()) == []


# -- item 9: the reproduce cache and output paths ------------------------------------------------

def test_a_folder_at_a_study_cache_path_is_refused_before_the_work(tmp_path):
    from gaitsynth.studies.cache import cache_path
    from gaitsynth.studies.reproduce import _header
    where = cache_path(tmp_path, "models", _header("quick"))
    where.mkdir(parents=True)
    with pytest.raises(gs.GaitsynthError, match="is a folder"):
        gs.reproduce(tmp_path, quick=True, only=["models"], executor="serial", quiet=True)
    assert not (tmp_path / "results").exists() and not (tmp_path / "figures").exists()


def test_a_cache_file_that_cannot_be_written_keeps_the_report(tmp_path, monkeypatch, capsys):
    """The study's cache write fails after the study ran: the report and claims are still written."""
    from gaitsynth.studies import reproduce as rep

    def refuse(*_args, **_kw):
        raise PermissionError(13, "Permission denied", str(tmp_path / "cache"))

    monkeypatch.setattr(rep, "save_cached", refuse)
    counts = rep.reproduce(tmp_path, quick=True, only=["models"], executor="serial", log=print)
    out = capsys.readouterr().out
    assert (tmp_path / "report.md").is_file() and json.loads((tmp_path / "claims.json").read_text())
    assert sum(counts.values()) > 0 and "its cache file was not written" in out


def test_a_read_only_json_target_is_refused_and_an_atomic_write_keeps_the_mode(capsys, tmp_path):
    from gaitsynth.io import atomic_write_text
    target = tmp_path / "r.json"
    target.write_text("{}")
    target.chmod(0o444)
    refused(capsys, "step", "--model", "ip2d", "--v0", "0.5", "--x", "0.3", "--p", "0.1", "--json", str(target),
            needle="is not writable (read-only)")
    target.chmod(0o640)
    atomic_write_text(target, "[]")
    assert target.read_text() == "[]" and (target.stat().st_mode & 0o777) == 0o640


@pytest.mark.parametrize("flag", ["--json", "--plot"])
def test_missing_parent_folders_are_refused_not_made(capsys, tmp_path, flag):
    target = tmp_path / "no" / "such" / ("r.json" if flag == "--json" else "figs")
    refused(capsys, "regions", "--model", "ip2d", flag, str(target), needle="does not exist (make it first)")
    assert not (tmp_path / "no").exists()


def test_an_output_folder_is_made_where_its_parent_exists(capsys, tmp_path):
    code = main(["step", "--model", "ip2d", "--v0", "0.5", "--x", "0.3", "--p", "0.1", "--json",
                 str(tmp_path / "s.json")])
    capsys.readouterr()
    assert code == 0 and json.loads((tmp_path / "s.json").read_text())["steps"]
    from gaitsynth.studies.cli.common import output_dir
    assert output_dir("--plot")(str(tmp_path / "figs")) == str(tmp_path / "figs")


# -- item 6: hangs and blowups -------------------------------------------------------------------

@pytest.mark.parametrize("argv,needle", [
    (["regions", "--model", "ip2d", "--t-min", "19"], "--t-min must be <= 15 with these limits, got 19"),
    (["regions", "--model", "ip2d", "--t-min", "20"], "--t-min must be <= 15"),
    (["regions", "--model", "ip2d", "--t-min", "50"], "--t-min must be <= 15"),
    (["regions", "--model", "ip2d", "--t-min", "1e6"], "no v0 > 0 (in double precision)"),
    (["regions", "--model", "ranger", "--t-min", "20"], "--t-min must be <= 13.7"),
    (["robust-kernel", "--model", "lip2d", "--noise", "v", "--l-max", "1e6", "--t-min", "11"], "too large to resolve"),
    (["regions", "--model", "lip2d", "--l-max", "1.0000001", "--t-min", "12"], "--t-min must be <= 6.1"),
    (["regions", "--model", "lip2d", "--l-max", "1e6", "--t-min", "11"], "a step's terms too large to resolve"),
    (["regions", "--model", "lip2d", "--state-max", "1e6", "--l-max", "1e6"], "a step's terms too large"),
])
def test_a_degenerate_region_is_refused_from_the_equations_at_once(capsys, argv, needle):
    """These ran for hours (every boundary NLP failing and retried point by point): the model's
    closed forms say before any NLP that the region is a sliver or its step's terms unresolvable."""
    refused(capsys, *argv, needle=needle, budget=10)


def test_the_reach_bounds_the_viable_set():
    """stepping_reach() is an outer bound: at t_min = 8 the computed V_∞ lies inside [0, v*], and
    v* is where the exact step time of the longest step equals t_min."""
    model = gs.IP2D(t_min=8.0)
    reach = model.stepping_reach()
    assert model.t_min_for_reach(reach) == pytest.approx(8.0, rel=1e-9)
    v = gs.viable(model, n_max=2, resolution=41)
    assert v.sets[-1].bounds[1] <= reach * (1 + 1e-6)
    lip = gs.LIP2D(t_min=2.0)
    assert lip.stepping_reach() == pytest.approx(lip.params.x_max / math.sinh(2.0))
    assert gs.IP2D(t_min=0.3).stepping_reach() is None and gs.LIP2D().stepping_reach() is None


def test_the_library_refuses_a_degenerate_region_naming_the_limit():
    with pytest.raises(gs.GaitsynthError, match=r"t_min must be <= 15 with these limits, got 19"):
        gs.viable(gs.IP2D(t_min=19), n_max=2, resolution=11)
    with pytest.raises(gs.GaitsynthError, match="too large to resolve"):
        gs.controllable(gs.LIP2D(l_max=1e6), 0.3, n_max=2, resolution=11, state_max=1e6)


@pytest.mark.parametrize("argv,needle", [
    (["regions", "--model", "ip3d", "--resolution", "101", "--n-max", "8"], "~2.04 h of work (budget 1 h)"),
    (["mpc", "--horizon", "10", "--grid", "101", "--trials", "100000", "--steps", "10000"], "years of work"),
    (["regions", "--model", "lip2d", "--resolution", "100001", "--n-max", "200", "--state-max", "1e6"],
     "~4.8 GB of memory (budget 2 GB)"),
])
def test_a_request_beyond_the_budget_is_refused_with_its_estimate(capsys, argv, needle):
    line = refused(capsys, *argv, needle=needle, budget=10)
    assert "--force" in line


def test_the_defaults_are_within_the_budget():
    from gaitsynth.studies.cli import budget
    assert not budget.regions_estimate("ip2d", 1001, 20, 3).over()
    assert not budget.regions_estimate("lip2d", 100001, 20, 2).over()
    assert not budget.plane_estimate(13, 4).over() and not budget.plane_estimate(101, 4).over()
    assert not budget.mpc_estimate(2, 7, 24, 30).over() and not budget.mpc_estimate(3, 15, 100, 30).over()
    assert budget.plane_estimate(101, 8).over() and budget.mpc_estimate(10, 101, 100000, 10000).over()


def test_force_runs_a_request_over_the_budget(capsys, monkeypatch):
    """--force: the refused request runs (here with a budget lowered so that a small one is over it)."""
    from gaitsynth.studies.cli import budget
    monkeypatch.setattr(budget, "SECONDS", 1e-6)
    argv = ["regions", "--model", "ip2d", "--resolution", "11", "--n-max", "2", "--json", "-"]
    refused(capsys, *argv, needle="of work (budget")
    assert main(argv + ["--force"]) == 0
    assert json.loads(capsys.readouterr().out)["model"] == "ip2d"


def test_a_subclass_with_its_own_equations_does_not_inherit_the_reach():
    from gaitsynth.models import IP2D

    class Other(IP2D):
        def _equations(self, ops, state, control, **kw):
            return super()._equations(ops, state, control, **kw)

    assert gs.IP2D(t_min=19).own_closed_forms() and not Other(t_min=19).own_closed_forms()


def test_the_cli_prints_numpy_scalars_as_plain_numbers():
    from gaitsynth.studies.cli import plain_numbers
    assert plain_numbers("got np.float64(5.0), np.int64(-3) and np.float32(inf)") == "got 5.0, -3 and inf"
    assert plain_numbers("np.float64 alone, f(np.float64(nan))") == "np.float64 alone, f(nan)"


def _worker_signals():
    import signal
    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN, signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_pool_workers_leave_ctrl_c_to_the_parent():
    """Ctrl-C reaches the whole process group: a worker that took it printed its own traceback
    (and one more when the parent then terminated it, from a SIGTERM handler inherited at fork)."""
    import signal

    from gaitsynth.studies.reproduce import _interrupted, make_executor
    previous = signal.signal(signal.SIGTERM, _interrupted)   # as while a study runs its own pool
    try:
        with make_executor("process", 1) as ex:
            assert ex.submit(_worker_signals).result(timeout=60) == (True, True)
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_a_far_3d_footstep_from_the_cli_prints_no_warning(capsys):
    code = main(["step", "--model", "ip3d", "--v0", "0.5", "--x", "0.3", "--z", "1e300", "--p", "0.1", "--json", "-"])
    out, err = capsys.readouterr()
    assert code == 0 and err == "" and json.loads(out)["steps"][0]["failure"].startswith("no heel strike")
