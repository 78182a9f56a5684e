"""Periodic gaits of the passive simplest walker: fixed points of its step map by Newton, Floquet
multipliers, continuation in the slope, the slope where the one-step gait loses stability, and
the change of coordinates to the thesis' axes of Fig. 3.7 (thesis Sec. 3.3, App. A)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import ConvergenceError
from ..results import Result
from .simplest_walker import SimplestWalker

__all__ = ["PassiveGait", "find_gait", "gaits", "sweep", "stability_limit", "from_thesis_axes",
           "to_thesis_axes", "GAIT_SEEDS"]

GAIT_SEEDS = {"long-period": (0.2, -0.2), "short-period": (0.194, -0.2035)}
"""Starting guesses (θ, θ') of Newton at γ = 0.009, from which the gaits are continued."""
SEED_SLOPE = 0.009
FIRST_STEP = 0.005
"""The first step of a continuation in s = γ^(1/3) (from one fixed point, without a secant)."""
MAX_STEP = 0.05
"""The largest step of a continuation in s = γ^(1/3)."""
MIN_STEP = FIRST_STEP / 16
"""A continuation whose step in s = γ^(1/3) is halved below this has lost its gait."""
MAX_CORRECTION = 0.01
"""The largest Newton correction to the secant prediction a continuation step accepts, relative
to the size max(|θ|, |θ'|) of the last fixed point: the two gaits are at least 3% of it apart."""
CORRECTOR_ITERS = 8
"""Newton iterations of a continuation step (the prediction is close: more means a bad step)."""
MAX_SOLVES = 200
"""The budget of Newton solves of one continuation (γ = 0.009 -> 0.785 takes about 40)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class PassiveGait(Result):
    """A one-step periodic gait: the post-collision state (θ*, θ'*), its period, the Floquet
    multipliers (eigenvalues of the step map's Jacobian) and |θ'| at midstance."""

    kind: str
    slope: float
    theta: float
    thetadot: float
    period: float
    multipliers: np.ndarray
    midstance_velocity: float

    @property
    def stable(self) -> bool:
        """All multipliers inside the unit circle."""
        return bool(np.max(np.abs(self.multipliers)) < 1)

    @property
    def largest_multiplier(self) -> float:
        return float(np.max(np.abs(self.multipliers)))


def _map(w: SimplestWalker, z: np.ndarray) -> np.ndarray:
    r = w.step(np.asarray(z, float))
    return r.next_state if bool(r.ok) else np.full(2, np.nan)


def find_gait(w: SimplestWalker, guess: tuple[float, float], *, kind: str = "gait", tol: float = 1e-12,
              iters: int = 30, h: float = 1e-7) -> PassiveGait | None:
    """Newton on F(z) - z = 0 for the one-step map (central-difference Jacobian); the Floquet
    multipliers are the eigenvalues of the map's Jacobian at the fixed point.  ``None`` when
    Newton does not converge or a step fails."""
    z = np.asarray(guess, float)
    for _ in range(iters):
        F = _map(w, z)
        if np.isnan(F).any():
            return None
        J = np.column_stack([(_map(w, z + h * e) - _map(w, z - h * e)) / (2 * h) for e in np.eye(2)])
        if np.isnan(J).any():
            return None
        dz = np.linalg.solve(J - np.eye(2), -(F - z))
        z = z + dz
        if np.max(np.abs(dz)) < tol:
            break
    else:
        return None
    J = np.column_stack([(_map(w, z + h * e) - _map(w, z - h * e)) / (2 * h) for e in np.eye(2)])
    r = w.step(z)
    assert r.midstance_velocity is not None          # the walker's step always reports it
    return PassiveGait(kind=kind, slope=w.slope, theta=float(z[0]), thetadot=float(z[1]),
                       period=float(r.duration), multipliers=np.linalg.eigvals(J),
                       midstance_velocity=float(abs(r.midstance_velocity)))


def _point(gait: PassiveGait) -> np.ndarray:
    """The fixed point (θ*, θ'*) of ``gait``."""
    return np.array([gait.theta, gait.thetadot])


class _Branch:
    """One gait followed in the slope from ``slope`` by natural-parameter continuation in
    s = γ^(1/3), in which the gaits are close to straight lines (θ* ~ γ^(1/3) at small slopes,
    Garcia et al. 1998): a secant predictor from the last two fixed points, Newton
    (:func:`find_gait`) as the corrector, and a step sized by the corrector's last move (up to
    :data:`MAX_STEP`, :meth:`_correct`).  A corrector that fails, or that moves further than
    :data:`MAX_CORRECTION` from the prediction (towards the other gait), refuses the step; below
    :data:`MIN_STEP` the branch is lost (it ends at a fold, or its steps fail)."""

    def __init__(self, kind: str, seed: tuple[float, float], slope: float = SEED_SLOPE) -> None:
        self.kind = kind
        gait = find_gait(SimplestWalker(slope=slope), seed, kind=kind)
        self.known: list[PassiveGait] = [] if gait is None else [gait]
        self.step = FIRST_STEP

    def _predict(self, slope: float) -> np.ndarray:
        """The secant in s = γ^(1/3) through the last two fixed points, at ``slope`` (one point: itself)."""
        last = _point(self.known[-1])
        if len(self.known) < 2:
            return last
        s0, s1 = np.cbrt([k.slope for k in self.known[-2:]])
        return last + (np.cbrt(slope) - s1) / (s1 - s0) * (last - _point(self.known[-2]))

    def _correct(self, slope: float) -> tuple[PassiveGait | None, float]:
        """The fixed point at ``slope`` from the prediction (None: refused) and the factor for the
        next step: the secant's error grows with the step squared, so the step is scaled towards
        80% of :data:`MAX_CORRECTION`, at most doubled, and at least halved when refused."""
        guess = self._predict(slope)
        gait = find_gait(SimplestWalker(slope=slope), (float(guess[0]), float(guess[1])), kind=self.kind,
                         iters=CORRECTOR_ITERS)
        if gait is None:
            return None, 0.5
        if len(self.known) < 2:                      # from one point: the first, short step
            return gait, 2.0
        moved = np.max(np.abs(_point(gait) - guess)) / np.max(np.abs(_point(self.known[-1])))
        factor = 0.8 * np.sqrt(MAX_CORRECTION / max(moved, 1e-300))
        return (gait, float(min(factor, 2.0))) if moved <= MAX_CORRECTION else (None, float(min(factor, 0.5)))

    def _trial(self, slope: float) -> float:
        """The next slope towards ``slope``: one step in s = γ^(1/3), or ``slope`` itself when closer."""
        s0, s1 = np.cbrt(self.known[-1].slope), np.cbrt(slope)
        return slope if abs(s1 - s0) <= self.step else float((s0 + np.sign(s1 - s0) * self.step) ** 3)

    def _accept(self, gait: PassiveGait) -> None:
        """Keep ``gait`` and the point before it for the secant; a point closer than
        :data:`MIN_STEP` in s to the last one replaces it (such a secant would be noise)."""
        near = abs(np.cbrt(gait.slope) - np.cbrt(self.known[-1].slope)) < MIN_STEP
        self.known = [*self.known[-2:-1], gait] if near else [self.known[-1], gait]

    def to(self, slope: float) -> PassiveGait | None:
        """The gait at ``slope``, continued from the last point reached; None once the branch is
        lost (and from then on).

        Raises
        ------
        ParameterError
            When the continuation needs more than :data:`MAX_SOLVES` Newton solves (names the slope).
        """
        for _ in range(MAX_SOLVES):
            if not self.known:
                return None
            if self.known[-1].slope == slope:
                return self.known[-1]
            gait, factor = self._correct(self._trial(slope))
            self.step = min(self.step * factor, MAX_STEP)
            if gait is not None:
                self._accept(gait)
            elif self.step < MIN_STEP:
                self.known = []
        raise ConvergenceError(f"slope {slope:g}: the {self.kind} gait was not continued from γ = {SEED_SLOPE:g} "
                               f"within {MAX_SOLVES} Newton solves")


def gaits(slope: float) -> list[PassiveGait]:
    """The long-period (stable at small slopes) and short-period gaits at ``slope``, continued
    from γ = 0.009 (a slope without gaits returns an empty list).

    Parameters
    ----------
    slope : float
        The slope γ (0 < γ < π/4).

    Returns
    -------
    list of PassiveGait
        The gaits found, long-period first.

    Raises
    ------
    ParameterError
        For a slope outside (0, π/4), or when a continuation exceeds its budget of Newton solves.
    """
    SimplestWalker(slope=slope)   # validates the slope
    found = (_Branch(kind, seed).to(slope) for kind, seed in GAIT_SEEDS.items())
    return [g for g in found if g is not None]


def sweep(slopes: Any) -> list[tuple[float, PassiveGait | None, PassiveGait | None]]:
    """Both gaits along sorted slopes by one continuation pass each way from γ = 0.009:
    rows (γ, long-period or None, short-period or None)."""
    slopes = np.sort(np.asarray(slopes, float))
    found: dict[float, dict[str, PassiveGait]] = {float(g): {} for g in slopes}
    for kind, seed in GAIT_SEEDS.items():
        for part in (slopes[slopes >= SEED_SLOPE], slopes[slopes < SEED_SLOPE][::-1]):
            branch = _Branch(kind, seed)
            for gam in part:
                g = branch.to(float(gam))
                if g is None:
                    break
                found[float(gam)][kind] = g
    return [(float(g), found[float(g)].get("long-period"), found[float(g)].get("short-period"))
            for g in slopes]


def stability_limit(rows: list[tuple[float, PassiveGait | None, PassiveGait | None]],
                    iters: int = 12) -> float:
    """Slope where the long-period gait's largest |multiplier| reaches 1, by bisection between
    the last stable and the first unstable slope of a :func:`sweep` (NaN if it never does)."""
    def unstable(g: PassiveGait | None) -> bool:
        return g is None or g.largest_multiplier >= 1

    k = next((i for i, r in enumerate(rows) if unstable(r[1])), None)
    if k is None or k == 0:
        return float("nan")
    prev = rows[k - 1][1]
    assert prev is not None
    a, b, z = rows[k - 1][0], rows[k][0], (prev.theta, prev.thetadot)
    for _ in range(iters):
        m = 0.5 * (a + b)
        g = find_gait(SimplestWalker(slope=float(m)), z, kind="long-period")
        if g is None or unstable(g):
            b = m
        else:
            a, z = m, (g.theta, g.thetadot)
    return float(0.5 * (a + b))


def from_thesis_axes(v_mid: Any, x_st: Any, slope: float) -> tuple[np.ndarray, np.ndarray]:
    """Post-collision (θ, θ') from the thesis' axes of Fig. 3.7: the step size x_st = 2 sin θ⁺ of
    the heel strike and the speed |θ'| at the midstance (θ = γ) before it.  Energy
    ½θ'² + cos(θ - γ) is conserved in stance, then the transition law applies."""
    th_plus = np.arcsin(np.clip(np.asarray(x_st, float) / 2, 0, 1))
    th_minus = -th_plus
    w2 = np.asarray(v_mid, float)**2 + 2 * (1 - np.cos(th_minus - slope))
    thd_minus = -np.sqrt(w2)
    return th_plus, np.cos(2 * th_minus) * thd_minus


def to_thesis_axes(theta: Any, thetadot: Any, slope: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`from_thesis_axes`: (|θ'| at the previous midstance, step size)."""
    th_minus = -np.asarray(theta, float)
    thd_minus = np.asarray(thetadot, float) / np.cos(2 * th_minus)
    v2 = thd_minus**2 - 2 * (1 - np.cos(th_minus - slope))
    return np.sqrt(np.maximum(v2, 0)), 2 * np.sin(np.asarray(theta, float))
