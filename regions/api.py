"""The region functions of the public API: C_n, V_n and Ĉ_n of a model with a one-dimensional
state by either engine, and the n-step regions of the 3D IP in the (γ0, v0) plane."""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from typing import Any, Literal

import numpy as np

from ..errors import ParameterError, check_int
from ..models import StepModel
from ..models.checks import require_step_model
from ..models.ip3d import IP3D
from ..models.noise import Noise
from ..models.uncontrolled import Uncontrolled
from .grid import GridSettings, TransitionTable, bands_from_mask, grid_sequence
from .nlp import NLPSettings
from .one_step import Domain, make_domain
from .plane.grid import GRID_COMPILE_HORIZON, PlaneGrid, PlaneRegions, checked_ends, controllable_plane, membership
from .plane.multistep import GUESS_GAITS, Goal, StepTimeBounds
from .probe import ProbeSettings
from .robust_grid import RobustTable, robust_grid_sets
from .sequences import Kind, RegionEngine, RegionSequence, RegionSettings, check_target, select_controls
from .sets import IntervalSet

__all__ = ["as_target", "controllable", "viable", "strict", "plane_regions"]

Engine = Literal["nlp", "grid"]


def as_target(target: Any) -> IntervalSet:
    """A target as a set: a float ``v`` (the point {v}), a ``(lo, hi)`` pair, a list of pairs (a
    union) or an :class:`IntervalSet`.

    Parameters
    ----------
    target : float, (lo, hi), list of (lo, hi) or IntervalSet
        The target in any of these forms.

    Returns
    -------
    IntervalSet

    Raises
    ------
    ParameterError
        For NaN, an empty set, or a pair with lo > hi.
    """
    if isinstance(target, IntervalSet):
        out = target
    else:
        try:
            arr = np.asarray(target, float)
        except (TypeError, ValueError):
            raise ParameterError(f"target must be a number, a (lo, hi) pair or an IntervalSet; got {target!r}",
                                 parameter='target', allowed='a number, a (lo, hi) pair or an IntervalSet') from None
        if arr.ndim == 0:
            arr = np.array([[arr, arr]])
        elif arr.ndim == 1 and arr.shape == (2,):
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) == 0:
            raise ParameterError(f"target must be a number, a (lo, hi) pair or a list of pairs; got {target!r}",
                                 parameter='target', allowed='a number, a (lo, hi) pair or a list of pairs')
        if np.isnan(arr).any():
            raise ParameterError("target must not contain NaN", parameter='target', allowed='not contain NaN')
        if np.any(arr[:, 0] > arr[:, 1]):
            raise ParameterError(f"target intervals must have lo <= hi; got {arr.tolist()}", parameter='target', allowed='have lo <= hi')
        out = IntervalSet(arr)
    if out.is_empty:
        raise ParameterError("target must not be empty", parameter='target', allowed='not be empty')
    return out


def _settings(n_max: int | Literal["auto"], resolution: int, tol: float, state_max: float | None,
              nlp: NLPSettings | None = None, probe: ProbeSettings | None = None) -> RegionSettings:
    n_max = n_max if isinstance(n_max, str) and n_max == "auto" else check_int("n_max", n_max, 1, note=" or 'auto'")
    resolution = check_int("resolution", resolution, 3)
    if state_max is not None and not (math.isfinite(state_max) and state_max > 0):
        raise ParameterError(f"state_max must be a finite number > 0, got {state_max!r}", parameter='state_max', allowed='a finite number > 0')
    return RegionSettings(n_max=n_max, resolution=resolution, tol=tol, state_max=state_max,
                          nlp=nlp or NLPSettings(), probe=probe or ProbeSettings())


def _checked(seq: RegionSequence) -> RegionSequence:
    for message in seq.check():
        warnings.warn(f"region invariant failed: {message}", RuntimeWarning, stacklevel=3)
    return seq


