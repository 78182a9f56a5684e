"""Exported controllers (gs.export): the JSON document loads back into the same controller, and the
C99 code, compiled with the system compiler, reproduces the Python controller on >= 10,000 inputs
(the domain's edges, points outside it, NaN and infinities included) to 1e-12 with the same
status codes."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess

import numpy as np
import pytest
from gaitsynth.synthesis import export as ex

import gaitsynth as gs

TOL = 1e-12
CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine to build the exported C")


@pytest.fixture(scope="module")
def ctx():
    return gs.design_context(resolution=41)


@pytest.fixture(scope="module")
def exports(ctx):
    """One export of each family, from real syntheses at small resolutions."""
    thesis = ex.describe(gs.thesis_controller(ctx), model=ctx, name="gs_thesis")
    two_slope = gs.synthesis.Controller(gs.synthesis.AbsValueStepSize(v_star=ctx.gait.v, x_star=ctx.gait.x, alpha_left=1.3, alpha_right=0.45),
                              thesis.controller.push)
    asym = ex.describe(two_slope, model=ctx, name="gs_two_slope")
    family = ex.describe(gs.speed.speed_family(gs.ranger(), [0.1, 0.2, 0.3], resolution=21, degree=2), name="gs_family")
    ip3d = gs.IP3D()
    explicit = ex.describe(gs.mpc.explicit_controller(ip3d, 0.3, gs.mpc.ExplicitSettings(leans=5, speeds=5)), model=ip3d,
                           name="gs_explicit")
    return {"thesis": thesis, "two-slope": asym, "speed-family": family, "explicit-3d": explicit}


def _inputs(e: ex.ControllerExport) -> list[np.ndarray]:
    return ex.check_inputs(e)


@needs_cc
@pytest.mark.parametrize("which", ["thesis", "two-slope", "speed-family", "explicit-3d"])
def test_c_reproduces_python(exports, which, tmp_path):
    e = exports[which]
    inputs = _inputs(e)
    assert len(inputs[0]) >= 10_000
    res = ex.check_c(e, tmp_path, inputs=inputs)
    got = res["outputs"]
    want, status = e.evaluate(*inputs)
    assert res["inputs"] == len(inputs[0]) and res["nonfinite_outputs"] == 0 and res["status_mismatches"] == 0
    for k, w in enumerate(want):
        err = np.abs(got[:, 2 * k] - w)
        assert err.max() <= TOL, f"{e.outputs[k]}: max |C - Python| = {err.max():.3g}"
        assert res["max_error"][e.outputs[k]] == err.max()
        np.testing.assert_array_equal(got[:, 2 * k + 1], status)
    # inside the domain the export is the Python controller itself (no guard in the way)
    inside = np.all([(a >= lo) & (a <= hi) for a, (lo, hi) in zip(inputs, e.domain)], axis=0)
    assert inside.sum() > 1000 and np.all(status[inside] == 0)
    c = e.controller
    raw = {"step-push": lambda: c(inputs[0][inside]), "speed-family": lambda: c.control(inputs[0][inside], inputs[1][inside]),
           "explicit-3d": lambda: np.moveaxis(c.evaluate(inputs[0][inside], inputs[1][inside]), -1, 0)}[e.family]()
    for k, w in enumerate(raw):
        assert np.abs(got[inside, 2 * k] - w).max() <= TOL
    # every status occurs: clamped, not finite, and fine
    assert {0, ex.STATUS_CLAMPED, ex.STATUS_NOT_FINITE} <= set(np.unique(status).tolist())


@needs_cc
def test_a_wrong_c_is_caught(exports, tmp_path):
    """The check fails a C file whose constant is one ulp off (the comparison can fail)."""
    e = exports["thesis"]
    bad = dataclasses.replace(e, controller=gs.synthesis.Controller(dataclasses.replace(
        e.controller.step, alpha_left=float(np.nextafter(e.controller.step.alpha_left, 1.0)) + 1e-9), e.controller.push))
    res = ex.check_c(bad, tmp_path / "bad")
    assert res["max_error"]["x"] == 0.0          # checked against its own Python: consistent
    ours = ex.check_c(e, tmp_path / "good")["outputs"]
    assert np.max(np.abs(res["outputs"][:, 0] - ours[:, 0])) > 1e-12   # but not the thesis controller's


@needs_cc
def test_c_step_push_is_bit_exact_and_uses_only_fabs_fmin_fmax(exports, tmp_path):
    e = exports["thesis"]
    res = ex.check_c(e, tmp_path)
    assert res["identical"]                    # same operations in the same order: the same bits
    assert ex.check_c(exports["explicit-3d"], tmp_path / "x3")["identical"]
    for which in ("thesis", "speed-family", "explicit-3d"):
        f = exports[which]
        ex.export(f, tmp_path / f.name, format="c")
        obj = tmp_path / f"{f.name}.o"
        subprocess.run([CC, "-std=c99", "-O0", "-c", str(tmp_path / f"{f.name}.c"), "-o", str(obj)], check=True)
        nm = shutil.which("nm")
        if nm:
            undefined = subprocess.run([nm, "-u", str(obj)], check=True, capture_output=True, text=True).stdout.split()
            names = {s for s in undefined if s not in ("U", "w")}
            assert names <= {"fabs", "fmin", "fmax"}, names


@needs_cc
def test_c_has_no_undefined_behaviour(exports, tmp_path):
    """The explicit controller (a cast to int inside) under the undefined-behaviour sanitizer."""
    e = exports["explicit-3d"]
    try:
        res = ex.check_c(e, tmp_path, flags=("-fsanitize=undefined", "-fno-sanitize-recover=all"))
    except gs.GaitsynthError as exc:
        if "did not compile" in str(exc):
            pytest.skip(f"the compiler does not build with -fsanitize=undefined: {exc}")
        raise
    assert res["nonfinite_outputs"] == 0 and res["max_error"]["x"] <= TOL


def test_json_round_trip_and_load(exports, tmp_path):
    for which, e in exports.items():
        path, = ex.export(e, tmp_path / which, format="json")
        doc = json.loads(path.read_text())
        assert doc["format"] == ex.FORMAT and doc["family"] == e.family and doc["gaitsynth"] == gs.__version__
        assert [i["name"] for i in doc["inputs"]] == list(e.inputs) and len(doc["sha256"]) == 64
        assert all(o["unit"] for o in doc["outputs"]) and doc["model"]["limits"]
        back = gs.load(path)
        assert type(back) is type(e.controller) and gs.same(back, e.controller)
        inputs = _inputs(e)
        again = ex.read(path)
        for a, b in zip(again.evaluate(*inputs)[0], e.evaluate(*inputs)[0]):
            np.testing.assert_array_equal(a, b)
        assert again.domain == e.domain and again.fallback == e.fallback


def test_json_records_the_design(exports, ctx, tmp_path):
    path, = ex.export(exports["thesis"], tmp_path / "t", format="json")
    doc = json.loads(path.read_text())
    assert doc["inputs"][0]["domain"] == list(ctx.c_inf.bounds)
    assert doc["parameters"]["alpha_left"] == exports["thesis"].controller.step.alpha_left
    assert doc["model"]["limits"] == {"p_max": 0.3, "t_min": 0.4, "x_max": 0.9, "slope": 0.0}


def test_altered_json_is_refused(exports, tmp_path):
    path, = ex.export(exports["thesis"], tmp_path / "t", format="json")
    doc = json.loads(path.read_text())
    doc["parameters"]["alpha_left"] = 0.5
    path.write_text(json.dumps(doc))
    with pytest.raises(gs.GaitsynthError, match="sha256"):
        gs.load(path)
    path.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(gs.GaitsynthError):
        gs.load(path)


def test_c_literals_read_back_exactly():
    for x in (0.1, 1.0, -0.0, 5e-324, 1e308, 2 / 3, -123456.789):
        text = ex.c_double(x)
        assert float(text) == x and ("." in text or "e" in text)
    with pytest.raises(gs.GaitsynthError):
        ex.c_double(float("nan"))


def test_bad_arguments(exports, ctx, tmp_path):
    c = exports["thesis"].controller
    with pytest.raises(gs.GaitsynthError, match="format"):
        gs.export(c, tmp_path / "x", format="yaml", model=ctx)
    with pytest.raises(gs.GaitsynthError, match="DesignContext"):
        gs.export(c, tmp_path / "x")
    with pytest.raises(gs.GaitsynthError, match="domain"):
        gs.export(c, tmp_path / "x", domain=[(0.5, 0.1)])
    with pytest.raises(gs.GaitsynthError, match="fallback"):
        gs.export(c, tmp_path / "x", domain=[(0.5, 0.6)])     # v* = 0.19 outside
    with pytest.raises(gs.GaitsynthError, match="name"):
        gs.export(c, tmp_path / "x", model=ctx, name="9lives")
    with pytest.raises(gs.GaitsynthError, match="3D IP"):
        gs.export(exports["explicit-3d"].controller, tmp_path / "x")
    with pytest.raises(gs.GaitsynthError, match="takes a Controller"):
        gs.export(ctx, tmp_path / "x")
    assert not list(tmp_path.iterdir())      # nothing written by a refused export


def test_pareto_point_and_most_robust_export(ctx, tmp_path):
    front = gs.pareto_front(ctx, gs.synthesis.ParetoSettings(population=20, generations=5, check_samples=0))
    point = front.front[0]
    path, = gs.export(point, tmp_path / "p", model=ctx, domain=[front.design_range])
    assert gs.same(gs.load(path), point.controller)


def _cli(capsys, *argv):
    from gaitsynth.studies.cli import main
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_exports_json_and_c(capsys, tmp_path):
    code, out, _ = _cli(capsys, "export", "--controller", "thesis", "--resolution", "41", "--out", str(tmp_path))
    assert code == 0 and out.split() == [str(tmp_path / "gs_thesis.json")]
    ctx = gs.design_context(resolution=41)
    assert gs.same(gs.load(tmp_path / "gs_thesis.json"), gs.thesis_controller(ctx))
    code, out, _ = _cli(capsys, "export", "--controller", "thesis", "--resolution", "41", "--format", "c",
                        "--name", "ranger_ctl", "--out", str(tmp_path / "c"))
    assert code == 0 and sorted(p.name for p in (tmp_path / "c").iterdir()) == ["ranger_ctl.c", "ranger_ctl.h"]
    assert "double gs_step_size(double v0, int *status);" in (tmp_path / "c" / "ranger_ctl.h").read_text()


@pytest.mark.parametrize("argv, message", [
    (("--controller", "pareto:x"), "--controller must be one of"),
    (("--controller", "optimal"), "--controller must be one of"),
    (("--controller", "thesis", "--model", "ip3d"), "--model must be ranger"),
    (("--controller", "explicit-3d", "--model", "ranger"), "--model must be ip3d"),
    (("--controller", "thesis", "--noise", "x"), "--noise applies only"),
    (("--controller", "thesis", "--name", "9x"), "--name must be a C identifier"),
    (("--controller", "thesis", "--format", "yaml"), "--format"),
    (("--controller", "pareto:99999", "--resolution", "41"), "pareto:K needs K in 0.."),
])
def test_cli_bad_input_is_one_line(capsys, tmp_path, argv, message):
    code, _, err = _cli(capsys, "export", *argv, "--out", str(tmp_path / "o"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp_path / "o").exists()


@needs_cc
def test_cli_check_compiles_and_compares(capsys, tmp_path):
    code, out, _ = _cli(capsys, "export", "--controller", "thesis", "--resolution", "41", "--format", "c", "--check",
                        "--out", str(tmp_path))
    assert code == 0 and "C vs Python on 10021 inputs: max |error| x 0, p 0; identical bits" in out


def test_cli_check_needs_c(capsys, tmp_path):
    code, _, err = _cli(capsys, "export", "--controller", "thesis", "--check", "--out", str(tmp_path / "o"))
    assert code == 2 and "--check applies only with --format c" in err
