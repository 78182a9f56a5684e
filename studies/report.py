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
from .claims import Claim, StudyOutput, audit, project_targets, tally, thesis_claims

__all__ = ["write_report", "save_study"]


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


COMPARISON_SIGN = {"equal": "=", "at_most": "≤", "at_least": "≥"}


def _cited(c: Claim) -> str:
    """The cited value as printed, with the stated comparison (e.g. "≤ 0.62")."""
    if c.thesis_text is None:
        return "—"
    sign = COMPARISON_SIGN[c.comparison]
    return (f"{sign} {c.thesis_text}" if c.comparison != "equal" else c.thesis_text) + (
        "" if c.source == "thesis" else " *")


def _tolerance(c: Claim) -> str:
    return "—" if c.tolerance is None else f"{c.tolerance:.2g} ({c.basis})"


def _commit(header: dict[str, Any]) -> str:
    """The commit of the code as the report's head names it (gaitsynth.provenance)."""
    commit = header.get("commit")
    return "unknown" if not commit else str(commit) + (" (modified)" if header.get("dirty") else "")


def _status(c: Claim) -> str:
    return f"same as {c.same_as}" if c.same_as is not None else c.status


def _notes(c: Claim) -> str:
    note = c.explanation
    if c.source != "thesis":
        note = (note + "; " if note else "") + f"* the cited value is from {c.source}"
    return note


def save_study(out: Path, study: StudyOutput, meta: dict[str, Any]) -> None:
    """results/<study>.npz (arrays) and results/<study>.json (metadata and claims), atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in study.arrays.items()})  # type: ignore[arg-type]  # numpy stub: **kwds vs allow_pickle
    atomic_write_bytes(out / "results" / f"{study.name}.npz", buf.getvalue())
    doc = {"study": study.name, "chapter": study.chapter, "summary": study.summary,
           "figures": [{"id": f, "path": str(Path(p).relative_to(out)), "caption": c} for f, p, c in study.figures],
           "claims": [c.to_json() for c in study.claims], "checks": [c.to_json() for c in study.checks],
           **meta, **study.meta}
    atomic_write_text(out / "results" / f"{study.name}.json", dumps(doc))


def _unchecked(study: StudyOutput) -> str:
    """The mark every claim of a study carries when one of the study's checks failed."""
    failed = [c.id for c in study.checks if not c.passed]
    return f" (check failed: {', '.join(failed)})" if failed else ""


def write_report(out: Path, studies: list[StudyOutput], header: dict[str, Any]) -> dict[str, int]:
    """Write report.md, report.html, claims.json (the thesis' claims) and targets.json (the
    project's own targets); return the thesis tally (claims per status, :func:`~.claims.tally`).

    Every status was computed from the claim's numbers and stated comparison (studies.claims);
    ids are unique, a second statement of one quantity is a reference (``same_as``) and not
    counted, the project's targets are tabled apart, and checks of the computation are listed apart.
    What :func:`~.claims.audit` finds is listed in the report's head."""
    everything = [c for s in studies for c in s.claims]
    ids = [c.id for c in everything]
    if len(set(ids)) != len(ids):
        raise RuntimeError(f"claim ids counted twice: {sorted({i for i in ids if ids.count(i) > 1})}")
    claims = thesis_claims(everything)
    targets = project_targets(everything)
    problems = audit(everything)
    checks = [c for s in studies for c in s.checks]
    atomic_write_text(out / "claims.json", dumps([c.to_json() for c in claims]))
    atomic_write_text(out / "targets.json", dumps([c.to_json() for c in targets]))
    counts = tally(everything)
    refs = sum(c.same_as is not None for c in claims)
    failed_checks = [c.id for c in checks if not c.passed]
    md = ["# gaitsynth reproduction report", "",
          f"Thesis: *Using controllability of simple models to generate maximally robust walking-robot "
          f"controllers* (Zaytsev).  gaitsynth {header.get('version')} (commit {_commit(header)}), "
          f"mode: {header.get('mode')}, {header.get('seconds', 0):.0f} s.", "",
          f"**Claims: {sum(counts.values())} distinct** — {counts['reproduced']} reproduced, {counts['differs']} differ "
          f"(each explained below), {counts['new']} new; {refs} second statements of a claimed quantity are listed "
          "as references (same), not counted.  Every status follows from the numbers: equality within "
          "the tolerance shown (half a unit of the last digit the thesis prints, or finer), or the bound the thesis "
          f"states (≤, ≥).  The project's own targets ({len(targets)}) are tabled apart, not counted.  "
          f"Checks of the computation: {len(checks)}, "
          + (f"**{len(failed_checks)} failed: {', '.join(failed_checks)}**." if failed_checks else "all passed."), ""]
    if problems:
        md += ["**Audit of the claims table:** " + "; ".join(problems), ""]
    for s in studies:
        md += [f"## {s.chapter} — study `{s.name}`", "", s.summary, ""]
        md += ["| id | section | claim | thesis | ours | tolerance (basis) | status |",
               "|---|---|---|---|---|---|---|"]
        mark = _unchecked(s)
        for c in thesis_claims(s.claims):
            md.append(f"| {c.id} | {c.section} | {c.description} | {_cited(c)} | {_fmt(c.ours)} | "
                      f"{_tolerance(c)} | **{_status(c)}**{mark} |")
        md.append("")
        for c in thesis_claims(s.claims):
            if _notes(c):
                md += [f"- **{c.id}** ({c.status}): {_notes(c)}"]
        if s.checks:
            md += ["", "Checks: " + "; ".join(f"{c.id} {c.value:.2g} (|·| <= {c.tolerance:.2g}: "
                                              f"{'passed' if c.passed else 'FAILED'})" for c in s.checks)]
        md.append("")
        for fig_id, path, caption in s.figures:
            rel = Path(path).relative_to(out)
            md += [f"### Figure {fig_id}", "", f"![Figure {fig_id}]({rel})", "", caption, ""]
    if targets:
        md += ["## Project targets (not thesis claims; not in the tally)", "",
               "| id | study | target | bar | ours | status |", "|---|---|---|---|---|---|"]
        md += [f"| {c.id} | {s.name} | {c.description} | {_cited(c)} | {_fmt(c.ours)} | **{c.status}** |"
               for s in studies for c in project_targets(s.claims)]
        md += [""] + [f"- **{c.id}** ({c.status}): {_notes(c)}" for c in targets if _notes(c)] + [""]
    atomic_write_text(out / "report.md", "\n".join(md))
    atomic_write_text(out / "report.html", _html(out, studies, counts, header, problems))
    return counts


