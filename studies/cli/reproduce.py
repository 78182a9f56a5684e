"""``gaitsynth reproduce``: every study, the figures, the claims table and the report."""

from __future__ import annotations

import argparse
from typing import Any

from ..reproduce import STUDIES, reproduce
from .common import add_executor_args, check_executor_args, output_dir


def add(sub: Any) -> None:
    p = sub.add_parser("reproduce", help="recompute the thesis: figures, claims table, report",
                       description="Run every study with built-in defaults and write report.md, "
                       "report.html, claims.json, figures/ and results/ into --out.")
    p.add_argument("--out", default="gaitsynth-out", metavar="DIR", type=output_dir("--out"), help="output folder (default ./gaitsynth-out)")
    p.add_argument("--quick", action="store_true", help="coarser resolutions, same code paths")
    p.add_argument("--only", nargs="+", metavar="STUDY", help="run only these studies (" + ", ".join(STUDIES) + ")")
    add_executor_args(p, "the independent studies")
    p.add_argument("--no-cache", action="store_true", help="recompute studies even when cached")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    check_executor_args(args)
    counts = reproduce(args.out, quick=args.quick, only=args.only, executor=args.executor,
                       workers=args.workers, scheduler=args.scheduler, use_cache=not args.no_cache,
                       log=(lambda _: None) if args.quiet else print)
    return 0 if counts["reproduced"] + counts["differs"] + counts["new"] > 0 else 1
