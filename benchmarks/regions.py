"""Benchmark of the region engines; writes JSON (default benchmarks/results/regions.json).

* NLP engine: the full unconstrained IP set for target 0.3 (C_n, C̄_n^x, C̄_n^p for n = 1..∞ at
  1001 velocities), its wall time, NLP solves per second, and its boundary error against the
  closed form 3.20 (top of C̄_∞^x); by default (band ends by the sweep of regions.sweep, the
  rest by NLP) and with every band end by NLP.
* Grid engine: the same set at several control resolutions, wall time (build + iterations),
  transitions per second, and the same boundary error, so the two stand side by side by accuracy.

Usage: python benchmarks/regions.py [--out FILE] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitsynth.models import IP2D
from gaitsynth.models.ip2d import inf_step_size_3_20 as ip_inf_step_size
from gaitsynth.regions import GridSettings, IntervalSet, NLPSettings, RegionEngine, RegionSettings, TransitionTable, grid_sequence

from gaitsynth.io import atomic_write_text, dumps


def top_error(v0: np.ndarray, hi: np.ndarray) -> float:
    inside = (v0 > 0.02) & (v0 < 0.98) & ~np.isnan(hi)
    return float(np.max(np.abs(hi[inside] - ip_inf_step_size(v0[inside]))))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/regions.json")
    ap.add_argument("--quick", action="store_true", help="401 samples, two grid resolutions")
    args = ap.parse_args(argv)
    res = 401 if args.quick else 1001
    model, target = IP2D(), IntervalSet.point(0.3)

    def engine(bands: str) -> dict:
        t0 = time.perf_counter()
        eng = RegionEngine(model, RegionSettings(resolution=res, nlp=NLPSettings(bands=bands)))
        seq = eng.controllable(target)
        wall = time.perf_counter() - t0
        log = seq.log
        return {"resolution": res, "bands": bands, "wall_seconds": wall, "nlp_solves": log["nlp_solves"],
                "solver_seconds": log["seconds"],
                "solves_per_second": log["nlp_solves"] / max(log["seconds"], 1e-9),
                "swept_band_ends": log["swept"], "sweep_fallbacks": log["sweep_fallbacks"],
                "failures": log["failures"], "converged_at": seq.converged_at,
                "top_boundary_error_3_20": top_error(eng.domain.samples, seq.extended["x"][-1].envelope()[1])}

    nlp = engine("sweep")        # the default: band ends by the sweep, hulls and the rest by NLP
    nlp_only = engine("nlp")     # every band end by the boundary NLPs

    grids = []
    for m in ((101, 201) if args.quick else (101, 201, 401)):
        t0 = time.perf_counter()
        tab = TransitionTable.build(model, GridSettings(state_points=res, control_points=m))
        g = grid_sequence(tab, "controllable", target)
        wall = time.perf_counter() - t0
        hi = g.extended_region("x", len(g.sets) - 1).envelope()[1]
        grids.append({"state_points": res, "control_points": m, "transitions": tab.n_transitions,
                      "build_seconds": tab.seconds, "wall_seconds": wall,
                      "transitions_per_second": tab.transitions_per_second,
                      "converged_at": g.converged_at,
                      "top_boundary_error_3_20": top_error(tab.state_axes[0], hi)})
    doc = {"benchmark": "regions", "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                                               "platform": platform.platform()},
           "nlp_engine": nlp, "nlp_engine_without_sweep": nlp_only, "grid_engine": grids,
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    atomic_write_text(args.out, dumps(doc))
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