def _grid_sequence(model: StepModel, kind: Kind, target: IntervalSet | None, n_max: int,
                   resolution: int, state_max: float | None, grid: GridSettings | None,
                   controls: tuple[str, ...] | None, noise: Noise | None = None) -> RegionSequence:
    """A sequence by the brute-force grid engine, in the same form as the NLP engine's; robust
    to ``noise`` through :class:`~gaitsynth.regions.robust_grid.RobustTable`."""
    gs = grid or GridSettings(state_points=resolution, state_max=state_max)
    names = controls or model.control_names
    t0 = time.perf_counter()
    if noise is None:
        table = TransitionTable.build(model, gs)
        g = grid_sequence(table, kind, target, n_max=n_max)
        axis = table.state_axes[0]
        sets = [g.interval_set(n) for n in range(len(g.sets))]
        extended = {c: [None if g.extended[c][n] is None else g.extended_region(c, n)
                        for n in range(len(g.sets))] for c in names}
        conv, n_transitions, rate = g.converged_at, table.n_transitions, table.transitions_per_second
    else:
        if kind == "strict":
            raise ParameterError("strict regions are not defined under noise (use controllable with a band)", parameter='strict')
        robust = RobustTable.build(model, noise, gs)
        masks, feasible, conv = robust_grid_sets(robust, noise, kind, target, n_max=n_max)
        axis = robust.state_axis
        sets = [IntervalSet.from_mask(axis, m) for m in masks]
        extended = {}
        for c in names:
            j = model.control_names.index(c)
            others = tuple(1 + d for d in range(len(model.control_names)) if d != j)
            extended[c] = [None] + [bands_from_mask(axis, robust.control_axes[j],
                                                    np.asarray(f.any(axis=others)) if others else f, c)
                                    for f in feasible]
        n_transitions = int(robust.successor.size)
        rate = n_transitions / robust.seconds if robust.seconds > 0 else math.inf
    if kind == "controllable" and target is not None:
        sets[0] = target
    base = make_domain(model, max(3, len(axis)), state_max)
    domain = Domain(axis, float(axis[0]), float(axis[-1]), base.control_lo, base.control_hi,
                    base.seed_hi, base.event_lo, base.event_hi)
    log = {"engine": "grid", "transitions": n_transitions, "transitions_per_second": rate,
           "seconds": round(time.perf_counter() - t0, 4), "nlp_solves": 0, "failures": 0, "infeasible": 0}
    return RegionSequence(kind, target if target is not None else domain.box, sets, extended, conv,
                          conv, domain, log, model=model, settings=gs, engine="grid", noise=noise)


def _run(kind: Kind, model: StepModel, target: Any, *, n_max: int | Literal["auto"], resolution: int,
         controls: Sequence[str] | None, engine: Engine, state_max: float | None, tol: float,
         grid: GridSettings | None, progress: Callable[[int], None] | None,
         nlp: NLPSettings | None, noise: Noise | None = None,
         probe: ProbeSettings | None = None) -> RegionSequence:
    require_step_model(model)          # a saved ModelSpec is refused with how to pass the class
    if len(model.state_names) != 1:
        raise ParameterError("model must be a StepModel with a one-dimensional state "
                             "(for the 3D IP use gaitsynth.plane_regions)",
                             parameter='model', allowed='a StepModel with a one-dimensional state (for the 3D IP use gaitsynth.plane_regions)')
    if not model.control_names:        # a model without controls: one fixed control, dropped after
        if controls:
            raise ParameterError(f"controls must be None for a model without controls, got {controls!r}",
                                 parameter='controls', allowed='None for a model without controls')
        seq = _run(kind, Uncontrolled(model), target, n_max=n_max, resolution=resolution, controls=None, engine=engine,
                   state_max=state_max, tol=tol, grid=grid, progress=progress, nlp=nlp, noise=noise, probe=probe)
        return dataclasses.replace(seq, extended={}, model=model)
    tgt = None if target is None else as_target(target)
    ctl = None if controls is None else tuple(controls)
    settings = _settings(n_max, resolution, tol, state_max, nlp, probe)
    if noise is not None and not isinstance(noise, Noise):
        raise ParameterError(f"noise must be a gaitsynth.Noise, got {type(noise).__name__}", parameter='noise', allowed='a gaitsynth.Noise')
    if noise is not None:
        noise.check(model)
        noise = None if noise.is_zero else noise
        if noise is not None and tgt is not None and tgt.measure <= 0:
            raise ParameterError("under noise the target must be a band (lo, hi) with lo < hi: "
                                 "no noisy step lands on a point",
                                 parameter='target')
    if engine == "grid":
        if tgt is not None:
            check_target(model, make_domain(model, settings.resolution, state_max), tgt)
        ctl = select_controls(model, ctl)
        return _checked(_grid_sequence(model, kind, tgt, settings.steps, settings.resolution, state_max, grid,
                                       ctl, noise))
    if engine != "nlp":
        raise ParameterError(f"engine must be 'nlp' or 'grid', got {engine!r}", parameter='engine', allowed="'nlp' or 'grid'")
    e = RegionEngine(model, settings, noise)
    if kind == "controllable":
        assert tgt is not None
        return _checked(e.controllable(tgt, progress, ctl))
    if kind == "strict":
        assert tgt is not None
        return _checked(e.strict(tgt, progress, ctl))
    return _checked(e.viable(progress, ctl))


