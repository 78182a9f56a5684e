"""Parametric boundary NLPs in CasADi/IPOPT.

Every boundary of a region is an instance of one problem shape: over ``w = (state, control,
events)`` (events: a model's hidden step quantities, see :class:`gaitsynth.models.StepModel`)

    extremise  c·w   subject to   lbx <= w <= ubx,   g(w) <= 0   (the model's rows),
                                  residuals(w) = 0   (the events' defining equations),
                                  enc(lo) <= successor_k(w) <= enc(hi)   (every outcome k)

where ``enc`` is the model's monotone state encoding.  A plain model's step has one outcome; a
model under control noise (:class:`gaitsynth.models.noise.NoisyModel`) one per noise scenario.  Fixing the state through ``lbx = ubx``
gives the control band of an extended region at one state sample; leaving it free and putting the
state in ``c`` gives the end points of a projection.  The solver is built once per model and
batch size (samples are independent, so a batch is one separable NLP: ``Function.map``) and reused
with new bounds and parameters; every solution is replayed through the numeric model before it is
accepted, and each solve's status is recorded.

Rows that only bound one variable (``a w_j + b <= 0`` with a constant ``a``: the IP's
``-x <= 0`` or ``p - p_max <= 0``) are left out of a solve whose decision bounds already imply
them: the same feasible set with fewer constraint rows (IPOPT keeps variable bounds without
slack variables; the unconstrained IP keeps 5 of its 10 rows, and its region set solves about
a quarter faster).  Rows that, at a fixed state, bound one control alone and monotonically
(:attr:`~gaitsynth.models.StepModel.fixed_state_rows`: the IP's step-time limit 3.31b, a
quadrature symbolically) are likewise replaced by that control's bound, found on the exact
numeric row, wherever the state is fixed (every band sample).  The replay still checks every row.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import functools
import signal
import sys
import time
from collections.abc import Iterator, Mapping
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from .. import work
from ..errors import ParameterError
from ..models import StepModel
from .status import SolverStatus

QP_MAX_ITER = 200
"""Iteration cap of the single-point SQP's QP solver (qrqp; its default, 1000, let cycling QPs
take ~2 ms each, a quarter of the discovery solves on the IP).  A cap of 50 lost a branch of the
IP's V̄_2^p; at 200 the bands are bit-identical to the uncapped ones on the IP and LIP sets."""

__all__ = ["NLPSettings", "SolverLog", "BoundaryNLP", "verify_points", "verify_region", "sigint_handler"]



@dataclasses.dataclass(frozen=True, kw_only=True)
class NLPSettings:
    """IPOPT tolerance, batch size, iteration cap, the replay tolerance of accepted points, and
    the solver of single-point solves (``"sqp"``: CasADi's active-set SQP first, which keeps to
    the basin of its start in thin wedges; ``"ipopt"``: IPOPT only, cheaper for models with many
    constraint rows), and how band ends at fixed states are found (``bands``: ``"sweep"``, the
    sweep of ``regions.sweep`` where the model has an interval control, NLPs elsewhere and where
    the sweep finds nothing; ``"nlp"``: NLPs only)."""

    tol: float = 1e-10
    batch: int = 64
    max_iter: int = 300
    verify_tol: float = 1e-7
    single: str = "sqp"
    bands: str = "sweep"

    def __post_init__(self) -> None:
        if not (self.tol > 0 and self.verify_tol > 0):
            raise ParameterError("tol and verify_tol must be > 0", parameter='tol', allowed='> 0')
        if self.batch < 1 or self.max_iter < 1:
            raise ParameterError("batch and max_iter must be >= 1", parameter='batch', allowed='>= 1')
        if self.single not in ("sqp", "ipopt"):
            raise ParameterError(f"single must be 'sqp' or 'ipopt', got {self.single!r}", parameter='single', allowed="'sqp' or 'ipopt'")
        if self.bands not in ("sweep", "nlp"):
            raise ParameterError(f"bands must be 'sweep' or 'nlp', got {self.bands!r}", parameter='bands', allowed="'sweep' or 'nlp'")


