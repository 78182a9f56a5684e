"""Bounded noise (thesis eq. 6.15) and the model of one step under it.

The noise of Sec. 6.3 perturbs the midstance velocity the controller sees (6.15a: the next state
plus d, |d| <= m_v) and the executed controls (6.15b-c: x + e_x, p + e_p, |e| <= m), the
controls being chosen before the control noise is known.  An executed push-off below zero is
clipped to zero (an actuator cannot pull) or, with ``pushoff="fail"``, left to the model's
constraint rows, which count it as a failure.

:class:`NoisyModel` is a :class:`~gaitsynth.models.base.StepModel` whose step is the base step
evaluated at several *scenarios* of the control noise: the noise-free controls and every vertex of
the noise box.  Its constraint rows are every scenario's rows, and every scenario's successor is
an *outcome* (:meth:`NoisyModel.outcomes`) that a region's membership test applies to: the region
NLPs constrain all of them to the target, exactly as they constrain the one successor of a plain
model.  The vertices bound the noise box exactly where the successor and the rows are monotone
in each noisy control over the box (the IP's map is, eq. 3.14); :meth:`NoisyModel.outcomes` with
``interior`` points replays the box's inside to check it.  State noise needs no scenarios: a
successor interval [f - m, f + m] lies in a set S exactly when f lies in S eroded by m, so the
region engines erode the target instead (:meth:`Noise.landing`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Literal

import numpy as np

from ..errors import ParameterError
from .base import Box, Equations, FailureReason, Row, StepModel

__all__ = ["Noise", "NoisyModel", "NoisyParams", "NOISE_KINDS"]

NOISE_KINDS = ("v", "x", "p")
"""The noise kinds of eq. 6.15 by their command-line names: the state (the midstance velocity)
and the IP's controls."""

