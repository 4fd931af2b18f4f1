"""``lim-core plant``: describe the plant (inputs, outputs, operating point, limits, defaults),
list the installed plants (``--list``) or run the conformance battery on one (``--check``)."""

from __future__ import annotations

from lim.core.cli.common import shown


def add_parser(sub, parents) -> None:
    p = sub.add_parser("plant", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="describe the plant",
                       description="Describe the plant: inputs, outputs, states, operating "
                                   "point, actuator limits and bands, steady speeds, the "
                                   "defaults of each channel, parameters. With --db, also the "
                                   "plants whose trials the database holds.")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--list", action="store_true",
                      help="list the plants found by name: the built-in ones and those "
                           "installed packages declare (entry-point group lim.plants)")
    what.add_argument("--check", action="store_true",
                      help="run the conformance battery on the plant (steady operating "
                           "point, drift, stability, heading unit and wrapping, bands, step "
                           "size, determinism, batches); exit 2 naming each failure")
    p.set_defaults(handler=run)


def operating_point_doc(info) -> dict:
    """``{input: value}`` (an input in degrees as ``NAME_deg``), ``u`` and ``inputs``."""
    op = {(i.name + "_deg" if i.unit == "deg" else i.name): i.operating for i in info.inputs}
    return {**op, "u": info.speed_mps, "inputs": {i.name: i.operating for i in info.inputs}}


def describe(plant) -> dict:
    """The JSON document of ``lim-core plant`` for any plant."""
    info = plant.info()
    doc = plant.describe()
    doc["operating_point"] = operating_point_doc(info)
    doc["limits"] = {i.name: {"lower": i.lower, "upper": i.upper, "unit": i.unit,
                              "band": list(i.band) if i.band else None,
                              "rate_per_s": i.rate_per_s} for i in info.inputs}
    steady = getattr(plant, "steady_speeds", None)
    doc["steady_speed"] = steady() if steady else {}
    doc["channels"] = {c: vars(ch) for c, ch in info.channels.items()}
    doc["derived_channels"] = [c for c in info.channels if c in plant.derived_channels]
    doc.setdefault("parameters", plant.parameters())
    return doc


def run(args, out) -> dict:
    from lim.core.cli.common import db_path, plant_for

    if args.list:
        return _list(out)
    plant = plant_for(args)
    if args.check:
        return _check(plant, out)
    doc = describe(plant)
    if args.db is not None:
        from lim.data import Store

        with Store.open(db_path(args), create=False) as store:
            doc["stored_plants"] = store.plants.list()
    out.emit(doc, lambda d: _render(out.console, d))
    return doc


def _render(console, doc: dict) -> None:
    from rich.table import Table

    op = doc["operating_point"]
    console.print(f"[bold]{shown(doc['name'])}[/]  parameter hash {doc['parameter_hash']}")
    console.print("operating point: " + ", ".join(f"{shown(k)} = {v:g}"
                                                  for k, v in op["inputs"].items())
                  + f", u0 = {op['u']:.4g} m/s")
    t = Table(title="inputs")
    for col in ("input", "unit", "lower", "upper", "band", "rate /s", "description"):
        t.add_column(col)
    for v in doc["inputs"]:
        lim = doc["limits"][v["name"]]
        band = "" if lim["band"] is None else f"{lim['band'][0]:g}..{lim['band'][1]:g}"
        rate = "" if lim["rate_per_s"] is None else f"{lim['rate_per_s']:g}"
        t.add_row(shown(v["name"]), shown(v["unit"]), f"{lim['lower']:g}", f"{lim['upper']:g}",
                  band, rate, shown(v["description"]))
    console.print(t)
    o = Table(title="outputs (deviations from the reference)")
    for col in ("output", "unit", "description"):
        o.add_column(col)
    for v in doc["outputs"]:
        o.add_row(shown(v["name"]), shown(v["unit"]), shown(v["description"]))
    console.print(o)
    if doc["steady_speed"]:
        speeds = ", ".join(f"{shown(k)}: {v:.3f} m/s" if v is not None else f"{k}: n/a"
                           for k, v in doc["steady_speed"].items())
        console.print(f"steady speed: {speeds}")
    if "nomoto" in doc:
        n = doc["nomoto"]
        console.print(f"yaw (Nomoto, linearised): K = {n['K_per_s']:.4f} 1/s (K' = "
                      f"{n['K_nd']:.3f}), T1 = {n['T1_s']:.1f} s, T2 = {n['T2_s']:.2f} s, "
                      f"T3 = {n['T3_s']:.1f} s, T = {n['T_s']:.1f} s")
    derived = doc.get("derived_channels") or []
    c = Table(title="channels (defaults" + (f"; derived from step runs: {', '.join(derived)})"
                                             if derived else ")"))
    for col in ("channel", "stds", "periods [s]", "duration [s]", "observed", "input map"):
        c.add_column(col)
    for name, ch in doc["channels"].items():
        c.add_row(shown(name), ", ".join(f"{v:g}" for v in ch["stds"]),
                  ", ".join(f"{v:g}" for v in ch["periods_s"]), f"{ch['duration_s']:g}",
                  shown(ch["observed"]), shown(ch["input_map"]))
    console.print(c)
    p = Table(title="parameters")
    for col in ("name", "value", "unit", "source"):
        p.add_column(col)
    sources = doc.get("parameter_sources", {})
    for k, v in doc["parameters"].items():
        meta = sources.get(k, {})
        p.add_row(shown(k), f"{v:.6g}" if isinstance(v, int | float) else shown(v),
                  shown(meta.get("unit", "")), shown(meta.get("source", "")))
    console.print(p)
    for row in doc.get("stored_plants", []):
        console.print(f"stored: {shown(row['name'])} {row['hash']} ({row['trials']} trials, "
                      f"ref {shown(row['ref'] or '?')})")


def _list(out) -> dict:
    from lim.core.plant import built_in_plants, installed_plants

    built_in = built_in_plants()
    doc = {"plants": [{"name": name, "reference": ref, "built_in": name in built_in}
                      for name, ref in installed_plants().items()]}
    out.emit(doc, lambda d: [out.console.print(
        f"{shown(p['name'])}  {shown(p['reference'])}"
        + ("  (built in)" if p["built_in"] else "")) for p in d["plants"]])
    return doc


def _check(plant, out) -> dict:
    from lim.core.base.errors import BadInput
    from lim.core.plant import check_plant

    report = check_plant(plant, raise_on_failure=False)
    doc = report.to_dict()
    out.emit(doc, lambda d: _render_check(out.console, d))
    if not report.passed:
        first = report.failures[0]
        failed = ", ".join(r.check for r in report.failures)
        raise BadInput(f"{plant.name!r} fails {len(report.failures)} of "
                       f"{len(report.results)} conformance checks ({failed}); {first.check}: "
                       f"{first.detail}" + (f" ({first.fix})" if first.fix else ""),
                       param="plant", value=plant.name)
    return doc


def _render_check(console, doc: dict) -> None:
    from rich.table import Table

    t = Table(title=f"conformance of {shown(doc['plant'])}")
    for col in ("check", "result", "measured or wrong", "what to change"):
        t.add_column(col)
    for r in doc["results"]:
        t.add_row(shown(r["check"]), "pass" if r["passed"] else "[red]FAIL[/]",
                  shown(r["detail"]), shown(r["fix"]))
    console.print(t)