@dataclasses.dataclass
class SolverLog:
    """Running account of the NLP work: solves, failures (kept, with where they happened)."""

    nlp_solves: int = 0
    failures: int = 0
    infeasible: int = 0
    seconds: float = 0.0
    statuses: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    failed_points: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    hull_fallbacks: int = 0
    """Projection hulls whose NLP failed and that were taken from the state samples instead
    (exact to the sample spacing, not to the solver tolerance)."""
    swept: int = 0
    """Band ends computed by the sweep of ``regions.sweep`` (models with an interval control)."""
    sweep_fallbacks: int = 0
    """Of those, the ends the sweep did not find or whose witness did not replay, solved by NLP."""
    second_start_failures: int = 0
    """Hull NLPs started a second time, from the outermost swept band, that failed: the first
    start's answer stands, so they are counted here and not in ``failures``."""

    def record(self, status: SolverStatus, count: int = 1) -> None:
        self.statuses[status.value] += count

    @contextlib.contextmanager
    def second_start(self) -> Iterator[None]:
        """Solves inside this block are a second start of a problem whose first answer stands:
        their failures and infeasible ends move to :attr:`second_start_failures` (the solves and
        their seconds are still counted)."""
        failures, infeasible, points = self.failures, self.infeasible, len(self.failed_points)
        try:
            yield
        finally:
            self.second_start_failures += self.failures - failures + self.infeasible - infeasible
            self.failures, self.infeasible = failures, infeasible
            del self.failed_points[points:]

    COUNTS = ("nlp_solves", "failures", "infeasible", "hull_fallbacks", "swept", "sweep_fallbacks",
              "second_start_failures")
    """The integer counters (summed by :meth:`__add__`)."""

    def __add__(self, other: SolverLog) -> SolverLog:
        """The account of both: counters, seconds and statuses summed, failed points in order.

        Examples
        --------
        >>> a, b = SolverLog(nlp_solves=3, failures=1), SolverLog(nlp_solves=2, seconds=0.5)
        >>> (a + b).nlp_solves, (a + b).failures, (a + b).seconds
        (5, 1, 0.5)
        """
        if not isinstance(other, SolverLog):
            return NotImplemented
        return SolverLog(**{k: getattr(self, k) + getattr(other, k) for k in self.COUNTS},
                         seconds=self.seconds + other.seconds, statuses=self.statuses + other.statuses,
                         failed_points=[*self.failed_points, *other.failed_points])

    @classmethod
    def from_summary(cls, summary: Mapping[str, Any]) -> SolverLog:
        """The log a :meth:`summary` (a region sequence's ``log``) was made from; keys it does not
        have count 0, keys that are no solver counts (a probe's verdict) are left out."""
        return cls(**{k: int(summary.get(k, 0)) for k in cls.COUNTS}, seconds=float(summary.get("seconds", 0.0)),
                   statuses=collections.Counter(summary.get("statuses", {})),
                   failed_points=list(summary.get("failed_points", [])))

    def summary(self) -> dict[str, Any]:
        return {"nlp_solves": self.nlp_solves, "failures": self.failures,
                "infeasible": self.infeasible, "seconds": round(self.seconds, 4),
                "statuses": dict(self.statuses), "failed_points": self.failed_points[:50],
                "hull_fallbacks": self.hull_fallbacks, "swept": self.swept,
                "sweep_fallbacks": self.sweep_fallbacks, "second_start_failures": self.second_start_failures}


def verify_points(model: StepModel, w: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  tol: float) -> np.ndarray:
    """Replay decision vectors ``w`` (rows: state, control) through the numeric model: True where
    the step succeeds within ``tol`` and its successor (every outcome, for a model under noise)
    lies in ``[lo, hi]`` within ``tol`` in the model's state encoding (the quantity the NLP
    constrains)."""
    ns, nc = len(model.state_names), len(model.control_names)
    w = np.atleast_2d(w)
    ok, succ = model.outcomes(w[:, :ns], w[:, ns:ns + nc], tol=tol)
    enc = model.encode_state
    nxt = enc(succ)                                    # (points, outcomes, state)
    inside = np.all((nxt >= enc(np.atleast_2d(lo))[:, None, :] - tol)
                    & (nxt <= enc(np.atleast_2d(hi))[:, None, :] + tol), axis=(1, 2))
    return ok & inside


class _Interrupt:
    """Ctrl-C that survives CasADi: a KeyboardInterrupt raised inside a solver callback is caught
    and dropped by CasADi's IPOPT interface, so the handler also records the request, and every
    solver call re-raises it afterwards."""

    requested = False


