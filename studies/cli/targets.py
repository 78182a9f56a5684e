"""The targets of ``gaitsynth regions``: the thesis' example targets, ``--target`` parsed and
checked against the model's viable set."""

from __future__ import annotations

from typing import Any

import numpy as np

import gaitsynth as gs

from .common import UsageError

EXAMPLE_TARGETS = {"ip2d": 0.3, "lip2d": 0.3, "ranger": gs.models.NOMINAL_VELOCITY, "lip-capture": 0.0}
"""The thesis' example targets: 0.3 (eqs 3.17, 4.16), Ranger's nominal speed (6.2a), and for the
capture model the stop (r = 0: Koolen's N-step capture regions)."""


def parse_target(texts: list[str] | None, model_name: str, model: Any = None) -> gs.regions.IntervalSet:
    """``V`` or ``LO:HI`` strings -> IntervalSet (default: the thesis' example target, or a user
    model's ``example_target``)."""
    if not texts:
        example = getattr(model, "example_target", None)
        if model_name not in EXAMPLE_TARGETS and example is None:
            raise UsageError(f"--target is required for --model {model_name} (it declares no example target: "
                             "gs.step_model(..., target=V))", literal=True)
        return gs.regions.IntervalSet.point(EXAMPLE_TARGETS[model_name]) if example is None else gs.regions.as_target(example)
    pieces = []
    for t in texts:
        try:
            vals = [float(p) for p in t.split(":")]
        except ValueError:
            raise UsageError(f"--target must be V or LO:HI with numbers, got {t!r}") from None
        if len(vals) == 1:
            vals = vals * 2
        if len(vals) != 2 or any(np.isnan(vals)):
            raise UsageError(f"--target must be V or LO:HI, got {t!r}")
        if vals[0] > vals[1]:
            raise UsageError(f"--target interval must have LO <= HI, got {t!r}")
        pieces.append(vals)
    return gs.regions.IntervalSet(pieces)


def outside_viable(target: gs.regions.IntervalSet, viable: gs.regions.RegionSequence, name: str) -> None:
    """Refuse a target outside V_∞: no state walks on from it, so "controllable to it" would
    contradict C_n ⊂ V_∞ (a usage error naming --target and V_∞)."""
    if not viable.check() and viable.limit.known:
        h = float(np.max(np.diff(viable.domain.samples)))
        inside = all(bool(viable.infinity.contains(np.array([lo, hi]), tol=h).all()) for lo, hi in target.intervals)
        if not inside:
            raise UsageError(f"--target {target} lies outside V_∞ = {viable.infinity} of {name} with these limits: "
                             "no state walks on from it (choose a target inside V_∞)")
