"""Study "models": the step maps against ODE replays (Sec. 3.1, 4.1) and Ranger's nominal gait
(Sec. 6.1), with a figure of both maps."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..models import IP2D, LIP2D, ip2d, ranger_model, ranger_nominal
from .claims import StudyOutput, check, claim
from .plots import save_figure

__all__ = ["run"]


def run(out_dir: str | Path, quick: bool = False, progress: Callable[[str], None] = lambda _: None
        ) -> StudyOutput:
    out = Path(out_dir)
    ip, rm = IP2D(), ranger_model()
    gait = ranger_nominal(rm)
    rng = np.random.default_rng(0)
    s = np.c_[rng.uniform(0.1, 0.9, 400)]
    u = np.c_[rng.uniform(0.05, 1.2, 400), rng.uniform(0, 0.4, 400)]
    res = ip.step(s, u)
    ok = np.flatnonzero(res.ok)[: 10 if quick else 40]
    progress("ODE replays")
    err = max(abs(ip2d.ode_replay(s[k, 0], *u[k]) - res.next_state[k, 0]) for k in ok)
    v = np.linspace(0.02, 0.98, 200)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for p in (0.0, 0.1, 0.2):
        axes[0].plot(v, ip.step(v[:, None], np.c_[np.full(200, 0.5), np.full(200, p)]).next_state[:, 0],
                     label=f"x = 0.5, p = {p}")
    axes[0].plot(v, v, "k:", lw=0.8)
    axes[0].set_xlabel(r"$\dot\theta_0$")
    axes[0].set_ylabel(r"$\dot\theta_1$ (eq. 3.14)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("IP step map (failed steps omitted)")
    lip = LIP2D()
    for t in (0.3, 0.6, 0.9):
        axes[1].plot(v, lip.step(v[:, None], np.c_[np.full(200, 0.5), np.full(200, t)]).next_state[:, 0],
                     label=f"x = 0.5, t = {t}")
    axes[1].plot(v, v, "k:", lw=0.8)
    axes[1].set_xlabel("$v_0$")
    axes[1].set_ylabel("$v_1$ (eq. 4.11)")
    axes[1].legend(fontsize=8)
    axes[1].set_title("LIP step map")
    path = out / "fig-maps.png"
    save_figure(fig, path)
    fixed = rm.step([[gait.v]], [[gait.x, gait.p]])
    checks = [check("map-replay", "IP map 3.14 against an ODE replay of 3.1 with the collision law 3.4/3.8 (max |Δv1|)",
                    err, 1e-8)]
    claims = [
        claim("ranger-step-time", "6.1.2", "the nominal gait meets the step-time limit t_st >= 0.4 (6.1c)", "0.4",
              float(fixed.step_time[0]), comparison="at_least", tol=0, basis="a constraint (6.1c)"),
    ]
    return StudyOutput("models", "Chapters 3-4, Sec. 6.1: the models", f"{len(ok)} ODE replays, max error {err:.2e}",
                       [("maps", str(path), "the IP and LIP step maps")], claims, {"replay_error": np.array(err)}, {},
                       checks)
