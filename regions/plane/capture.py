"""Koolen et al.'s N-step capture regions of the 3D point-foot LIP on the ground (IJRR 2012, as
cited in thesis Sec. 5.1; capture regions as slices of extended controllable regions, Sec. 2.6.5).

Non-dimensional: ω = 1, lengths in units of the CoM height.  The state at the start of a stance
is the instantaneous capture point (ICP) ``r`` relative to the stance foot, a vector on the
ground; during the stance ṙ = r, so r(t) = r0 e^t.  A step to the foothold ``f`` (relative to
the stance foot, |f| <= ``step_max`` = l, Koolen's l_max) after the stance time t >= ``t_min``
(their Δt_s) leaves the new state r1 = r0 e^t − f.

**The 2D capture sets are disks, |r| <= d_N, with the 1D radii** d_N = (d_{N−1} + l) e^{−t_min},
d_0 = 0 (:func:`gaitsynth.models.capture_radius`).  By induction: C_0 = {0}; if C_{N−1} is the
disk of radius d_{N−1}, then r ∈ C_N iff some t >= t_min and |f| <= l give |r e^t − f| <= d_{N−1},
i.e. iff the distance from r e^t to the disk |f| <= l, which is max(0, |r| e^t − l) (attained by
the radial step f = l r/|r|), is at most d_{N−1} for some t.  That distance grows with t, so
the earliest step is best and r ∈ C_N iff |r| e^{t_min} − l <= d_{N−1}, i.e. |r| <= d_N.  The
radial step at t_min is optimal: any other step leaves a larger |r1|, and |r| follows the 1D map
of :class:`gaitsynth.models.LIPCapture` with s = l.  The sets are nested (d_N grows with N) and
d_∞ = l / (e^{t_min} − 1).

**The N-step capture region** (Koolen's definition: the footholds of the next step after which
the state is (N−1)-step capturable) of the initial state r0 is therefore

    A_N = {f : |f| <= l and |r0 e^t − f| <= d_{N−1} for some t >= t_min},

the disk of reachable footholds intersected with the d_{N−1}-neighbourhood of the ICP's ray
{r0 e^t : t >= t_min} (for r0 = 0: of the point 0).  A_1 is the segment of the ray inside the
disk (zero area; the point 0 for r0 = 0); A_∞ uses d_∞.  The problem is rotationally symmetric, so only |r0| matters:
the ray points along +x here.

The areas are exact: per foothold abscissa x the region is the chord |y| <= w(x) =
min(√(l² − x²), h(x)), h the half-width of the neighbourhood (a circle of radius d_{N−1}
about the ray's start, then the strip |y| <= d_{N−1}).  Between the points where a piece
starts or ends or two pieces cross (x0 = r0 e^{t_min}, √(l² − d²), the radical line of the two
circles, the domain's ends) w is one arc or constant, whose integral has a closed form; the
area is the sum of those integrals (no quadrature; the tests check it against
``scipy.integrate.quad`` to 1e-10 and against :func:`capture_areas_grid`).

:func:`capture_areas_grid` is the independent check: footholds on a grid of cells, the stance
time minimised over a grid of t, and the state after the step followed through the capture
recursion by simulation (the greedy radial step at t_min, its count of steps to reach r = 0);
the cells counted give the areas.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from ...errors import ParameterError, check_int
from ...models.base import check_limit
from ...results import Result

__all__ = ["CaptureRegions3D", "capture_regions_3d", "GridCaptureAreas", "capture_areas_grid"]

N_MAX_LIMIT = 1000
"""The largest ``n_max`` accepted."""

def _validate(r0: float, step_max: float, t_min: float, n_max: int) -> tuple[float, float, float, int]:
    r0 = check_limit("r0", r0, low=0.0, allow_inf=False)
    step_max = check_limit("step_max", step_max, low=0.0, strict=True, allow_inf=False)
    t_min = check_limit("t_min", t_min, low=0.0, strict=True, allow_inf=False)
    return r0, step_max, t_min, check_int("n_max", n_max, 1, N_MAX_LIMIT)


def _radii(n_max: int, step_max: float, t_min: float) -> tuple[np.ndarray, float]:
    """d_0 .. d_{n_max} and d_∞ in the form l (1 − e^{−N t}) / (e^t − 1) (expm1: exact for small t)."""
    em = math.expm1(t_min) if t_min < 700 else math.inf
    d_inf = step_max / em
    n = np.arange(n_max + 1, dtype=float)
    return d_inf * -np.expm1(-n * t_min), d_inf


def _steps_needed(r0: float, radii: np.ndarray, d_inf: float, t_min: float) -> int:
    """The fewest N with r0 <= d_N (0 for r0 = 0; -1 where none: r0 >= d_∞, r0 > 0)."""
    if r0 == 0.0:
        return 0
    if not r0 < d_inf:
        return -1
    hit = np.nonzero(radii >= r0)[0]
    if len(hit):
        return int(hit[0])
    n = max(1, math.ceil(-math.log1p(-r0 / d_inf) / t_min))  # 1 − e^{−N t} >= r0/d_∞, beyond n_max
    while d_inf * -math.expm1(-n * t_min) < r0:
        n += 1
    while n > 1 and d_inf * -math.expm1(-(n - 1) * t_min) >= r0:
        n -= 1
    return n


def _arc(R: float, c: float, x: float) -> float:
    """∫ √(R² − (x − c)²) dx: (u √(R² − u²) + R² asin(u / R)) / 2, u = x − c clipped to [−R, R]."""
    u = min(max(x - c, -R), R)
    return 0.5 * (u * math.sqrt(max(R * R - u * u, 0.0)) + R * R * math.asin(u / R)) if R > 0 else 0.0


def _piece(x: float, lm: float, x0: float, x1: float, d: float) -> tuple[str, float]:
    """Which profile is the smaller half-width at abscissa x: ("disk", 0), ("strip", 0), or
    ("cap", c) for the circle of radius d about (c, 0)."""
    disk = math.sqrt(max(lm * lm - x * x, 0.0))
    c = x0 if x < x0 else x1 if x > x1 else None
    h = d if c is None else math.sqrt(max(d * d - (x - c) ** 2, 0.0))
    if disk <= h:
        return "disk", 0.0
    return ("strip", 0.0) if c is None else ("cap", c)


def _area(lm: float, x0: float, x1: float, d: float) -> float:
    """Exact area of {|f| <= l} ∩ {dist(f, [x0, x1] × {0}) <= d} (0 <= x0 <= x1 <= inf)."""
    if d <= 0.0:
        return 0.0
    if d >= lm + x0:                  # the disk of radius d about (x0, 0) holds the whole disk |f| <= lm
        return math.pi * lm * lm
    a, b = max(-lm, x0 - d), min(lm, x1 + d)
    if not a < b:
        return 0.0
    cuts = {a, b, x0, x1}
    if d < lm:
        cuts.add(math.sqrt(lm * lm - d * d))
    for c in (x0, x1):               # the radical line of |f| = lm and |f − (c, 0)| = d
        if 0.0 < c < math.inf:
            cuts.add((lm * lm - d * d + c * c) / (2 * c))
    pts = sorted(p for p in cuts if a <= p <= b)
    total = 0.0
    for p, q in zip(pts[:-1], pts[1:]):
        if not q > p:
            continue
        kind, c = _piece(0.5 * (p + q), lm, x0, x1, d)
        if kind == "disk":
            total += _arc(lm, 0.0, q) - _arc(lm, 0.0, p)
        elif kind == "strip":
            total += d * (q - p)
        else:
            total += _arc(d, c, q) - _arc(d, c, p)
    return 2.0 * total


@dataclasses.dataclass(frozen=True, kw_only=True)
class CaptureRegions3D(Result):
    """Koolen et al.'s N-step capture regions A_N of the 3D point-foot LIP for one initial state
    (module docstring), with their exact areas.

    ``r0`` is |r0|, the initial capture point's distance from the stance foot (the regions are
    drawn with it on the +x axis); ``radii`` d_0 .. d_{n_max} and ``d_inf`` the radii of the
    2D N-step capture sets; ``areas[N − 1]`` = μ(A_N) for N = 1 .. n_max and ``area_inf`` =
    μ(A_∞); ``a1_length`` the length of the segment A_1; ``two_step_ratio`` μ(A_2)/μ(A_∞) (NaN
    where μ(A_∞) = 0, with ``note`` saying why); ``capturable``: r0 can be brought to a stop in
    finitely many steps (r0 < d_∞, or r0 = 0); ``steps_needed`` the fewest steps that do (0:
    already captured, -1: none).
    """

    r0: float
    step_max: float
    t_min: float
    n_max: int
    radii: np.ndarray
    d_inf: float
    areas: np.ndarray
    area_inf: float
    a1_length: float
    two_step_ratio: float
    capturable: bool
    steps_needed: int
    note: str

    @property
    def x0(self) -> float:
        """Where the ICP is at the earliest touchdown, r0 e^{t_min} (inf beyond float range)."""
        return self.r0 * math.exp(self.t_min) if self.t_min < 700 or self.r0 == 0 else math.inf

    @property
    def disk_area(self) -> float:
        """The area π step_max² of the reachable footholds."""
        return math.pi * self.step_max ** 2

    def area(self, n: float) -> float:
        """μ(A_n) for n = 1 .. n_max or ``math.inf``."""
        if n == math.inf:
            return self.area_inf
        if not (float(n).is_integer() and 1 <= n <= self.n_max):
            raise ParameterError(f"n must be an integer in 1..{self.n_max} or inf, got {n!r}",
                                 parameter='n', allowed=f'an integer in 1..{self.n_max} or inf')
        return float(self.areas[int(n) - 1])

    @property
    def ratios(self) -> np.ndarray:
        """μ(A_N)/μ(A_∞) for N = 1 .. n_max (NaN where μ(A_∞) = 0)."""
        if not self.area_inf > 0:
            return np.full(self.n_max, np.nan)
        return self.areas / self.area_inf

    def _radius(self, n: float) -> float:
        """d_{n−1}, the neighbourhood radius of A_n."""
        if n == math.inf:
            return self.d_inf
        if not (float(n).is_integer() and 1 <= n <= self.n_max):
            raise ParameterError(f"n must be an integer in 1..{self.n_max} or inf, got {n!r}",
                                 parameter='n', allowed=f'an integer in 1..{self.n_max} or inf')
        return float(self.radii[int(n) - 1])

    def _spine(self) -> tuple[float, float]:
        return (0.0, 0.0) if self.r0 == 0 else (self.x0, math.inf)

    def half_width(self, n: float, x: Any) -> np.ndarray:
        """The half-width w(x) of A_n at the abscissae ``x`` (A_n = {(x, y): |y| <= w(x)}; -1
        where the line x = const misses A_n, 0 where it touches it in a point)."""
        x = np.asarray(x, dtype=float)
        d, lm = self._radius(n), self.step_max
        x0, x1 = self._spine()
        disk = np.sqrt(np.clip(lm * lm - x * x, 0.0, None))
        gap = np.where(x < x0, x0 - x, np.where(x > x1, x - x1, 0.0))
        h = np.sqrt(np.clip(d * d - gap * gap, 0.0, None))
        inside = (np.abs(x) <= lm) & (gap <= d)
        return np.where(inside, np.minimum(disk, h), -1.0)

    def check(self) -> list[str]:
        """Failed invariants (empty when all hold): areas nested and within the disk, the ratio
        and the flags consistent."""
        out = []
        a = np.r_[self.areas, self.area_inf]
        tol = 1e-12 * max(1.0, self.disk_area)
        if np.any(np.diff(a) < -tol):
            out.append("areas not nested: μ(A_N) decreases with N")
        if a.min() < 0 or a.max() > self.disk_area + tol:
            out.append("an area outside [0, π step_max²]")
        if self.areas[0] != 0.0:
            out.append("A_1 has a positive area")
        if self.capturable != (self.area_inf > 0 or self.r0 == 0):
            out.append("capturable disagrees with μ(A_∞) > 0")
        two = _area(self.step_max, *self._spine(), float(self.radii[1])) if self.capturable else 0.0
        if not (math.isclose(self.two_step_ratio, two / self.area_inf, rel_tol=1e-12) if self.area_inf > 0
                else math.isnan(self.two_step_ratio)):
            out.append("two_step_ratio is not μ(A_2)/μ(A_∞)")
        return out

    def plot(self, ax: Any = None, ns: Any = None) -> Any:
        """The nested regions on the ground: A_∞ (lightest) to A_2 (darkest) filled, A_1 (a segment)
        as a thick line, the disk of reachable footholds (dashed), the ICP's path r0 e^t (dotted
        for t < t_min, solid after), the stance foot and the initial ICP; returns the Axes.

        ``ns``: the N to draw (default 2 .. n_max, and ∞)."""
        import matplotlib.pyplot as plt

        from ..plotting import axes_or_new
        ax = axes_or_new(ax, figsize=(7.6, 4.8))
        lm = self.step_max
        wanted = range(2, self.n_max + 1) if ns is None else ns
        levels = sorted({int(n) for n in wanted if n != math.inf and 2 <= n <= self.n_max})
        full = [n for n in levels if self.area_inf > 0 and self.area(n) >= self.area_inf * (1 - 1e-12)]
        levels = [n for n in levels if n not in full]
        x = np.linspace(-lm, lm, 801)
        cmap = plt.get_cmap("Blues")
        same = f" (= $A_{{{full[0]}}}$" + (", ..." if len(full) > 1 else "") + ")" if full else ""
        draw: list[tuple[float, str]] = [(math.inf, r"$A_\infty$" + same)] + [(n, f"$A_{{{n}}}$") for n in reversed(levels)]
        for k, (n, label) in enumerate(draw):
            w = self.half_width(n, x)
            if not np.any(w > 0):
                continue
            text = (f"{label}: area {self.area_inf:.3g}" if n == math.inf else
                    f"{label}: {self.area(n) / self.area_inf:.0%} of " + r"$A_\infty$")
            ax.fill_between(x, -w, w, where=w >= 0, color=cmap(0.2 + 0.7 * k / max(1, len(draw) - 1)), lw=0, label=text)
        if self.a1_length > 0:
            ax.plot([self.x0, lm], [0, 0], color="C3", lw=3, label=r"$A_1$ (a segment)")
        t = np.linspace(0, 2 * math.pi, 361)
        ax.plot(lm * np.cos(t), lm * np.sin(t), "k--", lw=0.9, label=f"|f| <= step_max = {lm:g}")
        if self.r0 > 0:
            x0 = self.x0
            end = max(lm, x0) + 0.3 * lm
            ax.plot([self.r0, min(x0, end)], [0, 0], "k:", lw=1)
            if x0 < end:
                ax.plot([x0, end], [0, 0], "k-", lw=1, label=r"ICP path $r_0 e^t$, $t \geq t_{min}$")
                ax.annotate("", xy=(end, 0), xytext=(end - 0.05 * lm, 0), arrowprops={"arrowstyle": "->", "lw": 1})
                ax.plot([x0], [0], "ko", ms=4, mfc="w", label=r"ICP at $t_{min}$: $r_0 e^{t_{min}}$")
        ax.plot([0], [0], "ks", ms=6, label="stance foot")
        ax.plot([self.r0], [0], "kx", ms=7, label=f"initial ICP r0 = {self.r0:g}")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("foothold x (along the initial capture point)")
        ax.set_ylabel("foothold y")
        ax.set_title(f"3D point-foot LIP capture regions, step_max {lm:g}, t_min {self.t_min:g}", fontsize=9)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
        return ax


def capture_regions_3d(r0: float = 0.76, *, step_max: float = 0.8, t_min: float = 0.3,
                       n_max: int = 8) -> CaptureRegions3D:
    """Koolen et al.'s N-step capture regions of the 3D point-foot LIP for the initial capture
    point ``r0``, with their exact areas (thesis Sec. 2.6.5, 5.1; the module docstring has the
    derivation).

    A_N is the set of footholds f of the next step with |f| <= ``step_max`` after which the state
    is (N−1)-step capturable: |r0 e^t − f| <= d_{N−1} for some stance time t >= ``t_min``.  The
    default ``r0`` = 0.76 is the state the thesis cites from Koolen et al. (non-dimensional speed
    0.76), read as the CoM above the stance foot moving at 0.76, so that the capture point is
    r0 = x + ẋ/ω = 0.76 from the foot.

    Parameters
    ----------
    r0 : float
        The initial capture point's distance from the stance foot, >= 0 (ω = 1, lengths in CoM
        heights; only the distance matters, the regions turn with its direction).
    step_max : float
        The longest step, Koolen's l_max, > 0.
    t_min : float
        The shortest stance time, Koolen's Δt_s, > 0.
    n_max : int
        The largest finite N computed, 1..1000.

    Returns
    -------
    CaptureRegions3D
        The areas μ(A_1) .. μ(A_{n_max}) and μ(A_∞), μ(A_2)/μ(A_∞), the radii d_N, whether and
        in how many steps r0 is capturable; ``plot()`` draws the regions.  An initial state that
        cannot be captured gives zero areas and a NaN ratio, with ``capturable`` False and a
        ``note``.

    Raises
    ------
    ParameterError
        For ``r0`` negative, NaN or infinite, ``step_max`` or ``t_min`` not positive and finite,
        or ``n_max`` not an integer in 1..1000 (the message names the parameter and its range).
    """
    r0, step_max, t_min, n_max = _validate(r0, step_max, t_min, n_max)
    radii, d_inf = _radii(max(n_max, 2), step_max, t_min)
    steps = _steps_needed(r0, radii, d_inf, t_min)
    capturable = steps >= 0
    note = ""
    if r0 > 0 and capturable:
        x0 = r0 * math.exp(t_min)
        spine = (x0, math.inf)
        a1 = max(0.0, step_max - x0)
    elif r0 == 0:
        spine, a1 = (0.0, 0.0), 0.0
    else:
        spine, a1 = (math.inf, math.inf), 0.0
        note = (f"not capturable: r0 = {r0:g} >= d_∞ = {d_inf:.6g} (step_max / (e^t_min − 1)); every capture "
                "region is empty and the ratio undefined")
    if capturable:
        area = [_area(step_max, *spine, float(d)) for d in radii[:-1]]
        area_inf = _area(step_max, *spine, d_inf)
    else:
        area, area_inf = [0.0] * len(radii[:-1]), 0.0
    if capturable and not area_inf > 0:
        note = f"μ(A_∞) = 0 (d_∞ = {d_inf:.3g} underflows at t_min = {t_min:g}); the ratio is undefined"
    ratio = area[1] / area_inf if area_inf > 0 else math.nan
    return CaptureRegions3D(r0=r0, step_max=step_max, t_min=t_min, n_max=n_max, radii=radii[:n_max + 1].copy(),
                            d_inf=d_inf, areas=np.array(area[:n_max]), area_inf=area_inf, a1_length=a1,
                            two_step_ratio=ratio, capturable=capturable, steps_needed=steps, note=note)


# -- the independent check: cells counted -----------------------------------------------------------
@dataclasses.dataclass(frozen=True, kw_only=True)
class GridCaptureAreas(Result):
    """The capture regions' areas by :func:`capture_areas_grid`: ``areas[N − 1]`` ≈ μ(A_N),
    ``area_inf`` ≈ μ(A_∞), from ``cells`` foothold cells of side ``cell`` and ``ray_samples``
    stance times; ``undecided``: cells whose simulated recursion neither reached r = 0 nor
    started to grow within ``max_steps`` steps (counted as not capturable)."""

    r0: float
    step_max: float
    t_min: float
    n_max: int
    cell: float
    cells: int
    ray_samples: int
    max_steps: int
    areas: np.ndarray
    area_inf: float
    undecided: int
    seconds: float


GRID_HEADING = (math.sqrt(5) - 1) / 2
"""The direction (radians from the grid's x axis) of r0 in :func:`capture_areas_grid`: no edge of a
region lies along the grid's rows or columns (an aligned straight edge would make the count err
by up to a row of cells)."""


def _ray_distance2(f: np.ndarray, r0: float, step_max: float, t_min: float, spacing: float) -> tuple[np.ndarray, int]:
    """min over a grid of stance times t >= t_min of |r0 e^t u − f|², u the unit vector at
    :data:`GRID_HEADING`, per foothold f (rows of ``f``), and the number of times sampled."""
    if r0 == 0.0:
        return np.einsum("ij,ij->i", f, f), 1
    u = np.array([math.cos(GRID_HEADING), math.sin(GRID_HEADING)])
    along, across = f @ u, f @ np.array([-u[1], u[0]])
    # the ICP passes every foothold's projection (|f| <= step_max) by e^t = step_max / r0; half a
    # unit of t more is margin: later points are farther from every foothold
    t_hi = max(t_min, math.log(step_max / r0)) + 0.5
    s_hi = r0 * math.exp(t_hi)
    nt = min(400_000, max(2, math.ceil((t_hi - t_min) * s_hi / spacing) + 1))
    s = r0 * np.exp(np.linspace(t_min, t_hi, nt))
    # the nearest of the sorted samples is the grid's minimiser of |s_k − along|
    k = np.clip(np.searchsorted(s, along), 1, nt - 1)
    gap = np.minimum(np.abs(s[k - 1] - along), np.abs(s[k] - along))
    gap = np.where(along <= s[0], s[0] - along, gap)
    return gap * gap + across * across, nt


def capture_areas_grid(r0: float = 0.76, *, step_max: float = 0.8, t_min: float = 0.3, n_max: int = 8,
                       cell: float = 2e-3) -> GridCaptureAreas:
    """The areas of :func:`capture_regions_3d` by brute force, independent of its geometry: the
    square |x|, |y| <= ``step_max`` cut into cells of side about ``cell``, r0 pointing at
    :data:`GRID_HEADING` (the regions turn with it); per cell centre f inside the disk
    |f| <= step_max, the state after the step, |r0 e^t − f|, minimised over a grid of stance
    times t >= t_min (spacing of the ICP's path <= cell/8), is followed through
    the capture recursion by simulation, r -> max(0, r e^{t_min} − step_max) (the radial step at
    the earliest time, optimal by the module docstring's argument), counting the steps to r = 0;
    A_N holds the cells that need at most N − 1 more steps, A_∞ those that reach 0 at all.  A
    recursion that grows is never captured (the map is increasing), one that has neither
    reached 0 nor grown after ``max_steps`` = 50/t_min + 10 steps counts as ``undecided``.

    Parameters
    ----------
    r0 : float
        The initial capture point's distance from the stance foot, >= 0.
    step_max : float
        The longest step, > 0.
    t_min : float
        The shortest stance time, in [0.01, 100].
    n_max : int
        The largest finite N, 1..1000.
    cell : float
        The cell side, at least step_max / 2000 and at most step_max / 10.

    Returns
    -------
    GridCaptureAreas

    Raises
    ------
    ParameterError
        For an argument outside its range (the message names it).
    """
    r0, step_max, t_min, n_max = _validate(r0, step_max, t_min, n_max)
    if not 0.01 <= t_min <= 100:
        raise ParameterError(f"t_min must be in [0.01, 100] for the grid count, got {t_min!r}",
                             parameter='t_min', allowed='in [0.01, 100] for the grid count')
    cell = check_limit("cell", cell, low=0.0, strict=True, allow_inf=False)
    if not step_max / 2000 <= cell <= step_max / 10:
        raise ParameterError(f"cell must be in [step_max/2000, step_max/10] = [{step_max / 2000:g}, {step_max / 10:g}], "
                             f"got {cell!r}",
                             parameter='cell', allowed=f'in [step_max/2000, step_max/10] = [{step_max / 2000:g}, {step_max / 10:g}]')
    t0 = time.perf_counter()
    n = math.ceil(2 * step_max / cell)
    h = 2 * step_max / n
    axis = -step_max + (np.arange(n) + 0.5) * h
    X, Y = np.meshgrid(axis, axis, indexing="ij")
    inside = X * X + Y * Y <= step_max * step_max
    d2, nt = _ray_distance2(np.c_[X[inside], Y[inside]], r0, step_max, t_min, h / 8)
    rho = np.sqrt(d2)
    steps = np.full(rho.shape, -1, dtype=np.int64)      # -1: never captured
    grow = math.exp(t_min)
    max_steps = math.ceil(50 / t_min) + 10
    active = np.arange(len(rho))
    r = rho.copy()
    for k in range(max_steps + 1):
        done = r == 0.0
        steps[active[done]] = k
        nxt = np.maximum(0.0, r * grow - step_max)
        keep = ~done & ~(nxt > r)                        # a growing recursion grows for ever
        active, r = active[keep], nxt[keep]
        if not len(active):
            break
    undecided = len(active)
    area = h * h
    areas = np.array([float(np.count_nonzero((steps >= 0) & (steps <= N - 1))) * area for N in range(1, n_max + 1)])
    return GridCaptureAreas(r0=r0, step_max=step_max, t_min=t_min, n_max=n_max, cell=h, cells=int(inside.sum()),
                            ray_samples=nt, max_steps=max_steps, areas=areas,
                            area_inf=float(np.count_nonzero(steps >= 0)) * area, undecided=undecided,
                            seconds=time.perf_counter() - t0)
