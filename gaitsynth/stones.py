"""``gs.stones``: stepping stones, terrain where only some step lengths land (thesis Sec. 2.5.1 iii,
2.5.2 iv)."""

from __future__ import annotations

from .regions.stones import MAX_STONES, SteppingStones, Terrain, stepping_stones

__all__ = ["Terrain", "SteppingStones", "stepping_stones",
    "MAX_STONES",
]
