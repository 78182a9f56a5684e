"""One import name: ``import gaitsynth`` loads no generic top-level packages, a user's own
``models.py`` beside a script changes nothing, and the installed files all live in gaitsynth/."""

import importlib.metadata
import json
import subprocess
import sys
import sysconfig

import pytest

GENERIC = ("models", "regions", "synthesis", "studies")


def test_import_adds_no_generic_top_level_package(tmp_path):
    for name in GENERIC:   # a user's own modules of the same names, next to their script
        (tmp_path / f"{name}.py").write_text("raise ImportError('the user module was imported')\n")
    code = ("import sys, gaitsynth as gs\n"
            f"assert not set({GENERIC!r}) & set(sys.modules), sorted(set({GENERIC!r}) & set(sys.modules))\n"
            "seq = gs.controllable(gs.IP2D(), 0.3, resolution=21, n_max=1)\n"
            "from gaitsynth.studies.cli import main\n"
            f"assert not set({GENERIC!r}) & set(sys.modules)\n"
            "print(seq.sets[1].bounds[1])\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert float(r.stdout) == pytest.approx(0.8204, abs=1e-3)


def test_installed_files_are_all_under_gaitsynth():
    # the installed distribution in site-packages (a source checkout also holds the build's egg-info)
    purelib = sysconfig.get_paths()["purelib"]
    dists = list(importlib.metadata.distributions(name="gaitsynth", path=[purelib]))
    if not dists:
        pytest.skip("gaitsynth is not installed in this environment's site-packages")
    dist = dists[0]
    url = dist.read_text("direct_url.json")
    if url and json.loads(url).get("dir_info", {}).get("editable"):
        pytest.skip("an editable install records its finder, not the package files")
    files = [str(f) for f in dist.files or []]
    assert any(f.startswith("gaitsynth/models/") for f in files)
    outside = [f for f in files if not (f.startswith("gaitsynth/") or f.startswith("gaitsynth-")
                                        or f.replace("\\", "/").endswith("bin/gaitsynth"))]
    assert outside == []


def test_console_script_entry_point():
    (ep,) = [e for e in importlib.metadata.entry_points(group="console_scripts") if e.name == "gaitsynth"]
    assert ep.value == "gaitsynth.studies.cli:main"