def sigint_handler(signum: int, frame: Any) -> None:
    """SIGINT handler for programs that drive the engines (installed by the gaitsynth CLI)."""
    _Interrupt.requested = True
    raise KeyboardInterrupt


def interrupt_unraisable_hook(unraisable: Any) -> None:
    """``sys.unraisablehook`` of the gaitsynth CLI: a Ctrl-C whose KeyboardInterrupt was raised
    inside a weakref callback or a finaliser (where Python cannot raise it and prints "Exception
    ignored in ...") is delivered again to the main thread, silently; anything else goes to the
    hook that was there before (:data:`sys.__unraisablehook__` where none was)."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        import threading
        main = threading.main_thread().ident
        if main is not None:   # a real SIGINT again, from a thread, once this hook has returned (it wakes a wait)
            timer = threading.Timer(0.01, signal.pthread_kill, (main, signal.SIGINT))
            timer.daemon = True
            timer.start()
        return
    _PREVIOUS_UNRAISABLE[-1](unraisable)


_PREVIOUS_UNRAISABLE: list[Any] = [sys.__unraisablehook__]


def install_interrupt_hooks() -> None:
    """Install :func:`sigint_handler` (unless SIGINT is ignored or handled by someone else) and
    :func:`interrupt_unraisable_hook` (once; the hook that was there is kept for other errors)."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, sigint_handler)
    if sys.unraisablehook is not interrupt_unraisable_hook:
        _PREVIOUS_UNRAISABLE[-1] = sys.unraisablehook
        sys.unraisablehook = interrupt_unraisable_hook


def _check_interrupt() -> None:
    if _Interrupt.requested:
        _Interrupt.requested = False
        raise KeyboardInterrupt


def _restore_sigint(previous: Any) -> None:
    """IPOPT installs its own Ctrl-C handler and leaves it behind; put Python's back so that an
    interrupt between solves raises KeyboardInterrupt (a no-op outside the main thread)."""
    if previous is None or signal.getsignal(signal.SIGINT) is previous:
        return
    try:
        signal.signal(signal.SIGINT, previous)
    except ValueError:
        pass


@dataclasses.dataclass
class _Problem:
    """The CasADi functions of one model's boundary problem: the point function and the solvers
    built from it (by batch size), shared by every :class:`BoundaryNLP` of the same model and
    settings in a process (building an IPOPT solver costs up to a second).

    ``functions[lean, fixed]`` is the point function and its number of rows: with every row, or
    ``lean``: without the rows that bound one variable alone (those rows are
    ``w[bound_var] <= bound_val`` where ``bound_upper``, else ``>=``), ``fixed``: without the
    model's :attr:`~gaitsynth.models.StepModel.fixed_state_rows` (solves at fixed states impose
    them as control bounds; only for models that have such rows).  Solvers and SQP are kept per
    (size, explore, lean, fixed) and per (lean, fixed)."""

    dim: int
    n_residuals: int
    n_outcomes: int
    functions: dict[tuple[bool, bool], tuple[ca.Function, int]]
    bound_var: np.ndarray
    bound_val: np.ndarray
    bound_upper: np.ndarray
    solvers: dict[tuple[int, bool, bool, bool], ca.Function] = dataclasses.field(default_factory=dict)
    sqp: dict[tuple[bool, bool], ca.Function] = dataclasses.field(default_factory=dict)
    fixed_cache: dict[float, tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=dict)
    """The fixed-state control bounds per state value (computed once per state and process)."""

    @property
    def n_rows(self) -> int:
        return self.functions[False, False][1]

    @property
    def n_lean_rows(self) -> int:
        return self.functions[True, False][1]

    @property
    def has_fixed(self) -> bool:
        """Whether the model has fixed-state rows (and the ``fixed`` functions exist)."""
        return (False, True) in self.functions


def _single_bound(w: ca.SX, row: ca.SX) -> tuple[int, float, bool] | None:
    """``(j, b, upper)`` when ``row <= 0`` says ``w_j <= b`` (upper) or ``w_j >= b``: an affine
    row in one variable; None for any other row."""
    jac = ca.jacobian(row, w)
    if ca.depends_on(jac, w):
        return None
    a = np.array(ca.evalf(jac), float).ravel()
    nonzero = np.flatnonzero(a)
    if len(nonzero) != 1:
        return None
    j = int(nonzero[0])
    offset = float(ca.evalf(ca.substitute(row, w, ca.DM.zeros(w.shape[0]))))
    return j, -offset / a[j], bool(a[j] > 0)


