"""Libraries built ahead of their users: the distinct compiled NLPs, the longest first; a build
in another process left to it (never waited on); the specs named by a grid and an MPC are the
ones their rows and constructor load."""

import dataclasses
import hashlib
import threading

import pytest
from gaitsynth.models.ip3d import IP3D
from gaitsynth.regions.plane import grid, multistep
from gaitsynth.regions.plane.grid import membership, membership_libraries
from gaitsynth.regions.plane.multistep import Goal, NLPSpec, prebuild, prebuild_jobs
from gaitsynth.synthesis.mpc import MPC, MPCSettings

import gaitsynth as gs
from gaitsynth import work

fcntl = pytest.importorskip("fcntl")

MODEL = IP3D()
RELEASE_S = 20.0
"""A lock the tests hold is let go after this long: a regression that waits on it fails
(a build then runs) instead of hanging."""


def _hold(path):
    """Take the lock file ``path`` on an open file of its own (flock conflicts as another
    process's would) and let it go after :data:`RELEASE_S`; returns the release."""
    handle = open(path, "a")
    fcntl.flock(handle, fcntl.LOCK_EX)
    timer = threading.Timer(RELEASE_S, handle.close)
    timer.start()

    def release():
        timer.cancel()
        handle.close()
    return release


def test_jobs_are_the_distinct_compiled_nlps_longest_first():
    one, two, three = (NLPSpec(MODEL, h, "heading", compiled=None) for h in (1, 2, 3))
    interpreted = NLPSpec(MODEL, 4, compiled=False)
    jobs = prebuild_jobs([one, two, interpreted, three, two, one])
    assert [job.job.args[0] for job in jobs] == [three, two, one]
    assert {work.label(job) for job in jobs} == {"NLP library builds"}
    assert prebuild_jobs([]) == []


def test_the_still_goal_shares_the_upright_goals_job():
    """Their NLPs differ only in the goal speed, a parameter: one library, one job."""
    upright, still = (NLPSpec(MODEL, 2, kind, compiled=None) for kind in ("upright", "still"))
    assert [job.job.args[0] for job in prebuild_jobs([still, upright])] == [still]
    assert [job.job.args[0] for job in prebuild_jobs([upright, still])] == [upright]
    heading = NLPSpec(MODEL, 2, "heading", compiled=None)
    assert len(prebuild_jobs([upright, still, heading])) == 2


def test_an_interpreted_nlp_builds_nothing(monkeypatch):
    def no_build(*args, **kwargs):
        raise AssertionError("an interpreted spec built its NLP")

    monkeypatch.setattr(multistep, "multistep_nlp", no_build)
    assert prebuild(NLPSpec(MODEL, 1, compiled=False)) == "interpreted"


def test_a_library_another_process_builds_is_left_to_it(tmp_path, monkeypatch):
    """prebuild does not wait on the lock of a build under way elsewhere: it says "busy" and
    builds nothing (the users wait for that build as before)."""
    if multistep.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("GAITSYNTH_CACHE", str(tmp_path))
    real = multistep.compiled_library
    releases = []
    targets = []

    def built_elsewhere(solver, name, key):
        target = multistep.cache_dir() / f"{name}_{hashlib.sha256(key.encode()).hexdigest()[:16]}.so"
        target.parent.mkdir(parents=True, exist_ok=True)
        releases.append(_hold(f"{target}.lock"))
        targets.append(target)
        return real(solver, name, key)

    monkeypatch.setattr(multistep, "compiled_library", built_elsewhere)
    spec = NLPSpec(MODEL, 1, "heading", max_iter=77, compiled=True)   # max_iter: a cache entry of its own
    try:
        assert prebuild(spec) == "busy"
    finally:
        for release in releases:
            release()
    assert len(targets) == 1 and not targets[0].exists()
    assert not getattr(multistep._NO_WAIT, "on", False)   # users wait again


def test_the_lock_without_waiting_raises_busy_and_is_free_after(tmp_path):
    target = tmp_path / "x.so"
    release = _hold(f"{target}.lock")
    try:
        with pytest.raises(multistep._Busy), multistep._build_lock(target, wait=False):
            pass
    finally:
        release()
    with multistep._build_lock(target, wait=False):   # free again
        pass


def test_membership_libraries_by_compile_horizon():
    goal = Goal("upright", 0.3)
    assert [s.horizon for s in membership_libraries(MODEL, goal, 3, compiled=None, compile_horizon=2)] == [1, 2]
    assert [s.horizon for s in membership_libraries(MODEL, goal, 3, compiled=True)] == [1, 2, 3]
    assert membership_libraries(MODEL, goal, 3, compiled=False) == []
    assert membership_libraries(MODEL, goal, 3, compiled=None, compile_horizon=0) == []


