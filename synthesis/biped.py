"""A multibody planar biped in MuJoCo that walks on the step-to-step commands of the IP model
(thesis Ch. 6: the controllers are designed on the IP proxy of Cornell Ranger and meant to run
the robot).  Optional: needs ``mujoco`` (``pip install gaitsynth[sim]``).

The biped (:class:`BipedParams`, MJCF written by :func:`mjcf`) has two legs joined at a hip that
carries most of the mass, each leg a rigid upper part and a telescoping lower part ending in a
round foot; it is held in the sagittal plane by its root joints (slide x, slide z, pitch) and
walks on a flat floor with MuJoCo's soft contacts (impacts included).  Actuators: a hip torque
between the legs and one leg-length force per leg (the push-off actuator), with the limits of
:class:`BipedParams`.

The low-level layer (:class:`Biped`) realises the commands (x, p) of one step as the IP model
takes them (Sec. 3.1, eq. 3.3): at midstance -- the stance leg vertical, where the IP's state
θ̇ is measured -- the controller gives (x, p); the swing hip then tracks the leg angle -φ,
φ = asin(x/2), at which the swing foot strikes the ground with the feet x leg lengths apart; the
swing leg is shortened while it passes the stance leg (ground clearance, as Ranger flips its
feet up, App. D.1) and lengthened once it is ahead; the stance leg pushes with the impulse p
(in m sqrt(g l)) during the last ``push_duration`` before the predicted heel strike (the IP's
push-off just before the collision, eq. 3.8); heel strike swaps the legs.  A step fails -- and
the run is reported as fallen, with the state and step -- when the velocity turns back before
midstance, the hip drops below 70 % of the leg length, both feet leave the ground for longer
than :data:`FLIGHT_TIME` (the IP's flight constraints 3.15a-c), or a heel strike does not come.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..errors import GaitsynthError, ParameterError, check_int
from ..results import Result

__all__ = ["BipedParams", "mjcf", "Biped", "StepRecord", "BipedRun", "StepMap", "require_mujoco", "G", "walk",
           "step_map", "biped_thresholds", "largest_push", "MAP_RANGE", "BipedReport", "biped_report", "stick_figure"]

G = 9.81
"""Gravity, m/s²."""


def require_mujoco() -> Any:
    """The ``mujoco`` module, or a :class:`GaitsynthError` saying how to install it."""
    try:
        import mujoco
    except ImportError:
        raise GaitsynthError("the biped needs MuJoCo: pip install 'gaitsynth[sim]' (or pip install mujoco)") from None
    return mujoco


@dataclasses.dataclass(frozen=True, kw_only=True)
class BipedParams:
    """Physical parameters of the biped (SI units), Ranger's proportions where they are known.

    Parameters
    ----------
    total_mass : float
        9.91 kg, Ranger's total mass (thesis App. D.3, eq. D.5).
    leg_length : float
        0.96 m, Ranger's leg length, hip to ground (App. D.3, eq. D.6).
    leg_mass : float
        Mass of one leg.  The thesis says only that "most of the mass is concentrated close to
        the hip, the legs and feet are designed to be light" (Sec. 6.1.1); 0.35 kg is an
        assumption of this model (the IP proxy takes massless legs), not a measured value.
    foot_mass : float
        The part of ``leg_mass`` in the telescoping lower leg and foot (assumption: 0.25 kg).
    foot_radius : float
        Radius of the round foot.  Ranger has circular feet (Sec. 6.1.1, Fig. 6.1b) whose radius
        the thesis does not give; 0.02 m (assumption) keeps the rolling contact close to the
        IP's point foot.
    hip_torque_max : float
        Hip actuator limit, N m (assumption: 4; the thesis gives the hip motor's effect only as
        the step-time limit t_st >= 0.4, App. D.1).  Measured here: at 8 N m and more the
        reaction of the swing leg's reversal after a heel strike on the stance leg throws the
        biped into flight from v0 = 0.3 on, and under velocity noise of 0.05; at 3 N m the swing
        leg arrives late and the step map's largest error doubles; 4 N m is between.
    leg_force_max : float
        Leg-length (push-off) actuator limit, N (assumption: 1500, so that p_max = 0.3 of
        eq. 6.1a fits into ``push_duration``).
    push_duration : float
        How long before the predicted heel strike the push-off starts, s.
    retract : float
        How much the swing leg shortens while it passes the stance leg, m (its clearance over
        flat ground).
    timestep : float
        MuJoCo's time step, s.
    friction : float
        Sliding friction of foot and floor.
    """

    total_mass: float = 9.91
    leg_length: float = 0.96
    leg_mass: float = 0.35
    foot_mass: float = 0.25
    foot_radius: float = 0.02
    hip_torque_max: float = 4.0
    leg_force_max: float = 1500.0
    push_duration: float = 0.01
    retract: float = 0.02
    timestep: float = 0.0005
    friction: float = 1.0

    def __post_init__(self) -> None:
        for name in ("total_mass", "leg_length", "leg_mass", "foot_mass", "foot_radius", "hip_torque_max",
                     "leg_force_max", "push_duration", "retract", "timestep", "friction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be a finite number > 0, got {v!r}", parameter=name, allowed='a finite number > 0')
            object.__setattr__(self, name, float(v))
        if not self.foot_mass < self.leg_mass < self.total_mass / 2:
            raise ParameterError(f"need foot_mass < leg_mass < total_mass / 2, got {self.foot_mass!r}, "
                                 f"{self.leg_mass!r}, {self.total_mass!r}",
                                 parameter='foot_mass')
        if not self.foot_radius < 0.25 * self.leg_length or not self.retract < 0.2 * self.leg_length:
            raise ParameterError("foot_radius must be < 0.25 leg_length and retract < 0.2 leg_length",
                                 parameter='foot_radius', allowed='< 0.25 leg_length and retract < 0.2 leg_length')
        if not self.timestep <= 0.002:
            raise ParameterError(f"timestep must be in (0, 0.002] s, got {self.timestep!r}", parameter='timestep', allowed='in (0, 0.002] s')

    @property
    def hip_mass(self) -> float:
        return self.total_mass - 2 * self.leg_mass

    @property
    def time_unit(self) -> float:
        """sqrt(l/g): the IP's unit of time in seconds (thesis Sec. 3.1)."""
        return math.sqrt(self.leg_length / G)


