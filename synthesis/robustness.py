"""Noise robustness of a controller in closed loop (thesis Sec. 6.3): the largest tolerable
worst-case noise M_v, M_x, M_p of random sign (eq. 6.15), one kind at a time, by bisection over
vectorised runs, with the failure mode just above each, and the tolerance surface of Fig. 6.8."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..errors import ParameterError, check_int
from ..results import Result
from .controllers import Controller
from .design import DesignContext
from .simulate import THRESHOLD_DEPTH, PushoffRule, simulate, threshold, tolerance_surface

__all__ = ["NOISE_BRACKETS", "RobustnessSettings", "Robustness", "survival", "simulated_threshold",
           "simulated_thresholds", "simulated_thresholds_of", "robustness"]

NOISE_BRACKETS = {"v": 0.3, "x": 0.3, "p": 0.2}
"""Upper ends of the bisection for M_v, M_x, M_p (noise levels that fail for any controller of
Ranger's proxy; checked by :func:`gaitsynth.synthesis.simulate.threshold`)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class RobustnessSettings:
    """Steps per run, runs (seeds) per noise level, (m_v, m_x) points per axis of the surface,
    the rule for a noisy push-off below zero (``clip`` to 0 or ``fail``), and the bisection
    tolerance."""

    steps: int = 10_000
    seeds: int = 3
    surface_points: int = 10
    pushoff: PushoffRule = "clip"
    tol: float = 2e-4
    per_seed: bool = False

    def __post_init__(self) -> None:
        for name, low in (("steps", 1), ("seeds", 1), ("surface_points", 2)):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low))
        if self.pushoff not in ("clip", "fail"):
            raise ParameterError(f"pushoff must be clip or fail, got {self.pushoff!r}",
                                 parameter='pushoff', allowed='clip or fail')
        if not (self.tol > 0):
            raise ParameterError(f"tol must be > 0, got {self.tol!r}", parameter='tol', allowed='> 0')


@dataclasses.dataclass(frozen=True, kw_only=True)
class Robustness(Result):
    """M_v, M_x, M_p, the failure message just above each, and the surface rows
    (m_v, m_x, largest m_p; NaN where even m_p = 0 fails) of Fig. 6.8."""

    M_v: float
    M_x: float
    M_p: float
    failure_modes: dict[str, str | None]
    surface: np.ndarray
    settings: RobustnessSettings
    per_seed: dict[str, tuple[float, ...]] = dataclasses.field(default_factory=dict)
    """With ``settings.per_seed``: the threshold of each seed's run alone (their spread shows how
    much the random signs matter)."""

    def plot(self, ax: Any = None) -> Any:
        """The tolerance surface as filled contours of m_p over (m_v, m_x); returns the Axes."""
        from ..regions.plotting import axes_or_new
        ax = axes_or_new(ax)
        k = int(round(np.sqrt(len(self.surface))))
        s = self.surface.reshape(k, k, 3)
        cs = ax.contourf(s[..., 0], s[..., 1], np.nan_to_num(s[..., 2]), levels=12, cmap="viridis")
        ax.figure.colorbar(cs, ax=ax, label="largest tolerable $m_p$")
        ax.set_xlabel("$m_v$")
        ax.set_ylabel("$m_x$")
        ax.set_title("tolerance surface (Fig. 6.8)")
        return ax


def survival(ctx: DesignContext, controller: Controller, *, steps: int, seeds: int | Sequence[int],
             pushoff: PushoffRule = "clip", candidates: bool = False, **levels: Any
             ) -> Callable[[np.ndarray], np.ndarray]:
    """The predicate "all runs of ``steps`` steps survive" (one run per seed: ``range(seeds)``
    or the given seeds, simulated together) as a function of the noise level array ``m``;
    ``levels`` fix the other noises (``None``: the level being searched).  ``candidates``: the
    last axis of ``m`` holds candidate levels of the same runs (for ``threshold(depth > 1)``;
    the fixed levels must then broadcast against ``m`` without it)."""
    seed_list = range(seeds) if isinstance(seeds, int) else list(seeds)

    def run(m: np.ndarray) -> np.ndarray:
        m = np.asarray(m, float)
        fixed = (lambda v: np.asarray(v, float)[..., None]) if candidates else (lambda v: np.asarray(v, float))
        kw: dict[str, Any] = {k: (m if v is None else fixed(v))[None] for k, v in levels.items()}
        failed = simulate(ctx.model, controller, ctx.gait, steps=steps, seed=seed_list,
                          pushoff=pushoff, repeats=m.shape[-1] if candidates else 1,
                          tcot=False, **kw).failed
        return ~np.any(failed, axis=0).reshape(m.shape)
    return run


