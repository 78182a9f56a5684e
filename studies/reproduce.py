"""`gaitsynth reproduce`: run every study with its built-in defaults and write the report.

Studies are independent jobs: they run through a ``concurrent.futures.Executor`` (serial by
default, a process pool, or a dask.distributed cluster) and every finished study is cached as JSON
in ``out/cache`` under a hash of (study, mode, code version), written atomically, so an
interrupted run resumes without recomputing finished studies and a second run reuses them all.
Figure paths in the cache are relative to ``out``: any spelling of the folder (absolute or
relative, from any working directory) finds it; a cache file that does not match, or whose
figures are gone, is ignored and the study recomputed (:mod:`gaitsynth.studies.cache`).
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import hashlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any, cast

from .. import work
from ..errors import ParameterError, check_flags, check_int
from ..provenance import provenance
from . import biped_study, ip3d_study, models_study, passive_walker, ranger_controller, robust_study, thesis_regions
from .cache import cache_path, load_cached, save_cached
from .claims import StudyOutput, tally
from .report import save_study, write_report

__all__ = ["STUDIES", "reproduce", "code_version", "make_executor"]



def _models(out: Path, quick: bool, progress: Callable[[str], None], executor: cf.Executor | None
            ) -> StudyOutput:
    return models_study.run(out / "figures", quick, progress)


def _regions(out: Path, quick: bool, progress: Callable[[str], None], executor: cf.Executor | None
             ) -> StudyOutput:
    settings = (thesis_regions.RegionsStudySettings.quick() if quick
                else thesis_regions.RegionsStudySettings())
    return thesis_regions.run(out / "figures", settings, progress, executor)


def _controller(out: Path, quick: bool, progress: Callable[[str], None], executor: cf.Executor | None
                ) -> StudyOutput:
    return ranger_controller.run(out / "figures", quick, progress)


def _pareto(out: Path, quick: bool, progress: Callable[[str], None], executor: cf.Executor | None
            ) -> StudyOutput:
    return ranger_controller.run_pareto(out / "figures", quick, progress)


def _robust(out: Path, quick: bool, progress: Callable[[str], None], executor: cf.Executor | None
            ) -> StudyOutput:
    return robust_study.run(out / "figures", quick, progress, executor)


def _passive(out: Path, quick: bool, progress: Callable[[str], None], executor: cf.Executor | None
             ) -> StudyOutput:
    return passive_walker.run(out / "figures", quick, progress)


def _ip3d(out: Path, quick: bool, progress: Callable[[str], None], executor: cf.Executor | None
          ) -> StudyOutput:
    return ip3d_study.run(out / "figures", quick, progress, executor)


def _biped(out: Path, quick: bool, progress: Callable[[str], None], executor: cf.Executor | None
           ) -> StudyOutput:
    return biped_study.run(out / "figures", quick, progress)


STUDIES: dict[str, Callable[[Path, bool, Callable[[str], None], cf.Executor | None], StudyOutput]] = {
    "models": _models,
    "regions": _regions,
    "controller": _controller,
    "pareto": _pareto,
    "robust": _robust,
    "passive": _passive,
    "ip3d": _ip3d,
    "biped": _biped,
}
"""Study name -> runner; each writes its figures into out/figures and returns its claims.  A study
with independent sweeps sends them to the executor it is given (the regions study its sequences
and parameter sweeps, the robust study its limits, tolerances and searches per noise kind, the 3D
study its grids' lean rows and the MPC's closed-loop runs); the others run in their own process."""


def code_version() -> str:
    """A hash of the package sources: cached results are reused only by the same code."""
    import gaitsynth
    from gaitsynth import models, regions, studies, synthesis
    h = hashlib.sha256()
    folders = [Path(gaitsynth.__file__).parent] + [Path(cast(str, p.__file__)).parent
                                                   for p in (models, regions, synthesis, studies)]
    for root in folders:
        files = root.glob("*.py") if root == folders[0] else root.rglob("*.py")
        for f in sorted(files):
            h.update(f.relative_to(root.parent).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _header(mode: str) -> dict[str, Any]:
    try:
        version = metadata.version("gaitsynth")
    except metadata.PackageNotFoundError:      # run from a checkout, not installed
        from .. import __version__ as version
    code = provenance()      # the build's record, else git in the checkout
    return {"version": version, "commit": code.commit, "dirty": code.dirty, "commit_source": code.source,
            "mode": mode, "code_version": code_version()}


def _run_study(name: str, out: str, quick: bool, progress: Callable[[str], None] | None = None,
               inner: str = "serial") -> tuple[StudyOutput, float, dict[str, Any]]:
    """One study in whichever process the executor chose (single-threaded numerics): its
    output, seconds and the work it did (:mod:`gaitsynth.work`: NLP solves, simulated steps, and
    ``job_cpu_s``: the CPU seconds of its jobs by label, its own work outside them included).
    ``inner``: the executor kind of the study's own sweeps (``process``: a pool of this machine's
    cores, so a long study uses the cores the others leave free once they are done)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    handler = None
    if inner == "process" and threading.current_thread() is threading.main_thread():
        # a terminated worker stops its own pool too (make_executor's clean-up on an exception)
        handler = signal.signal(signal.SIGTERM, _interrupted)
    before, cpu_before = work.counts(), work.job_cpu()
    t0 = time.perf_counter()
    try:
        with make_executor(inner) as executor:
            own = work.Labelled(f"{name} (outside its jobs)", functools.partial(
                STUDIES[name], Path(out), quick, progress or (lambda _: None), executor))
            study = work.run_jobs(None, [own])[0]
    finally:
        if handler is not None:
            signal.signal(signal.SIGTERM, handler)
    seconds = time.perf_counter() - t0
    cpu = {k: round(v - cpu_before.get(k, 0.0), 2) for k, v in work.job_cpu().items() if v > cpu_before.get(k, 0.0)}
    return study, seconds, {**{k: v - before[k] for k, v in work.counts().items()},
                            "job_cpu_s": dict(sorted(cpu.items(), key=lambda kv: -kv[1]))}


