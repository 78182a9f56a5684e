"""Periodic gaits of the passive simplest walker: fixed points of its step map by Newton, Floquet
multipliers, continuation in the slope, the slope where the one-step gait loses stability, and
the change of coordinates to the thesis' axes of Fig. 3.7 (thesis Sec. 3.3, App. A)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..results import Result
from .simplest_walker import SimplestWalker

__all__ = ["PassiveGait", "find_gait", "gaits", "sweep", "stability_limit", "from_thesis_axes",
           "to_thesis_axes", "GAIT_SEEDS"]

GAIT_SEEDS = {"long-period": (0.2, -0.2), "short-period": (0.194, -0.2035)}
"""Starting guesses (θ, θ') of Newton at γ = 0.009, from which the gaits are continued."""
SEED_SLOPE = 0.009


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


def gaits(slope: float) -> list[PassiveGait]:
    """The long-period (stable at small slopes) and short-period gaits at ``slope``, continued
    from γ = 0.009 (a slope without gaits returns an empty list)."""
    SimplestWalker(slope=slope)   # validates the slope
    out = []
    for kind, seed in GAIT_SEEDS.items():
        z = seed
        path = np.linspace(SEED_SLOPE, slope, max(2, int(abs(slope - SEED_SLOPE) / 0.0005) + 2))
        g = None
        for gam in path:
            g = find_gait(SimplestWalker(slope=float(gam)), z, kind=kind)
            if g is None:
                break
            z = (g.theta, g.thetadot)
        if g is not None:
            out.append(g)
    return out


def sweep(slopes: Any) -> list[tuple[float, PassiveGait | None, PassiveGait | None]]:
    """Both gaits along sorted slopes by one continuation pass each way from γ = 0.009:
    rows (γ, long-period or None, short-period or None)."""
    slopes = np.sort(np.asarray(slopes, float))
    found: dict[float, dict[str, PassiveGait]] = {float(g): {} for g in slopes}
    for kind, seed in GAIT_SEEDS.items():
        for part in (slopes[slopes >= SEED_SLOPE], slopes[slopes < SEED_SLOPE][::-1]):
            z: tuple[float, float] | None = seed
            last = SEED_SLOPE
            for gam in part:
                if z is None:
                    break
                g = None
                # small continuation steps between far-apart slopes
                for mid in np.linspace(last, gam, max(2, int(abs(gam - last) / 0.0005) + 2))[1:]:
                    g = find_gait(SimplestWalker(slope=float(mid)), z, kind=kind)
                    z = None if g is None else (g.theta, g.thetadot)
                    if z is None:
                        break
                last = float(gam)
                if z is not None and g is not None:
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
