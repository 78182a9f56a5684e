"""The band protocol of the 3D controller comparisons (issue #44): initial states over the whole
(γ0, v0) plane, up to and past the edge of C_∞ of the goal, each labelled by the fewest steps
that reach the goal from it (thesis Sec. 2.4: C_n, the states controllable to the goal in n
steps, eq. 2.6; Ch. 5 for the 3D IP).

A grid of the plane (:class:`gaitsynth.regions.plane.grid.PlaneGrid`, the grid method: the fewest
steps k <= n_max of a replay-verified plan per state) gives the bands C_1, C_2 \\ C_1, ...,
C_n_max \\ C_{n_max - 1} and "outside C_n_max" (no plan within n_max steps found: undecided by
the local solvers, C_n_max standing for C_∞); states outside V_0 are left out.  Every controller
runs from the same states (:class:`gaitsynth.synthesis.mpc.EvaluationSettings` ``initial``), so
success per band compares them where they can differ: an n-step MPC cannot be expected to
recover a state of C_{n+1} \\ C_n, and every controller recovers C_1 where it recovers anything.

:func:`noise_curve` is the other axis of the comparison: the same noisy trials (initial states
and pushes drawn from the seed and the trial number) at growing push sizes σ, for every
controller, until they fail.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np

from ..errors import ParameterError, check_int
from ..models.ip3d import IP3D
from ..regions.plane.grid import PlaneGrid
from ..regions.plane.multistep import Goal
from ..results import Result
from .mpc import EvaluationSettings, MPCEvaluation, evaluate_controller

__all__ = ["band_names", "band_of", "BandProtocol", "band_protocol", "BandTable", "band_table", "band_shares",
           "NoiseCurve", "noise_curve"]


def band_names(n_max: int) -> tuple[str, ...]:
    """The bands of a grid up to ``n_max`` steps: ``C_1``, ``C_2 \\ C_1``, ..., ``outside C_n_max``."""
    n_max = check_int("n_max", n_max, 1)
    return ("C_1", *(f"C_{n} \\ C_{n - 1}" for n in range(2, n_max + 1)), f"outside C_{n_max}")


def band_of(steps: Any, n_max: int) -> np.ndarray:
    """The band index of grid states from their fewest steps (:attr:`PlaneGrid.steps`): k - 1
    for a plan of k <= n_max steps, n_max where none was found (outside C_n_max), -1 outside V_0
    (no run).

    Raises
    ------
    ParameterError
        For a step count below -1 or above ``n_max``.
    """
    n_max = check_int("n_max", n_max, 1)
    k = np.asarray(steps, int)
    if k.size and (k.min() < -1 or k.max() > n_max):
        raise ParameterError(f"grid steps must be in -1..{n_max} (n_max = {n_max}), got {k.min()}..{k.max()}",
                             parameter='grid', allowed=f'in -1..{n_max} (n_max = {n_max})')
    return np.where(k == -1, -1, np.where(k == 0, n_max, k - 1))


@dataclasses.dataclass(frozen=True)
class BandProtocol(Result):
    """Initial states (γ0, v0) = (``gammas[i]``, ``speeds[i]``) in lean-row order, the band of
    each (:func:`band_of`), the area ``cell`` each stands for, the goal and the n_max of the grid
    they come from, and how many states of each band the grid held (``available``; a protocol
    capped per band runs fewer)."""

    goal: Goal
    n_max: int
    gammas: np.ndarray
    speeds: np.ndarray
    bands: np.ndarray
    cell: float
    available: np.ndarray

    @property
    def names(self) -> tuple[str, ...]:
        return band_names(self.n_max)

    def counts(self) -> np.ndarray:
        """States per band."""
        return np.bincount(self.bands, minlength=self.n_max + 1)

    def settings(self, base: EvaluationSettings | None = None) -> EvaluationSettings:
        """The evaluation settings that run from these states (the other fields from ``base``)."""
        return dataclasses.replace(base or EvaluationSettings(), compare=False, cell=self.cell,
                                   initial=tuple(zip(self.gammas.tolist(), self.speeds.tolist())))

    def success(self, ev: MPCEvaluation) -> np.ndarray:
        """Success of each of the protocol's states in ``ev`` (its noise-free runs, in order).

        Raises
        ------
        ParameterError
            For an evaluation that did not run from these states.
        """
        if ev.success_map.ndim != 1 or not (np.array_equal(ev.leans, self.gammas)
                                            and np.array_equal(ev.speeds, self.speeds)):
            raise ParameterError("the evaluation did not run from the protocol's states (BandProtocol.settings)", parameter="evaluation")
        return np.asarray(ev.success_map, bool)

    def to_json(self) -> dict[str, object]:
        return {"goal": dataclasses.asdict(self.goal), "n_max": self.n_max, "bands": list(self.names),
                "states": [[g, v] for g, v in zip(self.gammas.tolist(), self.speeds.tolist())],
                "band": self.bands.tolist(), "per_band": self.counts().tolist(),
                "available": self.available.tolist(), "cell": self.cell}


def band_protocol(grid: PlaneGrid, per_band: int | None = None) -> BandProtocol:
    """The states of a C_n grid in V_0 with their bands (:func:`band_of`).

    Parameters
    ----------
    grid : PlaneGrid
        The grid of the goal (e.g. :func:`gaitsynth.regions.plane.grid.membership` over the whole
        plane, cell centres over [-0.6, 0.6] x [0, 1] as the 3D study's).
    per_band : int, optional
        At most this many states per band, evenly spaced in the band's lean-row order (the
        bands of few states kept whole, C_1 thinned); None: every state.

    Returns
    -------
    BandProtocol
        The states in lean-row order; ``cell`` the grid's (a thinned band's recovered area
        counts the states run, not the band's area).

    Raises
    ------
    ParameterError
        For ``per_band`` < 1 or a grid without a state in V_0.
    """
    if per_band is not None:
        per_band = check_int("per_band", per_band, 1)
    bands = band_of(grid.steps, grid.n_max)
    ii, jj = np.nonzero(bands >= 0)          # row-major: lean rows in order
    if not len(ii):
        raise ParameterError("the grid has no state in V_0", parameter="grid")
    b = bands[ii, jj]
    available = np.bincount(b, minlength=grid.n_max + 1)
    keep = np.ones(len(b), bool)
    if per_band is not None:
        keep[:] = False
        for k in range(grid.n_max + 1):
            idx = np.flatnonzero(b == k)
            if len(idx):
                keep[idx[np.unique(np.round(np.linspace(0, len(idx) - 1, min(per_band, len(idx)))).astype(int))]] = True
    return BandProtocol(grid.goal, grid.n_max, np.asarray(grid.gammas, float)[ii[keep]],
                        np.asarray(grid.speeds, float)[jj[keep]], b[keep].astype(int), grid.cell, available)


def band_shares(mine: Any, reference: Any, bands: Any, n_bands: int) -> tuple[np.ndarray, np.ndarray]:
    """Per band, the states both controllers recover and those the reference recovers: the share
    of the reference's successes that ``mine`` recovers too is the first over the second.

    Parameters
    ----------
    mine, reference : array of bool
        Success per state of the two controllers (the same runs).
    bands : array of int
        The band of each state (-1: not counted).
    n_bands : int
        How many bands.

    Returns
    -------
    (ndarray, ndarray)
        Counts per band: both recovered, the reference recovered.

    Raises
    ------
    ParameterError
        For arrays of different lengths.
    """
    a, r, b = (np.asarray(x).ravel() for x in (mine, reference, bands))
    if not len(a) == len(r) == len(b):
        raise ParameterError(f"success and band arrays must have one length, got {len(a)}, {len(r)}, {len(b)}",
                             parameter='success', allowed='have one length')
    a, r, b = a.astype(bool), r.astype(bool), b.astype(int)
    n_bands = check_int("n_bands", n_bands, 1)
    on = b >= 0
    both = np.bincount(b[on & a & r], minlength=n_bands)[:n_bands]
    ref = np.bincount(b[on & r], minlength=n_bands)[:n_bands]
    return both, ref


@dataclasses.dataclass(frozen=True)
class BandTable(Result):
    """Success per band per controller on one protocol: ``runs[k]`` states in band k,
    ``success[c][k]`` of them recovered by ``controllers[c]``."""

    names: tuple[str, ...]
    controllers: tuple[str, ...]
    runs: np.ndarray
    success: np.ndarray

    def rate(self, controller: str) -> np.ndarray:
        """Success rate per band (NaN for an empty band)."""
        c = self.controllers.index(controller)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.runs > 0, self.success[c] / np.maximum(self.runs, 1), math.nan)

    def lines(self) -> list[str]:
        """The table as text: one line per band."""
        w = [max(14, len(c) + 2) for c in self.controllers]
        out = [f"{'band':<16}{'states':>7}" + "".join(f"{c:>{n}}" for c, n in zip(self.controllers, w))]
        for k, name in enumerate(self.names):
            out.append(f"{name:<16}{int(self.runs[k]):>7}" + "".join(
                f"{f'{int(self.success[c][k])} ({100 * self.success[c][k] / self.runs[k]:.0f}%)':>{w[c]}}"
                if self.runs[k] else f"{'-':>{w[c]}}" for c in range(len(self.controllers))))
        return out

    def to_json(self) -> dict[str, object]:
        return {"bands": list(self.names), "runs": self.runs.tolist(),
                "success": {c: self.success[k].tolist() for k, c in enumerate(self.controllers)}}


def band_table(protocol: BandProtocol, evaluations: dict[str, MPCEvaluation]) -> BandTable:
    """Success per band of each controller's evaluation on ``protocol`` (name -> evaluation)."""
    n = protocol.n_max + 1
    runs = protocol.counts()
    success = np.array([np.bincount(protocol.bands[protocol.success(ev)], minlength=n) for ev in evaluations.values()],
                       int).reshape(len(evaluations), n)
    return BandTable(protocol.names, tuple(evaluations), runs, success)


