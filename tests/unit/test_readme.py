"""The README's and the model guide's Python blocks run as written (in a temporary folder; the
guide's blocks share one namespace, as a reader types them)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def blocks(name):
    return re.findall(r"```python\n(.*?)```", (ROOT / name).read_text(), flags=re.S)


def test_the_readme_has_python_examples():
    assert len(blocks("README.md")) >= 1


@pytest.mark.parametrize("k", range(len(blocks("README.md"))))
def test_readme_python_block_runs(k, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = blocks("README.md")[k]
    exec(compile(code, f"README.md python block {k + 1}", "exec"), {"__name__": "__readme__"})


def test_model_guide_blocks_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "__guide__"}
    for k, code in enumerate(blocks("docs/models.md")):
        exec(compile(code, f"docs/models.md python block {k + 1}", "exec"), namespace)


def test_the_readme_counts_the_public_names():
    import gaitsynth as gs
    namespaces = {"models", "regions", "synthesis", "mpc", "speed", "stones", "capture", "robust", "cache", "walker", "biped"}
    public = [n for n in gs.__all__ if n != "__version__" and n not in namespaces]
    stated = re.findall(r"(\d+) numpydoc'd names", (ROOT / "README.md").read_text())
    assert stated == [str(len(public))]
    assert len(gs.__all__) <= 40


def test_the_readme_is_short_and_its_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for target in re.findall(r"\]\(((?:docs|benchmarks|examples)/[^)#]*)\)", text):
        assert (ROOT / target).exists(), target


def test_the_readme_lists_every_command():
    from gaitsynth.studies.cli import COMMANDS
    text = (ROOT / "README.md").read_text()
    for module in COMMANDS:
        name = module.__name__.rsplit(".", 1)[-1].replace("_", "-")
        assert f"`gaitsynth {name}`" in text, name
