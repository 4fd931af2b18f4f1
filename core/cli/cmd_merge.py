"""``lim-core merge``: the MIMO LIM from the latest SIMO model of each channel."""

from __future__ import annotations

from lim.core.cli.common import db_path, positive_float


def add_parser(sub, parents) -> None:
    p = sub.add_parser("merge", parents=[parents["json"], parents["db"]],
                       help="merge the latest SIMO models into the MIMO LIM",
                       description="Block-diagonal A and B, stacked C, from the newest SIMO "
                                   "model of each channel.")
    p.add_argument("--reduce", type=positive_float("--reduce"), metavar="TOL",
                   help="remove uncontrollable/unobservable modes within this tolerance")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.workflow import merge_latest
    from lim.data import Store

    with Store.open(db_path(args), create=False) as store:
        model_id, model = merge_latest(store, reduce_tol=args.reduce)
    doc = {"model_id": model_id, "order": model.order,
           "simo_model_ids": model.provenance.get("simo_model_ids")}
    out.emit(doc, lambda d: out.console.print(
        f"MIMO model {d['model_id']}: order {d['order']} from SIMO models "
        f"{d['simo_model_ids']}"))
    return doc