def mjcf(p: BipedParams | None = None) -> str:
    """The MJCF model of the biped with parameters ``p`` (module docstring).

    Leg A is the root body (its pitch joint is leg A's angle from the vertical); the hip mass sits
    at its top; leg B hangs from a hip hinge; each leg's lower part slides along the leg
    (extension positive).  Only the feet collide, with the floor (not with each other: in the
    plane the legs pass each other, as Ranger's inner and outer legs do, Fig. 6.1).
    """
    p = p or BipedParams()
    lc = p.leg_length - p.foot_radius            # hip to foot centre
    upper = p.leg_mass - p.foot_mass
    r = p.foot_radius

    def leg(tag: str) -> str:
        return f"""
        <geom name="thigh{tag}" type="capsule" fromto="0 0 0 0 0 {-0.5 * lc:.6f}" size="0.01" mass="{upper:.6f}"/>
        <body name="shin{tag}">
          <joint name="len{tag}" type="slide" axis="0 0 -1" range="{-2 * p.retract:.6f} {0.05 * p.leg_length:.6f}"
                 limited="true" damping="0"/>
          <geom name="foot{tag}" type="sphere" pos="0 0 {-lc:.6f}" size="{r:.6f}" mass="{p.foot_mass:.6f}"
                contype="2" conaffinity="0" condim="3" friction="{p.friction:.6f} 0.005 0.0001"/>
          <site name="foot{tag}" pos="0 0 {-lc:.6f}" size="0.005"/>
        </body>"""

    return f"""<mujoco model="gaitsynth-biped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{p.timestep:.6g}" gravity="0 0 {-G}" integrator="implicitfast">
    <flag energy="enable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" solref="0.004 1" solimp="0.95 0.99 0.001"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="2" friction="{p.friction:.6f} 0.005 0.0001"/>
    <body name="legA" pos="0 0 0">
      <joint name="root_x" type="slide" axis="1 0 0"/>
      <joint name="root_z" type="slide" axis="0 0 1"/>
      <joint name="pitchA" type="hinge" axis="0 1 0"/>
      <geom name="hip" type="sphere" size="0.05" mass="{p.hip_mass:.6f}"/>
      <site name="hip" size="0.005"/>{leg("A")}
      <body name="legB">
        <joint name="hip" type="hinge" axis="0 1 0"/>{leg("B")}
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip" joint="hip" ctrlrange="{-p.hip_torque_max:.6g} {p.hip_torque_max:.6g}"/>
    <motor name="lenA" joint="lenA" ctrlrange="{-p.leg_force_max:.6g} {p.leg_force_max:.6g}"/>
    <motor name="lenB" joint="lenB" ctrlrange="{-p.leg_force_max:.6g} {p.leg_force_max:.6g}"/>
  </actuator>
</mujoco>
"""


@dataclasses.dataclass(frozen=True, kw_only=True)
class StepRecord:
    """One step of the biped from midstance to midstance (IP units): the midstance velocity v0
    measured (before any perturbation), the velocity the controller saw, the commands x and p,
    the step size struck (feet distance at heel strike / l), the push-off impulse delivered,
    the next midstance velocity v1 (NaN where the step failed) and the failure (None: walked on)."""

    v0: float
    v_seen: float
    x: float
    p: float
    x_struck: float
    p_delivered: float
    v1: float
    failure: str | None


FLIGHT_TIME = 0.01
"""Both feet off the ground longer than this (s) ends a step as the IP's flight failures do."""

# qpos / qvel layout of the MJCF: root x, root z, leg A pitch, leg A length, hip angle (B - A), leg B length
_X, _Z, _PA, _LA, _HIP, _LB = range(6)


