"""The examples run as a user runs them: the quickstart, and the SLIP (a user model in one file)
whose regions come out of both engines and agree."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(script, *args, cwd):
    r = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=cwd, capture_output=True,
                       text=True, timeout=1200, env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin",
                                                     "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


@pytest.mark.slow
def test_quickstart_runs(tmp_path):
    out = run("quickstart.py", "--quick", cwd=tmp_path)
    assert "C_1 = IntervalSet([0, 0.8204" in out and "reloaded:" in out
    assert (tmp_path / "quickstart.png").stat().st_size > 10_000
    assert (tmp_path / "ip-regions.json").exists() and (tmp_path / "ip-regions.npz").exists()


def _slip():
    sys.path.insert(0, str(EXAMPLES))
    try:
        import slip
    finally:
        sys.path.pop(0)
    return slip


def test_slip_numeric_map_matches_an_ode_integration():
    from scipy.integrate import solve_ivp
    slip = _slip()
    m = slip.SLIP()
    P = m.params
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(60):
        s, a = rng.uniform(0.2, 0.9), rng.uniform(0.3, 1.1)
        r = m.step([s], [a])
        if r.failure != 0:
            continue
        y = s * slip.energy(P) / (P.mass * P.gravity)
        z0 = [-math.sin(a), math.cos(a), math.sqrt(2 * slip.energy(P) * (1 - s) / P.mass),
              -math.sqrt(2 * P.gravity * (y - math.cos(a)))]

        def f(t, z):
            c = P.stiffness / P.mass * (1 / math.hypot(z[0], z[1]) - 1)
            return [z[2], z[3], c * z[0], c * z[1] - P.gravity]

        lift = lambda t, z: z[0] ** 2 + z[1] ** 2 - 1
        lift.terminal, lift.direction = True, 1
        sol = solve_ivp(f, (0, 3), z0, events=lift, rtol=1e-12, atol=1e-12, method="DOP853")
        zl = sol.y_events[0][0]
        s1 = P.mass * P.gravity * (zl[1] + zl[3] ** 2 / (2 * P.gravity)) / slip.energy(P)
        assert float(r.next_state[0]) == pytest.approx(s1, abs=1e-6)
        assert float(r.events[0]) == pytest.approx(sol.t_events[0][0], abs=1e-6)
        checked += 1
    assert checked >= 10
    # numeric and symbolic forms are the same equations
    s, a = 0.4, math.radians(40)
    r = m.step([s], [a])
    out = m.symbolic([s], [a], r.events)
    assert float(out[0]) == pytest.approx(float(r.next_state[0]), abs=1e-12)
    assert abs(float(out[4])) < 1e-10
    # every failure reason is reachable
    S, A = np.meshgrid(np.linspace(0.02, 0.98, 25), np.radians(np.linspace(-10, 70, 25)), indexing="ij")
    reasons = set(np.unique(m.step(S[..., None], A[..., None]).failure).tolist())
    assert reasons >= {0, 3, 4, 5, 6}


@pytest.mark.slow
def test_slip_regions_by_both_engines(tmp_path):
    out = run("slip.py", "--quick", "--json", str(tmp_path / "slip.json"), cwd=tmp_path)
    doc = json.loads((tmp_path / "slip.json").read_text())
    assert "V_∞" in out and "μ(C_2)/μ(C_∞)" in out
    assert doc["viable_converged_at"] is not None and doc["checks"] == []
    (lo, hi), = doc["viable"]["inf"]
    (glo, ghi), = doc["grid"]["viable"]["inf"]
    h = 1 / (len(doc["extended"]["alpha"]["v0"]) - 1)
    assert abs(lo - glo) <= h and abs(hi - ghi) <= h          # the engines agree to a grid cell
    assert set(doc["controllable"]) >= {"1", "2", "inf"} and 0 < doc["two_step_ratio"] <= 1
    assert len(doc["extended"]["alpha"]["inf"]) == len(doc["extended"]["alpha"]["v0"])


def test_rimless_script_reports_its_error_against_the_closed_form(tmp_path):
    doc = json.loads(run("rimless.py", "--resolution", "101", "--json", "-", cwd=tmp_path))
    assert doc["max_error_top"] < 1e-8 and doc["max_error_bottom"] < 1e-8 and doc["checks"] == []
