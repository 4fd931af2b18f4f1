"""``lim-core rescreen``: screen stored trials again against a criteria file, as a new
screening version (old verdicts kept, analyst decisions untouched)."""

from __future__ import annotations

from lim.core.cli.common import db_path, shown, whole_number


def add_parser(sub, parents) -> None:
    p = sub.add_parser("rescreen", parents=[parents["json"], parents["db"]],
                       help="screen stored trials again with other criteria",
                       description="Screen the stored trials (all, or --channel / --filter) "
                                   "against a criteria file merged onto their plant's "
                                   "defaults, and store the verdicts as a new screening. The "
                                   "old verdicts are kept; each trial's current verdict is "
                                   "its latest screening's; decisions are never touched. The "
                                   "screening becomes current only once every batch is "
                                   "written (an interrupted run leaves the old one current).")
    p.add_argument("--criteria", metavar="FILE", required=True,
                   help="criteria TOML (only the keys it gives change)")
    p.add_argument("--channel", help="only trials of this channel")
    p.add_argument("--filter", metavar="EXPR", dest="filter_expr",
                   help="only these trials, e.g. 'campaign=2,decision=pending'")
    p.add_argument("--description", metavar="TEXT",
                   help="what this screening is for (default: the file and the filter)")
    p.add_argument("--batch-size", type=whole_number("--batch-size", 1, 100_000),
                   default=None, metavar="N", help="trials screened and written at a time "
                                                    "(default 200)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.cli.progress import progress_bar
    from lim.core.errors import BadInput
    from lim.core.rescreen import DEFAULT_BATCH, rescreen_batches, rescreen_criteria
    from lim.core.workflow import plant_info_of
    from lim.data import Store
    from lim.data.trial_filter import TrialFilter

    where = TrialFilter.parse(args.filter_expr) if args.filter_expr is not None else \
        TrialFilter()
    where = where.merged(channel=args.channel)
    if args.description is not None and not args.description.strip():
        raise BadInput("--description: must not be empty")
    with Store.open(db_path(args), create=False) as store:
        rows = store.list_trials(where=where)
        if not rows:
            what = "the database holds no trials" if where.is_empty() else \
                f"no trial matches {where.describe()!r}"
            raise BadInput(f"--filter: {what}; nothing screened")
        plants = store.plants_of(where)
        if len(plants) > 1:
            names = ", ".join(f"{p['name']} ({p['hash']}, {p['trials']} trials)" for p in plants)
            raise BadInput(f"--filter: the trials belong to several plants ({names}); "
                           "re-screen one plant's at a time, e.g. --filter campaign=ID")
        plant = plants[0]
        info = plant_info_of(store, plant["hash"], plant["name"])
        config = rescreen_criteria(args.criteria, info)  # before anything is stored
        channels = {r["id"]: r["channel"] for r in rows}
        for ch in sorted(set(channels.values())):
            config.channel(ch)
        old = {r["id"]: r["passed"] for r in rows}
        description = args.description or (f"{args.criteria}" + (
            "" if where.is_empty() else f" on {where.describe()}"))
        sid = store.begin_screening(config.document, description, config.source,
                                    plant["hash"])
        with progress_bar("rescreen") as update:
            for batch in rescreen_batches(store.get_results, list(old), config, channels,
                                          args.batch_size or DEFAULT_BATCH):
                store.add_screening_verdicts(sid, list(zip(batch.trial_ids, batch.verdicts,
                                                           strict=True)))
                update(batch.done, batch.total)
        done = store.complete_screening(sid)
        now = {r["id"]: r["passed"] for r in store.list_trials(where=TrialFilter(
            changed=True))}
        screening = store.current_screening()
    to_pass = sorted(t for t, p in now.items() if p and not old.get(t, p))
    to_fail = sorted(t for t, p in now.items() if not p and old.get(t, not p))
    doc = {"screening": {k: screening[k] for k in ("id", "at", "description", "source",
                                                   "plant_hash", "trials", "changed")},
           "trials": done["trials"], "changed": done["changed"],
           "now_pass": to_pass, "now_fail": to_fail, "decisions_touched": 0}
    out.emit(doc, lambda d: out.console.print(_line(d), soft_wrap=True))
    return doc


def _line(d: dict) -> str:
    s = d["screening"]
    text = (f"screening {s['id']}: {d['trials']} trials screened against "
            f"{shown(s['source'])}; {d['changed']} changed verdict "
            f"({len(d['now_pass'])} now pass, {len(d['now_fail'])} now fail); decisions "
            "untouched")
    if d["changed"]:
        text += "; list them with: lim-core trials --changed"
    return text
