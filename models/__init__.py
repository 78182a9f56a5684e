"""Models: the 2D IP (with Cornell Ranger's preset), the 2D LIP, the 3D IP and the passive simplest
walker, on one protocol (:mod:`.base`); ``make_model(name, **limits)`` builds one by its
command-line name."""

from __future__ import annotations

from ..errors import ParameterError
from .base import CASADI, NUMPY, Box, Equations, FailureReason, Model, Row, StepModel, StepResult, check_limit
from .bounded import Bounded, BoundsParams
from .builder import Outcome, step_model
from .checks import ModelCheck, check_model
from .ip2d import IP2D, IP2DFailure, IP2DParams
from .ip3d import IP3D, IP3DFailure, IP3DParams
from .lip2d import LIP2D, LIP2DFailure, LIP2DParams
from .lip_capture import CaptureFailure, CaptureParams, LIPCapture, capture_radius
from .loader import model_class
from .ranger import NOMINAL_VELOCITY, RANGER_LIMITS, NominalGait, ranger_model, ranger_nominal
from .simplest_walker import SimplestWalker, WalkerFailure, WalkerParams

__all__ = [
    "MODEL_NAMES", "MODEL_LIMITS", "make_model", "Box", "Equations", "FailureReason", "Model", "Row",
    "StepModel", "StepResult", "NUMPY", "CASADI", "check_limit", "IP2D", "IP2DFailure", "IP2DParams",
    "LIP2D", "LIP2DFailure", "LIP2DParams", "RANGER_LIMITS", "NominalGait", "ranger_model",
    "ranger_nominal", "IP3D", "IP3DFailure", "IP3DParams", "SimplestWalker", "WalkerFailure", "WalkerParams",
    "LIPCapture", "CaptureFailure", "CaptureParams", "capture_radius", "Bounded", "BoundsParams",
    "step_model", "Outcome", "check_model", "ModelCheck",
    "model_class", "NOMINAL_VELOCITY",
]

MODEL_LIMITS: dict[str, tuple[str, ...]] = {
    "ip2d": ("p_max", "t_min", "x_max"),
    "lip2d": ("l_max", "t_min"),
    "ranger": ("p_max", "t_min", "x_max"),
    "ip3d": ("p_max", "t_min", "x_max", "z_max"),
    "lip-capture": ("step_max", "t_min"),
}
"""The limits each model accepts."""

MODEL_NAMES = tuple(MODEL_LIMITS)


def make_model(name: str, **limits: float | None) -> Model:
    """Build a model by its command-line name; ``None`` limits keep the model's default.

    Parameters
    ----------
    name : {"ip2d", "lip2d", "ranger", "ip3d", "lip-capture"}
        The model.
    **limits : float or None
        The limits the model takes (see :data:`MODEL_LIMITS`).

    Returns
    -------
    Model

    Raises
    ------
    ParameterError
        For an unknown model, a limit the model does not have, or a limit outside its range.
    """
    if name not in MODEL_LIMITS:
        raise ParameterError(f"model must be one of {', '.join(MODEL_NAMES)}; got {name!r}",
                             parameter='model', allowed=f"one of {', '.join(MODEL_NAMES)}")
    given = {k: v for k, v in limits.items() if v is not None}
    unknown = sorted(set(given) - set(MODEL_LIMITS[name]))
    if unknown:
        raise ParameterError(f"{', '.join(unknown)} does not apply to model {name} "
                             f"(it takes {', '.join(MODEL_LIMITS[name])})",
                             parameter=', '.join(unknown))
    if name == "ip2d":
        return IP2D(**given)
    if name == "ranger":
        return ranger_model(**given)
    if name == "ip3d":
        return IP3D(**given)
    if name == "lip-capture":
        return LIPCapture(**given)
    return LIP2D(**given)
