"""A model without controls as the engines see it: one control fixed at 0 (box [0, 0]), which
the region functions add and drop again (``gs.viable(model)`` of an uncontrolled model returns
sets without extended regions)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .base import Box, Equations, Row, StepModel

__all__ = ["Uncontrolled"]

CONTROL = "_fixed"
"""The name of the added control."""


class Uncontrolled(StepModel):
    """``base`` (a :class:`StepModel` without controls) with one control ``_fixed`` in [0, 0]
    that its equations ignore; everything else is the base's."""

    name: ClassVar[str] = "uncontrolled"
    control_names: ClassVar[tuple[str, ...]] = (CONTROL,)
    Params: ClassVar[type] = object

    def __init__(self, base: StepModel) -> None:
        self.base = base
        self.params = base.params
        self.name = base.name                           # type: ignore[misc]
        self.state_names = base.state_names             # type: ignore[misc]
        self.event_names = base.event_names             # type: ignore[misc]
        self.event_failure = base.event_failure         # type: ignore[misc]
        self.Failure = base.Failure                     # type: ignore[misc]

    def __repr__(self) -> str:
        return f"Uncontrolled({self.base!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Uncontrolled) and other.base == self.base

    def __hash__(self) -> int:
        return hash(("uncontrolled", self.base))

    def __getstate__(self) -> dict[str, Any]:
        return {"base": self.base}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["base"])  # type: ignore[misc]

    @property
    def next_state_names(self) -> tuple[str, ...]:
        return self.base.next_state_names

    @property
    def state_box(self) -> Box:
        return self.base.state_box

    @property
    def control_box(self) -> Box:
        return Box((CONTROL,), (0.0,), (0.0,))

    @property
    def event_box(self) -> Box:
        return self.base.event_box

    @property
    def rows(self) -> tuple[Row, ...]:
        return self.base.rows

    def encode_state(self, state: Any) -> np.ndarray:
        return self.base.encode_state(state)

    def events(self, state: Any, control: Any) -> np.ndarray:
        s, u = self._split(state, control)
        return self.base.events(s, u[..., :0])

    def _equations(self, ops: Any, state: Any, control: Any, *, timing: bool = True, events: Any = ()) -> Equations:
        return self.base._equations(ops, state, [], timing=timing, events=events)


