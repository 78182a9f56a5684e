"""Benchmark of the robustness limit; writes JSON (default benchmarks/results/robust_limit.json).

Times M*_v, M*_x, M*_p of Ranger's IP proxy by the robust grid engine (state and control nodes as
given), M*_v by the boundary NLPs, and the thesis controller's guaranteed tolerances (closed-loop
robust invariant set on 4000 cells), with peak memory of the process.

Usage: python benchmarks/robust_limit.py [--out FILE] [--states N] [--x-nodes N] [--p-nodes N] [--tol T]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gaitsynth as gs
from gaitsynth.io import atomic_write_text, dumps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/robust_limit.json")
    ap.add_argument("--states", type=int, default=401)
    ap.add_argument("--x-nodes", type=int, default=181)
    ap.add_argument("--p-nodes", type=int, default=121)
    ap.add_argument("--tol", type=float, default=1e-4)
    a = ap.parse_args(argv)
    model = gs.ranger()
    grid = gs.regions.GridSettings(state_points=a.states, control_points=(a.x_nodes, a.p_nodes))
    rows = []
    for kind in "vxp":
        t0 = time.perf_counter()
        lim = gs.robust.robustness_limit(model, kind, nominal=0.19,
                                  settings=gs.robust.LimitSettings(engine="grid", grid=grid, tol=a.tol, sweep=0))
        rows.append({"engine": "grid", "kind": kind, "M_star": lim.M_star, "M_star_nominal": lim.M_star_nominal,
                     "kernels": len(lim.evaluations), "seconds": time.perf_counter() - t0,
                     "transitions": lim.log["transitions"], "noise_resolution": lim.log.get("noise_resolution")})
    t0 = time.perf_counter()
    lim = gs.robust.robustness_limit(model, "v", nominal=0.19, settings=gs.robust.LimitSettings(resolution=21, tol=a.tol, sweep=0))
    rows.append({"engine": "nlp", "kind": "v", "M_star": lim.M_star, "kernels": len(lim.evaluations),
                 "seconds": time.perf_counter() - t0, "nlp_solves": lim.log["nlp_solves"]})
    ctx = gs.design_context(model, resolution=401)
    ctl = gs.thesis_controller(ctx)
    guaranteed = []
    for kind in "vxp":
        t0 = time.perf_counter()
        g = gs.robust.guaranteed_tolerance(model, ctl, kind, ctx.gait.v)
        guaranteed.append({"kind": kind, "m": g.m, "seconds": time.perf_counter() - t0,
                           "closed_loop_steps": g.log["closed_loop_steps"]})
    doc = {"benchmark": "robust_limit", "cpus": os.cpu_count(), "grid": [a.states, a.x_nodes, a.p_nodes],
           "tol": a.tol, "limits": rows, "guaranteed": guaranteed,
           "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    atomic_write_text(a.out, dumps(doc))
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