PushoffRule = Literal["clip", "fail"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Noise:
    """Bounds of the noise of eq. 6.15.

    Parameters
    ----------
    state : float
        m_v: bound of the additive noise on the next state (6.15a), >= 0.
    control : mapping of str to float
        m_u per control name (6.15b-c), each >= 0; e.g. ``{"x": 0.01}``.
    pushoff : {"clip", "fail"}
        An executed control of ``one_sided`` below its box's lower end is clipped to it, or
        left to the model's rows (a failure for the IP's push-off).
    one_sided : tuple of str
        The controls the ``pushoff`` rule applies to (the IP's push-off ``p``).
    """

    state: float = 0.0
    control: Any = ()
    pushoff: PushoffRule = "clip"
    one_sided: tuple[str, ...] = ("p",)

    def __post_init__(self) -> None:
        items = self.control.items() if isinstance(self.control, Mapping) else self.control
        try:
            pairs = tuple((str(k), float(v)) for k, v in items)
        except (TypeError, ValueError):
            raise ParameterError(f"control must map control names to noise bounds; got {self.control!r}",
                                 parameter='control', allowed='map control names to noise bounds') from None
        if len({k for k, _ in pairs}) != len(pairs):
            raise ParameterError(f"control names must be distinct; got {[k for k, _ in pairs]}", parameter='control', allowed='distinct')
        for name, level in (("state", self.state), *((f"control[{k!r}]", v) for k, v in pairs)):
            if not (isinstance(level, (int, float, np.floating)) and math.isfinite(level) and level >= 0):
                raise ParameterError(f"noise bound {name} must be a finite number >= 0, got {level!r}",
                                     parameter='noise', allowed='a finite number >= 0')
        if self.pushoff not in ("clip", "fail"):
            raise ParameterError(f"pushoff must be 'clip' or 'fail', got {self.pushoff!r}", parameter='pushoff', allowed="'clip' or 'fail'")
        object.__setattr__(self, "state", float(self.state))
        object.__setattr__(self, "control", tuple((k, v) for k, v in pairs if v > 0))
        object.__setattr__(self, "one_sided", tuple(str(k) for k in self.one_sided))

    @classmethod
    def of(cls, kind: str, level: float, *, pushoff: PushoffRule = "clip") -> Noise:
        """One kind of noise by its name: ``"v"`` (the state) or a control name (``"x"``, ``"p"``).

        Parameters
        ----------
        kind : str
            ``"v"`` or a control name.
        level : float
            The bound m >= 0.
        pushoff : {"clip", "fail"}
            The rule for a push-off driven below zero.

        Returns
        -------
        Noise
        """
        if kind == "v":
            return cls(state=level, pushoff=pushoff)
        return cls(control={kind: level}, pushoff=pushoff)

    def level(self, kind: str) -> float:
        """The bound of ``"v"`` (the state) or of a control (0 where it has none)."""
        return self.state if kind == "v" else dict(self.control).get(kind, 0.0)

    @property
    def is_zero(self) -> bool:
        """No noise at all."""
        return self.state == 0 and not self.control

    def check(self, model: StepModel) -> None:
        """Raise :class:`GaitsynthError` where a noisy control is not one of ``model``'s, or a
        bound exceeds the width of its box (no command survives such noise; the grid engine
        would need margins that large)."""
        unknown = [k for k, _ in self.control if k not in model.control_names]
        if unknown:
            raise ParameterError(f"noise on {', '.join(unknown)}: {model.name} has the controls "
                                 f"{', '.join(model.control_names)}",
                                 parameter='noise')
        boxes = [("state", self.state, model.state_box.lo[0], model.state_box.hi[0])] + [
            (f"control[{k!r}]", v, model.control_box.lo[model.control_names.index(k)],
             model.control_box.hi[model.control_names.index(k)]) for k, v in self.control]
        for name, level, lo, hi in boxes:
            width = float(hi - lo)
            if math.isfinite(width) and level > width:
                raise ParameterError(f"noise bound {name} must be in [0, {width:g}] (the width of its box), "
                                     f"got {level:g}",
                                     parameter='noise', allowed=f'in [0, {width:g}] (the width of its box)')

    def offsets(self, model: StepModel) -> np.ndarray:
        """The control noise of each scenario (rows; columns in the order of the model's
        controls): zero first, then the vertices of the noise box."""
        self.check(model)
        levels = np.array([dict(self.control).get(n, 0.0) for n in model.control_names])
        noisy = np.flatnonzero(levels > 0)
        rows = [np.zeros(len(levels))]
        for signs in itertools.product((-1.0, 1.0), repeat=len(noisy)):
            e = np.zeros(len(levels))
            e[noisy] = np.array(signs) * levels[noisy]
            rows.append(e)
        return np.array(rows) if len(noisy) else np.zeros((1, len(levels)))

    def box_points(self, model: StepModel, points: int) -> np.ndarray:
        """``points`` evenly spaced noise values per noisy control, ends included (rows of the
        tensor grid of the noise box; the zero row where no control is noisy)."""
        self.check(model)
        levels = [dict(self.control).get(n, 0.0) for n in model.control_names]
        axes = [np.linspace(-m, m, points) if m > 0 else np.zeros(1) for m in levels]
        return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(levels))

    def executed(self, model: StepModel, control: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """The executed controls ``control + offset`` with the ``pushoff`` rule applied."""
        u = np.asarray(control, float) + offset
        if self.pushoff == "clip":
            for j, name in enumerate(model.control_names):
                if name in self.one_sided:
                    u[..., j] = np.maximum(u[..., j], model.control_box.lo[j])
        return u

    def landing(self, target: Any, *, keep_hi: float | None = None) -> Any:
        """The set a noise-free successor must land in for every noisy one to land in
        ``target`` (an ``IntervalSet``): each interval [a, b] eroded to [a + m_v, b - m_v].
        An interval ending at ``keep_hi`` (the cut of an unbounded state range) keeps that end."""
        m = self.state
        if m == 0 or target.is_empty:
            return target
        iv = np.asarray(target.intervals, float).copy()
        cut = np.zeros(len(iv), bool) if keep_hi is None else iv[:, 1] >= keep_hi - 1e-12
        iv[:, 0] += m
        iv[~cut, 1] -= m
        return type(target)(iv[iv[:, 0] <= iv[:, 1]])

    def label(self) -> str:
        """A short description, e.g. ``m_v = 0.05`` or ``m_x = 0.01, m_p = 0.02 (clip)``."""
        parts = ([f"m_v = {self.state:g}"] if self.state else []) + [f"m_{k} = {v:g}" for k, v in self.control]
        rule = f" ({self.pushoff})" if any(k in self.one_sided for k, _ in self.control) else ""
        return (", ".join(parts) or "no noise") + rule


@dataclasses.dataclass(frozen=True)
class NoisyParams:
    """What a :class:`NoisyModel` is made of: the base model and the noise."""

    base: StepModel
    noise: Noise


class NoisyModel(StepModel):
    """The step of ``base`` under the control noise of ``noise`` (see the module docstring): the
    controls are the commanded ones, the rows and outcomes are those of every scenario."""

    Params: ClassVar[type] = NoisyParams
    params: NoisyParams

    def __init__(self, base: StepModel, noise: Noise) -> None:
        if not isinstance(base, StepModel) or isinstance(base, NoisyModel):
            raise ParameterError("NoisyModel needs a StepModel without noise as its base", parameter='NoisyModel')
        noise.check(base)
        super().__init__(NoisyParams(base, noise))

    # the protocol's class attributes come from the base model
    @property
    def name(self) -> str:  # type: ignore[override]
        return f"{self.params.base.name}_noisy"

    @property
    def state_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.params.base.state_names

    @property
    def control_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.params.base.control_names

    @property
    def Failure(self) -> type[FailureReason]:  # type: ignore[override]
        return self.params.base.Failure

    @property
    def event_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(f"{e}[{k}]" for k in range(self.n_scenarios) for e in self.params.base.event_names)

    @property
    def event_failure(self) -> int:  # type: ignore[override]
        return self.params.base.event_failure

    @property
    def base(self) -> StepModel:
        return self.params.base

    @property
    def noise(self) -> Noise:
        return self.params.noise

    @property
    def scenario_offsets(self) -> np.ndarray:
        return self.noise.offsets(self.base)

    @property
    def n_scenarios(self) -> int:
        return len(self.scenario_offsets)

    @property
    def state_box(self) -> Box:
        return self.base.state_box

    @property
    def control_box(self) -> Box:
        return self.base.control_box

    @property
    def event_box(self) -> Box:
        b = self.base.event_box
        k = self.n_scenarios
        return Box(self.event_names, tuple(b.lo) * k, tuple(b.hi) * k)

    @property
    def rows(self) -> tuple[Row, ...]:
        names = self._scenario_names()
        return tuple(Row(f"{r.name}[{s}]", r.reason) for s in names for r in self.base.rows)

    def _scenario_names(self) -> list[str]:
        out = []
        for e in self.scenario_offsets:
            parts = [f"{n}{'+' if v > 0 else '-'}{abs(v):g}" for n, v in zip(self.control_names, e) if v != 0]
            out.append(",".join(parts) or "nominal")
        return out

    def encode_state(self, state: Any) -> np.ndarray:
        return self.base.encode_state(state)

    def events(self, state: Any, control: Any) -> np.ndarray:
        s, u = self._split(state, control)
        if not self.base.event_names:
            return np.zeros(s.shape[:-1] + (0,))
        return np.concatenate([self.base.events(s, self.noise.executed(self.base, u, e))
                               for e in self.scenario_offsets], axis=-1)

    def _executed_symbolic(self, ops: Any, control: Sequence[Any], offset: np.ndarray) -> list[Any]:
        out = []
        for j, (name, c) in enumerate(zip(self.control_names, control)):
            u = c + float(offset[j]) if offset[j] != 0 else c
            if self.noise.pushoff == "clip" and name in self.noise.one_sided and offset[j] < 0:
                u = ops.fmax(u, self.control_box.lo[j])
            out.append(u)
        return out

    def _equations(self, ops: Any, state: Sequence[Any], control: Sequence[Any], *,
                   timing: bool = True, events: Sequence[Any] = ()) -> Equations:
        ne = len(self.base.event_names)
        parts = []
        for k, e in enumerate(self.scenario_offsets):
            u = self._executed_symbolic(ops, control, e)
            parts.append(self.base._equations(ops, state, u, timing=timing and k == 0,
                                              events=list(events[k * ne:(k + 1) * ne])))
        first = parts[0]
        succ = [c for eq in parts for c in (eq.successor if eq.successor is not None else eq.next_state)]
        return Equations(first.next_state, [r for eq in parts for r in eq.rows], first.step_time,
                         first.duration, successor=succ, residuals=[r for eq in parts for r in eq.residuals])

    def outcomes(self, state: Any, control: Any, *, tol: float = 0.0, interior: int = 0
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Whether every scenario's step succeeds, and the successors of all of them (axis -2:
        the scenarios, axis -1: the state).  ``interior`` > 1 replays a tensor grid of that many
        noise values per noisy control (ends included) instead of the scenarios."""
        s, u = self._split(state, control)
        offsets = self.scenario_offsets if interior < 2 else self.noise.box_points(self.base, interior)
        ok = np.ones(s.shape[:-1], bool)
        succ = []
        for e in offsets:
            res = self.base.step(s, self.noise.executed(self.base, u, e), tol=tol, timing=False)
            ok &= res.ok
            succ.append(res.next_state)
        return ok, np.stack(succ, axis=-2)
