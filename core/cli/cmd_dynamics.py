"""``lim-core dynamics --channel C``: step analysis, delay, settling, admissible periods."""

from __future__ import annotations

from lim.core.cli.common import float_list, positive_float, shown, step_for


def add_parser(sub, parents) -> None:
    p = sub.add_parser("dynamics", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="step analysis of a channel: delay, settling, change periods",
                       description="Step the channel's input from the operating point by its "
                                   "typical deviation (the plant's declaration, else a "
                                   "quarter of its band's room), observe the derivative of "
                                   "the most sensitive deviation, and give the admissible change "
                                   "period per std: not shorter than the delay, not longer "
                                   "than a held step keeps the constrained deviation within "
                                   "its limit. With --db and no --plant: the database's plant.")
    p.add_argument("--channel", required=True, help="the channel (an input of the plant)")
    p.add_argument("--std", type=float_list(strict=True), metavar="LIST",
                   help="stds to bound, comma-separated (default: the channel's grid)")
    p.add_argument("--step", type=positive_float,
                   help="typical deviation to step by (default: the channel's)")
    p.add_argument("--duration", type=positive_float, metavar="SECONDS",
                   help="length of each step run (default: the channel's)")
    p.add_argument("--dt", type=positive_float, default=None, metavar="SECONDS",
                   help="simulation step (default: the plant's dt_s)")
    p.add_argument("--criteria", metavar="FILE",
                   help="screening criteria TOML giving the deviation limits (default: "
                        "the paper's)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.cli.common import plant_for
    from lim.core.screening.screen import load_criteria
    from lim.core.study.dynamics import analyse_dynamics

    plant = plant_for(args)
    args.dt = step_for(args, plant)  # --dt, else the plant's own step
    result = analyse_dynamics(plant, args.channel, args.std,
                              load_criteria(args.criteria, plant.info()), args.step,
                              args.duration, args.dt)
    doc = result.to_dict()
    out.emit(doc, lambda d: _render(out.console, d))
    return doc


def _render(console, doc: dict) -> None:
    from rich.table import Table

    unit = doc["derivative_unit"]
    console.print(f"[bold]channel {doc['channel']}[/]: steps {doc['steps'][0]:+g} and "
                  f"{doc['steps'][1]:+g}, observed d({doc['observed']})/dt in {unit}")
    console.print(f"delay {doc['delay_s']:.1f} s (derivative above {doc['band']:.0%} of its "
                  f"final value), settling {doc['settling_s']:.1f} s (95 %), final "
                  f"derivative {doc['final_derivative'][0]:+.4g} / "
                  f"{doc['final_derivative'][1]:+.4g} {unit}")
    limit = "none" if doc["limit"] is None else f"{doc['limit']:g}"
    t = Table(title=f"change period, {doc['constrained']} limit {limit}")
    for col in ("std", "min period [s]", "max period [s]"):
        t.add_column(col, justify="right")
    for b in doc["period_bounds"]:
        longest = "not reached" if b["max_period_s"] is None else f"{b['max_period_s']:.1f}"
        t.add_row(f"{b['std']:g}", f"{b['min_period_s']:.1f}", longest)
    console.print(t)
    for note in doc["notes"]:
        console.print(f"[yellow]note:[/] {shown(note)}")
