"""Capture regions (#13 part 4): the goal "come to a stop" on Koolen et al.'s point-foot LIP, the
N-step capture regions by the boundary NLPs against the closed form d_N, the grid engine and the CLI."""

import json
import math

import numpy as np
import pytest
from gaitsynth.models import LIPCapture, capture_radius
from gaitsynth.studies.cli import main

import gaitsynth as gs


def test_the_map_is_the_capture_point_dynamics():
    m = LIPCapture(step_max=0.8, t_min=0.3)
    r = m.step([[0.5], [-0.2], [0.5]], [[0.2, 0.3], [-0.1, 1.0], [0.9, 0.3]])
    np.testing.assert_allclose(r.next_state[:2, 0], [0.5 * math.exp(0.3) - 0.2, -0.2 * math.exp(1.0) + 0.1])
    assert list(r.ok) == [True, True, False]       # |s| <= 0.8
    assert not m.step([[0.1]], [[0.0, 0.2]]).ok[0]  # t >= t_min


def test_closed_form_recursion():
    d = [capture_radius(n, 0.8, 0.3) for n in range(6)]
    assert d[0] == 0
    for n in range(1, 6):
        assert d[n] == pytest.approx((d[n - 1] + 0.8) * math.exp(-0.3), rel=1e-14)
    assert capture_radius(math.inf, 0.8, 0.3) == pytest.approx(0.8 / (math.exp(0.3) - 1), rel=1e-14)


@pytest.mark.parametrize("step_max,t_min", [(0.8, 0.3), (0.5, 0.6)])
def test_capture_regions_match_koolen_to_1e_6(step_max, t_min):
    model = LIPCapture(step_max=step_max, t_min=t_min)
    seq = gs.controllable(model, 0.0, n_max=5, resolution=21)
    for n in range(1, 6):
        d = capture_radius(n, step_max, t_min)
        lo, hi = seq.sets[n].bounds
        assert len(seq.sets[n].intervals) == 1
        assert lo == pytest.approx(-d, abs=1e-6) and hi == pytest.approx(d, abs=1e-6)
    assert seq.check() == []          # the grid probe agrees


def test_extrapolated_limit_and_viable_set_are_d_infinity():
    model = LIPCapture(step_max=0.8, t_min=0.3)
    c = gs.controllable(model, 0.0, n_max=6, resolution=11)
    d_inf = capture_radius(math.inf, 0.8, 0.3)
    assert c.limit.status == "extrapolated"
    assert c.infinity.bounds[1] == pytest.approx(d_inf, abs=1e-6)          # Koolen's d_∞ (issue #38, case 2)
    assert abs(c.infinity.bounds[1] - d_inf) <= c.limit.error               # inside its own bound
    grid = gs.viable(model, n_max=60, engine="grid", resolution=401)
    h = float(np.diff(grid.domain.samples)[0])
    assert grid.infinity.bounds[1] == pytest.approx(capture_radius(math.inf, 0.8, 0.3), abs=2 * h)


def test_cli_capture_regions(capsys, tmp_path):
    out = tmp_path / "cap.json"
    code = main(["regions", "--model", "lip-capture", "--step-max", "0.8", "--t-min", "0.3",
                 "--resolution", "11", "--n-max", "3", "--json", str(out)])
    text, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["model"] == "lip-capture" and doc["target"] == [[0.0, 0.0]] and doc["checks"] == []
    for n in ("1", "2", "3"):
        (lo, hi), = doc["controllable"][n]
        assert hi == pytest.approx(capture_radius(int(n), 0.8, 0.3), abs=1e-6) and lo == pytest.approx(-hi)
    assert "C_1" in text


@pytest.mark.parametrize("argv,needle", [
    (["--step-max", "0"], "--step-max"),
    (["--t-min", "0"], "--t-min"),
    (["--x-max", "1"], "--x-max"),
])
def test_cli_capture_bad_limits(capsys, argv, needle):
    code = main(["regions", "--model", "lip-capture", *argv])
    _, err = capsys.readouterr()
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1
