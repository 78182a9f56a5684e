"""Provenance: a wheel built from a git checkout (``pip wheel .``, as ``pip install .`` builds)
names its commit and dirty flag (setup.py's build hook writes gaitsynth/_build_info.py), and the
installed copy's report and saved results carry them; a checkout without a build asks git."""

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from gaitsynth.provenance import git_provenance, provenance

ROOT = Path(__file__).resolve().parents[2]
GIT = ["git", "-c", "user.email=test@example.org", "-c", "user.name=test"]


def _checkout(dst: Path) -> str:
    """A git checkout of this working tree's files (as they are now) at ``dst``; its commit."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    for f in files:
        if (ROOT / f).is_file():
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dst / f)
    subprocess.run(["git", "init", "-q"], cwd=dst, check=True)
    subprocess.run(["git", "add", "-A"], cwd=dst, check=True)
    subprocess.run([*GIT, "commit", "-qm", "snapshot"], cwd=dst, check=True)
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=dst, capture_output=True, text=True,
                          check=True).stdout.strip()


def _wheel(src: Path, dist: Path) -> Path:
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(dist)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = dist.glob("gaitsynth-*.whl")
    return whl


def _info(whl: Path) -> str:
    with zipfile.ZipFile(whl) as z:
        return z.read("gaitsynth/_build_info.py").decode()


@pytest.mark.slow
def test_a_wheel_from_a_checkout_names_its_commit(tmp_path):
    src = tmp_path / "src"
    commit = _checkout(src)
    whl = _wheel(src, tmp_path / "dist")
    assert f"COMMIT = {commit!r}" in _info(whl) and "DIRTY = False" in _info(whl)
    # installed (not a checkout): the report's head and a saved result name the commit
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(whl)],
                   check=True, timeout=300)
    code = ("import json, sys, gaitsynth as gs\n"
            "from pathlib import Path\n"
            "from gaitsynth.provenance import provenance\n"
            "from gaitsynth.studies.reproduce import _header\n"
            "from gaitsynth.studies.report import write_report\n"
            "assert Path(gs.__file__).resolve().is_relative_to(Path(sys.argv[1]).resolve()), gs.__file__\n"
            "p = provenance()\n"
            "h = _header('quick')\n"
            "write_report(Path('out'), [], h)\n"
            "gs.controllable(gs.IP2D(), 0.3, resolution=21, n_max=1).save('model')\n"
            "print(json.dumps({'commit': p.commit, 'dirty': p.dirty, 'source': p.source, 'header': h['commit'],\n"
            "                  'saved': json.loads(Path('model.json').read_text())['commit']}))\n")
    run_dir = tmp_path / "elsewhere"
    run_dir.mkdir()
    r = subprocess.run([sys.executable, "-c", code, str(target)], cwd=run_dir, capture_output=True, text=True,
                       timeout=300, env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"})
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got == {"commit": commit, "dirty": False, "source": "build", "header": commit, "saved": commit}
    assert f"(commit {commit})" in (run_dir / "out" / "report.md").read_text()
    # a build from modified tracked files says so
    with open(src / "README.md", "a") as f:
        f.write("\nchanged\n")
    shutil.rmtree(tmp_path / "dist")
    assert "DIRTY = True" in _info(_wheel(src, tmp_path / "dist"))


def test_a_checkout_asks_git(tmp_path):
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout.strip()
    p = provenance()          # this test runs from the checkout: no _build_info.py here
    assert (p.commit, p.source) == (head, "git") and p.dirty in (True, False)
    assert p.label().startswith(head)
    assert git_provenance(tmp_path).commit is None and git_provenance(tmp_path).label() == "unknown"
    repo = tmp_path / "r"
    repo.mkdir()
    (repo / "a.txt").write_text("1\n")
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    subprocess.run(["git", "add", "a.txt"], cwd=repo, check=True)
    subprocess.run([*GIT, "commit", "-qm", "a"], cwd=repo, check=True)
    assert git_provenance(repo).dirty is False
    (repo / "a.txt").write_text("2\n")
    assert git_provenance(repo).dirty is True and git_provenance(repo).label().endswith("(modified)")
