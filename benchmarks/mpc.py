"""Benchmark of the 3D IP's n-step MPC; writes JSON (default benchmarks/results/mpc.json).

For each horizon: the closed-loop evaluation of ``gaitsynth mpc`` (a grid of perturbed initial
states and noisy runs, 30 steps each, on the numeric ODE model) with the solve-time median and
99th percentile (the wall time of each control call), with the NLPs interpreted by CasADi's
virtual machine and compiled to C (the default where a C compiler is found).  The bar of issue
#15 for the two-step MPC by default: a median <= 10 ms and p99 <= 50 ms on this machine.  Each
run also reports how many control calls solved more than one NLP (``fallback_calls``: the H-step
equality failed and the shorter horizons, least squares or a fresh start followed) and the p99
of the calls that solved one (``one_solve_ms_p99``): where the tail comes from; and the median
and p99 of a single NLP solve over every NLP the calls solved (``nlp_solve_ms_median``,
``nlp_solve_ms_p99``).  ``meets_bar`` judges the bar per control call (every NLP a call solves
counts in its time); ``meets_bar_per_nlp_solve`` per NLP solve.

Usage: python benchmarks/mpc.py [--out FILE] [--horizons 1 2 3] [--grid K] [--trials N]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitsynth.regions.multistep import find_compiler

import gaitsynth as gs
from gaitsynth.io import atomic_write_text, dumps

BAR_MS = (10.0, 50.0)
"""The two-step MPC's bar (median, p99) in ms."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/mpc.json")
    ap.add_argument("--horizons", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--grid", type=int, default=7)
    ap.add_argument("--trials", type=int, default=24)
    a = ap.parse_args(argv)
    model, goal = gs.IP3D(), gs.mpc.Goal("heading", 0.3, 0.0)
    rows = []
    for compiled in (False, True):
        for h in a.horizons:
            t0 = time.perf_counter()
            settings = gs.mpc.MPCSettings(compiled=compiled)
            gs.mpc.MPC(model, h, goal, settings)   # build (and compile, or load the cache)
            build = time.perf_counter() - t0
            t0 = time.perf_counter()
            ev = gs.mpc.evaluate_mpc(model, h, goal, gs.mpc.EvaluationSettings(grid=a.grid, trials=a.trials, compare=False),
                                 mpc=settings)
            doc = ev.document()
            rows.append({"horizon": h, "compiled": compiled, "build_s": build,
                         "wall_s": time.perf_counter() - t0,
                         **{k: v for k, v in doc.items() if k not in ("success_map", "leans", "speeds")}})
            print(f"H={h} compiled={compiled}: median {ev.solve_ms_median:.1f} ms, p99 "
                  f"{ev.solve_ms_p99:.1f} ms ({ev.fallback_calls} of {ev.solves} calls beyond one NLP; the "
                  f"others' p99 {ev.one_solve_ms_p99:.1f} ms; one NLP solve: median {ev.nlp_solve_ms_median:.1f} ms, "
                  f"p99 {ev.nlp_solve_ms_p99:.1f} ms), success {100 * ev.success_rate:.0f}%", flush=True)
    two = [r for r in rows if r["horizon"] == 2]
    doc = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "processor": platform.processor() or platform.machine()},
           "bar": {"horizon": 2, "solve_ms_median": BAR_MS[0], "solve_ms_p99": BAR_MS[1]},
           "meets_bar": {str(r["compiled"]): r["solve_ms_median"] <= BAR_MS[0] and r["solve_ms_p99"] <= BAR_MS[1]
                         for r in two},
           "meets_bar_per_nlp_solve": {str(r["compiled"]): r["nlp_solve_ms_median"] <= BAR_MS[0]
                                       and r["nlp_solve_ms_p99"] <= BAR_MS[1] for r in two},
           "default_compiled": find_compiler() is not None,
           "runs": rows}
    atomic_write_text(a.out, dumps(doc))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
