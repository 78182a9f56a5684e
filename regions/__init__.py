"""``gs.regions``: set types, the parametric boundary-NLP engine, the grid engine, and the sequences of
viable, controllable, strict and extended regions (thesis Ch. 2, Sec. 2.7)."""

from .api import as_target, controllable, plane_regions, strict, viable
from .batch import RegionRequest, compute_many, start_many
from .convergence import SequenceLimit, paired_limits
from .grid import GridSettings, TransitionTable, grid_sequence
from .measures import extended_area_ratios, two_step_ratio, viable_not_controllable
from .nlp import BoundaryNLP, NLPSettings, SolverLog, install_interrupt_hooks, verify_region
from .one_step import MAX_STATE_RANGE, make_domain
from .parameters import ParameterRegions, parameter_regions, parse_axis
from .plotting import sequence_figure, state_label
from .probe import ProbeSettings
from .sequences import (
                        AUTO_N_MAX,
                        AUTO_SOLVE_BUDGET,
                        RegionEngine,
                        RegionSequence,
                        RegionSettings,
                        auto_steps,
                        check_target,
                        controllable_sequence,
                        strict_sequence,
                        viable_sequence,
)
from .sets import ExtendedRegion, GridSet, IntervalSet, SurfaceRegion
from .status import SolverStatus

__all__ = [
    "GridSettings", "TransitionTable", "grid_sequence", "extended_area_ratios", "two_step_ratio",
    "viable_not_controllable", "BoundaryNLP", "NLPSettings", "SolverLog", "verify_region", "RegionEngine",
    "RegionSequence", "RegionSettings", "controllable_sequence", "strict_sequence",
    "viable_sequence", "ExtendedRegion", "GridSet", "IntervalSet", "SurfaceRegion",
    "controllable", "viable", "strict", "plane_regions", "as_target", "SequenceLimit", "ProbeSettings",
    "SolverStatus", "ParameterRegions", "parameter_regions",
    "RegionRequest", "compute_many", "start_many",
    "paired_limits", "install_interrupt_hooks", "MAX_STATE_RANGE", "make_domain", "parse_axis", "sequence_figure",
    "state_label", "AUTO_N_MAX", "AUTO_SOLVE_BUDGET", "auto_steps", "check_target",
]
