"""The docs: every page of the site's Python blocks runs as written (the blocks of a page share one
namespace, as a reader types them, in a temporary folder); the site builds with warnings as
errors where MkDocs is installed (the extra ``docs``; CI installs it)."""

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").rglob("*.md")
               if "```python" in p.read_text(encoding="utf-8"))


def blocks(name):
    return re.findall(r"```python\n(.*?)```", (ROOT / name).read_text(encoding="utf-8"), flags=re.S)


def test_the_tutorials_are_there():
    for page in ("docs/tutorials/regions.md", "docs/tutorials/slip.md", "docs/tutorials/ranger.md", "docs/tutorials/ip3d.md"):
        assert page in PAGES, page


@pytest.mark.parametrize("page", PAGES)
def test_a_docs_page_runs(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(ROOT / "examples"))
    namespace = {"__name__": "__docs__"}
    for k, code in enumerate(blocks(page)):
        exec(compile(code, f"{page} python block {k + 1}", "exec"), namespace)


@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None, reason="MkDocs is not installed (pip install '.[docs]')")
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "mpc" / "index.html").is_file()
    cli = (tmp_path / "site" / "cli" / "index.html").read_text(encoding="utf-8")
    assert "gaitsynth regions" in cli and "--n-max" in cli      # generated from the parsers


def test_the_api_pages_list_every_public_name():
    import gaitsynth as gs
    namespaces = ["models", "regions", "synthesis", "mpc", "speed", "stones", "capture", "robust", "cache", "walker", "biped"]
    pages = {"index": [n for n in gs.__all__ if n not in namespaces and n != "__version__"]}
    pages.update({ns: list(getattr(gs, ns).__all__) for ns in namespaces})
    for page, names in pages.items():
        listed = re.findall(r"^        - (\w+)$", (ROOT / "docs" / "api" / f"{page}.md").read_text(), flags=re.M)
        assert listed == names, page
