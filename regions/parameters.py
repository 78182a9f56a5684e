"""A model parameter as an extra state axis (thesis Sec. 2.6.4): the parameter stays constant from
step to step, so the extended region over (state, parameter) is the union over its values of the
1D regions at each value, V̄_∞^γ = ∪_γ V_∞(γ) × {γ} (and the same for C̄_∞^γ).  Computed by
sweeping the parameter through an executor, one model per value (``dataclasses.replace`` of its
parameters), with each value's regions self-checked as usual.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any, Literal

import numpy as np

from .. import work
from ..errors import ParameterError
from ..models import StepModel
from ..results import Result
from .sequences import RegionEngine, RegionSettings
from .sets import IntervalSet

__all__ = ["ParameterRegions", "parameter_regions", "parse_axis"]


@dataclasses.dataclass(frozen=True)
class ParameterRegions(Result):
    """V_∞ (and C_∞ of ``target``) at each value of one model parameter.

    ``holds_target[k]``: the target is a gait at ``values[k]`` (it lies in its own one-step
    controllable set, so the speed can be held step after step); ``converged[k]``: both
    sequences converged by n_max (otherwise the last sets are reported); ``checks``: the failed
    self-checks of every value's sequences.
    """

    model: Any
    parameter: str
    values: np.ndarray
    viable: list[IntervalSet]
    controllable: list[IntervalSet] | None
    target: IntervalSet | None
    holds_target: np.ndarray
    converged: np.ndarray
    checks: list[str]
    log: dict[str, Any]

    @property
    def target_viable(self) -> np.ndarray:
        """Whether the target lies in V_∞ at each value (where it does not, C_∞ holds the states
        that reach it, but nothing walks on from it: C ⊄ V there by construction)."""
        if self.target is None:
            return np.zeros(len(self.values), bool)
        return np.array([all(bool(v.contains(np.array([lo, hi]), tol=1e-9).all()) for lo, hi in self.target.intervals)
                         if not v.is_empty else False for v in self.viable])

    @property
    def fatal(self) -> np.ndarray:
        """The parameter values with an empty V_∞: no state walks on forever."""
        return np.array([v.is_empty for v in self.viable])

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``gaitsynth regions --param-axis`` (sets as lists of [lo, hi])."""
        key = [f"{v:.10g}" for v in self.values]
        return {"parameter": self.parameter, "values": self.values.tolist(),
                "viable": {k: s.to_list() for k, s in zip(key, self.viable)},
                "controllable": None if self.controllable is None else
                {k: s.to_list() for k, s in zip(key, self.controllable)},
                "fatal": self.values[self.fatal].tolist(),
                "target_held": self.values[self.holds_target].tolist(),
                "target_outside_viable": [] if self.target is None else self.values[~self.target_viable].tolist(),
                "converged": self.converged.tolist(), "checks": self.checks}

    def plot(self, ax: Any = None) -> Any:
        """V̄_∞ (light) and C̄_∞ (dark) over (state, parameter); values where the target is held marked."""
        from .plotting import axes_or_new
        ax = axes_or_new(ax)
        step = float(np.min(np.diff(self.values))) if len(self.values) > 1 else 1.0
        for k, g in enumerate(self.values):
            for lo, hi in self.viable[k].intervals:
                ax.fill_between([lo, hi], g - step / 2, g + step / 2, color="C0", alpha=0.3, lw=0)
            if self.controllable is not None:
                for lo, hi in self.controllable[k].intervals:
                    ax.fill_between([lo, hi], g - step / 2, g + step / 2, color="C0", alpha=0.7, lw=0)
        if self.target is not None and self.holds_target.any():
            t = self.target.bounds[0]
            ax.plot(np.full(int(self.holds_target.sum()), t), self.values[self.holds_target], "k.", ms=4,
                    label="target held (a gait)")
            ax.legend(fontsize=7)
        ax.set_xlabel(self.model.state_names[0])
        ax.set_ylabel(self.parameter)
        return ax


def parse_axis(text: str) -> tuple[str, np.ndarray]:
    """``NAME:LO:HI:K`` -> (name, K values from LO to HI, both ends included).

    Parameters
    ----------
    text : str
        The axis, e.g. ``slope:-0.1:0.1:41``.

    Returns
    -------
    tuple of (str, numpy.ndarray)

    Raises
    ------
    ParameterError
        For a malformed axis, LO > HI, or K outside 1..401.
    """
    parts = text.split(":")
    if len(parts) != 4 or not parts[0]:
        raise ParameterError(f"param-axis must be NAME:LO:HI:K, got {text!r}", parameter='param-axis')
    try:
        lo, hi, k = float(parts[1]), float(parts[2]), int(parts[3])
    except ValueError:
        raise ParameterError(f"param-axis must be NAME:LO:HI:K with numbers, got {text!r}", parameter='param-axis') from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or not 1 <= k <= 401 or (k == 1 and lo != hi):
        raise ParameterError(f"param-axis needs finite LO <= HI and K in 1..401 (K = 1 only with LO = HI), got {text!r}", parameter='param-axis')
    return parts[0], np.linspace(lo, hi, k)


