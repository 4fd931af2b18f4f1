"""``lim-core rescreen``: screen stored trials again against a criteria file, as a new
screening version (old verdicts kept, analyst decisions untouched)."""

from __future__ import annotations

from lim.core.cli.common import counted, db_path, shown, whole_number


def add_parser(sub, parents) -> None:
    p = sub.add_parser("rescreen", parents=[parents["json"], parents["db"]],
                       help="screen stored trials again with other criteria",
                       description="Screen the stored trials (all, or --channel / --filter) "
                                   "against a criteria file merged onto their plant's "
                                   "defaults, and store the verdicts as a new screening. The "
                                   "old verdicts are kept; each trial's current verdict is "
                                   "its latest screening's; decisions are never touched. The "
                                   "screening is stored, and becomes current, only once every "
                                   "trial is screened: a run stopped by a damaged trial, "
                                   "interrupted or killed stores nothing.")
    p.add_argument("--criteria", metavar="FILE", required=True,
                   help="criteria TOML (only the keys it gives change)")
    p.add_argument("--channel", help="only trials of this channel")
    p.add_argument("--filter", metavar="EXPR", dest="filter_expr",
                   help="only these trials, e.g. 'campaign=2,decision=pending'")
    p.add_argument("--description", metavar="TEXT",
                   help="what this screening is for (default: the file and the filter)")
    p.add_argument("--batch-size", type=whole_number(1, 100_000),
                   default=None, metavar="N", help="trials decoded and screened at a time "
                                                    "(default 200)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.base.errors import BadInput
    from lim.core.cli.progress import progress_bar
    from lim.core.screening.rescreen import DEFAULT_BATCH
    from lim.data import Store
    from lim.data.rescreening import prepare_rescreen, run_rescreen
    from lim.data.trial_filter import TrialFilter

    where = TrialFilter.parse(args.filter_expr) if args.filter_expr is not None else \
        TrialFilter()
    where = where.merged(channel=args.channel)
    if args.description is not None and not args.description.strip():
        raise BadInput("must not be empty", param="description", value=args.description)
    with Store.open(db_path(args), create=False) as store:
        job = prepare_rescreen(store, args.criteria, where, args.description)  # stores nothing
        with progress_bar("rescreen") as update:
            doc = run_rescreen(store, job, args.batch_size or DEFAULT_BATCH, update)
    doc.pop("cancelled")
    out.emit(doc, lambda d: out.console.print(_line(d), soft_wrap=True),
             stored=f"screening {doc['screening']['id']} ({counted(doc['trials'], 'trial')})")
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
