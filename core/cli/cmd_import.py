"""``lim-core import``: measured trials from CSV, screened and stored like simulated ones."""

from __future__ import annotations

from lim.core.cli.common import counted, db_path, nonnegative_float, positive_float, shown


def add_parser(sub, parents) -> None:
    p = sub.add_parser("import", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="import measured trials from CSV",
                       description="Read measured trials (columns trial, t [s], one per plant "
                                   "input (the ship: n, delta [deg]), x, y [m], psi [deg]; or "
                                   "trial, t, d+input, and the plant's outputs with "
                                   "--deviations), validate them, compute deviations, screen "
                                   "and store them. Nothing from a file with an error is "
                                   "stored. The reference run (absolute files) is the "
                                   "trial's own mean velocity over ground over its first "
                                   "--u0-window seconds (or its --run-in), or --u0 along the "
                                   "initial heading; the measured speed must match --u0 (or "
                                   "the operating point's speed) within --speed-tolerance.")
    p.add_argument("file", metavar="FILE", help="the measured trials' CSV file (columns: "
                   "docs/storage.md, measured trials)")
    p.add_argument("--deviations", action="store_true",
                   help="the file holds deviations instead of absolute signals")
    p.add_argument("--criteria", metavar="FILE", help="screening criteria TOML")
    p.add_argument("--heading-tolerance", metavar="DEG", default=30.0,
                   type=positive_float,
                   help="largest median difference between heading and course over ground "
                        "(default 30 deg; raise it for noisy positions or a strong current)")
    p.add_argument("--u0", metavar="M/S", type=positive_float, default=None,
                   help="reference speed [m/s] along the initial heading (default: each "
                        "trial's measured mean velocity over ground at its start)")
    p.add_argument("--speed-tolerance", metavar="FRACTION", default=0.15,
                   type=positive_float,
                   help="largest relative difference between the measured speed and --u0 "
                        "(or the operating point's speed); default 0.15")
    p.add_argument("--u0-window", metavar="S", default=10.0, type=positive_float,
                   help="the measured speed is the mean over the first S seconds (straight "
                        "lines fitted to x and y; default 10)")
    p.add_argument("--run-in", metavar="S", default=0.0, type=nonnegative_float,
                   help="the first S seconds of every trial are a steady run at the operating "
                        "point (lim-core plan --run-in): the reference is measured over it, "
                        "then it is dropped (default 0: none)")
    p.add_argument("--position-noise", metavar="M", default=None,
                   type=nonnegative_float,
                   help="std of the position fixes' noise [m] for the heading check's course "
                        "window (default: estimated from the track's second differences; "
                        "1-Hz GPS with 1 m gives a 13-s window)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.plant import load_plant
    from lim.core.screening.screen import load_criteria, screen
    from lim.core.study.measured import read_measured_csv
    from lim.data import Store

    plant = load_plant(args.plant)
    config = load_criteria(args.criteria, plant.info())
    reference = None if args.deviations else (args.u0 if args.u0 is not None else "data")
    results = read_measured_csv(args.file, plant, deviations=args.deviations,
                                heading_tolerance_deg=args.heading_tolerance,
                                u0_mps=reference, speed_tolerance=args.speed_tolerance,
                                u0_window_s=args.u0_window, run_in_s=args.run_in,
                                position_noise_m=args.position_noise)
    verdicts = [screen(r, config) for r in results]
    with Store.open(db_path(args)) as store:
        store.plants.register(plant.info(), args.plant or "default")
        added = store.trials.add(results, verdicts, plant.name, plant.parameter_hash())
    doc = {"trial_ids": added.ids, "imported": added.n_inserted,
           "already_stored": added.n_skipped,
           "passed": [v.passed for v in verdicts],
           "reference": [r.meta.get("reference") for r in results]}
    out.emit(doc, stored=f"{counted(added.n_inserted, 'trial')} imported ({added.n_skipped} "
                         "stored already)",
             render=lambda d: out.console.print(
        f"{shown(args.file)}: {d['imported']} trials imported "
        f"({d['already_stored']} already stored), "
        f"ids {', '.join(map(str, d['trial_ids']))}; "
        f"{sum(d['passed'])} pass screening"))
    return doc
