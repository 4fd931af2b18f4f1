"""``lim-core simulate``: one trial on one channel, screened, stored, and its summary.

``run`` is a pipeline of small steps: spec -> simulate -> screen -> store -> summary -> save.
"""

from __future__ import annotations

import argparse

from lim.core.base.trial import SIGNAL_KINDS
from lim.core.cli.common import nonnegative_float, positive_float, shown, step_for


def add_parser(sub, parents) -> None:
    p = sub.add_parser("simulate", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="simulate, screen and store one trial",
                       description="Simulate one trial on a channel of the plant (one input "
                                   "varied), screen it against the criteria, store it, and "
                                   "print its summary: verdict per criterion, max |.| and "
                                   "final value of each of the plant's output deviations, and "
                                   "whether the input was clipped. The same trial (plant, "
                                   "design, seed) is stored once.")
    p.add_argument("--channel", required=True,
                   help="the input varied (a channel of the plant: lim-core plant lists "
                        "them)")
    p.add_argument("--std", required=True, type=nonnegative_float,
                   help="std of the input deviation (blwn) or its amplitude (rbs/prbs)")
    p.add_argument("--period", required=True, type=positive_float,
                   help="change period [s]")
    p.add_argument("--seed", required=True, type=_seed, help="seed of the input sequence")
    p.add_argument("--duration", type=positive_float,
                   help="trial length [s] (default: the channel's, see lim-core plant)")
    p.add_argument("--dt", type=positive_float, default=None,
                   help="step [s] (default: the plant's dt_s)")
    p.add_argument("--signal", default="blwn", help=f"one of {', '.join(SIGNAL_KINDS)}")
    p.add_argument("--criteria", metavar="FILE", help="screening criteria TOML")
    p.add_argument("--no-store", action="store_true", help="screen but do not store the trial")
    p.add_argument("--out", metavar="FILE.npz", help="also write the signals to this file")
    p.add_argument("--force", action="store_true", help="replace the --out file if it exists")
    p.set_defaults(handler=run)


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def build_spec(args, plant):
    """The TrialSpec of the command line (BadInput names the bad option)."""
    from lim.core.base.errors import BadInput
    from lim.core.base.trial import TrialSpec

    info = plant.info()
    info.check_channel(args.channel, combined=False)
    if args.signal not in SIGNAL_KINDS:
        raise BadInput(f"expected one of {', '.join(SIGNAL_KINDS)}, got {args.signal!r}",
                       param="kind", value=args.signal)
    duration = (args.duration if args.duration is not None
                else info.channel(args.channel).duration_s)
    return TrialSpec.single(args.channel, args.std, args.period, args.seed, duration, args.dt,
                            kind=args.signal)


def summarize(result, info) -> dict:
    """Max |.| and final value of each deviation, clipping and status of one trial."""
    import numpy as np

    names, units = info.output_names, info.output_units
    dev = result.dy
    finite = np.isfinite(dev).all(axis=1)
    last = dev[finite][-1] if finite.any() else np.full(3, np.nan)
    with np.errstate(invalid="ignore"):
        peak = np.nanmax(np.abs(dev), axis=0) if finite.any() else np.full(3, np.nan)
    return {
        "max_abs": {n: float(v) for n, v in zip(names, peak, strict=True)},
        "final": {n: float(v) for n, v in zip(names, last, strict=True)},
        "units": dict(zip(names, units, strict=True)),
        "clipped": result.clipped,
        "clipped_fraction": result.clipped_fraction,
        "status": result.status,
        "reason": result.reason,
    }


def save_npz(path: str, plant, result) -> str:
    """Write t_s, du, dy and the spec (JSON) of a trial to ``path``, atomically."""
    import json

    import numpy as np

    from lim.core.base.output_file import write_atomic

    write_atomic(path, lambda f: np.savez_compressed(
        f, t_s=result.t_s, du=result.du, dy=result.dy,
        input_names=np.array(plant.input_names),
        output_names=np.array(plant.info().output_names),
        spec=json.dumps(result.spec.to_dict()), plant=plant.name,
        plant_hash=plant.parameter_hash(), status=result.status, reason=result.reason or ""))
    return path


