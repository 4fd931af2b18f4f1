"""``lim-core sweep``: a grid std x period x seeds on one channel, stored and screened; or,
with ``--channel both``, combined trials (every input at once, each its own design:
``--std n=0.8,delta=2 --period n=20,delta=2``), the batch's validation trials."""

from __future__ import annotations

import argparse

from lim.core.cli.common import (
    check_periods,
    counted,
    db_path,
    float_list,
    positive_float,
    shown,
    step_for,
)


def add_parser(sub, parents) -> None:
    p = sub.add_parser("sweep", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="simulate, screen and store a grid of trials (resumable)",
                       description="Simulate, screen and store every trial of the grid std x "
                                   "period x seeds on one channel. Trials already stored are "
                                   "skipped, so rerunning a sweep completes it.")
    p.add_argument("--channel", required=True,
                   help="the input varied (a channel of the plant, e.g. n or delta), or both: "
                        "every input at once (combined trials)")
    p.add_argument("--std", required=True, type=_values(),
                   help="standard deviations, comma separated, in the input's unit; with "
                        "--channel both one per input: n=0.8,delta=2")
    p.add_argument("--period", required=True, type=_values(),
                   help="change periods [s], comma separated; with --channel both one per "
                        "input: n=20,delta=2")
    p.add_argument("--seeds", required=True, type=_count(), help="seeds per cell")
    p.add_argument("--first-seed", type=_count(0), default=0,
                   help="first seed of every cell's seeds (default 0)")
    p.add_argument("--duration", type=positive_float,
                   help="trial duration [s] (default: the channel's, see lim-core plant)")
    p.add_argument("--dt", type=positive_float, default=None,
                   help="simulation step [s] (default: the plant's dt_s)")
    p.add_argument("--signal", choices=("blwn", "rbs", "prbs"), default="blwn",
                   help="input kind of the swept trials (default blwn)")
    p.add_argument("--criteria", metavar="FILE", help="screening criteria TOML")
    p.add_argument("--workers", type=_count(1, 256), default=1,
                   help="local worker processes (default 1: this process)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask distributed scheduler (needs pip install 'ship-lim[cluster]')")
    p.add_argument("--worker-timeout", metavar="S", type=positive_float, default=None,
                   help="with --scheduler: how long to wait for a live Dask worker before "
                        "giving up, nothing stored (default 30 s)")
    p.add_argument("--batch-size", type=_count(), default=64,
                   help="trials simulated and stored per transaction (default 64)")
    p.add_argument("--strict", action="store_true",
                   help="refuse (exit 2, nothing stored) a period below the channel's delay "
                        "or above a std's admissible bound (default: warn on stderr)")
    p.set_defaults(handler=run)


