"""Work counts of jobs run in an executor's workers come back to the process that reads them."""

import concurrent.futures as cf
import functools

import pytest

from gaitsynth import work
from gaitsynth.errors import GaitsynthError


def _job(n: int) -> int:
    work.add("nlp_solves", n)
    work.add("simulations", 2 * n)
    return n * n


def test_a_worker_process_brings_its_counts_back():
    before = work.counts()
    with cf.ProcessPoolExecutor(2) as pool:
        futures = [pool.submit(work.counted, functools.partial(_job, n)) for n in (1, 2, 3)]
        results = [work.collect(f.result()) for f in futures]
    after = work.counts()
    assert results == [1, 4, 9]
    assert after["nlp_solves"] - before["nlp_solves"] == 6
    assert after["simulations"] - before["simulations"] == 12


def test_jobs_of_this_process_are_not_counted_twice():
    before = work.counts()
    with cf.ThreadPoolExecutor(2) as pool:
        results = [work.collect(pool.submit(work.counted, functools.partial(_job, n)).result()) for n in (1, 2)]
    assert results == [1, 4]
    assert work.counts()["nlp_solves"] - before["nlp_solves"] == 3
    assert work.collect(work.counted(functools.partial(_job, 4))) == 16
    assert work.counts()["nlp_solves"] - before["nlp_solves"] == 7


def test_run_jobs_gives_the_same_results_here_and_in_a_pool():
    jobs = [functools.partial(_job, n) for n in (3, 1, 2)]
    seen = []
    before = work.counts()["nlp_solves"]
    assert work.run_jobs(None, jobs, seen.append) == [9, 1, 4] and seen == [1, 2, 3]
    with cf.ProcessPoolExecutor(2) as pool:
        assert work.run_jobs(pool, jobs) == [9, 1, 4]
    assert work.counts()["nlp_solves"] - before == 12


@pytest.mark.parametrize("bad", ["process", 2, object()])
def test_an_executor_that_cannot_submit_is_refused_by_name(bad):
    with pytest.raises(GaitsynthError, match="executor must be None or a concurrent.futures.Executor"):
        work.run_jobs(bad, [functools.partial(int, "3")])


@pytest.mark.parametrize("study", ["thesis_regions", "ip3d_study", "robust_study"])
def test_the_studies_refuse_a_bad_executor_before_any_work(tmp_path, study):
    import importlib
    mod = importlib.import_module(f"gaitsynth.studies.{study}")
    kwargs = ({"settings": mod.RegionsStudySettings.quick()} if study == "thesis_regions" else {"quick": True})
    with pytest.raises(GaitsynthError, match="executor must be None"):
        mod.run(tmp_path, executor="process", **kwargs)
    assert not any(tmp_path.iterdir())


def test_started_jobs_run_beside_later_work_and_give_their_results_once():
    """start_jobs: in a pool the jobs start at once; serially they run when first read (once),
    and the counts come back either way."""
    ran: list[int] = []

    def job(n: int) -> int:
        ran.append(n)
        return _job(n)

    pending = work.start_jobs(None, [functools.partial(job, n) for n in (2, 3)])
    assert ran == []
    before = work.counts()
    assert pending.results() == [4, 9] and pending.results() == [4, 9]
    assert ran == [2, 3] and work.counts()["nlp_solves"] - before["nlp_solves"] == 5
    with cf.ProcessPoolExecutor(2) as pool:
        started = work.start_jobs(pool, [functools.partial(_job, n) for n in (1, 2, 3)])
        before = work.counts()
        assert started.results() == [1, 4, 9]
    assert work.counts()["nlp_solves"] - before["nlp_solves"] == 6
    with pytest.raises(GaitsynthError, match="executor"):
        work.start_jobs(object(), [])


def _spin(n: int) -> int:
    total = 0
    for k in range(n):
        total += k % 7
    return total


def _outer(n: int) -> int:
    inner = work.run_jobs(None, [work.Labelled("test inner", functools.partial(_spin, n))])[0]
    return inner + _spin(n)


def _delta(before: dict[str, float], name: str) -> float:
    return work.job_cpu().get(name, 0.0) - before.get(name, 0.0)


def test_a_job_is_named_by_its_label_or_its_function():
    assert work.label(work.Labelled("grid rows", functools.partial(_spin, 3))) == "grid rows"
    assert work.label(functools.partial(functools.partial(_spin), 3)) == "_spin"
    assert work.label(_job) == "_job"


@pytest.mark.parametrize("bad", [("", _job), ("  ", _job), (None, _job), (float("nan"), _job), ("rows", 3)])
def test_a_bad_label_or_job_is_refused_by_name(bad):
    with pytest.raises(GaitsynthError, match="label must be a non-empty string|labelled job must be callable"):
        work.Labelled(*bad)


def test_job_cpu_charges_each_job_its_own_time_only():
    import time
    before = work.job_cpu()
    t0 = time.thread_time()
    assert work.run_jobs(None, [work.Labelled("test outer", functools.partial(_outer, 300_000))]) == [2 * _spin(300_000)]
    spent = time.thread_time() - t0
    inner, outer = _delta(before, "test inner"), _delta(before, "test outer")
    assert inner > 0 and outer > 0
    assert inner + outer <= spent + 1e-3          # the inner job's time is not charged to the outer one too
    with cf.ProcessPoolExecutor(2) as pool:       # a worker's job time comes back where it is read
        assert work.run_jobs(pool, [work.Labelled("test pooled", functools.partial(_spin, 200_000))] * 2) == [
            _spin(200_000)] * 2
    assert _delta(before, "test pooled") > 0
