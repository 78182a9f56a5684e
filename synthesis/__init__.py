"""Controller synthesis: controller families, objectives (ν, margins, TCOT), the thesis controller
derived from the regions, and closed-loop simulation with noise thresholds (thesis Ch. 6, App. D)."""

from .controllers import AbsValueStepSize, Controller, PiecewiseLinear, PiecewisePushoff
from .design import DesignContext, controller_metrics, design_context, fit_step_time_slope, thesis_controller
from .objectives import (
                     TCOTConstants,
                     best_relative_error,
                     min_tcot,
                     pushoff_interval,
                     relative_error,
                     signed_distance,
                     tcot_step,
)
from .simulate import SimulationResult, simulate, threshold, tolerance_surface

__all__ = [
    "AbsValueStepSize", "Controller", "PiecewiseLinear", "PiecewisePushoff", "DesignContext",
    "controller_metrics", "design_context", "fit_step_time_slope", "thesis_controller",
    "TCOTConstants", "best_relative_error", "min_tcot", "pushoff_interval", "relative_error",
    "signed_distance", "tcot_step", "SimulationResult", "simulate", "threshold",
    "tolerance_surface",
]
