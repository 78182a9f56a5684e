"""The generated C code split into pieces (regions.plane.ccode): the same values to the bit."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from gaitsynth.regions.plane import ccode
from gaitsynth.regions.plane.multistep import find_compiler

from gaitsynth.errors import ParameterError


def _expression(n: int = 40) -> ca.Function:
    """An expanded function with a long straight-line body (sines, products, divisions)."""
    x = ca.SX.sym("x", 3)
    y = x
    for k in range(n):
        y = ca.vertcat(ca.sin(y[0] * y[1]) + y[2] / (1.5 + y[0] ** 2), y[0] * 0.3 - ca.cos(y[2]) * y[1],
                       y[1] + 0.01 * k * ca.sqrt(1 + y[2] ** 2))
    return ca.Function("chain", [x], [y, ca.jacobian(y, x)])


def _build(tmp_path, source: str, flags: tuple[str, ...], name: str) -> str:
    import subprocess
    c = tmp_path / f"{name}.c"
    c.write_text(source)
    so = tmp_path / f"{name}.so"
    subprocess.run([find_compiler(), "-shared", "-fPIC", *flags, str(c), "-o", str(so)], check=True,
                   capture_output=True)
    return str(so)


def _generated(tmp_path, f: ca.Function) -> str:
    import os
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        f.generate("gen.c")
    finally:
        os.chdir(cwd)
    return (tmp_path / "gen.c").read_text()


def test_a_long_body_is_split_into_pieces_over_one_array(tmp_path):
    source = _generated(tmp_path, _expression())
    split = ccode.split_functions(source, statements=50)
    assert split != source
    assert "casadi_f0_piece0(a, arg, res);" in split and "casadi_f0_piece1(a, arg, res);" in split
    assert ccode.split_functions(source, statements=10 ** 9) == source   # short bodies stay as they were


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_the_split_optimised_build_gives_the_same_values_to_the_bit(tmp_path):
    f = _expression()
    source = _generated(tmp_path, f)
    plain = ca.external("chain", _build(tmp_path, source, ("-O0",), "plain"))
    split = ca.external("chain", _build(tmp_path, ccode.split_functions(source, statements=37),
                                       ccode.OPTIMISED_FLAGS, "split"))
    rng = np.random.default_rng(3)
    for x in rng.uniform(-2, 2, (50, 3)):
        a, b = plain(x), split(x)
        for u, v in zip(a, b):
            assert np.array_equal(np.asarray(u).view(np.int64), np.asarray(v).view(np.int64))


def test_a_function_of_another_shape_is_left_alone():
    odd = ("static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, "
           "int mem) {\n  casadi_real a0, a1;\n  for (a0=0; a0<3; ++a0) a1=a0;\n  a1=a0;\n  return 0;\n}")
    assert ccode.split_functions(odd, statements=1) == odd


def test_the_piece_size_is_checked():
    for bad in (0, -3, 1.5, float("nan"), True):
        with pytest.raises(ParameterError, match="statements"):
            ccode.split_functions("", statements=bad)
