"""A model of your own, in one file: the spring-loaded inverted pendulum (SLIP).

Written only against gaitsynth's public model protocol (``docs/models.md``), outside the package;
its regions come out of both engines, the parametric boundary NLPs and the brute-force grid.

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
CasADi).  Numerically :meth:`SLIP.events` finds T by marching to the first lift-off and a few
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
from typing import Any, ClassVar

import numpy as np

import gaitsynth as gs
from gaitsynth.io import atomic_write_text, dumps

ALPHA_MIN, ALPHA_MAX = math.radians(-10.0), math.radians(70.0)
T_MAX = 3.0
"""Longest stance searched for a lift-off [s]."""
MARCH_STEP = 0.005
"""Step of the march that brackets the first lift-off [s]."""


class SLIPFailure(gs.FailureReason):
    SUCCESS = 0, "no failure"
    STATE = 1, "apex height outside V_0: 0 <= s <= 1"
    ANGLE = 2, "angle of attack outside -10° <= α <= 70°"
    FOOT_BELOW_GROUND = 3, "the foot starts below the ground: the apex is lower than L0 cos α"
    BODY_ON_GROUND = 4, "the body touches the ground during stance"
    VELOCITY_REVERSES = 5, "the forward velocity reverses during stance"
    NO_APEX = 6, "no next apex: no lift-off, or moving down at lift-off"


@dataclasses.dataclass(frozen=True, kw_only=True)
class SLIPParams:
    """Mass [kg], spring stiffness [N/m], rest length [m], gravity, the apex that fixes the total
    energy (height [m], forward speed [m/s]), and the RK4 substeps of the stance."""

    mass: float = 80.0
    stiffness: float = 8200.0
    rest_length: float = 1.0
    gravity: float = 9.81
    apex_height: float = 0.85
    apex_speed: float = 5.5
    substeps: int = 40

    def __post_init__(self) -> None:
        for name in ("mass", "stiffness", "rest_length", "gravity", "apex_height"):
            gs.check_limit(name, getattr(self, name), low=0.0, strict=True, allow_inf=False)
        gs.check_limit("apex_speed", self.apex_speed, low=0.0, allow_inf=False)
        if not isinstance(self.substeps, int) or self.substeps < 8:
            raise gs.GaitsynthError(f"substeps must be an integer >= 8, got {self.substeps!r}")

    @property
    def energy(self) -> float:
        """E = m g y0 + ½ m v0² of the reference apex [J]."""
        return self.mass * self.gravity * self.apex_height + 0.5 * self.mass * self.apex_speed ** 2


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


class SLIP(gs.StepModel):
    """The SLIP's apex-to-apex map (module docstring)."""

    name: ClassVar[str] = "slip"
    state_names: ClassVar[tuple[str, ...]] = ("s",)
    control_names: ClassVar[tuple[str, ...]] = ("alpha",)
    event_names: ClassVar[tuple[str, ...]] = ("t_stance",)
    Failure: ClassVar[type[gs.FailureReason]] = SLIPFailure
    Params: ClassVar[type] = SLIPParams
    event_failure: ClassVar[int] = SLIPFailure.NO_APEX
    params: SLIPParams

    @property
    def next_state_names(self) -> tuple[str, ...]:
        return ("s1",)

    @property
    def state_box(self) -> gs.Box:
        return gs.Box(self.state_names, (0.0,), (1.0,))

    @property
    def control_box(self) -> gs.Box:
        return gs.Box(self.control_names, (ALPHA_MIN,), (ALPHA_MAX,))

    @property
    def event_box(self) -> gs.Box:
        return gs.Box(self.event_names, (1e-3,), (T_MAX,))

    @property
    def rows(self) -> tuple[gs.Row, ...]:
        F, n = SLIPFailure, self.params.substeps
        inner = range(1, n)
        return ((gs.Row("s_min", F.STATE), gs.Row("s_max", F.STATE), gs.Row("alpha_min", F.ANGLE),
                 gs.Row("alpha_max", F.ANGLE), gs.Row("foot_above_ground", F.FOOT_BELOW_GROUND))
                + tuple(gs.Row(f"body_above_ground_{k}", F.BODY_ON_GROUND) for k in inner)
                + tuple(gs.Row(f"moving_forward_{k}", F.VELOCITY_REVERSES) for k in range(1, n + 1))
                + tuple(gs.Row(f"leg_compressed_{k}", F.NO_APEX) for k in inner)
                + (gs.Row("rising_at_liftoff", F.NO_APEX),))

    # -- the equations, once for numpy and CasADi ------------------------------------------------
    def _touchdown(self, ops: Any, s: Any, alpha: Any) -> tuple[list[Any], Any, Any]:
        """Stance start relative to the foot, the apex height and the drop to touchdown."""
        P = self.params
        y = s * P.energy / (P.mass * P.gravity)                       # apex height
        vx = ops.sqrt(ops.fmax(2 * P.energy * (1 - s) / P.mass, 0))  # forward speed (energy)
        y_td = P.rest_length * ops.cos(alpha)
        drop = y - y_td
        vy = -ops.sqrt(2 * P.gravity * ops.fmax(drop, 0))
        return [-P.rest_length * ops.sin(alpha), y_td, vx, vy], y, drop

    def _stance(self, ops: Any, z: list[Any], t: Any) -> list[list[Any]]:
        P = self.params
        h = t / P.substeps
        nodes = [z]
        for _ in range(P.substeps):
            nodes.append(_rk4(ops, nodes[-1], h, P.stiffness / P.mass, P.rest_length, P.gravity))
        return nodes

    def _equations(self, ops: Any, state: Any, control: Any, *, timing: bool = True,
                   events: Any = ()) -> gs.Equations:
        (s,), (alpha,), (t,) = state, control, events
        P = self.params
        z0, y, drop = self._touchdown(ops, s, alpha)
        nodes = self._stance(ops, z0, t)
        x1, y1, vx1, vy1 = nodes[-1]
        L2 = P.rest_length ** 2
        rows = [-s, s - 1, ALPHA_MIN - alpha, alpha - ALPHA_MAX, -drop]
        rows += [-nodes[k][1] for k in range(1, P.substeps)]
        rows += [-nodes[k][2] for k in range(1, P.substeps + 1)]
        rows += [nodes[k][0] ** 2 + nodes[k][1] ** 2 - L2 for k in range(1, P.substeps)]
        rows += [-vy1]
        apex = y1 + vy1 * vy1 / (2 * P.gravity)
        s1 = P.mass * P.gravity * apex / P.energy
        fall = ops.sqrt(2 * ops.fmax(drop, 0) / P.gravity)
        return gs.Equations(next_state=[s1], rows=rows, step_time=fall + t,
                            duration=fall + t + vy1 / P.gravity if timing else None,
                            residuals=[x1 * x1 + y1 * y1 - L2])

    # -- the event, numerically ------------------------------------------------------------------
    def events(self, state: Any, control: Any) -> np.ndarray:
        """The stance duration of each step: march (RK4, step :data:`MARCH_STEP`) to the first
        return to rest length, then Newton on the residual of the model's own discretisation.
        NaN where the leg does not compress at touchdown or does not lift off by :data:`T_MAX`."""
        P = self.params
        s = np.broadcast_to(np.asarray(state, float)[..., 0], np.broadcast_shapes(
            np.shape(state)[:-1], np.shape(control)[:-1]))
        a = np.broadcast_to(np.asarray(control, float)[..., 0], s.shape)
        shape = s.shape
        s, a = s.ravel(), a.ravel()
        with np.errstate(all="ignore"):
            z0, _, drop = self._touchdown(gs.NUMPY, s, a)
            z0 = [np.broadcast_to(c, s.shape).astype(float) for c in z0]
            rdot = z0[0] * z0[2] + z0[1] * z0[3]
            T = np.full(s.shape, np.nan)
            todo = np.flatnonzero((rdot < 0) & np.isfinite(s) & np.isfinite(a))   # the foot row judges drop < 0
            z = [c[todo] for c in z0]
            L2 = P.rest_length ** 2
            t = 0.0
            k_m = P.stiffness / P.mass
            while len(todo) and t < T_MAX:
                nxt = _rk4(gs.NUMPY, z, MARCH_STEP, k_m, P.rest_length, P.gravity)
                f0 = z[0] ** 2 + z[1] ** 2 - L2
                f1 = nxt[0] ** 2 + nxt[1] ** 2 - L2
                out = (f0 <= 0) & (f1 >= 0) & (f1 > f0)
                if out.any():
                    frac = np.where(f1[out] > f0[out], -f0[out] / (f1[out] - f0[out]), 1.0)
                    T[todo[out]] = t + np.clip(frac, 0.0, 1.0) * MARCH_STEP
                keep = ~out
                todo, z = todo[keep], [c[keep] for c in nxt]
                t += MARCH_STEP
            found = np.flatnonzero(np.isfinite(T))
            T[found] = self._newton(s[found], a[found], T[found])
        return T.reshape(shape + (1,))

    def _newton(self, s: np.ndarray, a: np.ndarray, t: np.ndarray, iters: int = 8) -> np.ndarray:
        """Refine lift-off times on the N-substep RK4 stance: |r_N(T)|² = L0² (NaN where Newton
        does not converge to 1e-10)."""
        L2 = self.params.rest_length ** 2
        z0 = [np.asarray(c, float) for c in self._touchdown(gs.NUMPY, s, a)[0]]
        f = np.full(t.shape, np.inf)
        for _ in range(iters):
            x, y, vx, vy = self._stance(gs.NUMPY, z0, t)[-1]
            f = x * x + y * y - L2
            if np.all(np.abs(f) < 1e-13):
                break
            slope = 2 * (x * vx + y * vy)
            t = t - f / np.where(np.abs(slope) > 1e-12, slope, np.nan)
        return np.where(np.abs(f) < 1e-10, t, np.nan)


