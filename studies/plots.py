"""Saving figures of the studies (the region figures themselves live in
:mod:`gaitsynth.regions.plotting`)."""

from __future__ import annotations

import io
from typing import Any

from ..io import atomic_write_bytes
from ..regions.plotting import CONTROL_LABELS, SET_SYMBOL, STATE_LABEL, plot_extended, plot_sets, sequence_figure

__all__ = ["plot_sets", "plot_extended", "sequence_figure", "save_figure", "CONTROL_LABELS",
           "SET_SYMBOL", "STATE_LABEL"]


def save_figure(fig: Any, path: Any) -> None:
    """Save through a temporary file (atomic), then close the figure."""
    import matplotlib.pyplot as plt
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
