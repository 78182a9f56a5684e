"""Step records for `gaitsynth step`: reading steps from CSV, evaluating them, a table, and the
JSON document, all a block of rows at a time (a CSV of millions of rows is held as one float
array, never as text or records)."""

from __future__ import annotations

import contextlib
import csv
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TextIO

import numpy as np

import gaitsynth as gs

from ...errors import ParameterError
from ...io import atomic_text_writer, iter_dumps

__all__ = ["BLOCK_ROWS", "read_steps_csv", "evaluate_steps", "iter_step_records", "format_table", "table_lines",
           "write_steps_json"]

BLOCK_ROWS = 10_000
"""Rows parsed, stepped and written at a time."""


@contextlib.contextmanager
def _open_csv(path: str | Path) -> Iterator[TextIO]:
    """The CSV as text: a file decoded as UTF-8 with or without a byte-order mark, or stdin for ``-``."""
    if str(path) == "-":
        yield sys.stdin
        return
    with open(path, encoding="utf-8-sig", newline="") as fh:
        yield fh


def _header(reader: Any, path: str | Path, columns: tuple[str, ...]) -> list[str]:
    """The header row (a byte-order mark left by stdin dropped), checked against ``columns``."""
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise ParameterError(f"{path}: empty CSV; expected a header {','.join(columns)}", parameter='path') from None
    if header:
        header[0] = header[0].lstrip("\ufeff").strip()
    if sorted(header) != sorted(columns):
        raise ParameterError(f"{path}: CSV header must be {','.join(columns)} (any order), "
                             f"got {','.join(header)}",
                             parameter='path', allowed=f"{','.join(columns)} (any order)")
    return header


def _parse_block(rows: list[list[str]], lines: list[int], path: str | Path, header: list[str]) -> np.ndarray:
    """The rows as floats in the header's order; a wrong field count, a field that is not a number
    or one that is not finite raises, naming the row (its line in the file) and the column."""
    for r, line in zip(rows, lines):
        if len(r) != len(header):
            raise ParameterError(f"{path}: row {line} has {len(r)} fields, expected {len(header)}", parameter='path')
    joined = "".join("".join(r) for r in rows)
    if not joined.isascii() or "_" in joined:   # float() takes '１' and '1_000'; a number here is plain ASCII
        for r, line in zip(rows, lines):
            for name, field in zip(header, r):
                if not field.isascii() or "_" in field:
                    raise ParameterError(f"{path}: row {line}, column {name}: {field.strip()!r} is not a number "
                                         "(ASCII digits without '_')",
                                         parameter='path')
    try:
        table = np.array(rows, dtype=float)
    except ValueError:
        for r, line in zip(rows, lines):
            for name, field in zip(header, r):
                try:
                    float(field)
                except ValueError:
                    raise ParameterError(f"{path}: row {line}, column {name}: {field.strip()!r} "
                                         "is not a number",
                                         parameter='path') from None
        raise
    bad = ~np.isfinite(table)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ParameterError(f"{path}: row {lines[i]}, column {header[j]}: {rows[i][j].strip()!r} is not a finite "
                             "number (NaN and infinities are not valid values)",
                             parameter='path')
    return table


def _blocks(reader: Any, path: str | Path, header: list[str], block_rows: int) -> Iterator[np.ndarray]:
    """The non-blank rows after the header, parsed ``block_rows`` at a time."""
    rows: list[list[str]] = []
    lines: list[int] = []
    for r in reader:
        if r and any(f.strip() for f in r):
            rows.append(r)
            lines.append(reader.line_num)
        if len(rows) == block_rows:
            yield _parse_block(rows, lines, path, header)
            rows, lines = [], []
    if rows:
        yield _parse_block(rows, lines, path, header)


