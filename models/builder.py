"""A model in a few lines: :func:`step_model` turns one decorated equations function into a
:class:`~gaitsynth.models.base.StepModel`.

The state, the controls, the parameters and the events are declared once, by name with their
bounds; the failures by name with their messages, and the equations function returns each
failure's row expressions under the same name.  The builder generates what the protocol of
:mod:`.base` asks for: the ``Failure`` enum (``SUCCESS``, ``STATE`` and ``CONTROL`` for the boxes,
then one member per declared failure), the frozen ``Params`` dataclass with its validation, the
boxes, the named rows (the box rows first) and the encoding of the successor; it checks the model
when it is built (:func:`~gaitsynth.models.checks.check_model`).  The result *is* a
``StepModel`` subclass, so the engines, results and the CLI treat it as any other model.

Example (the rimless wheel, ``examples/rimless.py``)::

    @gs.step_model(name="rimless", state={"omega": (0, 2)}, controls={"alpha": ("alpha_min", "alpha_max")},
                   params={"slope": (0.1, 0, 0.5), "alpha_min": 0.2, "alpha_max": 0.5},
                   failures={"flies": "the wheel leaves the ground before impact", ...}, encode="square")
    def RimlessWheel(ops, p, omega, alpha):
        ...
        return gs.models.Outcome(next_state=ops.sqrt(ops.fmax(w1sq, 0)), successor=w1sq, rows={"flies": ..., ...})
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar, cast

import numpy as np

from ..errors import ParameterError
from .base import NUMPY, Box, Equations, FailureReason, Row, StepModel

__all__ = ["Outcome", "step_model", "BuiltModel"]

Bound = float | str | None
"""A bound: a number (``None`` or ±inf: none) or the name of a parameter."""


@dataclasses.dataclass(frozen=True)
class Outcome:
    """What the equations function of :func:`step_model` returns, in either operations namespace.

    ``next_state``: the next state (a list, one entry per state coordinate, or one expression for a
    one-coordinate state); ``rows``: each declared failure's row expressions ``g <= 0`` (feasible),
    keyed by the failure's name, one expression or a list; ``successor``: a smooth encoding of the
    next state for the NLPs (with ``encode=`` declared; e.g. ω1² where ω1 = √(ω1²)); ``step_time``,
    ``duration``: optional timing (``None``: none); ``residuals``: one expression per event,
    vanishing at the event's value.
    """

    next_state: Any
    rows: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    successor: Any = None
    step_time: Any = None
    duration: Any = None
    residuals: Sequence[Any] = ()


def _as_list(x: Any) -> list[Any]:
    return list(x) if isinstance(x, (list, tuple)) else [x]


def _param_spec(name: str, spec: Any) -> tuple[float | int, float, float]:
    """``default`` or ``(default, low, high)`` -> (default, low, high), checked."""
    if isinstance(spec, (tuple, list)):
        if len(spec) != 3:
            raise ParameterError(f"parameter {name} must be declared as a default or (default, low, high), got {spec!r}",
                                 parameter='params', allowed='declared as a default or (default, low, high)')
        default, lo, hi = spec
    else:
        default, lo, hi = spec, None, None
    lo = -math.inf if lo is None else lo
    hi = math.inf if hi is None else hi
    if isinstance(default, bool) or not isinstance(default, numbers.Real) or math.isnan(float(default)):
        raise ParameterError(f"parameter {name} needs a number as its default, got {default!r}", parameter='params')
    if not float(lo) <= float(default) <= float(hi):
        raise ParameterError(f"parameter {name}'s default {default!r} lies outside its bounds [{lo}, {hi}]", parameter='params')
    value: float | int = int(default) if isinstance(default, numbers.Integral) else float(default)
    return value, float(lo), float(hi)


def _make_params(cls_name: str, module: str, specs: dict[str, tuple[float | int, float, float]]) -> type:
    """The frozen, keyword-only parameter dataclass, validated at construction."""

    def post_init(self: Any) -> None:
        for name, (default, lo, hi) in specs.items():
            v = getattr(self, name)
            integral = isinstance(default, numbers.Integral)
            infinite = not math.isfinite(float(default))     # inf is a value only where the default is one
            rng = f"in [{lo:g}, {hi:g}]" if math.isfinite(lo) or math.isfinite(hi) else "(any)"
            kind = "an integer" if integral else "a number" if infinite else "a finite number"
            ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and not math.isnan(float(v))
            ok = ok and (isinstance(v, numbers.Integral) or not integral)
            ok = ok and lo <= float(v) <= hi and (math.isfinite(float(v)) or infinite)
            if not ok:
                raise ParameterError(f"{name} must be {kind} {rng}, got {v!r}", parameter=name, allowed=f'{kind} {rng}')
            if not integral:
                object.__setattr__(self, name, float(v))

    fields = [(n, int if isinstance(d, numbers.Integral) else float, dataclasses.field(default=d))
              for n, (d, _, _) in specs.items()]
    params = dataclasses.make_dataclass("Params", fields, frozen=True, kw_only=True, namespace={"__post_init__": post_init})
    params.__module__, params.__qualname__ = module, f"{cls_name}.Params"
    params.__doc__ = f"Parameters of {cls_name}: " + (", ".join(
        f"{n} = {d!r}" + (f" in [{lo:g}, {hi:g}]" if math.isfinite(lo) or math.isfinite(hi) else "")
        for n, (d, lo, hi) in specs.items()) or "none") + "."
    return params


def _check_bounds(what: str, decl: Mapping[str, Any], params: Mapping[str, Any]) -> dict[str, tuple[Bound, Bound]]:
    out: dict[str, tuple[Bound, Bound]] = {}
    for name, b in decl.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise ParameterError(f"{what} names must be Python identifiers, got {name!r}", parameter=what, allowed='Python identifiers')
        if not (isinstance(b, (tuple, list)) and len(b) == 2):
            raise ParameterError(f"{what} {name} must be declared with bounds (lo, hi), got {b!r}",
                                 parameter=what, allowed='declared with bounds (lo, hi)')
        for v in b:
            if isinstance(v, str) and v not in params:
                raise ParameterError(f"{what} {name}'s bound {v!r} is no declared parameter (params: {', '.join(params) or 'none'})", parameter=what)
            if not (v is None or isinstance(v, str) or (isinstance(v, numbers.Real) and not math.isnan(float(v)))):
                raise ParameterError(f"{what} {name}'s bounds must be numbers, None or parameter names, got {b!r}",
                                     parameter=what, allowed='numbers, None or parameter names')
        out[name] = (b[0], b[1])
    return out


def _bound_text(name: str, lo: Bound, hi: Bound) -> str:
    left = "" if lo is None or (not isinstance(lo, str) and math.isinf(lo)) else f"{lo:g} <= " if not isinstance(lo, str) else f"{lo} <= "
    right = "" if hi is None or (not isinstance(hi, str) and math.isinf(hi)) else f" <= {hi:g}" if not isinstance(hi, str) else f" <= {hi}"
    return f"{left}{name}{right}"


def _has(b: Bound) -> bool:
    return isinstance(b, str) or (b is not None and math.isfinite(float(b)))


class BuiltModel(StepModel):
    """The base of the classes :func:`step_model` makes (a :class:`StepModel`); see there."""

    equations: ClassVar[Callable[..., Outcome]]
    """The user's equations function, ``equations(ops, p, **coordinates) -> Outcome``."""
    _state_bounds: ClassVar[dict[str, tuple[Bound, Bound]]]
    _control_bounds: ClassVar[dict[str, tuple[Bound, Bound]]]
    _event_bounds: ClassVar[dict[str, tuple[Bound, Bound]]]
    _failure_names: ClassVar[tuple[str, ...]]
    _encode: ClassVar[Any]
    """The encoding of states (a function of arrays), or None."""
    _solve_events: ClassVar[Any]
    """The numeric events ``f(p, state, control)``, or None."""
    _next_names: ClassVar[tuple[str, ...] | None]
    example_target: ClassVar[Any] = None
    """The target ``gaitsynth regions`` uses without ``--target`` (``target=`` of the declaration)."""

    def __init__(self, params: Any = None, **values: float) -> None:
        """``Model(params)`` or ``Model(name=value, ...)``; checked (``gaitsynth.check_model``)."""
        super().__init__(params, **values)
        for what, bounds in (("state", self._state_bounds), ("control", self._control_bounds),
                             ("event", self._event_bounds)):
            for name, (lo, hi) in bounds.items():
                a, b = self._value(lo, -math.inf), self._value(hi, math.inf)
                if not a <= b:
                    raise ParameterError(f"{type(self).__name__}: the {what} bounds {_bound_text(name, lo, hi)} are empty "
                                         f"({a:g} > {b:g}): choose parameters with lo <= hi",
                                         parameter=what)
        from .checks import check_model
        _checked(type(self), self.params, lambda: check_model(self, samples=64))

    def _value(self, b: Bound, default: float) -> float:
        if b is None:
            return default
        return float(getattr(self.params, b)) if isinstance(b, str) else float(b)

    def _box(self, bounds: Mapping[str, tuple[Bound, Bound]]) -> Box:
        return Box(tuple(bounds), tuple(self._value(lo, -math.inf) for lo, _ in bounds.values()),
                   tuple(self._value(hi, math.inf) for _, hi in bounds.values()))

    @property
    def state_box(self) -> Box:
        return self._box(self._state_bounds)

    @property
    def control_box(self) -> Box:
        return self._box(self._control_bounds)

    @property
    def event_box(self) -> Box:
        return self._box(self._event_bounds)

    @property
    def next_state_names(self) -> tuple[str, ...]:
        return self._next_names or super().next_state_names

    @functools.cached_property
    def _layout(self) -> tuple[int, ...]:
        """How many row expressions each declared failure returns (one numeric evaluation)."""
        ns, nc, ne = len(self.state_names), len(self.control_names), len(self.event_names)
        mid = [np.array([_mid(self._value(lo, -math.inf), self._value(hi, math.inf))])
               for lo, hi in list(self._state_bounds.values()) + list(self._control_bounds.values())
               + list(self._event_bounds.values())]
        with np.errstate(all="ignore"):
            out = self._call(NUMPY, mid[:ns], mid[ns:ns + nc], mid[ns + nc:ns + nc + ne])
        return tuple(len(_as_list(out.rows[f])) if f in out.rows else 0 for f in self._failure_names)

    @functools.cached_property
    def _rows(self) -> tuple[Row, ...]:
        F: Any = self.Failure
        rows = []
        for bounds, code in ((self._state_bounds, "STATE"), (self._control_bounds, "CONTROL")):
            for name, (lo, hi) in bounds.items():
                rows += [Row(f"{name}_min", F[code])] if _has(lo) else []
                rows += [Row(f"{name}_max", F[code])] if _has(hi) else []
        for f, k in zip(self._failure_names, self._layout):
            rows += [Row(f, F[f.upper()])] if k == 1 else [Row(f"{f}_{i}", F[f.upper()]) for i in range(1, k + 1)]
        return tuple(rows)

    @property
    def rows(self) -> tuple[Row, ...]:
        return self._rows

    def _call(self, ops: Any, state: Sequence[Any], control: Sequence[Any], events: Sequence[Any]) -> Outcome:
        kw = dict(zip(self.state_names, state)) | dict(zip(self.control_names, control)) | dict(zip(self.event_names, events))
        out = type(self).equations(ops, self.params, **kw)
        if not isinstance(out, Outcome):
            raise ParameterError(f"{type(self).__name__}'s equations must return gs.models.Outcome(next_state=..., rows={{...}}), "
                                 f"got {type(out).__name__}",
                                 parameter='equations')
        unknown = sorted(set(out.rows) - set(self._failure_names))
        if unknown:
            raise ParameterError(f"{type(self).__name__}'s equations return rows for {', '.join(unknown)}, which is no "
                                 f"declared failure ({', '.join(self._failure_names)}): declare it in failures={{...}}",
                                 parameter='equations')
        return out

    def _equations(self, ops: Any, state: Sequence[Any], control: Sequence[Any], *, timing: bool = True,
                   events: Sequence[Any] = ()) -> Equations:
        out = self._call(ops, state, control, events)
        rows: list[Any] = []
        for bounds, values in ((self._state_bounds, state), (self._control_bounds, control)):
            for (lo, hi), x in zip(bounds.values(), values):    # a parameter bound set to ±inf: a row that holds
                a, b = self._value(lo, -math.inf), self._value(hi, math.inf)
                rows += [a - x if math.isfinite(a) else 0 * x - 1] if _has(lo) else []
                rows += [x - b if math.isfinite(b) else 0 * x - 1] if _has(hi) else []
        for f, k in zip(self._failure_names, self._layout):
            got = _as_list(out.rows[f]) if f in out.rows else []
            if len(got) != k:
                raise ParameterError(f"{type(self).__name__}'s equations returned {len(got)} row(s) for {f!r} here and {k} "
                                     "at the box midpoint: return the same number of rows for every state and control",
                                     parameter='equations')
            rows += got
        successor = None if out.successor is None else _as_list(out.successor)
        if (successor is None) != (self._encode is None):
            raise ParameterError(f"{type(self).__name__}: a successor needs encode= (the map of a state to the successor's "
                                 "encoding), and encode= needs the equations to return successor=..."
                                 + (" (returned none)" if successor is None else " (none declared)"),
                                 parameter='encode')
        return Equations(next_state=_as_list(out.next_state), rows=rows, step_time=out.step_time,
                         duration=out.duration, successor=successor, residuals=list(out.residuals))

    def encode_state(self, state: Any) -> np.ndarray:
        v = np.asarray(state, dtype=float)
        return v if self._encode is None else np.asarray(self._encode(v), dtype=float)

    def events(self, state: Any, control: Any) -> np.ndarray:
        if not self.event_names:
            return super().events(state, control)
        assert self._solve_events is not None
        s, u = self._split(state, control)
        return np.asarray(self._solve_events(self.params, s, u), dtype=float)


