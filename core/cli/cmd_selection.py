"""``lim-core selection``: does selection help? Models from approved, random, rejected trials."""

from __future__ import annotations

import argparse

from lim.core.cli.common import whole_number


def _int_list(text: str) -> list[int]:
    try:
        values = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not whole numbers: {text!r}") from None
    if not values or any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"give first seeds >= 0, got {text!r}")
    return values


def _name_list(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"give at least one name, got {text!r}")
    return names


def add_parser(sub, parents) -> None:
    p = sub.add_parser("selection", parents=[parents["json"], parents["plant"]],
                       help="compare models from approved, random and rejected trials",
                       description="Per seed block and environment: run the campaign's sweep, "
                                   "screen it, hold out one in 5 approved trials (by content key), "
                                   "identify each channel from the approved trials, from as many "
                                   "random ones and from as many rejected ones, and print "
                                   "the model checks of each (held-out approved trials, an "
                                   "independent unscreened sweep, the merged model on the "
                                   "combined trials), per identification method. Nothing is "
                                   "stored.")
    p.add_argument("--config", metavar="FILE", help="batch TOML settings (grid, seeds, ...)")
    p.add_argument("--blocks", type=_int_list, default=[7000, 14000, 21000], metavar="LIST",
                   help="first seeds of the seed blocks (default 7000,14000,21000)")
    p.add_argument("--env", default="calm", metavar="LIST",
                   help="environments, comma separated: calm and the plant's presets "
                        "(the ship: noise, current, gusts, all); default calm")
    p.add_argument("--holdout-every", type=whole_number(2, 1000), default=5,
                   help="hold out one in k approved trials, by content key (default 5)")
    p.add_argument("--independent-seeds", type=whole_number(0, 1000),
                   default=5, help="seeds per cell of the independent check sweep (default 5)")
    p.add_argument("--methods", type=_name_list, default=["structured", "subspace"],
                   metavar="LIST",
                   help="identification methods, side by side on the same sets: structured, "
                        "subspace (default both)")
    p.add_argument("--drift", action="store_true",
                   help="identify with a constant drift per trial as a nuisance (as "
                        "lim-core identify --drift)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from dataclasses import replace

    from lim.core.cli.progress import progress_bar
    from lim.core.pipeline.batch import check_batch
    from lim.core.pipeline.batch_config import load_batch_config
    from lim.core.pipeline.selection import selection_study
    from lim.core.plant import load_plant

    plant = load_plant(args.plant)
    config = load_batch_config(args.config, plant.info())
    if args.drift:
        config = replace(config, identification=replace(config.identification, drift=True))
    check_batch(config, None, overwrite=True, plant=plant.info())
    envs = [e.strip() for e in args.env.split(",") if e.strip()]
    with progress_bar("selection") as update:
        doc = selection_study(plant, config, args.blocks, envs, args.holdout_every,
                              args.independent_seeds,
                              progress=lambda done, total, label: update(done, total, label),
                              methods=args.methods)
    doc["blocks"], doc["environments"] = args.blocks, envs
    out.emit(doc, lambda d: _render(out.console, d))
    return doc


def _render(console, doc: dict) -> None:
    several = len(doc["blocks"]) > 1
    for env, per_method in doc["summary"].items():
        for method, per_check in per_method.items():
            console.print(_table(f"selection, {env}, {method}", per_check, several,
                                 len(doc["blocks"])))


def _table(title: str, per_check: dict, several: bool, blocks: int):
    from rich.table import Table

    outputs = sorted({k.split()[1] for sets in per_check.values()
                      for cell in sets.values() for k in cell if " " in k})
    table = Table(title=f"{title}: fit from rest / 60 s ahead [%], held-step error [%]"
                        + (f"; mean ± half range over {blocks} blocks" if several else ""))
    table.add_column("checked on")
    table.add_column("set")
    for o in outputs:
        table.add_column(o, justify="right")
    table.add_column("step", justify="right")
    for label, sets in per_check.items():
        for s, cell in sets.items():
            row = [" / ".join(_spread(cell.get(f"{k} {o}"), several)
                              for k in ("from_rest", "kstep")) for o in outputs]
            table.add_row(label, s, *[r if r != "- / -" else "-" for r in row],
                          _spread(cell.get("step_error_pct"), several))
    return table


def _spread(v, several: bool) -> str:
    if v is None:
        return "-"
    if not several:
        return f"{v['mean']:.1f}"
    return f"{v['mean']:.1f}±{0.5 * (v['max'] - v['min']):.1f}"
