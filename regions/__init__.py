"""``gs.regions``: set types, the parametric boundary-NLP engine, the grid engine, and the sequences of
viable, controllable, strict and extended regions (thesis Ch. 2, Sec. 2.7)."""

from .api import as_target, controllable, plane_regions, strict, viable
from .convergence import SequenceLimit
from .grid import GridSettings, TransitionTable, grid_sequence
from .measures import extended_area_ratios, two_step_ratio, viable_not_controllable
from .nlp import BoundaryNLP, NLPSettings, verify_region
from .parameters import ParameterRegions, parameter_regions
from .probe import ProbeSettings
from .sequences import (
                        RegionEngine,
                        RegionSequence,
                        RegionSettings,
                        controllable_sequence,
                        strict_sequence,
                        viable_sequence,
)
from .sets import ExtendedRegion, GridSet, IntervalSet, SurfaceRegion
from .status import SolverStatus

__all__ = [
    "GridSettings", "TransitionTable", "grid_sequence", "extended_area_ratios", "two_step_ratio",
    "viable_not_controllable", "BoundaryNLP", "NLPSettings", "verify_region", "RegionEngine",
    "RegionSequence", "RegionSettings", "controllable_sequence", "strict_sequence",
    "viable_sequence", "ExtendedRegion", "GridSet", "IntervalSet", "SurfaceRegion",
    "controllable", "viable", "strict", "plane_regions", "as_target", "SequenceLimit", "ProbeSettings",
    "SolverStatus", "ParameterRegions", "parameter_regions",
]
