"""Closed-loop simulation of a controller on the numeric model with the perturbations of thesis
Sec. 6.3 (eq. 6.15), vectorised over many runs; worst-case noise ±m with random sign; largest
tolerable noise levels M_v, M_x, M_p by bisection; the tolerance surface of Fig. 6.8."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, Literal, cast

import numpy as np

from ..errors import ParameterError, check_flags, check_int
from ..models import IP2D, FailureReason, NominalGait
from ..results import Result
from .controllers import Controller
from .objectives import TCOTConstants, step_energy

__all__ = ["SimulationResult", "simulate", "threshold", "tolerance_surface", "basin", "PushoffRule",
           "NEGATIVE_VELOCITY", "THRESHOLD_DEPTH"]

PushoffRule = Literal["clip", "fail"]
THRESHOLD_DEPTH = 3
"""Bisection rounds per batch of closed-loop runs in the noise thresholds (:func:`threshold`'s
``depth``: 7 levels per batch, a third of the batches of plain bisection, the same result)."""
NEGATIVE_VELOCITY = "perturbed midstance velocity < 0 (backwards motion, outside V_0)"


@dataclasses.dataclass(frozen=True)
class SimulationResult(Result):
    """Per run: whether and when it failed (step index, -1 if not) and why; error statistics of
    the perturbed velocity over the steps walked (and ``mean_error_pre``, the mean error of the
    velocity just before each perturbation, Fig. 6.6a); the trajectory's TCOT; optional
    histories of the perturbed midstance velocity (NaN after a failure)."""

    failed: np.ndarray
    fail_step: np.ndarray
    reason: np.ndarray
    mean_error: np.ndarray
    max_error: np.ndarray
    std_error: np.ndarray
    tcot: np.ndarray
    history: np.ndarray | None
    steps: int
    mean_error_pre: np.ndarray | None = None

    def failure_modes(self) -> dict[str, int]:
        reason, failed = np.atleast_1d(self.reason), np.atleast_1d(self.failed)
        vals, counts = np.unique(reason[failed].astype(str), return_counts=True)
        return {str(v): int(c) for v, c in zip(vals, counts)}

    def plot(self, ax: Any = None) -> Any:
        """The velocity histories (``keep_history=True``) against the step; returns the Axes."""
        from ..regions.plotting import axes_or_new
        if self.history is None:
            raise ParameterError("the simulation kept no history (run with keep_history=True)", parameter='keep_history')
        ax = axes_or_new(ax)
        h = np.asarray(self.history).reshape(self.history.shape[0], -1)
        ax.plot(h, ".-", lw=0.7, ms=2)
        ax.set_xlabel("step")
        ax.set_ylabel(r"midstance velocity $\tilde\theta_0$")
        return ax


def simulate(model: IP2D, controller: Controller | Sequence[Controller], gait: NominalGait, *, steps: int,
             m_v: Any = 0.0, m_x: Any = 0.0, m_p: Any = 0.0, v_init: Any = None,
             seed: int | Sequence[int] = 0, pushoff: PushoffRule = "clip",
             perturb_first: bool = True, keep_history: bool = False,
             constants: TCOTConstants | None = None, repeats: int = 1, tcot: bool = True,
             assign: Any = None) -> SimulationResult:
    """Run the closed loop for ``steps`` steps; the noise levels broadcast to the run shape.

    At every midstance (the first too unless ``perturb_first`` is False) θ̃0 = θ0 + μ_v, then
    x = u_x(θ̃0) + μ_x and p = u_p(θ̃0) + μ_p with μ = ±m of random sign (6.15).  A noisy push-off
    below zero is clipped to zero by default (an actuator cannot pull); ``pushoff="fail"``
    counts it as a failure instead.  Failed runs stop; their reason is the model's failure message
    or a negative perturbed velocity.

    Parameters
    ----------
    model : IP2D
        The model walked on (numeric step).
    controller : Controller or sequence of Controller
        Step size and push-off as functions of the perturbed midstance velocity; with a
        sequence, ``assign`` names each run's controller (several controllers' runs in one
        batch: each run's numbers are those it would have in a batch of its controller alone).
    gait : NominalGait
        The nominal gait (start, and the reference of the error statistics).
    steps : int
        Steps per run (>= 1).
    m_v, m_x, m_p : float or array_like
        Noise magnitudes; their broadcast shape is the shape of the batch of runs.
    v_init : float or array_like, optional
        Initial velocities (default: the nominal one).
    seed : int or sequence of int
        Seed of the random signs.  With a sequence of k seeds the batch's leading axis is the
        seeds' (the levels' broadcast shape must lead with k or 1): the runs of block j draw
        their signs from seed j exactly as they would in a call with ``seed`` j alone.
    pushoff : {"clip", "fail"}
        What a noisy push-off below zero does.
    perturb_first : bool
        Whether the first midstance is perturbed too.
    keep_history : bool
        Keep the perturbed velocity of every step (``history``, NaN after a failure).
    constants : TCOTConstants, optional
        The energy constants of App. D.3 (Ranger's by default).
    repeats : int
        Copies of each run along the batch's last axis (its length) that share the run's random
        signs: a run with levels of shape ``(..., repeats)`` gives copy j the signs the run would
        get alone, with ``repeats=1`` and the batch ``(...)`` (the candidate levels of one
        :func:`threshold` round, simulated together).
    tcot : bool
        Account the energy of every step (the trajectory's TCOT, which needs the step times).
        ``False`` skips the step times (a model whose constraints need them still computes them)
        and returns NaN TCOTs: for runs where only survival counts, as in the noise thresholds;
        failures and errors are the same.

    Returns
    -------
    SimulationResult
        Per run: failed, the failing step and reason, error statistics, TCOT.

    Raises
    ------
    ParameterError
        For steps that is not an integer >= 1, a flag that is not a bool, an unknown ``pushoff``, no seeds, levels whose leading axis
        does not match the seeds, or a last axis that is not ``repeats`` long (with several
        seeds and ``repeats`` > 1 the levels need both axes); a sequence of controllers without
        ``assign`` (or ``assign`` without one), or an index out of its range.
    """
    steps = check_int("steps", steps, 1)
    check_flags(perturb_first=perturb_first, keep_history=keep_history, tcot=tcot)
    repeats = check_int("repeats", repeats, 1)
    if pushoff not in ("clip", "fail"):
        raise ParameterError(f"pushoff must be 'clip' or 'fail', got {pushoff!r}",
                             parameter='pushoff', allowed="'clip' or 'fail'")
    given = [np.asarray(m, float) for m in (m_v, m_x, m_p)] + ([] if v_init is None else [np.asarray(v_init, float)])
    rngs, given = _seed_streams(seed, given)
    shape = given[0].shape
    if repeats > 1 and (not shape or shape[-1] != repeats):
        raise ParameterError(f"repeats: the levels' last axis must have length {repeats}, got the shape {shape}",
                             parameter='repeats', allowed=f'have length {repeats}')
    n = int(np.prod(shape)) if shape else 1
    if repeats > 1 and len(rngs) > 1 and len(shape) < 2:
        raise ParameterError(f"repeats: with {len(rngs)} seeds the levels need the shape ({len(rngs)}, ..., {repeats}) "
                             f"(the seeds' axis first, the copies' last), got {shape}",
                             parameter='repeats')
    mv, mx, mp = (a.ravel() for a in given[:3])
    commands = _commands(controller, assign, shape)
    v = np.full(n, gait.v) if v_init is None else given[3].ravel().copy()
    alive = np.ones(n, bool)
    fail_step = np.full(n, -1)
    reason = np.array([""] * n, dtype=object)
    err_sum = np.zeros(n)
    err_sq = np.zeros(n)
    err_max = np.zeros(n)
    err_pre = np.zeros(n)
    count = np.zeros(n)
    energy = np.zeros(n)
    dist = np.zeros(n)
    hist = np.full((steps + 1, n), np.nan) if keep_history else None
    c = constants or TCOTConstants()
    signs = _SignStream(rngs, n, repeats, steps)
    for k in range(steps):
        sign = signs()
        vt = v + (sign[0] * mv if (perturb_first or k > 0) else 0.0)
        idx = np.flatnonzero(alive)
        neg = alive & (vt < 0)
        fail_step[neg], reason[neg], alive[neg] = k, NEGATIVE_VELOCITY, False
        idx = np.flatnonzero(alive)
        if len(idx) == 0:
            break
        e = np.abs(vt[idx] - gait.v)
        err_pre[idx] += np.abs(v[idx] - gait.v)
        err_sum[idx] += e
        err_sq[idx] += e * e
        err_max[idx] = np.maximum(err_max[idx], e)
        count[idx] += 1
        if hist is not None:
            hist[k, idx] = vt[idx]
        x_cmd, p_cmd = commands(vt, idx)
        x = x_cmd + sign[1, idx] * mx[idx]
        p = p_cmd + sign[2, idx] * mp[idx]
        if pushoff == "clip":
            p = np.maximum(p, 0.0)
        res = model.step(vt[idx, None], np.column_stack((x, p)), timing=tcot)
        bad = ~res.ok
        if bad.any():
            rows = idx[bad]
            fail_step[rows], alive[rows] = k, False
            reason[rows] = [cast(Callable[[int], FailureReason], model.Failure)(int(f)).message for f in res.failure[bad]]
        good = idx[~bad]
        v[good] = res.next_state[~bad, 0]
        if tcot:
            energy[good] += step_energy(p[~bad], res.duration[~bad], c)
        dist[good] += x[~bad]
    if hist is not None:
        hist[steps, alive] = v[alive]
    with np.errstate(all="ignore"):
        mean = err_sum / count
        mean_pre = err_pre / count
        std = np.sqrt(np.maximum(err_sq / count - mean**2, 0))
        cost = energy / (c.mass * c.gravity * c.leg * dist) if tcot else np.full(n, np.nan)
    r = lambda a: a.reshape(shape) if shape else a[0]
    return SimulationResult(r(~alive), r(fail_step), r(reason.astype(str)), r(mean), r(err_max), r(std), r(cost),
                            None if hist is None else hist.reshape((steps + 1,) + shape), steps, r(mean_pre))


def _commands(controller: Controller | Sequence[Controller], assign: Any, shape: tuple[int, ...]
              ) -> Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``commands(v, idx)``: the step sizes and push-offs of the runs ``idx`` at velocities
    ``v[idx]``, from one controller or from each run's own (``assign``, see :func:`simulate`)."""
    if callable(controller) and not isinstance(controller, (list, tuple)):
        if assign is not None:
            raise ParameterError("assign is for a sequence of controllers", parameter='assign')
        one = controller
        return lambda v, idx: one(v[idx])
    controllers = list(controller)
    if assign is None or not controllers:
        raise ParameterError("a sequence of controllers needs assign (each run's controller index)", parameter='assign')
    try:
        owner = np.broadcast_to(np.asarray(assign), shape).ravel()
    except ValueError:
        raise ParameterError(f"assign must broadcast to the batch shape {shape}",
                             parameter='assign', allowed=f'broadcast to the batch shape {shape}') from None
    if owner.dtype.kind not in "iu" or owner.min(initial=0) < 0 or owner.max(initial=0) >= len(controllers):
        raise ParameterError(f"assign must be controller indices in 0..{len(controllers) - 1}",
                             parameter='assign', allowed=f'controller indices in 0..{len(controllers) - 1}')
    if len(controllers) == 1:          # every run has the one controller: no dispatch per step
        return _commands(controllers[0], None, shape)

    def commands(v: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, p = np.empty(len(idx)), np.empty(len(idx))
        who = owner[idx]
        for j, ctl in enumerate(controllers):
            sel = np.flatnonzero(who == j)
            if len(sel):
                x[sel], p[sel] = ctl(v[idx[sel]])
        return x, p
    return commands


def _seed_streams(seed: int | Sequence[int], levels: list[np.ndarray]
                  ) -> tuple[list[np.random.Generator], list[np.ndarray]]:
    """The sign generators of :func:`simulate` and its levels broadcast to the batch shape: one
    generator for an int seed; for k seeds one each, the batch's leading axis being the seeds'."""
    shape = np.broadcast_shapes(*(a.shape for a in levels))
    if isinstance(seed, (int, np.integer)):
        return [np.random.default_rng(seed)], [np.broadcast_to(a, shape) for a in levels]
    seeds = [int(s) for s in seed]
    if not seeds or (shape and shape[0] not in (1, len(seeds))):
        raise ParameterError(f"seed: {len(seeds)} seeds need levels whose leading axis has length {len(seeds)} "
                             f"or 1, got the shape {shape}",
                             parameter='seed')
    full = (len(seeds),) + shape[1:]
    return [np.random.default_rng(s) for s in seeds], [np.broadcast_to(a, full) for a in levels]


_SIGNS = np.array([-1.0, 1.0])

SIGN_BLOCK_VALUES = 1 << 20
"""Signs drawn ahead per block of steps in :func:`simulate` (at most; at least one step's)."""


class _SignStream:
    """The random signs (3, n) of successive steps of :func:`simulate`: each generator draws its
    block of n / len(rngs) runs, each sign repeated ``repeats`` times in a row (copies of a run
    share its signs).  The signs of a step are those of ``rng.choice((-1.0, 1.0), size=(3, k))``
    called once per step (which picks by ``rng.integers(0, 2)``), drawn for many steps per call
    to ``integers``: its values come from the generator's words one after another whatever the
    call sizes, so a long call holds the steps' draws in order (both checked in the tests)."""

    def __init__(self, rngs: list[np.random.Generator], n: int, repeats: int = 1, steps: int | None = None) -> None:
        self.rngs, self.repeats = rngs, repeats
        self.k = n // len(rngs) // repeats
        self.block = max(1, SIGN_BLOCK_VALUES // max(1, 3 * n))
        self.left = steps          # steps still to be drawn (None: no end), so no block overshoots them
        self._signs = np.zeros((0, 3, n))
        self._next = 0

    def __call__(self) -> np.ndarray:
        if self._next == len(self._signs):
            B, k = self.block if self.left is None else max(1, min(self.block, self.left)), self.k
            if self.left is not None:
                self.left -= B
            draws = [r.integers(0, 2, size=(B, 3, k)) for r in self.rngs]
            idx = draws[0] if len(draws) == 1 else np.concatenate(draws, axis=2)
            signs = _SIGNS[idx]
            self._signs = signs if self.repeats == 1 else np.repeat(signs, self.repeats, axis=2)
            self._next = 0
        self._next += 1
        return self._signs[self._next - 1]


def threshold(run: Callable[[np.ndarray], np.ndarray], lo: float, hi: float | np.ndarray, *, tol: float = 1e-4,
              shape: tuple[int, ...] = (), depth: int = 1) -> np.ndarray:
    """Largest level m with ``run(m)`` all-successful, by vectorised bisection: ``run`` maps an
    array of levels to a boolean array "survived" of the same shape.  ``lo`` must survive and
    ``hi`` (one for all, or one per element) fail (checked; where ``hi`` survives, ``hi`` is
    returned).  An element whose bracket is narrower than ``tol`` keeps it (each element is
    bisected as if alone).

    With ``depth`` d > 1 each call of ``run`` gets the levels of d bisection rounds at once: the
    2^d - 1 midpoints the next d rounds could visit, along a new last axis (shape
    ``shape + (2^d - 1,)``), computed as the rounds would compute them; the rounds are then
    replayed from the answers; the check of ``hi`` gets a last axis of length 1.  So ``run``
    must treat the last axis as copies of its runs at other levels (for closed-loop runs:
    ``simulate(..., repeats=m.shape[-1])`` with that axis last, so each copy draws the signs the
    run would draw alone).  The result is then that of ``depth=1`` exactly, in about 1/d of the
    calls, each 2^d - 1 times as large: worth it where a call's cost is mostly per-call
    overhead, as in the closed-loop runs of :func:`simulate`."""
    depth = check_int("depth", depth, 1)
    a = np.full(shape, float(lo))
    b = np.array(np.broadcast_to(np.asarray(hi, float), shape))
    ok_hi = np.asarray(run(b) if depth == 1 else run(b[..., None])[..., 0], bool)
    done = ok_hi.copy()
    while np.any((b - a > tol) & ~done):
        if depth == 1:
            active = (b - a > tol) & ~done
            m = 0.5 * (a + b)
            ok = run(m)
            a, b = np.where(active & ok, m, a), np.where(active & ~ok, m, b)
            continue
        mids = _midpoint_tree(a, b, depth)
        ok_tree = np.asarray(run(mids), bool)
        node = np.zeros(shape, int)                  # heap order: the children of i are 2i+1, 2i+2
        for _ in range(depth):
            active = (b - a > tol) & ~done
            if not active.any():
                break
            m = np.take_along_axis(mids, node[..., None], axis=-1)[..., 0]
            ok = np.take_along_axis(ok_tree, node[..., None], axis=-1)[..., 0]
            a, b = np.where(active & ok, m, a), np.where(active & ~ok, m, b)
            node = np.minimum(2 * node + np.where(ok, 2, 1), mids.shape[-1] - 1)
    return np.where(ok_hi, b, a)


def _midpoint_tree(a: np.ndarray, b: np.ndarray, depth: int) -> np.ndarray:
    """The midpoints of ``depth`` bisection rounds of [a, b] in heap order (root first; the
    children of node i, 2i+1 and 2i+2, halve its lower and upper half), each computed as
    0.5 * (lower + upper) of its bracket, as a bisection round computes it."""
    lows, highs = [a], [b]
    mids: list[np.ndarray] = []
    for _ in range(depth):
        level_lo, level_hi = [], []
        for lo_i, hi_i in zip(lows, highs):
            m = 0.5 * (lo_i + hi_i)
            mids.append(m)
            level_lo += [lo_i, m]
            level_hi += [m, hi_i]
        lows, highs = level_lo, level_hi
    return np.stack(mids, axis=-1)


def tolerance_surface(model: IP2D, controller: Controller, gait: NominalGait, m_v: np.ndarray,
                      m_x: np.ndarray, *, steps: int, seeds: int, p_hi: float,
                      pushoff: PushoffRule = "clip", tol: float = 2e-4) -> np.ndarray:
    """For each (m_v, m_x) pair the largest m_p with all ``seeds`` runs of ``steps`` steps
    surviving (Fig. 6.8); one bisection over the whole grid at once.  NaN where even m_p = 0
    fails."""
    MV, MX = np.meshgrid(m_v, m_x, indexing="ij")

    def survive(mp: np.ndarray) -> np.ndarray:          # mp: (m_v, m_x, candidates)
        failed = simulate(model, controller, gait, steps=steps, m_v=MV[None, ..., None], m_x=MX[None, ..., None],
                          m_p=mp[None], seed=range(seeds), pushoff=pushoff,
                          repeats=mp.shape[-1], tcot=False).failed
        return ~np.any(failed, axis=0).reshape(mp.shape)

    base = survive(np.zeros(MV.shape + (1,)))[..., 0]
    surf = threshold(survive, 0.0, p_hi, tol=tol, shape=MV.shape, depth=THRESHOLD_DEPTH)
    return np.where(base, surf, np.nan)


def basin(model: IP2D, controller: Controller, gait: NominalGait, v0: np.ndarray, *,
          steps: int = 200, tol: float = 1e-3) -> dict[str, np.ndarray]:
    """Noise-free closed loop from each v0 (Sec. 2.5.3): the invariant set (no failure within
    ``steps`` steps) and the basin of attraction (no failure and |v - v*| <= tol·v* at the end)."""
    r = simulate(model, controller, gait, steps=steps, v_init=np.asarray(v0, float), perturb_first=False,
                 keep_history=True)
    assert r.history is not None                     # keep_history=True
    final = r.history[-1]
    invariant = ~r.failed
    attracted = invariant & (np.abs(final - gait.v) <= tol * gait.v)
    return {"v0": np.asarray(v0, float), "invariant": invariant, "basin": attracted}
