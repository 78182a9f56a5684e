"""What the commands print and write matches what they computed: no ratio to a C_∞ that was not
reached, no V_∞ called converged when it is not, no flag accepted and then ignored, and error
messages that spell names as the user types them."""

import json
import subprocess
import sys

import numpy as np
import pytest
from gaitsynth.regions.measures import two_step_ratio
from gaitsynth.studies.cli import main

import gaitsynth as gs


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(capsys, *argv):
    code, _, err = run(capsys, *argv)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    return err


def test_no_ratio_to_a_c_infinity_not_reached(capsys, tmp_path):
    target = tmp_path / "r.json"
    code, out, _ = run(capsys, "regions", "--model", "ip2d", "--resolution", "21", "--n-max", "1", "--p-max", "0.25",
                       "--t-min", "0.5", "--json", str(target))
    assert code == 0
    doc = json.loads(target.read_text())
    assert doc["converged_at"] is None and doc["claims"]["two_step_ratio"] is None
    assert doc["claims"]["extended_area_ratio"] is None
    assert "μ(C_2)/μ(C_∞) = undefined (C_∞ not known)" in out
    assert "V_∞ not reached by n_max = 1: " in out and "stops changing at n = None" not in out
    assert "WARNING: C_∞ not reached" in out and doc["controllable"]["inf"] is None
    assert doc["claims"]["viable_not_controllable"] is None and "viable_not_controllable" in doc["claims_undefined"]
    assert "area(C̄_1^x)" in out and "area(C̄_∞^x)" not in out


def test_a_converged_run_keeps_its_ratios(capsys, tmp_path):
    target = tmp_path / "r.json"
    code, out, _ = run(capsys, "regions", "--model", "ip2d", "--resolution", "21", "--p-max", "0.25", "--t-min", "0.5",
                       "--json", str(target))
    doc = json.loads(target.read_text())
    assert code == 0 and doc["converged_at"] is not None
    assert 0 < doc["claims"]["two_step_ratio"] <= 1 and doc["claims"]["extended_area_ratio"]["x"]["inf"] == 1.0
    assert "V_n stop changing at n = " in out and "WARNING" not in out
    assert doc["limit"]["status"] == "converged" and doc["controllable"]["inf"] == doc["limit"]["set"]


def test_two_step_ratio_of_one_unconverged_set_is_undefined():
    seq = gs.controllable(gs.IP2D(), 0.3, n_max=1, resolution=21)
    assert seq.converged_at is None and np.isnan(two_step_ratio(seq))


def test_ip3d_refuses_a_parameter_axis(capsys):
    err = one_line_error(capsys, "regions", "--model", "ip3d", "--resolution", "3", "--n-max", "1",
                         "--param-axis", "garbage")
    assert "--param-axis does not apply to --model ip3d" in err


def test_ip3d_flags_with_terrain_name_the_conflict(capsys):
    err = one_line_error(capsys, "regions", "--model", "ip3d", "--terrain", "0:1", "--no-compiled")
    assert "--no-compiled does not combine with --terrain" in err
    err = one_line_error(capsys, "regions", "--model", "ranger", "--no-compiled")
    assert "--no-compiled applies only to --model ip3d" in err


def test_messages_spell_names_whole(capsys):
    err = one_line_error(capsys, "step", "--model", "ip2d", "--v0", "0.3", "--x", "0.5", "--p", "0.05",
                         "--step-max", "0.3")
    assert "--step-max does not apply to model ip2d" in err and "ste--p-max" not in err
    err = one_line_error(capsys, "regions", "--model", "ip2d", "--param-axis", "p_max:0:0.3:1")
    assert "'p_max:0:0.3:1'" in err                     # the value as typed, not respelled as a flag


def test_a_given_degree_above_the_targets_is_refused(capsys):
    err = one_line_error(capsys, "synthesize", "--model", "ranger", "--target-range", "0.1:0.3", "--targets", "2",
                         "--degree", "2", "--resolution", "11", "--n-max", "2", "--executor", "serial")
    assert "--degree must be <= 1 (K - 1 for --targets K = 2), got 2" in err


def test_robustness_draws_its_surface(capsys, tmp_path):
    out_dir = tmp_path / "figs"
    code, out, _ = run(capsys, "robustness", "--model", "ranger", "--resolution", "21", "--steps", "1", "--seeds", "1",
                       "--surface-points", "2", "--plot", str(out_dir), "--json", str(tmp_path / "r.json"))
    assert code == 0 and (out_dir / "fig-6.8.png").stat().st_size > 0
    surface = json.loads((tmp_path / "r.json").read_text())["surface"]
    failing = sum(row[2] is None for row in surface)
    assert f"({failing} failing even with m_p = 0: null in the JSON)" in out


@pytest.mark.parametrize("argv", [["--json", "-"]])
def test_robustness_json_to_stdout_is_only_json(capsys, argv):
    code, out, _ = run(capsys, "robustness", "--model", "ranger", "--resolution", "21", "--steps", "1", "--seeds", "1",
                       "--surface-points", "2", *argv)
    assert code == 0 and set(json.loads(out)) >= {"M_v", "M_x", "M_p", "surface"}


def test_a_closed_pipe_ends_quietly():
    """`--json - | head`: the reader goes away; the command ends without an error line or traceback."""
    script = (f"set -o pipefail; {sys.executable} -m gaitsynth.studies.cli step --model ip2d --v0 0.3 --x 0.5 "
              "--p 0.05 --json - | true")           # the reader is gone long before the command writes
    done = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode in (0, 141) and done.stderr.strip() == "", done.stderr   # 0: the write beat the exit


def test_cli_modules_are_thin_and_import_only_the_facade():
    """Each command module parses, calls ``import gaitsynth as gs`` and prints: at most 250 lines,
    and no import of the library's internals (models/, regions/, synthesis/) past the facade."""
    import ast
    from pathlib import Path
    folder = Path(__file__).resolve().parents[2] / "studies" / "cli"
    past = []
    for path in sorted(folder.glob("*.py")):
        text = path.read_text(encoding="utf-8")
        assert len(text.splitlines()) <= 250, (path.name, len(text.splitlines()))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ImportFrom):
                module = node.module or ""
                inside = (node.level == 3 and module.split(".")[0] in ("models", "regions", "synthesis")) or \
                    (node.level == 0 and module.split(".")[:2] in (["gaitsynth", "models"], ["gaitsynth", "regions"],
                                                                   ["gaitsynth", "synthesis"]))
                if inside:
                    past.append(f"{path.name}:{node.lineno} {module}")
            elif isinstance(node, ast.Import):
                past += [f"{path.name}:{node.lineno} {a.name}" for a in node.names
                         if a.name.startswith(("gaitsynth.models", "gaitsynth.regions", "gaitsynth.synthesis"))]
    assert past == []
