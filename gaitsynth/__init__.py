"""gaitsynth: controllability-based synthesis of robust walking-robot controllers.

``import gaitsynth as gs`` is the public interface (see the README's "Python API")::

    ip = gs.IP2D()                                    # models, with their limits
    c = gs.controllable(ip, 0.3)                      # C_n, C̄_n of a target (thesis Sec. 2.7)
    ctx = gs.design_context(gs.ranger())              # regions of a model with a nominal gait
    ctl = gs.thesis_controller(ctx)                   # the controller of eq. 6.14
    gs.controller_metrics(ctx, ctl).nu_x_max          # ν_x, ν_p, margins, TCOT
    c.save("regions")                                  # every result saves and loads
    gs.load("regions")

Results are frozen dataclasses with ``to_dict``/``from_dict``, ``save``/``load`` and, where a
picture is the natural view, ``plot(ax=None)``.  Bad arguments raise :class:`GaitsynthError` (a
``ValueError``) naming the parameter and its allowed range.
"""

from __future__ import annotations

from pathlib import Path as _Path

# In a source checkout the subpackages sit beside this folder (models/, regions/, synthesis/,
# studies/ at the top level); the wheel maps them under gaitsynth/ (pyproject package-dir).
# Searching the checkout root as well makes ``gaitsynth.models`` resolve to ``models/`` in both.
_here = _Path(__file__).resolve().parent
if not (_here / "models").is_dir() and (_here.parent / "models" / "__init__.py").is_file():
    __path__.append(str(_here.parent))  # noqa: F821 (the package's own search path)

__version__ = "0.2.0"

from .errors import ConvergenceError, CorruptFile, GaitsynthError
from .models import (
    CASADI,
    IP2D,
    IP3D,
    LIP2D,
    NUMPY,
    Box,
    Equations,
    FailureReason,
    LIPCapture,
    Model,
    NominalGait,
    Row,
    SimplestWalker,
    StepModel,
    StepResult,
    capture_radius,
    check_limit,
    make_model,
    ranger_nominal,
)
from .models.bounded import Bounded
from .models.builder import Outcome, step_model
from .models.checks import ModelCheck, check_model
from .models.noise import Noise, NoisyModel
from .models.ranger import ranger_model as _ranger_model
from .models.walker_gaits import PassiveGait
from .models.walker_gaits import gaits as _gaits
from .regions import ExtendedRegion, GridSettings, IntervalSet
from .regions.api import as_target, controllable, plane_regions, strict, viable
from .regions.capture3d import CaptureRegions3D, capture_regions_3d
from .regions.convergence import SequenceLimit
from .regions.library_cache import CachedLibrary, LibraryCache, library_cache, prune_libraries
from .regions.multistep import Goal, StepTimeBounds
from .regions.nlp import NLPSettings
from .regions.parameters import ParameterRegions, parameter_regions
from .regions.passive_basin import PassiveBasin, passive_basin
from .regions.plane import PlaneGrid, PlaneRegions
from .regions.probe import ProbeSettings
from .regions.robust import KernelAt, LimitSettings, RobustnessLimit, robustness_limit
from .regions.sequences import RegionSequence
from .regions.status import SolverStatus
from .regions.stones import SteppingStones, Terrain, stepping_stones
from .regions.targets import TargetRegions, nominal_gait, target_regions
from .results import Result, load, same
from .synthesis import biped  # the MuJoCo biped (gs.biped.walk, ...; needs the extra [sim] when run)
from .synthesis.controllers import AbsValueStepSize, Controller, PiecewiseLinear, PiecewisePushoff
from .synthesis.design import ControllerMetrics, DesignContext, controller_metrics, design_context, max_margin_slope, thesis_controller
from .synthesis.explicit import ExplicitController, ExplicitSettings, explicit_controller
from .synthesis.export import ControllerExport, export
from .synthesis.families import controller_family
from .synthesis.guaranteed import GuaranteedTolerance, GuaranteeSettings, closed_loop_invariant, guaranteed_tolerance
from .synthesis.most_robust import MostRobust, MostRobustSettings, most_robust_controller
from .synthesis.mpc import (
    MPC,
    EvaluationSettings,
    MPCEvaluation,
    MPCSettings,
    Run,
    evaluate_controller,
    evaluate_mpc,
    run_closed_loop,
    start_evaluation,
)
from .synthesis.objectives import ObjectiveSettings, evaluate_objectives
from .synthesis.pareto import ParetoFront, ParetoPoint, ParetoSettings, pareto_front, select
from .synthesis.robustness import Robustness, RobustnessSettings, robustness, simulated_threshold, simulated_thresholds, simulated_thresholds_of
from .synthesis.simulate import SimulationResult, simulate
from .synthesis.speed_control import (
    SpeedFamily,
    SpeedLookup,
    TrackingResult,
    max_jump,
    ramp_schedule,
    random_schedule,
    speed_family,
    speed_lookup,
    step_schedule,
    track,
)


def ranger(**overrides: float) -> IP2D:
    """Cornell Ranger's IP proxy (thesis Sec. 6.1): the 2D IP with p <= 0.3, x <= 0.9 and
    t_st >= 0.4 (eq. 6.1).

    Parameters
    ----------
    **overrides : float
        Replace individual limits (``p_max``, ``t_min``, ``x_max``).

    Returns
    -------
    IP2D

    Raises
    ------
    GaitsynthError
        For a limit the IP does not have or outside its range.
    """
    return _ranger_model(**overrides)


