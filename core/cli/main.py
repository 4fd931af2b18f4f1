"""Entry point of ``lim-core``: parse, dispatch, and map errors to exit codes.

Exit codes (SPEC section 6): :data:`EXIT_CODES`, printed by every command's ``--help`` and
written the same in the README and docs/cli.md (a test keeps the three alike). Errors are one
line on stderr, never a traceback (set ``LIM_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from lim.core.base.errors import BadInput, LimError
from lim.core.base.usertext import clean
from lim.core.base.version import version_line
from lim.core.cli import flags
from lim.core.cli.common import Output, ReportNotWritten, apply_plant_settings, common_parents
from lim.core.plant import plant_failure

# Subcommand modules, in the order of the help text. Each defines add_parser() and run().
COMMANDS = (
    "plant",
    "dynamics",
    "design",
    "simulate",
    "sweep",
    "trials",
    "decide",
    "agreement",
    "rescreen",
    "import",
    "plan",
    "identify",
    "merge",
    "validate",
    "export",
    "batch",
    "mpc",
    "selection",
    "report",
    "check",
    "backup",
    "completion",
)


#: Every exit status of ``lim-core``, what it means. A database is input like any file:
#: one lim cannot use as a whole (``--db`` missing or empty for a command that works on it,
#: not SQLite, another program's, damaged, from a newer lim) is refused with 2 before any work;
#: a damaged record met during the work (the rest of the database is usable) is a failure, 1.
EXIT_CODES: dict[int, str] = {
    0: "ok",
    1: "the work failed: a damaged record (lim-core check --full lists them), a locked "
       "database, a model with a growing mode where a stable one is required, a diverged "
       "closed loop, a Dask scheduler without a live worker; check: damage found",
    2: "bad usage or input, refused with one line on stderr and nothing stored: an option, an "
       "input file, or a database lim cannot use (missing or empty for a command that works "
       "on stored trials or models, not lim's, damaged as a whole, from a newer lim)",
    74: "the work is done but its report could not be written to stdout (a full disk, an "
        "I/O error, stdout closed): one line on stderr says what was stored, kept as it is "
        "(EX_IOERR of sysexits.h)",
    130: "interrupted (Ctrl-C)",
    141: "stdout's reader stopped early (| head): quiet, as a tool killed by SIGPIPE",
    143: "terminated (SIGTERM)",
}


def exit_codes_help() -> str:
    """The exit codes as the epilog of every ``--help``."""
    return "exit codes: " + "; ".join(f"{code} {text}" for code, text in EXIT_CODES.items())


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit code 2, naming the option
    from the error's attributes (the argument types give the message alone)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, exit_on_error=False, **kwargs)

    def parse_known_args(self, args=None, namespace=None):
        try:
            return super().parse_known_args(args, namespace)
        except argparse.ArgumentError as exc:
            name = exc.argument_name
            self.error(f"{name}: {exc.message}" if name else exc.message)

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


class _Version(argparse.Action):
    """``--version``: the version and the git commit, asked of git only when given."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="show the version and the git commit of lim, then exit")

    def __call__(self, parser, namespace, values, option_string=None):
        sys.stdout.write(version_line() + "\n")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="lim-core",
                     description="Headless lim: simulate, screen, sweep, identify and export "
                                 "Linear Incremental Models.",
                     epilog=exit_codes_help())
    parser.add_argument("--version", action=_Version)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser,
                                help="one of these (lim-core COMMAND --help for its options)")
    sub.required = True
    parents = common_parents()
    for name in COMMANDS:
        module = importlib.import_module(f"lim.core.cli.cmd_{name}")
        module.add_parser(sub, parents)
        sub.choices[name].epilog = exit_codes_help()
    sub.choices["completion"].set_defaults(root_parser=parser)  # it writes the whole tree
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is: the work in flight is stopped and cleaned up."""


def _on_sigterm(signum, frame):
    raise Terminated()


#: The exit status when stdout's reader closed it early: a shell's for SIGPIPE (128 + 13).
EXIT_PIPE_CLOSED = 141

#: The exit status when the work is done but stdout could not take its report: EX_IOERR of
#: sysexits.h, so that a script tells it from a failure (1) or a refusal (2), which store
#: nothing, and knows not to run the command again.
EXIT_NOT_WRITTEN = 74


def _not_written_line(command: str, exc: ReportNotWritten) -> str:
    if exc.stored is None:
        return f"lim-core {command}: error: its report could not be written: {exc.reason}"
    return (f"lim-core {command}: stored {clean(exc.stored)}, but its report could not be "
            f"written: {exc.reason}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit:  # --help, --version, a usage error: flushed while a closed pipe is ours
        try:
            if not _flush_stdout():
                return EXIT_PIPE_CLOSED
        except ReportNotWritten as exc:  # the help to a full disk
            _discard_stdout()
            print(f"lim-core: error: the help could not be written: {exc.reason}",
                  file=sys.stderr)
            return EXIT_NOT_WRITTEN
        raise
    except BrokenPipeError:  # --version's line met the closed pipe as it was written
        _discard_stdout()
        return EXIT_PIPE_CLOSED
    apply_plant_settings(args)
    out = Output(getattr(args, "json", False))
    previous = _install_sigterm()
    try:
        _run(args, out)
        out.flush()
    except BrokenPipeError:
        _discard_stdout()
        return EXIT_PIPE_CLOSED
    except ReportNotWritten as exc:
        _discard_stdout()  # else the flush at exit fails again, with a traceback
        print(_not_written_line(args.command, exc), file=sys.stderr)
        return EXIT_NOT_WRITTEN
    except LimError as exc:  # BadInput: exit 2
        print(f"lim-core {args.command}: error: {clean(flags.message(args.command, exc))}",
              file=sys.stderr)
        return 2 if isinstance(exc, BadInput) else 1
    except Terminated:
        print(f"lim-core {args.command}: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"lim-core {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: still one line, the traceback on request
        if os.environ.get("LIM_DEBUG"):
            raise
        print(f"lim-core {args.command}: internal error: {type(exc).__name__}: {clean(exc)}",
              file=sys.stderr)
        return 1
    finally:
        if out.not_written is not None:  # its unwritten bytes: not again at exit
            _discard_stdout()
        _restore_sigterm(previous)
    return 0


def _run(args, out) -> None:
    """The command; what a user plant's own code raised or exited with is bad input naming
    the plant (exit 2), not lim's internal error or the plant's exit status."""
    try:
        args.handler(args, out)
    except (Exception, SystemExit) as exc:
        failure = plant_failure(exc, getattr(args, "plant", None))
        if failure is None:
            raise
        raise failure from None


def _flush_stdout() -> bool:
    """Flush stdout here rather than at exit, where a closed pipe would print a traceback;
    False (and stdout discarded) when its reader went away."""
    try:
        if sys.stdout is not None:
            sys.stdout.flush()
    except BrokenPipeError:
        _discard_stdout()
        return False
    except OSError as exc:
        raise ReportNotWritten(None, exc.strerror or str(exc)) from exc
    return True


def _discard_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's flush at exit finds no closed pipe
    and prints nothing (the reader went away on purpose: ``| head``)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no descriptor (a test's capture)
        pass


def _install_sigterm():
    """SIGTERM raises :class:`Terminated` in the main thread (elsewhere: left alone)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _on_sigterm)


def _restore_sigterm(previous) -> None:
    import signal

    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
