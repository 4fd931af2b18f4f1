"""``lim-core decide``: record the analyst's decision on trials (append-only history).

One id: one decision (as before). Several ids and ranges (``1-50 60 70-72``) or
``--filter EXPR``: one group of individual decisions in one transaction, undoable as one
with ``--group G undo``; ``--dry-run`` says how many and how many go against the screening.
"""

from __future__ import annotations

import getpass

from lim.core.cli.common import counted, db_path, record_id, shown

VERDICTS = ("approve", "reject", "undo")
MAX_IDS = 1_000_000


def add_parser(sub, parents) -> None:
    p = sub.add_parser("decide", parents=[parents["json"], parents["db"]],
                       help="approve, reject or undo the decision on trials",
                       usage="lim-core decide [options] ID|FIRST-LAST [...] "
                             "{approve,reject,undo}\n"
                             "       lim-core decide --filter EXPR [options] [ID ...] "
                             "{approve,reject}\n"
                             "       lim-core decide --group G undo [options]",
                       description="Append decisions to trials' histories. One ID: one "
                                   "decision. Several IDs and ranges (1-50 60 70-72) or "
                                   "--filter: one group of decisions in one transaction, "
                                   "undone together with --group G undo. undo takes back your "
                                   "own standing decision (as a new event; nothing is erased); "
                                   "another reviewer's only when you name it with --event.")
    p.add_argument("targets", metavar="ID ... VERDICT", nargs="+",
                   help="trial ids and ranges (1-50), then the verdict: approve, reject or "
                        "undo")
    p.add_argument("--filter", metavar="EXPR", dest="filter_expr",
                   help="decide every trial of the filter, e.g. "
                        "'channel=n,passed=no,decision=pending' (keys: channel, passed, "
                        "decision, campaign, source, ids, search, changed, review)")
    p.add_argument("--group", metavar="G", type=record_id,
                   help="with undo: take back the decision group G (its decisions that "
                        "still stand)")
    p.add_argument("--dry-run", action="store_true",
                   help="print how many trials and how many against the screening; store "
                        "nothing")
    p.add_argument("--comment", metavar="TEXT", help="a comment stored with each decision")
    p.add_argument("--reviewer", metavar="NAME", help="default: your login name")
    roles = p.add_mutually_exclusive_group()
    roles.add_argument("--as-second", dest="role", action="store_const", const="second",
                       help="four-eyes campaign: decide as the independent second reviewer "
                            "(refused to the trial's first reviewer); the same as --role "
                            "second")
    roles.add_argument("--role", choices=("second", "resolution", "joint"),
                       help="four-eyes campaign: second (as --as-second), resolution (a third "
                            "reviewer settles a disputed trial) or joint (the reviewers "
                            "settle it together); default: first, or second when another "
                            "reviewer made the first")
    p.add_argument("--event", metavar="EVENT_ID", type=record_id,
                   help="with undo of one ID: the decide event to take back (any reviewer's), "
                        "refused unless it is still the standing decision")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.base.errors import BadInput

    *ids, verdict = args.targets
    if verdict not in VERDICTS:
        raise BadInput(f"expected approve, reject or undo as the last argument, got "
                       f"{verdict!r}", param="verdict", value=verdict)
    if args.reviewer is not None and not args.reviewer.strip():
        raise BadInput("must be a name, got an empty string", param="reviewer",
                       value=args.reviewer)
    if args.event is not None and verdict != "undo":
        raise BadInput("only with undo", param="event_id", value=args.event)
    if args.role is not None and verdict == "undo":
        raise BadInput("a role is for approve or reject, not undo", param="role",
                       value=args.role)
    token = ids[0].strip() if len(ids) == 1 else ""
    if (token.isascii() and token.isdigit() and args.filter_expr is None
            and args.group is None and not args.dry_run):
        if not 1 <= int(token) < 2**63:
            raise BadInput(f"no such id: {token!r} (ids are 1 .. 2**63 - 1)", param="trial_id",
                           value=token)
        return _single(args, out, int(token), verdict)
    if args.event is not None:
        raise BadInput("only with undo of one ID", param="event_id", value=args.event)
    if verdict == "undo":
        return _undo_group(args, out, ids)
    if args.group is not None:
        raise BadInput("only with undo (lim-core decide --group G undo)", param="group_id",
                       value=args.group)
    return _bulk(args, out, ids, verdict)


# --------------------------------------------------------------------- one trial

def _single(args, out, trial_id: int, verdict: str) -> dict:
    from lim.data import Store

    reviewer = args.reviewer or _login_name()
    undone = None
    with Store.open(db_path(args), create=False) as store:
        if verdict == "undo":
            event = store.decisions.undo(trial_id, reviewer, args.comment, event_id=args.event,
                                         own=args.event is None)
            assert event.cancels is not None  # an undo cancels an event
            undone = store.decisions.event(event.cancels)
        else:
            event = store.decisions.decide(trial_id, verdict, reviewer, args.comment,
                                           role=args.role)
        standing = store.decisions.current(trial_id)
        review = store.decisions.review(trial_id)
    doc = {"trial_id": trial_id, "decision": standing.verdict if standing else None,
           "reviewer": reviewer,
           "decided_by": standing.reviewer if standing else None}
    if review is not None:  # a four-eyes campaign: the review as it stands now
        doc["review"] = {"status": review.status, "verdict": review.verdict,
                         "role": event.role}
    if undone is not None:
        doc["undone"] = {"event_id": undone.id, "verdict": undone.verdict,
                         "reviewer": undone.reviewer, "at": undone.at}
    stored = (f"undo {event.id} of decision {event.cancels} on trial {trial_id}"
              if undone is not None else f"decision {event.id} on trial {trial_id}")
    out.emit(doc, lambda d: out.console.print(_line(d)), stored=stored)
    return doc


