"""Stepping stones (#13 part 2): the terrain, the (s, v) regions by the NLP and grid engines, flat
ground as a single unbounded stone, nestedness, agreement of the engines, JSON round trip."""

import json
import math

import numpy as np
import pytest

import gaitsynth as gs

EXAMPLE = "0:0.6,0.9:1.4,1.8:inf"


@pytest.fixture(scope="module")
def ranger_nlp():
    return gs.stones.stepping_stones(gs.ranger(), EXAMPLE, 2, 0.19, n_max=3, speeds=np.linspace(0.05, 0.85, 9))


def test_terrain_parses_and_validates():
    t = gs.stones.Terrain.parse(EXAMPLE)
    assert t.stones == ((0.0, 0.6), (0.9, 1.4), (1.8, math.inf)) and str(t) == EXAMPLE and t.n_stones == 3
    assert t.stone_of(np.array([-1, 0.3, 0.7, 1.0, 5.0])).tolist() == [-1, 0, -1, 1, 2]
    assert gs.stones.Terrain.parse("-inf:inf").contains(1e5)
    for bad in ["", " ", "0:1:2", "1:0", "0:1,0.5:2", "0:1,1:2", "nan:1", "0:nan", "a:b", "inf:inf",
                "-inf:-inf", "0:1e9", "0:1,"]:
        with pytest.raises(gs.GaitsynthError, match="terrain"):
            gs.stones.Terrain.parse(bad)
    with pytest.raises(gs.GaitsynthError, match="terrain"):
        gs.stones.Terrain(())


def test_bad_arguments_name_the_parameter():
    with pytest.raises(gs.GaitsynthError, match="goal_stone"):
        gs.stones.stepping_stones(gs.IP2D(), EXAMPLE, 3, 0.3)
    with pytest.raises(gs.GaitsynthError, match="goal_stone"):
        gs.stones.stepping_stones(gs.IP2D(), EXAMPLE, -1, 0.3)
    with pytest.raises(gs.GaitsynthError, match="one-dimensional"):
        gs.stones.stepping_stones(gs.IP3D(), EXAMPLE, 2, 0.3)
    with pytest.raises(gs.GaitsynthError, match="step-length"):
        gs.stones.stepping_stones(gs.LIPCapture(), EXAMPLE, 2, 0.0)
    with pytest.raises(gs.GaitsynthError, match="n_max"):
        gs.stones.stepping_stones(gs.IP2D(), EXAMPLE, 2, 0.3, n_max=0)
    with pytest.raises(gs.GaitsynthError, match="target"):
        gs.stones.stepping_stones(gs.IP2D(), EXAMPLE, 2, 1.5)
    with pytest.raises(gs.GaitsynthError, match="speeds"):
        gs.stones.stepping_stones(gs.IP2D(), EXAMPLE, 2, 0.3, speeds=[0.5, 0.2])


@pytest.mark.parametrize("text", ["-inf:inf", "0:inf"])
def test_one_unbounded_stone_is_flat_ground_nlp(text):
    """Each slice is all of the s range or nothing, and the speeds with all of it are the flat C_n."""
    model, n_max = gs.IP2D(), 2
    flat = gs.controllable(model, 0.3, n_max=n_max, resolution=101)
    speeds = np.array([v for v in np.linspace(0.04, 0.98, 13)
                       if all(flat.sets[n].distance_to_boundary(v) > 1e-3 for n in range(1, n_max + 1))])
    res = gs.stones.stepping_stones(model, text, 0, 0.3, n_max=n_max, speeds=speeds, s_range=(0.0, 1.0))
    assert res.solver_failures == () and res.check() == []
    for n in range(1, n_max + 1):
        for j, v in enumerate(speeds):
            region = res.region(n, j)
            assert region.is_empty or region.hausdorff(gs.regions.IntervalSet([[0.0, 1.0]])) < 1e-12
            assert (not region.is_empty) == bool(flat.sets[n].contains(v)), (n, v)
        assert res.speed_projection(n).tolist() == [bool(flat.sets[n].contains(v)) for v in speeds]


