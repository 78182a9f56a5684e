"""The counting rule of thesis Sec. 5.1 checked on the 3D IP: a goal with m_goal restrictions
reached in n steps of m_cont controls each leaves a family of dimension n·m_cont - m_goal, which
is compared with n·m_cont - rank of the goal map's Jacobian in the controls (central differences
on the numeric ODE model at generic feasible plans)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ...models.ip3d import IP3D, next_footstep
from ...results import Result

__all__ = ["CountingRow", "goal_map", "family_dimensions"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class CountingRow(Result):
    """One goal: its restrictions m_goal, the steps n and controls n·m_cont, what the rule
    predicts, the Jacobian's singular values and rank, and the family dimension they give."""

    goal: str
    m_goal: int
    steps: int
    controls: int
    rule_predicts_region: bool
    rule_family_dimension: int | None
    jacobian_rank: int
    singular_values: np.ndarray
    family_dimension: int | None

    @property
    def agrees(self) -> bool:
        return self.rule_family_dimension == self.family_dimension


def goal_map(model: IP3D, state: tuple[float, float], controls: np.ndarray, outputs: str) -> np.ndarray:
    """Goal quantities after the plan (numeric model): 'EL' (E, L), 'ELh' (E, L, heading) of the
    last heel strike, or 'state+foot' ((γ, v, φ) at the last midstance and the foot X, Z)."""
    gamma, v, heading = state[0], state[1], 0.0
    foot = np.zeros(2)
    for k, u in enumerate(controls):
        r = model.step([gamma, v], u)
        foot = next_footstep(foot, heading, u)
        if k == len(controls) - 1 and outputs != "state+foot":
            d = r.detail
            vals = [float(d["energy"]), float(d["momentum"])]
            if outputs == "ELh":
                vals.append(heading + float(d["heading_post"]))
            return np.array(vals)
        gamma, v = float(r.next_state[0]), float(r.next_state[1])
        heading += float(r.next_state[2])
    return np.array([gamma, v, heading, foot[0], foot[1]])


def family_dimensions(model: IP3D, eps: float = 1e-6) -> list[CountingRow]:
    """The counting rule 5.1 for the thesis' goals (i)-(iii) at generic feasible plans."""
    state = (0.12, 0.42)
    one = np.array([[0.5, 0.16, 0.06]])
    two = np.array([[0.5, 0.16, 0.06], [0.45, -0.1, 0.05]])
    cases = [("(i) stand still: γ = 0, v = 0", 2, 1, one, "EL"),
             ("(ii) any midstance state (γ, v, φ)", 3, 1, one, "ELh"),
             ("(iii) state and foot location, one step", 5, 1, one, "state+foot"),
             ("(iii) state and foot location, two steps", 5, 2, two, "state+foot")]
    rows = []
    for label, m_goal, n, plan, outputs in cases:
        u0 = plan.ravel()
        f0 = goal_map(model, state, plan, outputs)
        jac = np.zeros((len(f0), len(u0)))
        for j in range(len(u0)):
            du = np.zeros_like(u0)
            du[j] = eps
            jac[:, j] = (goal_map(model, state, (u0 + du).reshape(plan.shape), outputs)
                         - goal_map(model, state, (u0 - du).reshape(plan.shape), outputs)) / (2 * eps)
        sv = np.linalg.svd(jac, compute_uv=False)
        rank = int(np.sum(sv > 1e-6 * sv[0]))
        m_cont = 3 * n
        rows.append(CountingRow(goal=label, m_goal=m_goal, steps=n, controls=m_cont,
                                rule_predicts_region=m_cont >= m_goal,
                                rule_family_dimension=m_cont - m_goal if m_cont >= m_goal else None,
                                jacobian_rank=rank, singular_values=sv,
                                family_dimension=m_cont - rank if rank == len(f0) else None))
    return rows


