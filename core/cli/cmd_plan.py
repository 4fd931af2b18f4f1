"""``lim-core plan``: the approved simulated trials of a channel as a test plan for the lake."""

from __future__ import annotations

from lim.core.cli.common import db_path, nonnegative_float, positive_float, record_id, shown


def add_parser(sub, parents) -> None:
    p = sub.add_parser("plan", parents=[parents["json"], parents["db"]],
                       help="export approved simulated trials as a test plan for the lake",
                       description="Write the input sequences of the approved simulated "
                                   "trials of a channel as a test plan (CSV or JSON, from the "
                                   "suffix): per trial, time [s], the absolute set point of "
                                   "every plant input, the expected (simulated) output "
                                   "deviations and their envelope (expected -/+ FRACTION x "
                                   "the trial's peak |expected deviation|). Only sequences "
                                   "that passed in simulation are sailed.")
    p.add_argument("--channel", required=True, help="the channel (an input of the plant, or "
                                                    "both)")
    p.add_argument("-o", "--output", metavar="FILE", default=None,
                   help="plan.csv or plan.json (default: plan-CHANNEL.csv)")
    p.add_argument("--format", choices=("csv", "json"), help="default: from the suffix")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    p.add_argument("--envelope", metavar="FRACTION", type=positive_float,
                   default=0.25, help="envelope half-width as a share of each trial's peak "
                                      "|expected deviation| (default 0.25)")
    p.add_argument("--dt", metavar="S", type=positive_float, default=None,
                   help="sample step of the plan [s] (a whole multiple of the trials' step; "
                        "default the trials' step)")
    p.add_argument("--campaign", metavar="ID", type=record_id, default=None,
                   help="only the trials of this campaign")
    p.add_argument("--run-in", metavar="S", type=nonnegative_float, default=0.0,
                   help="start every trial with S seconds at the operating point, a steady "
                        "run the import measures the reference on (lim-core import "
                        "--run-in S); default 0")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.base.output_file import check_output
    from lim.core.study.plan import build_plan, plan_format, write_plan
    from lim.data import Store

    output = args.output or f"plan-{args.channel}.{args.format or 'csv'}"
    fmt = plan_format(output, args.format)  # before the store is opened
    check_output(output, overwrite=args.force, protected=[db_path(args)])
    with Store.open(db_path(args), create=False) as store:
        plan = build_plan(store, args.channel, envelope_fraction=args.envelope,
                          dt_s=args.dt, campaign_id=args.campaign, run_in_s=args.run_in)
    path = write_plan(plan, output, fmt, overwrite=args.force, protected=[db_path(args)])
    doc = {"path": str(path), "format": fmt, "channel": plan.channel,
           "trial_ids": [t.trial_id for t in plan.trials], "dt_s": plan.dt_s,
           "samples": sum(t.t_s.size for t in plan.trials), "run_in_s": plan.run_in_s,
           "inputs": [i.name for i in plan.plant.inputs],
           "outputs": [o.name for o in plan.plant.outputs],
           "envelope": {"fraction": plan.envelope_fraction,
                        "definition": plan.envelope_definition}}
    out.emit(doc, stored=f"the plan in {path}", render=lambda d: out.console.print(
        f"test plan of channel {shown(d['channel'])}: {len(d['trial_ids'])} approved "
        f"simulated trials, {d['samples']} samples at {d['dt_s']:g} s, written to "
        f"{shown(d['path'])} ({d['format']})"))
    return doc
