"""``lim-core validate``: a model's checks on held-out and combined trials."""

from __future__ import annotations

from lim.core.cli.common import db_path, float_list, no_combined_warning, record_id


def add_parser(sub, parents) -> None:
    p = sub.add_parser("validate", parents=[parents["json"], parents["db"]],
                       help="check a model on held-out and combined trials",
                       description="The model checks (from rest, k steps ahead, poles, held "
                                   "steps against the plant, and, labelled, the fit with the "
                                   "initial state estimated) on each channel's held-out "
                                   "approved trials and on combined trials (every input "
                                   "varies). Default model: the newest MIMO model.")
    p.add_argument("model_id", metavar="MODEL_ID", type=record_id, nargs="?",
                   help="the stored model (default: the newest MIMO model)")
    p.add_argument("--horizons", type=float_list(0.0, strict=True),
                   metavar="LIST",
                   help="k-step horizons [s] (default 10,30,60)")
    p.add_argument("--require-stable", action="store_true",
                   help="exit 1 when the model has an unstable pole (it stays stored, marked)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.base.errors import LimError
    from lim.core.cli.progress import progress_bar, stage_progress
    from lim.core.pipeline.workflow import validate_model
    from lim.data import Store

    with Store.open(db_path(args), create=False) as store, progress_bar("validate") as update:
        report = validate_model(store, args.model_id, args.horizons,
                                progress=stage_progress(update))
        merged = store.models.get(report.model_id)["kind"] != "simo"
    doc = {"model_id": report.model_id, "fit": report.fit, "stable": report.stable,
           "checks": {"holdout": report.holdout, "combined": report.combined},
           "holdout_on": report.holdout_on, "combined_trials": len(report.combined_ids),
           "combined_selection": report.combined_selection,
           "warnings": report.warnings + ([w["message"] for w in no_combined_warning(
               "validate", len(report.combined_ids))] if merged else [])}
    out.emit(doc, lambda d: _render(out.console, d),
             stored=f"the validation of model {report.model_id}")
    if args.require_stable and not report.stable:
        raise LimError(f"model {report.model_id} has an unstable pole (stored and marked; "
                       "not fit for an MPC)")
    return doc


def _render(console, doc: dict) -> None:
    from lim.core.cli.checks_table import render_checks

    for channel, checks in doc["checks"]["holdout"].items():
        render_checks(console, checks, f"model {doc['model_id']}, channel {channel}, "
                                       f"{doc['holdout_on'][channel]} trials")
    if doc["checks"]["combined"] is not None:
        render_checks(console, doc["checks"]["combined"],
                      f"model {doc['model_id']}, combined trials "
                      f"({doc['combined_selection']})")
