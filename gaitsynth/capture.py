"""``gs.capture``: the LIP's capture regions (Koolen et al., thesis Sec. 2.6) in 2D and in 3D."""

from __future__ import annotations

from .models.lip_capture import LIPCapture, capture_radius
from .regions.plane.capture import CaptureRegions3D, capture_regions_3d

__all__ = ["LIPCapture", "capture_radius", "CaptureRegions3D", "capture_regions_3d"]
