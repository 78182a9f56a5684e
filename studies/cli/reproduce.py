"""``gaitsynth reproduce``: every study, the figures, the claims table and the report."""

from __future__ import annotations

import argparse
import os
from typing import Any

from ..reproduce import STUDIES, reproduce
from .common import UsageError, integer, output_dir


def add(sub: Any) -> None:
    p = sub.add_parser("reproduce", help="recompute the thesis: figures, claims table, report",
                       description="Run every study with built-in defaults and write report.md, "
                       "report.html, claims.json, figures/ and results/ into --out.")
    p.add_argument("--out", default="gaitsynth-out", metavar="DIR", type=output_dir("--out"), help="output folder (default ./gaitsynth-out)")
    p.add_argument("--quick", action="store_true", help="coarser resolutions, same code paths")
    p.add_argument("--only", nargs="+", metavar="STUDY", help="run only these studies (" + ", ".join(STUDIES) + ")")
    p.add_argument("--executor", default="auto", choices=("auto", "serial", "process", "dask"),
                   help="run the independent studies on the cores this machine has (auto: a process pool when "
                   "there is more than one core), serially, in a process pool, or on dask")
    p.add_argument("--workers", type=integer("--workers", low=1, high=1024),
                   help=f"processes / dask workers (1..{os.cpu_count() or 1}, the CPUs here; more with --force-workers)")
    p.add_argument("--force-workers", action="store_true",
                   help="allow --workers above the CPU count (e.g. for a remote dask cluster)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler (default: a local cluster on loopback)")
    p.add_argument("--no-cache", action="store_true", help="recompute studies even when cached")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.scheduler and args.executor != "dask":
        raise UsageError("--scheduler applies only to --executor dask")
    cpus = os.cpu_count() or 1
    if args.workers is not None and args.workers > cpus and not args.force_workers:
        raise UsageError(f"--workers must be <= {cpus} (the CPUs of this machine), got {args.workers}; "
                         "add --force-workers to run more")
    counts = reproduce(args.out, quick=args.quick, only=args.only, executor=args.executor,
                       workers=args.workers, scheduler=args.scheduler, use_cache=not args.no_cache,
                       log=(lambda _: None) if args.quiet else print)
    return 0 if counts["reproduced"] + counts["differs"] + counts["new"] > 0 else 1
