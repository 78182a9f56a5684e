"""``gs.synthesis``: controller synthesis: controller families, objectives (ν, margins, TCOT), the thesis controller
derived from the regions, and closed-loop simulation with noise thresholds (thesis Ch. 6, App. D)."""

from .controllers import AbsValueStepSize, Controller, PiecewiseLinear, PiecewisePushoff
from .design import (
                     ControllerMetrics,
                     DesignContext,
                     controller_metrics,
                     design_context,
                     fit_step_time_slope,
                     max_margin_slope,
                     thesis_controller,
)
from .export import ControllerExport, check_c, describe
from .families import controller_family
from .objectives import (
                     DEFAULT_OBJECTIVES,
                     OBJECTIVES,
                     ObjectiveSettings,
                     TCOTConstants,
                     best_relative_error,
                     evaluate_objectives,
                     min_tcot,
                     pushoff_interval,
                     relative_error,
                     signed_distance,
                     tcot_step,
)
from .pareto import METHODS, ParetoFront, ParetoPoint, ParetoSettings, optimal_controller, pareto_front, parse_weights, select
from .simulate import SimulationResult, simulate, threshold, tolerance_surface

__all__ = [
    "AbsValueStepSize", "Controller", "PiecewiseLinear", "PiecewisePushoff", "DesignContext",
    "controller_metrics", "design_context", "fit_step_time_slope", "thesis_controller",
    "TCOTConstants", "best_relative_error", "min_tcot", "pushoff_interval", "relative_error",
    "signed_distance", "tcot_step", "SimulationResult", "simulate", "threshold",
    "tolerance_surface", "ControllerMetrics", "max_margin_slope", "ControllerExport", "controller_family",
    "ObjectiveSettings", "evaluate_objectives", "ParetoFront", "ParetoPoint", "ParetoSettings", "pareto_front", "select",
    "check_c", "describe", "DEFAULT_OBJECTIVES", "OBJECTIVES", "METHODS", "optimal_controller", "parse_weights",
]
