"""The compiled NLP libraries' cache: listing, pruning by last use, clearing, the build lock
respected, a use refreshing the last-use time; ``gaitsynth cache`` and its one-line errors."""

import fcntl
import hashlib
import json
import os
import time
from pathlib import Path

import casadi as ca
import pytest
from gaitsynth.regions.plane import multistep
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
    listed = gs.cache.library_cache()
    assert listed.folder == str(cache)
    assert [lib.name for lib in listed.libraries] == ["ip3d_2step_soft_fedcba9876543210.so",
                                                      "ip3d_1step_0123456789abcdef.so"]   # most recent first
    assert [lib.size for lib in listed.libraries] == [200, 300] and listed.size == 500
    assert [round(lib.age_days(now), 6) for lib in listed.libraries] == [1.0, 3.0]
    assert "2 libraries, 0.0 MB" in listed.summary(now)
    assert gs.cache.library_cache(cache / "absent").libraries == ()


def test_prune_removes_the_unused_and_their_locks_only(cache):
    now = time.time()
    old = _library(cache, "ip3d_1step_0123456789abcdef.so", 10, now=now)
    (cache / f"{old.name}.lock").write_text("")
    new = _library(cache, "ip3d_2step_0123456789abcdef.so", 0.5, now=now)
    other = _library(cache, "mine.so", 30, now=now)                # not of the cache's naming: kept
    removed = gs.cache.prune_libraries(7, now=now)
    assert [lib.name for lib in removed.libraries] == [old.name]
    assert not old.exists() and not (cache / f"{old.name}.lock").exists()
    assert new.exists() and other.exists()
    assert gs.cache.prune_libraries(7, now=now).libraries == ()         # nothing left that old
    cleared = gs.cache.prune_libraries(None)
    assert [lib.name for lib in cleared.libraries] == [new.name] and not new.exists() and other.exists()


