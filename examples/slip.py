"""A model of your own, in one file: the spring-loaded inverted pendulum (SLIP).

Written with ``gs.step_model`` (``docs/models.md``), outside the package; its regions come out of
both engines, the parametric boundary NLPs and the brute-force grid.

The model: a point mass m = 80 kg on a massless leg spring (k = 8200 N/m, rest length L0 = 1 m),
g = 9.81, the total energy fixed at that of the apex at height 0.85 m with forward speed 5.5 m/s.
State: the normalised apex height s = m g y / E.  Control: the angle of attack α, the leg angle
from the vertical at touchdown with the foot ahead of the body, α in [-10°, 70°].  A step: flight
from the apex until the foot (L0 cos α below the body) touches the ground, stance on the spring
until the leg is back at rest length, flight to the next apex.  Failures: the foot starts below
the ground, the body touches the ground, the forward velocity reverses during stance, no next
apex (moving down at lift-off, or no lift-off).

The stance has no closed form: its duration T is the model's *event*, defined by the residual
|r(T)|² - L0² = 0 of a fixed-step RK4 integration (the same expressions numerically and in
CasADi).  Numerically :func:`stance_duration` finds T by marching to the first lift-off and a few
Newton steps on that residual; in the NLPs T is a decision variable with the residual as an
equality.  Interior RK4 nodes carry the path conditions (leg compressed, body above ground,
forward velocity >= 0).

Run: ``python examples/slip.py [--json out.json] [--quick]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from typing import Any

import numpy as np

import gaitsynth as gs
from gaitsynth.io import atomic_write_text, dumps

T_MAX = 3.0
"""Longest stance searched for a lift-off [s]."""
MARCH_STEP = 0.005
"""Step of the march that brackets the first lift-off [s]."""


def energy(p: Any) -> float:
    """E = m g y0 + ½ m v0² of the reference apex [J]."""
    return p.mass * p.gravity * p.apex_height + 0.5 * p.mass * p.apex_speed ** 2


def _rhs(ops: Any, z: list[Any], k_m: float, L0: float, g: float) -> list[Any]:
    """Stance dynamics relative to the foot: r̈ = (k/m)(L0/|r| - 1) r - g e_y."""
    x, y, vx, vy = z
    c = k_m * (L0 / ops.sqrt(x * x + y * y) - 1)
    return [vx, vy, c * x, c * y - g]


def _rk4(ops: Any, z: list[Any], h: Any, k_m: float, L0: float, g: float) -> list[Any]:
    k1 = _rhs(ops, z, k_m, L0, g)
    k2 = _rhs(ops, [a + h / 2 * b for a, b in zip(z, k1)], k_m, L0, g)
    k3 = _rhs(ops, [a + h / 2 * b for a, b in zip(z, k2)], k_m, L0, g)
    k4 = _rhs(ops, [a + h * b for a, b in zip(z, k3)], k_m, L0, g)
    return [a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(z, k1, k2, k3, k4)]


def touchdown(ops: Any, p: Any, s: Any, alpha: Any) -> tuple[list[Any], Any]:
    """Stance start relative to the foot and the drop from the apex to touchdown."""
    E = energy(p)
    y = s * E / (p.mass * p.gravity)                             # apex height
    vx = ops.sqrt(ops.fmax(2 * E * (1 - s) / p.mass, 0))         # forward speed (energy)
    y_td = p.rest_length * ops.cos(alpha)
    drop = y - y_td
    vy = -ops.sqrt(2 * p.gravity * ops.fmax(drop, 0))
    return [-p.rest_length * ops.sin(alpha), y_td, vx, vy], drop


def stance(ops: Any, p: Any, z: list[Any], t: Any) -> list[list[Any]]:
    """The RK4 nodes of the stance over [0, t] (``substeps`` steps)."""
    nodes = [z]
    for _ in range(p.substeps):
        nodes.append(_rk4(ops, nodes[-1], t / p.substeps, p.stiffness / p.mass, p.rest_length, p.gravity))
    return nodes


def stance_duration(p: Any, state: np.ndarray, control: np.ndarray) -> np.ndarray:
    """The stance duration of each step: march (RK4, step :data:`MARCH_STEP`) to the first return
    to rest length, then Newton on the residual of the model's own discretisation.  NaN where the
    leg does not compress at touchdown or does not lift off by :data:`T_MAX`."""
    s, a = state[..., 0], control[..., 0]
    shape = s.shape
    s, a = s.ravel(), a.ravel()
    L2, k_m = p.rest_length ** 2, p.stiffness / p.mass
    with np.errstate(all="ignore"):
        z0, _ = touchdown(gs.models.NUMPY, p, s, a)
        z0 = [np.broadcast_to(c, s.shape).astype(float) for c in z0]
        rdot = z0[0] * z0[2] + z0[1] * z0[3]
        T = np.full(s.shape, np.nan)
        todo = np.flatnonzero((rdot < 0) & np.isfinite(s) & np.isfinite(a))   # the foot row judges drop < 0
        z, t = [c[todo] for c in z0], 0.0
        while len(todo) and t < T_MAX:
            nxt = _rk4(gs.models.NUMPY, z, MARCH_STEP, k_m, p.rest_length, p.gravity)
            f0, f1 = z[0] ** 2 + z[1] ** 2 - L2, nxt[0] ** 2 + nxt[1] ** 2 - L2
            out = (f0 <= 0) & (f1 >= 0) & (f1 > f0)
            if out.any():
                frac = np.where(f1[out] > f0[out], -f0[out] / (f1[out] - f0[out]), 1.0)
                T[todo[out]] = t + np.clip(frac, 0.0, 1.0) * MARCH_STEP
            todo, z = todo[~out], [c[~out] for c in nxt]
            t += MARCH_STEP
        found = np.flatnonzero(np.isfinite(T))
        T[found] = _newton(p, s[found], a[found], T[found])
    return T.reshape(shape + (1,))


def _newton(p: Any, s: np.ndarray, a: np.ndarray, t: np.ndarray, iters: int = 8) -> np.ndarray:
    """Refine lift-off times on the N-substep RK4 stance: |r_N(T)|² = L0² (NaN where Newton does
    not converge to 1e-10)."""
    z0 = [np.asarray(c, float) for c in touchdown(gs.models.NUMPY, p, s, a)[0]]
    f = np.full(t.shape, np.inf)
    for _ in range(iters):
        x, y, vx, vy = stance(gs.models.NUMPY, p, z0, t)[-1]
        f = x * x + y * y - p.rest_length ** 2
        if np.all(np.abs(f) < 1e-13):
            break
        slope = 2 * (x * vx + y * vy)
        t = t - f / np.where(np.abs(slope) > 1e-12, slope, np.nan)
    return np.where(np.abs(f) < 1e-10, t, np.nan)


# -- the model -------------------------------------------------------------------------------------
@gs.step_model(
    name="slip", state={"s": (0, 1)}, controls={"alpha": (math.radians(-10), math.radians(70))},
    params={"mass": (80.0, 1e-6, None), "stiffness": (8200.0, 1e-6, None), "rest_length": (1.0, 1e-6, None),
            "gravity": (9.81, 1e-6, None), "apex_height": (0.85, 1e-6, None), "apex_speed": (5.5, 0, None),
            "substeps": (40, 8, 1000)},
    failures={"foot_below_ground": "the foot starts below the ground: the apex is lower than L0 cos α",
              "body_on_ground": "the body touches the ground during stance",
              "velocity_reverses": "the forward velocity reverses during stance",
              "no_apex": "no next apex: no lift-off, or moving down at lift-off"},
    events={"t_stance": (1e-3, T_MAX)}, solve_events=stance_duration, event_failure="no_apex",
    next_state_names=("s1",))
def SLIP(ops, p, s, alpha, t_stance):
    """The SLIP's apex-to-apex map (module docstring)."""
    z0, drop = touchdown(ops, p, s, alpha)
    nodes = stance(ops, p, z0, t_stance)
    x1, y1, vx1, vy1 = nodes[-1]
    inner = range(1, p.substeps)
    fall = ops.sqrt(2 * ops.fmax(drop, 0) / p.gravity)
    return gs.models.Outcome(
        next_state=p.mass * p.gravity * (y1 + vy1 * vy1 / (2 * p.gravity)) / energy(p),
        rows={"foot_below_ground": -drop, "body_on_ground": [-nodes[k][1] for k in inner],
              "velocity_reverses": [-nodes[k][2] for k in range(1, p.substeps + 1)],
              "no_apex": [nodes[k][0] ** 2 + nodes[k][1] ** 2 - p.rest_length ** 2 for k in inner] + [-vy1]},
        step_time=fall + t_stance, duration=fall + t_stance + vy1 / p.gravity,
        residuals=[x1 * x1 + y1 * y1 - p.rest_length ** 2])


