"""Step records for `gaitsynth step`: reading steps from CSV, evaluating them, a table."""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import GaitsynthError
from ...models import Model

__all__ = ["read_steps_csv", "evaluate_steps", "format_table"]


def read_steps_csv(path: str | Path, columns: tuple[str, ...]) -> np.ndarray:
    """Read a CSV whose header names exactly ``columns`` (any order); return rows in that order.

    Raises ``ValueError`` naming the file, the row and the column on any malformed content.
    """
    text = Path(path).read_text() if str(path) != "-" else sys.stdin.read()
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise GaitsynthError(f"{path}: empty CSV; expected a header {','.join(columns)}") from None
    if sorted(header) != sorted(columns):
        raise GaitsynthError(f"{path}: CSV header must be {','.join(columns)} (any order), "
                         f"got {','.join(header)}")
    order = [header.index(c) for c in columns]
    rows = [r for r in reader if r and any(f.strip() for f in r)]
    if not rows:
        raise GaitsynthError(f"{path}: CSV has a header but no rows")
    for i, r in enumerate(rows, start=2):
        if len(r) != len(columns):
            raise GaitsynthError(f"{path}: row {i} has {len(r)} fields, expected {len(columns)}")
    try:
        table = np.array(rows, dtype=float)
    except ValueError:
        for i, r in enumerate(rows, start=2):
            for name, field in zip(header, r):
                try:
                    float(field)
                except ValueError:
                    raise GaitsynthError(f"{path}: row {i}, column {name}: {field.strip()!r} "
                                     "is not a number") from None
        raise
    if np.isnan(table).any():
        i, j = np.argwhere(np.isnan(table))[0]
        raise GaitsynthError(f"{path}: row {i + 2}, column {header[j]}: NaN is not a valid value")
    return table[:, order]


def evaluate_steps(model: Model, table: np.ndarray) -> list[dict[str, Any]]:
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


def format_table(records: list[dict[str, Any]]) -> str:
    """A fixed-width table of the step records, failures spelled out."""
    if not records:
        return ""
    keys = list(records[0])
    cols = [k for k in keys if k != "failure"]

    def cell(v: Any) -> str:
        return "-" if v is None else f"{v:.6g}"

    lines = ["  ".join(f"{k:>10}" for k in cols) + "  result"]
    for r in records:
        lines.append("  ".join(f"{cell(r[k]):>10}" for k in cols) + "  "
                     + ("ok" if r["failure"] is None else f"FAIL: {r['failure']}"))
    return "\n".join(lines)
