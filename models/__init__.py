"""Step models: the 2D IP (with Cornell Ranger's preset), the 2D LIP and the 3D IP.

``make_model(name, **limits)`` builds a model by its command-line name.
"""

from __future__ import annotations

from .base import Box, FailureReason, Row, StepModel, StepResult
from .ip2d import IP2D, IP2DFailure, IP2DParams
from .ip3d import IP3D, IP3DFailure, IP3DParams
from .lip2d import LIP2D, LIP2DFailure, LIP2DParams
from .ranger import RANGER_LIMITS, NominalGait, ranger_model, ranger_nominal

__all__ = [
    "MODEL_NAMES", "MODEL_LIMITS", "make_model", "Box", "FailureReason", "Row", "StepModel",
    "StepResult", "IP2D", "IP2DFailure", "IP2DParams", "LIP2D", "LIP2DFailure", "LIP2DParams",
    "RANGER_LIMITS", "NominalGait", "ranger_model", "ranger_nominal", "IP3D", "IP3DFailure",
    "IP3DParams",
]

MODEL_LIMITS: dict[str, tuple[str, ...]] = {
    "ip2d": ("p_max", "t_min", "x_max"),
    "lip2d": ("l_max", "t_min"),
    "ranger": ("p_max", "t_min", "x_max"),
    "ip3d": ("p_max", "t_min", "x_max", "z_max"),
}
"""The limits each model accepts."""

MODEL_NAMES = tuple(MODEL_LIMITS)


def make_model(name: str, **limits: float | None) -> StepModel:
    """Build a model by name; ``None`` limits keep the model's default.

    Raises ``ValueError`` for an unknown model, a limit the model does not have, or a limit
    outside its allowed range.
    """
    if name not in MODEL_LIMITS:
        raise ValueError(f"model must be one of {', '.join(MODEL_NAMES)}; got {name!r}")
    given = {k: v for k, v in limits.items() if v is not None}
    unknown = sorted(set(given) - set(MODEL_LIMITS[name]))
    if unknown:
        raise ValueError(f"{', '.join(unknown)} does not apply to model {name} "
                         f"(it takes {', '.join(MODEL_LIMITS[name])})")
    if name == "ip2d":
        return IP2D(**given)
    if name == "ranger":
        return ranger_model(**given)
    if name == "ip3d":
        return IP3D(**given)  # type: ignore[return-value]
    return LIP2D(**given)