class Biped:
    """The MuJoCo biped with its low-level layer (module docstring).

    Parameters
    ----------
    params : BipedParams, optional
        Physical parameters (Ranger's proportions by default).
    """

    HIP_GAINS = (400.0, 20.0)
    """PD gains of the swing hip on the swing leg's angle (N m / rad, N m s / rad)."""
    LEG_GAINS = (5.0e4, 1.0e4, 60.0)
    """PD gains of the leg lengths: the stance leg's stiffness (N / m), the swing leg's stiffness
    and damping (N s / m)."""
    SWING_FORCE = 0.4
    """The swing leg's length force is capped at this fraction of the biped's weight: its reaction
    on the hip must not unload the stance foot."""
    STANCE_DAMPING = 2000.0
    """Damping of the stance leg's length (N s / m), over critical for the hip mass so that a
    heel strike does not bounce the hip (the IP's leg is rigid); MuJoCo integrates it implicitly
    (it would be unstable as an explicit force on the light lower leg); off during the push-off."""

    def __init__(self, params: BipedParams | None = None) -> None:
        mujoco = require_mujoco()
        self.params = params or BipedParams()
        self.mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(mjcf(self.params))
        self.data = mujoco.MjData(self.model)
        self._foot_geoms = (mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "footA"),
                            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "footB"))
        self._floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._push_hold = 0.0
        self.stance = 0        # 0: leg A on the ground, 1: leg B
        self.time = 0.0

    # -- kinematics ------------------------------------------------------------------------------
    def leg_angles(self) -> tuple[float, float]:
        """World angles of legs A and B from the vertical (positive: hip ahead of the foot)."""
        q = self.data.qpos
        return float(q[_PA]), float(q[_PA] + q[_HIP])

    def leg_rates(self) -> tuple[float, float]:
        w = self.data.qvel
        return float(w[_PA]), float(w[_PA] + w[_HIP])

    def _foot(self, leg: int) -> tuple[float, float]:
        """Position (x, z) of a foot's contact point (the foot centre less its radius)."""
        q = self.data.qpos
        a = q[_PA] + (q[_HIP] if leg else 0.0)
        lc = self.params.leg_length - self.params.foot_radius + q[_LB if leg else _LA]
        return float(q[_X] - lc * math.sin(a)), float(q[_Z] - lc * math.cos(a) - self.params.foot_radius)

    def stance_state(self) -> tuple[float, float]:
        """Angle θ and rate θ̇ (rad, rad/s) of the virtual stance leg from the stance foot's
        contact point to the hip (the IP's leg)."""
        q, w = self.data.qpos, self.data.qvel
        fx, _ = self._foot(self.stance)
        dx, dz = q[_X] - fx, q[_Z]
        theta = math.atan2(dx, dz)
        rate = (w[_X] * dz - w[_Z] * dx) / (dx * dx + dz * dz)   # the foot at rest on the ground
        return theta, float(rate)

    def _touching(self, leg: int) -> bool:
        d = self.data
        g = self._foot_geoms[leg]
        for k in range(d.ncon):
            c = d.contact[k]
            if {int(c.geom1), int(c.geom2)} == {g, self._floor}:
                return True
        return False

    # -- set-up ----------------------------------------------------------------------------------
    def reset_midstance(self, v0: float) -> None:
        """Put the biped at a midstance with velocity v0 (IP units): leg A vertical on the ground,
        the hip moving forward at v0 leg lengths per time unit, the swing leg B beside it,
        shortened, mirroring the stance leg's rate."""
        if not (math.isfinite(v0) and v0 > 0):
            raise ParameterError(f"v0 must be a finite velocity > 0, got {v0!r}", parameter='v0', allowed='a finite velocity > 0')
        m = self.mj
        p = self.params
        m.mj_resetData(self.model, self.data)
        rate = v0 / p.time_unit
        sag = p.total_mass * G / self.LEG_GAINS[0]
        q, w = self.data.qpos, self.data.qvel
        q[_Z] = p.leg_length - sag - 1e-4
        q[_LA] = -sag
        q[_LB] = -p.retract
        w[_X] = q[_Z] * rate
        w[_PA] = rate
        w[_HIP] = -2 * rate
        self.stance = 0
        self.time = 0.0
        m.mj_forward(self.model, self.data)

    # -- one step --------------------------------------------------------------------------------
    def _control(self, target: float, push_leg: int, push_force: float, extend: bool) -> None:
        """Actuator commands: the swing hip PD on the swing leg's world angle, the leg-length PDs
        (the stance leg at full length, the swing leg shortened unless ``extend``, then as long as
        the loaded stance leg), and on ``push_leg`` while ``push_force`` > 0 the force held at the
        push-off's start plus ``push_force``."""
        p = self.params
        d = self.data
        s, w = self.stance, 1 - self.stance
        ang, rate = self.leg_angles(), self.leg_rates()
        kp, kd = self.HIP_GAINS
        tau_sw = kp * (target - ang[w]) - kd * rate[w]           # torque on the swing leg
        tau = tau_sw if w == 1 else -tau_sw                      # the hip joint turns B relative to A
        d.ctrl[0] = min(max(tau, -p.hip_torque_max), p.hip_torque_max)
        kl, kl_swing, kv_swing = self.LEG_GAINS
        lengths = (float(d.qpos[_LA]), float(d.qpos[_LB]))
        speeds = (float(d.qvel[_LA]), float(d.qvel[_LB]))
        for leg, dof in ((0, _LA), (1, _LB)):
            pushing = leg == push_leg and push_force > 0.0
            self.model.dof_damping[dof] = self.STANCE_DAMPING if leg == s and not pushing else 0.0
        for leg, act in ((0, 1), (1, 2)):
            if leg == push_leg and push_force > 0.0:
                f = self._push_hold + push_force
            elif leg == s:
                f = kl * (0.0 - lengths[leg])
            else:
                goal = lengths[s] if extend else -p.retract     # as long as the (loaded) stance leg
                cap = self.SWING_FORCE * p.total_mass * G       # its reaction must not lift the hip
                f = min(max(kl_swing * (goal - lengths[leg]) - kv_swing * speeds[leg], -cap), cap)
            d.ctrl[act] = min(max(f, -p.leg_force_max), p.leg_force_max)

    def _perturb(self, d_rate: float) -> None:
        """Change the stance leg's rate θ̇ by ``d_rate`` (rad/s) with the stance foot kept at rest
        and the swing leg's own rate kept: the velocity perturbation μ_v of eq. 6.15."""
        d, p = self.data, self.params
        s = self.stance
        a = self.leg_angles()[s]
        lc = p.leg_length - p.foot_radius + float(d.qpos[_LB if s else _LA])
        _, rate = self.stance_state()
        da = d_rate * (lc + p.foot_radius) / lc        # the physical leg's rate for that of the IP's leg
        d.qvel[_X] += lc * da * math.cos(a)
        d.qvel[_Z] -= lc * da * math.sin(a)
        if s == 0:
            d.qvel[_PA] += da
            d.qvel[_HIP] -= da
        else:
            d.qvel[_HIP] += da
        self.mj.mj_forward(self.model, d)

    def step(self, controller: Any, *, m_v: float = 0.0, m_x: float = 0.0, m_p: float = 0.0,
             signs: tuple[float, float, float] = (0.0, 0.0, 0.0), max_time: float = 4.0) -> StepRecord:
        """From a midstance (the biped must be at one: after :meth:`reset_midstance` or a
        previous step), one step to the next midstance with the commands of ``controller``
        (a callable v0 -> (x, p) in IP units), the noise of eq. 6.15: v perturbed by
        ``signs[0] * m_v`` (the robot's velocity itself), x and p by ``signs[1] * m_x`` and
        ``signs[2] * m_p`` (a push-off below zero clipped to 0).

        Returns
        -------
        StepRecord
            The measured step; ``failure`` says how it failed (None: it reached the next midstance).
        """
        m, p, d = self.mj, self.params, self.data
        tu = p.time_unit
        theta, rate = self.stance_state()
        v0 = rate * tu
        if signs[0] * m_v:
            self._perturb(signs[0] * m_v / tu)
            theta, rate = self.stance_state()
        v_seen = rate * tu
        nan = float("nan")
        if not v_seen > 0:
            return StepRecord(v0=v0, v_seen=v_seen, x=nan, p=nan, x_struck=nan, p_delivered=0.0, v1=nan,
                              failure="negative midstance velocity after the perturbation")
        x, push = (float(np.asarray(u)) for u in controller(v_seen))
        x += signs[1] * m_x
        push = max(push + signs[2] * m_p, 0.0)
        if not 0.0 < x < 2.0:
            return StepRecord(v0=v0, v_seen=v_seen, x=x, p=push, x_struck=nan, p_delivered=0.0, v1=nan,
                              failure=f"step size {x:.4g} outside 0 < x < 2")
        phi = math.asin(x / 2)                   # the IP's leg angle at heel strike (eq. 3.3)
        lc, r = p.leg_length - p.foot_radius, p.foot_radius
        reach = phi + math.asin(r * math.sin(phi) / lc)   # the physical leg angle whose contact point gives φ
        impulse = push * p.total_mass * math.sqrt(G * p.leg_length)     # N s
        force = impulse / p.push_duration
        delivered, pushing, struck, extend, push_leg = 0.0, False, False, False, self.stance
        x_struck = nan
        unit = p.total_mass * math.sqrt(G * p.leg_length)

        def record(v1: float, failure: str | None) -> StepRecord:
            return StepRecord(v0=v0, v_seen=v_seen, x=x, p=push, x_struck=x_struck, p_delivered=delivered / unit,
                              v1=v1, failure=failure)

        t_end = self.time + max_time
        airborne = 0
        while self.time < t_end:
            theta, rate = self.stance_state()
            w = 1 - self.stance
            ang = self.leg_angles()
            swing = math.atan2(lc * math.sin(ang[w]), lc * math.cos(ang[w]) + r)   # the swing leg's IP angle
            extend = extend or (abs(ang[w] + reach) < 0.005 and theta > -0.02)   # at the strike angle; latched
            if not pushing and not struck and impulse > 0 and extend and rate > 0 \
                    and (-swing - theta) <= rate * p.push_duration:       # the strike is due: push off
                pushing, push_leg = True, self.stance
                self._push_hold = float(d.actuator_force[1 + push_leg])
            f = 0.0
            if pushing and impulse - delivered > 1e-9 * impulse and (not struck or self._touching(push_leg)):
                f = min(force, (impulse - delivered) / p.timestep)       # the rest of the impulse, ending on it
            self._control(-theta if struck else -reach, push_leg, f, extend and not struck)
            m.mj_step(self.model, self.data)
            self.time += p.timestep
            delivered += (float(d.ctrl[1 + push_leg]) - self._push_hold) * p.timestep if f else 0.0
            if d.qpos[_Z] < 0.7 * p.leg_length:
                return record(nan, "the hip dropped below 0.7 leg lengths (fell)")
            airborne = 0 if (self._touching(0) or self._touching(1)) else airborne + 1
            if airborne * p.timestep > FLIGHT_TIME:
                return record(nan, "flight: both feet off the ground (the IP's eq. 3.15a-c)")
            if not struck:
                if extend and self._touching(w) and ang[w] < 0:
                    xs, _ = self._foot(w)
                    xo, _ = self._foot(self.stance)
                    x_struck = (xs - xo) / p.leg_length
                    self.stance, struck = w, True
                    continue
                if rate <= 0 and theta < 0:
                    return record(nan, "fell back before heel strike (velocity reversed)")
                if theta > 1.0:
                    return record(nan, "no heel strike: the stance leg passed 1 rad")
            else:
                theta, rate = self.stance_state()
                if theta >= 0:
                    return record(rate * tu, None)
                if rate <= 0:
                    return record(nan, "fell back before midstance (velocity reversed)")
        return record(nan, f"no midstance within {max_time:g} s")


