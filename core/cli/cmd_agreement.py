"""``lim-core agreement``: the four-eyes review of a database: how far two reviewers agree
(Cohen's kappa per channel and per failing criterion), each against the screening, where they
disagree most and the disagreement queue; ``--require 2`` makes campaigns four-eyes ones.
"""

from __future__ import annotations

from lim.core.cli.common import counted, db_path, record_id, shown, whole_number


def add_parser(sub, parents) -> None:
    p = sub.add_parser("agreement", parents=[parents["json"], parents["db"]],
                       help="four-eyes review: two reviewers' agreement and the "
                            "disagreement queue",
                       description="Cohen's kappa of the two reviewers of four-eyes "
                                   "campaigns per channel and per failing criterion, each "
                                   "reviewer against the screening, the cells where they "
                                   "disagree most, and the disputed trials a third reviewer "
                                   "(lim-core decide ID VERDICT --role resolution) or both "
                                   "together (--role joint) settle. --require 2 makes "
                                   "campaigns require two independent reviewers per trial "
                                   "(a second reviewer decides with --as-second).")
    p.add_argument("--require", metavar="N", type=whole_number(1, 2),
                   help="set the reviewers each trial needs (1 or 2) for --campaign or every "
                        "campaign, then report")
    p.add_argument("--campaign", metavar="ID", type=record_id,
                   help="this campaign only (default: every four-eyes campaign)")
    p.add_argument("--top", metavar="N", type=whole_number(1, 1000), default=10,
                   help="how many cells of most disagreement to list (default 10)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.screening.agreement import agreement
    from lim.data import Store

    stored = None
    with Store.open(db_path(args), create=False) as store:
        if args.require is not None:
            changed = store.decisions.require_reviewers(args.require, args.campaign)
            stored = (f"{counted(len(changed), 'campaign')} ({', '.join(map(str, changed))}) "
                      f"now require {counted(args.require, 'reviewer')} per trial")
        doc = agreement(store.decisions.reviewed_trials(args.campaign), top=args.top)
    doc["campaign_id"] = args.campaign
    out.emit(doc, lambda d: _render(out.console, d), stored=stored)
    return doc


def kappa_text(k: dict) -> str:
    """``0.52 (80 % of 10 agree)``, ``n/a`` when kappa is undefined."""
    if not k["pairs"]:
        return "no pairs"
    kappa = "n/a" if k["kappa"] is None else f"{k['kappa']:.2f}"
    return f"{kappa} ({100 * k['observed']:.0f} % of {k['pairs']} agree)"


def _render(console, d: dict) -> None:
    from rich.table import Table

    status = ", ".join(f"{v} {k}" for k, v in d["status"].items())
    console.print(f"{counted(d['trials'], 'trial')} in four-eyes review: {status}")
    if not d["trials"]:
        console.print("no four-eyes campaign (lim-core agreement --require 2 makes one)")
        return
    console.print(f"Cohen's kappa overall: {kappa_text(d['overall'])}")
    parts = (("channel", d["by_channel"]), ("failing criterion", d["by_criterion"]))
    for title, part in parts if d["pairs"] else ():
        table = Table(title=f"agreement per {title}")
        for col in (title, "pairs", "kappa", "agree %", "both approve", "first only",
                    "second only", "both reject"):
            table.add_column(col, justify="left" if col == title else "right")
        for name, k in part.items():
            (aa, ar), (ra, rr) = k["table"]
            kappa = "n/a" if k["kappa"] is None else f"{k['kappa']:.2f}"
            table.add_row(shown(name), str(k["pairs"]), kappa, f"{100 * k['observed']:.0f}",
                          str(aa), str(ar), str(ra), str(rr))
        console.print(table)
    if d["against_screening"]:
        _render_screening(console, d["against_screening"])
    if d["disagree_most"]:
        most = "; ".join(f"{shown(c['channel'])} / {shown(c['criterion'])}: "
                         f"{c['disagreements']} of {c['pairs']}" for c in d["disagree_most"])
        console.print(f"most disagreement: {most}")
    queue = d["queue"]
    shown_ids = ", ".join(map(str, queue[:20])) + (", ..." if len(queue) > 20 else "")
    console.print(f"disagreement queue: {counted(len(queue), 'disputed trial')}"
                  + (f" ({shown_ids}); settle with lim-core decide ID VERDICT --role "
                     "resolution (or joint)" if queue else ""))


def _render_screening(console, against: dict) -> None:
    from rich.table import Table

    table = Table(title="each reviewer against the screening")
    for col in ("reviewer", "approve passed", "approve failed", "reject passed",
                "reject failed"):
        table.add_column(col, justify="left" if col == "reviewer" else "right")
    for reviewer, c in against.items():
        table.add_row(shown(reviewer), str(c["approve_passed"]), str(c["approve_failed"]),
                      str(c["reject_passed"]), str(c["reject_failed"]))
    console.print(table)
