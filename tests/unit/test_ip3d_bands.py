"""Issue #44: the band protocol of the 3D controller comparisons, limited actuation, the heading
law and the mirror symmetry of the MPC's closed loop."""

import numpy as np
import pytest
from gaitsynth.models import IP3D
from gaitsynth.regions.multistep import Goal
from gaitsynth.synthesis.mpc import MPC, MPCSettings, run_closed_loop

from gaitsynth.errors import GaitsynthError


def test_mirror_images_of_a_state_are_both_recovered_on_the_heading_goal():
    """The state the 2-step MPC lost on the mirror-symmetric heading goal (issue #44) and its
    mirror image: both recovered, along mirror-image runs (the least squares that stopped at the
    iteration cap is continued to convergence)."""
    model, goal = IP3D(), Goal("heading", 0.3, 0.0)
    ctl = MPC(model, 2, goal, MPCSettings(compiled=False))
    runs = []
    for g0 in (0.38571428571428573, -0.38571428571428573):
        ctl.reset()
        runs.append(run_closed_loop(model, ctl.control, (g0, 0.15, 0.0), goal, steps=12, solve_log=ctl.log))
    assert all(r.success for r in runs)
    mirror = np.array([-1.0, 1.0, -1.0])
    assert np.allclose(runs[0].states, runs[1].states * mirror, atol=1e-5)


def test_continuations_are_checked():
    with pytest.raises(GaitsynthError, match="continuations"):
        MPCSettings(continuations=-1)
    assert MPCSettings(continuations=0).continuations == 0