@dataclasses.dataclass(frozen=True, kw_only=True)
class BipedRun(Result):
    """A closed-loop walk of the biped: per step the midstance velocity measured (``v``, before
    the perturbation), the velocity the controller saw, the commands, the step size struck and
    the push-off delivered (IP units); ``fell`` and, where it fell, ``fall_step`` (0-based) and
    ``fall_reason`` and ``fall_state`` (the last midstance's numbers and the biped's joint
    positions when the fall was detected)."""

    controller: str
    steps_walked: int
    fell: bool
    fall_step: int | None
    fall_reason: str | None
    fall_state: dict[str, Any] | None
    v: np.ndarray
    v_seen: np.ndarray
    x: np.ndarray
    p: np.ndarray
    x_struck: np.ndarray
    p_delivered: np.ndarray
    noise: tuple[float, float, float]
    seed: int
    seconds: float
    frames: np.ndarray | None = None
    """With ``frames=k`` in :func:`walk`: the joint positions every k physics steps (a stick figure)."""

    @property
    def fall(self) -> dict[str, Any] | None:
        """``{"step", "state"}`` of the fall (None: it did not fall)."""
        return None if not self.fell else {"step": self.fall_step, "reason": self.fall_reason, "state": self.fall_state}

    def plot(self, ax: Any = None) -> Any:
        """The midstance velocity of every step (the perturbed one dotted); returns the Axes."""
        from ..regions.plotting import axes_or_new
        ax = axes_or_new(ax)
        k = np.arange(len(self.v))
        ax.plot(k, self.v, ".-", ms=3, label="midstance velocity (measured)")
        if np.any(self.v_seen != self.v):
            ax.plot(k, self.v_seen, ":", label="after the perturbation")
        if self.fell:
            ax.axvline(self.fall_step, color="r", lw=0.8, label=f"fell: {self.fall_reason}")
        ax.set_xlabel("step")
        ax.set_ylabel(r"$\dot\theta_0$ (IP units)")
        ax.legend(fontsize=8)
        return ax


