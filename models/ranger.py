"""Cornell Ranger's IP proxy (thesis Sec. 6.1): the 2D IP with Ranger's limits and nominal gait."""

from __future__ import annotations

import dataclasses

from ..errors import ParameterError
from .ip2d import IP2D, IP2DParams

__all__ = ["RANGER_LIMITS", "NominalGait", "ranger_model", "ranger_nominal"]

RANGER_LIMITS = {"p_max": 0.3, "x_max": 0.9, "t_min": 0.4}
"""Ranger's actuator limits as IP constraints (eqs 6.1a-c; estimates of App. D.1-D.2)."""

NOMINAL_VELOCITY = 0.19   # Ranger's average midstance speed on its 65 km walk (eq. 6.2a)
NOMINAL_STEP = 0.35       # its average step length (eq. 6.2b)


@dataclasses.dataclass(frozen=True, kw_only=True)
class NominalGait:
    """A one-step periodic gait of the IP: velocity v, step size x and push-off p with v -> v."""

    v: float
    x: float
    p: float


def ranger_model(**overrides: float) -> IP2D:
    """The IP model of Ranger (eq. 6.1); keyword overrides replace individual limits."""
    return IP2D(IP2DParams(**{**RANGER_LIMITS, **overrides}))


def ranger_nominal(model: IP2D | None = None, *, v: float = NOMINAL_VELOCITY,
                   x: float = NOMINAL_STEP) -> NominalGait:
    """Ranger's nominal gait (6.2): p* solves the Poincaré map 3.14 with v0 = v1 = v (6.2c).

    Parameters
    ----------
    model : IP2D, optional
        The IP the gait is computed for (default: Ranger's proxy).
    v, x : float
        Midstance speed and step size (Ranger's averages, 6.2a-b).

    Returns
    -------
    NominalGait
        (v, x, p*) with the push-off solved from the map.

    Raises
    ------
    ParameterError
        Where no push-off makes (v, x) a fixed point of the model.
    """
    model = model if model is not None else ranger_model()
    p = float(model.pushoff_for(v, x, v))
    if not (p >= 0 and bool(model.step([[v]], [[x, p]]).ok[0])):
        raise ParameterError(f"no feasible push-off makes (v, x) = ({v:g}, {x:g}) a periodic gait of {model!r}", parameter='x')
    return NominalGait(v=v, x=x, p=p)
