"""A state constraint on every step: the midstance speed of a 2D model kept inside
[v_min, v_max] (thesis Sec. 2.5.1 iv, "speed bounds").

:class:`Bounded` wraps a step model with a one-dimensional state and narrows its state box V_0
to the bounds; the map, controls, events and the other rows are the base model's.  Every region
engine reads V_0 from the state box, so the bound holds at every midstance of every sequence, the
initial one included: the samples lie in it, a viable or controllable step must land in V_{n-1} or
C_{n-1}, which lie in it.  :meth:`step` reports a state outside the bounds as the base model's
"state outside V_0" failure.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np

from ..errors import ParameterError
from .base import Box, Equations, FailureReason, Row, StepModel

__all__ = ["Bounded", "BoundsParams"]


@dataclasses.dataclass(frozen=True)
class BoundsParams:
    """The base model and the bounds v_min <= v <= v_max of its state (``-inf``/``inf``: none)."""

    base: StepModel
    v_min: float = -math.inf
    v_max: float = math.inf


class Bounded(StepModel):
    """``base`` with its midstance state kept inside [v_min, v_max] on every step.

    Parameters
    ----------
    base : StepModel
        A model with a one-dimensional state (IP2D, LIP2D, ``ranger()``, LIPCapture, your own).
    v_min, v_max : float
        The bounds (default: none); they must overlap the base model's state box.
    """

    Params: ClassVar[type] = BoundsParams
    params: BoundsParams

    def __init__(self, base: StepModel | BoundsParams, v_min: float | None = None,
                 v_max: float | None = None) -> None:
        if isinstance(base, BoundsParams):          # rebuilt from its parameters (results codec)
            spec = base
            base, v_min, v_max = spec.base, spec.v_min, spec.v_max
        if not isinstance(base, StepModel) or len(base.state_names) != 1:
            raise ParameterError("Bounded needs a StepModel with a one-dimensional state", parameter='Bounded')
        if isinstance(base, Bounded):
            v_min = base.params.v_min if v_min is None else max(v_min, base.params.v_min)
            v_max = base.params.v_max if v_max is None else min(v_max, base.params.v_max)
            base = base.params.base
        lo = -math.inf if v_min is None else float(v_min)
        hi = math.inf if v_max is None else float(v_max)
        if math.isnan(lo) or math.isnan(hi) or math.isinf(lo) and lo > 0 or math.isinf(hi) and hi < 0:
            raise ParameterError(f"v_min and v_max must be numbers (v_min < inf, v_max > -inf); got {v_min!r}, {v_max!r}",
                                 parameter='v_min', allowed='numbers (v_min < inf, v_max > -inf)')
        box_lo, box_hi = base.state_box.lo[0], base.state_box.hi[0]
        if not lo < hi or not max(lo, box_lo) < min(hi, box_hi):
            raise ParameterError(f"v_min < v_max must overlap the state box [{box_lo:g}, {box_hi:g}] of "
                                 f"{base.name}; got v_min = {lo:g}, v_max = {hi:g}",
                                 parameter='v_min', allowed=f'overlap the state box [{box_lo:g}, {box_hi:g}] of {base.name}')
        super().__init__(BoundsParams(base, lo, hi))

    # the protocol's class attributes come from the base model
    @property
    def base(self) -> StepModel:
        return self.params.base

    @property
    def name(self) -> str:  # type: ignore[override]
        return self.base.name

    @property
    def state_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.base.state_names

    @property
    def control_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.base.control_names

    @property
    def Failure(self) -> type[FailureReason]:  # type: ignore[override]
        return self.base.Failure

    @property
    def event_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.base.event_names

    @property
    def event_failure(self) -> int:  # type: ignore[override]
        return self.base.event_failure

    @property
    def event_box(self) -> Box:
        return self.base.event_box

    def events(self, state: Any, control: Any) -> np.ndarray:
        return self.base.events(state, control)

    def encode_state(self, state: Any) -> np.ndarray:
        return self.base.encode_state(state)

    def nlp_control_caps(self, state_hi: float) -> dict[str, float]:
        """The base model's caps of unbounded control axes inside the NLPs, if it has any."""
        caps = getattr(self.base, "nlp_control_caps", None)
        return dict(caps(state_hi)) if caps is not None else {}

    @property
    def state_box(self) -> Box:
        b = self.base.state_box
        return Box(self.state_names, (max(b.lo[0], self.params.v_min),), (min(b.hi[0], self.params.v_max),))

    @property
    def control_box(self) -> Box:
        return self.base.control_box

    def _bounds(self) -> list[tuple[str, float]]:
        P = self.params
        return [(name, v) for name, v in (("v_min_bound", P.v_min), ("v_max_bound", P.v_max)) if math.isfinite(v)]

    def _state_failure(self) -> FailureReason:
        F = self.base.Failure
        return getattr(F, "STATE", None) or next(f for f in F if f.value != 0)

    @property
    def rows(self) -> tuple[Row, ...]:
        reason = self._state_failure()
        return tuple(Row(name, reason) for name, _ in self._bounds()) + self.base.rows

    @property
    def fixed_state_rows(self) -> tuple[tuple[str, int], ...]:
        return self.base.fixed_state_rows

    @property
    def interval_control(self) -> str | None:  # type: ignore[override]
        return self.base.interval_control

    def has_interval_control(self) -> bool:
        return self.base.has_interval_control()

    def control_interval(self, state: Any, others: Any, lo: Any, hi: Any) -> tuple[np.ndarray, np.ndarray]:
        """The base model's interval, empty where the state is outside [v_min, v_max] (the only
        rows this model adds)."""
        q_lo, q_hi = self.base.control_interval(state, others, lo, hi)
        v = np.asarray(state, float)[..., 0]
        inside = (v >= self.params.v_min) & (v <= self.params.v_max)
        return q_lo, np.where(inside, q_hi, -np.inf)

    def _equations(self, ops: Any, state: Any, control: Any, *, timing: bool = True,
                   events: Any = ()) -> Equations:
        eq = self.base._equations(ops, state, control, timing=timing, events=events)
        (v0,) = state
        extra = [(v - v0) if name == "v_min_bound" else (v0 - v) for name, v in self._bounds()]
        return dataclasses.replace(eq, rows=extra + list(eq.rows))   # the bounds are reported first
