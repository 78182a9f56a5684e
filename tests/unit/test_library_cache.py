"""The compiled NLP libraries' cache: listing, pruning by last use, clearing, the build lock
respected, a use refreshing the last-use time; ``gaitsynth cache`` and its one-line errors."""

import fcntl
import json
import os
import time

import pytest
from gaitsynth.regions import multistep
from gaitsynth.studies.cli import main

import gaitsynth as gs

DAY = 86400.0


def _library(folder, name, days_old, size=100, now=None):
    path = folder / name
    path.write_bytes(b"\0" * size)
    t = (now or time.time()) - days_old * DAY
    os.utime(path, (t, t))
    return path


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GAITSYNTH_CACHE", str(tmp_path))
    folder = tmp_path / "casadi"
    folder.mkdir()
    return folder


def test_listing_names_sizes_and_last_use(cache):
    now = time.time()
    _library(cache, "ip3d_1step_0123456789abcdef.so", 3, 300, now)
    _library(cache, "ip3d_2step_soft_fedcba9876543210.so", 1, 200, now)
    (cache / "notes.txt").write_text("not ours")                 # other files are not listed
    (cache / "ip3d_1step_0123456789abcdef.so.lock").write_text("")
    listed = gs.library_cache()
    assert listed.folder == str(cache)
    assert [lib.name for lib in listed.libraries] == ["ip3d_2step_soft_fedcba9876543210.so",
                                                      "ip3d_1step_0123456789abcdef.so"]   # most recent first
    assert [lib.size for lib in listed.libraries] == [200, 300] and listed.size == 500
    assert [round(lib.age_days(now), 6) for lib in listed.libraries] == [1.0, 3.0]
    assert "2 libraries, 0.0 MB" in listed.summary(now)
    assert gs.library_cache(cache / "absent").libraries == ()


def test_prune_removes_the_unused_and_their_locks_only(cache):
    now = time.time()
    old = _library(cache, "ip3d_1step_0123456789abcdef.so", 10, now=now)
    (cache / f"{old.name}.lock").write_text("")
    new = _library(cache, "ip3d_2step_0123456789abcdef.so", 0.5, now=now)
    other = _library(cache, "mine.so", 30, now=now)                # not of the cache's naming: kept
    removed = gs.prune_libraries(7, now=now)
    assert [lib.name for lib in removed.libraries] == [old.name]
    assert not old.exists() and not (cache / f"{old.name}.lock").exists()
    assert new.exists() and other.exists()
    assert gs.prune_libraries(7, now=now).libraries == ()         # nothing left that old
    cleared = gs.prune_libraries(None)
    assert [lib.name for lib in cleared.libraries] == [new.name] and not new.exists() and other.exists()


def test_a_library_being_built_is_kept(cache):
    lib = _library(cache, "ip3d_3step_0123456789abcdef.so", 10)
    with open(cache / f"{lib.name}.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)                         # another process's build, as it holds it
        assert gs.prune_libraries(None).libraries == () and lib.exists()
    assert [x.name for x in gs.prune_libraries(None).libraries] == [lib.name]


def test_a_use_refreshes_the_last_use(cache):
    key = "some key"
    import hashlib
    name = f"ip3d_1step_{hashlib.sha256(key.encode()).hexdigest()[:16]}.so"
    lib = _library(cache, name, 40)
    assert multistep.compiled_library(None, "ip3d_1step", key) == lib   # found: not built
    assert gs.library_cache().libraries[0].age_days() < 0.01
    assert gs.prune_libraries(30).libraries == () and lib.exists()


@pytest.mark.parametrize("bad", [-1, float("nan"), "7", True])
def test_prune_refuses_a_bad_age(cache, bad):
    with pytest.raises(gs.GaitsynthError, match="unused_days must be a number >= 0"):
        gs.prune_libraries(bad)


def test_a_file_for_the_folder_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(gs.GaitsynthError, match="folder must be a folder"):
        gs.library_cache(f)


def test_the_listing_saves_and_loads(cache, tmp_path):
    _library(cache, "ip3d_1step_0123456789abcdef.so", 2)
    listed = gs.library_cache()
    listed.save(tmp_path / "listing")
    assert gs.same(gs.load(tmp_path / "listing"), listed)


def test_cli_lists_prunes_and_clears(cache, capsys):
    now = time.time()
    _library(cache, "ip3d_1step_0123456789abcdef.so", 10, 2_000_000, now)
    _library(cache, "ip3d_2step_0123456789abcdef.so", 1, 1_000_000, now)
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert "ip3d_1step_0123456789abcdef.so" in out and "2 libraries, 3.0 MB" in out
    assert main(["cache", "--prune", "5", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["removed"] and [lib["name"] for lib in doc["libraries"]] == ["ip3d_1step_0123456789abcdef.so"]
    assert doc["bytes"] == 2_000_000
    assert main(["cache", "--clear"]) == 0
    assert "removed 1 library, 1.0 MB" in capsys.readouterr().out
    assert gs.library_cache().libraries == ()


@pytest.mark.parametrize("argv, message", [
    (["--prune", "-1"], "--prune must be >= 0"),
    (["--prune", "nan"], "--prune must be a finite number"),
    (["--prune", "1", "--clear"], "not allowed with argument"),
])
def test_cli_bad_input_is_one_line(cache, capsys, argv, message):
    assert main(["cache", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_cli_refuses_a_file_as_the_cache(tmp_path, monkeypatch, capsys):
    (tmp_path / "casadi").write_text("")
    monkeypatch.setenv("GAITSYNTH_CACHE", str(tmp_path))
    assert main(["cache"]) == 2
    err = capsys.readouterr().err
    assert "folder must be a folder" in err and len(err.strip().splitlines()) == 1
