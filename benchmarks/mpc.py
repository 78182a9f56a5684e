"""Benchmark of the 3D IP's n-step MPC; writes JSON (default benchmarks/results/mpc.json).

For each horizon and fallback: the closed-loop evaluation of ``gaitsynth mpc`` (a grid of perturbed
initial states and noisy runs, 30 steps each, on the numeric ODE model) with the solve-time median
and 99th percentile *per control call* (the wall time of each call, every NLP it solved and the
explicit controller's step check included), with the NLPs interpreted by CasADi's virtual machine
and compiled to C (the default where a C compiler is found).  The bar of issues #15 and #43 for
the two-step MPC by default: a median <= 10 ms and p99 <= 50 ms per call on this machine, with a
success rate not lower than the NLP chain's.

The fallbacks (:attr:`gaitsynth.synthesis.mpc.MPCSettings.fallback`): ``chain``, the NLPs of the
shorter horizons, the least squares and a fresh start where the H-step equality fails;
``explicit``, the explicit controller's action there (synthesised once here, upright at the
goal speed, and shared by the runs) where its table covers the state and the model takes the
step, the chain elsewhere.  ``--deadline-ms`` adds runs with that budget per call.  Each run
reports how many control calls solved more than one NLP (``fallback_calls``), how many took the
explicit action (``explicit_calls``) and how many the deadline cut (``deadline_calls``), the p99 of
the calls that solved one NLP (``one_solve_ms_p99``), and the median and p99 of a single NLP solve
(``nlp_solve_ms_median``, ``nlp_solve_ms_p99``).  ``meets_bar`` judges the bar per control call;
``meets_bar_per_nlp_solve`` per NLP solve; ``explicit_not_lower`` whether the explicit fallback's
success is at least the chain's (the condition for making it the default).

Usage: python benchmarks/mpc.py [--out FILE] [--horizons 1 2 3] [--grid K] [--trials N]
       [--compiled both|yes|no] [--fallbacks chain explicit] [--goal heading|upright|still] [--deadline-ms MS]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitsynth.models.ip3d import IP3D
from gaitsynth.regions.plane.multistep import Goal, find_compiler
from gaitsynth.synthesis.explicit import explicit_controller
from gaitsynth.synthesis.mpc import MPC, EvaluationSettings, MPCSettings, evaluate_controller, explicit_goal

from gaitsynth.io import atomic_write_text, dumps

BAR_MS = (10.0, 50.0)
"""The two-step MPC's bar (median, p99) in ms per control call."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/mpc.json")
    ap.add_argument("--horizons", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--grid", type=int, default=7)
    ap.add_argument("--trials", type=int, default=24)
    ap.add_argument("--compiled", choices=("both", "yes", "no"), default="both")
    ap.add_argument("--fallbacks", nargs="+", choices=("chain", "explicit"), default=["chain", "explicit"])
    ap.add_argument("--goal", choices=("heading", "upright", "still"), default="heading",
                    help="heading: upright at 0.3, heading 0 (the default of gaitsynth mpc); upright: any heading")
    ap.add_argument("--deadline-ms", type=float, default=None, help="also run each fallback with this budget per call")
    a = ap.parse_args(argv)
    model, goal = IP3D(), Goal(a.goal, 0.3, 0.0)
    t0 = time.perf_counter()
    explicit = explicit_controller(model, explicit_goal(goal)) if "explicit" in a.fallbacks else None
    synthesis_s = time.perf_counter() - t0
    rows = []
    deadlines = [None] + ([a.deadline_ms] if a.deadline_ms is not None else [])
    for compiled in {"both": (False, True), "yes": (True,), "no": (False,)}[a.compiled]:
        for h in a.horizons:
            for fallback in a.fallbacks:
                for deadline in deadlines:
                    t0 = time.perf_counter()
                    settings = MPCSettings(compiled=compiled, fallback=fallback, deadline_ms=deadline)
                    ctl = MPC(model, h, goal, settings, explicit=explicit)   # build (compile, or load the cache)
                    build = time.perf_counter() - t0
                    t0 = time.perf_counter()
                    ev = evaluate_controller(model, ctl, goal, EvaluationSettings(grid=a.grid, trials=a.trials,
                                                                                  compare=False), horizon=h)
                    doc = ev.document()
                    explicit_calls = sum(e["mode"] == "explicit" for e in ctl.log)
                    deadline_calls = sum(bool(e.get("deadline")) for e in ctl.log)
                    rows.append({"horizon": h, "compiled": compiled, "fallback": fallback, "deadline_ms": deadline,
                                 "build_s": build, "wall_s": time.perf_counter() - t0,
                                 "explicit_calls": explicit_calls, "deadline_calls": deadline_calls,
                                 **{k: v for k, v in doc.items() if k not in ("success_map", "leans", "speeds")}})
                    print(f"H={h} compiled={compiled} fallback={fallback} deadline={deadline}: per call median "
                          f"{ev.solve_ms_median:.1f} ms, p99 {ev.solve_ms_p99:.1f} ms ({ev.fallback_calls} of "
                          f"{ev.solves} calls beyond one NLP, {explicit_calls} explicit, {deadline_calls} cut; the "
                          f"others' p99 {ev.one_solve_ms_p99:.1f} ms; one NLP solve: median "
                          f"{ev.nlp_solve_ms_median:.1f} ms, p99 {ev.nlp_solve_ms_p99:.1f} ms), success "
                          f"{100 * ev.success_rate:.1f}%", flush=True)
    two = [r for r in rows if r["horizon"] == 2 and r["deadline_ms"] is None]
    key = lambda r: f"compiled={r['compiled']}, fallback={r['fallback']}"   # noqa: E731
    chain = {r["compiled"]: r["success_rate"] for r in two if r["fallback"] == "chain"}
    doc = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "processor": platform.processor() or platform.machine(),
                       "load_average": os.getloadavg()},
           "goal": goal.label(),
           "bar": {"horizon": 2, "solve_ms_median": BAR_MS[0], "solve_ms_p99": BAR_MS[1], "per": "control call"},
           "meets_bar": {key(r): r["solve_ms_median"] <= BAR_MS[0] and r["solve_ms_p99"] <= BAR_MS[1] for r in two},
           "meets_bar_per_nlp_solve": {key(r): r["nlp_solve_ms_median"] <= BAR_MS[0]
                                       and r["nlp_solve_ms_p99"] <= BAR_MS[1] for r in two},
           "explicit_not_lower": {f"compiled={r['compiled']}": r["success_rate"] >= chain[r["compiled"]]
                                  for r in two if r["fallback"] == "explicit" and r["compiled"] in chain},
           "default_compiled": find_compiler() is not None,
           "default_fallback": MPCSettings().fallback,
           "default_fallback_by_horizon": {str(h): MPCSettings().fallback_for(h) for h in a.horizons},
           "explicit_synthesis_s": synthesis_s if explicit is not None else None,
           "runs": rows}
    atomic_write_text(a.out, dumps(doc))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
