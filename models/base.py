"""The protocol every model follows.

A *model* maps a state at a Poincaré section (midstance, apex, ...; thesis Sec. 2.4.3) and the
controls of the next step to the next state, with a failure enum (code 0 = success, a message per
member), named constraint rows ``g <= 0`` and a vectorised :meth:`Model.step`.

A :class:`StepModel` writes its equations once, generic in an operations namespace
(:data:`NUMPY` or :data:`CASADI`), so the vectorised numeric form and the CasADi symbolic form used
by the region NLPs are the same equations by construction.  Quantities of a step with no closed
form (a stance duration, an event time) are *events*: decision variables of the NLPs defined by
residual equations, solved numerically by :meth:`StepModel.events` (see ``docs/models.md``).
The 3D IP and the simplest walker integrate ODEs with events and follow :class:`Model` directly.
"""

from __future__ import annotations

import abc
import dataclasses
import enum
import functools
import math
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, cast

import casadi as ca
import numpy as np
from scipy import special

from .. import work
from ..errors import ParameterError, shown

__all__ = [
    "NUMPY",
    "CASADI",
    "Box",
    "Equations",
    "ParamsModel",
    "FailureReason",
    "Model",
    "Row",
    "StepModel",
    "SquaredVelocityEncoding",
    "StepResult",
    "check_limit",
]


class FailureReason(enum.IntEnum):
    """Base class of the per-model failure enums; each member carries a readable message.

    Every enum has the member ``SUCCESS = 0`` ("no failure"); the failures have codes >= 1.
    """

    message: str

    def __new__(cls, code: int, message: str) -> FailureReason:
        obj = int.__new__(cls, code)
        obj._value_ = code
        obj.message = message
        return obj

    def __str__(self) -> str:
        return self.message


@dataclasses.dataclass(frozen=True)
class Row:
    """One named constraint row ``g <= 0`` and the failure it signals when violated."""

    name: str
    reason: FailureReason


@dataclasses.dataclass(frozen=True)
class Box:
    """An axis-aligned box ``lo <= z <= hi`` over named coordinates (bounds may be infinite)."""

    names: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the points (last axis = coordinates) inside the closed box."""
        z = np.asarray(points, dtype=float)
        return np.all((z >= np.asarray(self.lo)) & (z <= np.asarray(self.hi)), axis=-1)


@dataclasses.dataclass(frozen=True)
class Equations:
    """What a model's generic equations return, in either operations namespace.

    ``successor`` is a smooth encoding of the next state used by the NLPs for set membership
    (``None``: the next state itself); it must be increasing in each coordinate, with
    :meth:`StepModel.encode_state` mapping state bounds to it (e.g. v1² for a velocity v1 >= 0,
    which avoids the square root's infinite slope at v1 = 0).
    """

    next_state: list[Any]
    rows: list[Any]
    step_time: Any
    duration: Any
    successor: list[Any] | None = None
    residuals: list[Any] = dataclasses.field(default_factory=list)
    """Equations that vanish at the step's events (one per event, see :attr:`StepModel.event_names`)."""


@dataclasses.dataclass(frozen=True)
class StepResult:
    """Vectorised outcome of :meth:`StepModel.step`.

    ``next_state`` has the state coordinates on its last axis and is NaN where the step failed;
    ``failure`` holds the failure codes (0 = success) of the model's ``Failure`` enum;
    ``step_time`` is t_st (midstance to collision, NaN where undefined) and ``duration`` the
    midstance-to-midstance time (NaN where the step failed).
    """

    next_state: np.ndarray
    failure: np.ndarray
    step_time: np.ndarray
    duration: np.ndarray
    failure_enum: type[FailureReason]
    events: np.ndarray | None = None
    """The event values of each step (last axis in the order of ``event_names``), if any."""

    @property
    def ok(self) -> np.ndarray:
        """Mask of the successful steps."""
        return self.failure == 0

    def reasons(self) -> list[FailureReason | None]:
        """The failure reason of each step (flattened), ``None`` for a successful one."""
        return [None if c == 0 else cast(Callable[[int], FailureReason], self.failure_enum)(int(c)) for c in self.failure.ravel()]


class _NumpyOps:
    """Elementwise operations on numpy arrays (the numeric form).

    Both namespaces offer ``sin``, ``cos``, ``tan``, ``sqrt``, ``sinh``, ``cosh``, ``exp``,
    ``log``, ``asinh``, ``atanh``, ``atan2(y, x)``, ``fmax``, ``fmin`` and the flag ``symbolic``.
    """

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)
    sinh = staticmethod(np.sinh)
    cosh = staticmethod(np.cosh)
    tan = staticmethod(np.tan)
    exp = staticmethod(np.exp)
    log = staticmethod(np.log)
    asinh = staticmethod(np.arcsinh)
    atanh = staticmethod(np.arctanh)
    atan2 = staticmethod(np.arctan2)
    fmax = staticmethod(np.fmax)
    fmin = staticmethod(np.fmin)
    symbolic = False