def _mid(lo: float, hi: float) -> float:
    if math.isfinite(lo) and math.isfinite(hi):
        return 0.5 * (lo + hi)
    return lo + 1.0 if math.isfinite(lo) else hi - 1.0 if math.isfinite(hi) else 0.0


_CHECKED: dict[tuple[type, Any], bool] = {}


def _checked(cls: type, params: Any, check: Callable[[], Any]) -> None:
    """Run ``check`` once per (class, parameters)."""
    key = (cls, params)
    try:
        if key in _CHECKED:
            return
    except TypeError:       # unhashable parameters: check every time
        check()
        return
    check()
    _CHECKED[key] = True


def _squared(v: np.ndarray) -> np.ndarray:
    return np.sign(v) * v * v


def step_model(*, name: str, state: Mapping[str, tuple[Bound, Bound]], failures: Mapping[str, str],
               controls: Mapping[str, tuple[Bound, Bound]] | None = None, params: Mapping[str, Any] | None = None,
               encode: str | Callable[[np.ndarray], np.ndarray] | None = None,
               events: Mapping[str, tuple[Bound, Bound]] | None = None,
               solve_events: Callable[..., Any] | None = None, event_failure: str | None = None,
               next_state_names: Sequence[str] | None = None,
               target: Any = None) -> Callable[[Callable[..., Outcome]], type[BuiltModel]]:
    """Declare a step model; decorate its equations function to get the model class.

    Parameters
    ----------
    name : str
        A short identifier of the model (``"rimless"``).
    state : dict
        ``{coordinate: (lo, hi)}``: the state coordinates and the 0-step viable box V_0.  A bound is
        a number, ``None`` (none) or the name of a parameter.  Each finite bound becomes a row
        (failure ``STATE``).
    failures : dict
        ``{name: message}``, in the order failures are reported: the ways a step fails.  The
        equations return each one's row expressions under its name (the enum member is the name
        upper-cased; ``STATE`` and ``CONTROL`` are taken by the boxes).
    controls : dict, optional
        ``{coordinate: (lo, hi)}``: the controls of the next step and the box U (rows with
        failure ``CONTROL``).  None or empty: a model without controls.
    params : dict, optional
        ``{name: default}`` or ``{name: (default, low, high)}`` (``None`` for no bound); an integer
        default makes an integer parameter.  The model takes them as keywords, validated.
    encode : "square" or callable, optional
        The map of state values to the successor's encoding (``"square"``: sign(v)·v², for a
        speed whose root has an infinite slope at 0); needs ``successor=`` in the outcome.
    events : dict, optional
        ``{event: (lo, hi)}``: quantities of a step without closed form (a stance duration),
        extra NLP variables defined by the outcome's ``residuals``.
    solve_events : callable, optional
        ``solve_events(p, state, control) -> array (..., events)``: the events found numerically
        (NaN where a step has none); required with ``events``.
    event_failure : str, optional
        The failure reported where ``solve_events`` finds no event.
    next_state_names : sequence of str, optional
        Names of the next state's coordinates (default ``v0`` -> ``v1``, others ``x_next``).
    target : float or (lo, hi), optional
        An example target: what ``gaitsynth regions`` uses without ``--target``.

    Returns
    -------
    callable
        A decorator: ``equations(ops, p, <state>, <controls>, <events>) -> Outcome`` (the
        coordinates by their declared names, ``p`` the parameters, ``ops`` ``gs.models.NUMPY`` or
        ``gs.models.CASADI``) becomes a :class:`~gaitsynth.StepModel` subclass of the function's name.

    Raises
    ------
    ParameterError
        Naming the declaration to fix: a bound naming no parameter, an equations function whose
        arguments are not the declared coordinates, failure names that collide, events without
        ``solve_events``; the built model is checked too (:func:`gaitsynth.check_model`).
    """
    pspecs = {n: _param_spec(n, s) for n, s in (params or {}).items()}
    for n in pspecs:
        if not n.isidentifier():
            raise ParameterError(f"parameter names must be Python identifiers, got {n!r}", parameter='params', allowed='Python identifiers')
    sb = _check_bounds("state", state, pspecs)
    cb = _check_bounds("control", controls or {}, pspecs)
    eb = _check_bounds("event", events or {}, pspecs)
    if not sb:
        raise ParameterError("state must declare at least one coordinate: state={'v': (lo, hi)}",
                             parameter='state', allowed="declare at least one coordinate: state={'v': (lo, hi)}")
    coords = list(sb) + list(cb) + list(eb)
    if len(set(coords)) != len(coords):
        raise ParameterError(f"state, control and event names must differ, got {coords}", parameter='state', allowed='differ')
    names = tuple(failures)
    upper = [f.upper() for f in names]
    taken = {"SUCCESS", "STATE", "CONTROL"}
    if any(not isinstance(f, str) or not f.isidentifier() for f in names) or len(set(upper)) != len(upper) or taken & set(upper):
        raise ParameterError(f"failures must be distinct identifiers other than success, state and control (generated), "
                             f"got {list(names)}",
                             parameter='failures', allowed='distinct identifiers other than success, state and control (generated)')
    if not all(isinstance(m, str) and m for m in failures.values()):
        raise ParameterError("each failure needs a message: failures={'name': 'what went wrong', ...}", parameter='failures')
    if eb and solve_events is None:
        raise ParameterError("events need solve_events=f(p, state, control) -> array (..., events) (NaN where none)", parameter='events')
    if event_failure is not None and event_failure not in names:
        raise ParameterError(f"event_failure must be one of the failures {list(names)}, got {event_failure!r}",
                             parameter='event_failure', allowed=f'one of the failures {list(names)}')
    if isinstance(encode, str) and encode != "square":
        raise ParameterError(f"encode must be 'square' or a function of the state values, got {encode!r}",
                             parameter='encode', allowed="'square' or a function of the state values")
    enc: Callable[[np.ndarray], np.ndarray] | None = _squared if encode == "square" else (
        encode if callable(encode) else None)
    if encode is not None and not isinstance(encode, str) and not callable(encode):
        raise ParameterError(f"encode must be 'square' or a function of the state values, got {encode!r}",
                             parameter='encode', allowed="'square' or a function of the state values")
    if next_state_names is not None and len(next_state_names) != len(sb):
        raise ParameterError(f"next_state_names needs {len(sb)} name(s), got {list(next_state_names)}", parameter='next_state_names')

    def build(fn: Callable[..., Outcome]) -> type[BuiltModel]:
        try:
            sig = list(inspect.signature(fn).parameters)
        except (TypeError, ValueError):
            sig = []
        if len(sig) < 2 or sorted(sig[2:]) != sorted(coords):
            raise ParameterError(f"the equations function must be {fn.__name__}(ops, p, {', '.join(coords)}): its arguments "
                                 f"after (ops, p) are the declared state, controls and events by name; got ({', '.join(sig)})",
                                 parameter='equations')
        cls_name, module = fn.__name__, fn.__module__
        members = [("SUCCESS", (0, "no failure")),
                   ("STATE", (1, "state outside V_0: " + ", ".join(_bound_text(n, *b) for n, b in sb.items()))),
                   ("CONTROL", (2, "control outside U: " + (", ".join(_bound_text(n, *b) for n, b in cb.items()) or "none")))]
        members += [(f.upper(), (3 + k, failures[f])) for k, f in enumerate(names)]
        failure: Any = cast(Any, FailureReason)(f"{cls_name}Failure", members)
        failure.__module__, failure.__qualname__ = module, f"{cls_name}.Failure"
        namespace = {
            "__module__": module, "__qualname__": fn.__qualname__, "__doc__": fn.__doc__ or f"The {name} model (gs.step_model).",
            "name": name, "state_names": tuple(sb), "control_names": tuple(cb), "event_names": tuple(eb),
            "Failure": failure, "Params": _make_params(cls_name, module, pspecs),
            "equations": staticmethod(fn), "_state_bounds": sb, "_control_bounds": cb, "_event_bounds": eb,
            "_failure_names": names, "_encode": staticmethod(enc) if enc is not None else None,
            "_solve_events": staticmethod(solve_events) if solve_events is not None else None,
            "_next_names": tuple(next_state_names) if next_state_names is not None else None,
            "event_failure": int(failure[event_failure.upper()]) if event_failure else 0,
            "example_target": target,
        }
        return type(cls_name, (BuiltModel,), namespace)

    return build

