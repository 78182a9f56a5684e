"""What a command will cost, estimated before it starts: a request beyond :data:`SECONDS` of work
or :data:`BYTES` of memory is refused with its estimate (exit status 2, one line) unless
``--force`` is given, in which case it runs with its progress bar.

The estimates are rates measured on this project's reference machine (2 cores; README's timing
history, ``benchmarks/results``) times the size of the request; they are meant to tell a
minutes-long run from a days-long one, not to predict seconds.
"""

from __future__ import annotations

import dataclasses
import math

from .common import UsageError

__all__ = ["Estimate", "SECONDS", "BYTES", "regions_estimate", "plane_estimate", "mpc_estimate", "check_budget"]

SECONDS = 3600.0
"""The largest estimated run time accepted without ``--force`` (one hour)."""

BYTES = 2e9
"""The largest estimated memory accepted without ``--force`` (2 GB)."""

REGION_SECONDS_PER_SAMPLE_STEP = 1.5e-4
"""One-dimensional regions: seconds per state sample, per n, per sequence (measured: ip2d and
lip2d at the default 1001 samples and n_max 20 take 2-6 s for the viable and controllable
sequences)."""

REGION_BYTES_PER_SAMPLE_STEP = 120.0
"""One-dimensional regions: bytes kept per state sample, per n, per sequence (the sets, their
extended bands and witnesses; measured 4 GB for lip2d at 100001 samples and n_max 200)."""

PLANE_SECONDS_PER_STEP = 0.02
"""The 3D IP's (γ0, v0) grid: seconds per grid state and per step of each n-step NLP (measured:
the default 13 x 13 grid with n_max 4 in about 30 s interpreted)."""

MPC_SECONDS_PER_STEP = 0.015
"""The MPC's closed-loop evaluation: seconds per simulated step and per step of the horizon
(measured: 2190 steps at horizon 2 in 40-90 s, ``benchmarks/results/mpc.json``)."""


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The work of a request: ``what`` it is, its estimated ``seconds`` and ``bytes`` of memory
    (NaN where not estimated)."""

    what: str
    seconds: float
    bytes: float = math.nan

    def over(self) -> list[str]:
        """The budgets this estimate exceeds, as phrases ("~3 h of work (budget 1 h)")."""
        out = []
        if self.seconds > SECONDS:
            out.append(f"~{_duration(self.seconds)} of work (budget {_duration(SECONDS)})")
        if self.bytes > BYTES:
            out.append(f"~{self.bytes / 1e9:.3g} GB of memory (budget {BYTES / 1e9:g} GB)")
        return out


def _duration(seconds: float) -> str:
    for unit, size in (("years", 3.156e7), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def regions_estimate(model: str, resolution: int, n_max: int, sequences: int) -> Estimate:
    """The regions of a one-dimensional model: ``sequences`` (viable, controllable, strict) of
    ``n_max`` sets on ``resolution`` state samples."""
    units = float(resolution) * n_max * sequences
    return Estimate(f"regions --model {model} at {resolution} samples, n_max {n_max}",
                    units * REGION_SECONDS_PER_SAMPLE_STEP, units * REGION_BYTES_PER_SAMPLE_STEP)


def plane_estimate(resolution: int, n_max: int) -> Estimate:
    """The 3D IP's C_1..C_{n_max} on a ``resolution`` x ``resolution`` grid: an n-step NLP per
    state and n (1 + 2 + ... + n_max steps per state)."""
    steps = resolution**2 * n_max * (n_max + 1) / 2
    return Estimate(f"regions --model ip3d at {resolution} x {resolution} states, n_max {n_max}",
                    steps * PLANE_SECONDS_PER_STEP)


def mpc_estimate(horizon: int, grid: int, trials: int, steps: int) -> Estimate:
    """The MPC's evaluation: ``grid``² + ``trials`` runs of ``steps`` steps, one ``horizon``-step
    NLP per step."""
    runs = grid**2 + trials
    return Estimate(f"mpc --horizon {horizon} over {runs} runs of {steps} steps",
                    float(runs) * steps * horizon * MPC_SECONDS_PER_STEP)


def check_budget(estimate: Estimate, force: bool) -> None:
    """Raise :class:`UsageError` (one line, with the estimate) where ``estimate`` exceeds a
    budget and ``force`` is False."""
    over = estimate.over()
    if over and not force:
        raise UsageError(f"{estimate.what} would take {' and '.join(over)}; lower the sizes, or add --force to "
                         "run it anyway (with a progress bar)")
