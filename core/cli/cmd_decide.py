"""``lim-core decide``: record the analyst's decision on a trial (append-only history)."""

from __future__ import annotations

import getpass

from lim.core.cli.common import db_path, record_id, shown


def add_parser(sub, parents) -> None:
    p = sub.add_parser("decide", parents=[parents["json"], parents["db"]],
                       help="approve, reject or undo the decision on a trial",
                       description="Append a decision to a trial's history. undo takes back "
                                   "your own standing decision (as a new event; nothing is "
                                   "erased); another reviewer's only when you name it with "
                                   "--event.")
    p.add_argument("trial_id", metavar="ID", type=record_id("ID"))
    p.add_argument("verdict", choices=("approve", "reject", "undo"))
    p.add_argument("--comment", metavar="TEXT")
    p.add_argument("--reviewer", metavar="NAME", help="default: your login name")
    p.add_argument("--event", metavar="EVENT_ID", type=record_id("--event"),
                   help="with undo: the decide event to take back (any reviewer's), refused "
                        "unless it is still the standing decision")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.errors import BadInput
    from lim.data import Store

    if args.reviewer is not None and not args.reviewer.strip():
        raise BadInput("--reviewer: must be a name, got an empty string")
    if args.event is not None and args.verdict != "undo":
        raise BadInput("--event: only with undo")
    reviewer = args.reviewer or _login_name()
    undone = None
    with Store.open(db_path(args), create=False) as store:
        if args.verdict == "undo":
            event = store.undo(args.trial_id, reviewer, args.comment, event_id=args.event,
                               own=args.event is None)
            undone = store.decision_event(event.cancels)
        else:
            store.decide(args.trial_id, args.verdict, reviewer, args.comment)
        standing = store.current_decision(args.trial_id)
    doc = {"trial_id": args.trial_id, "decision": standing.verdict if standing else None,
           "reviewer": reviewer,
           "decided_by": standing.reviewer if standing else None}
    if undone is not None:
        doc["undone"] = {"event_id": undone.id, "verdict": undone.verdict,
                         "reviewer": undone.reviewer, "at": undone.at}
    out.emit(doc, lambda d: out.console.print(_line(d)))
    return doc


def _line(d: dict) -> str:
    now = d["decision"] or "pending"
    if d["decision"]:
        now += f" (by {shown(d['decided_by'])})"
    text = f"trial {d['trial_id']}: {now}"
    if "undone" in d:
        u = d["undone"]
        text += (f"; took back {u['verdict']} by {shown(u['reviewer'])} at {u['at']} "
                 f"(event {u['event_id']})")
    return text


def _login_name() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no login name (some containers): ask for --reviewer
        from lim.core.errors import BadInput

        raise BadInput("--reviewer: no login name on this machine; give --reviewer NAME"
                       ) from None