def reproduce(out: str | _Path = "gaitsynth-out", *, quick: bool = False, only: list[str] | None = None,
              executor: str = "auto", workers: int | None = None, scheduler: str | None = None,
              use_cache: bool = True, quiet: bool = False) -> dict[str, int]:
    """Run the thesis studies and write their report (``report.md``, ``report.html``,
    ``claims.json``, ``figures/``, ``results/``) into ``out``: what ``gaitsynth reproduce`` does.

    Parameters
    ----------
    out : str or Path
        The output folder (created; a finished study is cached in ``out/cache`` and reused).
    quick : bool
        Coarser resolutions, same code paths.
    only : list of str, optional
        The studies to run, among ``models``, ``regions``, ``controller``, ``pareto``,
        ``robust``, ``passive``, ``ip3d``, ``biped`` (default: all; ``biped`` needs the extra [sim]).
    executor : str
        ``"auto"`` (a process pool on this machine's cores, serial on one), ``"serial"``,
        ``"process"`` or ``"dask"``; the results are the same.
    workers : int, optional
        Processes or dask workers (default: the cores, at most one per study).
    scheduler : str, optional
        A dask scheduler address (``tcp://HOST:8786``; default a local cluster).
    use_cache : bool
        Reuse studies cached in ``out`` by the same code (False recomputes them).
    quiet : bool
        No progress lines.

    Returns
    -------
    dict
        The claims by status: ``reproduced``, ``differs``, ``new``.

    Raises
    ------
    GaitsynthError
        For an unknown study, executor or a workers count < 1.
    """
    from .studies.reproduce import reproduce as _reproduce
    return _reproduce(out, quick=quick, only=only, executor=executor, workers=workers, scheduler=scheduler,
                      use_cache=use_cache, log=(lambda _: None) if quiet else print)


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
    GaitsynthError
        For a slope outside (0, π/4), or a continuation that needs more than its budget of
        Newton solves (the message names the slope).
    """
    return _gaits(slope)


__all__ = [
    "__version__", "GaitsynthError", "ConvergenceError", "CorruptFile", "SequenceLimit", "SolverStatus",
    # models
    "Model", "StepModel", "StepResult", "Equations", "Row", "Box", "FailureReason", "NUMPY", "CASADI",
    "IP2D", "LIP2D", "IP3D", "LIPCapture", "capture_radius", "Bounded",
    "SimplestWalker", "ranger", "ranger_nominal", "NominalGait", "make_model", "check_limit",
    "step_model", "Outcome", "check_model", "ModelCheck",
    # regions
    "IntervalSet", "ExtendedRegion", "GridSettings", "NLPSettings", "ProbeSettings", "RegionSequence",
    "ParameterRegions", "parameter_regions", "as_target", "controllable", "viable",
    "strict", "Goal", "StepTimeBounds", "plane_regions", "PlaneGrid", "PlaneRegions", "capture_regions_3d",
    "CaptureRegions3D",
    # the target speed as an axis (Sec. 6.5)
    "target_regions", "TargetRegions", "nominal_gait",
    # a controller of (v, v_t) and speed tracking (Sec. 6.5)
    "speed_family", "SpeedFamily", "speed_lookup", "SpeedLookup", "track", "TrackingResult", "max_jump",
    "step_schedule", "ramp_schedule", "random_schedule",
    # stepping stones (Sec. 2.5.1 iii, 2.5.2 iv)
    "Terrain", "stepping_stones", "SteppingStones",
    # robustness limit (Sec. 2.2.2)
    "Noise", "NoisyModel", "LimitSettings", "KernelAt", "RobustnessLimit", "robustness_limit",
    # controllers
    "AbsValueStepSize", "PiecewisePushoff", "PiecewiseLinear", "Controller", "DesignContext", "design_context",
    "thesis_controller", "max_margin_slope", "ControllerMetrics", "controller_metrics", "simulate", "SimulationResult",
    "RobustnessSettings", "Robustness", "robustness", "ParetoSettings", "ParetoPoint", "ParetoFront",
    "pareto_front", "select", "controller_family", "ObjectiveSettings", "evaluate_objectives",
    "simulated_threshold", "simulated_thresholds", "simulated_thresholds_of", "GuaranteeSettings",
    "GuaranteedTolerance", "guaranteed_tolerance",
    "closed_loop_invariant", "MostRobustSettings", "MostRobust", "most_robust_controller",
    # MPC
    "MPC", "MPCSettings", "run_closed_loop", "Run", "EvaluationSettings", "MPCEvaluation", "evaluate_mpc",
    "evaluate_controller", "start_evaluation", "explicit_controller", "ExplicitController", "ExplicitSettings",
    # controllers for a robot's control loop (JSON, C99)
    "export", "ControllerExport", "biped",
    # passive walker
    "passive_gaits", "PassiveGait", "passive_basin", "PassiveBasin",
    # results
    "Result", "load", "same",
    # the compiled NLP libraries' cache
    "library_cache", "prune_libraries", "LibraryCache", "CachedLibrary",
    # the thesis studies (what ``gaitsynth reproduce`` runs)
    "reproduce",
]
