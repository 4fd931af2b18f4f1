"""``lim-core plant``: describe the plant (inputs, operating point, limits, parameters)."""

from __future__ import annotations

STEADY_SET_POINTS = (6.0, 7.0, 8.0)
"""Set points of ``n`` whose steady speed is reported (the paper's slow..full ahead)."""


def add_parser(sub, parents) -> None:
    p = sub.add_parser("plant", parents=[parents["json"], parents["plant"]],
                       help="describe the plant",
                       description="Describe the plant: inputs, states, operating point, "
                                   "actuator limits, steady speeds and parameters.")
    p.set_defaults(handler=run)


def describe(plant) -> dict:
    """The JSON document of ``lim-core plant`` for any plant."""
    op = plant.operating_point
    doc = plant.describe()
    doc["operating_point"] = {"n": op.inputs.get("n"), "delta_deg": op.inputs.get("delta"),
                              "u": op.speed_mps, "inputs": dict(op.inputs)}
    doc["limits"] = {v.name: {"lower": float(lo), "upper": float(hi), "unit": v.unit}
                     for v, lo, hi in zip(plant.inputs, plant.input_lower, plant.input_upper,
                                          strict=True)}
    steady = getattr(plant, "steady_speed", None)
    doc["steady_speed"] = {f"{n:g}": (steady(n) if steady else None)
                           for n in STEADY_SET_POINTS}
    doc.setdefault("parameters", plant.parameters())
    return doc


def run(args, out) -> dict:
    from lim.core.plant import load_plant

    doc = describe(load_plant(args.plant))
    out.emit(doc, lambda d: _render(out.console, d))
    return doc


def _render(console, doc: dict) -> None:
    from rich.table import Table

    op = doc["operating_point"]
    console.print(f"[bold]{doc['name']}[/]  parameter hash {doc['parameter_hash']}")
    console.print("operating point: " + ", ".join(f"{k} = {v:g}" for k, v in op["inputs"].items())
                  + f", u0 = {op['u']:.4g} m/s")
    t = Table(title="inputs")
    for col in ("input", "unit", "lower", "upper", "description"):
        t.add_column(col)
    for v in doc["inputs"]:
        lim = doc["limits"][v["name"]]
        t.add_row(v["name"], v["unit"], f"{lim['lower']:g}", f"{lim['upper']:g}",
                  v["description"])
    console.print(t)
    speeds = ", ".join(f"n = {k}: {v:.3f} m/s" if v is not None else f"n = {k}: n/a"
                       for k, v in doc["steady_speed"].items())
    console.print(f"steady speed: {speeds}")
    if "nomoto" in doc:
        n = doc["nomoto"]
        console.print(f"yaw (Nomoto, linearised): K = {n['K_per_s']:.4f} 1/s (K' = "
                      f"{n['K_nd']:.3f}), T1 = {n['T1_s']:.1f} s, T2 = {n['T2_s']:.2f} s, "
                      f"T3 = {n['T3_s']:.1f} s, T = {n['T_s']:.1f} s")
    p = Table(title="parameters")
    for col in ("name", "value", "unit", "source"):
        p.add_column(col)
    sources = doc.get("parameter_sources", {})
    for k, v in doc["parameters"].items():
        meta = sources.get(k, {})
        p.add_row(k, f"{v:.6g}" if isinstance(v, int | float) else str(v),
                  meta.get("unit", ""), meta.get("source", ""))
    console.print(p)
