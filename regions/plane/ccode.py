"""CasADi's generated C code, reshaped so that an optimising compiler builds it in linear time.

CasADi writes each expanded (SX) function as one straight-line body: thousands of local
variables ``a0 ... aN`` and one assignment per operation (a four-step Hessian of the 3D IP's NLP
runs to a million lines).  gcc's register allocation grows faster than linearly with such a
body: at ``-O1`` the two-step library took 7.4 min to build against 17 s at ``-O0``.
:func:`split_functions` cuts every long body into pieces of at most ``statements`` assignments,
each its own function (never inlined) over one array of the former locals, so the compiler sees
many small functions: the same two-step library builds in about a minute at ``-O1`` and its
Hessian of the Lagrangian runs ~2x, its constraint Jacobian ~3x faster than at ``-O0``.

The arithmetic is untouched: the same operations on the same operands in the same order, with
intermediate values stored as IEEE doubles, and no contraction into fused multiply-adds
(:data:`OPTIMISED_FLAGS` says ``-ffp-contract=off``), so the values are the same to the bit
(tested against the unsplit ``-O0`` build).  A function that does not have the expected shape
(a header, declarations of ``casadi_real`` locals, assignments, ``return 0;``) is left as it
was.
"""

from __future__ import annotations

import re

from ...errors import check_int

__all__ = ["OPTIMISED_FLAGS", "PIECE_STATEMENTS", "split_functions"]

OPTIMISED_FLAGS = ("-O1", "-ffp-contract=off")
"""Compiler flags of a split library: gcc's first optimisation level, and no fused
multiply-add contraction (which would round differently from the unoptimised build on a target
that has FMA)."""
PIECE_STATEMENTS = 1000
"""Assignments per piece of a split body (the two-step library: 1000 builds in ~57 s; 400 and
3000 took longer and ran no faster)."""

_HEAD = re.compile(r"^static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, "
                   r"casadi_int\* iw, casadi_real\* w, int mem\) \{$")
_DECLARATION = re.compile(r"^\s*casadi_real (a\d+(?:, a\d+)*);\s*$")
_LOCAL = re.compile(r"\ba(\d+)\b")
_STATEMENT = re.compile(r"^\s*(?:a\d+=[^;{}]*;|if \(res\[\d+\]!=0\) res\[\d+\]\[\d+\]=[^;{}]*;)\s*$")


def split_functions(source: str, statements: int = PIECE_STATEMENTS) -> str:
    """``source`` (C from ``casadi.Function.generate_dependencies``) with every expanded
    function of more than ``statements`` assignments split into pieces.

    Parameters
    ----------
    source : str
        The generated C code.
    statements : int
        The most assignments per piece (>= 1).

    Returns
    -------
    str
        The same code with each long body replaced by calls to its pieces, in order, over one
        array ``a`` of the former locals (``a17`` becomes ``a[k]``, k its place in the
        declarations); everything else as it was.
    """
    statements = check_int("statements", statements, 1)
    lines = source.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        head = _HEAD.match(lines[i])
        split = _split_one(lines, i, head.group(1), statements) if head else None
        if split is None:
            out.append(lines[i])
            i += 1
            continue
        text, i = split
        out.extend(text)
    return "\n".join(out)


def _split_one(lines: list[str], start: int, name: str, statements: int) -> tuple[list[str], int] | None:
    """The pieces and the new body of the function whose header is ``lines[start]``, and the
    index after its closing brace; None where its body is short or not of the expected shape."""
    j = start + 1
    names: list[str] = []
    while j < len(lines) and (m := _DECLARATION.match(lines[j])):
        names += m.group(1).split(", ")
        j += 1
    body_start = j
    while j < len(lines) and lines[j].strip() != "return 0;":
        if not _STATEMENT.match(lines[j]):
            return None
        j += 1
    if j + 1 >= len(lines) or lines[j + 1] != "}" or not names:
        return None
    body = lines[body_start:j]
    if len(body) <= statements:
        return None
    index = {n: k for k, n in enumerate(names)}
    if len(index) != len(names):
        return None

    def place(m: re.Match[str]) -> str:
        k = index.get("a" + m.group(1))
        if k is None:
            raise KeyError(m.group(0))
        return f"a[{k}]"

    pieces = [body[k:k + statements] for k in range(0, len(body), statements)]
    text: list[str] = []
    try:
        for p, piece in enumerate(pieces):
            text.append(f"static __attribute__((noinline)) void {name}_piece{p}(casadi_real* restrict a, "
                        "const casadi_real** arg, casadi_real** res) {")
            text.extend(_LOCAL.sub(place, s) for s in piece)
            text.append("}")
    except KeyError:   # a name that is not one of the declared locals: leave the function alone
        return None
    text.append(lines[start])
    text.append(f"  casadi_real a[{len(names)}];")
    text.extend(f"  {name}_piece{p}(a, arg, res);" for p in range(len(pieces)))
    text += ["  return 0;", "}"]
    return text, j + 2
