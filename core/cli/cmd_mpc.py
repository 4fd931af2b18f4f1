"""``lim-core mpc``: the MPC on a LIM in closed loop with the nonlinear plant (issue 11).

The scenarios are the plant's (:meth:`lim.core.plant.Plant.scenarios`; the ship's UNREP
ones) or TOML files; the tables are keyed by the plant's output and input names.
"""

from __future__ import annotations

import sys

from lim.core.base.input_file import MODEL_LIMIT_BYTES, read_bounded_text
from lim.core.cli.common import db_path, plant_for

IDEAL = {"ideal": False, "ideal-dn": True}
"""``--models`` names of the plant linearised (value: plain input deviations)."""


def add_parser(sub, parents) -> None:
    p = sub.add_parser("mpc", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="run an MPC on a LIM in closed loop with the plant",
                       description="Run the plant's closed-loop scenarios (the ship's: "
                                   "station keeping, re-positioning, approach, speed change, "
                                   "replenishment across the speed band) "
                                   "with an MPC on each model, driving the nonlinear plant; "
                                   "exit 1 when a run diverges or a QP fails.")
    p.add_argument("model_id", metavar="MODEL_ID", nargs="?",
                   help="stored model id (default: the newest MIMO model)")
    p.add_argument("--models", metavar="LIST",
                   help="comma-separated models: stored ids, exported JSON files (a "
                        "family file, lim-family.json, is scheduled by the measured "
                        "speed), or 'ideal' / 'ideal-dn' (the plant linearised: its own "
                        "input map / plain input deviations)")
    p.add_argument("--schedule", choices=("nearest", "blend"), default="nearest",
                   help="a family's scheduling: the member nearest the measured speed "
                        "(default), or the two around it blended (docs/mpc.md)")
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


def _with_database(args):
    """``args`` naming the database when none is given but the default one exists: without
    ``--plant`` the MPC runs on the plant of the trials the models came from."""
    import os

    if not args.plant and args.db is None and os.path.isfile(db_path(args)):
        args.db = str(db_path(args))
    return args


def run(args, out) -> dict:
    from lim.core.base.errors import BadInput, LimError
    from lim.core.cli.progress import progress_bar
    from lim.core.control.closed_loop import builtin_scenarios, load_scenario, run_scenario
    from lim.core.control.schedule import model_schedule

    plant = plant_for(_with_database(args))  # --plant, else the database's plant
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
            models.append((label, model_schedule(doc, args.schedule)))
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
           "input_units": {i.name: i.unit for i in plant.inputs},
           "diverged": [f"{r['model']}: {r['scenario']}" for r in runs if not r["stable"]],
           "failed": [f"{r['model']}: {r['scenario']}" for r in runs if r["failed"]]}
    out.emit(doc, lambda d: _render(out.console, d))
    for line in off_point_warnings(runs):
        print(f"lim-core mpc: warning: {line}", file=sys.stderr)
    if bad:
        raise LimError(f"{len(bad)} of {len(runs)} runs diverged or had a failed QP: "
                       + "; ".join(_why(r) for r in bad))
    return doc


def off_point_warnings(runs: list[dict]) -> list[str]:
    """One line per run whose model was used away from its operating point."""
    out = []
    for r in runs:
        sch = r.get("schedule") or {}
        if sch.get("off_point"):
            out.append(f"{r['model']}, {r['scenario']}: used off its operating point for "
                       f"{sch['off_point_s']:g} s (measured speed up to "
                       f"{sch['max_gap_mps']:.3f} m/s from the model's; beyond "
                       f"{sch['tolerance_mps']:.3f} m/s the model is off its point)")
    return out


def _why(run: dict) -> str:
    first = run["qp_failures"][0] if run["qp_failures"] else None
    qp = (f"QP not solved at step {first['step']} (t = {first['t_s']:g} s): "
          f"{first['status']}" if first else "")
    return f"{run['model']}: {run['scenario']} ({run['reason'] or qp or 'failed'})"


MODEL_NOTES = {"ideal": "the plant linearised, with its input map",
               "ideal-dn": "the plant linearised, plain input deviations"}
LONG_LABEL = 12
"""Model labels longer than this are shown as M1, M2, ... with the full label in the legend."""


def _render(console, doc: dict) -> None:
    """One table per scenario (metrics by model), each split by models to fit the console
    (80 columns when piped), numbers to 3 significant digits (``--json`` has them all), and
    a legend for the abbreviations and what each metric means."""
    from rich import box
    from rich.markup import escape
    from rich.measure import Measurement
    from rich.table import Table

    runs = doc["runs"]
    if not runs:
        return
    labels = list(dict.fromkeys(r["model"] for r in runs))
    short = {m: m if len(m) <= LONG_LABEL else f"M{k + 1}" for k, m in enumerate(labels)}
    by = {(r["scenario"], r["model"]): r for r in runs}
    for scenario in dict.fromkeys(r["scenario"] for r in runs):
        rows = _metric_rows([by.get((scenario, m)) for m in labels], doc)
        chunks = [labels]
        for size in range(len(labels), 0, -1):
            chunks = [labels[i:i + size] for i in range(0, len(labels), size)]
            tables = [_table(Table, box, escape, scenario, c, short, rows, labels)
                      for c in chunks]
            if all(Measurement.get(console, console.options, t).maximum <= console.width
                   for t in tables):
                break
        for t in tables:
            console.print(t)
    console.print(escape(_legend(doc, labels, short)), soft_wrap=False)


