"""The flag values of ``gaitsynth mpc`` parsed and checked: the noise levels, the 3D IP of the limit
flags, the initial state of one run."""

from __future__ import annotations

import argparse

import gaitsynth as gs

from .common import UsageError, number


def sigmas(text: str) -> tuple[float, ...]:
    """``--noise-levels``: comma-separated σ in [0, 1], increasing."""
    one = number("--noise-levels", low=0, high=1.0, allow_inf=False)
    out = tuple(one(t.strip()) for t in text.split(","))
    if any(b <= a for a, b in zip(out, out[1:])):
        raise argparse.ArgumentTypeError(f"--noise-levels must be increasing, got {text!r}")
    return out


def model_of(args: argparse.Namespace) -> gs.IP3D:
    """The 3D IP with the limit flags (as regions --model ip3d takes them)."""
    limits = {k: getattr(args, k) for k in ("p_max", "t_min", "x_max", "z_max") if getattr(args, k) is not None}
    model = gs.IP3D(**limits)
    longest = gs.mpc.StepTimeBounds().max_stance_time
    if not model.params.t_min < longest:
        raise UsageError(f"--t-min must be < {longest:g} (the longest stance phase the 3D NLPs consider), got "
                         f"{model.params.t_min:g}")
    return model


def initial(text: str, model: gs.IP3D) -> tuple[float, float, float]:
    try:
        parts = [float(t) for t in text.split(",")]
    except ValueError:
        raise UsageError(f"--initial must be GAMMA0,V0[,PHI0] numbers, got {text!r}") from None
    if len(parts) not in (2, 3) or not all(abs(p) < 1e6 for p in parts):
        raise UsageError(f"--initial must be GAMMA0,V0[,PHI0] (finite numbers), got {text!r}")
    g0, v0, f0 = (parts + [0.0])[:3]
    if not model.in_v0(g0, v0):
        raise UsageError(f"--initial state outside V_0: need v0 >= 0, |gamma0| < pi/2 and "
                         f"cos(gamma0) - v0^2 >= 0; got gamma0 = {g0:g}, v0 = {v0:g}")
    return g0, v0, f0
