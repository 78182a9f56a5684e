"""The shared argument checks (gaitsynth.errors) and the entry points that use them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import gaitsynth as gs
from gaitsynth.errors import GaitsynthError, check_flags, check_int


@given(st.integers(-10**6, 10**6), st.integers(-100, 100), st.one_of(st.none(), st.integers(-100, 100)))
def test_check_int_is_the_range_test_on_whole_numbers(value, low, high):
    inside = value >= low and (high is None or value <= high)
    for given_as in (value, np.int64(value), float(value)):
        if inside:
            out = check_int("k", given_as, low, high)
            assert out == value and type(out) is int
        else:
            with pytest.raises(GaitsynthError, match="^k must be an integer "):
                check_int("k", given_as, low, high)


@pytest.mark.parametrize("bad", [2.5, math.nan, math.inf, -math.inf, True, np.bool_(True), "3", None, [3], 3 + 0j])
def test_check_int_refuses_what_is_not_a_whole_number(bad):
    with pytest.raises(GaitsynthError, match=r"^n_max must be an integer in 1\.\.9 \(why\), got "):
        check_int("n_max", bad, 1, 9, note=" (why)")


def test_check_flags_names_the_flag():
    check_flags(a=True, b=np.bool_(False))
    with pytest.raises(GaitsynthError, match="b must be True or False, got 1"):
        check_flags(a=True, b=1)


@pytest.mark.parametrize("call, name", [
    (lambda v: gs.mpc.MPC(gs.IP3D(), v, gs.mpc.Goal("upright", 0.3, 0.0)), "horizon"),
    (lambda v: gs.plane_regions(gs.IP3D(), 0.3, n_max=v, gammas=[0.1], speeds=[0.5]), "n_max"),
    (lambda v: gs.plane_regions(gs.IP3D(), 0.3, n_max=v, method="boundary"), "n_max"),
    (lambda v: gs.walker.passive_basin(0.0, resolution=v), "resolution"),
    (lambda v: gs.capture.capture_regions_3d(n_max=v), "n_max"),
    (lambda v: gs.mpc.MPCSettings(max_iter=v if v is not None else True), "max_iter"),
    (lambda v: gs.mpc.MPCSettings(substeps=v), "substeps"),
])
@pytest.mark.parametrize("bad", [None, math.nan, "2", 0.5])
def test_entry_points_name_a_bad_count(call, name, bad):
    """Where ``int(n) != n`` was the test, None gave a TypeError and NaN a ValueError that named
    nothing; every count now goes through check_int."""
    with pytest.raises(GaitsynthError, match=f"^{name} must be an integer"):
        call(bad)


# --- the error hierarchy (issue 42) -----------------------------------------------------------

def test_the_error_hierarchy():
    import pickle

    import gaitsynth as gs
    assert issubclass(gs.ParameterError, gs.GaitsynthError) and issubclass(gs.ParameterError, ValueError)
    assert not issubclass(gs.GaitsynthError, ValueError)
    assert issubclass(gs.ConvergenceError, gs.GaitsynthError) and not issubclass(gs.ConvergenceError, ValueError)
    assert issubclass(gs.SolverError, RuntimeError) and issubclass(gs.CompilerNotFound, RuntimeError)
    assert issubclass(gs.CorruptFile, gs.GaitsynthError)
    err = pickle.loads(pickle.dumps(gs.ParameterError("t_min must be >= 0, got -1", parameter="t_min", allowed=">= 0")))
    assert (type(err), err.parameter, err.allowed, str(err)) == (gs.ParameterError, "t_min", ">= 0", "t_min must be >= 0, got -1")


def test_a_bad_limit_is_a_value_error_naming_its_parameter():
    import gaitsynth as gs
    with pytest.raises(ValueError) as info:
        gs.IP2D(t_min=-1.0)
    assert isinstance(info.value, gs.ParameterError)
    assert info.value.parameter == "t_min" and info.value.allowed.startswith(">= 0")


def test_every_parameter_error_raised_in_the_library_names_its_parameter():
    import ast
    from pathlib import Path
    root = Path(__file__).resolve().parents[2]
    unnamed = []
    for folder in ("models", "regions", "synthesis", "studies", "gaitsynth"):
        for path in (root / folder).rglob("*.py"):
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "ParameterError"
                        and "parameter" not in {k.arg for k in node.keywords} and path.name != "errors.py"):
                    unnamed.append(f"{path.relative_to(root)}:{node.lineno}")
    assert unnamed == []


def test_a_failed_continuation_is_a_convergence_error(monkeypatch):
    from gaitsynth.models import walker_gaits

    import gaitsynth as gs
    monkeypatch.setattr(walker_gaits, "MAX_SOLVES", 2)
    with pytest.raises(gs.ConvergenceError, match="Newton solves"):
        gs.walker.passive_gaits(0.15)


def test_a_failed_convex_solve_is_a_solver_error():
    import cvxpy as cp
    from gaitsynth.synthesis.design import solve_convex

    import gaitsynth as gs
    x = cp.Variable()
    with pytest.raises(gs.SolverError, match="the test fit: Clarabel ended with status 'infeasible'"):
        solve_convex(cp.Problem(cp.Minimize(x), [x >= 1, x <= 0]), "the test fit")
    solve_convex(cp.Problem(cp.Minimize(cp.square(x - 2))), "a fit")
    assert abs(float(x.value) - 2) < 1e-6
