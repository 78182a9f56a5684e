"""The explicit 3D controller against the 1-, 2- and 3-step MPC on the same closed-loop runs
(`gaitsynth mpc`'s protocol: a 7 x 7 grid of perturbed states and 24 noisy runs of 30 steps,
upright goal at 0.3, any heading), and the lookahead check on the heading goal (states the 2-step
MPC recovers and the 3-step one does not).  Writes benchmarks/results/explicit.json.

    python benchmarks/explicit.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

import gaitsynth as gs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 3 x 3 grid and 4 noisy runs")
    args = ap.parse_args()
    model = gs.IP3D()
    proto = gs.mpc.EvaluationSettings(grid=3 if args.quick else 7, trials=4 if args.quick else 24, steps=30, compare=False)
    out: dict[str, object] = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
                              "protocol": {"grid": proto.grid, "trials": proto.trials, "steps": proto.steps,
                                           "disturbance": list(proto.disturbance)}}
    upright = gs.mpc.Goal("upright", 0.3)
    t0 = time.perf_counter()
    ctl = gs.mpc.explicit_controller(model, upright)
    synth = time.perf_counter() - t0
    evals = {}
    t0 = time.perf_counter()
    evals["explicit"] = gs.mpc.evaluate_controller(model, ctl, upright, proto)
    walls = {"explicit": time.perf_counter() - t0}
    for h in (1, 2, 3):
        t0 = time.perf_counter()
        evals[f"mpc{h}"] = gs.mpc.evaluate_mpc(model, h, upright, proto)
        walls[f"mpc{h}"] = time.perf_counter() - t0
    ref = evals["mpc2"].success_map.ravel()
    rows = {}
    for name, ev in evals.items():
        mine = ev.success_map.ravel()
        rows[name] = {"success_rate": ev.success_rate, "grid_recovered": int(mine.sum()),
                      "grid_runs": int(mine.size), "noisy_success_rate": ev.noisy_success_rate,
                      "recovered_of_mpc2": int((mine & ref).sum()), "mpc2_recovered": int(ref.sum()),
                      "steps_to_recover_median": ev.steps_to_recover_median,
                      "ms_median": ev.solve_ms_median, "ms_p99": ev.solve_ms_p99, "wall_s": round(walls[name], 2)}
    out["upright"] = {"synthesis_s": round(synth, 2), "controllers": rows}
    heading = gs.mpc.Goal("heading", 0.3, 0.0)
    lookahead = {}
    for h in (2, 3):
        ev = gs.mpc.evaluate_mpc(model, h, heading, proto)
        lookahead[h] = ev
    two, three = (lookahead[h].success_map.ravel() for h in (2, 3))
    out["heading_lookahead"] = {"mpc2_recovered": int(two.sum()), "mpc3_recovered": int(three.sum()),
                                "lost_by_mpc3": int((two & ~three).sum()),
                                "noisy": {str(h): lookahead[h].noisy_success_rate for h in (2, 3)}}
    path = Path(__file__).parent / "results" / ("explicit-quick.json" if args.quick else "explicit.json")
    path.parent.mkdir(exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(out, indent=1, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))
    tmp.replace(path)
    print(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    main()
