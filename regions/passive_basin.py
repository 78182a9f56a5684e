"""The basin of attraction of the passive simplest walker's stable gait on a grid of the thesis'
axes of Fig. 3.7 (velocity at the previous midstance, step size), by the vectorised step map."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import ParameterError, check_int
from ..models.simplest_walker import SimplestWalker
from ..models.walker_gaits import PassiveGait, from_thesis_axes, gaits
from ..results import Result

__all__ = ["PassiveBasin", "passive_basin"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class PassiveBasin(Result):
    """States of the grid ``v_axis`` x ``x_axis`` (thesis axes) that reach ``gait`` within
    ``tol`` after ``steps`` steps without falling (``basin``) and that do not fall within
    ``steps`` steps (``survives``, a finite-step viable set)."""

    slope: float
    gait: PassiveGait
    v_axis: np.ndarray
    x_axis: np.ndarray
    basin: np.ndarray
    survives: np.ndarray
    steps: int
    tol: float
    dt: float

    @property
    def cell(self) -> float:
        return float((self.v_axis[1] - self.v_axis[0]) * (self.x_axis[1] - self.x_axis[0]))

    @property
    def area(self) -> float:
        """Area of the basin in the thesis' axes (cells counted)."""
        return float(self.basin.sum() * self.cell)

    @property
    def viable_area(self) -> float:
        """Area of the states that survive ``steps`` steps."""
        return float(self.survives.sum() * self.cell)

    def plot(self, ax: Any = None) -> Any:
        """The basin (red) over the grid in the thesis' axes; returns the Axes."""
        from .plotting import axes_or_new
        ax = axes_or_new(ax)
        V, X = np.meshgrid(self.v_axis, self.x_axis, indexing="ij")
        ax.contourf(V, X, self.basin.astype(float), levels=[0.5, 1.5], colors=["C3"])
        ax.set_xlabel("velocity at the previous midstance")
        ax.set_ylabel(r"step size $x_{st}$")
        ax.set_title(f"simplest walker basin, slope {self.slope:g}")
        return ax


def passive_basin(slope: float, gait: PassiveGait | None = None, *, resolution: int = 61,
                  steps: int = 40, tol: float = 1e-3, dt: float = 0.01,
                  v_axis: Any = None, x_axis: Any = None) -> PassiveBasin:
    """The basin of ``gait`` (default: the stable gait at ``slope``) on a ``resolution`` x
    ``resolution`` grid of the thesis' axes (default ranges scaled to the gait: velocity up to
    6 v* + 0.05, step size up to 2.5 x*): iterate the vectorised step map ``steps`` times; a
    state is in the basin if it never falls and ends within ``tol`` of the fixed point.

    Parameters
    ----------
    slope : float
        The slope γ (0 < γ < π/4).
    gait : PassiveGait, optional
        The gait whose basin is computed.
    resolution : int
        Grid points per axis.
    steps : int
        Steps simulated from every grid state.
    tol : float
        Distance to the fixed point (max-norm in (θ, θ')) that counts as attracted.
    dt : float
        Step of the vectorised RK4 integrator.
    v_axis, x_axis : array_like, optional
        The grid's axes, overriding the default ranges.

    Returns
    -------
    PassiveBasin

    Raises
    ------
    ParameterError
        For a bad slope, resolution < 3, steps < 1, or a slope without a stable gait when no
        ``gait`` is given.
    """
    resolution, steps = check_int("resolution", resolution, 3), check_int("steps", steps, 1)
    w = SimplestWalker(slope=slope)
    if gait is None:
        stable = [g for g in gaits(slope) if g.stable]
        if not stable:
            raise ParameterError(f"no stable one-step gait at slope {slope:g}", parameter='slope')
        gait = stable[0]
    v_star, x_star = gait.midstance_velocity, 2 * np.sin(gait.theta)
    v_axis = np.linspace(0, min(1.0, 6 * v_star + 0.05), resolution) if v_axis is None else np.asarray(v_axis, float)
    x_axis = np.linspace(0, min(2.0, 2.5 * x_star), resolution) if x_axis is None else np.asarray(x_axis, float)
    V, X = np.meshgrid(v_axis, x_axis, indexing="ij")
    th, thd = from_thesis_axes(V, X, slope)
    z = np.stack([th.ravel(), thd.ravel()])
    alive = np.isfinite(z).all(0)
    for _ in range(steps):
        idx = np.flatnonzero(alive)
        if len(idx) == 0:
            break
        r = w.step(z[:, idx].T, method="rk4", dt=dt)
        z[:, idx] = r.next_state.T
        alive[idx[~r.ok]] = False
    z_star = np.array([gait.theta, gait.thetadot])
    near = alive & (np.max(np.abs(z - z_star[:, None]), axis=0) < tol)
    return PassiveBasin(slope=float(slope), gait=gait, v_axis=v_axis, x_axis=x_axis,
                        basin=near.reshape(V.shape), survives=alive.reshape(V.shape), steps=steps,
                        tol=float(tol), dt=float(dt))