def _signs(rng: np.random.Generator) -> tuple[float, float, float]:
    """The signs of one step's noise, drawn as :func:`gaitsynth.simulate` draws a run's (eq. 6.15)."""
    s = rng.choice((-1.0, 1.0), size=(3, 1))[:, 0]
    return float(s[0]), float(s[1]), float(s[2])


def walk(controller: Any, *, steps: int, v_init: float | None = None, m_v: float = 0.0, m_x: float = 0.0,
         m_p: float = 0.0, seed: int = 0, params: BipedParams | None = None, label: str = "controller",
         frames: int | None = None, biped: Biped | None = None) -> BipedRun:
    """Walk the biped in closed loop with ``controller`` for ``steps`` steps (or until it falls).

    Parameters
    ----------
    controller : callable
        v0 -> (x, p) in IP units (a :class:`~gaitsynth.Controller`).
    steps : int
        Steps to walk (>= 1).
    v_init : float, optional
        The first midstance velocity (default: the controller's v*, else 0.19).
    m_v, m_x, m_p : float
        Noise levels of eq. 6.15 (±m of random sign at every midstance, the first included).
    seed : int
        Seed of the signs.
    params : BipedParams, optional
        The biped (ignored when ``biped`` is given).
    label : str
        The controller's name in the result.
    frames : int, optional
        Keep the joint positions every ``frames`` physics steps.
    biped : Biped, optional
        A biped to reuse (it is reset).

    Returns
    -------
    BipedRun

    Raises
    ------
    ParameterError
        For steps < 1, a negative noise level or a non-positive v_init.
    """
    import time as _time
    steps = check_int("steps", steps, 1)
    for name, m in (("m_v", m_v), ("m_x", m_x), ("m_p", m_p)):
        if not (math.isfinite(m) and m >= 0):
            raise ParameterError(f"{name} must be a finite level >= 0, got {m!r}", parameter=name, allowed='a finite level >= 0')
    b = biped or Biped(params)
    v = float(v_init if v_init is not None else getattr(getattr(controller, "step", None), "v_star", 0.19))
    b.reset_midstance(v)
    rng = np.random.default_rng(seed)
    t0 = _time.perf_counter()
    recs: list[StepRecord] = []
    kept: list[np.ndarray] = []
    if frames is not None:
        frames = check_int("frames", frames, 1)
        original = b.mj.mj_step
        count = [0]

        def stepper(model: Any, data: Any) -> None:
            original(model, data)
            count[0] += 1
            if count[0] % frames == 0:
                kept.append(np.r_[data.qpos[:6].copy(), b.stance])
        b.mj = _Proxy(b.mj, stepper)
    fall: StepRecord | None = None
    for _ in range(steps):
        rec = b.step(controller, m_v=m_v, m_x=m_x, m_p=m_p, signs=_signs(rng))
        recs.append(rec)
        if rec.failure is not None:
            fall = rec
            break
    if frames is not None:
        b.mj = b.mj.module
    col = lambda f: np.array([getattr(r, f) for r in recs], float)
    state = None if fall is None else {"v0": fall.v0, "v_seen": fall.v_seen, "x": fall.x, "p": fall.p,
                                       "qpos": [float(q) for q in b.data.qpos[:6]],
                                       "qpos_names": ["x", "z", "pitch_A", "length_A", "hip", "length_B"]}
    return BipedRun(controller=label, steps_walked=len(recs) - (fall is not None), fell=fall is not None,
                    fall_step=None if fall is None else len(recs) - 1, fall_reason=None if fall is None else fall.failure,
                    fall_state=state, v=col("v0"), v_seen=col("v_seen"), x=col("x"), p=col("p"),
                    x_struck=col("x_struck"), p_delivered=col("p_delivered"), noise=(m_v, m_x, m_p), seed=seed,
                    seconds=round(_time.perf_counter() - t0, 3), frames=np.array(kept) if frames is not None else None)


