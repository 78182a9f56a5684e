"""The 3D inverted pendulum (IP) with push-off and a footstep on the ground (thesis App. E).

Non-dimensional (m = l = g = 1), y vertical.  In stance the hip is a point mass on a massless leg of
length 1 pivoting at the foot (a spherical pendulum): with r the hip relative to the foot and
v = ṙ,

    r̈ = F r - e_y,   F = (r_y - |v|²) / |r|²   (leg compression, must stay >= 0).

**Midstance** is a local maximum of the hip height.  There v is horizontal and perpendicular to
the leg, so the hip is *beside* the foot: in the local frame (origin at the stance foot, x along
the velocity, z across it) r = (0, cos γ, sin γ) and v = (v, 0, 0).  The state is the signed lean
γ (γ > 0: the hip on the +z side of the foot) and the speed v >= 0; the heading φ of the velocity
is carried separately (a region depends only on the heading relative to its target's).

**A step**, with controls chosen at midstance: the footstep (x, z) in the local frame and the
push-off p.  Collision is the first instant with |r - f| = 1, f = (x, 0, z).  Just before it the
impulse p acts along the stance leg, v' = v + p r; the plastic impact along the new leg
n = r - f removes v'·n: v⁺ = v' - (v'·n) n, whose ground impulse -(v'·n) must be >= 0.  The new
stance runs to the next midstance, where (γ1, v1) and the heading change Δφ are read off.

Two conserved quantities of a stance make the next midstance exact without integration:
the energy E = |v|²/2 + r_y and the angular momentum about the vertical L = r_z v_x - r_x v_z.
The height obeys ẏ² = f(y) = 2(E - y)(1 - y²) - L², so the next midstance height is the root of
f between the collision height and 1, with v1² = 2(E - y1) and v1 sin γ1 = L.  The thesis'
targets with γ = 0 are therefore L = 0 and E = 1 + v_t²/2 right after the heel strike.

Two forms: :meth:`IP3D.step` integrates both stances with ``scipy.integrate.solve_ivp`` and
events (the numeric model, used for simulation and replay); :meth:`IP3D.symbolic` is the same map
in CasADi by fixed-step RK4 with the two event times as free inputs whose defining equations are
returned as residuals, for the NLPs (the MPC and the region problems).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, ClassVar

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from .. import work
from ..errors import ParameterError
from .base import Box, FailureReason, Model, Row, StepResult, check_limit

__all__ = ["IP3D", "IP3DFailure", "IP3DParams", "IP3DStep", "midstance_frame", "stance_rhs", "next_footstep"]

SYMBOLIC_SUBSTEPS = 120
"""RK4 substeps per stance phase of :attr:`IP3D.symbolic` (agrees with the ODE to < 1e-8)."""

T_CAP = 30.0
"""Longest stance phase the numeric model integrates before it calls the step failed."""


class IP3DFailure(FailureReason):
    SUCCESS = 0, "no failure"
    STATE = 1, "initial state outside V_0: v0 >= 0, |gamma0| < pi/2, leg force cos(gamma0) - v0^2 >= 0"
    NEGATIVE_PUSHOFF = 2, "negative push-off: p >= 0"
    PUSHOFF_LIMIT = 3, "push-off above its limit: p <= p_max"
    STEP_LENGTH_LIMIT = 4, "step length above its limit: |x| <= x_max"
    STEP_WIDTH_LIMIT = 5, "step width above its limit: |z| <= z_max"
    FOOT_IN_REACH = 6, "footstep within leg reach at midstance: |hip - foot| > 1 needed"
    FLIGHT_BEFORE_COLLISION = 7, "flight before heel strike: stance-leg force < 0"
    NO_COLLISION = 8, "no heel strike: the hip never comes within leg reach of the footstep"
    STEP_TIME_LIMIT = 9, "step time below its limit: t_st >= t_min"
    FLIGHT_AFTER_PUSHOFF = 10, "flight after push-off: ground impulse of the new leg < 0"
    FLIGHT_AFTER_COLLISION = 11, "flight after heel strike: new stance-leg force < 0"
    NO_MIDSTANCE = 12, "no next midstance: the hip does not rise after heel strike or falls back"


@dataclasses.dataclass(frozen=True, kw_only=True)
class IP3DParams:
    """Actuator limits: p <= p_max, t_st >= t_min, step length |x| <= x_max, width |z| <= z_max."""

    p_max: float = math.inf
    t_min: float = 0.0
    x_max: float = math.inf
    z_max: float = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_max", check_limit("p_max", self.p_max, low=0.0))
        object.__setattr__(self, "t_min", check_limit("t_min", self.t_min, low=0.0, allow_inf=False))
        object.__setattr__(self, "x_max", check_limit("x_max", self.x_max, low=0.0, strict=True))
        object.__setattr__(self, "z_max", check_limit("z_max", self.z_max, low=0.0, strict=True))


@dataclasses.dataclass(frozen=True)
class IP3DStep(StepResult):
    """:class:`StepResult` of the 3D IP; ``next_state`` is (γ1, v1, Δφ) with Δφ the heading change,
    and ``detail`` the per-step collision quantities (E, L, t_c, t_m, hip and foot positions)."""

    detail: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)


def stance_rhs(_t: float, z: Any) -> Any:
    """The stance ODE on (r, v) ∈ R⁶ (numpy or CasADi)."""
    r, v = z[0:3], z[3:6]
    if isinstance(z, np.ndarray):
        force = (r[1] - v @ v) / (r @ r)
        return np.concatenate([v, force * r - np.array([0.0, 1.0, 0.0])])
    force = (r[1] - ca.dot(v, v)) / ca.dot(r, r)
    return ca.vertcat(v, force * r - ca.DM([0.0, 1.0, 0.0]))


def next_footstep(foot: np.ndarray, heading: float, control: Any) -> np.ndarray:
    """World-frame (X, Z) of the next footstep: the step (x, z) of ``control`` taken in the
    local frame of a midstance with heading φ (x along the velocity, z across it)."""
    ex = np.array([math.cos(heading), math.sin(heading)])
    ez = np.array([-math.sin(heading), math.cos(heading)])
    return np.asarray(foot, float) + control[0] * ex + control[1] * ez


def midstance_frame(gamma: Any, v: Any, ops: Any = np) -> tuple[Any, Any]:
    """Hip position and velocity at midstance in the local frame (foot at the origin)."""
    if ops is np:
        return np.array([0.0, np.cos(gamma), np.sin(gamma)]), np.array([v, 0.0, 0.0])
    return ca.vertcat(0, ca.cos(gamma), ca.sin(gamma)), ca.vertcat(v, 0, 0)


def _collide(ops: Any, r: Any, v: Any, foot: Any, p: Any) -> dict[str, Any]:
    """Push-off along the stance leg, plastic impact along the new leg (module docstring)."""
    dot = np.dot if ops is np else ca.dot
    v_push = v + p * r
    n = r - foot
    impulse = -dot(v_push, n) / dot(n, n)
    v_plus = v_push + impulse * n
    return {
        "force_before": (r[1] - dot(v, v)) / dot(r, r),
        "impulse": impulse,
        "force_after": (n[1] - dot(v_plus, v_plus)) / dot(n, n),
        "r2": n, "v2": v_plus,
        "energy": 0.5 * dot(v_plus, v_plus) + n[1],
        "momentum": n[2] * v_plus[0] - n[0] * v_plus[2],
        "rise": v_plus[1],
    }


def _midstance_state(ops: Any, r: Any, v: Any) -> tuple[Any, Any, Any]:
    """(γ, v, heading) read off a midstance point (r, v) relative to the foot."""
    if ops is np:
        speed = math.hypot(v[0], v[2])
        heading = math.atan2(v[2], v[0])
        lateral = (v[0] * r[2] - v[2] * r[0]) / speed if speed > 0 else math.hypot(r[0], r[2])
        return math.atan2(lateral, r[1]), speed, heading
    speed = ca.sqrt(v[0] ** 2 + v[2] ** 2 + 1e-30)
    return (ca.atan2((v[0] * r[2] - v[2] * r[0]) / speed, r[1]), speed, ca.atan2(v[2], v[0]))


_ROWS = (
    ("v0_force", IP3DFailure.STATE), ("pushoff_nonneg", IP3DFailure.NEGATIVE_PUSHOFF),
    ("pushoff_max", IP3DFailure.PUSHOFF_LIMIT), ("step_length", IP3DFailure.STEP_LENGTH_LIMIT),
    ("step_width", IP3DFailure.STEP_WIDTH_LIMIT), ("reach", IP3DFailure.FOOT_IN_REACH),
    ("force_before", IP3DFailure.FLIGHT_BEFORE_COLLISION), ("hip_height", IP3DFailure.NO_COLLISION),
    ("t_min", IP3DFailure.STEP_TIME_LIMIT), ("impulse", IP3DFailure.FLIGHT_AFTER_PUSHOFF),
    ("force_after", IP3DFailure.FLIGHT_AFTER_COLLISION), ("rise", IP3DFailure.NO_MIDSTANCE),
    ("approach", IP3DFailure.NO_COLLISION), ("apex_max", IP3DFailure.NO_MIDSTANCE),
)
"""The constraint rows ``g`` of :meth:`IP3D.symbolic_step` and the failure each one signals."""


class IP3D(Model):
    """The 3D IP step map (module docstring) on the common model protocol (an ODE model: its
    numeric step and symbolic step are written separately, not from one set of equations)."""

    name: ClassVar[str] = "ip3d"
    state_names: ClassVar[tuple[str, ...]] = ("gamma0", "v0")
    control_names: ClassVar[tuple[str, ...]] = ("x", "z", "p")
    Failure: ClassVar[type[IP3DFailure]] = IP3DFailure
    Params: ClassVar[type] = IP3DParams
    params: IP3DParams
    mirror_symmetric: ClassVar[bool] = True
    """Whether the step map commutes with the mirror of the sagittal plane: from (-γ0, v0) the
    control (x, -z, p) gives (-γ1, v1, -Δφ) where (γ0, v0) and (x, z, p) give (γ1, v1, Δφ), with
    the same failures (the stance ODE and the impact are symmetric in the lateral axis and the
    limits bound |z|; tested).  The region methods solve one of each mirrored pair of lean
    slices; a subclass whose dynamics break the symmetry sets False."""

    @property
    def next_state_names(self) -> tuple[str, ...]:
        """(γ1, v1, φ1): the next midstance lean and speed, and the heading change."""
        return ("gamma1", "v1", "phi1")

    @property
    def rows(self) -> tuple[Row, ...]:
        return tuple(Row(n, r) for n, r in _ROWS)

    @property
    def state_box(self) -> Box:
        return Box(self.state_names, (-math.pi / 2, 0.0), (math.pi / 2, 1.0))

    @property
    def control_box(self) -> Box:
        q = self.params
        return Box(self.control_names, (-min(q.x_max, 2.0), -min(q.z_max, 2.0), 0.0),
                   (min(q.x_max, 2.0), min(q.z_max, 2.0), q.p_max))

    def in_v0(self, gamma: Any, v: Any, tol: float = 0.0) -> np.ndarray:
        """Mask of midstance states in V_0 (leg force cos γ - v² >= 0 at midstance included)."""
        g, s = np.asarray(gamma, float), np.asarray(v, float)
        return (s >= -tol) & (np.abs(g) < math.pi / 2) & (np.cos(g) - s * s >= -tol)

    def latest_strike(self, gamma: float, v: float, *, tol: float = 0.0, rtol: float = 1e-11) -> float:
        """The latest time after midstance at which a heel strike from (γ, v) can come, whatever
        the controls: the first stance does not depend on them until the strike (the footstep
        only decides when it comes; the push-off acts at it), so :meth:`step` integrates the same
        trajectory for every control and fails every step whose strike would come after that
        stance reaches flight (leg force < 0) or the ground.  Integrated as :meth:`step` does
        (the same ODE solver, tolerances and events, ``tol`` and ``rtol`` as there); ``T_CAP``
        where neither comes.  A state with ``latest_strike < t_min - tol`` takes no step
        (:meth:`step` fails every control: a strike before ``t_min`` fails the step-time limit),
        so it lies outside V_1 and every C_n (n >= 1) of these limits.

        Examples
        --------
        >>> m = IP3D(t_min=0.5)
        >>> t = m.latest_strike(0.0, 0.95)
        >>> bool(t < 0.5), bool(m.step([0.0, 0.95], [0.3, 0.0, 0.0]).failure != 0)
        (True, True)
        """
        if not bool(self.in_v0(gamma, v, tol)):
            return 0.0
        r0, w0 = midstance_frame(float(gamma), max(float(v), 0.0))

        def flight(_t: float, y: np.ndarray) -> float:
            return float(y[1] - y[3:] @ y[3:] + tol)

        def ground(_t: float, y: np.ndarray) -> float:
            return float(y[1] + tol)

        for ev in (flight, ground):
            ev.terminal = True  # type: ignore[attr-defined]
            ev.direction = -1  # type: ignore[attr-defined]
        sol = solve_ivp(stance_rhs, (0.0, T_CAP), np.concatenate([r0, w0]), method="DOP853",
                        rtol=rtol, atol=rtol * 1e-2, events=(flight, ground))
        ends = [float(e[0]) for e in sol.t_events if len(e)]
        return min(ends) if ends else T_CAP

    # -- numeric model ------------------------------------------------------------------------
    def step(self, state: Any, control: Any, *, tol: float = 0.0, rtol: float = 1e-11) -> IP3DStep:
        """Evaluate steps (vectorised over leading axes; each step is one pair of ODE solves).

        A constraint counts as violated when it fails by more than ``tol`` (as for the 2D
        models' ``step``); ``rtol`` is the ODE solver's relative tolerance."""
        s = np.asarray(state, float)
        u = np.asarray(control, float)
        if s.shape[-1:] != (2,) or u.shape[-1:] != (3,):
            raise ParameterError("state must be (gamma0, v0) and control (x, z, p) on the last axis; "
                             f"got shapes {s.shape}, {u.shape}",
                                 parameter='state', allowed='(gamma0, v0) and control (x, z, p) on the last axis')
        lead = np.broadcast_shapes(s.shape[:-1], u.shape[:-1])
        s2 = np.broadcast_to(s, lead + (2,)).reshape(-1, 2)
        u2 = np.broadcast_to(u, lead + (3,)).reshape(-1, 3)
        keys = ("energy", "momentum", "heading_post", "t_c", "t_m", "impulse", "hip_x", "hip_z")
        out = np.full((len(s2), 3), np.nan)
        fail = np.zeros(len(s2), np.int16)
        t_st = np.full(len(s2), np.nan)
        dur = np.full(len(s2), np.nan)
        det = {k: np.full(len(s2), np.nan) for k in keys}
        work.add("simulations", len(s2))
        for i, (si, ui) in enumerate(zip(s2, u2)):
            res = self._step_one(si, ui, rtol, tol)
            fail[i] = res["failure"]
            t_st[i] = res.get("t_c", np.nan)
            for k in keys:
                det[k][i] = res.get(k, np.nan)
            if fail[i] == 0:
                out[i] = res["next"]
                dur[i] = res["t_c"] + res["t_m"]
        return IP3DStep(out.reshape(lead + (3,)), fail.reshape(lead), t_st.reshape(lead),
                        dur.reshape(lead), IP3DFailure,
                        detail={k: d.reshape(lead) for k, d in det.items()})

    def _step_one(self, s: np.ndarray, u: np.ndarray, rtol: float, tol: float) -> dict[str, Any]:
        F = IP3DFailure
        q = self.params
        gamma, v0 = s
        x, z, p = u
        checks = [
            (not bool(self.in_v0(gamma, v0, tol)), F.STATE), (not p >= -tol, F.NEGATIVE_PUSHOFF),
            (p > q.p_max + tol, F.PUSHOFF_LIMIT), (abs(x) > q.x_max + tol, F.STEP_LENGTH_LIMIT),
            (abs(z) > q.z_max + tol, F.STEP_WIDTH_LIMIT),
        ]
        for bad, reason in checks:
            if bad or not np.isfinite([gamma, v0, x, z, p]).all():
                return {"failure": int(reason if bad else F.STATE)}
        if math.hypot(x, z) > 2.0:   # the hip stays on the unit sphere about the stance foot: out of reach
            return {"failure": int(F.NO_COLLISION)}
        r0, w0 = midstance_frame(gamma, max(v0, 0.0))
        foot = np.array([x, 0.0, z])
        if np.sum((r0 - foot) ** 2) <= 1.0:
            return {"failure": int(F.FOOT_IN_REACH)}

        def strike(_t: float, y: np.ndarray) -> float:
            return float(np.sum((y[:3] - foot) ** 2) - 1.0)

        def flight(_t: float, y: np.ndarray) -> float:
            return float(y[1] - y[3:] @ y[3:] + tol)

        def ground(_t: float, y: np.ndarray) -> float:
            return float(y[1] + tol)

        for ev in (strike, flight, ground):
            ev.terminal = True  # type: ignore[attr-defined]
            ev.direction = -1  # type: ignore[attr-defined]
        sol = solve_ivp(stance_rhs, (0.0, T_CAP), np.concatenate([r0, w0]), method="DOP853",
                        rtol=rtol, atol=rtol * 1e-2, events=(strike, flight, ground))
        hits = [len(e) > 0 for e in sol.t_events]
        if hits[1] and not hits[0]:
            return {"failure": int(F.FLIGHT_BEFORE_COLLISION)}
        if not hits[0]:
            return {"failure": int(F.NO_COLLISION)}
        t_c = float(sol.t_events[0][0])
        y_c = sol.y_events[0][0]
        c = _collide(np, y_c[:3], y_c[3:], foot, p)
        base = {"t_c": t_c, "energy": c["energy"], "momentum": c["momentum"],
                "impulse": c["impulse"], "hip_x": y_c[0], "hip_z": y_c[2],
                "heading_post": math.atan2(c["v2"][2], c["v2"][0])}
        if c["force_before"] < -tol:
            return base | {"failure": int(F.FLIGHT_BEFORE_COLLISION)}
        if t_c < q.t_min - tol:
            return base | {"failure": int(F.STEP_TIME_LIMIT)}
        if c["impulse"] < -tol:
            return base | {"failure": int(F.FLIGHT_AFTER_PUSHOFF)}
        if c["force_after"] < -tol:
            return base | {"failure": int(F.FLIGHT_AFTER_COLLISION)}
        if c["rise"] <= 0:
            return base | {"failure": int(F.NO_MIDSTANCE)}

        def apex(_t: float, y: np.ndarray) -> float:
            return float(y[4])

        apex.terminal = True  # type: ignore[attr-defined]
        apex.direction = -1  # type: ignore[attr-defined]
        sol2 = solve_ivp(stance_rhs, (0.0, T_CAP), np.concatenate([c["r2"], c["v2"]]),
                         method="DOP853", rtol=rtol, atol=rtol * 1e-2, events=(apex,))
        if not len(sol2.t_events[0]):
            return base | {"failure": int(F.NO_MIDSTANCE)}
        y_m = sol2.y_events[0][0]
        g1, v1, dphi = _midstance_state(np, y_m[:3], y_m[3:])
        if v1 < 1e-7 and math.hypot(y_m[0], y_m[2]) > 1e-6:   # planar stop before the vertical
            return base | {"failure": int(F.NO_MIDSTANCE)}
        return base | {"failure": 0, "t_m": float(sol2.t_events[0][0]), "next": (g1, v1, dphi)}

    # -- symbolic model -----------------------------------------------------------------------
    def symbolic_step(self, substeps: int = SYMBOLIC_SUBSTEPS) -> ca.Function:
        """CasADi ``(state, control, times) -> (next_state, events, g, energy, momentum,
        heading_post, step_time, duration)``.

        ``times = (t_c, t_m)``: the collision and rise times, free; ``events = 0`` defines them
        (|r - f|² - 1 at t_c and v_y at t_m).  ``g <= 0`` are the constraint rows of
        :attr:`row_names`.  ``heading_post`` is the heading of the horizontal velocity just after
        the heel strike (the heading of the next midstance when L = 0).
        """
        return _symbolic(self.params, substeps)

    @functools.cached_property
    def symbolic(self) -> ca.Function:
        return self.symbolic_step()



@functools.lru_cache(maxsize=8)
def _rk4_function(substeps: int) -> ca.Function:
    z = ca.SX.sym("z", 6)
    h = ca.SX.sym("h")
    k1 = stance_rhs(0, z)
    k2 = stance_rhs(0, z + h / 2 * k1)
    k3 = stance_rhs(0, z + h / 2 * k2)
    k4 = stance_rhs(0, z + h * k3)
    one = ca.Function("rk4", [z, h], [z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    zs = ca.SX.sym("z0", 6)
    t = ca.SX.sym("t")
    zk = zs
    for _ in range(substeps):
        zk = one(zk, t / substeps)
    return ca.Function(f"stance_rk4_{substeps}", [zs, t], [zk])


@functools.lru_cache(maxsize=16)
def _symbolic(params: IP3DParams, substeps: int) -> ca.Function:
    s = ca.SX.sym("state", 2)
    u = ca.SX.sym("control", 3)
    tt = ca.SX.sym("times", 2)
    gamma, v0 = s[0], s[1]
    x, z, p = u[0], u[1], u[2]
    r0, w0 = midstance_frame(gamma, v0, ca)
    foot = ca.vertcat(x, 0, z)
    stance = _rk4_function(substeps)
    zc = stance(ca.vertcat(r0, w0), tt[0])
    rc, vc = zc[0:3], zc[3:6]
    c = _collide(ca, rc, vc, foot, p)
    zm = stance(ca.vertcat(c["r2"], c["v2"]), tt[1])
    rm, vm = zm[0:3], zm[3:6]
    g1, v1, dphi = _midstance_state(ca, rm, vm)
    accel_y = (rm[1] - ca.dot(vm, vm)) / ca.dot(rm, rm) * rm[1] - 1
    inf_or = (lambda a, b: a - b if math.isfinite(b) else ca.SX(-1.0))
    g = ca.vertcat(
        v0 * v0 - ca.cos(gamma), -p, inf_or(p, params.p_max),
        inf_or(x * x, params.x_max ** 2), inf_or(z * z, params.z_max ** 2),
        1 - ca.sumsqr(r0 - foot), -c["force_before"], -rc[1], params.t_min - tt[0],
        -c["impulse"], -c["force_after"], -c["rise"],
        ca.dot(rc - foot, vc), accel_y,
    )
    events = ca.vertcat(ca.sumsqr(rc - foot) - 1, vm[1])
    heading_post = ca.atan2(c["v2"][2], c["v2"][0])
    return ca.Function(
        f"ip3d_step_{substeps}", [s, u, tt],
        [ca.vertcat(g1, v1, dphi), events, g, c["energy"], c["momentum"], heading_post, tt[0],
         tt[0] + tt[1]],
        ["state", "control", "times"],
        ["next_state", "events", "g", "energy", "momentum", "heading_post", "step_time",
         "duration"],
    )
