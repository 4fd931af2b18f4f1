"""``lim-core merge``: the MIMO LIM from the latest SIMO model of each channel."""

from __future__ import annotations

from lim.core.cli.common import db_path, id_list, no_combined_warning, positive_float


def add_parser(sub, parents) -> None:
    p = sub.add_parser("merge", parents=[parents["json"], parents["db"]],
                       help="merge the latest SIMO models into the MIMO LIM",
                       description="Block-diagonal A and B, stacked C, from the newest SIMO "
                                   "model of each channel.")
    p.add_argument("--reduce", type=positive_float, metavar="TOL",
                   help="remove uncontrollable/unobservable modes within this tolerance")
    p.add_argument("--coupled", action="store_true",
                   help="refine the merge with the plant's scheduled inputs on combined "
                        "trials (default: every other approved one; the rest check it)")
    p.add_argument("--coupled-trials", type=id_list, metavar="IDS",
                   help="the combined trials to refine on (ids and ranges, e.g. 3,7-12)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.base.errors import BadInput
    from lim.core.cli.progress import progress_bar, stage_progress
    from lim.core.pipeline.workflow import combined_trial_ids, merge_latest
    from lim.data import Store

    if args.coupled_trials is not None and not args.coupled:
        raise BadInput("applies with --coupled", param="coupled_trial_ids",
                       value=args.coupled_trials)
    with Store.open(db_path(args), create=False) as store, progress_bar("merge") as update:
        model_id, model = merge_latest(store, reduce_tol=args.reduce, coupled=args.coupled,
                                       coupled_trial_ids=args.coupled_trials,
                                       progress=stage_progress(update))
        fitted_on = set(model.provenance.get("coupled_trial_ids") or ())
        left = [i for i in combined_trial_ids(store, model.provenance.get("plant_hash"))[0]
                if i not in fitted_on]
    doc = {"model_id": model_id, "order": model.order, "inputs": list(model.input_names),
           "simo_model_ids": model.provenance.get("simo_model_ids"),
           "coupled_trial_ids": model.provenance.get("coupled_trial_ids"),
           "combined_trials": len(left), "warnings": no_combined_warning("merge", len(left))}
    out.emit(doc, stored=f"model {model_id}", render=lambda d: out.console.print(
        f"MIMO model {d['model_id']}: order {d['order']}, inputs {', '.join(d['inputs'])}, "
        f"from SIMO models {d['simo_model_ids']}"
        + (f"; refined on {len(d['coupled_trial_ids'])} combined trials"
           if d["coupled_trial_ids"] else "")))
    return doc