def _html(out: Path, studies: list[StudyOutput], counts: dict[str, int], header: dict[str, Any],
          problems: list[str]) -> str:
    e = html.escape
    css = ("body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}"
           "table{border-collapse:collapse;font-size:0.9em;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 6px}"
           "th{background:#f0f0f0}.reproduced{color:#1a7f37}.differs{color:#b35900}.new{color:#0550ae}"
           "img{max-width:100%;border:1px solid #eee}figure{margin:1.5em 0}figcaption{font-size:0.9em;color:#555}")
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>gaitsynth report</title><style>{css}</style></head><body>",
             "<h1>gaitsynth reproduction report</h1>",
             f"<p>gaitsynth {e(str(header.get('version')))}, commit {e(_commit(header))}, "
             f"mode {e(str(header.get('mode')))}, {header.get('seconds', 0):.0f} s.</p>",
             f"<p><b>{sum(counts.values())} claims</b>: {counts['reproduced']} reproduced, {counts['differs']} differ, "
             f"{counts['new']} new (the project's own targets and second statements of a claimed quantity "
             "not counted).</p>"]
    if problems:
        parts.append(f"<p><b>Audit of the claims table:</b> {e('; '.join(problems))}</p>")
    for s in studies:
        parts.append(f"<h2>{e(s.chapter)} — study <code>{e(s.name)}</code></h2><p>{e(s.summary)}</p>")
        parts.append("<table><tr><th>id</th><th>section</th><th>claim</th><th>thesis</th><th>ours</th>"
                     "<th>tolerance (basis)</th><th>status</th></tr>")
        for c in thesis_claims(s.claims):
            parts.append(f"<tr><td>{e(c.id)}</td><td>{e(c.section)}</td><td>{e(c.description)}</td>"
                         f"<td>{e(_cited(c))}</td><td>{e(_fmt(c.ours))}</td><td>{e(_tolerance(c))}</td>"
                         f"<td class='{c.status}'>{e(_status(c))}{e(_unchecked(s))}</td></tr>")
        parts.append("</table><ul>")
        for c in thesis_claims(s.claims):
            if _notes(c):
                parts.append(f"<li><b>{e(c.id)}</b> ({c.status}): {e(_notes(c))}</li>")
        for k in s.checks:
            parts.append(f"<li>check <b>{e(k.id)}</b>: {e(k.description)}: {k.value:.2g} "
                         f"({'passed' if k.passed else 'FAILED'})</li>")
        parts.append("</ul>")
        for fig_id, path, caption in s.figures:
            data = base64.b64encode(Path(path).read_bytes()).decode()
            parts.append(f"<figure><img alt='Figure {e(fig_id)}' src='data:image/png;base64,{data}'>"
                         f"<figcaption><b>Figure {e(fig_id)}.</b> {e(caption)}</figcaption></figure>")
    targets = [(s.name, c) for s in studies for c in project_targets(s.claims)]
    if targets:
        parts.append("<h2>Project targets (not thesis claims; not in the tally)</h2><table><tr><th>id</th><th>study</th>"
                     "<th>target</th><th>bar</th><th>ours</th><th>status</th><th>notes</th></tr>")
        parts += [f"<tr><td>{e(c.id)}</td><td>{e(n)}</td><td>{e(c.description)}</td><td>{e(_cited(c))}</td>"
                  f"<td>{e(_fmt(c.ours))}</td><td class='{c.status}'>{c.status}</td><td>{e(_notes(c))}</td></tr>"
                  for n, c in targets]
        parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts)
