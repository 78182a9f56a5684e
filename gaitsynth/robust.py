"""``gs.robust``: robustness to noise: the robustness limit M* of a model (thesis Sec. 2.2.2), the
noise thresholds of a controller by simulation (App. D) and guaranteed, and the most robust
controller."""

from __future__ import annotations

from .models.noise import Noise, NoisyModel
from .regions.robust import KernelAt, LimitSettings, RobustnessLimit, robustness_limit
from .synthesis.guaranteed import GuaranteedTolerance, GuaranteeSettings, closed_loop_invariant, guaranteed_tolerance
from .synthesis.most_robust import MostRobust, MostRobustSettings, most_robust_controller
from .synthesis.robustness import Robustness, RobustnessSettings, robustness, simulated_threshold, simulated_thresholds, simulated_thresholds_of

__all__ = ["Noise", "NoisyModel", "KernelAt", "LimitSettings", "RobustnessLimit", "robustness_limit",
           "Robustness", "RobustnessSettings", "robustness", "simulated_threshold", "simulated_thresholds",
           "simulated_thresholds_of", "GuaranteeSettings", "GuaranteedTolerance", "closed_loop_invariant",
           "guaranteed_tolerance", "MostRobust", "MostRobustSettings", "most_robust_controller"]