@functools.lru_cache(maxsize=32)
def _problem(model: StepModel, settings: NLPSettings) -> _Problem:
    ns, nc, ne = len(model.state_names), len(model.control_names), len(model.event_names)
    dim = ns + nc + ne
    w = ca.SX.sym("w", dim)
    c = ca.SX.sym("c", dim)
    eq = model.symbolic_parts(w)
    succ = eq.successor if eq.successor is not None else eq.next_state
    if len(eq.residuals) != ne:
        raise ParameterError(f"{model.name}: {ne} event(s) {model.event_names} need as many residuals, "
                             f"got {len(eq.residuals)}",
                             parameter='model')
    if len(succ) % ns:
        raise ParameterError(f"{model.name}: the successors must come in groups of {ns}, got {len(succ)}",
                             parameter='model', allowed=f'come in groups of {ns}')
    rows = [ca.SX(r) for r in eq.rows]
    bounds = [_single_bound(w, r) for r in rows]
    simple = [b for b in bounds if b is not None]
    by_fixed = {name for name, _ in model.fixed_state_rows}
    fixed_row = [name in by_fixed for name in model.row_names]

    def function(name: str, keep: list[bool]) -> tuple[ca.Function, int]:
        kept = [r for r, k in zip(rows, keep) if k]
        return ca.Function(name, [w, c], [ca.dot(c, w), ca.vertcat(*kept, *eq.residuals, *succ)]), len(kept)

    functions = {(lean, fixed): function(("lean" if lean else "point") + ("_fixed" if fixed else ""),
                                         [not ((lean and b is not None) or (fixed and f))
                                          for f, b in zip(fixed_row, bounds)])
                 for lean in (False, True) for fixed in ((False, True) if any(fixed_row) else (False,))}
    return _Problem(dim, ne, len(succ) // ns, functions,
                    np.array([b[0] for b in simple], int), np.array([b[1] for b in simple], float),
                    np.array([b[2] for b in simple], bool))


def ipopt_options(settings: NLPSettings, tol: float, iters: int, *, fixed_control: bool = False) -> dict[str, Any]:
    """The ``nlpsol`` options of the boundary NLPs: IPOPT quiet, its tolerance and iteration cap,
    and constraint-violation tolerances tight enough that accepted points replay within
    ``settings.verify_tol`` (IPOPT's defaults stop at a violation of 1e-4, and 1e-2 when
    "acceptable", which dropped whole pieces of the LIP's regions with long legs).

    ``fixed_control``: a control whose limits pin it (the IP with p_max = 0).  IPOPT's default
    removes fixed variables from the problem, and on the IP's hull NLPs it then reported local
    infeasibility for feasible problems (V_1 = ∅ instead of V_0); kept as an equality constraint,
    the problems solve."""
    extra = {"ipopt.fixed_variable_treatment": "make_constraint"} if fixed_control else {}
    return {**extra, "expand": True, "print_time": False, "error_on_fail": False,
            "show_eval_warnings": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": tol,
            "ipopt.acceptable_tol": max(tol, 1e-6), "ipopt.max_iter": iters,
            "ipopt.constr_viol_tol": 1e-2 * settings.verify_tol,
            "ipopt.acceptable_constr_viol_tol": 1e-2 * settings.verify_tol}


