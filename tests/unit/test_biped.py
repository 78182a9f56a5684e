"""The MuJoCo biped (optional extra [sim]): the MJCF it writes, one simulated step against the IP's
map, a short closed-loop walk, and a fall reported as a fall."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gaitsynth.synthesis import biped as B

import gaitsynth as gs

mujoco = pytest.importorskip("mujoco", reason="the biped needs MuJoCo (pip install 'gaitsynth[sim]')")


@pytest.fixture(scope="module")
def thesis():
    return gs.thesis_controller(gs.design_context(resolution=101))


def test_mjcf_has_ranger_proportions():
    p = B.BipedParams()
    m = mujoco.MjModel.from_xml_string(B.mjcf(p))
    assert math.isclose(float(m.body_mass.sum()), 9.91, rel_tol=1e-9)          # App. D.3
    assert m.nq == 6 and m.nu == 3 and m.opt.timestep == p.timestep
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, k) for k in range(m.njnt)]
    assert names == ["root_x", "root_z", "pitchA", "lenA", "hip", "lenB"]      # planar: no out-of-plane joint
    assert m.actuator_ctrlrange[0].tolist() == [-p.hip_torque_max, p.hip_torque_max]
    assert m.actuator_ctrlrange[1].tolist() == [-p.leg_force_max, p.leg_force_max]


def test_params_are_checked():
    with pytest.raises(gs.GaitsynthError, match="leg_length"):
        B.BipedParams(leg_length=-1.0)
    with pytest.raises(gs.GaitsynthError, match="foot_mass < leg_mass"):
        B.BipedParams(leg_mass=6.0)


def test_one_step_is_close_to_the_ip_map(thesis):
    b = B.Biped()
    b.reset_midstance(0.19)
    theta, rate = b.stance_state()
    assert abs(theta) < 1e-9 and math.isclose(rate * b.params.time_unit, 0.19, rel_tol=1e-3)
    rec = b.step(lambda v: (0.35, 0.05))
    ip = gs.IP2D().step([[0.19]], [[0.35, 0.05]]).next_state[0, 0]
    assert rec.failure is None
    assert abs(rec.x_struck - 0.35) < 0.01 and abs(rec.p_delivered - 0.05) < 1e-3
    assert abs(rec.v1 - ip) < 0.02                   # the model error of one step is small, not zero
    assert rec.v1 != ip


def test_walks_on_the_thesis_controller(thesis):
    run = B.walk(thesis, steps=30, label="thesis")
    assert not run.fell and run.steps_walked == 30 and run.fall is None
    assert np.all(np.abs(run.v[10:] - thesis.step.v_star) < 0.03)     # it settles near v*


def test_a_fall_is_reported_with_its_step_and_state(thesis):
    run = B.walk(thesis, steps=50, m_v=0.25, seed=0)      # far above the model's M_v
    assert run.fell and run.fall["step"] is not None and run.fall["reason"]
    assert run.steps_walked == run.fall["step"] < 50 and len(run.fall["state"]["qpos"]) == 6


def test_step_map_measured_against_the_ip():
    sm = B.step_map(gs.ranger(), points=(2, 2, 2), ranges={"v0": (0.15, 0.25), "x": (0.3, 0.4), "p": (0.02, 0.06)})
    assert sm.biped.shape == sm.ip.shape == (2, 2, 2) and sm.both.all() and sm.disagreements == 0
    assert 0 < sm.rms_error <= sm.max_error < 0.05


def test_a_push_off_that_lifts_the_hip_is_a_flight_failure():
    b = B.Biped()
    b.reset_midstance(0.4)
    rec = b.step(lambda v: (0.25, 0.3))           # the IP fails this step by flight (eq. 3.15a)
    assert not gs.IP2D().step([[0.4]], [[0.25, 0.3]]).ok[0]
    assert rec.failure is not None and "flight" in rec.failure


def test_biped_command(capsys, tmp_path):
    import json

    from gaitsynth.studies.cli import main
    code = main(["biped", "--controller", "thesis", "--resolution", "101", "--steps", "20", "--map", "--map-points", "2",
                 "--json", str(tmp_path / "b.json"), "--plot", str(tmp_path / "fig")])
    out, _ = capsys.readouterr()
    doc = json.loads((tmp_path / "b.json").read_text())
    assert code == 0 and "walked 20 of 20 steps" in out
    assert doc["controller"] == "thesis" and doc["steps_walked"] == 20 and doc["fell"] is False and doc["fall"] is None
    assert set(doc["map_error"]) >= {"max", "rms"} and doc["seconds"] > 0
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == ["fig-biped-map.png", "fig-biped-walk.png"]


@pytest.mark.parametrize("argv, message", [
    (["--controller", "explicit-3d"], "on the 2D biped"),
    (["--controller", "thesis", "--seeds", "2"], "apply only with --thresholds"),
    (["--controller", "thesis", "--map-points", "3"], "--map-points applies only with --map"),
    (["--controller", "thesis", "--steps", "0"], "--steps must be"),
])
def test_biped_command_bad_input(capsys, argv, message):
    from gaitsynth.studies.cli import main
    code = main(["biped", *argv])
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err


def test_report_round_trip(thesis, tmp_path):
    rep = B.biped_report(thesis, gs.ranger(), label="thesis", steps=5)
    rep.save(tmp_path / "rep")
    back = gs.load(tmp_path / "rep")
    assert gs.same(back, rep) and back.to_json()["steps_walked"] == 5
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    back.plot(ax)
    plt.close(fig)
