"""``lim-core export``: write a model for MPC as JSON, MATLAB .mat or .npz."""

from __future__ import annotations

from lim.core.cli.common import db_path, record_id, shown


def add_parser(sub, parents) -> None:
    p = sub.add_parser("export", parents=[parents["json"], parents["db"]],
                       help="write a model as json, mat or npz",
                       description="Discrete (A, B, C, D, Ts) and continuous forms, operating "
                                   "point, names, units and provenance.")
    p.add_argument("model_id", metavar="MODEL_ID", type=record_id, help="the stored model")
    p.add_argument("--format", choices=("json", "mat", "npz"),
                   help="default: from the file's suffix")
    p.add_argument("-o", "--output", metavar="FILE", required=True,
                   help="the model file; its suffix gives the format unless --format does")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    p.add_argument("--allow-unstable", action="store_true",
                   help="write a model with a growing mode anyway (marked in the file); "
                        "otherwise it is refused, exit 1")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.pipeline.workflow import export_model
    from lim.data import Store

    with Store.open(db_path(args), create=False) as store:
        path = export_model(store, args.model_id, args.output, args.format,
                            overwrite=args.force, allow_unstable=args.allow_unstable)
    doc = {"path": path, "model_id": args.model_id}
    out.emit(doc, stored=f"model {args.model_id} exported to {path}",
             render=lambda d: out.console.print(f"model {d['model_id']} written to "
                                              f"{shown(d['path'])}"))
    return doc