def simulated_threshold(ctx: DesignContext, controller: Controller, kind: str, *, steps: int = 10_000,
                        seeds: int | Sequence[int] = 3, pushoff: PushoffRule = "clip",
                        tol: float = 2e-4) -> float:
    """M_v, M_x or M_p of Sec. 6.3: the largest level m of one noise kind for which every run of
    ``steps`` steps with noise ±m of random sign (eq. 6.15) survives, by bisection.

    Parameters
    ----------
    ctx : DesignContext
        Model and nominal gait.
    controller : Controller
        The controller in the loop.
    kind : {"v", "x", "p"}
        The noise kind.
    steps : int
        Steps per run.
    seeds : int or sequence of int
        Runs per level (``range(seeds)`` or the given seeds).
    pushoff : {"clip", "fail"}
        The rule for a noisy push-off below zero.
    tol : float
        Bisection tolerance.

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        For an unknown noise kind.
    """
    if kind not in NOISE_BRACKETS:
        raise ParameterError(f"kind must be one of v, x, p; got {kind!r}", parameter='kind', allowed='one of v, x, p')
    return simulated_thresholds(ctx, controller, (kind,), steps=steps, seeds=seeds, pushoff=pushoff,
                                tol=tol)[kind]


def simulated_thresholds(ctx: DesignContext, controller: Controller, kinds: Sequence[str] = tuple(NOISE_BRACKETS), *,
                         steps: int = 10_000, seeds: int | Sequence[int] = 3, pushoff: PushoffRule = "clip",
                         tol: float = 2e-4) -> dict[str, float]:
    """:func:`simulated_threshold` of several noise kinds by one bisection: every level of the
    search runs all kinds and seeds in one vectorised batch, each run drawing the signs of its
    seed alone, so the values are those of :func:`simulated_threshold` kind by kind.

    Parameters
    ----------
    ctx : DesignContext
        Model and nominal gait.
    controller : Controller
        The controller in the loop.
    kinds : sequence of {"v", "x", "p"}
        The noise kinds (default all three).
    steps, seeds, pushoff, tol
        As for :func:`simulated_threshold`.

    Returns
    -------
    dict
        M of each kind.
    """
    return simulated_thresholds_of(ctx, [controller], kinds, steps=steps, seeds=seeds,
                                   pushoff=pushoff, tol=tol)[0]


def simulated_thresholds_of(ctx: DesignContext, controllers: Sequence[Controller],
                            kinds: Sequence[str] = tuple(NOISE_BRACKETS), *, steps: int = 10_000,
                            seeds: int | Sequence[int] = 3, pushoff: PushoffRule = "clip",
                            tol: float = 2e-4) -> list[dict[str, float]]:
    """:func:`simulated_thresholds` of several controllers by one bisection (their runs in the
    same batches: a few large simulations instead of many small ones, whose cost is mostly
    per-step overhead); each controller's values are those it gets alone.

    Parameters
    ----------
    ctx : DesignContext
        Model and nominal gait.
    controllers : sequence of Controller
        The controllers (at least one).
    kinds, steps, seeds, pushoff, tol
        As for :func:`simulated_thresholds`.

    Returns
    -------
    list of dict
        M of each kind, per controller in order.

    Raises
    ------
    ParameterError
        For an unknown noise kind, or ``controllers`` that is not a sequence of at least one.
    """
    unknown = [k for k in kinds if k not in NOISE_BRACKETS]
    if unknown or not kinds:
        raise ParameterError(f"kinds must be some of v, x, p; got {list(kinds)!r}", parameter='kinds', allowed='some of v, x, p')
    if callable(controllers) or not isinstance(controllers, Sequence) or not controllers:
        raise ParameterError("controllers must be a sequence of at least one controller",
                             parameter='controllers', allowed='a sequence of at least one controller')
    seed_list = list(range(seeds) if isinstance(seeds, int) else seeds)
    M = _thresholds(ctx, controllers, kinds, [seed_list], steps=steps, pushoff=pushoff, tol=tol)
    return [{k: float(v) for k, v in zip(kinds, Mc[:, 0])} for Mc in M]


