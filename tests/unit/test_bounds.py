"""Speed bounds (#13 part 1): every midstance state inside [v_min, v_max], checked against an
independent computation (the base model's own grid transitions, masked) and by replaying the
NLP witnesses through the base model; Fig. 2.6's cuts are nested."""

import json

import numpy as np
import pytest
from gaitsynth.regions.grid import GridSettings, TransitionTable
from gaitsynth.studies.cli import main

import gaitsynth as gs
from gaitsynth.results import decode, encode


def test_bounded_model_narrows_the_state_box_and_reports_the_bound_first():
    m = gs.models.Bounded(gs.ranger(), 0.1, 0.4)
    assert m.state_box.lo == (0.1,) and m.state_box.hi == (0.4,)
    r = m.step([[0.05], [0.3], [0.5]], [[0.3, 0.05]] * 3)
    assert r.failure[0] == r.failure[2] == gs.ranger().Failure.STATE.value
    np.testing.assert_allclose(r.next_state[1], gs.ranger().step([[0.3]], [[0.3, 0.05]]).next_state[0])
    assert decode(encode(m)) == m
    assert gs.models.Bounded(m, v_max=0.3).params.v_max == 0.3 and gs.models.Bounded(m, v_max=0.3).base == gs.ranger()


@pytest.mark.parametrize("lo,hi", [(2.0, None), (0.5, 0.4), (float("nan"), 0.5)])
def test_bounds_outside_the_box_are_refused(lo, hi):
    with pytest.raises(gs.GaitsynthError, match="v_min"):
        gs.models.Bounded(gs.IP2D(), lo, hi)


def _masked_grid_viable(base, lo, hi, n_max=60):
    """V_∞ of ``base`` restricted to [lo, hi] from the base model's own transition table."""
    table = TransitionTable.build(base, GridSettings(state_points=301, control_points=81))
    axis = table.state_axes[0]
    alive = (axis >= lo) & (axis <= hi)
    for _ in range(n_max):
        succ = table.successor.reshape(len(axis), -1)
        ok = (succ >= 0) & alive[np.clip(succ, 0, None)]
        nxt = alive & ok.any(axis=1)
        if np.array_equal(nxt, alive):
            break
        alive = nxt
    return axis, alive


@pytest.mark.parametrize("lo,hi", [(0.3, 0.5), (0.5, 0.7)])
def test_speed_bounded_viable_set_against_the_masked_base_grid(lo, hi):
    base = gs.IP2D(p_max=0.1, t_min=0.6)
    v = gs.viable(gs.models.Bounded(base, lo, hi), n_max=30, resolution=41)
    axis, alive = _masked_grid_viable(base, lo, hi)
    h = axis[1] - axis[0]
    if not alive.any():
        assert v.infinity.is_empty
    else:
        ref = gs.regions.IntervalSet.from_mask(axis, alive)
        assert v.infinity.bounds == pytest.approx(ref.bounds, abs=2 * h)
    assert v.check() == []


def test_every_witness_of_a_bounded_sequence_stays_inside_the_bounds():
    base, lo, hi = gs.IP2D(p_max=0.1, t_min=0.6), 0.3, 0.5
    c = gs.controllable(gs.models.Bounded(base, lo, hi), 0.4, n_max=4, resolution=41)
    assert c.infinity.bounds[0] >= lo - 1e-12 and c.infinity.bounds[1] <= hi + 1e-12
    for name in base.control_names:
        for region in c.extended[name][1:]:
            w = region.witnesses.reshape(-1, region.witnesses.shape[-1])
            w = w[~np.isnan(w).any(axis=1)]
            step = base.step(w[:, :1], w[:, 1:3], tol=1e-7)   # the replay tolerance of the NLPs
            assert step.ok.all()
            assert (w[:, 0] >= lo - 1e-9).all() and (w[:, 0] <= hi + 1e-9).all()
            assert (step.next_state[:, 0] >= lo - 1e-7).all() and (step.next_state[:, 0] <= hi + 1e-7).all()


def test_cli_speed_bounds(capsys, tmp_path):
    out = tmp_path / "b.json"
    code = main(["regions", "--model", "ranger", "--v-min", "0.1", "--v-max", "0.4", "--resolution", "21",
                 "--n-max", "3", "--json", str(out)])
    _, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["params"]["v_min"] == 0.1 and doc["params"]["v_max"] == 0.4
    lo, hi = doc["controllable"]["inf"][0][0], doc["controllable"]["inf"][-1][1]
    assert lo >= 0.1 - 1e-12 and hi <= 0.4 + 1e-12 and doc["checks"] == []
    code = main(["regions", "--model", "ip2d", "--v-min", "2"])
    _, err = capsys.readouterr()
    assert code == 2 and "--v-min" in err
    code = main(["regions", "--model", "ip3d", "--v-max", "0.5"])
    _, err = capsys.readouterr()
    assert code == 2 and "--v-max does not apply" in err
