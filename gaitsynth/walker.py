"""``gs.walker``: the passive simplest walker (thesis Sec. 3.3): its periodic gaits on a slope, with
their Floquet multipliers, and the basin of attraction of the stable one."""

from __future__ import annotations

from .models.simplest_walker import SimplestWalker
from .models.walker_gaits import PassiveGait
from .models.walker_gaits import gaits as _gaits
from .regions.passive_basin import PassiveBasin, passive_basin

__all__ = ["SimplestWalker", "PassiveGait", "passive_gaits", "PassiveBasin", "passive_basin"]


def passive_gaits(slope: float) -> list[PassiveGait]:
    """The one-step periodic gaits of the passive simplest walker on ``slope`` (thesis Sec. 3.3):
    the long-period and the short-period gait by Newton on the step map, continued from
    γ = 0.009 in adaptive steps (seconds at any slope), with their Floquet multipliers.

    Parameters
    ----------
    slope : float
        The slope γ in radians, 0 < γ < π/4.

    Returns
    -------
    list of PassiveGait
        The gaits found (none where the continuation loses them).

    Raises
    ------
    ParameterError
        For a slope outside (0, π/4), or a continuation that needs more than its budget of
        Newton solves (the message names the slope).
    """
    return _gaits(slope)
