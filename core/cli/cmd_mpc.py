"""``lim-core mpc``: the MPC on a LIM in closed loop with the nonlinear plant (issue 11).

The scenarios are the plant's (:meth:`lim.core.plant.Plant.scenarios`; the ship's UNREP
ones) or TOML files; the tables are keyed by the plant's output and input names.
"""

from __future__ import annotations

from lim.core.base.input_file import MODEL_LIMIT_BYTES, read_bounded_text
from lim.core.cli.common import db_path

IDEAL = {"ideal": False, "ideal-dn": True}
"""``--models`` names of the plant linearised (value: plain input deviations)."""


def add_parser(sub, parents) -> None:
    p = sub.add_parser("mpc", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="run an MPC on a LIM in closed loop with the plant",
                       description="Run the plant's closed-loop scenarios (the ship's: "
                                   "station keeping, re-positioning, approach, speed change) "
                                   "with an MPC on each model, driving the nonlinear plant; "
                                   "exit 1 when a run diverges or a QP fails.")
    p.add_argument("model_id", metavar="MODEL_ID", nargs="?",
                   help="stored model id (default: the newest MIMO model)")
    p.add_argument("--models", metavar="LIST",
                   help="comma-separated models: stored ids, exported JSON files, or "
                        "'ideal' / 'ideal-dn' (the plant linearised: its own input map / "
                        "plain input deviations)")
    p.add_argument("--scenario", metavar="NAME_OR_FILE", action="append",
                   help="one of the plant's scenarios or a TOML file (repeatable; default: "
                        "all of the plant's)")
    p.add_argument("--duration", metavar="S", type=float, help="override each run's length [s]")
    p.set_defaults(handler=run)


def _load_models(args, plant) -> list[tuple[str, dict]]:
    import json

    from lim.core.base.errors import BadInput
    from lim.core.ident.export import model_to_dict

    refs = [r.strip() for r in args.models.split(",") if r.strip()] if args.models else \
        [args.model_id]
    out = []
    store_refs = []
    for ref in refs:
        if ref in IDEAL:
            out.append((ref, plant.reference_model(plain=IDEAL[ref])))
        elif ref is not None and ref.endswith(".json"):
            try:
                out.append((ref, json.loads(read_bounded_text(ref, MODEL_LIMIT_BYTES))))
            except (FileNotFoundError, IsADirectoryError):
                raise BadInput(f"model file {ref!r} does not exist", param="models",
                               value=ref) from None
            except json.JSONDecodeError as exc:
                raise BadInput(f"{ref}: line {exc.lineno} column {exc.colno}: not valid JSON "
                               f"({exc.msg})", param="models", value=ref) from None
            except UnicodeDecodeError as exc:
                raise BadInput(f"{ref}: not UTF-8 text ({exc.reason})", param="models",
                               value=ref) from None
        else:
            if ref is not None and not ref.isdigit():
                raise BadInput(f"{ref!r} is not a model id, a .json file, 'ideal' or "
                               "'ideal-dn'", param="models", value=ref)
            store_refs.append((len(out), ref))
            out.append((ref, None))
    if store_refs:
        from lim.core.pipeline.workflow import model_from_store
        from lim.data import Store

        with Store.open(db_path(args), create=False) as store:
            for i, ref in store_refs:
                mid, model = model_from_store(store, None if ref is None else int(ref))
                out[i] = (f"model {mid}", model_to_dict(model))
    return out


def run(args, out) -> dict:
    from lim.core.base.errors import BadInput, LimError
    from lim.core.cli.progress import progress_bar
    from lim.core.control.closed_loop import builtin_scenarios, load_scenario, run_scenario
    from lim.core.control.mpc import MpcModel
    from lim.core.plant import load_plant

    plant = load_plant(args.plant)
    over = {}
    if args.duration is not None:
        if not args.duration > 0:
            raise BadInput(f"must be > 0, got {args.duration!r}", param="duration_s",
                           value=args.duration)
        over = {"scenario": {"duration_s": args.duration,
                             "transient_s": min(200.0, 0.5 * args.duration)}}
    names = args.scenario or builtin_scenarios(plant)
    if not names:
        raise BadInput(f"plant {plant.name!r} declares no closed-loop scenarios; give a TOML "
                       "file", param="scenario")
    scenarios = [load_scenario(s, plant, over) for s in names]
    models = []
    for label, doc in _load_models(args, plant):
        try:
            models.append((label, MpcModel.from_dict(doc)))
        except BadInput as exc:  # the model named: its label, and the key when the error has one
            raise exc.replace(param=exc.param or "models",
                              message=f"{label}: {exc.message}") from None
    runs: list[dict] = []
    with progress_bar("mpc") as update:
        for label, model in models:
            for sc in scenarios:
                update(len(runs), len(models) * len(scenarios), f"mpc: {label}, {sc.name}")
                try:
                    runs.append(run_scenario(plant, model, sc, model_label=label).to_dict())
                except BadInput as exc:
                    raise exc.replace(message=f"{label}, scenario {sc.name}: {exc.message}"
                                      ) from None
    bad = [r for r in runs if not r["stable"] or r["failed"]]
    doc = {"plant": plant.name, "runs": runs,
           "diverged": [f"{r['model']}: {r['scenario']}" for r in runs if not r["stable"]],
           "failed": [f"{r['model']}: {r['scenario']}" for r in runs if r["failed"]]}
    out.emit(doc, lambda d: _render(out.console, d))
    if bad:
        raise LimError(f"{len(bad)} of {len(runs)} runs diverged or had a failed QP: "
                       + "; ".join(_why(r) for r in bad))
    return doc


def _why(run: dict) -> str:
    first = run["qp_failures"][0] if run["qp_failures"] else None
    qp = (f"QP not solved at step {first['step']} (t = {first['t_s']:g} s): "
          f"{first['status']}" if first else "")
    return f"{run['model']}: {run['scenario']} ({run['reason'] or qp or 'failed'})"


def _render(console, doc: dict) -> None:
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=f"MPC in closed loop ({doc['plant']})")
    first = doc["runs"][0] if doc["runs"] else {"outputs": []}
    outs = [(o["name"], o["unit"]) for o in first["outputs"]]
    for col in ("model", "scenario", "stable", *(f"RMS {n} [{u}]" for n, u in outs),
                *(f"settle {n} [s]" for n, _ in outs), "violations", "QP p50/p99 [ms]"):
        table.add_column(escape(col))

    def f(v, nd=3):
        return "-" if v is None else f"{v:.{nd}f}"

    for r in doc["runs"]:
        o = {x["name"]: x for x in r["outputs"]}
        table.add_row(escape(r["model"]), r["scenario"],
                      "yes" if r["stable"] and not r["failed"] else "NO",
                      *(f(o[n]["rms"]) for n, _ in outs),
                      *(f(o[n]["settling_s"], 1) for n, _ in outs),
                      str(r["hard_violations"]),
                      f"{f(r['qp']['median_ms'], 2)}/{f(r['qp']['p99_ms'], 2)}")
    console.print(table)
