"""Checks of a step model on random samples, each failure naming what to fix:
:func:`check_model` (run by :func:`~gaitsynth.models.builder.step_model` models when they are
built, and by hand on any :class:`~gaitsynth.models.base.StepModel`), and
:func:`require_step_model`, the engines' entry check (a saved :class:`~gaitsynth.results.ModelSpec`
refused with how to pass the class; the successor's encoding checked once per model)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..errors import ParameterError, check_int
from .base import Model, StepModel

__all__ = ["ModelCheck", "check_model", "require_step_model"]

TOL = 1e-8
"""Relative agreement asked of the numeric and symbolic forms and of the successor's encoding."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class ModelCheck:
    """What :func:`check_model` checked: the samples drawn, the successful steps among them, the
    rows, and the largest relative differences found (encoding vs successor, numeric vs symbolic)."""

    samples: int
    successful: int
    rows: int
    encoding_error: float
    symbolic_error: float
    symbolic_samples: int
    bounds_checked: int


def _samples(box: Any, n: int, rng: np.random.Generator) -> np.ndarray:
    lo = np.asarray(box.lo, float)
    hi = np.asarray(box.hi, float)
    lo_f = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi - 2.0, -1.0))
    hi_f = np.where(np.isfinite(hi), hi, lo_f + 2.0)
    return lo_f + (hi_f - lo_f) * rng.random((n, len(lo)))


def _where(model: StepModel, s: np.ndarray, u: np.ndarray, k: int) -> str:
    state = ", ".join(f"{n} = {v:.6g}" for n, v in zip(model.state_names, s[k]))
    control = ", ".join(f"{n} = {v:.6g}" for n, v in zip(model.control_names, u[k]))
    return f"at {state}" + (f", {control}" if control else "")


def _refuse(model: Any) -> None:
    from ..results import ModelSpec
    if isinstance(model, ModelSpec):
        raise ParameterError(model.refusal(), parameter='model')
    if not isinstance(model, StepModel):
        hint = " (for the 3D IP use gaitsynth.plane_regions)" if isinstance(model, Model) else \
            " (write one with gs.step_model, docs/models.md)"
        raise ParameterError(f"model must be a StepModel with a one-dimensional state, got {type(model).__name__}{hint}",
                             parameter='model', allowed='a StepModel with a one-dimensional state')


def check_encoding(model: StepModel, s: np.ndarray, u: np.ndarray) -> tuple[float, int]:
    """The largest relative difference of ``encode_state(next_state)`` from the equations'
    successor over the successful steps of (s, u), and their number; raises where it exceeds
    :data:`TOL`."""
    res = model.step(s, u)
    eq, lead, _ = model._evaluate(s, u, timing=False)
    ok = res.ok
    if eq.successor is None or not ok.any():
        return 0.0, int(ok.sum())
    succ = np.stack([np.broadcast_to(np.asarray(c, float), lead) for c in eq.successor], axis=-1)
    enc = model.encode_state(res.next_state)
    scale = 1.0 + np.abs(succ)
    err = np.where(ok[..., None] & np.isfinite(succ), np.abs(enc - succ) / scale, 0.0)
    err = np.where(np.isnan(err), np.inf, err)
    worst = float(err.max())
    if worst > TOL:
        k = int(np.unravel_index(np.argmax(err), err.shape)[0])
        raise ParameterError(
            f"{type(model).__name__}: encode_state(next_state) = {enc[k].tolist()} differs from the successor "
            f"{succ[k].tolist()} the equations return ({_where(model, s, u, k)}, next state {res.next_state[k].tolist()}): "
            "the NLPs would test set membership on the wrong quantity and miss states. Make encode_state map a state "
            "to the successor's encoding (v -> v² for successor=[v1²]: subclass gs.models.base.SquaredVelocityEncoding, "
            "or with gs.step_model declare encode='square'), or return no successor",
                             parameter='model')
    return worst, int(ok.sum())


def check_model(model: Any, *, samples: int = 256, seed: int = 0) -> ModelCheck:
    """Check a step model on random samples of its boxes; raise naming what to fix.

    Checked: the equations return as many rows as the model declares (and as many next-state,
    successor and residual coordinates), the row names are distinct, ``encode_state(next_state)``
    equals the successor the equations return, the numeric and symbolic (CasADi) forms agree,
    and every finite bound of the state and control boxes is a row (a step from just outside the
    box fails), so that the numeric step, the grid engine and the NLPs see the same V_0 and U.

    Parameters
    ----------
    model : StepModel
        The model (hand-written or from :func:`gaitsynth.step_model`).
    samples : int
        Random (state, control) samples, >= 8.
    seed : int
        Seed of the samples.

    Returns
    -------
    ModelCheck
        What was checked and the largest differences found.

    Raises
    ------
    ParameterError
        The first check that fails, with the fix.
    """
    _refuse(model)
    samples = check_int("samples", samples, 8)
    name = type(model).__name__
    names = model.row_names
    dup = sorted({r for r in names if names.count(r) > 1})
    if dup:
        raise ParameterError(f"{name}.rows repeats the row name(s) {', '.join(dup)}: give each row its own name", parameter='rows')
    rng = np.random.default_rng(seed)
    s, u = _samples(model.state_box, samples, rng), _samples(model.control_box, samples, rng)
    g = model.constraint_values(s, u)           # row counts checked here (StepModel._check_lengths)
    enc_err, n_ok = check_encoding(model, s, u)
    sym_err, n_sym = _check_symbolic(model, s, u, g)
    n_bounds = _check_bounds_are_rows(model, rng, samples)
    return ModelCheck(samples=samples, successful=n_ok, rows=len(names), encoding_error=enc_err,
                      symbolic_error=sym_err, symbolic_samples=n_sym, bounds_checked=n_bounds)


