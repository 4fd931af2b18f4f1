"""Entry point of ``lim-core``: parse, dispatch, and map errors to exit codes.

Exit codes (SPEC section 6): 0 ok, 2 bad usage or input, 1 any other failure. Errors are
one line on stderr, never a traceback (set ``LIM_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

from lim.core import __version__
from lim.core.cli.common import Output, common_parents
from lim.core.errors import BadInput, LimError
from lim.core.usertext import clean

# Subcommand modules, in the order of the help text. Each defines add_parser() and run().
COMMANDS = (
    "plant",
    "dynamics",
    "simulate",
    "sweep",
    "trials",
    "decide",
    "import",
    "identify",
    "merge",
    "validate",
    "export",
    "batch",
    "check",
    "backup",
)


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        # our argument types name their option; argparse prefixes it again
        message = re.sub(r"^argument (\S+): \1: ", r"\1: ", message)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="lim-core",
                     description="Headless lim: simulate, screen, sweep, identify and export "
                                 "Linear Incremental Models.")
    parser.add_argument("--version", action="version", version=f"lim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    parents = common_parents()
    for name in COMMANDS:
        module = importlib.import_module(f"lim.core.cli.cmd_{name}")
        module.add_parser(sub, parents)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    out = Output(getattr(args, "json", False))
    try:
        args.handler(args, out)
    except BadInput as exc:
        print(f"lim-core {args.command}: error: {clean(exc)}", file=sys.stderr)
        return 2
    except LimError as exc:
        print(f"lim-core {args.command}: error: {clean(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"lim-core {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: still one line, the traceback on request
        if os.environ.get("LIM_DEBUG"):
            raise
        print(f"lim-core {args.command}: internal error: {type(exc).__name__}: {clean(exc)}",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
