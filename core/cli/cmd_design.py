"""``lim-core design --channel C``: the grid from the dynamics, swept and ranked.

A dry run by default: the trials live in memory and nothing is written. With ``--db PATH``
(given on the command line; ``$LIM_DB`` is not used here) the cells' trials are stored as a
campaign ``design C`` and can be reviewed and identified like a sweep's.
"""

from __future__ import annotations

from lim.core.cli.common import counted, float_list, positive_float, shown, step_for, whole_number
from lim.core.study.design_defaults import DESIGN_SEEDS, MIN_MODEL_TRIALS, MODEL_TRIALS


def add_parser(sub, parents) -> None:
    p = sub.add_parser("design", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="propose a channel's grid from its dynamics, sweep it, rank it",
                       description="Run the dynamics analysis of a channel, propose its grid "
                                   "(stds from the input's band or rate, change periods "
                                   "between the delay and the admissible bound: the latest "
                                   "switch that keeps every limited deviation within its "
                                   "limit), sweep the admissible cells with a few seeds and "
                                   "rank them by acceptance and by the model checks of the "
                                   "models they give, identified from the accepted trials "
                                   "as measured in the plant's design disturbance (the "
                                   "ship's wind gusts; --environment). Nothing is "
                                   "stored unless --db is given ($LIM_DB is not used).")
    p.add_argument("--channel", required=True, help="the channel (an input of the plant)")
    p.add_argument("--seeds", type=whole_number(1, 10_000), default=DESIGN_SEEDS,
                   help=f"seeds per cell, each simulated and screened: the acceptance "
                        f"(default {DESIGN_SEEDS})")
    p.add_argument("--model-trials", type=whole_number(MIN_MODEL_TRIALS, 1_000),
                   default=MODEL_TRIALS, metavar="N",
                   help=f"accepted trials (the first, in seed order) each cell's model is "
                        f"identified from (default {MODEL_TRIALS})")
    p.add_argument("--first-seed", type=whole_number(0, 2**62), default=0,
                   help="first seed of every cell's seeds (default 0)")
    p.add_argument("--std", type=float_list(strict=True), metavar="LIST",
                   help="stds to use instead of the proposed ones (input unit)")
    p.add_argument("--period", type=float_list(strict=True), metavar="LIST",
                   help="periods [s] to consider instead of the proposed ones; those below "
                        "the delay or above a std's bound are listed as rejected")
    p.add_argument("--duration", type=positive_float, metavar="SECONDS",
                   help="trial length (default: the channel's)")
    p.add_argument("--dt", type=positive_float, default=None, metavar="SECONDS",
                   help="simulation step (default: the plant's dt_s)")
    p.add_argument("--order", type=whole_number(1, 20),
                   help="rate order of the cells' models (default: the channel's, else 2)")
    p.add_argument("--signal", choices=("blwn", "rbs", "prbs"), default="blwn",
                   help="input kind of the swept trials (default blwn)")
    p.add_argument("--criteria", metavar="FILE", help="screening criteria TOML")
    p.add_argument("--environment", metavar="NAME",
                   help="disturbance the cells' models are identified in: calm or one of the "
                        "plant's environments (default: the plant's design environment, the "
                        "ship's gusts; acceptance and the check set stay calm)")
    p.add_argument("--top", type=whole_number(1, 10_000), default=15,
                   help="ranked cells shown (default 15; --json lists every cell)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.cli.progress import progress_bar
    from lim.core.plant import load_plant
    from lim.core.screening.screen import load_criteria
    from lim.core.study.design import design_channel, design_environment

    plant = load_plant(args.plant)
    args.dt = step_for(args, plant)  # --dt, else the plant's own step
    info = plant.info()
    info.check_channel(args.channel, combined=False)
    criteria = load_criteria(args.criteria, info)
    environment, _ = design_environment(plant, args.environment)
    options = dict(seeds=args.seeds, first_seed=args.first_seed,
                   model_trials=args.model_trials, stds=args.std,
                   periods_s=args.period, criteria=criteria, duration_s=args.duration,
                   dt_s=args.dt, order=args.order, signal=args.signal,
                   environment=environment, plant_ref=args.plant)
    if args.db is None:
        with progress_bar(f"design {args.channel}") as update:
            result = design_channel(plant, args.channel, progress=update, **options)
        doc = result.to_dict()
        doc["stored"] = False
    else:
        from lim.core.cli.common import db_path
        from lim.core.study.design import propose_grid
        from lim.core.study.sweep import new_campaign
        from lim.data import Store

        path = db_path(args)
        # every setting checked (and the analysis run) before the database is touched
        propose_grid(plant, args.channel, args.std, args.period, criteria, args.duration,
                     args.dt)
        settings = {"design": {k: v for k, v in options.items() if k not in ("criteria",)}}
        with Store.open(path) as store, new_campaign(store, f"design {args.channel}", settings,
                                                     plant.name, plant.parameter_hash()
                                                     ) as campaign:
            with progress_bar(f"design {args.channel}") as update:
                result = design_channel(plant, args.channel, sink=store,
                                        campaign_id=campaign, progress=update, **options)
        doc = result.to_dict()
        doc["stored"] = True
        doc["campaign_id"] = campaign
    doc["unit"] = info.input(args.channel).unit
    stored = (f"{counted(len(doc['stored_ids']), 'trial')} in campaign {doc['campaign_id']}"
              if doc["stored"] else None)
    out.emit(doc, lambda d: _render(out.console, d, args.top), stored=stored)
    return doc


def _render(console, doc: dict, top: int) -> None:
    from rich.table import Table

    g = doc["grid"]
    unit = doc["unit"]
    ch = shown(doc["channel"])
    console.print(f"[bold]channel {ch}[/]: delay {g['delay_s']:g} s, settling "
                  f"{g['settling_s']:g} s; reference std {g['reference_std']:g} "
                  f"{shown('[' + unit + ']')} (from the input's {g['reference_rule']}); "
                  f"{g['duration_s']:g}-s trials")
    bounds = Table(title="admissible change period per std (latest switch within the limits)")
    for col in ("std", "shortest [s]", "longest [s]", "limited by", "held step leaves [s]"):
        bounds.add_column(col, justify="right")
    for b in g["bounds"]:
        longest = "not reached" if b["bound_s"] is None else f"{b['bound_s']:g}"
        by = "" if b["output"] is None else f"{shown(b['output'])} {b['limit']:g}"
        held = "" if b["held_s"] is None else f"{b['held_s']:g}"
        bounds.add_row(f"{b['std']:g}", f"{g['delay_s']:g}", longest, by, held)
    console.print(bounds)
    console.print(f"proposed grid: std {', '.join(f'{s:g}' for s in g['stds'])}; periods "
                  f"{', '.join(f'{p:g}' for p in g['periods_s'])} s; default grid periods "
                  f"{', '.join(f'{p:g}' for p in g['default_periods_s']) or 'none'} s")
    cells = doc["cells"]
    ranked = [c for c in cells if c["rank"] is not None]
    outs = _outputs(ranked)
    table = Table(title=f"cells ranked by acceptance x from-rest fit ({doc['seeds']} seeds a "
                        f"cell, models from {doc['model_trials']} accepted trials)",
                  caption=f"acc: accepted/trials, 95 %: its Wilson interval [%]; rest, "
                          f"{_horizon(ranked)}: fits [%] of {'/'.join(outs) or '-'} from rest "
                          f"and {_horizon(ranked)} ahead on {doc['check_trials']} accepted "
                          f"trials of other seeds (calm) of models identified "
                          f"{_where(doc['environment'])}; step: worst held-step error [%]")
    for col in ("#", "std", "T (s)", "acc", "95 %", "rest", _horizon(ranked), "step",
                "score"):
        table.add_column(col, justify="right", no_wrap=True)
    for c in ranked[:top]:
        m = c["model"] or {}
        table.add_row(str(c["rank"]), f"{c['std']:g}", f"{c['period_s']:g}",
                      f"{c['accepted']}/{c['trials']}",
                      f"{100 * c['wilson'][0]:.0f}-{100 * c['wilson'][1]:.0f}",
                      _fits(m.get("from_rest"), outs), _fits(m.get("kstep"), outs),
                      _num(m.get("worst_step_error_pct")), f"{c['score']:.3f}")
    console.print(table)
    if len(ranked) > top:
        console.print(f"... {len(ranked) - top} more ranked cells (--top, --json)")
    below = sorted({c["period_s"] for c in cells if not c["admissible"]
                    and c["period_s"] < g["delay_s"]})
    if below:
        console.print(f"rejected, below the delay {g['delay_s']:g} s: periods "
                      f"{', '.join(f'{p:g}' for p in below)} s")
    for std in g["stds"]:
        rest = [c for c in cells if not c["admissible"] and c["std"] == std
                and c["period_s"] >= g["delay_s"]]
        if rest:
            periods = ", ".join(f"{c['period_s']:g}" for c in rest)
            console.print(f"rejected at std {std:g}: periods {periods} s: "
                          f"{shown(rest[0]['reason'])}")
    stored = (f"stored {len(doc['stored_ids'])} trials in campaign {doc['campaign_id']}"
              if doc["stored"] else "nothing stored (give --db to keep the trials)")
    console.print(f"{stored}; {doc['elapsed_s']:.1f} s")


def _where(environment: str) -> str:
    return "on the calm plant" if environment == "calm" else f"in {shown(environment)}"


def _horizon(ranked) -> str:
    for c in ranked:
        h = (c["model"] or {}).get("kstep_horizon_s")
        if h:
            return f"{h:g} s"
    return "60 s"


def _outputs(ranked) -> list[str]:
    for c in ranked:
        if c["model"]:
            return [shown(o) for o, v in c["model"]["from_rest"].items() if v is not None]
    return []


def _fits(values: dict | None, outs: list[str]) -> str:
    if not values:
        return ""
    return "/".join(f"{v:.1f}" for v in values.values() if v is not None)


def _num(v) -> str:
    return "" if v is None else f"{v:.1f}"