@pytest.mark.parametrize("model,target", [(gs.IP2D(), 0.3), (gs.LIP2D(t_min=0.3), (0.2, 0.4)), (gs.ranger(), 0.19)])
def test_one_unbounded_stone_is_flat_ground_grid(model, target):
    """The grid engine on one stone -inf:inf is the flat grid engine exactly (same nodes)."""
    grid = gs.regions.GridSettings(state_points=61, control_points=tuple(61 if c == "x" else 21 for c in model.control_names))
    res = gs.stones.stepping_stones(model, "-inf:inf", 0, target, n_max=4, engine="grid", grid=grid)
    flat = gs.controllable(model, target, n_max=4, engine="grid", grid=grid, resolution=61)
    axis = res.speeds
    for n in range(1, 5):
        m = res.mask(n)
        assert (m == m[:1]).all()                                           # the same on every s
        flat_mask = flat.sets[min(n, len(flat.sets) - 1)].contains(axis, tol=1e-12)
        assert m[0].tolist() == flat_mask.tolist(), n


def test_the_engines_agree_on_the_example(ranger_nlp):
    res = ranger_nlp
    assert res.check() == [] and res.solver_failures == ()
    assert res.agreement["grid_only"] == 0 and res.agreement["agree"] > 500
    grid = gs.stones.stepping_stones(gs.ranger(), EXAMPLE, 2, 0.19, n_max=3, engine="grid")
    assert grid.check() == []
    assert gs.regions.stones.agreement(res, grid, 3)["grid_only"] == 0
    # nested, on the stones, and the goal stone's own states need its speed
    for n in range(2, 4):
        assert (res.mask(n - 1) <= res.mask(n)).all() and (grid.mask(n - 1) <= grid.mask(n)).all()
        assert res.area(n - 1) <= res.area(n) + 1e-12
    assert (res.steps_needed[~res.terrain.contains(res.s_axis)] == -1).all()
    # Ranger steps at most 0.9: from the start of the first stone the far stone is out of reach in one step
    assert all(r.is_empty or r.bounds[0] > 0.8 for r in res.regions(1))


def test_json_and_round_trip(ranger_nlp, tmp_path):
    doc = json.loads(json.dumps(ranger_nlp.to_json(), allow_nan=False))
    assert {"steps_needed", "controllable", "area", "terrain", "solver_failures", "goal_stone", "checks"} <= set(doc)
    assert doc["terrain"]["text"] == EXAMPLE and doc["terrain"]["stones"][2] == [1.8, "inf"]
    assert len(doc["controllable"]["3"]) == len(ranger_nlp.speeds) and doc["checks"] == []
    back = gs.stones.SteppingStones.load(ranger_nlp.save(tmp_path / "stones"))
    assert gs.same(back, ranger_nlp) and back.terrain == ranger_nlp.terrain and back.area(2) == ranger_nlp.area(2)
    ax = ranger_nlp.plot()
    assert ax.get_xlabel().startswith("stance foot")


def test_default_goal_speed_is_flat_viable():
    res = gs.stones.stepping_stones(gs.IP2D(), "0:0.5,0.7:inf", n_max=1, engine="grid")
    assert res.goal_stone == 1 and not res.target_given
    assert res.target.bounds == pytest.approx(gs.viable(gs.IP2D(), resolution=41, n_max=20).infinity.bounds)


def test_interior_points_of_the_nlp_intervals_have_witnesses(ranger_nlp):
    """The union of [min s0, max s0] per stone sequence is trusted only where interior states
    have replayed witnesses of their own; a missing one fails check()."""
    import dataclasses
    assert ranger_nlp.log["interior_checked"] > 50 and ranger_nlp.log["interior_unverified"] == []
    gap = dataclasses.replace(ranger_nlp, log={**ranger_nlp.log, "interior_unverified": [[2, 0.45, "0-1-2", 0.3]]})
    msgs = gap.check()
    assert len(msgs) == 1 and "no witness of their own" in msgs[0] and "s0 = 0.3" in msgs[0]
