"""How much work this process has done: NLP solves, model steps simulated and CPU seconds per kind of job.

The benchmarks report these next to the seconds (a faster run that does less work is a different
claim from a faster solver).  Counted where the work happens: every IPOPT/SQP call of the
boundary, multi-step and stepping-stone NLPs (one per point of a batched solve) and every step
evaluated by a model's ``step`` (one per state-control pair).  Per process: an executor's workers
count their own, and a job sent to one as ``counted(job)`` brings its counts back to the
process that reads its result with :func:`collect`.

The jobs of :func:`run_jobs` and :func:`start_jobs` are timed too: :func:`job_cpu` gives the CPU
seconds spent in them by label (:func:`label`: a :class:`Labelled` job's own, else its function's
name), each job's own time (a job that runs jobs here is not charged for theirs).  It says where a
long run's time goes when its sweeps run beside one another in a pool, where wall-clock stages
cannot.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from typing import Any, Generic, TypeVar

from .errors import ParameterError

__all__ = ["add", "counts", "job_cpu", "label", "Labelled", "counted", "collect", "check_executor", "run_jobs",
           "start_jobs", "Pending", "Later"]

T = TypeVar("T")
R = TypeVar("R")

_COUNTS = {"nlp_solves": 0, "simulations": 0}
_JOB_CPU: dict[str, float] = {}
_NESTED = threading.local()   # per thread: the CPU seconds of the timed jobs running inside each open one


def add(kind: str, n: int = 1) -> None:
    """Count ``n`` more of ``kind`` (``"nlp_solves"`` or ``"simulations"``)."""
    _COUNTS[kind] += int(n)


def counts() -> dict[str, int]:
    """The counts so far in this process (a copy)."""
    return dict(_COUNTS)


def job_cpu() -> dict[str, float]:
    """CPU seconds spent so far in this process's timed jobs and the workers' jobs read here, by
    :func:`label` (a copy)."""
    return dict(_JOB_CPU)


@dataclasses.dataclass(frozen=True)
class Labelled(Generic[T]):
    """A job with the label :func:`job_cpu` files its time under (e.g. which grid its rows belong
    to); calling it runs ``job()``.  Picklable where ``job`` is."""

    label: str
    job: Callable[[], T]

    def __post_init__(self) -> None:
        if not isinstance(self.label, str) or not self.label.strip():
            raise ParameterError(f"a job's label must be a non-empty string, got {self.label!r}", parameter='label')
        if not callable(self.job):
            raise ParameterError(f"a labelled job must be callable with no arguments, got {type(self.job).__name__}", parameter='job')

    def __call__(self) -> T:
        return self.job()


def label(job: Callable[[], Any]) -> str:
    """What :func:`job_cpu` calls ``job``: a :class:`Labelled` job's label, else the name of its
    function (through ``functools.partial``)."""
    if isinstance(job, Labelled):
        return job.label
    while isinstance(job, functools.partial):
        job = job.func
    return str(getattr(job, "__qualname__", type(job).__name__))


def _timed(job: Callable[[], T]) -> tuple[T, str, float]:
    """``job()``, its label and its own CPU seconds (this thread's, less those of the timed jobs it
    ran here), added to this process's :func:`job_cpu`."""
    nested: list[float] = getattr(_NESTED, "levels", None) or []
    _NESTED.levels = nested
    nested.append(0.0)
    t0 = time.thread_time()
    try:
        result = job()
    finally:
        total = time.thread_time() - t0
        own = total - nested.pop()
        if nested:
            nested[-1] += total
        name = label(job)
        _JOB_CPU[name] = _JOB_CPU.get(name, 0.0) + own
    return result, name, own


def counted(job: Callable[[], T]) -> tuple[T, dict[str, int], int, dict[str, float]]:
    """Run ``job()`` (in an executor's worker; e.g. a ``functools.partial``) and return its result with the work it did,
    the id of the process that did it and its CPU seconds by label: :func:`collect` adds the work where it is read."""
    before = counts()
    result, name, cpu = _timed(job)
    return result, {k: v - before[k] for k, v in counts().items()}, os.getpid(), {name: cpu}


def collect(packed: tuple[T, dict[str, int], int, dict[str, float]]) -> T:
    """The result of a :func:`counted` job, its work added to this process's counts (unless this
    process did it: a thread pool's jobs are counted already)."""
    result, done, pid, cpu = packed
    if pid != os.getpid():
        for kind, n in done.items():
            add(kind, n)
        for name, sec in cpu.items():
            _JOB_CPU[name] = _JOB_CPU.get(name, 0.0) + sec
    return result


def check_executor(executor: object, name: str = "executor") -> None:
    """Raise :class:`~gaitsynth.errors.GaitsynthError` (a ``ValueError``) naming ``name`` unless
    ``executor`` is None or has a callable ``submit`` (a ``concurrent.futures.Executor``, a dask
    client or its ``get_executor()``)."""
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise ParameterError(f"{name} must be None or a concurrent.futures.Executor (or a dask.distributed "
                             f"Client); got {type(executor).__name__}",
                             parameter=name, allowed='None or a concurrent.futures.Executor (or a dask.distributed Client)')


def run_jobs(executor: Executor | None, jobs: Sequence[Callable[[], T]],
             progress: Callable[[int], None] | None = None) -> list[T]:
    """Results of independent ``jobs`` (picklable callables, e.g. ``functools.partial`` of
    module-level functions), in order: here one after the other (``executor`` None), or all sent
    to ``executor`` at once with their work counted here.  ``progress(k)`` after the k-th result."""
    check_executor(executor)
    if executor is None:
        out = []
        for k, job in enumerate(jobs):
            out.append(_timed(job)[0])
            if progress:
                progress(k + 1)
        return out
    futures = [executor.submit(counted, job) for job in jobs]
    out = []
    for k, fut in enumerate(futures):
        out.append(collect(fut.result()))
        if progress:
            progress(k + 1)
    return out


class Pending(Generic[T]):
    """Independent jobs started by :func:`start_jobs`, their results read later by :meth:`results`."""

    def __init__(self, executor: Executor | None, jobs: Sequence[Callable[[], T]]) -> None:
        self._jobs = list(jobs)
        self._futures = None if executor is None else [executor.submit(counted, job) for job in self._jobs]
        self._results: list[T] | None = None

    def results(self) -> list[T]:
        """The jobs' results in order (waiting for them; serially they run now, once)."""
        if self._results is None:
            self._results = ([_timed(job)[0] for job in self._jobs] if self._futures is None
                             else [collect(fut.result()) for fut in self._futures])
        return self._results


def start_jobs(executor: Executor | None, jobs: Sequence[Callable[[], T]]) -> Pending[T]:
    """Send independent ``jobs`` to ``executor`` now and read their results later
    (:meth:`Pending.results`), so that they run beside the caller's later work; with no executor
    they run when their results are first read, where :func:`run_jobs` would run them."""
    check_executor(executor)
    return Pending(executor, jobs)


class Later(Generic[R]):
    """A result made from started jobs: ``finish(results)`` of a :class:`Pending`, computed when
    first asked for (:meth:`result`)."""

    def __init__(self, pending: Pending[Any], finish: Callable[[list[Any]], R]) -> None:
        self._pending, self._finish = pending, finish
        self._done = False
        self._value: R | None = None

    def result(self) -> R:
        if not self._done:
            self._value, self._done = self._finish(self._pending.results()), True
        return self._value  # type: ignore[return-value]
