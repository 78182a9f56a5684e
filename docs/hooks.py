"""MkDocs hooks: the package in its installed layout for the API reference, and the command-line
reference generated from the argparse parsers (so it cannot drift from the code).

The checkout keeps ``models/``, ``regions/``, ``synthesis/`` and ``studies/`` beside ``gaitsynth/``
(the wheel maps them under it); the API reference reads a tree of links in that layout,
``.docs-tree/gaitsynth``, made here when MkDocs loads this file (as ``tools/typecheck`` does).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TREE = ROOT / ".docs-tree"
MARKER = "<!-- cli-reference -->"


def _link_tree() -> None:
    if TREE.exists():
        shutil.rmtree(TREE)
    pkg = TREE / "gaitsynth"
    pkg.mkdir(parents=True)
    for f in (ROOT / "gaitsynth").iterdir():
        if f.suffix == ".py" or f.name == "py.typed":
            os.symlink(f, pkg / f.name)
    for sub in ("models", "regions", "synthesis", "studies"):
        os.symlink(ROOT / sub, pkg / sub)


_link_tree()
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def cli_reference() -> str:
    """Markdown of ``gaitsynth --help`` and every command's ``--help``, as the parsers print them."""
    os.environ.setdefault("COLUMNS", "100")
    from gaitsynth.studies.cli import build_parser
    parser = build_parser()
    parts = ["## `gaitsynth`", "", "```text", parser.format_help().rstrip(), "```", ""]
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        parts += [f"## `gaitsynth {name}`", "", "```text", p.format_help().rstrip(), "```", ""]
    return "\n".join(parts)


def on_page_markdown(markdown: str, page, config, files) -> str:  # noqa: ANN001 (MkDocs' hook signature)
    if MARKER in markdown:
        return markdown.replace(MARKER, cli_reference())
    return markdown