class _Proxy:
    """The ``mujoco`` module with ``mj_step`` replaced (to record frames)."""

    def __init__(self, module: Any, step: Any) -> None:
        self.module, self.mj_step = module, step

    def __getattr__(self, name: str) -> Any:
        return getattr(self.module, name)


MAP_RANGE = {"v0": (0.1, 0.4), "x": (0.25, 0.5), "p": (0.0, 0.12)}
"""The design range of the step map: velocities around Ranger's v* = 0.19 inside C_∞, the step
sizes and push-offs its controllers command there (eq. 6.14: x near 0.35, p < 0.1)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class StepMap(Result):
    """The biped's step-to-step map v1 = F(v0, x, p) on a grid against the IP's (eq. 3.14):
    ``biped`` and ``ip`` hold v1 on the grid ``v0`` x ``x`` x ``p`` (NaN where the step
    fails); the error is over the points where both step."""

    v0: np.ndarray
    x: np.ndarray
    p: np.ndarray
    biped: np.ndarray
    ip: np.ndarray
    seconds: float

    @property
    def both(self) -> np.ndarray:
        return np.isfinite(self.biped) & np.isfinite(self.ip)

    @property
    def max_error(self) -> float:
        d = np.abs(self.biped - self.ip)[self.both]
        return float(d.max()) if d.size else float("nan")

    @property
    def rms_error(self) -> float:
        d = (self.biped - self.ip)[self.both]
        return float(np.sqrt(np.mean(d ** 2))) if d.size else float("nan")

    @property
    def disagreements(self) -> int:
        """Grid points where one of the two steps and the other fails."""
        return int(np.sum(np.isfinite(self.biped) != np.isfinite(self.ip)))

    def plot(self, ax: Any = None) -> Any:
        """v1 of the biped against v1 of the IP at every grid point where both step, coloured by
        the push-off; returns the Axes."""
        from ..regions.plotting import axes_or_new
        ax = axes_or_new(ax)
        P = np.broadcast_to(self.p[None, None, :], self.biped.shape)
        ok = self.both
        sc = ax.scatter(self.ip[ok], self.biped[ok], c=P[ok], s=10, cmap="viridis")
        ax.figure.colorbar(sc, ax=ax, label="push-off p")
        lo, hi = float(np.nanmin(self.ip[ok])), float(np.nanmax(self.ip[ok]))
        ax.plot([lo, hi], [lo, hi], "k:", lw=0.8)
        ax.set_xlabel(r"IP map $\dot\theta_1$ (eq. 3.14)")
        ax.set_ylabel(r"biped $\dot\theta_1$ (MuJoCo)")
        ax.set_title(f"max |error| {self.max_error:.3g}, RMS {self.rms_error:.3g} ({int(ok.sum())} steps)", fontsize=9)
        return ax


def step_map(model: Any, *, points: tuple[int, int, int] = (5, 5, 5), ranges: dict[str, tuple[float, float]] | None = None,
             params: BipedParams | None = None) -> StepMap:
    """Measure the biped's step map on a grid over ``ranges`` (default :data:`MAP_RANGE`) and the
    IP ``model``'s map there (each biped step from :meth:`Biped.reset_midstance`).  The IP's
    actuator limits (p_max, t_min, x_max: the proxy's stand-ins for Ranger's motors, Sec. 6.1.2)
    are left out of its map, since the biped has its own actuators; its slope is kept.

    Parameters
    ----------
    model : IP2D
        The IP the controllers were designed on (``gs.ranger()``).
    points : (int, int, int)
        Grid points in v0, x, p (each 2..101).
    ranges : dict, optional
        ``{"v0": (lo, hi), "x": ..., "p": ...}``.
    params : BipedParams, optional
        The biped.

    Returns
    -------
    StepMap

    Raises
    ------
    ParameterError
        For a grid size outside 2..101.
    """
    import time as _time
    r = {**MAP_RANGE, **(ranges or {})}
    n = [check_int(f"points[{k}]", q, 2, 101) for k, q in enumerate(points)]
    v0, xs, ps = (np.linspace(*r[name], k) for name, k in zip(("v0", "x", "p"), n))
    b = Biped(params)
    t0 = _time.perf_counter()
    out = np.full((len(v0), len(xs), len(ps)), np.nan)
    for i, v in enumerate(v0):
        for j, x in enumerate(xs):
            for k, q in enumerate(ps):
                b.reset_midstance(float(v))
                rec = b.step(lambda _v, x=x, q=q: (x, q))
                out[i, j, k] = rec.v1
    V, X, P = np.meshgrid(v0, xs, ps, indexing="ij")
    from ..models.ip2d import IP2DParams
    physics = type(model)(IP2DParams(slope=model.params.slope))
    ip = physics.step(V.reshape(-1, 1), np.c_[X.ravel(), P.ravel()]).next_state[:, 0].reshape(out.shape)
    return StepMap(v0=v0, x=xs, p=ps, biped=out, ip=ip, seconds=round(_time.perf_counter() - t0, 3))


def biped_thresholds(controller: Any, kinds: tuple[str, ...] = ("v", "x", "p"), *, steps: int = 500,
                     seeds: int = 1, tol: float = 2e-3, params: BipedParams | None = None) -> dict[str, float]:
    """M_v, M_x, M_p of the biped (Sec. 6.3): the largest noise level of one kind at which every
    run of ``steps`` steps (seeds 0..seeds-1, signs drawn as on the model) walks without a fall,
    by the model's bisection (:func:`gaitsynth.synthesis.simulate.threshold`, brackets
    :data:`~gaitsynth.synthesis.robustness.NOISE_BRACKETS`).

    Parameters
    ----------
    controller : callable
        v0 -> (x, p) in IP units.
    kinds : tuple of {"v", "x", "p"}
        The noise kinds, one at a time.
    steps, seeds : int
        Steps per run and runs per level (as ``steps`` and ``seeds`` of
        :func:`gaitsynth.simulated_thresholds`).
    tol : float
        Bisection tolerance.
    params : BipedParams, optional
        The biped.

    Returns
    -------
    dict
        M of each kind.

    Raises
    ------
    ParameterError
        For an unknown kind, steps or seeds < 1.
    """
    from .robustness import NOISE_BRACKETS
    from .simulate import threshold
    steps = check_int("steps", steps, 1)
    seeds = check_int("seeds", seeds, 1)
    b = Biped(params)
    out: dict[str, float] = {}
    for kind in kinds:
        if kind not in NOISE_BRACKETS:
            raise ParameterError(f"kind must be one of v, x, p; got {kind!r}", parameter='kind', allowed='one of v, x, p')

        def run(m: np.ndarray, kind: str = kind) -> np.ndarray:
            ok = np.empty(m.shape, bool)
            for idx, level in np.ndenumerate(m):
                m_v, m_x, m_p = (float(level) if kind == k else 0.0 for k in "vxp")
                ok[idx] = not any(walk(controller, steps=steps, seed=s, biped=b, m_v=m_v, m_x=m_x, m_p=m_p).fell
                                  for s in range(seeds))
            return ok

        out[kind] = float(threshold(run, 0.0, NOISE_BRACKETS[kind], tol=tol))
    return out


def largest_push(controller: Any, *, settle: int = 20, after: int = 20, hi: float = 0.3, tol: float = 2e-3,
                 direction: float = 1.0, params: BipedParams | None = None) -> float:
    """The largest push at midstance the biped survives: after ``settle`` steps, the hip velocity
    is changed by ``direction`` x the push (an impulse in m sqrt(g l), i.e. a velocity change in
    IP units), and the push counts as survived when the biped walks ``after`` more steps; by
    the bisection of :func:`gaitsynth.synthesis.simulate.threshold` on [0, ``hi``].

    Parameters
    ----------
    controller : callable
        v0 -> (x, p) in IP units.
    settle, after : int
        Steps walked before the push and after it.
    hi : float
        Upper end of the bisection (a push that fails).
    tol : float
        Bisection tolerance.
    direction : {1.0, -1.0}
        Forward or backward push.
    params : BipedParams, optional
        The biped.

    Returns
    -------
    float
        The largest push survived (0 when the biped falls before it).

    Raises
    ------
    ParameterError
        For a direction other than ±1.
    """
    from .simulate import threshold
    if direction not in (1.0, -1.0):
        raise ParameterError(f"direction must be 1 (forward) or -1 (backward), got {direction!r}",
                             parameter='direction', allowed='1 (forward) or -1 (backward)')
    b = Biped(params)
    base = walk(controller, steps=settle, biped=b)
    if base.fell:
        return 0.0
    v_settled = float(base.v[-1])

    def run(m: np.ndarray) -> np.ndarray:
        ok = np.empty(m.shape, bool)
        for idx, level in np.ndenumerate(m):
            ok[idx] = _pushed(b, controller, v_settled, direction * float(level), after)
        return ok

    return float(threshold(run, 0.0, hi, tol=tol))


def _pushed(b: Biped, controller: Any, v: float, push: float, after: int) -> bool:
    """Whether the biped, started at midstance velocity v and pushed by ``push`` there, walks
    ``after`` more steps."""
    b.reset_midstance(v)
    rec = b.step(controller, m_v=abs(push), signs=(math.copysign(1.0, push), 0.0, 0.0))
    if rec.failure is not None:
        return False
    for _ in range(after):
        if b.step(controller).failure is not None:
            return False
    return True


@dataclasses.dataclass(frozen=True, kw_only=True)
class BipedReport(Result):
    """What ``gaitsynth biped`` measures for one controller: the closed-loop walk, optionally the
    step map against the IP and the noise thresholds of the biped beside the model's (the same
    steps, seeds, tolerance and bisection), and the seconds it took."""

    controller: str
    run: BipedRun
    map: StepMap | None = None
    thresholds: dict[str, float] | None = None
    model_thresholds: dict[str, float] | None = None
    threshold_steps: int | None = None
    seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """The JSON document of ``gaitsynth biped``."""
        doc: dict[str, Any] = {"controller": self.controller, "steps_walked": self.run.steps_walked,
                               "fell": self.run.fell, "fall": self.run.fall}
        if self.map is not None:
            doc["map_error"] = {"max": self.map.max_error, "rms": self.map.rms_error,
                                "points": int(self.map.both.sum()), "disagreements": self.map.disagreements}
        if self.thresholds is not None:
            doc["thresholds"] = self.thresholds
            doc["model_thresholds"] = self.model_thresholds
            doc["threshold_steps"] = self.threshold_steps
        doc["seconds"] = self.seconds
        return doc

    def plot(self, ax: Any = None) -> Any:
        """The walk's midstance velocities (:meth:`BipedRun.plot`); returns the Axes."""
        return self.run.plot(ax)