class BoundaryNLP:
    """The parametric boundary problem of one model (see module docstring)."""

    def __init__(self, model: StepModel, settings: NLPSettings | None = None,
                 log: SolverLog | None = None) -> None:
        self.model = model
        self.settings = settings or NLPSettings()
        self.log = log if log is not None else SolverLog()
        self._problem = _problem(model, self.settings)
        self.dim, self.n_rows = self._problem.dim, self._problem.n_rows
        self.n_residuals = self._problem.n_residuals
        self._solvers = self._problem.solvers

    def _function(self, lean: bool, fixed: bool = False) -> ca.Function:
        """The point function with every row, or ``lean``: without the rows that bound one
        variable; ``fixed``: without the fixed-state rows (imposed as control bounds)."""
        return self._problem.functions[lean, fixed][0]

    def _sqp(self, lean: bool = False, fixed: bool = False) -> ca.Function:
        """An active-set SQP (CasADi sqpmethod + qrqp) for single points: from a start near a
        vertex of thin feasible wedges it stays in that basin, where IPOPT's barrier may not."""
        if (lean, fixed) not in self._problem.sqp:
            w = ca.SX.sym("w", self.dim)
            c = ca.SX.sym("c", self.dim)
            f, g = self._function(lean, fixed)(w, c)
            quiet = {"print_header": False, "print_iter": False, "print_info": False,
                     "error_on_fail": False}
            self._problem.sqp[lean, fixed] = ca.nlpsol(
                f"boundary_{self.model.name.replace('-', '_')}_sqp{'_lean' if lean else ''}"
                f"{'_fixed' if fixed else ''}", "sqpmethod",
                {"x": w, "p": c, "f": f, "g": g},
                {"qpsol": "qrqp", "qpsol_options": {**quiet, "max_iter": QP_MAX_ITER}, "print_time": False,
                 "show_eval_warnings": False,
                 "print_iteration": False, "print_header": False, "print_status": False,
                 "error_on_fail": False, "max_iter": 60, "tol_pr": 1e-11, "tol_du": 1e-10})
        return self._problem.sqp[lean, fixed]

    def _solver(self, size: int, explore: bool = False, lean: bool = False, fixed: bool = False) -> ca.Function:
        """The IPOPT solver for ``size`` independent points; ``explore`` solvers stop early
        (loose tolerance, few iterations): they only look for basins that are polished later;
        ``lean`` ones leave out the rows that bound one variable alone, ``fixed`` ones the
        fixed-state rows."""
        key = (size, explore, lean, fixed)
        if key not in self._solvers:
            W = ca.MX.sym("W", self.dim, size)
            C = ca.MX.sym("c", self.dim)
            obj, g = self._function(lean, fixed).map(size)(W, ca.repmat(C, 1, size))
            s = self.settings
            tol, iters = (1e-5, 40) if explore else (s.tol, s.max_iter)
            self._solvers[key] = ca.nlpsol(
                f"boundary_{self.model.name.replace('-', '_')}_{size}{'_explore' if explore else ''}"
                f"{'_lean' if lean else ''}{'_fixed' if fixed else ''}", "ipopt",
                {"x": ca.vec(W), "p": C, "f": ca.sum2(obj), "g": ca.vec(g)},
                ipopt_options(s, tol, iters, fixed_control=bool(np.any(
                    np.asarray(self.model.control_box.lo) == np.asarray(self.model.control_box.hi)))))
        return self._solvers[key]

    def _implied(self, lbx: np.ndarray, ubx: np.ndarray) -> bool:
        """Whether the decision bounds (rows: points) imply every row that bounds one variable."""
        p = self._problem
        if len(p.bound_var) == 0:
            return False
        up = p.bound_upper
        return bool(np.all(ubx[:, p.bound_var[up]] <= p.bound_val[up])
                    and np.all(lbx[:, p.bound_var[~up]] >= p.bound_val[~up]))

    def _fixed_state(self, lbx: np.ndarray, ubx: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """For solves at fixed states (``lbx = ubx`` on the state) of a model with fixed-state rows:
        the decision bounds with those rows' control bounds imposed (rows: points), or None where
        the fixed-state NLP does not apply (a free state, no such rows, or a point where a row
        holds nowhere in the control range: that NLP keeps the row and reports it)."""
        p = self._problem
        ns = len(self.model.state_names)
        if not p.has_fixed or ns != 1 or not np.array_equal(lbx[:, :ns], ubx[:, :ns]):
            return None
        states = lbx[:, 0]
        new = [v for v in dict.fromkeys(states.tolist()) if v not in p.fixed_cache]
        if new:
            lo, hi = self.model.fixed_state_bounds(np.array(new)[:, None])
            p.fixed_cache.update((v, (lo[k], hi[k])) for k, v in enumerate(new))
        clo = np.array([p.fixed_cache[v][0] for v in states.tolist()])
        chi = np.array([p.fixed_cache[v][1] for v in states.tolist()])
        nc = clo.shape[1]
        lo, hi = lbx.copy(), ubx.copy()
        lo[:, ns:ns + nc] = np.maximum(lo[:, ns:ns + nc], clo)
        hi[:, ns:ns + nc] = np.minimum(hi[:, ns:ns + nc], chi)
        if np.any(lo > hi):
            return None
        return lo, hi

    def _bounds(self, lo: np.ndarray, hi: np.ndarray, size: int, lean: bool = False,
                fixed: bool = False) -> tuple[np.ndarray, np.ndarray]:
        enc = self.model.encode_state
        eq = np.zeros((size, self.n_residuals))
        k = self._problem.n_outcomes     # every outcome of the step lands in [lo, hi]
        rows = self._problem.functions[lean, fixed][1]
        lbg = np.c_[np.full((size, rows), -np.inf), eq, np.tile(enc(lo), (1, k))]
        ubg = np.c_[np.zeros((size, rows)), eq, np.tile(enc(hi), (1, k))]
        return lbg.ravel(), ubg.ravel()

    def _run(self, size: int, c: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lo: np.ndarray,
             hi: np.ndarray, x0: np.ndarray, explore: bool = False, sqp: bool = False
             ) -> tuple[np.ndarray, SolverStatus]:
        tightened = self._fixed_state(lbx, ubx)
        fixed = tightened is not None
        if tightened is not None:
            lbx, ubx = tightened
        lean = self._implied(lbx, ubx)
        solver = self._sqp(lean, fixed) if sqp else self._solver(size, explore, lean, fixed)
        lbg, ubg = self._bounds(lo, hi, size, lean, fixed)
        t0 = time.perf_counter()
        previous = signal.getsignal(signal.SIGINT)
        try:
            r = solver(x0=np.clip(x0, lbx, np.where(np.isfinite(ubx), ubx, np.inf)).ravel(), p=c,
                       lbx=lbx.ravel(), ubx=ubx.ravel(), lbg=lbg, ubg=ubg)
        except RuntimeError as exc:   # CasADi wraps a Ctrl-C during a call in a RuntimeError
            if "KeyboardInterrupt" in str(exc):
                raise KeyboardInterrupt from None
            raise
        finally:
            _restore_sigint(previous)
        _check_interrupt()
        self.log.seconds += time.perf_counter() - t0
        self.log.nlp_solves += size
        work.add("nlp_solves", size)
        st = solver.stats()
        status = SolverStatus.SOLVED if (sqp and st["success"]) else SolverStatus.from_solver(st["return_status"])
        if status is SolverStatus.INTERRUPTED or st.get("unified_return_status") == "SOLVER_RET_USER_INTERRUPT":
            raise KeyboardInterrupt  # IPOPT catches Ctrl-C itself and stops "by user request"
        w = np.array(r["x"]).reshape(size, self.dim)
        return np.clip(w, lbx, ubx), status  # IPOPT may relax bounds by ~1e-8

    def solve(self, c: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lo: ArrayLike,
              hi: ArrayLike, x0: np.ndarray, *, seeds: np.ndarray | None = None,
              purpose: str = "", retry: bool = True, batch: bool = True
              ) -> tuple[np.ndarray, np.ndarray]:
        """Solve a batch of independent problems (rows of ``lbx``, ``ubx``, ``lo``, ``hi``, ``x0``)
        sharing the objective ``c``.  Returns the solutions and a mask of the accepted ones;
        rejected rows are NaN.  A failed chunk is split in halves and solved again, down to single
        points, which are retried from ``seeds`` (candidate starting points, shape (S, dim));
        what still fails is logged.

        With ``retry=False`` (exploration) a loosely converged solver is used and a failed chunk is
        not retried: points that replay as feasible are returned as accepted but may not be
        optimal, so callers polish them.
        With ``batch=False`` every point is solved alone, by SQP (IPOPT if SQP fails): in a batch
        IPOPT takes one step length for all points, so a multi-start needs independent solves to
        reach distinct optima."""
        lbx, ubx, x0 = (np.atleast_2d(np.asarray(a, float)) for a in (lbx, ubx, x0))
        lo, hi = np.atleast_2d(lo), np.atleast_2d(hi)
        n = lbx.shape[0]
        B = self.settings.batch if batch else 1
        out = np.full((n, self.dim), np.nan)
        ok = np.zeros(n, bool)
        args = (c, lbx, ubx, lo, hi, x0, seeds, out, ok, purpose)
        for start in range(0, n, B):
            self._chunk(np.arange(start, min(start + B, n)), args, retry=retry, batch=batch,
                        explore=not retry and batch and n > 1)
        return out, ok

    def _chunk(self, idx: np.ndarray, args: tuple[Any, ...], *, retry: bool, batch: bool,
               explore: bool) -> None:
        """Solve the rows ``idx`` as one NLP (padded to a power of two up to the batch size, so
        that few solver sizes are built and a short chunk costs little); a failed chunk is split
        in halves and solved again, down to single points, which are retried from the seeds."""
        c, lbx, ubx, lo, hi, x0, seeds, out, ok, purpose = args
        size = 1 if len(idx) == 1 else min(self.settings.batch, 1 << (len(idx) - 1).bit_length())
        pad = np.r_[idx, np.full(size - len(idx), idx[-1])]
        w, status = self._run(size, c, lbx[pad], ubx[pad], lo[pad], hi[pad], x0[pad], explore=explore,
                              sqp=size == 1 and not batch and self.settings.single == "sqp")
        if size == 1 and not batch and not status.ok:   # SQP failed: try IPOPT
            w, status = self._run(1, c, lbx[pad], ubx[pad], lo[pad], hi[pad], x0[pad], explore=not retry)
        self.log.record(status, len(idx))
        good = verify_points(self.model, w[: len(idx)], lo[idx], hi[idx], self.settings.verify_tol)
        if status.ok and good.all():
            out[idx], ok[idx] = w[: len(idx)], True
        elif not retry:
            out[idx[good]], ok[idx[good]] = w[: len(idx)][good], True
        elif len(idx) > 1:   # isolate the hard or infeasible points: halves, then single points
            half = len(idx) // 2
            for part in (idx[:half], idx[half:]):
                self._chunk(part, args, retry=retry, batch=batch, explore=explore)
        else:                # a single point failed from x0 (IPOPT at full tolerance): the seeds
            self._retry(int(idx[0]), c, lbx, ubx, lo, hi, x0, seeds, out, ok, purpose, tried_x0=status)

    def _retry(self, k: int, c: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lo: np.ndarray,
               hi: np.ndarray, x0: np.ndarray, seeds: np.ndarray | None, out: np.ndarray,
               ok: np.ndarray, purpose: str, *, tried_x0: SolverStatus | None = None) -> None:
        """Point ``k`` alone from x0 (unless ``tried_x0``, the status it got from there), then
        from each seed; logged as infeasible or failed when nothing is accepted."""
        starts = ([] if tried_x0 is not None else [x0[k]]) + ([] if seeds is None else list(seeds))
        last = SolverStatus.NOT_RUN if tried_x0 is None else tried_x0
        for s0 in starts:
            w, last = self._run(1, c, lbx[k:k + 1], ubx[k:k + 1], lo[k:k + 1], hi[k:k + 1],
                                np.asarray(s0, float)[None, :])
            self.log.record(last)
            if last.ok and verify_points(self.model, w, lo[k:k + 1], hi[k:k + 1],
                                             self.settings.verify_tol)[0]:
                out[k], ok[k] = w[0], True
                return
        if last is SolverStatus.INFEASIBLE:
            self.log.infeasible += 1
        else:
            self.log.failures += 1
        self.log.failed_points.append({"purpose": purpose, "status": last.value,
                                       "lbx": lbx[k].tolist(), "ubx": ubx[k].tolist(),
                                       "target": [lo[k].tolist(), hi[k].tolist()]})


def verify_region(model: StepModel, region: Any, target: Any, *, tol: float = 1e-7) -> np.ndarray:
    """Replay every band-end witness of an extended region (``regions.sets.ExtendedRegion``)
    whose successors should lie in ``target`` (an ``IntervalSet``).  Returns a boolean array
    of shape (N, K, 2): True where the witness exists, its step succeeds within ``tol``, its state
    and control match the band end, and its successor lies in the target (within ``tol``)."""
    if region.witnesses is None:
        raise ParameterError("the region carries no witnesses", parameter='region')
    w = region.witnesses.reshape(-1, region.witnesses.shape[-1])
    ok = np.zeros(len(w), bool)
    have = ~np.isnan(w).any(axis=1)
    if have.any():
        for a, b in target.intervals:
            ok[have] |= verify_points(model, w[have], np.array([[a]]), np.array([[b]]), tol)
    ok = ok.reshape(region.witnesses.shape[:-1])
    j = 1 + model.control_names.index(region.control)
    ends = region.bands
    match = np.isclose(region.witnesses[..., j], ends, atol=1e-9) & \
        np.isclose(region.witnesses[..., 0], region.v0[:, None, None], atol=1e-12)
    return ok & match