def _count(minimum: int = 1, maximum: int = 2**63 - 1):
    """argparse type: a whole number within ``minimum .. maximum`` (argparse names the
    option in the message)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
        if not minimum <= v <= maximum:
            raise argparse.ArgumentTypeError(f"must be from {minimum} to {maximum}, got {v}")
        return v
    return parse


def _values():
    """argparse type: comma-separated floats > 0 (``0.6,0.8``), or one per input
    (``n=0.8,delta=2``: a dict)."""
    plain = float_list(0.0, strict=True)

    def parse(text: str):
        if "=" not in text:
            return plain(text)
        out = {}
        for item in text.replace(";", ",").split(","):
            name, sep, value = item.partition("=")
            if not sep or not name.strip():
                raise argparse.ArgumentTypeError(f"expected input=value, got {item.strip()!r}")
            if name.strip() in out:
                raise argparse.ArgumentTypeError(f"{name.strip()!r} given twice")
            out[name.strip()] = plain(value)[0]
        return out
    return parse


def _combined_grid(args, info):
    """The combined trials of ``--channel both``: one std and period per input, every
    input (``param`` ``stds`` / ``periods_s`` names what is missing)."""
    from lim.core.base.errors import BadInput
    from lim.core.study.sweep import CombinedGrid

    names = list(info.input_names)
    comb = info.combined
    for given, param, declared in ((args.std, "stds", comb.stds if comb else {}),
                                   (args.period, "periods_s", comb.periods_s if comb else {})):
        if not isinstance(given, dict):
            example = ",".join(f"{n}={declared.get(n, 1.0):g}" for n in names)
            raise BadInput(f"combined trials take one value per input, e.g. {example} (the "
                           "plant's combined design)", param=param, value=given)
        unknown = [k for k in given if k not in names]
        if unknown:
            raise BadInput(f"no input {unknown[0]!r} (inputs: {', '.join(names)})",
                           param=param, value=unknown[0])
        missing = [k for k in names if k not in given]
        if missing:
            raise BadInput(f"give every input's value; {', '.join(missing)} missing",
                           param=param, value=given)
    duration = args.duration
    if duration is None:
        duration = info.combined.duration_s if info.combined else 200.0
    return CombinedGrid({n: args.std[n] for n in names}, {n: args.period[n] for n in names},
                        args.seeds, duration, args.dt, args.signal, args.first_seed)


def run(args, out) -> dict:
    from lim.core.base.errors import BadInput
    from lim.core.base.names import COMBINED
    from lim.core.base.resources import check_sweep
    from lim.core.cli.progress import progress_bar
    from lim.core.plant import load_plant
    from lim.core.screening.screen import load_criteria
    from lim.core.sim.simulate import check_designs
    from lim.core.study.sweep import (
        DASK_WORKER_TIMEOUT_S,
        SweepGrid,
        acceptance_map,
        check_scheduler,
        new_campaign,
        run_sweep,
    )
    from lim.data import Store

    # every setting is checked before the database or a campaign exists
    plant = load_plant(args.plant)
    args.dt = step_for(args, plant)  # --dt, else the plant's own step
    info = plant.info()
    info.check_channel(args.channel, combined=True)
    combined = args.channel == COMBINED
    if combined:
        grid = _combined_grid(args, info)
        duration = grid.duration_s
    else:
        for given, param in ((args.std, "stds"), (args.period, "periods_s")):
            if isinstance(given, dict):
                raise BadInput(f"input=value lists are for --channel {COMBINED} only; give "
                               "values for the channel's input", param=param)
        duration = (info.channel(args.channel).duration_s if args.duration is None
                    else args.duration)
        grid = SweepGrid(args.channel, tuple(args.std), tuple(args.period), args.seeds,
                         duration, args.dt, args.signal, args.first_seed)
    criteria = load_criteria(args.criteria, info)
    worker_timeout_s = args.worker_timeout or DASK_WORKER_TIMEOUT_S
    db = db_path(args)
    n_trials = grid.seeds if combined else len(grid.stds) * len(grid.periods_s) * grid.seeds
    check_sweep(n_trials, int(round(duration / args.dt)) + 1, len(plant.inputs), db_path=db,
                what=f"--std x --period x --seeds {grid.seeds} at --duration {duration:g} s")
    specs = grid.specs()  # validates durations, periods and dt before the store is touched
    check_designs(info, specs)  # and the stds against the actuator ranges
    # each input's period against its own channel's dynamics, as a channel sweep's
    per_input = ([(i, [grid.stds[i]], [grid.periods_s[i]]) for i in grid.stds
                  if i in info.channels] if combined else [(args.channel, args.std,
                                                            args.period)])
    warnings = [w for ch, stds, periods in per_input
                for w in check_periods("sweep", plant, ch, stds, periods, criteria, args.dt,
                                       args.strict, "periods_s")]
    if args.scheduler:  # last, as it waits for a worker: the address, and a live worker
        check_scheduler(args.scheduler, worker_timeout_s=worker_timeout_s)
    with Store.open(db) as store, new_campaign(store, f"sweep {args.channel}",
                                               grid.settings(), plant.name,
                                               plant.parameter_hash()) as campaign:
        with progress_bar(f"sweep {args.channel}") as update:
            report = run_sweep(specs, store, plant_ref=args.plant, criteria_path=args.criteria,
                               campaign_id=campaign, batch_size=args.batch_size,
                               workers=args.workers, scheduler=args.scheduler,
                               worker_timeout_s=worker_timeout_s, progress=update)
        keys = {s.key(plant.parameter_hash()) for s in specs}
        rows = [r for r in store.trials.list(channel=args.channel) if r["key"] in keys]
    doc = {"campaign_id": campaign, "cells": [c.to_dict() for c in acceptance_map(rows)],
           "simulated": report.simulated, "skipped": report.skipped, "failed": report.failed,
           "elapsed_s": report.elapsed_s, "warnings": warnings}
    out.emit(doc, lambda d: render_cells(out.console, d),
             stored=f"campaign {campaign}: {counted(report.simulated, 'trial')} simulated "
                    f"({report.skipped} stored already)")
    return doc


def render_cells(console, doc: dict) -> None:
    """The acceptance map as a table: one row per std, one column per period."""
    from rich.table import Table

    cells = doc["cells"]
    for channel in sorted({c["channel"] for c in cells}):
        mine = [c for c in cells if c["channel"] == channel]
        periods = sorted({c["period_s"] for c in mine})
        table = Table(title=f"acceptance, channel {shown(channel)} (accepted/trials)")
        table.add_column("std")
        for p in periods:
            table.add_column(f"{p:g} s", justify="right")
        for std in sorted({c["std"] for c in mine}):
            row = {c["period_s"]: c for c in mine if c["std"] == std}
            table.add_row(f"{std:g}", *(_cell(row.get(p)) for p in periods))
        console.print(table)
    if "simulated" in doc:
        console.print(f"simulated {doc['simulated']}, skipped {doc['skipped']} already stored, "
                      f"failed {doc['failed']}, {doc['elapsed_s']:.1f} s")


def _cell(c: dict | None) -> str:
    if c is None:
        return ""
    pct = 100 * c["acceptance"]
    colour = "green" if pct >= 50 else "yellow" if pct >= 5 else "red"
    return f"[{colour}]{pct:5.1f} %[/] ({c['accepted']}/{c['trials']})"
