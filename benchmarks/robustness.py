"""Benchmark of the closed-loop simulation; writes JSON (default benchmarks/results/robustness.json).

Times, for the thesis controller: the full Fig. 6.8 surface alone (10 × 10 (m_v, m_x) pairs,
bisection in m_p, 10,000 steps per run, seeds as given); ``gaitsynth robustness`` on its
defaults (:func:`gaitsynth.robustness`: the thresholds M_v, M_x, M_p with their failure modes and
the surface, 10,000 steps, 3 seeds) and one Pareto point's evaluation
(:func:`gaitsynth.synthesis.objectives.evaluate_objectives`, every objective, guaranteed tolerances included) against
the bars of issue #15 (30 s together, 2 s per point); and the simulation throughput in steps per
second.

Usage: python benchmarks/robustness.py [--out FILE] [--seeds K] [--points N] [--steps S]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitsynth.synthesis import design_context, simulate, thesis_controller, tolerance_surface
from gaitsynth.synthesis.objectives import OBJECTIVES, evaluate_objectives, single_controls
from gaitsynth.synthesis.robustness import RobustnessSettings, robustness

from gaitsynth.io import atomic_write_text, dumps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/robustness.json")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument("--steps", type=int, default=10_000)
    a = ap.parse_args(argv)
    ctx = design_context(resolution=401)
    ctl = thesis_controller(ctx)
    t0 = time.perf_counter()
    r = simulate(ctx.model, ctl, ctx.gait, steps=a.steps, m_v=np.full(100, 0.05), seed=0)
    single = time.perf_counter() - t0
    t0 = time.perf_counter()
    surf = tolerance_surface(ctx.model, ctl, ctx.gait, np.linspace(0, 0.092, a.points),
                             np.linspace(0, 0.082, a.points), steps=a.steps, seeds=a.seeds, p_hi=0.04)
    wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    rb = robustness(ctx, ctl, RobustnessSettings())
    defaults = time.perf_counter() - t0
    t0 = time.perf_counter()
    point = evaluate_objectives(ctx, single_controls(ctl), 1, tuple(OBJECTIVES), controllers=[ctl]).row(0)
    per_point = time.perf_counter() - t0
    doc = {"benchmark": "robustness", "cpus": os.cpu_count(), "surface_points": a.points ** 2,
           "steps": a.steps, "seeds": a.seeds, "surface_wall_seconds": wall,
           "surface_m_p_at_origin": float(surf[0, 0]),
           "batch_of_100_runs_seconds": single,
           "simulated_steps_per_second": 100 * a.steps / single,
           "failed_in_batch": int(r.failed.sum()),
           "robustness_defaults_seconds": defaults, "robustness_bar_seconds": 30.0,
           "robustness_M": {"v": rb.M_v, "x": rb.M_x, "p": rb.M_p},
           "pareto_point_seconds": per_point, "pareto_point_bar_seconds": 2.0,
           "pareto_point_guaranteed": {k: point[f"guaranteed_{k}"] for k in "vxp"}}
    atomic_write_text(a.out, dumps(doc))
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
