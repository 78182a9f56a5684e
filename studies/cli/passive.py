"""``gaitsynth passive``: the passive simplest walker's gaits, basin, and the comparison with the IP."""

from __future__ import annotations

import argparse
import math
from typing import Any

import gaitsynth as gs

from ..passive_walker import ip_yardstick
from .common import UsageError, emit_json, integer, number, output_file

MAX_RESOLUTION = 401
MAX_STEPS = 2000
MAX_WORK = 401 * 401 * 40
"""The caps of --resolution, --steps and of resolution² x steps: the default basin (61 x 61, 40
steps) takes seconds, the largest allowed ones (401 x 401 x 40, 61 x 61 x 1728) about a minute
on two cores."""


def add(sub: Any) -> None:
    p = sub.add_parser("passive", help="the passive simplest walker: gaits, basin, comparison with the IP",
                       description="Periodic gaits (Newton on the step map, Floquet multipliers) of the simplest "
                       "walker on slope G, the basin of the stable gait on a K x K grid of the thesis' axes, and its "
                       "area relative to the IP's C̄_∞^x (thesis Sec. 3.3).")
    p.add_argument("--slope", required=True, type=number("--slope", low=0, strict=True, allow_inf=False),
                   help="slope γ in radians, 0 < γ < π/4 (the gaits in seconds at any of them)")
    p.add_argument("--resolution", type=integer("--resolution", low=3, high=MAX_RESOLUTION), default=61,
                   help=f"grid points per axis (3..{MAX_RESOLUTION})")
    p.add_argument("--steps", type=integer("--steps", low=1, high=MAX_STEPS), default=40,
                   help=f"steps simulated per state (1..{MAX_STEPS}; --resolution² x --steps <= {MAX_WORK}, "
                   "about a minute)")
    p.add_argument("--json", metavar="FILE|-", type=output_file("--json"), help="write the result as JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if not args.slope < math.pi / 4:
        raise UsageError(f"--slope must be > 0 and < π/4 (0.785), got {args.slope:g}")
    if args.resolution**2 * args.steps > MAX_WORK:
        raise UsageError(f"--resolution² x --steps must be <= {MAX_WORK} (401² x 40), "
                         f"got {args.resolution}² x {args.steps}")
    try:
        found = gs.walker.passive_gaits(args.slope)
    except gs.GaitsynthError as exc:    # the continuation's budget: names the slope
        raise UsageError(str(exc).replace("slope", "--slope", 1)) from None
    doc: dict[str, Any] = {"slope": args.slope, "gaits": [
        {"kind": g.kind, "theta": g.theta, "thetadot": g.thetadot, "period": g.period,
         "multipliers": [[float(m.real), float(m.imag)] for m in g.multipliers], "stable": g.stable,
         "midstance_velocity": g.midstance_velocity} for g in found]}
    stable = [g for g in found if g.stable]
    if not stable:
        doc.update({"basin_area": None, "ip_region_area": None, "area_ratio": None,
                    "note": "no stable one-step gait at this slope" + ("" if found else " (no gait found)")})
    else:
        b = gs.walker.passive_basin(args.slope, stable[0], resolution=args.resolution, steps=args.steps)
        ip_area = ip_yardstick(b).extended_infinity("x").measure
        doc.update({"basin_area": b.area, "ip_region_area": ip_area, "area_ratio": b.area / ip_area,
                    "viable_area_steps": b.viable_area, "steps": b.steps,
                    "grid": {"v": [float(b.v_axis[0]), float(b.v_axis[-1])],
                             "x": [float(b.x_axis[0]), float(b.x_axis[-1])], "resolution": args.resolution},
                    "mapping": "v = |θ'| at the midstance before the heel strike (energy conserved in stance), "
                               "x = 2 sin θ⁺ (step size of that heel strike)"})
    emit_json(args.json, doc)
    if args.json != "-":
        for g in found:
            mult = ", ".join(f"{complex(m):.4g}" for m in g.multipliers)
            print(f"{g.kind:>13}: θ = {g.theta:.12f}, θ' = {g.thetadot:.12f}, period {g.period:.6f}, "
                  f"multipliers {mult} ({'stable' if g.stable else 'unstable'})")
        if doc.get("basin_area") is None:
            print(doc["note"])
        else:
            print(f"basin area {doc['basin_area']:.6g}, IP C̄_∞^x area {doc['ip_region_area']:.6g}, "
                  f"ratio {100 * doc['area_ratio']:.3f}%")
    return 0
