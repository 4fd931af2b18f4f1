"""``lim-core check``: SQLite's integrity check and lim's own, without changing the file."""

from __future__ import annotations

from lim.core.cli.common import db_path, shown


def add_parser(sub, parents) -> None:
    p = sub.add_parser("check", parents=[parents["json"], parents["db"]],
                       help="check the database: SQLite's integrity check and lim's",
                       description="PRAGMA quick_check (integrity_check with --full), the "
                                   "schema version, row counts, trials without signals or "
                                   "screening, cached decisions that disagree with their "
                                   "history, and with --full every stored record decoded. "
                                   "Exit 1 with the findings when something is damaged.")
    p.add_argument("--full", action="store_true",
                   help="integrity_check and decode every signal and model (slower)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.base.errors import LimError
    from lim.data.check import check_database

    report = check_database(db_path(args), full=args.full)
    doc = report.to_dict()
    out.emit(doc, lambda d: _render(out.console, d))
    if not report.ok:
        raise LimError(f"{report.path}: damaged: " + "; ".join(report.findings()))
    return doc


def _render(console, doc: dict) -> None:
    state = "[green]ok[/]" if doc["ok"] else "[red]damaged[/]"
    how = "integrity_check, every record decoded" if doc["full"] else "quick_check"
    console.print(f"{shown(doc['path'])}: {state} ({how}); schema version "
                  f"{doc['schema_version']}")
    if doc["counts"]:
        console.print(", ".join(f"{k} {v}" for k, v in doc["counts"].items()))
    for line in doc["findings"]:
        console.print(f"  [red]✘[/] {shown(line)}")