def _interrupted(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _quiet_worker() -> None:
    """A pool worker leaves Ctrl-C to the process that runs the pool: the terminal sends SIGINT to
    the whole process group, and a worker interrupted on its own printed its traceback (and
    CasADi's) before the parent stopped it; the parent stops its workers (make_executor).  SIGTERM,
    how the parent stops them, ends a worker silently (a worker forked while a study held
    :func:`_interrupted` for SIGTERM would print a traceback from its idle wait); a worker that
    runs a study installs :func:`_interrupted` again to stop its own pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


RELATIVE_COST = {"ip3d": 8.0, "regions": 3.0, "controller": 2.0, "pareto": 2.0, "robust": 1.0, "passive": 0.5,
                 "biped": 2.0, "models": 0.1}
"""Rough relative run times of the studies (measured here): the pool starts the longest first."""


EXECUTORS = ("auto", "serial", "process", "dask")
"""The executor kinds of :func:`reproduce` (``--executor``)."""


def resolve_executor(kind: str, jobs: int) -> str:
    """``auto``: a process pool when this machine has more than one core and there is more than
    one job to run, otherwise serial; other kinds unchanged."""
    if kind != "auto":
        return kind
    return "process" if (os.cpu_count() or 1) > 1 and jobs > 1 else "serial"


def inner_executor(kind: str) -> str:
    """The executor kind of a study's own sweeps when the studies run through ``kind``: a process
    pool of this machine's cores for ``auto`` and ``process`` (more than one core), serial for
    ``serial`` and ``dask`` (a cluster's workers run one study each)."""
    return "process" if kind in ("auto", "process") and (os.cpu_count() or 1) > 1 else "serial"


@contextmanager
def make_executor(kind: str = "serial", workers: int | None = None,
                  scheduler: str | None = None) -> Iterator[cf.Executor | None]:
    """``serial`` (None: run in this process), ``process`` (a process pool), or ``dask`` (a
    dask.distributed cluster at ``scheduler``, or a local one on loopback)."""
    if kind == "serial":
        yield None
    elif kind == "process":
        ex = cf.ProcessPoolExecutor(max_workers=workers or os.cpu_count(), initializer=_quiet_worker)
        try:
            yield ex
        except BaseException:   # Ctrl-C: stop the workers now; the caller removes their temporary files
            procs = list(getattr(ex, "_processes", {}).values())
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.join(timeout=5)
                if proc.is_alive():
                    proc.kill()
            ex.shutdown(wait=False, cancel_futures=True)
            raise
        ex.shutdown(wait=True)
    elif kind == "dask":
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ParameterError("--executor dask needs dask: pip install 'gaitsynth[dask]'", parameter='--executor') from None
        if scheduler:
            client = Client(scheduler)
            cluster = None
        else:
            cluster = LocalCluster(n_workers=workers or os.cpu_count(), threads_per_worker=1,
                                   processes=True, host="127.0.0.1", dashboard_address=None)
            client = Client(cluster)
        try:
            yield client.get_executor()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    else:
        raise ParameterError(f"--executor must be auto, serial, process or dask; got {kind!r}",
                             parameter='--executor', allowed='auto, serial, process or dask')


def reproduce(out: str | Path = "gaitsynth-out", *, quick: bool = False,
              only: list[str] | None = None, executor: str = "auto", workers: int | None = None,
              scheduler: str | None = None, use_cache: bool = True,
              log: Callable[[str], None] = print) -> dict[str, int]:
    """Run the studies (all, or ``only``) and write the report into ``out``.  ``executor``:
    ``auto`` (default: a process pool on the cores this machine has, serial on one core),
    ``serial``, ``process`` or ``dask``; the results are the same whichever runs them."""
    if executor not in EXECUTORS:
        raise ParameterError(f"executor must be one of {', '.join(EXECUTORS)}; got {executor!r}",
                             parameter='executor', allowed=f"one of {', '.join(EXECUTORS)}")
    check_flags(quick=quick, use_cache=use_cache)
    if isinstance(only, str):
        raise ParameterError(f"only must be a list of study names, got the string {only!r}", parameter='only')
    names = list(STUDIES) if not only else list(dict.fromkeys(only))
    unknown = [str(n) for n in names if n not in STUDIES]
    if unknown:
        raise ParameterError(f"--only must name studies among {', '.join(STUDIES)}; got {', '.join(unknown)}",
                             parameter='--only', allowed=f"name studies among {', '.join(STUDIES)}")
    if workers is not None:
        workers = check_int("--workers", workers, 1)
    out = Path(out)
    header = _header("quick" if quick else "full")
    for name in names:   # before any work: a study's cache file must be writable where it goes
        where = cache_path(out, name, header)
        if where.exists() and not where.is_file():
            raise ParameterError(f"{where} (the cache file of study {name}) is a folder or other non-file; "
                                 "remove it or choose another --out",
                                 parameter='out')
    (out / "figures").mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results: dict[str, tuple[StudyOutput, float, bool]] = {}
    todo = []
    for name in names:
        cached = load_cached(out, name, header) if use_cache else None
        if cached is not None:
            results[name] = (*cached, True)
            log(f"{name}: cached ({len(cached[0].claims)} claims)")
        else:
            todo.append(name)

    def finish(name: str, study: StudyOutput, seconds: float, done: dict[str, Any]) -> None:
        results[name] = (study, seconds, False)
        save_study(out, study, {**header, "seconds": round(seconds, 2), **done})
        try:
            save_cached(out, name, header, study, seconds)
        except OSError as exc:   # the report is still written; the study is recomputed next time
            log(f"{name}: WARNING: its cache file was not written ({exc.strerror or exc}: {exc.filename or ''}); "
                "it will be recomputed next time")
        n = tally(study.claims)
        log(f"{name}: {len(study.figures)} figures, {sum(n.values())} claims ({n['reproduced']} reproduced) "
            f"in {seconds:.1f} s — {study.summary}")

    kind = resolve_executor(executor, len(todo))
    inner = inner_executor(executor)
    if kind == "process" and workers is None:
        workers = min(len(todo), os.cpu_count() or 1)
    try:
        _run_all(todo, kind, workers, scheduler, out, quick, finish, inner)
    except BaseException:
        for stray in list(out.rglob(".*.tmp")):   # half-written files of stopped workers
            stray.unlink(missing_ok=True)
        raise
    header["seconds"] = time.perf_counter() - t0
    outputs = [results[n][0] for n in names]
    counts = write_report(out, outputs, header)
    log(f"report: {out / 'report.html'} ({counts['reproduced']} reproduced, {counts['differs']} differ, "
        f"{counts['new']} new) in {header['seconds']:.1f} s")
    return counts


def _run_all(todo: list[str], kind: str, workers: int | None, scheduler: str | None, out: Path, quick: bool,
             finish: Callable[[str, StudyOutput, float, dict[str, Any]], None], inner: str = "serial") -> None:
    """Run the studies ``todo`` through the executor ``kind``, calling ``finish`` as each ends;
    ``inner``: the executor kind of each study's own sweeps."""
    with make_executor(kind, workers, scheduler) as ex:
        if ex is None:
            for name in todo:
                ticker = _Ticker(name)
                study, seconds, done = _run_study(name, str(out), quick, ticker, inner)
                ticker.done()
                finish(name, study, seconds, done)
        else:
            order = sorted(todo, key=lambda n: -RELATIVE_COST.get(n, 1.0))   # the longest first
            futures = {ex.submit(_run_study, name, str(out), quick, None, inner): name for name in order}
            for fut in cf.as_completed(futures):
                finish(futures[fut], *fut.result())


class _Ticker:
    """A one-line progress display of the current task of a study (stderr, TTY only)."""

    def __init__(self, name: str) -> None:
        from .progress import quiet
        self.name, self.k, self.t0 = name, 0, time.perf_counter()
        self.tty = sys.stderr.isatty() and not quiet()

    def __call__(self, what: str) -> None:
        self.k += 1
        if self.tty:
            sys.stderr.write(f"\r[{self.name}] {self.k:3d} {time.perf_counter() - self.t0:6.1f}s {what[:70]:<70}")
            sys.stderr.flush()

    def done(self) -> None:
        if self.tty:
            sys.stderr.write("\r" + " " * 100 + "\r")