def _safe_sqrt(a: Any) -> Any:
    """sqrt with a tiny floor inside (1e-30): finite derivatives where the argument reaches 0
    (e.g. √(2 - 2cos φ + v0²) at v0 = x = 0); off by at most 1e-15 from the exact root."""
    return ca.sqrt(ca.fmax(a, 0) + 1e-30)


class _CasadiOps:
    """The same operations on CasADi SX expressions (the symbolic form)."""

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    sqrt = staticmethod(_safe_sqrt)
    sinh = staticmethod(ca.sinh)
    cosh = staticmethod(ca.cosh)
    tan = staticmethod(ca.tan)
    exp = staticmethod(ca.exp)
    log = staticmethod(ca.log)
    asinh = staticmethod(ca.asinh)
    atanh = staticmethod(ca.atanh)
    atan2 = staticmethod(ca.atan2)
    fmax = staticmethod(ca.fmax)
    fmin = staticmethod(ca.fmin)
    symbolic = True


NUMPY = _NumpyOps()
CASADI = _CasadiOps()


MAX_LIMIT = 1e6
"""The largest finite limit a model takes (in its non-dimensional units: a million leg lengths or
√(g/l) time units).  Beyond it a finite limit means "no limit" in every computed range, and its
constants (1e308 in a constraint row) break the NLPs' arithmetic: say ``inf`` instead."""