def test_a_library_being_built_is_kept(cache):
    lib = _library(cache, "ip3d_3step_0123456789abcdef.so", 10)
    with open(cache / f"{lib.name}.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)                         # another process's build, as it holds it
        assert gs.cache.prune_libraries(None).libraries == () and lib.exists()
    assert [x.name for x in gs.cache.prune_libraries(None).libraries] == [lib.name]


def test_a_use_refreshes_the_last_use(cache):
    key = "some key"
    name = f"ip3d_1step_{hashlib.sha256(key.encode()).hexdigest()[:16]}.so"
    lib = _library(cache, name, 40)
    multistep.record_library(lib)    # as its build would
    os.utime(lib, (time.time() - 40 * DAY,) * 2)
    assert multistep.compiled_library(None, "ip3d_1step", key) == lib   # found and intact: not built
    assert gs.cache.library_cache().libraries[0].age_days() < 0.01
    assert gs.cache.prune_libraries(30).libraries == () and lib.exists()


@pytest.mark.parametrize("bad", [-1, float("nan"), "7", True])
def test_prune_refuses_a_bad_age(cache, bad):
    with pytest.raises(gs.GaitsynthError, match="unused_days must be a number >= 0"):
        gs.cache.prune_libraries(bad)
    with pytest.raises(gs.GaitsynthError, match="now must be a finite POSIX time"):
        gs.cache.prune_libraries(1, now=float("inf"))
    with pytest.raises(gs.GaitsynthError, match="unused_days must be a number >= 0 .* too large"):
        gs.cache.prune_libraries(10**400)


def test_prune_takes_numpy_numbers(cache):
    import numpy as np
    lib = _library(cache, "ip3d_1step_0123456789abcdef.so", 3)
    assert gs.cache.prune_libraries(np.int64(5)).libraries == () and lib.exists()
    assert [x.name for x in gs.cache.prune_libraries(np.float32(2.0)).libraries] == [lib.name]


def test_a_file_for_the_folder_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(gs.GaitsynthError, match="folder must lead to a folder of compiled libraries, but .* is a file"):
        gs.cache.library_cache(f)
    with pytest.raises(gs.GaitsynthError, match="cannot be"):
        gs.cache.library_cache(f / "below")
    with pytest.raises(gs.GaitsynthError, match="folder must be a path"):
        gs.cache.prune_libraries(1, folder=123)


def test_a_file_in_place_of_the_cache_folder_is_named(tmp_path, monkeypatch):
    (tmp_path / "f").write_text("")
    monkeypatch.setenv("GAITSYNTH_CACHE", str(tmp_path / "f"))       # builds could not go there either
    with pytest.raises(gs.GaitsynthError, match="GAITSYNTH_CACHE must lead to a folder"):
        gs.cache.library_cache()


def test_an_empty_or_relative_cache_variable(tmp_path, monkeypatch):
    monkeypatch.setenv("GAITSYNTH_CACHE", "")
    assert multistep.cache_dir() == Path.home() / ".cache" / "gaitsynth" / "casadi"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GAITSYNTH_CACHE", "rel")
    assert multistep.cache_dir() == tmp_path / "rel" / "casadi" and multistep.cache_dir().is_absolute()


def test_only_plain_files_of_the_naming_pattern_count(cache, tmp_path):
    outside = tmp_path / "outside.bin"
    outside.write_bytes(b"x" * 10)
    (cache / "ip3d_1step_aaaaaaaaaaaaaaaa.so").symlink_to(outside)      # a link: neither listed nor removed
    _library(cache, "ip3d_1step_0123456789abcdee.so\n", 10)             # a name the pattern only nearly matches
    (cache / "ip3d_2step_0123456789abcdef.so").mkdir()                 # a folder named like a library
    assert gs.cache.library_cache().libraries == ()
    assert gs.cache.prune_libraries(None).libraries == ()
    assert outside.exists() and (cache / "ip3d_1step_0123456789abcdee.so\n").exists()


def test_an_unremovable_library_is_kept_and_the_rest_go(cache, capsys):
    libs = [_library(cache, f"ip3d_{k}step_0123456789abcdef.so", k) for k in (1, 2, 3)]
    (cache / f"{libs[1].name}.lock").mkdir()                            # a lock that cannot be opened
    removed = gs.cache.prune_libraries(None)
    assert sorted(x.name for x in removed.libraries) == sorted([libs[0].name, libs[2].name])
    assert removed.kept == (libs[1].name,) and libs[1].exists()
    assert "kept 1 library (in use or not removable)" in removed.summary()


def test_a_library_loaded_after_the_listing_is_kept(cache, monkeypatch):
    from gaitsynth import cache as lc
    lib = _library(cache, "ip3d_1step_0123456789abcdef.so", 40)
    remove = lc._remove

    def loaded_first(path, newest):   # another process loads it between the listing and the removal
        os.utime(path)
        return remove(path, newest)

    monkeypatch.setattr(lc, "_remove", loaded_first)
    result = gs.cache.prune_libraries(30)
    assert result.libraries == () and result.kept == (lib.name,) and lib.exists()


def test_a_library_removed_before_its_load_is_built_again(cache, monkeypatch):
    """The window between finding a library and loading it: a prune in another process."""
    built = []
    real = multistep.compiled_library

    def found_then_pruned(solver, label, key):
        path = real(solver, label, key)
        if not built:
            built.append(path)
            path.unlink()            # pruned right after it was found
        return path

    if multistep.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setattr(multistep, "compiled_library", found_then_pruned)
    x = ca.SX.sym("x")
    solver = ca.nlpsol("tiny", "ipopt", {"x": x, "f": (x - 1) ** 2})
    key = "tiny nlp"
    path = cache / f"tiny_{hashlib.sha256(key.encode()).hexdigest()[:16]}.so"
    loaded = multistep._load_compiled(solver, "tiny", "tiny", key, {"ipopt.print_level": 0, "print_time": False,
                                                                     "ipopt.sb": "yes"})
    assert built == [path] and path.exists()
    assert float(loaded(x0=0.0)["x"]) == pytest.approx(1.0)


def test_the_listing_saves_and_loads(cache, tmp_path):
    _library(cache, "ip3d_1step_0123456789abcdef.so", 2)
    listed = gs.cache.library_cache()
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
    assert doc["bytes"] == 2_000_000 and doc["kept"] == []
    assert main(["cache", "--clear"]) == 0
    assert "removed 1 library, 1.0 MB" in capsys.readouterr().out
    assert gs.cache.library_cache().libraries == ()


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
    assert "GAITSYNTH_CACHE must lead to a folder" in err and len(err.strip().splitlines()) == 1


def test_a_dangling_lock_link_is_not_followed(cache, tmp_path):
    lib = _library(cache, "ip3d_1step_0123456789abcdef.so", 5)
    target = tmp_path / "elsewhere" / "never.lock"
    (cache / f"{lib.name}.lock").symlink_to(target)
    assert [x.name for x in gs.cache.prune_libraries(1).libraries] == [lib.name]
    assert not target.exists() and not (cache / f"{lib.name}.lock").is_symlink()
