"""The reproduction report: report.md, a self-contained report.html (figures embedded),
claims.json and per-study results (.npz arrays + .json metadata)."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import Any

import numpy as np

from ..io import atomic_write_bytes, atomic_write_text, dumps
from .claims import StudyOutput

__all__ = ["write_report", "save_study"]


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def save_study(out: Path, study: StudyOutput, meta: dict[str, Any]) -> None:
    """results/<study>.npz (arrays) and results/<study>.json (metadata and claims), atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in study.arrays.items()})  # type: ignore[arg-type]  # numpy stub: **kwds vs allow_pickle
    atomic_write_bytes(out / "results" / f"{study.name}.npz", buf.getvalue())
    doc = {"study": study.name, "chapter": study.chapter, "summary": study.summary,
           "figures": [{"id": f, "path": str(Path(p).relative_to(out)), "caption": c} for f, p, c in study.figures],
           "claims": [c.to_json() for c in study.claims], **meta, **study.meta}
    atomic_write_text(out / "results" / f"{study.name}.json", dumps(doc))


def write_report(out: Path, studies: list[StudyOutput], header: dict[str, Any]) -> dict[str, int]:
    """Write report.md, report.html and claims.json; return the count of claims per status."""
    claims = [c for s in studies for c in s.claims]
    atomic_write_text(out / "claims.json", dumps([c.to_json() for c in claims]))
    counts = {k: sum(c.status == k for c in claims) for k in ("reproduced", "differs", "new")}
    md = ["# gaitsynth reproduction report", "",
          f"Thesis: *Using controllability of simple models to generate maximally robust walking-robot "
          f"controllers* (Zaytsev).  gaitsynth {header.get('version')} (commit {header.get('commit') or 'unknown'}), "
          f"mode: {header.get('mode')}, {header.get('seconds', 0):.0f} s.", "",
          f"**Claims: {len(claims)}** — {counts['reproduced']} reproduced, {counts['differs']} differ "
          f"(each explained below), {counts['new']} new.", ""]
    for s in studies:
        md += [f"## {s.chapter} — study `{s.name}`", "", s.summary, ""]
        md += ["| id | section | claim | thesis | ours | tolerance | status |",
               "|---|---|---|---|---|---|---|"]
        for c in s.claims:
            md.append(f"| {c.id} | {c.section} | {c.description} | {_fmt(c.thesis)} | {_fmt(c.ours)} | "
                      f"{_fmt(c.tolerance)} | **{c.status}** |")
        md.append("")
        for c in s.claims:
            if c.status == "differs" or c.explanation:
                md += [f"- **{c.id}** ({c.status}): {c.explanation}"]
        md.append("")
        for fig_id, path, caption in s.figures:
            rel = Path(path).relative_to(out)
            md += [f"### Figure {fig_id}", "", f"![Figure {fig_id}]({rel})", "", caption, ""]
    atomic_write_text(out / "report.md", "\n".join(md))
    atomic_write_text(out / "report.html", _html(out, studies, counts, header))
    return counts


def _html(out: Path, studies: list[StudyOutput], counts: dict[str, int], header: dict[str, Any]) -> str:
    e = html.escape
    css = ("body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}"
           "table{border-collapse:collapse;font-size:0.9em;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 6px}"
           "th{background:#f0f0f0}.reproduced{color:#1a7f37}.differs{color:#b35900}.new{color:#0550ae}"
           "img{max-width:100%;border:1px solid #eee}figure{margin:1.5em 0}figcaption{font-size:0.9em;color:#555}")
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>gaitsynth report</title><style>{css}</style></head><body>",
             "<h1>gaitsynth reproduction report</h1>",
             f"<p>gaitsynth {e(str(header.get('version')))}, commit {e(str(header.get('commit') or 'unknown'))}, "
             f"mode {e(str(header.get('mode')))}, {header.get('seconds', 0):.0f} s.</p>",
             f"<p><b>{sum(counts.values())} claims</b>: {counts['reproduced']} reproduced, {counts['differs']} differ, "
             f"{counts['new']} new.</p>"]
    for s in studies:
        parts.append(f"<h2>{e(s.chapter)} — study <code>{e(s.name)}</code></h2><p>{e(s.summary)}</p>")
        parts.append("<table><tr><th>id</th><th>section</th><th>claim</th><th>thesis</th><th>ours</th>"
                     "<th>tolerance</th><th>status</th></tr>")
        for c in s.claims:
            parts.append(f"<tr><td>{e(c.id)}</td><td>{e(c.section)}</td><td>{e(c.description)}</td>"
                         f"<td>{e(_fmt(c.thesis))}</td><td>{e(_fmt(c.ours))}</td><td>{e(_fmt(c.tolerance))}</td>"
                         f"<td class='{c.status}'>{c.status}</td></tr>")
        parts.append("</table><ul>")
        for c in s.claims:
            if c.explanation:
                parts.append(f"<li><b>{e(c.id)}</b> ({c.status}): {e(c.explanation)}</li>")
        parts.append("</ul>")
        for fig_id, path, caption in s.figures:
            data = base64.b64encode(Path(path).read_bytes()).decode()
            parts.append(f"<figure><img alt='Figure {e(fig_id)}' src='data:image/png;base64,{data}'>"
                         f"<figcaption><b>Figure {e(fig_id)}.</b> {e(caption)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)