def check_limit(name: str, value: float, *, low: float, strict: bool = False,
                allow_inf: bool = True) -> float:
    """Validate a scalar parameter (for the ``__post_init__`` of a model's ``Params``).

    Parameters
    ----------
    name : str
        The parameter's name, used in the message.
    value : float
        The value given.
    low : float
        The lower bound.
    strict : bool
        ``value > low`` instead of ``>=``.
    allow_inf : bool
        Whether +inf (no limit) is allowed.

    Returns
    -------
    float
        The value as a float.

    Raises
    ------
    ParameterError
        Naming the parameter and its allowed range, for a value that is not a number, NaN, below
        the bound, finite above :data:`MAX_LIMIT`, or infinite where that is not allowed.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {shown(value)}", parameter=name, allowed='a number') from None
    bound = f"> {low:g}" if strict else f">= {low:g}"
    allowed = (f"{bound} and <= {MAX_LIMIT:g}" + (", or inf for no limit" if allow_inf else ""))
    bad = (math.isnan(v) or (v <= low if strict else v < low) or (math.isinf(v) and not allow_inf)
           or (math.isfinite(v) and v > MAX_LIMIT))
    if bad:
        raise ParameterError(f"{name} must be {allowed}, got {shown(value)}", parameter=name, allowed=f'{allowed}')
    return v


class ParamsModel:
    """Identity of a model by its validated parameters: construction from ``params`` or limit
    keywords, equality, hashing, repr and pickling (CasADi functions are rebuilt lazily)."""

    Params: ClassVar[type]

    def __init__(self, params: Any = None, **limits: float) -> None:
        """``Model(params)`` or ``Model(limit=value, ...)`` (validated by the ``Params`` class)."""
        if params is not None and limits:
            raise ParameterError("give either params or limit keywords, not both", parameter='params')
        if params is not None and not isinstance(params, self.Params):
            raise ParameterError(f"params must be a {self.Params.__name__}, got {type(params).__name__}",
                                 parameter='params', allowed=f'a {self.Params.__name__}')
        if params is None:
            try:
                params = self.Params(**limits)
            except TypeError:
                allowed = ", ".join(f.name for f in dataclasses.fields(self.Params))
                unknown = ", ".join(sorted(set(limits) - {f.name for f in dataclasses.fields(self.Params)}))
                raise ParameterError(f"{unknown} does not apply to {type(self).__name__} (it takes {allowed})",
                                     parameter='limits', allowed=allowed) from None
        self.params = params

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.params == self.params

    def __hash__(self) -> int:
        return hash((type(self), self.params))

    def __getstate__(self) -> dict[str, Any]:
        return {"params": self.params}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.params = state["params"]


class Model(ParamsModel, abc.ABC):
    """What every model has: named state and control coordinates, the 0-step viable box V_0 and
    the control box U, a failure enum (``SUCCESS = 0`` and one member per way a step fails, each
    with a message), named constraint rows, and a vectorised :meth:`step`."""

    name: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]
    control_names: ClassVar[tuple[str, ...]]
    Failure: ClassVar[type[FailureReason]]
    Params: ClassVar[type]

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        failure = cls.__dict__.get("Failure")
        members: list[Any] = list(failure.__members__.values()) if isinstance(failure, enum.EnumMeta) else []
        codes = {int(m) for m in members}
        if isinstance(failure, enum.EnumMeta) and (0 not in codes or failure(0).name != "SUCCESS"):
            raise TypeError(f"{cls.__name__}.Failure must have the member SUCCESS = 0")

    @property
    def next_state_names(self) -> tuple[str, ...]:
        """Names of the next state's coordinates (``v0`` -> ``v1``; others get ``_next``)."""
        return tuple(n[:-1] + "1" if n.endswith("0") else f"{n}_next" for n in self.state_names)

    @property
    @abc.abstractmethod
    def state_box(self) -> Box:
        """The 0-step viable box V_0 of states."""

    @property
    @abc.abstractmethod
    def control_box(self) -> Box:
        """The box U of allowed controls (limits included)."""

    @property
    @abc.abstractmethod
    def rows(self) -> tuple[Row, ...]:
        """The constraint rows, in the order in which failures are reported."""

    @property
    def row_names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.rows)

    @abc.abstractmethod
    def step(self, state: Any, control: Any, *, tol: float = 0.0) -> StepResult:
        """Evaluate steps, vectorised over the leading axes of ``state`` and ``control``."""


