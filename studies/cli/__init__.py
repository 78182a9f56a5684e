"""The ``gaitsynth`` command: one module per subcommand, each parsing its flags, calling the
public API (``import gaitsynth as gs``) and printing.

Every subcommand turns bad input into exit status 2 and one line on stderr naming the parameter and
its allowed range (a :class:`gaitsynth.GaitsynthError` from the library is passed through the same
way); Ctrl-C ends with status 130.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib import metadata

from ..progress import set_quiet
from . import biped, cache, export, mpc, pareto, passive, regions, reproduce, robust_kernel, robustness, step, synthesize
from .common import Parser, UsageError

__all__ = ["main", "build_parser"]

COMMANDS = (step, regions, synthesize, robustness, robust_kernel, pareto, passive, mpc, export, biped, reproduce, cache)


def build_parser() -> Parser:
    parser = Parser(prog="gaitsynth", description="Controllability-based synthesis of robust "
                    "walking controllers (after Zaytsev's thesis).")
    try:
        version = metadata.version("gaitsynth")
    except metadata.PackageNotFoundError:
        version = "unknown"
    parser.add_argument("--version", action="version", version=f"gaitsynth {version}")
    parser.add_argument("--quiet", action="store_true", help="no progress output (results and errors only)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for command in COMMANDS:
        command.add(sub)
    for p in sub.choices.values():   # also after the command: gaitsynth regions ... --quiet
        p.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS,
                       help="no progress output (results and errors only)")
    return parser


LIMIT_FLAGS = {name: "--" + name.replace("_", "-") for name in ("p_max", "t_min", "x_max", "l_max", "z_max", "state_max",
                                                                   "step_max")}
"""The library's parameter names of the model limits and their command-line flags."""


def flag_names(message: str) -> str:
    """A library message with its parameter names spelled as the command's flags (``t_min`` -> ``--t-min``)."""
    import re
    return re.sub(r"(?<![-\w])(" + "|".join(LIMIT_FLAGS) + r")\b", lambda m: LIMIT_FLAGS[m.group(1)], message)


def plain_numbers(message: str) -> str:
    """A message with numpy scalars' reprs as plain numbers (``np.float64(5.0)`` -> ``5.0``)."""
    import re
    return re.sub(r"\bnp\.(?:float|int|uint)\d*\(([-+0-9.eEinfa]+)\)", r"\1", message)


def main(argv: Sequence[str] | None = None) -> int:
    from ...errors import GaitsynthError
    from ...regions.nlp import install_interrupt_hooks
    install_interrupt_hooks()   # Ctrl-C as KeyboardInterrupt, also one raised inside a weakref callback
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        set_quiet(args.quiet)
        try:
            return int(args.handler(args) or 0)
        finally:
            set_quiet(False)
    except BrokenPipeError:   # the reader went away (e.g. `--json - | head`): end quietly, as a killed pipe writer
        import contextlib
        import os
        with contextlib.suppress(OSError, ValueError, AttributeError):   # no error at exit from the final flush
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (UsageError, GaitsynthError, OSError) as exc:
        text = plain_numbers(str(exc) if getattr(exc, "literal", False) else flag_names(str(exc)))
        lines = text.splitlines() or [type(exc).__name__]
        print(f"{getattr(exc, 'prog', 'gaitsynth')}: error: {lines[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gaitsynth: interrupted", file=sys.stderr)
        return 130
