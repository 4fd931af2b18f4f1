"""``lim-core mpc``: the MPC on a LIM in closed loop with the nonlinear plant (issue 11).

Registered when ``"mpc"`` is listed in :data:`lim.core.cli.main.COMMANDS`.
"""

from __future__ import annotations

from lim.core.cli.common import db_path


def add_parser(sub, parents) -> None:
    p = sub.add_parser("mpc", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="run an MPC on a LIM in closed loop with the plant",
                       description="Run the UNREP scenarios (station keeping, re-positioning, "
                                   "approach, speed change) with an MPC on each model, driving "
                                   "the nonlinear plant; exit 1 when a run diverges or a QP "
                                   "fails.")
    p.add_argument("model_id", metavar="MODEL_ID", nargs="?",
                   help="stored model id (default: the newest MIMO model)")
    p.add_argument("--models", metavar="LIST",
                   help="comma-separated models: stored ids, exported JSON files, or "
                        "'ideal' / 'ideal-dn' (the plant linearised, thrust map / plain dn)")
    p.add_argument("--scenario", metavar="NAME_OR_FILE", action="append",
                   help="a built-in scenario name or a TOML file (repeatable; default: all "
                        "built-in)")
    p.add_argument("--duration", metavar="S", type=float, help="override each run's length [s]")
    p.set_defaults(handler=run)


def _load_models(args) -> list[tuple[str, dict]]:
    import json
    from pathlib import Path

    from lim.core.errors import BadInput
    from lim.core.export import model_to_dict
    from lim.core.plant import load_plant
    from lim.core.plants.lng_reference_lim import reference_lim

    refs = [r.strip() for r in args.models.split(",") if r.strip()] if args.models else \
        [args.model_id]
    out = []
    store_refs = []
    for ref in refs:
        if ref in ("ideal", "ideal-dn"):
            plant = load_plant(args.plant)
            out.append((ref, reference_lim(plant, input_map="thrust" if ref == "ideal"
                                           else "identity")))
        elif ref is not None and ref.endswith(".json"):
            try:
                out.append((ref, json.loads(Path(ref).read_text())))
            except FileNotFoundError:
                raise BadInput(f"--models: model file {ref!r} does not exist") from None
            except json.JSONDecodeError as exc:
                raise BadInput(f"--models: {ref}: not valid JSON ({exc.msg})") from None
        else:
            if ref is not None and not ref.isdigit():
                raise BadInput(f"--models: {ref!r} is not a model id, a .json file, 'ideal' "
                               f"or 'ideal-dn'")
            store_refs.append((len(out), ref))
            out.append((ref, None))
    if store_refs:
        from lim.core.workflow import model_from_store
        from lim.data import Store

        with Store.open(db_path(args), create=False) as store:
            for i, ref in store_refs:
                mid, model = model_from_store(store, None if ref is None else int(ref))
                out[i] = (f"model {mid}", model_to_dict(model))
    return out


def run(args, out) -> dict:
    from lim.core.closed_loop import builtin_scenarios, load_scenario, run_scenario
    from lim.core.errors import BadInput, LimError
    from lim.core.plant import load_plant

    plant = load_plant(args.plant)
    over = {}
    if args.duration is not None:
        if not args.duration > 0:
            raise BadInput(f"--duration: must be > 0, got {args.duration!r}")
        over = {"scenario": {"duration_s": args.duration,
                             "transient_s": min(200.0, 0.5 * args.duration)}}
    scenarios = [load_scenario(s, over) for s in (args.scenario or builtin_scenarios())]
    models = _load_models(args)
    runs = []
    for label, model in models:
        for sc in scenarios:
            runs.append(run_scenario(plant, model, sc, model_label=label).to_dict())
    bad = [r for r in runs if not r["stable"] or r["failed"]]
    doc = {"runs": runs, "diverged": [f"{r['model']}: {r['scenario']}" for r in runs
                                      if not r["stable"]],
           "failed": [f"{r['model']}: {r['scenario']}" for r in runs if r["failed"]]}
    out.emit(doc, lambda d: _render(out.console, d))
    if bad:
        raise LimError(f"{len(bad)} of {len(runs)} runs diverged or had a failed QP: "
                       + ", ".join(f"{r['model']}: {r['scenario']}" for r in bad))
    return doc


def _render(console, doc: dict) -> None:
    from rich.table import Table

    table = Table(title="MPC in closed loop")
    for col in ("model", "scenario", "stable", "RMS dx [m]", "RMS dy [m]", "RMS dpsi [deg]",
                "settle dx [s]", "settle dy [s]", "violations", "QP p50/p99 [ms]"):
        table.add_column(col)
    for r in doc["runs"]:
        o = {x["name"]: x for x in r["outputs"]}

        def f(v, nd=3):
            return "-" if v is None else f"{v:.{nd}f}"

        table.add_row(r["model"], r["scenario"],
                      "yes" if r["stable"] and not r["failed"] else "NO",
                      f(o["dx"]["rms"]), f(o["dy"]["rms"]), f(o["dpsi"]["rms"]),
                      f(o["dx"]["settling_s"], 1), f(o["dy"]["settling_s"], 1),
                      str(r["hard_violations"]),
                      f"{f(r['qp']['median_ms'], 2)}/{f(r['qp']['p99_ms'], 2)}")
    console.print(table)