# -- the script ------------------------------------------------------------------------------------
def _intervals(seq: gs.regions.RegionSequence, start: int) -> dict[str, Any]:
    out = {str(n): seq.sets[n].to_list() for n in range(start, len(seq.sets))}
    out["inf"] = seq.infinity.to_list() if seq.limit.known else None
    return out


def _extended(seq: gs.regions.RegionSequence) -> dict[str, Any]:
    """The extended regions in the schema of ``gaitsynth regions`` (samples under "v0")."""
    regions = seq.extended["alpha"]
    block: dict[str, Any] = {"state": "s", "v0": seq.domain.samples.tolist()}
    block.update({str(n): r.to_json() for n, r in enumerate(regions) if r is not None})
    block["inf"] = seq.extended_infinity("alpha").to_json()
    return {"alpha": block}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Regions of the SLIP by both engines (gaitsynth, a user model).")
    ap.add_argument("--json", metavar="FILE|-", help="write the regions as JSON (the schema of gaitsynth regions)")
    ap.add_argument("--quick", action="store_true", help="coarse resolutions (a smoke test)")
    ap.add_argument("--resolution", type=int, help="state samples (default 201, quick 21)")
    a = ap.parse_args(argv)
    res = a.resolution or (21 if a.quick else 201)
    if res < 3:
        print("slip.py: error: --resolution must be >= 3", file=sys.stderr)
        return 2
    model = SLIP()
    t0 = time.perf_counter()
    nlp = gs.regions.NLPSettings(batch=1, single="ipopt")   # long stance integrations: see docs/models.md
    v = gs.viable(model, resolution=res, n_max=30, nlp=nlp)
    v_grid = gs.viable(model, engine="grid", grid=gs.regions.GridSettings(state_points=res, control_points=81 if a.quick else 401))
    s_target = model.params.apex_height * model.params.mass * model.params.gravity / energy(model.params)
    c = gs.controllable(model, s_target, resolution=res, n_max=30, nlp=nlp)
    ratio = c.sets[min(2, c.n)].measure / c.infinity.measure if c.infinity.measure > 0 else float("nan")
    seconds = time.perf_counter() - t0
    if a.json != "-":
        print(f"SLIP (m = {model.params.mass:g} kg, k = {model.params.stiffness:g} N/m, L0 = "
              f"{model.params.rest_length:g} m, E = {energy(model.params):.2f} J), state s = m g y / E")
        for n in range(1, len(v.sets)):
            print(f"  V_{n:<3} = {v.sets[n]}")
        print(f"  V_∞ = V_{v.converged_at} = {v.infinity}  (the sequence converged after {v.converged_at} steps)"
              if v.converged_at is not None else f"  V_n did not converge by n = {v.n}: last {v.last}")
        print(f"  grid engine: V_∞ = {v_grid.infinity} (converged at {v_grid.converged_at})")
        lo, hi = v.extended_infinity("alpha").envelope()
        inside = ~np.isnan(lo)
        if inside.any():
            print(f"  V̄_∞^α: α from {math.degrees(np.nanmin(lo)):.2f}° to {math.degrees(np.nanmax(hi)):.2f}° over "
                  f"{inside.sum()} of {len(lo)} samples")
        print(f"target apex s_t = {s_target:.5f} (0.85 m): C_1 = {c.sets[1]}, C_2 = {c.sets[min(2, c.n)]}, "
              f"C_∞ = {c.infinity} (C_{c.converged_at}); μ(C_2)/μ(C_∞) = {ratio:.4f}")
        print(f"{v.log['nlp_solves'] + c.log['nlp_solves']} NLP solves, {seconds:.1f} s")
    doc = {"model": "slip", "params": dataclasses.asdict(model.params), "energy": energy(model.params),
           "state_names": ["s"], "control_names": ["alpha"],
           "viable": _intervals(v, 0), "viable_converged_at": v.converged_at, "steps_to_converge": v.converged_at,
           "extended": _extended(v),
           "grid": {"viable": _intervals(v_grid, 0), "viable_converged_at": v_grid.converged_at,
                    "transitions": v_grid.log["transitions"]},
           "target": c.target.to_list(), "controllable": _intervals(c, 1), "converged_at": c.converged_at,
           "two_step_ratio": ratio, "checks": v.check() + c.check(),
           "solver": {"viable": {k: v.log[k] for k in ("nlp_solves", "failures", "infeasible", "seconds")},
                      "controllable": {k: c.log[k] for k in ("nlp_solves", "failures", "infeasible", "seconds")}},
           "seconds": seconds}
    if a.json == "-":
        sys.stdout.write(dumps(doc))
    elif a.json:
        atomic_write_text(a.json, dumps(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
