"""gaitsynth: controllability-based synthesis of robust walking-robot controllers.

``import gaitsynth as gs`` is the public interface: the main path at the top, the rest in
namespaces (``gs.mpc``, ``gs.speed``, ``gs.stones``, ``gs.capture``, ``gs.robust``, ``gs.cache``,
``gs.walker``, ``gs.biped``; the types of results and settings in ``gs.models``, ``gs.regions``
and ``gs.synthesis``)::

    ip = gs.IP2D()                                    # models, with their limits
    c = gs.controllable(ip, 0.3)                      # C_n, C̄_n of a target (thesis Sec. 2.7)
    ctx = gs.design_context(gs.ranger())              # regions of a model with a nominal gait
    ctl = gs.thesis_controller(ctx)                   # the controller of eq. 6.14
    gs.controller_metrics(ctx, ctl).nu_x_max          # ν_x, ν_p, margins, TCOT
    c.save("regions")                                  # every result saves and loads
    gs.load("regions")

Results are frozen dataclasses with ``to_dict``/``from_dict``, ``save``/``load`` and, where a
picture is the natural view, ``plot(ax=None)``.  Bad arguments raise :class:`ParameterError` (a
``ValueError``) naming the parameter (``.parameter``) and its allowed range (``.allowed``); the
other errors are in :mod:`gaitsynth.errors`.
"""

from __future__ import annotations

from pathlib import Path as _Path

# In a source checkout the subpackages sit beside this folder (models/, regions/, synthesis/,
# studies/ at the top level); the wheel maps them under gaitsynth/ (pyproject package-dir).
# Searching the checkout root as well makes ``gaitsynth.models`` resolve to ``models/`` in both.
_here = _Path(__file__).resolve().parent
if not (_here / "models").is_dir() and (_here.parent / "models" / "__init__.py").is_file():
    __path__.append(str(_here.parent))  # noqa: F821 (the package's own search path)

__version__ = "0.2.0"

from . import models, regions, synthesis  # noqa: I001 (the subpackages first: the namespaces import them)
from . import cache, capture, mpc, robust, speed, stones, walker
from .errors import CompilerNotFound, ConvergenceError, CorruptFile, GaitsynthError, ParameterError, SolverError
from .models import IP2D, IP3D, LIP2D, LIPCapture, SimplestWalker, step_model
from .models.noise import Noise
from .models.ranger import ranger_model as _ranger_model
from .regions.api import controllable, plane_regions, strict, viable
from .regions.batch import compute_many
from .results import load, same
from .synthesis import biped  # the MuJoCo biped (gs.biped.walk, ...; needs the extra [sim] when run)
from .synthesis.design import controller_metrics, design_context, thesis_controller
from .synthesis.export import export
from .synthesis.pareto import pareto_front
from .synthesis.simulate import simulate


def ranger(**overrides: float) -> IP2D:
    """Cornell Ranger's IP proxy (thesis Sec. 6.1): the 2D IP with p <= 0.3, x <= 0.9 and
    t_st >= 0.4 (eq. 6.1).

    Parameters
    ----------
    **overrides : float
        Replace individual limits (``p_max``, ``t_min``, ``x_max``).

    Returns
    -------
    IP2D

    Raises
    ------
    ParameterError
        For a limit the IP does not have or outside its range.
    """
    return _ranger_model(**overrides)


def reproduce(out: str | _Path = "gaitsynth-out", *, quick: bool = False, only: list[str] | None = None,
              executor: str = "auto", workers: int | None = None, scheduler: str | None = None,
              use_cache: bool = True, quiet: bool = False) -> dict[str, int]:
    """Run the thesis studies and write their report (``report.md``, ``report.html``,
    ``claims.json``, ``figures/``, ``results/``) into ``out``: what ``gaitsynth reproduce`` does.

    Parameters
    ----------
    out : str or Path
        The output folder (created; a finished study is cached in ``out/cache`` and reused).
    quick : bool
        Coarser resolutions, same code paths.
    only : list of str, optional
        The studies to run, among ``models``, ``regions``, ``controller``, ``pareto``,
        ``robust``, ``passive``, ``ip3d``, ``biped`` (default: all; ``biped`` needs the extra [sim]).
    executor : str
        ``"auto"`` (a process pool on this machine's cores, serial on one), ``"serial"``,
        ``"process"`` or ``"dask"``; the results are the same.
    workers : int, optional
        Processes or dask workers (default: the cores, at most one per study).
    scheduler : str, optional
        A dask scheduler address (``tcp://HOST:8786``; default a local cluster).
    use_cache : bool
        Reuse studies cached in ``out`` by the same code (False recomputes them).
    quiet : bool
        No progress lines.

    Returns
    -------
    dict
        The claims by status: ``reproduced``, ``differs``, ``new``.

    Raises
    ------
    ParameterError
        For an unknown study, executor or a workers count < 1.
    """
    from .studies.reproduce import reproduce as _reproduce
    return _reproduce(out, quick=quick, only=only, executor=executor, workers=workers, scheduler=scheduler,
                      use_cache=use_cache, log=(lambda _: None) if quiet else print)


__all__ = [
    "__version__",
    # errors (gaitsynth.errors)
    "GaitsynthError", "ParameterError", "ConvergenceError", "SolverError", "CompilerNotFound", "CorruptFile",
    # models (more in gs.models)
    "IP2D", "LIP2D", "IP3D", "LIPCapture", "SimplestWalker", "ranger", "step_model", "Noise",
    # regions (more in gs.regions)
    "controllable", "viable", "strict", "plane_regions", "compute_many",
    # controllers (more in gs.synthesis)
    "design_context", "thesis_controller", "controller_metrics", "simulate", "pareto_front", "export",
    # results and the thesis studies
    "load", "same", "reproduce",
    # namespaces
    "models", "regions", "synthesis", "mpc", "speed", "stones", "capture", "robust", "cache", "walker", "biped",
]