def _one_value(model: StepModel, parameter: str, value: float, target: IntervalSet | None,
               settings: RegionSettings, with_controllable: bool = True
               ) -> tuple[IntervalSet, IntervalSet | None, bool, bool, list[str], int]:
    """V_∞, C_∞, whether the target is a gait, convergence, failed checks and NLP solves at one value."""
    m = type(model)(dataclasses.replace(model.params, **{parameter: float(value)}))
    engine = RegionEngine(m, settings)
    v = engine.viable()
    checks = [f"{parameter} = {value:g}, viable: {s}" for s in v.check()]
    c = held = None
    if target is not None:
        if with_controllable:
            c = engine.controllable(target)
            checks += [f"{parameter} = {value:g}, controllable: {s}" for s in c.check(viable=v)]
        first = engine.one_step(target)
        held = bool(first is not None and all(
            bool(first.projection.contains(np.array([lo, hi]), tol=1e-9).all()) for lo, hi in target.intervals))
    converged = v.limit.known and (c is None or c.limit.known)
    best = lambda seq: seq.limit.set if seq.limit.known else seq.last   # the last set where the limit is not known
    return (best(v), None if c is None else best(c), bool(held), converged, checks,
            int(engine.log.nlp_solves))


def parameter_regions(model: StepModel, parameter: str, values: Any, target: Any = None, *, n_max: int | Literal["auto"] = 20,
                      resolution: int = 41, controllable: bool = True, executor: Executor | None = None,
                      progress: Callable[[int], None] | None = None) -> ParameterRegions:
    """V̄_∞ and C̄_∞ over (state, parameter): the regions of ``model`` at each value of one of its
    parameters (thesis Sec. 2.6.4, the parameter as a constant extra state).

    Parameters
    ----------
    model : StepModel
        A model with a one-dimensional state whose ``params`` dataclass has the field ``parameter``
        (e.g. ``IP2D`` and ``slope``, ``p_max``, ``t_min``, ``x_max``).
    parameter : str
        The parameter's field name.
    values : array_like
        Its values (each a model of its own).
    target : float, (lo, hi) or IntervalSet, optional
        The controllable regions' target (none: viable regions only).
    n_max, resolution : int
        As for :func:`gaitsynth.controllable`, per value.
    controllable : bool
        Compute C_∞ of the target too (``False``: V_∞ and whether the target is a gait only).
    executor : concurrent.futures.Executor, optional
        Runs the values (serial by default; results are identical across executors).
    progress : callable, optional
        Called with the number of values done.

    Returns
    -------
    ParameterRegions

    Raises
    ------
    ParameterError
        For a parameter the model does not have, or a value outside its range.
    """
    from .api import as_target
    names = [f.name for f in dataclasses.fields(model.params)] if dataclasses.is_dataclass(model.params) else []
    if parameter not in names:
        raise ParameterError(f"parameter must be one of {', '.join(names)} for {model.name}; got {parameter!r}",
                             parameter='params', allowed=f"one of {', '.join(names)} for {model.name}")
    vals = np.asarray(values, float).ravel()
    if len(vals) == 0 or not np.isfinite(vals).all():
        raise ParameterError("values must be a non-empty array of finite numbers", parameter='values')
    for v in vals:   # validate every value before any work
        type(model)(dataclasses.replace(model.params, **{parameter: float(v)}))
    tgt = None if target is None else as_target(target)
    settings = RegionSettings(n_max=n_max, resolution=resolution)
    args = [(model, parameter, float(v), tgt, settings, controllable) for v in vals]
    out = work.run_jobs(executor, [functools.partial(_one_value, *a) for a in args], progress)
    return ParameterRegions(model, parameter, vals, [o[0] for o in out],
                            None if tgt is None or not controllable else [o[1] for o in out],  # type: ignore[misc]
                            tgt,
                            np.array([o[2] for o in out]), np.array([o[3] for o in out]),
                            [c for o in out for c in o[4]], {"nlp_solves": sum(o[5] for o in out)})
