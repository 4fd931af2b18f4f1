"""``lim-core trials``: the stored trials with their screening and decision.

``trials`` lists (``--channel``, ``--passed``, ``--decision``, ``--search``, ``--filter``,
``--changed``), with the lims (version and commit) that stored them; ``trials ID --history``
prints one trial's decision history, its verdicts per screening and the lim that stored it.
"""

from __future__ import annotations

from lim.core.cli.common import db_path, record_id, shown, whole_number


def add_parser(sub, parents) -> None:
    p = sub.add_parser("trials", parents=[parents["json"], parents["db"]],
                       help="list trials with their status",
                       description="List stored trials: design, automatic verdict (of the "
                                   "current screening), decision and its comment. With ID "
                                   "--history: that trial's decision history.")
    p.add_argument("trial_id", metavar="ID", nargs="?", type=record_id,
                   help="only this trial (with --history: its history)")
    p.add_argument("--history", action="store_true",
                   help="with ID: who decided what, when, with which comment and group, and "
                        "the trial's verdict in each screening")
    p.add_argument("--channel", help="only this channel (an input's name, or both)")
    p.add_argument("--passed", choices=("yes", "no"), help="filter by the automatic verdict")
    p.add_argument("--decision", choices=("approve", "reject", "pending"),
                   help="only trials with this decision (pending: none yet)")
    p.add_argument("--search", metavar="TEXT",
                   help="trials whose comments or failed criterion names contain TEXT")
    p.add_argument("--filter", metavar="EXPR", dest="filter_expr",
                   help="e.g. 'channel=n,passed=no,decision=pending' (keys: channel, passed, "
                        "decision, campaign, source, ids, search, changed, review)")
    p.add_argument("--changed", action="store_true",
                   help="only trials whose verdict changed in the latest screening")
    p.add_argument("--limit", type=whole_number(0), help="at most this many rows")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.base.errors import BadInput
    from lim.data import Store

    if args.history:
        if args.trial_id is None:
            raise BadInput("give the trial: lim-core trials ID --history", param="history")
        with Store.open(db_path(args), create=False) as store:
            return _history(store, args.trial_id, out)
    where = _filter(args)
    with Store.open(db_path(args), create=False) as store:
        rows = store.trials.list(where=where, limit=args.limit)
        comments = store.decisions.standing_comments(r["id"] for r in rows)
        screening = store.screenings.current()
        if args.trial_id is not None and not rows:
            store.trials.get(args.trial_id)  # UnknownId, exit 2
    keys = ("id", "channel", "std", "period_s", "seed", "source", "status", "passed",
            "failed", "decision", "reviewer", "screening_id", "changed", "software_version",
            "software_commit")
    doc = {"screening": _screening(screening),
           "trials": [{**{k: r.get(k) for k in keys}, "comment": comments.get(r["id"])}
                      for r in rows]}
    out.emit(doc, lambda d: _render(out.console, d, comments=args.search is not None))
    return doc


def _filter(args):
    from lim.core.base.errors import BadInput
    from lim.data.trial_filter import TrialFilter

    f = TrialFilter.parse(args.filter_expr) if args.filter_expr is not None else TrialFilter()
    if args.search is not None:
        if not args.search.strip():
            raise BadInput("must not be empty", param="search", value=args.search)
        f = f.replace(search=args.search)
    if args.changed:
        f = f.replace(changed=True)
    if args.trial_id is not None:
        f = f.replace(ids=((args.trial_id, args.trial_id),))
    passed = None if args.passed is None else args.passed == "yes"
    return f.merged(channel=args.channel, passed=passed, decision=args.decision)


def _screening(s: dict | None) -> dict | None:
    if s is None:
        return None
    return {k: s[k] for k in ("id", "at", "description", "source", "trials", "changed")}