def controllable(model: StepModel, target: Any, *, n_max: int | Literal["auto"] = 20, resolution: int = 1001,
                 controls: Sequence[str] | None = None, engine: Engine = "nlp",
                 state_max: float | None = None, tol: float = 1e-6, grid: GridSettings | None = None,
                 nlp: NLPSettings | None = None, progress: Callable[[int], None] | None = None,
                 noise: Noise | None = None, probe: ProbeSettings | None = None) -> RegionSequence:
    """The n-step controllable regions C_1..C_n_max of ``target`` and their extended regions
    C̄_n^u (thesis Sec. 2.7: C_n by 2.19/2.24 with the projection 2.25), until they converge.

    Parameters
    ----------
    model : StepModel
        A model with a one-dimensional state (:class:`IP2D`, :class:`LIP2D`, ``ranger()``, or
        your own, see ``docs/models.md``).
    target : float, (lo, hi) or IntervalSet
        C_0: a target speed, a band, or a union of intervals inside V_0.
    n_max : int or "auto"
        The largest n (the sequence stops earlier once C_n and C̄_n stop changing); ``"auto"``
        goes on until they have converged, within a work budget
        (:data:`~gaitsynth.regions.sequences.AUTO_N_MAX` steps, ``AUTO_SOLVE_BUDGET`` solves).
        Whether C_∞ was reached is ``result.limit.status``; ``result.infinity`` raises
        :class:`ConvergenceError` where it was not.
    resolution : int
        State samples of the extended regions (and grid nodes of the grid engine).
    controls : sequence of str, optional
        The controls whose extended regions are computed (default: all of the model's).
    engine : {"nlp", "grid"}
        Parametric boundary NLPs (exact boundaries, witnesses replayed through the model) or the
        brute-force transition grid (boundaries to one cell; ``grid`` sets its resolution).
    state_max : float, optional
        End of the computed state range for models with an unbounded one (the LIP).
    tol : float
        Convergence tolerance: the largest change of the sets between consecutive n, relative
        to the set's width, and of the band ends (absolute).
    grid : GridSettings, optional
        Nodes of the grid engine (default: ``resolution`` states, 201 controls per axis).
    nlp : NLPSettings, optional
        IPOPT tolerance, batch size (points solved together; 1 for models with long
        integrations, whose batches converge slowly), iteration cap, replay tolerance.
    progress : callable, optional
        Called with n before each step of the iteration.
    noise : Noise, optional
        Bounded noise (eq. 6.15, Sec. 2.2.2) the regions are robust to: C_n holds the states
        from which the target *band* is reached within n steps for every noise sequence, and
        C̄_n^u the commanded controls whose whole noise box is safe.
    probe : ProbeSettings, optional
        The grid probe every nominal NLP sequence is checked against (``enabled=False`` skips
        it; its verdict is ``log["probe"]`` and part of :meth:`RegionSequence.check`).

    Returns
    -------
    RegionSequence
        ``sets[n]`` = C_n, ``extended[u][n]`` = C̄_n^u, ``converged_at``, the solver log; a
        failed invariant (nestedness, projections) is reported as a ``RuntimeWarning``.

    Raises
    ------
    ParameterError
        For a target outside V_0, an unknown control or engine, or n_max < 1, resolution < 3.
    """
    return _run("controllable", model, target, n_max=n_max, resolution=resolution, controls=controls,
                engine=engine, state_max=state_max, tol=tol, grid=grid, progress=progress, nlp=nlp,
                noise=noise, probe=probe)


