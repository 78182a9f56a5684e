"""Saving figures of the studies (the region figures themselves live in
:mod:`gaitsynth.regions.plotting`)."""

from __future__ import annotations

import io
from typing import Any

from ..io import atomic_write_bytes
from ..regions.plotting import CONTROL_LABELS, SET_SYMBOL, STATE_LABEL, plot_extended, plot_sets, sequence_figure

__all__ = ["plot_sets", "plot_extended", "sequence_figure", "save_figure", "Figures", "CONTROL_LABELS",
           "SET_SYMBOL", "STATE_LABEL"]


def save_figure(fig: Any, path: Any) -> None:
    """Save through a temporary file (atomic), then close the figure."""
    import matplotlib.pyplot as plt
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


class Figures(list[tuple[str, str, str]]):
    """The figures of a study, as (id, path, caption): ``figures.save(fig, "3.4", caption)`` writes
    ``out/fig-3.4.png`` (atomically) and records it."""

    def __init__(self, out: Any) -> None:
        super().__init__()
        from pathlib import Path
        self.out = Path(out)

    def save(self, fig: Any, fig_id: str, caption: str) -> None:
        path = self.out / f"fig-{fig_id}.png"
        save_figure(fig, path)
        self.append((fig_id, str(path), caption))
