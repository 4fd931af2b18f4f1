"""``lim-core validate``: a model's fit on held-out and combined trials."""

from __future__ import annotations

from lim.core.cli.common import db_path, record_id


def add_parser(sub, parents) -> None:
    p = sub.add_parser("validate", parents=[parents["json"], parents["db"]],
                       help="fit of a model on held-out and combined trials",
                       description="Fit per output (MATLAB compare) on each channel's held-out "
                                   "approved trials and on combined trials (both inputs vary). "
                                   "Default model: the newest MIMO model.")
    p.add_argument("model_id", metavar="MODEL_ID", type=record_id("MODEL_ID"), nargs="?")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.workflow import validate_model
    from lim.data import Store

    with Store.open(db_path(args), create=False) as store:
        report = validate_model(store, args.model_id)
    doc = {"model_id": report.model_id, "fit": report.fit, "holdout": report.holdout,
           "combined": report.combined, "combined_trials": len(report.combined_ids),
           "combined_selection": report.combined_selection}
    out.emit(doc, lambda d: _render(out.console, d))
    return doc


def _render(console, doc: dict) -> None:
    from rich.table import Table

    table = Table(title=f"model {doc['model_id']}: fit [%]")
    outputs = list(doc["fit"])
    for col in ("trials", *outputs):
        table.add_column(col, justify="right" if col != "trials" else "left")
    rows = [(f"held out, channel {c}", f) for c, f in doc["holdout"].items()]
    if doc["combined"] is not None:
        rows.append((f"combined ({doc['combined_trials']}, {doc['combined_selection']})",
                     doc["combined"]))
    for label, fit in rows:
        table.add_row(label, *("not excited" if fit.get(k) is None else f"{fit[k]:.1f}"
                               for k in outputs))
    console.print(table)
