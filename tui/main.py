"""Entry point of ``lim-tui``: parse the options, then start the Textual app.

Only the standard library is imported before the options are parsed, so ``lim-tui --help``
answers at once; Textual and the store are imported when the app starts.
"""

from __future__ import annotations

import argparse
import getpass
import ipaddress
import os
import shlex
import socket
import sys

DEFAULT_DB = "lim.db"
LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 8000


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
    serve = parser.add_argument_group(
        "in a browser", "serve the workbench over HTTP (textual-serve) for a colleague without "
                        "a terminal; each browser tab runs its own lim-tui on this machine")
    serve.add_argument("--serve", action="store_true",
                       help="serve lim-tui on a web page instead of running it in this terminal")
    serve.add_argument("--host", default=LOOPBACK, metavar="ADDRESS",
                       help=f"address to listen on (default: {LOOPBACK}, this machine only); "
                            "there is no authentication: anyone who reaches the port works "
                            "on the database under the served reviewer's name")
    serve.add_argument("--port", type=int, default=DEFAULT_PORT, metavar="N",
                       help=f"TCP port to listen on (default: {DEFAULT_PORT})")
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
    if args.serve:
        return serve(args, db, reviewer)
    from lim.tui.app import LimApp  # lazy: Textual and the store, once the options parse

    app = LimApp(db_path=db, reviewer=reviewer)
    app.run()
    return app.return_code or 0


def served_command(db: str, reviewer: str) -> str:
    """The shell command textual-serve starts for each browser tab: this lim-tui, on the
    same database (made absolute: the server may be started from anywhere) and reviewer."""
    return shlex.join([sys.executable, "-m", "lim.tui.main",
                       "--db", os.path.abspath(os.path.expanduser(db)),
                       "--reviewer", reviewer])


def is_loopback(host: str) -> bool:
    """Whether ``host`` is reachable from this machine only (``localhost``, 127.0.0.0/8,
    ``::1``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name other than localhost: it may resolve to anything
        return False


def public_url(host: str, port: int) -> str:
    """The address the page's browser connects back to: the host's name where the server
    listens on every interface (``0.0.0.0``, ``::``), which no browser can connect to."""
    if host in ("0.0.0.0", "::"):
        host = socket.getfqdn()
    return f"http://{host}:{port}" if ":" not in host else f"http://[{host}]:{port}"


def serve(args: argparse.Namespace, db: str, reviewer: str) -> int:
    """``lim-tui --serve``: the workbench on a web page until Ctrl-C."""
    if not 0 < args.port < 65536:
        build_parser().error(f"--port: {args.port}: give a TCP port from 1 to 65535")
    if not is_loopback(args.host):
        print(f"lim-tui: warning: serving on {args.host}, beyond this machine, with no "
              "authentication: anyone who reaches the port reviews as "
              f"{reviewer!r}; prefer an SSH tunnel, or a reverse proxy with authentication",
              file=sys.stderr)
    # lazy: aiohttp and textual-serve, only when serving
    from textual_serve.server import Server

    Server(served_command(db, reviewer), host=args.host, port=args.port,
           title=f"lim-tui {os.path.basename(db)}",
           public_url=public_url(args.host, args.port)).serve()
    return 0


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
