"""Figures of regions in the thesis' layout: (a) the sets X_n on the state axis, (b), (c) the
extended regions per control.  matplotlib is imported when a figure is drawn; functions take an
Axes (or make one) and return it; nothing is shown and no global state changes."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .sequences import RegionSequence
    from .sets import ExtendedRegion, IntervalSet

__all__ = ["axes_or_new", "plot_sets", "plot_extended", "sequence_figure", "CONTROL_LABELS",
           "STATE_LABEL", "SET_SYMBOL", "state_label"]

CONTROL_LABELS = {"x": r"step size $x_{st}$", "p": r"push-off $p$", "t": r"step time $t_{st}$"}
STATE_LABEL = {"ip2d": r"midstance velocity $\dot\theta_0$", "ranger": r"midstance velocity $\dot\theta_0$",
               "lip2d": r"midstance velocity $v_0$", "lip-capture": r"capture point $r$ (from the stance foot)"}
SET_SYMBOL = {"controllable": "C", "viable": "V", "strict": r"\hat{C}"}


def state_label(model: Any) -> str:
    """The state axis' label: the thesis' words for a built-in model, else the model's own state
    name (``omega``), "state" only where the model has none."""
    name = getattr(model, "name", "")
    if name in STATE_LABEL:
        return STATE_LABEL[name]
    names: tuple[str, ...] = tuple(getattr(model, "state_names", ()))
    return str(names[0]) if len(names) == 1 else "state"


def axes_or_new(ax: Any = None, figsize: tuple[float, float] = (6.0, 4.2)) -> Any:
    """``ax`` itself, or the Axes of a new figure."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt
    _, ax = plt.subplots(figsize=figsize, constrained_layout=True)
    return ax


def _levels(seq: RegionSequence, ns: Sequence[int] | None) -> list[int]:
    last = seq.n
    if ns is None:
        ns = [n for n in (0, 1, 2, 3, 5) if n <= last]
    return sorted({min(n, last) for n in ns})


def _colors(k: int) -> list[Any]:
    import matplotlib.pyplot as plt
    return [plt.cm.viridis(0.15 + 0.75 * i / max(1, k - 1)) for i in range(k)]


def plot_sets(ax: Any, seq: RegionSequence, ns: Sequence[int] | None = None, *,
              state_label: str = "state") -> Any:
    """One row per n: the intervals of X_n, and X_∞ on top."""
    sym = SET_SYMBOL[seq.kind]
    levels = _levels(seq, ns)
    rows: list[tuple[str, IntervalSet]] = [(f"${sym}_{{{n}}}$", seq.sets[n]) for n in levels]
    known = seq.limit.known
    inf_label = rf"${sym}_\infty$" if known else rf"${sym}_{{{seq.n}}}$ (not converged)"
    rows.append((inf_label, seq.infinity if known else seq.last))
    for y, ((_, s), col) in enumerate(zip(rows, _colors(len(rows)))):
        for lo, hi in s.intervals:
            if hi - lo < 1e-9:
                ax.plot([lo], [y], "o", color=col, ms=5)
            else:
                ax.plot([lo, hi], [y, y], "-", color=col, lw=6, solid_capstyle="butt")
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.set_ylim(-0.7, len(rows) - 0.3)
    ax.set_xlabel(state_label)
    ax.grid(axis="x", alpha=0.3)
    return ax


def plot_extended(ax: Any, seq: RegionSequence, control: str, ns: Sequence[int] | None = None, *,
                  state_label: str = "state") -> Any:
    """Filled extended regions X̄_n^u (largest first, so nested regions stay visible), with the
    boundary of X̄_∞^u drawn in black."""
    sym = SET_SYMBOL[seq.kind]
    levels = [n for n in _levels(seq, ns) if seq.extended[control][n] is not None]
    cols = _colors(len(levels))
    for n, col in reversed(list(zip(levels, cols))):
        region = seq.extended[control][n]
        assert region is not None
        fill_region(ax, region, color=col, alpha=0.9, label=rf"$\bar{{{sym}}}_{{{n}}}^{{{control}}}$")
    inf = seq.extended[control][-1]
    if inf is not None:
        outline_region(ax, inf, label=rf"$\bar{{{sym}}}_\infty^{{{control}}}$")
    ax.set_xlabel(state_label)
    ax.set_ylabel(CONTROL_LABELS.get(control, control))
    ax.legend(loc="best", fontsize=8, framealpha=0.8)
    ax.grid(alpha=0.3)
    return ax


def fill_region(ax: Any, region: ExtendedRegion, **kw: Any) -> None:
    """Fill every band of an extended region."""
    label = kw.pop("label", None)
    for k in range(region.bands.shape[1]):
        lo, hi = region.bands[:, k, 0], region.bands[:, k, 1]
        ax.fill_between(region.v0, lo, hi, where=~np.isnan(lo), lw=0, label=label if k == 0 else None,
                        interpolate=False, **kw)


def outline_region(ax: Any, region: ExtendedRegion, **kw: Any) -> None:
    """Draw the lower and upper envelope of an extended region in black."""
    lo, hi = region.envelope()
    ax.plot(region.v0, hi, "k-", lw=1.2, **kw)
    ax.plot(region.v0, lo, "k-", lw=1.2)


def sequence_figure(seq: RegionSequence, *, title: str, state_label: str = "state",
                    ns: Sequence[int] | None = None) -> tuple[Any, Any]:
    """The thesis layout: (a) sets, then one panel per control; returns (fig, axes)."""
    import matplotlib.pyplot as plt
    controls = [c for c in seq.extended if seq.extended[c][-1] is not None]
    fig, axes = plt.subplots(1, 1 + len(controls), figsize=(4.6 * (1 + len(controls)), 4.0),
                             constrained_layout=True, squeeze=False)
    axes = axes[0]
    plot_sets(axes[0], seq, ns, state_label=state_label)
    axes[0].set_title("(a)")
    for k, (ax, c) in enumerate(zip(axes[1:], controls)):
        plot_extended(ax, seq, c, ns, state_label=state_label)
        ax.set_title(f"({chr(ord('b') + k)})")
    fig.suptitle(title)
    return fig, axes
