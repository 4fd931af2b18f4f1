"""Entry point of ``lim-tui``: parse the options, then start the Textual app.

Only the standard library is imported before the options are parsed, so ``lim-tui --help``
answers at once; Textual and the store are imported when the app starts.
"""

from __future__ import annotations

import argparse
import getpass
import os
import sys

DEFAULT_DB = "lim.db"


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line and exit code 2, as ``lim-core`` reports them."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="lim-tui",
        description="The analyst's terminal UI of lim: per channel, dynamics -> input design "
                    "and sweep -> review of every trial -> identification, merge, validation "
                    "and export.")
    parser.add_argument("--db", metavar="PATH",
                        help=f"SQLite database (default: $LIM_DB or ./{DEFAULT_DB}); a missing "
                             "file is offered to be created with the default campaign")
    parser.add_argument("--reviewer", metavar="NAME",
                        help="name recorded with every decision (default: your login name)")
    return parser


def login_name() -> str:
    """The login name, or ``"analyst"`` where the platform has none."""
    try:
        return getpass.getuser()
    except Exception:  # no login name (e.g. a container without a passwd entry)
        return "analyst"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.db is not None and not args.db.strip():
        parser.error("--db: empty path, give a database file")
    db = args.db or os.environ.get("LIM_DB") or DEFAULT_DB
    reviewer = (args.reviewer or "").strip() or login_name()
    folder = os.path.dirname(os.path.abspath(os.path.expanduser(db))) or "."
    if not os.path.isdir(folder):  # nothing could be created there: refuse before asking
        parser.error(f"--db: {db}: the folder {folder} does not exist")
    from lim.tui.app import LimApp  # lazy: Textual and the store, once the options parse

    app = LimApp(db_path=db, reviewer=reviewer)
    app.run()
    return app.return_code or 0


def run() -> None:
    """The console entry point: :func:`main`, then out at once.

    Once the app has returned, the store is closed and the terminal restored; tearing the
    interpreter down (compiled simulator, arrays) took 1.5-3.5 s more on a loaded 2-core
    machine, with a blank terminal, so the process ends without it.
    """
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    run()