def _thresholds(ctx: DesignContext, controllers: Sequence[Controller], kinds: Sequence[str],
                groups: Sequence[Sequence[int]], *, steps: int, pushoff: PushoffRule,
                tol: float) -> np.ndarray:
    """M of each controller, kind and group of seeds (axes in that order; the largest level at
    which all of the group's runs survive), all in one bisection: every batch runs every
    controller, kind, group and candidate level, each run drawing the signs of its seed alone."""
    on = np.eye(len(NOISE_BRACKETS))[[list(NOISE_BRACKETS).index(k) for k in kinds]]   # (kinds, 3)
    seeds = [int(seed) for group in groups for seed in group]
    owner = np.repeat(np.arange(len(groups)), [len(group) for group in groups])      # the group of each run
    n_ctl = len(controllers)

    def run(m: np.ndarray) -> np.ndarray:                           # m: (controllers, kinds, groups, candidates)
        _, n_kinds, n_groups, reps = m.shape
        levels = on[None, :, None, None, :] * m[:, :, owner, :, None]   # (controllers, kinds, runs, candidates, 3)
        assign = np.repeat(np.arange(n_ctl), n_kinds * len(seeds))[:, None]   # each run's controller
        failed = simulate(ctx.model, list(controllers), ctx.gait, steps=steps,
                          seed=seeds * (n_kinds * n_ctl), pushoff=pushoff,
                          m_v=levels[..., 0].reshape(-1, reps), m_x=levels[..., 1].reshape(-1, reps),
                          m_p=levels[..., 2].reshape(-1, reps), repeats=reps, tcot=False,
                          assign=assign).failed.reshape(n_ctl, n_kinds, len(seeds), reps)
        return np.stack([~failed[:, :, owner == g].any(axis=2) for g in range(n_groups)], axis=2)

    hi = np.broadcast_to(np.array([NOISE_BRACKETS[k] for k in kinds])[None, :, None], (n_ctl, len(kinds), len(groups)))
    return threshold(run, 0.0, hi, tol=tol, shape=hi.shape, depth=THRESHOLD_DEPTH)


def robustness(ctx: DesignContext, controller: Controller, settings: RobustnessSettings | None = None,
               progress: Callable[[str], None] = lambda _: None) -> Robustness:
    """The largest tolerable noise of each kind and the tolerance surface.

    Parameters
    ----------
    ctx : DesignContext
        Model, nominal gait and regions.
    controller : Controller
        The controller in the loop.
    settings : RobustnessSettings, optional
        Run lengths and counts (default: 10,000 steps, 3 seeds, 10 x 10 surface, clipped
        push-offs).
    progress : callable, optional
        Called with a line per stage.

    Returns
    -------
    Robustness
    """
    s = settings or RobustnessSettings()
    modes: dict[str, str | None] = {}
    spread: dict[str, tuple[float, ...]] = {}
    progress("thresholds M_v, M_x, M_p")
    kinds = tuple(NOISE_BRACKETS)
    seed_list = list(range(s.seeds))
    groups = [seed_list] + ([[seed] for seed in seed_list] if s.per_seed else [])
    M = _thresholds(ctx, [controller], kinds, groups, steps=s.steps, pushoff=s.pushoff, tol=s.tol)[0]
    out = {kind: float(M[i, 0]) for i, kind in enumerate(kinds)}
    if s.per_seed:
        spread = {kind: tuple(float(x) for x in M[i, 1:]) for i, kind in enumerate(kinds)}
    # just above each threshold: 8 runs of seed 0 per kind (one generator each, as alone)
    above = np.broadcast_to((np.eye(len(kinds)) * (M[:, 0] + 4 * s.tol)[:, None])[:, :, None], (len(kinds), 3, 8))
    runs = simulate(ctx.model, controller, ctx.gait, steps=s.steps, seed=[0] * len(kinds),
                    pushoff=s.pushoff, m_v=above[:, 0], m_x=above[:, 1], m_p=above[:, 2],
                    tcot=False)
    for i, kind in enumerate(kinds):
        found, counts = np.unique(runs.reason[i][runs.failed[i]].astype(str), return_counts=True)
        modes[kind] = str(found[np.argmax(counts)]) if len(found) else None
    progress("tolerance surface")
    n = s.surface_points
    mv = np.linspace(0, out["v"], n)
    mx = np.linspace(0, out["x"], n)
    surf = tolerance_surface(ctx.model, controller, ctx.gait, mv, mx, steps=s.steps, seeds=s.seeds,
                             p_hi=1.5 * out["p"] + 1e-3, pushoff=s.pushoff, tol=s.tol)
    MV, MX = np.meshgrid(mv, mx, indexing="ij")
    return Robustness(M_v=out["v"], M_x=out["x"], M_p=out["p"], failure_modes=modes,
                      surface=np.c_[MV.ravel(), MX.ravel(), surf.ravel()], settings=s, per_seed=spread)
