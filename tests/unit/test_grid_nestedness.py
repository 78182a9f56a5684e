"""Nestedness in the membership grids (issue #43, item 1): C_n ⊆ C_{n+1} (thesis Sec. 2.2: C_n is
"n or fewer steps", rule 2.19), so a member of C_k needs no solve of a longer horizon -- the grid
never makes one -- and for the walking goals the k-step witness extended by a step of the goal
gait is a (k+1)-step witness."""

import numpy as np
import pytest
from gaitsynth.models.ip3d import IP3D
from gaitsynth.regions.plane.grid import POLISH_SUBSTEPS, RESIDUAL_TOL, membership
from gaitsynth.regions.plane.multistep import Goal, MultiStepNLP, replay

MODEL = IP3D()


def test_a_member_of_c_k_gets_no_solve_of_a_longer_horizon(monkeypatch):
    goal = Goal("upright", 0.3)
    solves = []
    real = MultiStepNLP.solve

    def recorded(self, state, g, guess=None):
        plan = real(self, state, g, guess)
        if self.extremise is None and self.substeps != POLISH_SUBSTEPS:
            solves.append((self.horizon, (float(state[0]), float(state[1])), plan.success))
        return plan

    monkeypatch.setattr(MultiStepNLP, "solve", recorded)
    grid = membership(MODEL, goal, 2, [0.15, 0.45], [0.1, 0.3, 0.6, 0.85], compiled=False, mirror=False)
    steps = {(float(g), float(v)): int(grid.steps[i, j]) for i, g in enumerate(grid.gammas)
             for j, v in enumerate(grid.speeds)}
    assert {1, 2} & set(steps.values()), steps          # members to check
    for k, state, _ in solves:
        assert steps[state] != -1 and (steps[state] == 0 or k <= steps[state]), (k, state, steps[state])
    # every member's last coarse solve at its fewest steps succeeded (that plan is its witness)
    for state, n in steps.items():
        if n >= 1:
            assert any(k == n and s == state and ok for k, s, ok in solves), state
    for n in range(1, grid.n_max):
        assert np.all(grid.mask(n) <= grid.mask(n + 1))


@pytest.mark.parametrize("goal,state", [(Goal("upright", 0.3), (0.2, 0.4)), (Goal("heading", 0.3, 0.6), (0.35, 1 / 3))],
                         ids=["upright", "heading"])
def test_a_one_step_witness_walked_on_in_the_goal_gait_is_a_two_step_witness(goal, state):
    """The assumption under C_n ⊆ C_{n+1} for a walking goal: the goal gait takes the goal to
    itself (a step from upright midstance at v_t back to upright at v_t, the heading kept: the
    gait is the step to heading 0 in the frame of its own midstance).  For standing still C_n is
    the union over k <= n steps by definition (rule 2.19): the grid's masks count fewer steps."""
    one = MultiStepNLP(MODEL, 1, goal.kind)
    plan = one.solve(state, goal)
    # the goal gait: upright at v_t from upright midstance at v_t (a step in the sagittal plane,
    # z = 0 by symmetry: it keeps the heading)
    gait = MultiStepNLP(MODEL, 1, "upright").solve((0.0, goal.speed), Goal("upright", goal.speed))
    assert plan.success and gait.success and abs(gait.controls[0, 1]) < 1e-6
    _, fail, res = replay(MODEL, state, plan.controls, goal)
    assert fail == 0 and res < RESIDUAL_TOL
    _, fail, res = replay(MODEL, state, np.vstack([plan.controls, gait.controls]), goal)
    assert fail == 0 and res < 10 * RESIDUAL_TOL