@dataclasses.dataclass(frozen=True)
class NoiseCurve(Result):
    """Success against push size: ``success[c, k]`` of ``trials`` noisy runs recovered by
    ``controllers[c]`` with pushes of σ = ``sigmas[k]`` on (γ, v, φ) after every step (the same
    initial states and the same standard-normal draws, scaled by σ, for every controller), and
    ``survived[c, k]`` of them walked to the end without a fall.  Success asks for the last
    states within :data:`gaitsynth.synthesis.mpc.RECOVERY_TOL` of the goal, which pushes much
    larger than the band (±0.015 in speed at v_t = 0.3) rule out by themselves: beyond σ ~ 0.01
    the survival is the controller's measure."""

    goal: Goal
    controllers: tuple[str, ...]
    sigmas: np.ndarray
    trials: int
    steps: int
    success: np.ndarray
    survived: np.ndarray

    def rates(self) -> np.ndarray:
        return self.success / self.trials

    def survival(self) -> np.ndarray:
        return self.survived / self.trials

    def failure_sigma(self, controller: str, below: float = 0.5, *, survival: bool = False) -> float | None:
        """The smallest σ at which ``controller`` recovers (``survival``: walks on without a fall
        in) less than ``below`` of the trials (None: never)."""
        r = (self.survival() if survival else self.rates())[self.controllers.index(controller)]
        k = np.flatnonzero(r < below)
        return float(self.sigmas[k[0]]) if len(k) else None

    def to_json(self) -> dict[str, object]:
        return {"goal": dataclasses.asdict(self.goal), "sigmas": self.sigmas.tolist(), "trials": self.trials,
                "steps": self.steps, "success": {c: self.success[k].tolist() for k, c in enumerate(self.controllers)},
                "survived": {c: self.survived[k].tolist() for k, c in enumerate(self.controllers)}}


