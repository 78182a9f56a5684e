"""Benchmark of ``gaitsynth reproduce``; writes JSON (default benchmarks/results/reproduce[-quick].json).

Runs every study from scratch (no cache) with the default executor (a process pool on the cores
this machine has), then once more from the cache, and records per study the seconds, the NLP
solves, the model steps simulated (:mod:`gaitsynth.work`, counted in the worker that ran the
study) and the CPU seconds of the study's jobs by kind (``job_cpu_s``, :func:`gaitsynth.work.job_cpu`:
where a study's time goes while its sweeps run beside one another), the total wall time and the
cached rerun (``cpu_seconds_by_job``: the largest kinds of job over all studies).  The targets of issue #15 on a 2-core machine:
full <= 12 min, quick <= 3 min, cached rerun <= 10 s.  The compiled NLPs' libraries
(:func:`gaitsynth.regions.plane.multistep.cache_dir`) are built on first use and kept: the JSON says how
many this run built (``libraries_built``, 0 on a warm cache); ``--cold`` builds every one afresh
in an empty cache, a temporary one or ``--cold DIR`` (kept): a new machine's first run.

Usage: python benchmarks/reproduce.py [--quick] [--cold [DIR]] [--out FILE] [--only STUDY ...] [--keep DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitsynth.regions.plane.multistep import cache_dir
from gaitsynth.studies.reproduce import STUDIES, reproduce

from gaitsynth.io import atomic_write_text, dumps

TARGET_S = {"full": 720.0, "quick": 180.0, "cached": 10.0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the quick reproduction")
    ap.add_argument("--out", help="JSON file (default benchmarks/results/reproduce[-quick].json)")
    ap.add_argument("--only", nargs="+", choices=list(STUDIES), help="these studies only")
    ap.add_argument("--keep", metavar="DIR", help="write the reproduction into DIR (default: a temporary folder)")
    ap.add_argument("--cold", nargs="?", const="", metavar="DIR",
                    help="build the compiled NLPs afresh: in an empty temporary cache, or in DIR (empty or new; kept)")
    a = ap.parse_args(argv)
    if a.cold:
        a.cold = str(Path(a.cold).resolve())
        if Path(a.cold).exists() and not (Path(a.cold).is_dir() and not any(Path(a.cold).iterdir())):
            ap.error(f"--cold {a.cold}: must be an empty or new folder")
    with (tempfile.TemporaryDirectory() if a.cold == "" else contextlib.nullcontext(a.cold)) as cold:
        if cold is not None:
            os.environ["GAITSYNTH_CACHE"] = cold
        return _run(a)


def _libraries() -> int:
    return len(list(cache_dir().glob("*.so"))) if cache_dir().is_dir() else 0


def _run(a: argparse.Namespace) -> int:
    mode = "quick" if a.quick else "full"
    target = Path(a.out or f"benchmarks/results/reproduce{'-quick' if a.quick else ''}.json")
    with (contextlib.nullcontext(a.keep) if a.keep else tempfile.TemporaryDirectory()) as tmp:
        before = _libraries()
        t0 = time.perf_counter()
        counts = reproduce(tmp, quick=a.quick, only=a.only, use_cache=False, log=print)
        total = time.perf_counter() - t0
        built = _libraries() - before
        t0 = time.perf_counter()
        reproduce(tmp, quick=a.quick, only=a.only, log=lambda _: None)
        cached = time.perf_counter() - t0
        studies = {}
        for name in a.only or STUDIES:
            doc = json.loads((Path(tmp) / "results" / f"{name}.json").read_text())
            studies[name] = {k: doc.get(k) for k in ("seconds", "nlp_solves", "simulations", "job_cpu_s")}
    by_job: dict[str, float] = {}
    for name, s in studies.items():
        for job, sec in (s["job_cpu_s"] or {}).items():
            by_job[f"{name}: {job}"] = round(sec, 1)
    doc = {"benchmark": "reproduce", "mode": mode,
           "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
           "executor": "auto", "compiled_cache": "cold" if a.cold is not None else "kept", "libraries_built": built,
           "studies": studies,
           "study_seconds_sum": round(sum(s["seconds"] or 0 for s in studies.values()), 1),
           "nlp_solves": sum(s["nlp_solves"] or 0 for s in studies.values()),
           "simulations": sum(s["simulations"] or 0 for s in studies.values()),
           "cpu_seconds": round(sum(by_job.values()), 1),
           "cpu_seconds_by_job": dict(sorted(by_job.items(), key=lambda kv: -kv[1])[:12]),
           "wall_seconds": round(total, 1), "cached_rerun_seconds": round(cached, 2), "claims": counts,
           "targets_s": {mode: TARGET_S[mode], "cached": TARGET_S["cached"]},
           "meets": {mode: total <= TARGET_S[mode], "cached": cached <= TARGET_S["cached"]}}
    atomic_write_text(target, dumps(doc))
    print(f"{mode}: {total:.1f} s wall ({doc['study_seconds_sum']} s of studies), cached rerun {cached:.2f} s -> {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
