"""``gaitsynth cache``: the compiled NLP libraries on this machine, and removing stale ones."""

from __future__ import annotations

import argparse
from typing import Any

import gaitsynth as gs

from .common import emit_json, number, output_file


def add(sub: Any) -> None:
    p = sub.add_parser("cache", help="list the compiled NLP libraries, remove unused or all of them",
                       description="The compiled NLP libraries (built once per equations, CasADi version and build "
                       "flags, in $GAITSYNTH_CACHE/casadi or ~/.cache/gaitsynth/casadi): size and days since each "
                       "was last loaded.  A new gaitsynth or CasADi leaves the old ones unused; --prune DAYS removes "
                       "those unused for more than DAYS days, --clear every one (rebuilt on their next use), each with its lock "
                       "file; a library being built (its lock held) or loaded meanwhile is kept.  Only files named like "
                       "the cache's libraries are touched.")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--prune", metavar="DAYS", type=number("--prune", low=0, allow_inf=False),
                      help="remove the libraries not loaded for more than DAYS days (>= 0)")
    what.add_argument("--clear", action="store_true", help="remove every library")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"),
                   help="write the listing (or what was removed) as JSON; with - only the JSON goes to stdout")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    pruning = args.clear or args.prune is not None
    result = gs.cache.prune_libraries(None if args.clear else args.prune) if pruning else gs.cache.library_cache()
    if args.json != "-":
        print(result.removal_summary() if pruning else result.summary())
    emit_json(args.json, {**result.to_json(), "removed": pruning})
    return 0