def _render(console, doc: dict, comments: bool = False) -> None:
    """The table; the standing comment as a last column with ``--search`` (what it found;
    at 80 columns a comment column would squeeze the reviewer's name)."""
    from rich.table import Table

    s = doc["screening"]
    version = (f"screening {s['id']} of {s['at']}" if s else "the screening stored with "
               "each trial")
    table = Table(title=f"{len(doc['trials'])} trials · verdicts of {version}")
    for col in ("id", "channel", "std", "period [s]", "seed", "verdict", "failed criteria",
                "decision", "reviewer", *(("comment",) if comments else ())):
        table.add_column(col)
    for t in doc["trials"]:
        verdict = "[green]pass[/]" if t["passed"] else "[red]fail[/]"
        if t["changed"] and s and t["screening_id"] == s["id"]:
            verdict += " (changed)"
        cells = [str(t["id"]), shown(t["channel"]), _num(t["std"]), _num(t["period_s"]),
                 _num(t["seed"]), verdict, shown(", ".join(t["failed"])),
                 t["decision"] or "pending", shown(t["reviewer"] or "")]
        table.add_row(*cells, *((shown(t["comment"] or ""),) if comments else ()))
    console.print(table)
    for line in _stored_by(doc["trials"]):
        console.print(line)


def _stored_by(trials: list[dict]) -> list[str]:
    """One line per lim (version and commit) that stored the listed trials: trials stored
    before and after a change of lim read apart."""
    from collections import Counter

    from lim.core.base.version import software_line

    counts = Counter((t["software_version"], t["software_commit"]) for t in trials)
    return [f"stored by {shown(software_line(v, c))}: {n} trial{'s' * (n != 1)}"
            for (v, c), n in counts.items()]


def _history(store, trial_id: int, out) -> dict:
    from lim.data.trial_filter import TrialFilter

    events = store.decisions.history(trial_id)
    standing = store.decisions.current(trial_id)
    row = store.trials.list(where=TrialFilter(ids=((trial_id, trial_id),)))[0]
    doc = {"trial_id": trial_id, "software_version": row["software_version"],
           "software_commit": row["software_commit"],
           "decision": standing.verdict if standing else None,
           "decided_by": standing.reviewer if standing else None,
           "history": [{"event_id": e.id, "at": e.at, "reviewer": e.reviewer,
                        "event": e.event, "verdict": e.verdict, "cancels": e.cancels,
                        "comment": e.comment, "group_id": e.group_id} for e in events],
           "screenings": store.screenings.history(trial_id)}
    out.emit(doc, lambda d: _render_history(out.console, d))
    return doc


def _render_history(console, doc: dict) -> None:
    from rich.table import Table

    now = doc["decision"] or "pending"
    if doc["decision"]:
        now += f" by {shown(doc['decided_by'])}"
    table = Table(title=f"trial {doc['trial_id']}: {now}")
    for col in ("event", "when (UTC)", "who", "decision", "comment", "group"):
        table.add_column(col)
    for e in doc["history"]:
        what = {"decide": e["verdict"], "undo": f"undo of event {e['cancels']}",
                "comment": "comment"}.get(e["event"], e["event"])
        table.add_row(str(e["event_id"]), e["at"], shown(e["reviewer"]), shown(what),
                      shown(e["comment"] or ""), "" if e["group_id"] is None
                      else str(e["group_id"]))
    if not doc["history"]:
        console.print(f"trial {doc['trial_id']}: no decisions yet (pending)")
    else:
        console.print(table)
    if len(doc["screenings"]) > 1:
        lines = []
        for v in doc["screenings"]:
            label = ("as stored" if v["screening_id"] is None
                     else f"screening {v['screening_id']}")
            verdict = "pass" if v["passed"] else "fail"
            why = ", ".join(v["failed"]) or (v["failure"] or "")
            lines.append(f"  {label}: {verdict}" + (f" ({shown(why)})" if why else ""))
        console.print("verdicts:\n" + "\n".join(lines))
    from lim.core.base.version import software_line

    line = software_line(doc["software_version"], doc["software_commit"])
    console.print(f"stored by {shown(line)}")


def _num(v) -> str:
    return "" if v is None else f"{v:g}"