def _line(d: dict) -> str:
    now = d["decision"] or "pending"
    if d["decision"]:
        now += f" (by {shown(d['decided_by'])})"
    text = f"trial {d['trial_id']}: {now}"
    if "review" in d:
        r = d["review"]
        role = f"your decision is the {r['role']}; " if r["role"] else ""
        settled = f" on {r['verdict']}" if r["verdict"] else ""
        text += f"; four eyes: {role}{r['status']}{settled}"
    if "undone" in d:
        u = d["undone"]
        text += (f"; took back {u['verdict']} by {shown(u['reviewer'])} at {u['at']} "
                 f"(event {u['event_id']})")
    return text


# --------------------------------------------------------------------- groups

def _selection(args, ids: list[str]):
    """Explicit ids (a list), or a TrialFilter (``--filter``, with ids as its id ranges)."""
    from lim.core.base.errors import BadInput
    from lim.data.trial_filter import TrialFilter, parse_id_ranges

    ranges = parse_id_ranges(ids) if ids else None
    if args.filter_expr is not None:
        f = TrialFilter.parse(args.filter_expr)
        if ranges is not None:
            if f.ids is not None:
                raise BadInput("ids= given twice (also as ID arguments)", param="filter",
                               value=args.filter_expr)
            f = f.replace(ids=ranges)
        return f, f.describe()
    if ranges is None:
        raise BadInput("give trial ids or ranges before the verdict, or --filter EXPR",
                       param="tokens")
    total = sum(b - a + 1 for a, b in ranges)
    if total > MAX_IDS:
        raise BadInput(f"{total} ids given, at most {MAX_IDS:,} at once; use --filter",
                       param="tokens", value=total)
    chosen = [i for a, b in ranges for i in range(a, b + 1)]
    return chosen, "ids " + ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in ranges)


def _bulk(args, out, ids: list[str], verdict: str) -> dict:
    from lim.core.base.errors import BadInput
    from lim.data import Store
    from lim.data.trial_filter import TrialFilter

    selection, description = _selection(args, ids)
    reviewer = None if args.dry_run else (args.reviewer or _login_name())
    with Store.open(db_path(args), create=False) as store:
        try:
            if args.dry_run:
                p = store.decisions.group_preview(selection, verdict)
                doc = {"dry_run": True, "verdict": verdict, "count": p.count,
                       "against_screening": p.against_screening, "description": description}
            else:
                assert reviewer is not None  # set unless a dry run
                g = store.decisions.decide_group(selection, verdict, reviewer, args.comment,
                                                 description, role=args.role)
                doc = {"dry_run": False, "verdict": verdict, "count": g.count,
                       "against_screening": g.against_screening, "description": description,
                       "group": g.to_dict()}
        except BadInput as exc:  # the only refusal of a filter's selection: it is empty
            if exc.param == "selection" and isinstance(selection, TrialFilter):
                raise BadInput(f"no trial matches the filter {description!r}; nothing "
                               "decided", param="filter", value=args.filter_expr) from None
            raise
    stored = None if args.dry_run else (f"decision group {doc['group']['id']} "
                                        f"({counted(doc['count'], 'decision')})")
    out.emit(doc, lambda d: out.console.print(_group_line(d), soft_wrap=True), stored=stored)
    return doc


def _group_line(d: dict) -> str:
    done = {"approve": "approved", "reject": "rejected"}[d["verdict"]]
    against = f"{d['against_screening']} against the screening"
    what = shown(d["description"])
    if d["dry_run"]:
        return (f"would have {done} {d['count']} trials ({against}) of {what}; nothing "
                "stored (--dry-run)")
    g = d["group"]
    return (f"group {g['id']}: {done} {d['count']} trials ({against}) of {what}; undo with: "
            f"lim-core decide --group {g['id']} undo")


def _undo_group(args, out, ids: list[str]) -> dict:
    from lim.core.base.errors import BadInput
    from lim.data import Store

    if args.group is None:
        raise BadInput("undo takes one ID, or --group G to take back a group of decisions",
                       param="tokens")
    if ids or args.filter_expr is not None:
        raise BadInput("undo of a group takes no IDs and no --filter", param="group_id",
                       value=args.group)
    if args.dry_run:
        raise BadInput("not with undo", param="dry_run")
    reviewer = args.reviewer or _login_name()
    with Store.open(db_path(args), create=False) as store:
        r = store.decisions.undo_group(args.group, reviewer, args.comment)
    doc = {"group": r.group.to_dict(), "undoes": args.group, "undone": r.undone,
           "skipped": r.skipped, "skipped_trials": r.skipped_trials}
    stored = (f"decision group {r.group.id}, taking back "
              f"{counted(r.undone, 'decision')} of group {args.group}")
    out.emit(doc, lambda d: out.console.print(_undo_line(d), soft_wrap=True), stored=stored)
    return doc


def _undo_line(d: dict) -> str:
    text = (f"group {d['group']['id']}: took back {d['undone']} decisions of group "
            f"{d['undoes']}")
    if d["skipped"]:
        shown_ids = ", ".join(map(str, d["skipped_trials"][:10]))
        more = f", ... ({d['skipped'] - 10} more)" if d["skipped"] > 10 else ""
        text += (f"; {d['skipped']} skipped, superseded by later decisions (trials "
                 f"{shown_ids}{more})")
    return text


def _login_name() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no login name (some containers): ask for --reviewer
        from lim.core.base.errors import BadInput

        raise BadInput("no login name on this machine; give --reviewer NAME",
                       param="reviewer") from None
