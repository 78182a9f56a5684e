"""``gs.mpc``: the 3D IP's regions in the (γ0, v0) plane, its n-step MPC and the explicit controller
(thesis Ch. 5, Sec. 5.3-5.4)."""

from __future__ import annotations

from .regions.api import plane_regions
from .regions.plane.grid import PlaneGrid, PlaneRegions, membership, membership_libraries, solved_rows
from .regions.plane.multistep import GUESS_GAITS, Goal, StepTimeBounds
from .synthesis.bands import BandProtocol, BandTable, NoiseCurve, band_protocol, band_shares, band_table, noise_curve
from .synthesis.explicit import ExplicitController, ExplicitSettings, explicit_controller
from .synthesis.mpc import (
    EXPLICIT_FROM_HORIZON,
    FALLBACKS,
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

__all__ = ["Goal", "StepTimeBounds", "PlaneGrid", "PlaneRegions", "plane_regions", "MPC", "MPCSettings", "Run",
           "EvaluationSettings", "MPCEvaluation", "run_closed_loop", "evaluate_mpc", "evaluate_controller",
           "start_evaluation", "ExplicitController", "ExplicitSettings", "explicit_controller",
           "GUESS_GAITS", "solved_rows", "membership", "membership_libraries",
           "BandProtocol", "band_protocol", "BandTable", "band_table", "band_shares", "NoiseCurve", "noise_curve",
           "EXPLICIT_FROM_HORIZON", "FALLBACKS"]
