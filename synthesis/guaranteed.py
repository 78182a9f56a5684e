"""A controller's guaranteed noise tolerance: the largest bounded noise under which its closed
loop keeps walking from the nominal gait whatever the noise does (thesis Sec. 2.2.2 applied to
one controller instead of to all of them).

The closed loop of a controller c is the map g(v, e) = f(v, c(v) + e) of eq. 6.4 with the
control noise e of eq. 6.15b-c, followed by the state noise d (6.15a).  Its robust invariant
set S(m) is the largest set of states whose every noisy successor g(v, e) + d stays in it; the
guaranteed tolerance is the largest m with the nominal state in S(m).  Every closed-loop
invariant set is a robust viable set of the model, so S(m) ⊂ K(m) and the guaranteed
tolerance never exceeds the robustness limit M*_nominal of
:func:`~gaitsynth.regions.robust.robustness_limit`.

S(m) is computed on a partition of the state range into cells, not by sampling noise
sequences: a cell is kept when the closed loop succeeds at its sample points for every noise
value of the box and the *enclosure* of its image, [min g - m_v - L δ/2, max g + m_v + L δ/2]
(L the largest slope of g seen between neighbouring samples, doubled; δ the sample spacing),
lies in kept cells.  The enclosure bounds the image between the samples wherever g is
Lipschitz with at most twice the seen slope, so the set is an inner approximation of the exact
S(m), and the reported tolerance a lower bound of the exact one up to that assumption.  The
control noise is sampled at ``noise_points`` values including the box's vertices, which bound
it exactly where f is monotone in the noisy control (the IP's map is, eq. 3.14).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from ..errors import ConvergenceError, GaitsynthError, ParameterError, check_int
from ..models import StepModel
from ..models.noise import Noise, PushoffRule
from ..regions.one_step import DEFAULT_CAPS
from ..regions.sets import IntervalSet
from ..results import Result

__all__ = ["GuaranteeSettings", "GuaranteedTolerance", "guaranteed_tolerance", "closed_loop_invariant", "NominalLost"]


class NominalLost(GaitsynthError):
    """The controller's closed loop does not keep the nominal state even without noise (its
    guaranteed tolerance is 0: no noise at all is tolerated)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class GuaranteeSettings:
    """Resolution and search of the guaranteed tolerance.

    Parameters
    ----------
    cells : int
        Cells of the state range (the invariant set's resolution).
    samples : int
        Sample points per cell, ends included (>= 2).
    noise_points : int
        Values per noisy control across its box, ends included (>= 2).
    tol : float
        Width of the final bracket.
    bracket : float, optional
        Upper end of the search (default: half the state range for ``v``, half the control's
        box otherwise).
    n_max : int
        Largest number of set iterations per level.
    state_max : float, optional
        End of the state range (default: the model's state box, capped as for the regions).
    """

    cells: int = 4000
    samples: int = 3
    noise_points: int = 5
    tol: float = 1e-4
    bracket: float | None = None
    n_max: int = 100_000
    state_max: float | None = None

    def __post_init__(self) -> None:
        for name, low in (("cells", 10), ("samples", 2), ("noise_points", 2), ("n_max", 1)):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low))
        if not (isinstance(self.tol, (int, float)) and math.isfinite(self.tol) and self.tol > 0):
            raise ParameterError(f"tol must be a finite number > 0, got {self.tol!r}", parameter='tol', allowed='a finite number > 0')
        for name in ("bracket", "state_max"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be a finite number > 0, got {value!r}", parameter=name, allowed='a finite number > 0')


@dataclasses.dataclass(frozen=True, kw_only=True)
class GuaranteedTolerance(Result):
    """The guaranteed tolerance of one controller to one noise kind.

    ``m`` is the largest evaluated level whose closed-loop robust invariant set contains the
    nominal state (``bracket`` = (m, the smallest level found not to)); ``invariant`` is that
    set at ``m``; ``evaluations`` counts the levels tried.
    """

    kind: str
    pushoff: str
    m: float
    bracket: tuple[float, float]
    nominal: float
    invariant: IntervalSet
    evaluations: int
    controller: dict[str, Any]
    model: Any
    settings: GuaranteeSettings
    log: dict[str, Any]


class _ClosedLoop:
    """The closed loop of one controller on a fixed partition of the state range."""

    def __init__(self, model: StepModel, controller: Any, settings: GuaranteeSettings) -> None:
        if len(model.state_names) != 1:
            raise ParameterError("the guaranteed tolerance needs a model with a one-dimensional state", parameter='model')
        self.model, self.controller, self.s = model, controller, settings
        cap = DEFAULT_CAPS.get(model.state_names[0], math.inf) if settings.state_max is None else settings.state_max
        lo, hi = float(model.state_box.lo[0]), float(min(model.state_box.hi[0], cap))
        if not math.isfinite(hi):
            raise ParameterError("give state_max: the model's state range is unbounded", parameter='state_max')
        self.edges = np.linspace(lo, hi, settings.cells + 1)
        self.h = self.edges[1] - self.edges[0]
        k = settings.samples
        self.points = (self.edges[:-1, None] + self.h * np.linspace(0.0, 1.0, k)[None, :]).ravel()
        self.delta = self.h / (k - 1)
        self.steps = 0

    def commands(self, v: np.ndarray) -> np.ndarray:
        return np.stack([np.asarray(c, float) for c in self.controller(v)], -1)

    def images(self, noise: Noise) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per cell: whether every sample succeeds for every noise value, and the enclosure of
        the image (before the state noise)."""
        u = self.commands(self.points)
        offsets = noise.box_points(self.model, self.s.noise_points)
        lo = np.full(len(self.points), np.inf)
        hi = np.full(len(self.points), -np.inf)
        ok = np.ones(len(self.points), bool)
        slope = np.zeros(self.s.cells)
        k = self.s.samples
        for e in offsets:
            res = self.model.step(self.points[:, None], noise.executed(self.model, u, e), timing=False)
            self.steps += len(self.points)
            g = np.where(res.ok, res.next_state[:, 0], np.nan)
            ok &= res.ok
            lo, hi = np.fmin(lo, g), np.fmax(hi, g)
            d = np.abs(np.diff(g.reshape(self.s.cells, k), axis=1)).max(axis=1) / self.delta
            slope = np.fmax(slope, np.nan_to_num(d, nan=0.0))
        cell_ok = np.asarray(ok.reshape(self.s.cells, k).all(axis=1))
        # the slope seen in a cell and its neighbours, doubled, bounds g between the samples
        seen = np.maximum(slope, np.maximum(np.r_[slope[1:], 0.0], np.r_[0.0, slope[:-1]]))
        pad = seen * self.delta
        lo = lo.reshape(self.s.cells, k).min(axis=1) - pad
        hi = hi.reshape(self.s.cells, k).max(axis=1) + pad
        return cell_ok, lo, hi

    def invariant(self, noise: Noise, images: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                  ) -> tuple[np.ndarray, bool]:
        """The cell mask of the largest robust invariant set, and whether the iteration converged."""
        cell_ok, lo, hi = images if images is not None else self.images(noise)
        n = self.s.cells
        with np.errstate(invalid="ignore"):
            first = np.floor((lo - noise.state - self.edges[0]) / self.h)
            last = np.ceil((hi + noise.state - self.edges[0]) / self.h) - 1
        good = cell_ok & np.isfinite(first) & np.isfinite(last) & (first >= 0) & (last <= n - 1)
        a = np.where(good, first, 0).astype(np.int64)
        b = np.where(good, np.maximum(last, first), 0).astype(np.int64)
        keep = good.copy()
        for _ in range(self.s.n_max):
            count = np.r_[0, np.cumsum(keep)]
            nxt = keep & (count[b + 1] - count[a] == b - a + 1)
            if np.array_equal(nxt, keep):
                return keep, True
            keep = nxt
        return keep, False

    def as_set(self, mask: np.ndarray) -> IntervalSet:
        d = np.diff(np.r_[0, mask.astype(np.int8), 0])
        starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        return IntervalSet(np.c_[self.edges[starts], self.edges[stops]]) if len(starts) else IntervalSet.empty()

    def cell_of(self, v: float) -> int:
        return int(np.clip(np.floor((v - self.edges[0]) / self.h), 0, self.s.cells - 1))


def closed_loop_invariant(model: StepModel, controller: Any, noise: Noise,
                          settings: GuaranteeSettings | None = None) -> IntervalSet:
    """The robust invariant set of a controller's closed loop under ``noise``.

    Parameters
    ----------
    model : StepModel
        A model with a one-dimensional state (the IP).
    controller : callable
        v -> (u_1(v), u_2(v), ...), e.g. a :class:`~gaitsynth.synthesis.controllers.Controller`.
    noise : Noise
        The bounds (eq. 6.15) and the push-off rule.
    settings : GuaranteeSettings, optional
        Cells, samples per cell, noise values per control.

    Returns
    -------
    IntervalSet
        The union of the kept cells (empty where no state survives every noise sequence).

    Raises
    ------
    ParameterError
        For a model with a multi-dimensional or unbounded state without ``state_max``.
    """
    noise.check(model)
    loop = _ClosedLoop(model, controller, settings or GuaranteeSettings())
    mask, _ = loop.invariant(noise)
    return loop.as_set(mask)


def guaranteed_tolerance(model: StepModel, controller: Any, kind: str, nominal: float, *,
                         pushoff: PushoffRule = "clip",
                         settings: GuaranteeSettings | None = None) -> GuaranteedTolerance:
    """The largest noise of one kind under which the controller's closed loop survives every
    noise sequence from the nominal state (see the module docstring).

    Parameters
    ----------
    model : StepModel
        A model with a one-dimensional state (Ranger's IP).
    controller : callable
        v -> controls, e.g. ``gs.thesis_controller(ctx)``.
    kind : {"v", "x", "p"} or a control name
        The noise kind (6.15a-c).
    nominal : float
        The nominal state (Ranger's θ̇* = 0.19).
    pushoff : {"clip", "fail"}
        A noisy push-off below zero is clipped to zero or is a failure.
    settings : GuaranteeSettings, optional
        Resolution and bisection.

    Returns
    -------
    GuaranteedTolerance
        The tolerance, its bracket, the invariant set at it, the counts.

    Raises
    ------
    ParameterError
        For an unknown kind, a nominal state outside the state range, a controller whose
        closed loop loses the nominal state without noise, or one still safe at 16 times the
        bracket.
    """
    s = settings or GuaranteeSettings()
    if kind != "v" and kind not in model.control_names:
        raise ParameterError(f"kind must be 'v' or one of the controls {', '.join(model.control_names)}; got {kind!r}",
                             parameter='kind', allowed=f"'v' or one of the controls {', '.join(model.control_names)}")
    if pushoff not in ("clip", "fail"):
        raise ParameterError(f"pushoff must be 'clip' or 'fail', got {pushoff!r}", parameter='pushoff', allowed="'clip' or 'fail'")
    t0 = time.perf_counter()
    loop = _ClosedLoop(model, controller, s)
    if not (loop.edges[0] <= nominal <= loop.edges[-1]):
        raise ParameterError(f"nominal must lie in [{loop.edges[0]:g}, {loop.edges[-1]:g}], got {nominal!r}",
                             parameter='nominal', allowed=f'lie in [{loop.edges[0]:g}, {loop.edges[-1]:g}]')
    home = loop.cell_of(nominal)
    fixed = loop.images(Noise()) if kind == "v" else None     # state noise leaves the images alone
    evaluations = 0

    def holds(m: float) -> tuple[bool, np.ndarray]:
        nonlocal evaluations
        evaluations += 1
        noise = Noise.of(kind, m, pushoff=pushoff)
        mask, converged = loop.invariant(noise, fixed)
        return bool(converged and mask[home]), mask

    ok0, mask0 = holds(0.0)
    if not ok0:
        raise NominalLost("the controller's closed loop does not keep the nominal state even without noise")
    if s.bracket is not None:
        hi = s.bracket
    elif kind == "v":
        hi = 0.5 * float(loop.edges[-1] - loop.edges[0])
    else:
        j = model.control_names.index(kind)
        top = model.control_box.hi[j] if math.isfinite(model.control_box.hi[j]) else DEFAULT_CAPS.get(kind, 2.0)
        hi = 0.5 * float(top - model.control_box.lo[j])
    for _ in range(5):
        if not holds(hi)[0]:
            break
        hi *= 2
    else:
        raise ConvergenceError(f"the closed loop still holds at m_{kind} = {hi / 2:g}; give a larger bracket")
    lo, best = 0.0, mask0
    while hi - lo > s.tol:
        mid = 0.5 * (lo + hi)
        ok, mask = holds(mid)
        if ok:
            lo, best = mid, mask
        else:
            hi = mid
    params = controller.to_json() if hasattr(controller, "to_json") else {"repr": repr(controller)}
    log = {"closed_loop_steps": loop.steps, "seconds": round(time.perf_counter() - t0, 3), "cells": s.cells}
    return GuaranteedTolerance(kind=kind, pushoff=pushoff, m=lo, bracket=(lo, hi), nominal=float(nominal),
                               invariant=loop.as_set(best), evaluations=evaluations, controller=params,
                               model=model, settings=s, log=log)
