"""``lim-core trials``: the stored trials with their screening and decision."""

from __future__ import annotations

from lim.core.cli.common import db_path, shown, whole_number


def add_parser(sub, parents) -> None:
    p = sub.add_parser("trials", parents=[parents["json"], parents["db"]],
                       help="list trials with their status",
                       description="List stored trials: design, automatic verdict, decision.")
    p.add_argument("--channel", help="only this channel (an input's name, or both)")
    p.add_argument("--passed", choices=("yes", "no"), help="filter by the automatic verdict")
    p.add_argument("--decision", choices=("approve", "reject", "pending"))
    p.add_argument("--limit", type=whole_number("--limit", 0), help="at most this many rows")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.data import Store

    passed = None if args.passed is None else args.passed == "yes"
    with Store.open(db_path(args), create=False) as store:
        rows = store.list_trials(channel=args.channel, passed=passed, decision=args.decision,
                                 limit=args.limit)
    keys = ("id", "channel", "std", "period_s", "seed", "source", "status", "passed",
            "failed", "decision", "reviewer")
    doc = {"trials": [{k: r.get(k) for k in keys} for r in rows]}
    out.emit(doc, lambda d: _render(out.console, d))
    return doc


def _render(console, doc: dict) -> None:
    from rich.table import Table

    table = Table(title=f"{len(doc['trials'])} trials")
    for col in ("id", "channel", "std", "period [s]", "seed", "verdict", "failed criteria",
                "decision", "reviewer"):
        table.add_column(col)
    for t in doc["trials"]:
        verdict = "[green]pass[/]" if t["passed"] else "[red]fail[/]"
        table.add_row(str(t["id"]), shown(t["channel"]), _num(t["std"]), _num(t["period_s"]),
                      _num(t["seed"]), verdict, shown(", ".join(t["failed"])),
                      t["decision"] or "pending", shown(t["reviewer"] or ""))
    console.print(table)


def _num(v) -> str:
    return "" if v is None else f"{v:g}"
