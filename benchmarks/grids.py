"""Where the 3D study's membership grids spend their solves; writes JSON (default
benchmarks/results/grids.json).

The grids of :func:`gaitsynth.studies.ip3d_study` (C_1..C_n_max of its three goals, serially, on
the quick or the full study grid, with the study's compile settings) are run with every feasibility
NLP solve recorded (horizon, state, outcome, IPOPT iterations, seconds).  Each solve is filed by
the state's final membership (``steps`` of :class:`gaitsynth.regions.plane.grid.PlaneGrid`): at a
member found at k steps, a solve of horizon < k (a failure that decides it is not in C_{k-1}) or
of horizon k (the failed guesses before the witness, and the witness); at a state left without a
plan (undecided), every solve failed.  The split says what each kind of skipping rule could save:
nestedness (a member of C_n needs no solve for C_{n+1}) saves the solves of horizons above a
member's fewest steps, which the grid already never makes (``solves_above_fewest`` must be 0); a
proved outer bound saves the solves at undecided states; bisection along a row saves solves at
members and non-members inside the membership intervals.

Usage: python benchmarks/grids.py [--full] [--rows I ...] [--limited] [--no-outer-bound]
       [--goals upright still heading] [--out FILE]
"""

from __future__ import annotations

import argparse
import collections
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitsynth.models.ip3d import IP3D
from gaitsynth.regions.plane.grid import POLISH_SUBSTEPS, membership, takes_no_step
from gaitsynth.regions.plane.multistep import MultiStepNLP
from gaitsynth.studies.ip3d_study import GOALS, LIMITS, Ip3dSettings

from gaitsynth.io import atomic_write_text, dumps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/grids.json")
    ap.add_argument("--full", action="store_true", help="the full study grid (default: the quick one)")
    ap.add_argument("--rows", type=int, nargs="+", help="only these lean rows (indices) of the grid: a sample")
    ap.add_argument("--limited", action="store_true", help="the limited-actuation grids (the study's LIMITS)")
    ap.add_argument("--no-outer-bound", action="store_true",
                    help="solve the states proved outside V_1 too (regions.plane.grid.takes_no_step)")
    ap.add_argument("--goals", nargs="+", choices=[g.kind for g in GOALS], default=[g.kind for g in GOALS])
    a = ap.parse_args(argv)
    s = Ip3dSettings() if a.full else Ip3dSettings.quick()
    leans, speeds = s.axes()
    if a.rows:
        leans = leans[a.rows]
    model = IP3D(**LIMITS) if a.limited else IP3D()
    n_max = s.limited_n_max if a.limited else s.n_max
    log: list[dict[str, Any]] = []
    real = MultiStepNLP.solve

    def recorded(self: MultiStepNLP, state: Any, goal: Any, guess: Any = None) -> Any:
        plan = real(self, state, goal, guess)
        if self.extremise is None and self.substeps != POLISH_SUBSTEPS:   # the coarse feasibility NLPs (not the polish)
            log.append({"k": self.horizon, "state": (float(state[0]), float(state[1])), "ok": plan.success,
                        "iterations": plan.iterations, "s": plan.solve_s, "cap": plan.iterations >= self.max_iter})
        return plan

    MultiStepNLP.solve = recorded   # type: ignore[method-assign]
    goals = {}
    for goal in (g for g in GOALS if g.kind in a.goals):
        log.clear()
        t0 = time.perf_counter()
        grid = membership(model, goal, n_max, leans, speeds, compiled=s.grids_compiled,
                          compile_horizon=s.grids_compile_horizon, outer_bound=not a.no_outer_bound)
        wall = time.perf_counter() - t0
        steps = {(float(g), float(v)): int(grid.steps[i, j]) for i, g in enumerate(grid.gammas)
                 for j, v in enumerate(grid.speeds)}
        by: dict[str, list[dict[str, Any]]] = collections.defaultdict(list)
        for e in log:
            k = steps[e["state"]]
            by["at undecided states" if k == 0 else "below the fewest steps" if e["k"] < k
               else "at the fewest steps" if e["k"] == k else "above the fewest steps"].append(e)
        goals[goal.kind] = {
            "goal": goal.label(), "wall_s": wall, "states_in_v0": int((grid.steps >= 0).sum()),
            "members": {str(n): int((grid.steps == n).sum()) for n in range(1, n_max + 1)},
            "proved_outside": sum(takes_no_step(model, float(g), float(v)) for g in grid.gammas for v in grid.speeds
                                  if model.in_v0(g, v)),
            "undecided": grid.undecided, "unresolved": grid.unresolved, "mirrored_rows": grid.mirrored_rows,
            "solves": len(log), "solve_s": sum(e["s"] for e in log),
            "capped_solves": sum(e["cap"] for e in log),
            "split": {name: {"solves": len(es), "solve_s": sum(e["s"] for e in es),
                             "capped": sum(e["cap"] for e in es)} for name, es in by.items()},
            "solves_above_fewest": len(by.get("above the fewest steps", [])),
            "steps": grid.steps.tolist(),
            "undecided_states": sorted({e["state"] for e in by.get("at undecided states", [])}),
        }
        d = goals[goal.kind]
        print(f"{goal.label()}: {d['solves']} solves, {d['solve_s']:.1f} s in IPOPT ({wall:.1f} s wall); "
              + "; ".join(f"{k}: {v['solves']} solves, {v['solve_s']:.1f} s" for k, v in d["split"].items()), flush=True)
    MultiStepNLP.solve = real   # type: ignore[method-assign]
    doc = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "processor": platform.processor() or platform.machine(),
                       "load_average": os.getloadavg()},
           "limits": LIMITS if a.limited else {}, "outer_bound": not a.no_outer_bound,
           "grid": "full" if a.full else "quick", "rows": a.rows, "leans": leans.tolist(), "speeds": len(speeds), "n_max": n_max,
           "goals": goals}
    atomic_write_text(a.out, dumps(doc))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