def biped_report(controller: Any, model: Any, *, label: str, steps: int = 500, map_points: tuple[int, int, int] | None = None,
                 thresholds: bool = False, threshold_steps: int = 100, seeds: int = 1, tol: float = 5e-3,
                 design: Any = None, params: BipedParams | None = None) -> BipedReport:
    """Walk ``controller`` on the biped for ``steps`` steps; with ``map_points`` measure the step
    map against ``model``'s; with ``thresholds`` the biped's M_v, M_x, M_p and the model's by the
    same protocol (``threshold_steps`` steps, ``seeds`` seeds, bisection to ``tol``;
    :func:`gaitsynth.simulated_thresholds` on ``design``, the DesignContext).

    Parameters
    ----------
    controller : callable
        v0 -> (x, p) in IP units.
    model : IP2D
        The IP the controller was designed on (its map is compared with the biped's).
    label : str
        The controller's name.
    steps : int
        Steps of the closed-loop walk.
    map_points : (int, int, int), optional
        Grid of the step map (None: no map).
    thresholds : bool
        Measure M_v, M_x, M_p on the biped and on the model.
    threshold_steps, seeds, tol
        The protocol of both threshold searches.
    design : DesignContext, optional
        Required with ``thresholds``.
    params : BipedParams, optional
        The biped.

    Returns
    -------
    BipedReport

    Raises
    ------
    ParameterError
        With ``thresholds`` but no ``design``.
    """
    import time as _time
    t0 = _time.perf_counter()
    run = walk(controller, steps=steps, label=label, params=params)
    smap = step_map(model, points=map_points, params=params) if map_points is not None else None
    th = mth = None
    if thresholds:
        if design is None:
            raise ParameterError("thresholds need design=DesignContext (the model's thresholds are computed beside)", parameter='thresholds')
        from .robustness import simulated_thresholds
        th = biped_thresholds(controller, steps=threshold_steps, seeds=seeds, tol=tol, params=params)
        mth = {k: float(v) for k, v in simulated_thresholds(design, controller, steps=threshold_steps,
                                                           seeds=seeds, tol=tol).items()}
    return BipedReport(controller=label, run=run, map=smap, thresholds=th, model_thresholds=mth,
                       threshold_steps=threshold_steps if thresholds else None,
                       seconds=round(_time.perf_counter() - t0, 3))


def stick_figure(run: BipedRun, ax: Any = None, *, params: BipedParams | None = None, every: int = 1) -> Any:
    """A strip of stick figures of a walk recorded with ``frames`` (legs as lines from the hip to
    the feet, the stance leg dark); returns the Axes."""
    from ..regions.plotting import axes_or_new
    if run.frames is None or not len(run.frames):
        raise ParameterError("the run has no frames: walk(..., frames=k) records them", parameter='frames')
    p = params or BipedParams()
    ax = axes_or_new(ax)
    for f in run.frames[::every]:
        x, z, a, la, hip, lb, stance = f
        for leg, (ang, ext) in enumerate(((a, la), (a + hip, lb))):
            lc = p.leg_length - p.foot_radius + ext
            fx, fz = x - lc * math.sin(ang), z - lc * math.cos(ang)
            ax.plot([x, fx], [z, fz], color="k" if leg == stance else "tab:blue", lw=0.8, alpha=0.8)
        ax.plot([x], [z], "o", color="tab:red", ms=2)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    return ax
