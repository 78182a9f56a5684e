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

import gaitsynth as gs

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


def flag_of(parser: argparse.ArgumentParser, argv_command: str | None, parameter: str | None) -> str | None:
    """The option of ``argv_command``'s parser whose destination is the library's ``parameter``
    (``t_min`` -> ``--t-min``; ``settings.n_max`` -> ``--n-max``), or None where it has none."""
    if parameter is None:
        return None
    dest = parameter.rsplit(".", 1)[-1].lstrip("-").replace("-", "_")
    parsers = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and argv_command in action.choices:
            parsers.insert(0, action.choices[argv_command])
    for p in parsers:
        for action in p._actions:
            if action.dest == dest and action.option_strings:
                return max(action.option_strings, key=len)
    return None


def flag_message(parser: argparse.ArgumentParser, command: str | None, exc: BaseException) -> str:
    """The message of ``exc`` as the command reports it: a :class:`~gaitsynth.ParameterError`
    that names its parameter at the start says the flag instead (``t_min must be ...`` ->
    ``--t-min must be ...``); any other message is passed through."""
    text = str(exc)
    parameter = getattr(exc, "parameter", None)
    flag = flag_of(parser, command, parameter) if not getattr(exc, "literal", False) else None
    if flag is not None and parameter is not None:
        for spelled in (parameter, parameter.rsplit(".", 1)[-1]):
            if text.startswith(spelled) and not text.startswith(flag):
                text = flag + text[len(spelled):]
                break
    return text


def plain_numbers(message: str) -> str:
    """A message with numpy scalars' reprs as plain numbers (``np.float64(5.0)`` -> ``5.0``)."""
    import re
    return re.sub(r"\bnp\.(?:float|int|uint)\d*\(([-+0-9.eEinfa]+)\)", r"\1", message)


def main(argv: Sequence[str] | None = None) -> int:
    from ...errors import GaitsynthError
    gs.regions.install_interrupt_hooks()   # Ctrl-C as KeyboardInterrupt, also one raised inside a weakref callback
    parser = build_parser()
    command: str | None = None
    try:
        args = parser.parse_args(argv)
        command = args.command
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
        text = plain_numbers(flag_message(parser, command, exc))
        lines = text.splitlines() or [type(exc).__name__]
        print(f"{getattr(exc, 'prog', 'gaitsynth')}: error: {lines[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gaitsynth: interrupted", file=sys.stderr)
        return 130
