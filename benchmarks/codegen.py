"""The compiled NLP libraries built two ways: build seconds and evaluation time of their functions;
writes JSON (default benchmarks/results/codegen.json).

For each horizon the 3D IP's feasibility NLP (the region grids' coarse one) is generated once and
built (1) as CasADi writes it at ``-O0`` (the build before the split) and (2) as the library cache
builds it now: split into pieces (:func:`gaitsynth.regions.plane.ccode.split_functions`) at
:data:`gaitsynth.regions.plane.ccode.OPTIMISED_FLAGS`.  Each library's Hessian of the Lagrangian,
constraint Jacobian and constraints are evaluated at the same random points (``Function.map``, so
that Python's call overhead is left out) and must agree to the bit.

Usage: python benchmarks/codegen.py [--horizons 1 2] [--goal heading] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca
import numpy as np
from gaitsynth.models.ip3d import IP3D
from gaitsynth.regions.plane.ccode import OPTIMISED_FLAGS, split_functions
from gaitsynth.regions.plane.multistep import MultiStepNLP, find_compiler, generate_source

from gaitsynth.io import atomic_write_text, dumps

FUNCTIONS = ("nlp_hess_l", "nlp_jac_g", "nlp_g")
POINTS = 200


def _evaluate(library: str, name: str) -> tuple[float, np.ndarray]:
    f = ca.external(name, library)
    rng = np.random.default_rng(0)
    args = [np.tile(rng.uniform(0.1, 0.5, (f.size1_in(i), f.size2_in(i))), (1, POINTS)) for i in range(f.n_in())]
    mapped = f.map(POINTS)
    out = mapped(*args)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        mapped(*args)
        best = min(best, time.perf_counter() - t0)
    first = out[0] if isinstance(out, (list, tuple)) else out
    return best / POINTS * 1e3, np.asarray(ca.DM(first).nonzeros())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--goal", default="heading", choices=["upright", "still", "heading"])
    ap.add_argument("--out", default="benchmarks/results/codegen.json")
    a = ap.parse_args(argv)
    cc = find_compiler()
    if cc is None:
        print("codegen: needs a C compiler", file=sys.stderr)
        return 2
    rows = []
    for h in a.horizons:
        nlp = MultiStepNLP(IP3D(), h, a.goal, max_iter=80, compiled=False)
        with tempfile.TemporaryDirectory() as tmp:
            source = generate_source(nlp.solver, tmp, "nlp")
            (Path(tmp) / "split.c").write_text(split_functions(source.read_text()))
            row: dict[str, Any] = {"horizon": h, "source_mb": source.stat().st_size / 1e6}
            results = {}
            for label, src, flags in (("O0", "nlp.c", ("-O0",)), ("split", "split.c", OPTIMISED_FLAGS)):
                lib = str(Path(tmp) / f"{label}.so")
                t0 = time.perf_counter()
                subprocess.run([cc, "-shared", "-fPIC", *flags, str(Path(tmp) / src), "-o", lib], check=True)
                row[f"build_s_{label}"] = time.perf_counter() - t0
                row[f"library_mb_{label}"] = Path(lib).stat().st_size / 1e6
                results[label] = {name: _evaluate(lib, name) for name in FUNCTIONS}
            for name in FUNCTIONS:
                (t0, v0), (t1, v1) = results["O0"][name], results["split"][name]
                row[name] = {"ms_O0": t0, "ms_split": t1, "speedup": t0 / t1,
                             "same_bits": bool(np.array_equal(v0.view(np.int64), v1.view(np.int64)))}
        rows.append(row)
        print(f"{h} steps: build {row['build_s_O0']:.1f} s -> {row['build_s_split']:.1f} s; "
              + ", ".join(f"{n} {row[n]['speedup']:.2f}x{'' if row[n]['same_bits'] else ' (BITS DIFFER)'}"
                          for n in FUNCTIONS), flush=True)
    doc = {"benchmark": "codegen", "goal": a.goal, "flags": list(OPTIMISED_FLAGS), "points": POINTS,
           "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "load_average": os.getloadavg()},
           "horizons": rows}
    atomic_write_text(a.out, dumps(doc))
    print(f"wrote {a.out}")
    return 0 if all(r[n]["same_bits"] for r in rows for n in FUNCTIONS) else 1


if __name__ == "__main__":
    sys.exit(main())
