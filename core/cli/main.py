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

from lim.core.base.errors import BadInput, LimError
from lim.core.base.usertext import clean
from lim.core.base.version import version_line
from lim.core.cli.common import Output, apply_plant_settings, common_parents

# Subcommand modules, in the order of the help text. Each defines add_parser() and run().
COMMANDS = (
    "plant",
    "dynamics",
    "design",
    "simulate",
    "sweep",
    "trials",
    "decide",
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
)


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        # our argument types name their option; argparse prefixes it again
        message = re.sub(r"^argument (\S+): \1: ", r"\1: ", message)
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
                                 "Linear Incremental Models.")
    parser.add_argument("--version", action=_Version)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    parents = common_parents()
    for name in COMMANDS:
        module = importlib.import_module(f"lim.core.cli.cmd_{name}")
        module.add_parser(sub, parents)
    return parser


PARAM_FLAGS = {
    "channel": "--channel", "std": "--std", "stds": "--std", "period_s": "--period",
    "periods_s": "--period", "seed": "--seed", "seeds": "--seeds", "first_seed": "--first-seed",
    "duration_s": "--duration", "dt_s": "--dt", "signal": "--signal", "order": "--order",
    "horizon": "--horizon", "method": "--method", "order_rule": "--order-rule", "ts_s": "--ts",
    "holdout_every": "--holdout-every", "not_excited": "--not-excited", "workers": "--workers",
    "batch_size": "--batch-size", "scheduler": "--scheduler", "reduce_tol": "--reduce",
    "format": "--format", "heading_tolerance_deg": "--heading-tolerance", "step": "--step",
    "plant": "--plant", "config": "--config", "output": "-o", "input_map": "--input-map",
    "horizons": "--horizons", "horizons_s": "--horizons", "x0": "--x0",
    "band": "--band", "operating_point": "--operating-point", "parameters": "--set",
    "subspace_method": "--subspace-method", "drift": "--drift", "highpass_s": "--highpass",
    "mpc_duration_s": "--mpc-duration", "examples_per_channel": "--examples",
    "envelope_fraction": "--envelope", "campaign_id": "--campaign", "u0_mps": "--u0",
    "speed_tolerance": "--speed-tolerance", "u0_window_s": "--u0-window",
    "run_in_s": "--run-in", "position_noise_m": "--position-noise",
}
"""Library errors name the parameter (``period_s: ...``); the CLI shows its flag."""


_PARAM = re.compile(r"(^|: )(\w+)(?=:)")


def flag_message(text: str) -> str:
    """A library error as the CLI user reads it: a parameter name that starts the message
    or one of its ``context: ...`` parts shows as its flag (``period_s: ...`` ->
    ``--period: ...``)."""
    return _PARAM.sub(lambda m: m.group(1) + PARAM_FLAGS.get(m.group(2), m.group(2))
                      if m.group(2) in PARAM_FLAGS else m.group(0), text)


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is: the work in flight is stopped and cleaned up."""


def _on_sigterm(signum, frame):
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    apply_plant_settings(args)
    out = Output(getattr(args, "json", False))
    previous = _install_sigterm()
    try:
        args.handler(args, out)
    except BadInput as exc:
        print(f"lim-core {args.command}: error: {flag_message(clean(exc))}", file=sys.stderr)
        return 2
    except LimError as exc:
        print(f"lim-core {args.command}: error: {flag_message(clean(exc))}", file=sys.stderr)
        return 1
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
        _restore_sigterm(previous)
    return 0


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
