"""``lim-core dynamics --channel C``: step analysis, delay, settling, admissible periods."""

from __future__ import annotations

from lim.core.cli.common import float_list, positive_float


def add_parser(sub, parents) -> None:
    p = sub.add_parser("dynamics", parents=[parents["json"], parents["plant"]],
                       help="step analysis of a channel: delay, settling, change periods",
                       description="Step the channel's input from the operating point by its "
                                   "typical deviation (n: +-1, delta: +-2 deg), observe the "
                                   "derivative of d(dx)/dt (n) or the yaw rate (delta), and "
                                   "give the admissible change period per std: not shorter "
                                   "than the delay, not longer than a held step keeps the "
                                   "constrained deviation (dx, dpsi) within its limit.")
    p.add_argument("--channel", required=True, choices=("n", "delta"))
    p.add_argument("--std", type=float_list("--std", strict=True), metavar="LIST",
                   help="stds to bound, comma-separated (default n: 0.6,0.8,1; "
                        "delta: 1.5,2,5)")
    p.add_argument("--step", type=positive_float("--step"),
                   help="typical deviation to step by (default n: 1, delta: 2 deg)")
    p.add_argument("--duration", type=positive_float("--duration"), metavar="SECONDS",
                   help="length of each step run (default n: 600 s, delta: 300 s)")
    p.add_argument("--dt", type=positive_float("--dt"), default=0.1, metavar="SECONDS",
                   help="simulation step (default 0.1 s)")
    p.add_argument("--criteria", metavar="FILE",
                   help="screening criteria TOML giving the deviation limits (default: "
                        "the paper's)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.dynamics import analyse_dynamics
    from lim.core.plant import load_plant
    from lim.core.screening import load_criteria

    result = analyse_dynamics(load_plant(args.plant), args.channel, args.std,
                              load_criteria(args.criteria), args.step, args.duration, args.dt)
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
    t = Table(title=f"change period, {doc['constrained']} limit {doc['limit']:g}")
    for col in ("std", "min period [s]", "max period [s]"):
        t.add_column(col, justify="right")
    for b in doc["period_bounds"]:
        longest = "not reached" if b["max_period_s"] is None else f"{b['max_period_s']:.1f}"
        t.add_row(f"{b['std']:g}", f"{b['min_period_s']:.1f}", longest)
    console.print(t)