def _check_symbolic(model: StepModel, s: np.ndarray, u: np.ndarray, g: np.ndarray) -> tuple[float, int]:
    res = model.step(s, u)
    ev = res.events
    f = model.symbolic
    worst, count = 0.0, 0
    names = model.row_names
    for k in range(min(len(s), 32)):
        args = [s[k], u[k]]
        if model.event_names:
            assert ev is not None
            if not np.all(np.isfinite(ev[k])):
                continue
            args.append(ev[k])
        out = f(*args)
        nxt, gs_ = (np.asarray(o, float).ravel() for o in out[:2])
        both = np.isfinite(g[k]) & np.isfinite(gs_)
        d = np.abs(gs_ - g[k]) / (1 + np.abs(g[k]))
        bad = both & (d > TOL) | (np.isfinite(g[k]) != np.isfinite(gs_)) & (np.abs(np.nan_to_num(g[k], nan=1.0)) < 1e6)
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            raise ParameterError(
                f"{type(model).__name__}: row {names[r]!r} is {g[k][r]:.10g} numerically but {gs_[r]:.10g} in CasADi "
                f"({_where(model, s, u, k)}): write the equations with ops.* and arithmetic only (no if on values, "
                "np.where, min/max or math.*: use ops.fmax/ops.fmin and rows)",
                                 parameter='model')
        worst = max(worst, float(np.max(np.where(both, d, 0.0), initial=0.0)))
        if res.ok[k]:
            dn = np.abs(nxt - res.next_state[k]) / (1 + np.abs(res.next_state[k]))
            if not np.all(dn <= TOL):
                raise ParameterError(
                    f"{type(model).__name__}: the next state is {res.next_state[k].tolist()} numerically but "
                    f"{nxt.tolist()} in CasADi ({_where(model, s, u, k)}): write the equations with ops.* and "
                    "arithmetic only (no if on values, np.where, min/max or math.*)",
                                     parameter='model')
            worst = max(worst, float(dn.max(initial=0.0)))
        count += 1
    return worst, count


def _check_bounds_are_rows(model: StepModel, rng: np.random.Generator, samples: int) -> int:
    """Every finite bound of the state and control boxes is enforced by a row."""
    sbox, cbox = model.state_box, model.control_box
    checked = 0
    n = max(8, samples // 8)
    for which, box in (("state", sbox), ("control", cbox)):
        for j, cname in enumerate(box.names):
            for side, b in (("lo", box.lo[j]), ("hi", box.hi[j])):
                if not math.isfinite(b):
                    continue
                s, u = _samples(sbox, n, rng), _samples(cbox, n, rng)
                x = s if which == "state" else u
                x[:, j] = b - 1e-6 * (1 + abs(b)) if side == "lo" else b + 1e-6 * (1 + abs(b))
                g = model.constraint_values(s, u)
                passes = np.all(g <= 0, axis=-1)
                checked += 1
                if passes.any():
                    k = int(np.flatnonzero(passes)[0])
                    rel = ">=" if side == "lo" else "<="
                    expr = f"{b:g} - {cname}" if side == "lo" else f"{cname} - {b:g}"
                    raise ParameterError(
                        f"{type(model).__name__}: the {which} box bound {cname} {rel} {b:g} is no row: the step "
                        f"{_where(model, s, u, k)} just outside it meets every row, so the numeric step and the grid "
                        f"engine accept what the NLPs exclude. Add the row g = {expr} (gs.step_model generates "
                        "the box rows)",
                                         parameter='model')
    return checked


_ENTRY: dict[Any, bool] = {}


def require_step_model(model: Any) -> StepModel:
    """The engines' entry check: ``model`` is a :class:`StepModel` (a saved ``ModelSpec`` is
    refused with how to pass its class) whose successor encoding matches ``encode_state``
    (checked on 64 random samples, once per model)."""
    _refuse(model)
    try:
        key = (type(model), model.params)
        done = key in _ENTRY
    except TypeError:
        key, done = None, False
    if not done:
        rng = np.random.default_rng(0)
        check_encoding(model, _samples(model.state_box, 64, rng), _samples(model.control_box, 64, rng))
        if key is not None:
            _ENTRY[key] = True
    return model
