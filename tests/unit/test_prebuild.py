"""Libraries built ahead of their users: the distinct compiled NLPs, the longest first; a build
in another process left to it (never waited on); the specs named by a grid and an MPC are the
ones their rows and constructor load."""

import dataclasses
import fcntl
import hashlib

import numpy as np
import pytest
from gaitsynth.models.ip3d import IP3D
from gaitsynth.regions.plane import grid, multistep
from gaitsynth.regions.plane.grid import membership, membership_libraries
from gaitsynth.regions.plane.multistep import Goal, NLPSpec, prebuild, prebuild_jobs
from gaitsynth.synthesis.mpc import MPC, MPCSettings

from gaitsynth import work

MODEL = IP3D()


def test_jobs_are_the_distinct_compiled_nlps_longest_first():
    one, two, three = (NLPSpec(MODEL, h, "heading", compiled=None) for h in (1, 2, 3))
    interpreted = NLPSpec(MODEL, 4, compiled=False)
    jobs = prebuild_jobs([one, two, interpreted, three, two, one])
    assert [job.job.args[0] for job in jobs] == [three, two, one]
    assert {work.label(job) for job in jobs} == {"NLP library builds"}
    assert prebuild_jobs([]) == []


def test_an_interpreted_nlp_builds_nothing():
    assert prebuild(NLPSpec(MODEL, 1, compiled=False)) == "interpreted"


def test_a_library_another_process_builds_is_left_to_it(tmp_path, monkeypatch):
    """prebuild does not wait on the lock of a build under way elsewhere: it says "busy" and
    builds nothing (the users wait for that build as before)."""
    if multistep.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("GAITSYNTH_CACHE", str(tmp_path))
    real = multistep.compiled_library
    held = []
    targets = []

    def built_elsewhere(solver, name, key):
        target = multistep.cache_dir() / f"{name}_{hashlib.sha256(key.encode()).hexdigest()[:16]}.so"
        target.parent.mkdir(parents=True, exist_ok=True)
        handle = open(f"{target}.lock", "a")   # another open file: flock conflicts as another process's
        fcntl.flock(handle, fcntl.LOCK_EX)
        held.append(handle)
        targets.append(target)
        return real(solver, name, key)

    monkeypatch.setattr(multistep, "compiled_library", built_elsewhere)
    spec = NLPSpec(MODEL, 1, "heading", max_iter=77, compiled=True)   # max_iter: a cache entry of its own
    try:
        assert prebuild(spec) == "busy"
    finally:
        for handle in held:
            handle.close()
    assert len(targets) == 1 and not targets[0].exists()
    assert not getattr(multistep._NO_WAIT, "on", False)   # users wait again


def test_the_lock_without_waiting_raises_busy_and_is_free_after(tmp_path):
    target = tmp_path / "x.so"
    with multistep._build_lock(target), pytest.raises(multistep._Busy):
        with multistep._build_lock(target, wait=False):
            pass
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
    assert np.array_equal(sorted(s.horizon for s in named), [1, 1, 2, 2])