def _table(Table, box, escape, scenario: str, models: list[str], short: dict,
           rows: list[tuple[str, list[str]]], labels: list[str]):
    table = Table(title=escape(f"{scenario}"), box=box.SIMPLE_HEAD, title_justify="left")
    table.add_column("metric", no_wrap=True)
    for m in models:
        table.add_column(escape(short[m]), justify="right", no_wrap=True)
    for name, values in rows:
        table.add_row(escape(name), *(escape(values[labels.index(m)]) for m in models))
    return table


def _metric_rows(runs: list, doc: dict) -> list[tuple[str, list[str]]]:
    """(metric, value per model) for one scenario; ``-`` where a model has no run."""
    first = next(r for r in runs if r is not None)
    units = doc.get("input_units", {})

    def row(name, get):
        return name, [get(r) if r is not None else "-" for r in runs]

    out = [row("stable", lambda r: "yes" if r["stable"] and not r["failed"] else "NO")]
    for k, o in enumerate(first["outputs"]):
        out.append(row(f"RMS {o['name']} [{o['unit']}]", lambda r, k=k: _g(r["outputs"][k]["rms"])))
    for k, o in enumerate(first["outputs"]):
        out.append(row(f"mean {o['name']} [{o['unit']}]",
                       lambda r, k=k: _g(r["outputs"][k]["mean"], "+")))
    for k, o in enumerate(first["outputs"]):
        out.append(row(f"settle {o['name']} [s]", lambda r, k=k: _settle(r["outputs"][k])))
    for i in first["inputs"]:
        n = i["name"]
        out.append(row(f"QP excess {n} [{units.get(n, '')}]".replace(" []", ""),
                       lambda r, n=n: _g(r.get("qp_excess", {}).get(n), digits=2)))
    out.append(row("QP p50/p99 [ms]", lambda r: f"{_g(r['qp']['median_ms'], digits=2)}/"
                                                f"{_g(r['qp']['p99_ms'], digits=2)}"))
    if any(r is not None and (r.get("schedule", {}).get("off_point")
                              or r.get("schedule", {}).get("members", 1) > 1)
           for r in runs):  # the off-point flag (and a family's members used)
        out.append(row("off its point [s]", lambda r: _off_point(r.get("schedule", {}))))
    if any(r is not None and r["hard_violations"] for r in runs):
        out.append(row("hard violations", lambda r: str(r["hard_violations"])))
    return out


def _off_point(schedule: dict) -> str:
    """Seconds off the point, and for a family how many of its members commanded."""
    off = "-" if schedule.get("off_point_s") is None else f"{schedule['off_point_s']:.0f}"
    used = sum(1 for s in schedule.get("used_s", ()) if s > 0)
    members = schedule.get("members", 1)
    return off if members == 1 else f"{off} ({used}/{members} used)"


def _g(v, sign: str = "", digits: int = 3) -> str:
    """3 significant digits (``0.0123``, ``4.7e-05``), ``-`` for none."""
    if v is None:
        return "-"
    return "0" if v == 0 else f"{v:{sign}.{digits}g}"


def _settle(o: dict) -> str:
    if o["settling_s"] is not None:
        return f"{o['settling_s']:.0f}"
    return "no step" if (o.get("settling_note") or "").startswith("no step") else "unsettled"


def _legend(doc: dict, labels: list[str], short: dict) -> str:
    lines = [f"{short[m]}: {m}" if short[m] != m else f"{m}: {MODEL_NOTES[m]}"
             for m in labels if short[m] != m or m in MODEL_NOTES]
    lines += ["RMS, mean: tracking error after each event's transient (mean: the offset).",
              "settle: to within the band after a step; 'no step': the scenario has none; "
              "'unsettled': not within the band long enough after one.",
              "QP excess: the QP's move beyond the hard command limits before projection "
              "(applied commands are projected: no hard violation by construction)."]
    offset = next((r["offset"] for r in doc["runs"] if r.get("offset")), None)
    if offset and not offset["square"]:
        lines.append(f"offset: {offset['inputs']} inputs for {len(offset['weighted'])} "
                     f"weighted outputs ({', '.join(offset['weighted'])}): at most "
                     f"{offset['inputs']} held at zero mean error under a steady "
                     "disturbance; the weights trade the rest.")
    return "\n".join(lines)
