"""The biped's parts that need no MuJoCo: its MJCF text and parameters, and the study and command
saying plainly that the extra [sim] is missing."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from gaitsynth.synthesis import biped as B

import gaitsynth as gs


def test_mjcf_is_written_from_the_parameters():
    p = B.BipedParams(leg_length=1.0, total_mass=10.0, leg_mass=0.5, foot_mass=0.2)
    root = ET.fromstring(B.mjcf(p))
    masses = [float(g.get("mass")) for g in root.iter("geom") if g.get("mass")]
    assert abs(sum(masses) - 10.0) < 1e-9
    joints = [j.get("name") for j in root.iter("joint")]
    assert joints == ["root_x", "root_z", "pitchA", "lenA", "hip", "lenB"]
    hip = next(a for a in root.iter("motor") if a.get("name") == "hip")
    assert hip.get("ctrlrange") == f"{-p.hip_torque_max:.6g} {p.hip_torque_max:.6g}"
    assert gs.biped is B


def test_missing_mujoco_is_reported(monkeypatch, tmp_path, capsys):
    def missing() -> None:
        raise gs.GaitsynthError("the biped needs MuJoCo: pip install 'gaitsynth[sim]' (or pip install mujoco)")
    monkeypatch.setattr(B, "require_mujoco", missing)
    from gaitsynth.studies import biped_study
    out = biped_study.run(tmp_path, quick=True)
    assert out.summary.startswith("not run: the biped needs MuJoCo") and not out.claims
    from gaitsynth.studies.cli import main
    assert main(["biped", "--controller", "thesis"]) == 2
    assert "pip install 'gaitsynth[sim]'" in capsys.readouterr().err


@pytest.mark.parametrize("bad", [{"timestep": 0.01}, {"foot_radius": 0.5}, {"friction": float("nan")}])
def test_bad_parameters(bad):
    with pytest.raises(gs.GaitsynthError):
        B.BipedParams(**bad)
