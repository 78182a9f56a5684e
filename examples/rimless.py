"""A model of your own in fifteen lines: the rimless wheel on a slope, its spoke half-angle a
per-step control (``gs.step_model``, docs/models.md).

The physics (leg length l = 1, g = 1, time in √(l/g)): the state is the angular velocity ω at
midstance (stance spoke vertical).  The wheel rolls as an inverted pendulum, ω² = ω0² + 2(1 − cos θ),
to the impact at θ = γ + α (slope γ, spokes 2α apart, both feet on the slope); the impact keeps the
angular momentum about the new foot, ω⁺ = cos(2α) ω⁻; the new spoke starts at θ = γ − α and rolls
up to the vertical, ω1² = cos²(2α) ω⁻² − 2(1 − cos(α − γ)).  It fails where the new spoke lands past
the vertical (α < γ), where the wheel leaves the ground (ω² > cos θ, worst just before the impact:
ω0² > 3 cos(γ + α) − 2), or where it rolls back before the next midstance (ω1² < 0).  So V_n's upper
end is √(3 cos(γ + α_min) − 2) for every n, which the script checks.

Run: ``python examples/rimless.py [--resolution N] [--json FILE|-]``; or
``gaitsynth regions --model examples/rimless.py:RimlessWheel`` (target ω = 0.5, or ``--target``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import gaitsynth as gs


# -- the model (15 lines) --------------------------------------------------------------------------
@gs.step_model(name="rimless", state={"omega": (0, 1)}, controls={"alpha": ("alpha_min", "alpha_max")},
               params={"slope": (0.1, 0, 0.5), "alpha_min": (0.2, 0, 1.5), "alpha_max": (0.5, 0, 1.5)},
               failures={"uphill": "the new spoke lands past the vertical (alpha < slope)",
                         "flies": "the wheel leaves the ground before the impact (ω² > cos θ)",
                         "stalls": "the wheel rolls back before the next midstance"},
               encode="square", target=0.5)
def RimlessWheel(ops, p, omega, alpha):
    """The rimless wheel's midstance-to-midstance map (module docstring)."""
    c = ops.cos(p.slope + alpha)                           # the stance spoke at the impact: θ = γ + α
    before = omega**2 + 2 * (1 - c)                        # ω⁻² (energy)
    after = ops.cos(2 * alpha)**2 * before - 2 * (1 - ops.cos(alpha - p.slope))   # impact, roll to vertical
    return gs.models.Outcome(next_state=ops.sqrt(ops.fmax(after, 0)), successor=after,
                      rows={"uphill": p.slope - alpha, "flies": before - c, "stalls": -after})


# -- the script ------------------------------------------------------------------------------------
def closed_form_top(model: RimlessWheel) -> float:
    """√(3 cos(γ + α_min) − 2): the upper end of every V_n (n >= 1)."""
    p = model.params
    return math.sqrt(3 * math.cos(p.slope + p.alpha_min) - 2)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Viable regions of the rimless wheel against their closed form.")
    ap.add_argument("--resolution", type=int, default=201, help="state samples (>= 3, default 201)")
    ap.add_argument("--json", metavar="FILE|-", help="write the error against the closed form as JSON")
    a = ap.parse_args(argv)
    if a.resolution < 3:
        print("rimless.py: error: --resolution must be >= 3", file=sys.stderr)
        return 2
    model = RimlessWheel()
    v = gs.viable(model, resolution=a.resolution, n_max=10)
    top = closed_form_top(model)
    errors = [abs(v.sets[n].intervals[-1, 1] - top) for n in range(1, len(v.sets))]
    lo_err = max(abs(v.sets[n].intervals[0, 0]) for n in range(1, len(v.sets)))
    doc = {"model": "rimless", "params": dataclasses.asdict(model.params), "closed_form_top": top,
           "viable_inf": v.infinity.to_list(), "converged_at": v.converged_at,
           "max_error_top": max(errors), "max_error_bottom": lo_err, "checks": v.check()}
    if a.json == "-":
        sys.stdout.write(gs.io.dumps(doc))
    else:
        print(f"rimless wheel {model.params}: V_∞ = {v.infinity} (V_{v.converged_at})")
        print(f"  closed form √(3cos(γ+α_min)−2) = {top:.12f}; largest error of V_1..V_{v.n}'s upper end: {max(errors):.2e}")
        if a.json:
            gs.io.atomic_write_text(a.json, gs.io.dumps(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
