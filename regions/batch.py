"""Many region sequences at once: each distinct request computed once, on an executor.

A study asks for the same sequence from several places (C_n of Ranger's nominal speed for a
figure, a claim and a controller); :func:`compute_many` computes each distinct
:class:`RegionRequest` once and returns the results in the order asked, and :func:`start_many`
sends them to an executor up front (the longest first, as given) so that a caller can collect
each when it needs it.  The results are those of a serial run: each request runs on an engine of
its own (:class:`~gaitsynth.regions.sequences.RegionEngine`), whichever process runs it.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, Future
from typing import Any, Literal

from .. import work
from ..errors import ParameterError
from ..models import StepModel
from .nlp import SolverLog
from .sequences import RegionEngine, RegionSequence, RegionSettings
from .sets import IntervalSet

__all__ = ["RegionRequest", "compute_many", "start_many"]

KINDS = ("controllable", "viable", "strict")


@dataclasses.dataclass(frozen=True, kw_only=True)
class RegionRequest:
    """One region sequence to compute.  Two requests with equal fields are the same computation
    (they compare and hash equal).

    Parameters
    ----------
    kind : {"controllable", "viable", "strict"}
        C_n (2.19), V_n (2.8) or Ĉ_n (2.30).
    model : StepModel
        A model with a one-dimensional state.
    target : float or (lo, hi), optional
        C_0 (controllable and strict; a speed or a band); None for viable.
    settings : RegionSettings
        Resolution, n_max, tolerance, state cut and the NLP settings.
    """

    kind: Literal["controllable", "viable", "strict"]
    model: StepModel
    target: float | tuple[float, float] | None = None
    settings: RegionSettings = dataclasses.field(default_factory=RegionSettings)

    def __post_init__(self) -> None:
        if not isinstance(self.model, StepModel):
            raise ParameterError(f"model must be a StepModel, got {type(self.model).__name__}", parameter="model",
                                 allowed="a StepModel with a one-dimensional state (gs.IP2D, gs.LIP2D, gs.ranger(), ...)")
        if not isinstance(self.settings, RegionSettings):
            raise ParameterError(f"settings must be a RegionSettings, got {type(self.settings).__name__}",
                                 parameter="settings", allowed="a RegionSettings")
        if self.kind not in KINDS:
            raise ParameterError(f"kind must be one of {', '.join(KINDS)}, got {self.kind!r}", parameter="kind",
                                 allowed=f"one of {', '.join(KINDS)}")
        if (self.target is None) != (self.kind == "viable"):
            raise ParameterError(f"target must be given for {self.kind} regions and only for them",
                                 parameter="target", allowed="a speed or (lo, hi) for controllable and strict, None for viable")
        if isinstance(self.target, (list, tuple)):
            object.__setattr__(self, "target", (float(self.target[0]), float(self.target[1])))
        elif self.target is not None:
            object.__setattr__(self, "target", float(self.target))

    def label(self) -> str:
        """One line naming the request (progress lines)."""
        s = self.settings
        return (f"{self.kind} {self.model}" + (f" target {self.target}" if self.target is not None else "")
                + f" (resolution {s.resolution}, n_max {s.n_max}" + (f", state_max {s.state_max}" if s.state_max else "") + ")")

    def compute(self) -> tuple[RegionSequence, SolverLog]:
        """The sequence, on an engine of its own, and that engine's solver log."""
        engine = RegionEngine(self.model, self.settings)
        if self.kind == "viable":
            return engine.viable(), engine.log
        target = self.target
        band = IntervalSet([list(target)]) if isinstance(target, tuple) else IntervalSet.point(float(target))  # type: ignore[arg-type]
        seq = engine.controllable(band) if self.kind == "controllable" else engine.strict(band)
        return seq, engine.log


def start_many(requests: Iterable[RegionRequest], executor: Executor | None = None
               ) -> dict[RegionRequest, Future[Any]]:
    """Send each distinct request to ``executor`` (in the order given) and return its future,
    whose result :func:`gaitsynth.work.collect` unpacks into ``(sequence, log)``; with no
    executor, nothing is started (the dict is empty: compute them with :meth:`RegionRequest.compute`)."""
    work.check_executor(executor)
    futures: dict[RegionRequest, Future[Any]] = {}
    if executor is None:
        return futures
    for request in requests:
        if request not in futures:
            futures[request] = executor.submit(work.counted, functools.partial(RegionRequest.compute, request))
    return futures


def compute_many(requests: Sequence[RegionRequest], executor: Executor | None = None, *,
                 progress: Callable[[str], None] | None = None) -> list[RegionSequence]:
    """The sequences of ``requests``, in their order, each distinct request computed once.

    Parameters
    ----------
    requests : sequence of RegionRequest
        What to compute; equal requests share one computation (and one result object).
    executor : concurrent.futures.Executor, optional
        Runs the distinct requests side by side (a process pool or a dask client, not a thread
        pool: the CasADi solvers are not thread-safe); the results are those of a serial run.
    progress : callable, optional
        Called with each distinct request's label when its result is collected.

    Returns
    -------
    list of RegionSequence
        One per request, in order.

    Raises
    ------
    ParameterError
        For an executor without ``submit`` or a request that is not a :class:`RegionRequest`.

    Examples
    --------
    >>> import gaitsynth as gs
    >>> s = gs.regions.RegionSettings(resolution=21, n_max=2)
    >>> c = gs.regions.RegionRequest(kind="controllable", model=gs.IP2D(), target=0.3, settings=s)
    >>> a, b = gs.compute_many([c, c])
    >>> a is b
    True
    """
    requests = list(requests)
    for k, r in enumerate(requests):
        if not isinstance(r, RegionRequest):
            raise ParameterError(f"requests[{k}] must be a RegionRequest, got {type(r).__name__}", parameter="requests",
                                 allowed="RegionRequest objects")
    futures = start_many(requests, executor)
    done: dict[RegionRequest, RegionSequence] = {}
    for request in requests:
        if request in done:
            continue
        if progress is not None:
            progress(request.label())
        future = futures.get(request)
        seq, _ = work.collect(future.result()) if future is not None else request.compute()
        done[request] = seq
    return [done[r] for r in requests]