# -- the script ------------------------------------------------------------------------------------
def _intervals(seq: gs.RegionSequence, start: int) -> dict[str, Any]:
    out = {str(n): seq.sets[n].to_list() for n in range(start, len(seq.sets))}
    out["inf"] = seq.infinity.to_list() if seq.limit.known else None
    return out


def _extended(seq: gs.RegionSequence) -> dict[str, Any]:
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
    nlp = gs.NLPSettings(batch=1, single="ipopt")   # long stance integrations: see docs/models.md
    v = gs.viable(model, resolution=res, n_max=30, nlp=nlp)
    v_grid = gs.viable(model, engine="grid", grid=gs.GridSettings(state_points=res, control_points=81 if a.quick else 401))
    s_target = model.params.apex_height * model.params.mass * model.params.gravity / model.params.energy
    c = gs.controllable(model, s_target, resolution=res, n_max=30, nlp=nlp)
    ratio = c.sets[min(2, c.n)].measure / c.infinity.measure if c.infinity.measure > 0 else float("nan")
    seconds = time.perf_counter() - t0
    if a.json != "-":
        print(f"SLIP (m = {model.params.mass:g} kg, k = {model.params.stiffness:g} N/m, L0 = "
              f"{model.params.rest_length:g} m, E = {model.params.energy:.2f} J), state s = m g y / E")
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
    doc = {"model": "slip", "params": dataclasses.asdict(model.params), "energy": model.params.energy,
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