def read_steps_csv(path: str | Path, columns: tuple[str, ...], *, block_rows: int = BLOCK_ROWS) -> np.ndarray:
    """Read a CSV whose header names exactly ``columns`` (any order); return rows in that order.

    Parameters
    ----------
    path : str or Path
        The CSV file (UTF-8, a byte-order mark allowed), or ``-`` for stdin.
    columns : tuple of str
        The column names, in the order of the result's columns.
    block_rows : int
        Rows parsed at a time (the text is never held whole).

    Returns
    -------
    numpy.ndarray
        ``(rows, len(columns))`` floats, all finite.

    Raises
    ------
    ParameterError
        On any malformed content, naming the file, the row (its line in the file) and the column:
        a wrong header, no rows, a wrong field count, a field that is not a number or not finite
        (NaN, inf), text that is not UTF-8.
    """
    try:
        with _open_csv(path) as fh:
            reader = csv.reader(fh)
            header = _header(reader, path, columns)
            order = [header.index(c) for c in columns]
            blocks = [block[:, order] for block in _blocks(reader, path, header, block_rows)]
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})", parameter='path') from None
    except csv.Error as exc:
        raise ParameterError(f"{path}: malformed CSV: {exc}", parameter='path') from None
    if not blocks:
        raise ParameterError(f"{path}: CSV has a header but no rows", parameter='path')
    return np.concatenate(blocks)


def evaluate_steps(model: gs.models.Model, table: np.ndarray) -> list[dict[str, Any]]:
    """Step every row ``(state..., control...)`` of ``table`` (the model's order); one readable
    record per row: the inputs, the next state (``None`` where the step failed), the failure
    message, step time and duration."""
    ns = len(model.state_names)
    result = model.step(table[:, :ns], table[:, ns:])
    names = model.state_names + model.control_names
    next_names = model.next_state_names
    reasons = result.reasons()
    records = []
    for k in range(table.shape[0]):
        rec: dict[str, Any] = {n: float(table[k, j]) for j, n in enumerate(names)}
        for j, n in enumerate(next_names):
            rec[n] = None if reasons[k] else float(result.next_state[k, j])
        rec["failure"] = None if (reason := reasons[k]) is None else reason.message
        t = float(result.step_time[k])
        rec["step_time"] = t if np.isfinite(t) else None
        rec["duration"] = None if reasons[k] else float(result.duration[k])
        records.append(rec)
    return records


def iter_step_records(model: gs.models.Model, table: np.ndarray, *, block_rows: int = BLOCK_ROWS) -> Iterator[dict[str, Any]]:
    """The records of :func:`evaluate_steps`, stepped ``block_rows`` rows at a time."""
    for start in range(0, table.shape[0], block_rows):
        yield from evaluate_steps(model, table[start:start + block_rows])


def table_lines(records: Iterable[dict[str, Any]]) -> Iterator[str]:
    """The lines of :func:`format_table`, one record at a time (none for no records)."""
    cols: list[str] | None = None

    def cell(v: Any) -> str:
        return "-" if v is None else f"{v:.6g}"

    for r in records:
        if cols is None:
            cols = [k for k in r if k != "failure"]
            yield "  ".join(f"{k:>10}" for k in cols) + "  result"
        yield ("  ".join(f"{cell(r[k]):>10}" for k in cols) + "  "
               + ("ok" if r["failure"] is None else f"FAIL: {r['failure']}"))


def format_table(records: list[dict[str, Any]]) -> str:
    """A fixed-width table of the step records, failures spelled out."""
    return "\n".join(table_lines(records))


def write_steps_json(target: str, head: dict[str, Any], records: Iterable[dict[str, Any]]) -> tuple[int, int]:
    """Write ``{**head, "steps": [records...]}`` as strict JSON (indent 2) record by record, to
    stdout for ``-`` or atomically to the file ``target`` (replaced only once complete).

    Parameters
    ----------
    target : str
        A file, or ``-`` for stdout.
    head : dict
        The members before ``"steps"``.
    records : iterable of dict
        The step records, consumed lazily.

    Returns
    -------
    tuple of int
        The number of records and of successful steps among them.
    """
    counts = [0, 0]

    def counted() -> Iterator[dict[str, Any]]:
        for rec in records:
            counts[0] += 1
            counts[1] += rec["failure"] is None
            yield rec

    pieces = iter_dumps(head, "steps", counted())
    if target == "-":
        sys.stdout.writelines(pieces)
    else:
        with atomic_text_writer(target) as fh:
            fh.writelines(pieces)
    return counts[0], counts[1]