def viable(model: StepModel, *, n_max: int | Literal["auto"] = 20, resolution: int = 1001,
           controls: Sequence[str] | None = None, engine: Engine = "nlp", state_max: float | None = None,
           tol: float = 1e-6, grid: GridSettings | None = None, nlp: NLPSettings | None = None,
           progress: Callable[[int], None] | None = None, noise: Noise | None = None,
           probe: ProbeSettings | None = None) -> RegionSequence:
    """The n-step viable regions V_0 ⊃ V_1 ⊃ ... and the extended V̄_n^u (eqs 2.20-2.22): the
    states (and controls) from which the model avoids failing for n steps.

    Parameters
    ----------
    model : StepModel
        A model with a one-dimensional state.
    n_max, resolution, controls, engine, state_max, tol, grid, nlp, progress, probe
        As for :func:`controllable`.
    noise : Noise, optional
        Bounded noise (eq. 6.15): the sets are then the iteration K_n(m) of the robust
        viability kernel K(m) (every noisy outcome stays in the set), the extended regions the
        commanded controls whose whole noise box is safe.

    Returns
    -------
    RegionSequence
        ``sets[n]`` = V_n (``sets[0]`` = V_0), ``extended[u][n]`` = V̄_n^u; V_∞ = ``infinity``.

    Raises
    ------
    ParameterError
        For an unknown control or engine, n_max < 1 or resolution < 3.
    """
    return _run("viable", model, None, n_max=n_max, resolution=resolution, controls=controls,
                engine=engine, state_max=state_max, tol=tol, grid=grid, progress=progress, nlp=nlp,
                noise=noise, probe=probe)


def strict(model: StepModel, target: Any, *, n_max: int | Literal["auto"] = 20, resolution: int = 1001,
           controls: Sequence[str] | None = None, engine: Engine = "nlp", state_max: float | None = None,
           tol: float = 1e-6, grid: GridSettings | None = None, nlp: NLPSettings | None = None,
           progress: Callable[[int], None] | None = None, probe: ProbeSettings | None = None) -> RegionSequence:
    """The strict regions Ĉ_n = Ĉ(Ĉ_{n-1}), Ĉ_0 = C_0 (eq. 2.6): the states that reach the
    target in exactly n steps.

    Parameters
    ----------
    model : StepModel
        A model with a one-dimensional state.
    target : float, (lo, hi) or IntervalSet
        C_0.
    n_max, resolution, controls, engine, state_max, tol, grid, nlp, progress, probe
        As for :func:`controllable`.

    Returns
    -------
    RegionSequence
        ``sets[n]`` = Ĉ_n.

    Raises
    ------
    ParameterError
        As for :func:`controllable`.
    """
    return _run("strict", model, target, n_max=n_max, resolution=resolution, controls=controls,
                engine=engine, state_max=state_max, tol=tol, grid=grid, progress=progress, nlp=nlp,
                probe=probe)


