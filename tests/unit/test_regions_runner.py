"""The regions study's runner: each sequence computed once, a plan sent to a pool gives the
serial sequences, and a request outside the plan is listed."""

import concurrent.futures as cf
import dataclasses

import numpy as np
import pytest
from gaitsynth.models import IP2D
from gaitsynth.studies.thesis_regions import RegionsStudySettings, _Request, _Runner

SETTINGS = RegionsStudySettings(resolution=21, n_max=3)


def _bounds(seq):
    return [s.bounds for s in seq.sets]


def test_a_request_is_computed_once_and_unplanned_ones_are_listed():
    seen = []
    runner = _Runner(SETTINGS, seen.append)
    runner.plan([_Request("controllable", IP2D(), 0.3)])
    a = runner.controllable(IP2D(), 0.3)
    b = runner.controllable(IP2D(), 0.3, resolution=SETTINGS.resolution, n_max=SETTINGS.n_max)  # the same
    assert a is b and len(runner.logs) == 1 and runner.unplanned == []
    runner.controllable(IP2D(), 0.3, n_max=1)
    assert runner.unplanned == [_Request("controllable", IP2D(), 0.3, n_max=1).label()]
    assert runner.totals()["nlp_solves"] == sum(log.nlp_solves for log in runner.logs) > 0
    assert runner.models() == 1 and len(seen) == 2


def test_a_plan_through_a_process_pool_gives_the_serial_sequences():
    plan = [_Request("controllable", IP2D(), 0.3), _Request("controllable", IP2D(p_max=0.3), 0.3, n_max=2),
            _Request("viable", IP2D())]
    serial = _Runner(SETTINGS, lambda _: None)
    serial.plan(plan)
    with cf.ProcessPoolExecutor(2) as pool:
        pooled = _Runner(SETTINGS, lambda _: None, pool)
        pooled.plan(plan)
        got = [pooled.sequence(r) for r in reversed(plan)][::-1]
    want = [serial.sequence(r) for r in plan]
    for x, y in zip(want, got, strict=True):
        assert _bounds(x) == _bounds(y)
        for k in x.extended:
            for ex, ey in zip(x.extended[k][1:], y.extended[k][1:], strict=True):
                np.testing.assert_array_equal(ex.bands, ey.bands)
    assert len(got[1].sets) <= 3          # the request's own n_max
    assert pooled.totals() == serial.totals() and pooled.unplanned == []


def test_compute_many_computes_each_request_once_and_matches_a_direct_call():
    import gaitsynth as gs
    s = gs.regions.RegionSettings(resolution=21, n_max=3)
    c = gs.regions.RegionRequest(kind="controllable", model=gs.IP2D(), target=0.3, settings=s)
    v = gs.regions.RegionRequest(kind="viable", model=gs.IP2D(), settings=s)
    def untimed(seq):   # the same computation, apart from its timings
        probe = {k: x for k, x in seq.log["probe"].items() if k != "seconds"}
        return dataclasses.replace(seq, log={**{k: x for k, x in seq.log.items() if "seconds" not in k}, "probe": probe})

    a, b, w = gs.compute_many([c, c, v])
    assert a is b
    direct = gs.controllable(gs.IP2D(), 0.3, resolution=21, n_max=3)
    assert gs.same(untimed(a), untimed(direct))
    with cf.ProcessPoolExecutor(2) as pool:   # CasADi's solvers are not for threads
        a2, w2 = gs.compute_many([c, v], pool)
    assert gs.same(untimed(a2), untimed(a)) and gs.same(untimed(w2), untimed(w))
    with pytest.raises(ValueError, match="target"):
        gs.regions.RegionRequest(kind="viable", model=gs.IP2D(), target=0.3)
    with pytest.raises(gs.ParameterError, match="kind"):
        gs.regions.RegionRequest(kind="robust", model=gs.IP2D(), target=0.3)
    with pytest.raises(gs.ParameterError, match="settings"):
        gs.regions.RegionRequest(kind="viable", model=gs.IP2D(), settings={"resolution": 21})
    with pytest.raises(gs.ParameterError, match="model"):
        gs.regions.RegionRequest(kind="viable", model="ip2d")
    for bad in (float("nan"), float("inf"), 1e300):   # refused by the engine, naming the target
        with pytest.raises(gs.ParameterError, match="target"):
            gs.compute_many([gs.regions.RegionRequest(kind="controllable", model=gs.IP2D(), target=bad, settings=s)])
    with pytest.raises(gs.ParameterError, match="requests"):
        gs.compute_many([0.3])