def noise_curve(model: IP3D, controllers: dict[str, tuple[Any, int]], goal: Goal, sigmas: Sequence[float], *,
                trials: int = 12, steps: int = 30, seed: int = 0, executor: Executor | None = None) -> NoiseCurve:
    """Success of each controller on the same noisy trials at every push size σ.

    Parameters
    ----------
    model : IP3D
        The 3D IP.
    controllers : dict
        Name -> (controller, horizon) (horizon 0: not an MPC), as
        :func:`gaitsynth.synthesis.mpc.evaluate_controller` takes them.
    goal : Goal
        The goal of the runs.
    sigmas : sequence of float
        The push sizes (σ on lean, speed and heading alike), increasing to failure.
    trials, steps, seed : int
        Noisy runs per σ (initial states uniform over lean [-0.45, 0.45], speed [0.1, 0.8] in
        V_0, heading [-0.3, 0.3], drawn from (seed, trial)), steps per run, the seed.
    executor : concurrent.futures.Executor, optional
        Where the runs go (the same result).

    Returns
    -------
    NoiseCurve
        Runs recovered and runs without a fall per controller and σ.

    Raises
    ------
    ParameterError
        For no controller, no σ, or a σ that is negative or not finite.
    """
    s = [float(x) for x in sigmas]
    if not s or not all(math.isfinite(x) and x >= 0 for x in s):
        raise ParameterError(f"sigmas must be finite numbers >= 0, at least one; got {list(sigmas)!r}",
                             parameter='sigmas', allowed='finite numbers >= 0, at least one')
    if not controllers:
        raise ParameterError("noise_curve needs at least one controller", parameter='noise_curve')
    out = np.zeros((len(controllers), len(s)), int)
    alive = np.zeros_like(out)
    for c, (ctl, horizon) in enumerate(controllers.values()):
        for k, sigma in enumerate(s):
            proto = EvaluationSettings(initial=(), trials=trials, steps=steps, disturbance=(sigma,) * 3, seed=seed,
                                       compare=False)
            ev = evaluate_controller(model, ctl, goal, proto, horizon=horizon, executor=executor)
            out[c, k] = sum(r.success for r in ev.runs)
            alive[c, k] = sum(r.failure == 0 for r in ev.runs)
    return NoiseCurve(goal, tuple(controllers), np.array(s), int(trials), int(steps), out, alive)