def plane_regions(model: IP3D, goal: Goal | float, *, n_max: int = 4, gammas: Any = None,
                  speeds: Any = None, method: Literal["grid", "boundary"] = "grid",
                  executor: Executor | None = None,
                  progress: Callable[[str], None] | None = None,
                  bounds: StepTimeBounds | None = None,
                  ends: Sequence[str] = ("max", "min"),
                  compiled: bool | None = False, mirror: bool = True,
                  compile_horizon: int = GRID_COMPILE_HORIZON, cold_guesses: int = len(GUESS_GAITS)
                  ) -> PlaneGrid | PlaneRegions:
    """The n-step controllable regions C_1..C_n_max of the 3D IP in the (γ0, v0) plane
    (App. E, Sec. 2.7).

    Parameters
    ----------
    model : IP3D
        The 3D inverted pendulum (with its limits).
    goal : Goal or float
        The goal (``Goal("upright", v_t)``, ``Goal("still")``, ``Goal("heading", v_t, φ_t)``); a
        float is the upright goal at that speed, any heading.
    n_max : int
        The largest number of steps.
    gammas, speeds : array_like, optional
        Lean and speed samples (default: 13 cell centres over [-0.6, 0.6] x [0, 1]); the
        boundary method uses ``gammas`` as its lean slices (default 24 in [-0.6, 0.6]).
    method : {"grid", "boundary"}
        ``grid``: the fewest steps per grid state by feasibility NLPs (any goal).  ``boundary``:
        per lean slice the speed interval of C_n by boundary NLPs (goals whose slices are
        intervals: upright, still).
    executor : concurrent.futures.Executor, optional
        Runs the lean rows of the grid method (a process pool or ``dask_client.get_executor()``).
    progress : callable, optional
        Called with a line per finished row or n.
    bounds : StepTimeBounds, optional
        The two safeguards the NLPs add to the model's constraints (default: step time
        t_c >= 0.1, every stance phase <= 8); ``StepTimeBounds(min_step_time=0,
        max_stance_time=math.inf)`` switches both off.
    ends : sequence of {"max", "min"}
        The boundary method's ends of each speed interval to solve (an end not asked for stays
        NaN, and so does the area); the grid method takes the default only.
    compiled : bool or None
        The grid method's coarse feasibility NLPs as C code, built once and cached (the same
        plans, faster): ``False`` (default) never, ``True`` every horizon, ``None`` the
        horizons up to ``compile_horizon`` where a C compiler is found.
    compile_horizon : int
        With ``compiled=None``, the longest horizon compiled (default
        :data:`regions.plane.grid.GRID_COMPILE_HORIZON`, the one-step NLPs).  A longer horizon takes
        ~20-95 s to build per goal kind and limits and then solves 1.6-2.8x faster: worth it for
        a large grid or one run again (the build is cached).
    cold_guesses : int
        The grid method's cold guess gaits per state and horizon, tried after the neighbour's
        plan until one succeeds (1 to ``len(regions.plane.multistep.GUESS_GAITS)``, default all): fewer
        is faster on grids mostly outside the region, at the risk of missing a plan only a
        later gait finds.
    mirror : bool
        Where the goal is its own mirror image (upright, still, heading φ_t = 0), of two sampled
        leans ±γ0 one is solved and the other read from it (the 3D IP is symmetric under
        (γ, z, φ) -> (-γ, -z, -φ); :func:`regions.plane.grid.mirror_partners`; the grid solves the
        earlier of the two, the boundary method the one its sweep reaches first and replays the
        mirrored witness): half the work on a symmetric grid, the same regions.  ``False``
        solves every slice (a cross-check).

    Returns
    -------
    PlaneGrid or PlaneRegions
        ``PlaneGrid.steps`` (fewest steps per state) or ``PlaneRegions.lo/hi`` (speed bounds per
        slice); both have ``area(n)`` and ``plot()``; every witness was replayed through the ODE
        model.

    Raises
    ------
    ParameterError
        For a model other than the 3D IP, a bad goal, n_max < 1 or bad samples.
    """
    if not isinstance(model, IP3D):
        raise ParameterError("plane_regions needs the 3D IP (gaitsynth.IP3D)", parameter='model')
    g = goal if isinstance(goal, Goal) else Goal("upright", float(goal))
    if method == "boundary":
        if compiled is not False:
            raise ParameterError(f"compiled is for method='grid' (the boundary NLPs run interpreted), got {compiled!r}", parameter='compiled')
        for name, value, default in (("compile_horizon", compile_horizon, GRID_COMPILE_HORIZON),
                                     ("cold_guesses", cold_guesses, len(GUESS_GAITS))):
            if value != default:
                raise ParameterError(f"{name} is for method='grid' (the boundary method has its own restarts), "
                                     f"got {value!r}",
                                     parameter=name)
        return controllable_plane(model, g, n_max, gammas, progress, bounds, ends, mirror=mirror)
    if method != "grid":
        raise ParameterError(f"method must be 'grid' or 'boundary', got {method!r}", parameter='method', allowed="'grid' or 'boundary'")
    if len(checked_ends(ends)) < 2:
        raise ParameterError(f"ends is for method='boundary' (the grid method has no interval ends), got {ends!r}", parameter='ends')
    leans = -0.6 + (np.arange(13) + 0.5) * 1.2 / 13 if gammas is None else np.asarray(gammas, float)
    vs = (np.arange(13) + 0.5) / 13 if speeds is None else np.asarray(speeds, float)
    if leans.ndim != 1 or vs.ndim != 1 or len(leans) < 1 or len(vs) < 1 or not (
            np.isfinite(leans).all() and np.isfinite(vs).all()):
        raise ParameterError("gammas and speeds must be non-empty one-dimensional arrays of finite numbers",
                             parameter='gammas', allowed='non-empty one-dimensional arrays of finite numbers')
    return membership(model, g, n_max, leans, vs, progress=progress, executor=executor, bounds=bounds,
                      compiled=compiled, mirror=mirror, compile_horizon=compile_horizon, cold_guesses=cold_guesses)