def _recording(monkeypatch):
    """NLPSpec.nlp recording each spec and building it interpreted (nothing compiled)."""
    seen: list[NLPSpec] = []
    real = NLPSpec.nlp

    def nlp(self):
        seen.append(self)
        return real(dataclasses.replace(self, compiled=False))

    monkeypatch.setattr(NLPSpec, "nlp", nlp)
    return seen


def test_a_grids_rows_load_the_libraries_it_names(monkeypatch):
    seen = _recording(monkeypatch)
    grid._row_solvers.cache_clear()
    goal = Goal("upright", 0.3)
    try:
        membership(MODEL, goal, 2, [0.1], [0.05, 0.9], compiled=None, compile_horizon=2)
    finally:
        grid._row_solvers.cache_clear()
    loaded = [s for s in seen if s.compiled is not False]
    assert loaded and set(loaded) == set(membership_libraries(MODEL, goal, 2, compiled=None, compile_horizon=2))


def test_an_mpc_loads_the_libraries_its_settings_name(monkeypatch):
    seen = _recording(monkeypatch)
    settings = MPCSettings(compiled=None, fallback="chain")
    goal = Goal("heading", 0.3, 0.0)
    MPC(MODEL, 2, goal, settings)
    named = settings.libraries(MODEL, 2, "heading")
    assert len(named) == 4 and set(seen) == set(named)
    assert sorted(s.horizon for s in named) == [1, 1, 2, 2]


def test_the_quick_study_lists_its_one_step_grids():
    """The quick study compiles the one-step grids only (no MPC): of the unlimited model's
    three goals, the limited model's upright goal and the C_1 targets (all heading goals, or
    standing still at v_t = 0)."""
    from gaitsynth.studies.ip3d_study import LIMITS, Ip3dSettings, study_libraries
    specs = study_libraries(Ip3dSettings.quick())
    assert {(s.model, s.goal_kind, s.horizon) for s in specs} == {
        (MODEL, "upright", 1), (MODEL, "still", 1), (MODEL, "heading", 1), (IP3D(**LIMITS), "upright", 1)}
    assert all(s.compiled is None and s.stage_weight == 0 for s in specs)
    assert len(prebuild_jobs(specs)) == 3   # still shares upright's library


def test_membership_libraries_checks_its_arguments():
    goal = Goal("upright", 0.3)
    with pytest.raises(gs.GaitsynthError, match="compiled must be True, False or None"):
        membership_libraries(MODEL, goal, 2, compiled="yes")
    with pytest.raises(gs.GaitsynthError, match="compile_horizon"):
        membership_libraries(MODEL, goal, 2, compiled=True, compile_horizon=-1)
    with pytest.raises(gs.GaitsynthError, match="n_max"):
        membership_libraries(MODEL, goal, 0)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"model": "IP3D"}, "model must be the 3D IP"),
    ({"horizon": 0}, "horizon"),
    ({"horizon": float("nan")}, "horizon"),
    ({"horizon": 1.5}, "horizon"),
    ({"goal_kind": "sideways"}, "goal kind must be one of"),
    ({"soft": "yes"}, "soft"),
    ({"compiled": 1}, "compiled must be True, False or None"),
    ({"compiled": "yes"}, "compiled must be True, False or None"),
    ({"substeps": 0}, "substeps"),
    ({"max_iter": -1}, "max_iter"),
    ({"margin": float("nan")}, "margin must be a finite number"),
    ({"margin": -0.1}, "margin must be a finite number"),
    ({"stage_weight": float("inf")}, "stage_weight must be a finite number"),
    ({"bounds": (0.1, 8.0)}, "bounds must be None or a StepTimeBounds"),
])
def test_a_spec_refuses_bad_arguments_by_name(kwargs, message):
    args = {"model": MODEL, "horizon": 1} | kwargs
    with pytest.raises(gs.GaitsynthError, match=message):
        NLPSpec(**args)


def test_prebuild_jobs_refuses_what_is_not_a_spec():
    with pytest.raises(gs.GaitsynthError, match="specs must hold NLPSpec objects"):
        prebuild_jobs(["ip3d_1step"])
    with pytest.raises(gs.GaitsynthError, match="specs must hold NLPSpec objects"):
        prebuild_jobs([NLPSpec(MODEL, 1, compiled=None), None])


@pytest.mark.parametrize("horizon", [0, -2, float("nan"), 2.5])
def test_mpc_libraries_refuse_a_bad_horizon(horizon):
    with pytest.raises(gs.GaitsynthError, match="horizon"):
        MPCSettings().libraries(MODEL, horizon, "upright")


def test_mpc_libraries_refuse_another_model():
    from gaitsynth.models.ip2d import IP2D
    with pytest.raises(gs.GaitsynthError, match="3D IP"):
        MPCSettings().libraries(IP2D(), 2, "upright")
