"""The membership grids' outer bound (issue #43, item 1): a state whose first stance ends in flight
before the shortest step time takes no step (outside V_1, so outside every C_n); skipping its
solves gives the same grid."""

import numpy as np
import pytest
from gaitsynth.models.ip3d import IP3D
from gaitsynth.regions.plane.grid import membership, takes_no_step
from gaitsynth.regions.plane.multistep import REPLAY_TOL, Goal
from gaitsynth.studies.ip3d_study import GOALS, LIMITS, Ip3dSettings

QUICK = Ip3dSettings.quick()
LIMITED = IP3D(**LIMITS)


def _proved(model):
    leans, speeds = QUICK.axes()
    return [(float(g), float(v)) for g in leans for v in speeds
            if model.in_v0(g, v) and takes_no_step(model, float(g), float(v))]


def test_a_state_proved_outside_takes_no_step_on_the_model():
    proved = _proved(LIMITED)
    assert proved, "the quick grid has states the bound proves outside"   # the identity test below acts
    rng = np.random.default_rng(0)
    box = LIMITED.control_box
    for state in proved:
        for u in rng.uniform(box.lo, box.hi, (100, 3)):
            assert LIMITED.step(list(state), u, tol=REPLAY_TOL).failure != 0, (state, u)
    # and a state it does not prove outside does take steps (its strike can come after t_min)
    t = LIMITED.latest_strike(0.0, 0.5, tol=REPLAY_TOL)
    assert t > LIMITS["t_min"] and not takes_no_step(LIMITED, 0.0, 0.5)


def test_without_a_step_time_limit_nothing_is_proved_outside():
    assert _proved(IP3D()) == []
    assert not takes_no_step(IP3D(p_max=0.25), 0.0, 0.95)


@pytest.mark.parametrize("goal", GOALS, ids=lambda g: g.kind)
def test_the_grid_with_the_bound_is_the_grid_without(goal):
    """The quick study grid of each goal with the limits of the study, the rule on and off: the
    same steps (so the same masks of every C_n); fewer or as many undecided-and-doubtful states."""
    leans, speeds = QUICK.axes()
    on = membership(LIMITED, goal, QUICK.limited_n_max, leans, speeds, compiled=False)
    off = membership(LIMITED, goal, QUICK.limited_n_max, leans, speeds, compiled=False, outer_bound=False)
    np.testing.assert_array_equal(on.steps, off.steps)
    for n in range(1, on.n_max + 1):
        np.testing.assert_array_equal(on.mask(n), off.mask(n))
    assert on.unresolved <= off.unresolved
    proved = {s for s in _proved(LIMITED)}
    for i, g in enumerate(on.gammas):
        for j, v in enumerate(on.speeds):
            if (float(g), float(v)) in proved:
                assert on.steps[i, j] == 0


def test_bad_flags_are_refused():
    with pytest.raises(ValueError, match="outer_bound"):
        membership(LIMITED, Goal("upright", 0.3), 1, [0.1], [0.5], outer_bound="yes")
