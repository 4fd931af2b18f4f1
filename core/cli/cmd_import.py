"""``lim-core import``: measured trials from CSV, screened and stored like simulated ones."""

from __future__ import annotations

from lim.core.cli.common import db_path, positive_float, shown


def add_parser(sub, parents) -> None:
    p = sub.add_parser("import", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="import measured trials from CSV",
                       description="Read measured trials (columns trial, t [s], one per plant "
                                   "input (the ship: n, delta [deg]), x, y [m], psi [deg]; or "
                                   "trial, t, d+input, and the plant's outputs with "
                                   "--deviations), validate them, compute deviations, screen "
                                   "and store them. Nothing from a file with an error is "
                                   "stored.")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--deviations", action="store_true",
                   help="the file holds deviations instead of absolute signals")
    p.add_argument("--criteria", metavar="FILE", help="screening criteria TOML")
    p.add_argument("--heading-tolerance", metavar="DEG", default=30.0,
                   type=positive_float("--heading-tolerance"),
                   help="largest median difference between heading and course over ground "
                        "(default 30 deg; raise it for noisy positions or a strong current)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.measured import read_measured_csv
    from lim.core.plant import load_plant
    from lim.core.screening import load_criteria, screen
    from lim.data import Store

    plant = load_plant(args.plant)
    config = load_criteria(args.criteria, plant.info())
    results = read_measured_csv(args.file, plant, deviations=args.deviations,
                                heading_tolerance_deg=args.heading_tolerance)
    verdicts = [screen(r, config) for r in results]
    with Store.open(db_path(args)) as store:
        store.register_plant(plant.info(), args.plant or "default")
        added = store.add_trials(results, verdicts, plant.name, plant.parameter_hash())
    doc = {"trial_ids": added.ids, "imported": added.n_inserted,
           "already_stored": added.n_skipped,
           "passed": [v.passed for v in verdicts]}
    out.emit(doc, lambda d: out.console.print(
        f"{shown(args.file)}: {d['imported']} trials imported "
        f"({d['already_stored']} already stored), "
        f"ids {', '.join(map(str, d['trial_ids']))}; "
        f"{sum(d['passed'])} pass screening"))
    return doc
