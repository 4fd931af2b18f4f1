"""``lim-core decide``: record the analyst's decision on a trial (append-only history)."""

from __future__ import annotations

import getpass

from lim.core.cli.common import db_path, record_id


def add_parser(sub, parents) -> None:
    p = sub.add_parser("decide", parents=[parents["json"], parents["db"]],
                       help="approve, reject or undo the decision on a trial",
                       description="Append a decision to a trial's history. undo cancels the "
                                   "standing decision (as a new event; nothing is erased).")
    p.add_argument("trial_id", metavar="ID", type=record_id("ID"))
    p.add_argument("verdict", choices=("approve", "reject", "undo"))
    p.add_argument("--comment", metavar="TEXT")
    p.add_argument("--reviewer", metavar="NAME", help="default: your login name")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.data import Store

    if args.reviewer is not None and not args.reviewer.strip():
        from lim.core.errors import BadInput

        raise BadInput("--reviewer: must be a name, got an empty string")
    reviewer = args.reviewer or _login_name()
    with Store.open(db_path(args), create=False) as store:
        if args.verdict == "undo":
            store.undo(args.trial_id, reviewer, args.comment)
        else:
            store.decide(args.trial_id, args.verdict, reviewer, args.comment)
        standing = store.current_decision(args.trial_id)
    doc = {"trial_id": args.trial_id, "decision": standing.verdict if standing else None,
           "reviewer": reviewer}
    out.emit(doc, lambda d: out.console.print(
        f"trial {d['trial_id']}: {d['decision'] or 'pending'} ({d['reviewer']})"))
    return doc


def _login_name() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no login name (some containers): ask for --reviewer
        from lim.core.errors import BadInput

        raise BadInput("--reviewer: no login name on this machine; give --reviewer NAME"
                       ) from None
