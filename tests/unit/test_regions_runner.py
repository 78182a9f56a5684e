"""The regions study's runner: each sequence computed once, a plan sent to a pool gives the
serial sequences, and a request outside the plan is listed."""

import concurrent.futures as cf

import numpy as np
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