class StepModel(Model):
    """A model whose step is written once, as equations generic in an operations namespace
    (:data:`NUMPY` for the vectorised numeric step, :data:`CASADI` for the region NLPs), so the
    two forms are the same equations by construction.

    The short way to write one is :func:`gaitsynth.step_model` (a decorated equations function;
    it generates the failure enum, the parameters, the boxes and the rows).  By hand, a subclass
    defines ``name``, ``state_names``, ``control_names``, ``Failure`` (a :class:`FailureReason`
    enum), ``Params`` (a frozen dataclass), the properties ``state_box``, ``control_box`` and
    ``rows`` (one :class:`Row` per row expression, in order) and ``_equations(ops, state,
    control, *, timing=True, events=())`` returning :class:`Equations`; with a ``successor``
    encoding it overrides :meth:`encode_state` to match.  Models with events also set
    :attr:`event_names`, :attr:`event_box` and :meth:`events`.  ``gaitsynth.check_model(model)``
    checks all of this on random samples (docs/models.md).
    """

    event_names: ClassVar[tuple[str, ...]] = ()
    """Hidden quantities of a step that have no closed form (e.g. a stance duration), each
    defined by one of :attr:`Equations.residuals`; extra decision variables of the NLPs."""
    event_failure: ClassVar[int] = 0
    """The failure code reported where :meth:`events` finds no event (NaN)."""

    # -- what a subclass provides -------------------------------------------------------------
    @abc.abstractmethod
    def _equations(self, ops: Any, state: Sequence[Any], control: Sequence[Any], *,
                   timing: bool = True, events: Sequence[Any] = ()) -> Equations:
        """The map and constraint rows, written once for both operation namespaces.

        With ``timing=False`` the step time and duration may be left out (``None``) unless a
        constraint row needs them: the grid engine asks only for successors and feasibility.
        ``events`` are the values of :attr:`event_names` (numbers or CasADi symbols)."""

    interval_control: ClassVar[str | None] = None
    """A control whose feasible values at a fixed state and fixed other controls form one
    interval, given in closed form by :meth:`control_interval` (None: no such control).  The
    NLP engine then finds band ends at fixed states by a sweep of the other control
    (``regions.sweep``) instead of NLPs."""

    def control_interval(self, state: Any, others: Any, lo: Any, hi: Any) -> tuple[np.ndarray, np.ndarray]:
        """The values [u_lo, u_hi] of :attr:`interval_control` with which the step from ``state``
        (..., states) with the other controls ``others`` (..., controls - 1) meets every row and
        lands in [lo, hi] (u_lo > u_hi where none does).  Only for models that set
        :attr:`interval_control`."""
        raise NotImplementedError(f"{self.name} has no interval control")

    def has_interval_control(self) -> bool:
        """Whether :meth:`control_interval` applies to this model: it declares an
        :attr:`interval_control`, and the class that writes the interval also writes the
        equations (a subclass with equations of its own does not inherit the interval)."""
        if self.interval_control is None:
            return False
        mro = type(self).__mro__
        return next(c for c in mro if "control_interval" in vars(c)) is next(c for c in mro if "_equations" in vars(c))

    reach_reason: ClassVar[str] = ""
    """Why :meth:`stepping_reach` bounds the states that can step (for messages)."""

    def stepping_reach(self) -> float | None:
        """An end v* of the states from which a step can meet the limits, from the model's closed
        forms (every V_n and C_n lies below it), or None where the model claims none (default)."""
        return None

    def t_min_for_reach(self, state: float) -> float:
        """The step-time limit whose :meth:`stepping_reach` is ``state`` (models that have one)."""
        raise NotImplementedError(f"{self.name} has no stepping reach")

    def magnitude_note(self, state_hi: float, limit: float) -> str | None:
        """Why the regions on states up to ``state_hi`` cannot be resolved, where the terms of a
        step's successor exceed ``limit`` in size; None (default) where they do not or the model
        does not say."""
        return None

    def own_closed_forms(self) -> bool:
        """Whether :meth:`stepping_reach` and :meth:`magnitude_note` speak for this model's
        equations: the class that writes them also writes :meth:`_equations` (a subclass with
        equations of its own does not inherit them)."""
        mro = type(self).__mro__
        eq = next(c for c in mro if "_equations" in vars(c))
        return all(next(c for c in mro if name in vars(c)) is eq for name in ("stepping_reach", "magnitude_note")
                   if next(c for c in mro if name in vars(c)) is not StepModel)

    @property
    def fixed_state_rows(self) -> tuple[tuple[str, int], ...]:
        """Rows that, at a fixed state, depend on one control alone and monotonically, as
        ``(row name, control index)``: at a fixed state such a row is a bound on that control
        (:meth:`fixed_state_bounds`), which the NLP engine imposes instead of the row where it
        solves at fixed states (the IP's step-time limit 3.31b, whose symbolic form is a
        quadrature).  None by default."""
        return ()

    def fixed_state_bounds(self, state: Any) -> tuple[np.ndarray, np.ndarray]:
        """The control box at each state (rows of ``state``) tightened by the rows of
        :attr:`fixed_state_rows`: (lo, hi), each (states, controls), lo > hi where such a row
        holds for no value of its control.  Each row's end is found by bisection on the numeric
        rows (64 halvings of the control range) and taken on the feasible side, so the bound
        implies the row to rounding; a control range without a finite end is left alone."""
        s = np.atleast_2d(np.asarray(state, float))
        if s.shape[-1:] != (len(self.state_names),) or not np.all(np.isfinite(s)):
            raise ParameterError(f"state must be finite, with {len(self.state_names)} coordinate(s) "
                                 f"{self.state_names} per row; got shape {s.shape}",
                                 parameter='state', allowed=f'finite, with {len(self.state_names)} coordinate(s) {self.state_names} per row')
        box = self.control_box
        lo = np.tile(np.asarray(box.lo, float), (len(s), 1))
        hi = np.tile(np.asarray(box.hi, float), (len(s), 1))
        base = np.where(np.isfinite(lo[0]), lo[0], np.where(np.isfinite(hi[0]), hi[0], 0.0))
        names = self.row_names
        for name, j in self.fixed_state_rows:
            a, b = float(box.lo[j]), float(box.hi[j])
            if not (math.isfinite(a) and math.isfinite(b)):
                continue
            r = names.index(name)

            def violated(x: np.ndarray, r: int = r, j: int = j) -> np.ndarray:
                u = np.tile(base, (len(s), 1))
                u[:, j] = x
                return ~(self.constraint_values(s, u)[:, r] <= 0)      # NaN counts as violated

            at_a, at_b = violated(np.full(len(s), a)), violated(np.full(len(s), b))
            left, right = np.full(len(s), a), np.full(len(s), b)       # at_a: feasible side right
            for _ in range(64):
                mid = 0.5 * (left + right)
                bad = violated(mid)
                go_right = np.where(at_a, bad, ~bad)
                left, right = np.where(go_right, mid, left), np.where(go_right, right, mid)
            lower = at_a & ~at_b
            upper = ~at_a & at_b
            lo[lower, j] = np.maximum(lo[lower, j], right[lower])
            hi[upper, j] = np.minimum(hi[upper, j], left[upper])
            lo[at_a & at_b, j], hi[at_a & at_b, j] = np.inf, -np.inf
        return lo, hi

    @property
    def event_box(self) -> Box:
        """Bounds of the events inside the NLPs."""
        return Box(self.event_names, (), ())

    def events(self, state: Any, control: Any) -> np.ndarray:
        """The events of each step, solved numerically (last axis in the order of
        :attr:`event_names`; NaN where a step has none).  Models without events return an empty
        last axis."""
        s, u = self._split(state, control)
        return np.zeros(s.shape[:-1] + (0,))

    # -- shared machinery ---------------------------------------------------------------------
    def encode_state(self, state: Any) -> np.ndarray:
        """Map state values to the encoding of :attr:`Equations.successor` (identity by default)."""
        return np.asarray(state, dtype=float)

    def symbolic_parts(self, w: Any) -> Equations:
        """The equations on a CasADi vector ``w = (state, control, events)``."""
        ns, nc = len(self.state_names), len(self.control_names)
        eq = self._equations(CASADI, [w[i] for i in range(ns)], [w[ns + j] for j in range(nc)],
                             events=[w[ns + nc + k] for k in range(len(self.event_names))])
        self._check_lengths(eq)
        return eq

    def _split(self, state: Any, control: Any) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(state, dtype=float)
        u = np.asarray(control, dtype=float)
        ns, nc = len(self.state_names), len(self.control_names)
        if s.shape[-1:] != (ns,) or u.shape[-1:] != (nc,):
            raise ParameterError(
                f"state must have {ns} coordinate(s) {self.state_names} and control {nc} "
                f"coordinate(s) {self.control_names} on the last axis; got shapes {s.shape}, {u.shape}",
                parameter='state', allowed=f"{ns} state and {nc} control coordinates on the last axis")
        if s.shape[:-1] == u.shape[:-1]:      # nothing to broadcast (the closed loop's every step)
            return s, u
        lead = np.broadcast_shapes(s.shape[:-1], u.shape[:-1])
        return np.broadcast_to(s, lead + (ns,)), np.broadcast_to(u, lead + (nc,))

    def _evaluate(self, state: Any, control: Any, timing: bool = True
                  ) -> tuple[Equations, tuple[int, ...], np.ndarray]:
        s, u = self._split(state, control)
        ev = self.events(s, u) if self.event_names else np.zeros(s.shape[:-1] + (0,))
        with np.errstate(all="ignore"):
            eq = self._equations(NUMPY, [s[..., i] for i in range(s.shape[-1])],
                                 [u[..., j] for j in range(u.shape[-1])], timing=timing,
                                 events=[ev[..., k] for k in range(ev.shape[-1])])
        self._check_lengths(eq)
        return eq, s.shape[:-1], ev

    def _check_lengths(self, eq: Equations) -> None:
        """Raise :class:`GaitsynthError` naming the fix where the equations return another number
        of rows, next-state coordinates, successor coordinates or residuals than the model declares."""
        cls = type(self).__name__
        declared: tuple[tuple[str, int, int, str], ...] = (("rows", len(self.rows), len(eq.rows),
                                                             f"one gs.models.Row per row expression in {cls}.rows, "
                     "in the same order (gs.step_model generates the rows from named expressions)"),
                    ("next_state", len(self.state_names), len(eq.next_state), f"one per state coordinate {self.state_names}"),
                    ("residuals", len(self.event_names), len(eq.residuals), f"one per event {self.event_names}"))
        if eq.successor is not None and len(eq.successor) % len(self.state_names):   # a noisy model: one per scenario
            declared += (("successor", len(self.state_names), len(eq.successor),
                          f"one per state coordinate {self.state_names}"),)
        for what, want, got, fix in declared:
            if want != got:
                raise ParameterError(f"{cls}._equations returned {got} expression(s) for {what} but the model declares "
                                     f"{want}: return {fix}",
                                     parameter='model')

    def outcomes(self, state: Any, control: Any, *, tol: float = 0.0, interior: int = 0
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Whether each step succeeds, and the successors a region's membership test applies to
        (axis -2: the outcomes; a plain model has one, a noisy one one per noise scenario, see
        :class:`~gaitsynth.models.noise.NoisyModel`; ``interior`` only matters there)."""
        res = self.step(state, control, tol=tol, timing=False)
        return res.ok, res.next_state[..., None, :]

    def poincare_map(self, state: Any, control: Any) -> np.ndarray:
        """The bare map (e.g. 3.14, 4.11) without any constraint check: the next state wherever
        the formula is defined.  For analysis of the map itself; use :meth:`step` for walking."""
        eq, lead, _ = self._evaluate(state, control, timing=False)
        return np.stack([np.broadcast_to(c, lead) for c in eq.next_state], axis=-1)

    def constraint_values(self, state: Any, control: Any) -> np.ndarray:
        """The constraint rows ``g`` (last axis in the order of :attr:`rows`); ``g <= 0`` is feasible."""
        eq, lead, _ = self._evaluate(state, control, timing=False)
        return np.stack([np.broadcast_to(r, lead) for r in eq.rows], axis=-1)

    def step(self, state: Any, control: Any, *, tol: float = 0.0, timing: bool = True) -> StepResult:
        """Evaluate steps, vectorised over the leading axes of ``state`` and ``control``.

        A row counts as violated when ``g > tol`` or ``g`` is NaN; the reported failure is the
        first violated row in the order of :attr:`rows` (a row left undefined because the step's
        events cannot be found reports :attr:`event_failure`).  ``timing=False`` skips the step time and
        duration (NaN in the result) where no constraint needs them.
        """
        eq, lead, ev = self._evaluate(state, control, timing)
        work.add("simulations", math.prod(lead))
        # the first violated row (g > tol or NaN) names the failure
        g = np.stack([_full(r, lead) for r in eq.rows])
        violated = ~(g <= tol)
        first = violated.argmax(axis=0)
        failure = np.where(violated.any(axis=0), self._row_reasons[first], 0).astype(np.int16)
        if ev.shape[-1]:         # a row left undefined (NaN) for want of the event says so, as does a
            no_event = np.isnan(ev).any(axis=-1)           # feasible-looking step without its event
            event_code = np.int16(self.event_failure)
            undefined = np.isnan(np.take_along_axis(g, first[None], axis=0)[0]) & no_event
            failure[undefined] = event_code
            failure[(failure == 0) & no_event] = event_code
        failed = failure != 0
        nxt = np.stack([_full(c, lead) for c in eq.next_state], axis=-1)
        nxt = np.where(failed[..., None], np.nan, nxt)
        t_st = np.full(lead, np.nan) if eq.step_time is None else \
            np.array(np.broadcast_to(np.asarray(eq.step_time, dtype=float), lead))
        dur = np.full(lead, np.nan) if eq.duration is None else \
            np.array(np.broadcast_to(np.asarray(eq.duration, dtype=float), lead))
        dur[failed] = np.nan
        return StepResult(nxt, failure, t_st, dur, self.Failure, ev if ev.shape[-1] else None)

    @functools.cached_property
    def _row_reasons(self) -> np.ndarray:
        """The failure code of each constraint row (order of :attr:`rows`)."""
        return np.array([int(r.reason) for r in self.rows], np.int16)

    @functools.cached_property
    def symbolic(self) -> ca.Function:
        """CasADi function ``(state, control[, events]) -> (next_state, g, step_time, duration
        [, residuals])`` (events and residuals only for models with events)."""
        ns, nc, ne = len(self.state_names), len(self.control_names), len(self.event_names)
        w = ca.SX.sym("w", ns + nc + ne)
        eq = self.symbolic_parts(w)
        inputs, names = [w[:ns], w[ns:ns + nc]], ["state", "control"]
        nan = ca.SX(math.nan)      # a model without timing (step_time / duration None): NaN outputs
        outputs = [ca.vertcat(*eq.next_state), ca.vertcat(*eq.rows),
                   nan if eq.step_time is None else eq.step_time, nan if eq.duration is None else eq.duration]
        out_names = ["next_state", "g", "step_time", "duration"]
        if ne:
            inputs, names = inputs + [w[ns + nc:]], names + ["events"]
            outputs, out_names = outputs + [ca.vertcat(*eq.residuals)], out_names + ["residuals"]
        return ca.Function(f"{self.name.replace('-', '_')}_step", inputs, outputs, names, out_names)


def _full(a: Any, lead: tuple[int, ...]) -> np.ndarray:
    """``a`` as a float array of shape ``lead`` (broadcast only where it is not one already)."""
    a = np.asarray(a, dtype=float)
    return a if a.shape == lead else np.broadcast_to(a, lead)


class SquaredVelocityEncoding:
    """Mixin for models whose state is one velocity v >= 0: the NLPs constrain v1² (smooth)
    instead of v1 = sqrt(v1²), whose slope is infinite at v1 = 0."""

    def encode_state(self, state: Any) -> np.ndarray:
        v = np.asarray(state, dtype=float)
        return np.sign(v) * v * v


def carlson_rf(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Carlson's symmetric elliptic integral R_F (scipy), exposed for the step-time formulas."""
    return special.elliprf(x, y, z)
