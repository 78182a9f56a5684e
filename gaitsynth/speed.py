"""``gs.speed``: walking at a commanded speed (thesis Sec. 6.5): the regions with the target speed
as an axis, the controller family of (v, v_t), and tracking a schedule of target speeds."""

from __future__ import annotations

from .regions.targets import TargetRegions, nominal_gait, parse_target_range, target_regions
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
from .synthesis.tracking import TRACKING_SETUP, TrackingReport, speed_tracking

__all__ = ["TargetRegions", "nominal_gait", "target_regions", "SpeedFamily", "SpeedLookup", "TrackingResult",
           "max_jump", "ramp_schedule", "random_schedule", "speed_family", "speed_lookup", "step_schedule",
           "track",
    "parse_target_range", "TrackingReport", "speed_tracking", "TRACKING_SETUP",
]