def store_trial(args, plant, result, verdict) -> tuple[int, bool]:
    """Store the trial (once per key); returns its id and whether it was new."""
    from lim.core.cli.common import db_path
    from lim.data import Store

    with Store.open(db_path(args)) as store:
        store.plants.register(plant.info(), args.plant or "default")
        added = store.trials.add([result], [verdict], plant.name, plant.parameter_hash())
    return added.ids[0], added.inserted[0]


def run(args, out) -> dict:
    from lim.core.base.output_file import check_output
    from lim.core.base.resources import check_sweep
    from lim.core.cli.common import db_path
    from lim.core.plant import load_plant
    from lim.core.screening.screen import load_criteria, screen
    from lim.core.sim.simulate import simulate_trials

    plant = load_plant(args.plant)
    args.dt = step_for(args, plant)  # --dt, else the plant's own step
    spec = build_spec(args, plant)
    config = load_criteria(args.criteria, plant.info())
    if args.out:  # before anything is simulated or stored
        check_output(args.out, overwrite=args.force, protected=[db_path(args)], param="out")
    check_sweep(1, spec.n_steps + 1, len(plant.inputs),
                db_path=None if args.no_store else db_path(args),
                what=f"{spec.duration_s:g} s", param="duration_s")
    result = simulate_trials(plant, [spec])[0]
    verdict = screen(result, config)
    trial_id, new = (None, False) if args.no_store else store_trial(args, plant, result, verdict)
    doc = {"trial_id": trial_id, "stored": new, "passed": verdict.passed,
           "criteria": [{"name": c.name, "value": c.value, "limit": c.limit,
                         "passed": c.passed, "unit": c.unit} for c in verdict.criteria],
           "screening_failure": verdict.failure,
           "plant": plant.name, "plant_hash": plant.parameter_hash(),
           "trial_key": spec.key(plant.parameter_hash()), "channel": spec.channel,
           "signal": spec.designs[0].kind, "std": spec.std, "period_s": spec.period_s,
           "seed": spec.seed, "duration_s": spec.duration_s, "dt_s": spec.dt_s,
           **summarize(result, plant.info())}
    if args.out:
        doc["out"] = save_npz(args.out, plant, result)
    out.emit(doc, lambda d: _render(out.console, d), stored=_stored(doc))
    return doc


def _stored(doc: dict) -> str | None:
    """What a simulation stored: its new trial, its signals' file (None: nothing)."""
    parts = [f"trial {doc['trial_id']}"] if doc["stored"] else []
    if doc.get("out"):
        parts.append(f"the signals in {doc['out']}")
    return " and ".join(parts) or None


def _render(console, doc: dict) -> None:
    from rich.table import Table

    console.print(f"[bold]{shown(doc['plant'])}[/] channel {doc['channel']}: {doc['signal']} std "
                  f"{doc['std']:g}, period {doc['period_s']:g} s, seed {doc['seed']}, "
                  f"{doc['duration_s']:g} s at dt {doc['dt_s']:g} s")
    t = Table()
    for col in ("deviation", "unit", "max |.|", "final"):
        t.add_column(col)
    for name in doc["units"]:
        t.add_row(name, doc["units"][name], f"{doc['max_abs'][name]:.4g}",
                  f"{doc['final'][name]:.4g}")
    console.print(t)
    clip = (f"[yellow]clipped at the actuator limits in {100 * doc['clipped_fraction']:.1f} % "
            "of samples[/]" if doc["clipped"] else "input not clipped")
    console.print(clip)
    if doc["status"] == "ok":
        console.print("status: [green]ok[/]")
    else:
        console.print(f"status: [red]failed[/]: {shown(doc['reason'])}")
    crit = Table(title="screening")
    for col in ("", "criterion", "value", "limit"):
        crit.add_column(col)
    for c in doc["criteria"]:
        mark = "[green]✔[/]" if c["passed"] else "[red]✘[/]"
        value = "" if c["value"] is None else f"{c['value']:.4g} {c['unit']}"
        crit.add_row(mark, c["name"], value, c["limit"])
    console.print(crit)
    verdict = "[green]passed[/]" if doc["passed"] else "[red]failed[/]"
    where = (f"stored as trial {doc['trial_id']}" if doc["stored"] else
             f"already stored as trial {doc['trial_id']}" if doc["trial_id"] else "not stored")
    console.print(f"verdict: {verdict}; {where}")
    if doc.get("out"):
        console.print(f"signals written to {shown(doc['out'])}")
