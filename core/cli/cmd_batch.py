"""``lim-core batch``: the whole pipeline on a plant's campaign (or ``--config``)."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager

from lim.core.cli.common import (
    check_periods,
    db_path,
    float_list,
    no_combined_warning,
    shown,
    whole_number,
)


def add_parser(sub, parents) -> None:
    p = sub.add_parser("batch", parents=[parents["json"], parents["db"], parents["plant"]],
                       help="the whole pipeline: sweep, approve, identify, merge, validate, "
                            "export",
                       description="Run the plant's campaign (its declared grids: the "
                                   "ship's is the paper's Table 1; the design's proposal "
                                   "for a channel it does not declare; or --config FILE), "
                                   "auto-approve the trials that pass screening (reviewer "
                                   "'auto'), identify every channel, merge, validate and "
                                   "write the model (default lim-model.json).")
    p.add_argument("--config", metavar="FILE",
                   help="TOML settings (see lim.core.pipeline.batch_config)")
    p.add_argument("--require-decisions", action="store_true",
                   help="use only the analyst's decisions: approve nothing automatically")
    p.add_argument("--workers", type=whole_number(1, 256), default=1,
                   help="local worker processes for sweeps")
    p.add_argument("-o", "--output", metavar="FILE", help="model file (overrides the config)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing model file (and allow one outside the config's "
                        "folder)")
    p.add_argument("--strict", action="store_true",
                   help="refuse (exit 2, nothing stored) a grid with a period below its "
                        "channel's delay or above a std's admissible bound (default: warn "
                        "on stderr, as lim-core sweep does)")
    p.add_argument("--operating-points", metavar="INPUT=V1,V2,...", type=operating_points,
                   nargs="?", const=PLANT_GRID,
                   help="a family of LIMs: the campaign at each value of one input (e.g. "
                        "n=6,6.5,7,7.5,8; no value: the plant's declared grid), one model "
                        "file per point and lim-family.json with all of them and their "
                        "scheduling speed (overrides the config's campaign.operating_points)")
    p.set_defaults(handler=run)


PLANT_GRID = object()
"""``--operating-points`` without a value: the plant's declared grid (not a string: argparse
would parse a string constant with the option's type)."""


def operating_points(text: str) -> tuple[dict, ...]:
    """argparse type of ``--operating-points``: ``INPUT=V1,V2,...`` -> one point per value."""
    import argparse

    name, sep, values = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected INPUT=V1,V2,..., got {text!r}")
    points = float_list(minimum=-float("inf"))(values)
    if len(set(points)) != len(points):
        raise argparse.ArgumentTypeError(f"a value given twice in {values!r}")
    return tuple({name.strip(): v} for v in points)


def run(args, out) -> dict:
    from dataclasses import replace

    from lim.core.cli.progress import progress_bar
    from lim.core.pipeline.batch import check_batch, run_batch
    from lim.core.pipeline.batch_config import load_batch_config
    from lim.core.plant import load_plant

    plant = load_plant(args.plant)
    config = load_batch_config(args.config, plant.info())
    if args.output:  # a path typed on the command line: relative to here, anywhere
        config = replace(config, model_path=args.output, config_dir=None)
    if args.operating_points is PLANT_GRID:
        if not plant.info().operating_points:
            from lim.core.base.errors import BadInput

            raise BadInput(f"plant {plant.name!r} declares no operating points: give them "
                           "as INPUT=V1,V2,...", param="operating_points")
        config = replace(config, operating_points=plant.info().operating_points)
    elif args.operating_points:
        config = replace(config, operating_points=args.operating_points)
    db = db_path(args)
    if config.operating_points:
        return _family(args, out, config, db)
    config, sources = designed_grids(plant, config)
    # every setting, the plant and the resources fail before the database is touched
    check_batch(config, db, overwrite=args.force, plant=plant.info())
    warnings = grid_warnings(plant, config, args.strict)
    with _store_kept_if_used(db) as store, progress_bar("batch") as update:
        result = run_batch(store, config, plant_ref=args.plant,
                           require_decisions=args.require_decisions, workers=args.workers,
                           overwrite=args.force,
                           progress=lambda stage, done, total: update(done, total, stage))
    doc = _doc(result)
    doc["grids"] = grids_doc(config, sources)
    doc["warnings"] = warnings + no_combined_warning("batch",
                                                     result.models["mimo"]["combined_trials"])
    out.emit(doc, lambda d: _render(out.console, d), stored=_stored([doc]))
    return doc


def designed_grids(plant, config):
    """The config with the design's grid for each derived channel
    (:func:`lim.core.pipeline.grid_source.design_first`), and the sources; one line on
    stderr per channel whose design could not run (its derived grid kept)."""
    from lim.core.pipeline.grid_source import design_first

    config, sources = design_first(plant, config)
    for s in sources.values():
        if s.note:
            print(f"lim-core batch: note: {s.note}", file=sys.stderr)
    return config, sources


def grids_doc(config, sources) -> dict:
    """Per channel: where its grid came from (``declared``, ``design``, ``derived``), the
    grid swept and the note when the design could not run."""
    return {ch: {"source": sources[ch].source, "stds": list(g.stds),
                 "periods_s": list(g.periods_s), "duration_s": g.duration_s,
                 "note": sources[ch].note} for ch, g in config.channels.items()}


def grid_warnings(plant, config, strict: bool) -> list[dict]:
    """Each channel's grid (the config's or the plant's default) against the channel's
    dynamics, as ``lim-core sweep`` checks its periods (:func:`lim.core.cli.common.
    check_periods`): a warning line per period outside the admissible range, or refused with
    ``--strict`` (the message names ``channel.C.periods_s``)."""
    from lim.core.screening.screen import load_criteria

    criteria = load_criteria(config.criteria_file, plant.info())
    rows = []
    for channel, grid in config.channels.items():
        rows += check_periods("batch", plant, channel, grid.stds, grid.periods_s, criteria,
                              config.dt_s, strict, f"channel.{channel}.periods_s")
    return rows


def _stored(docs: list[dict]) -> str:
    """What batch runs stored: their models and the files written."""
    ids = [m["model_id"] for d in docs for m in d["models"].values()
           if isinstance(m, dict) and m.get("model_id") is not None]
    files = [p for d in docs for p in (d["model_path"], d["coupled_path"],
                                       d.get("plain_path")) if p]
    return f"models {', '.join(map(str, ids))} and {', '.join(files)}"


@contextmanager
def _store_kept_if_used(db: str):
    """The store at ``db``. A batch that fails (or is interrupted) before it stored anything
    leaves no new database behind: the file is deleted when this process created it and it
    holds no campaign, after the store is closed (no connection of ours is open on it)."""
    from lim.data import Store

    created = not os.path.exists(db)
    unused = False
    try:
        with Store.open(db) as store:
            try:
                yield store
            except BaseException:
                unused = created and not store.campaigns.list()
                raise
    except BaseException:
        if unused:
            for suffix in ("", "-wal", "-shm", "-journal"):
                try:
                    os.unlink(db + suffix)
                except FileNotFoundError:
                    pass
        raise


def _doc(result) -> dict:
    return {"cells": [c.to_dict() for c in result.cells], "models": result.models,
            "model_path": result.model_path, "coupled_path": result.coupled_path,
            "plain_path": result.plain_path, "main": result.main,
            "auto_approved": result.auto_approved, "elapsed_s": result.elapsed_s}


def _family(args, out, config, db) -> dict:
    from lim.core.base.errors import BadInput
    from lim.core.cli.progress import progress_bar
    from lim.core.pipeline.batch import check_family, family_file, run_family
    from lim.core.plant import load_plant

    try:  # before the database is touched
        runs = check_family(config, db, args.plant, args.force)
    except BadInput as exc:  # a point typed on the command line: the flag named
        if args.operating_points is not None and exc.param == "campaign.operating_points":
            raise exc.replace(param="operating_points") from None
        raise
    warnings = [w for _, ref, cfg in runs
                for w in grid_warnings(load_plant(ref), cfg, args.strict)]
    with _store_kept_if_used(db) as store, progress_bar("batch") as update:
        results = run_family(store, config, plant_ref=args.plant, overwrite=args.force,
                             require_decisions=args.require_decisions, workers=args.workers,
                             progress=lambda stage, done, total: update(done, total, stage))
    runs_doc = [{"operating_point": point, **_doc(result)} for point, result in results]
    doc = {"family": runs_doc, "family_path": family_file(config.model_path),
           "warnings": warnings}

    def render(d):
        for run in d["family"]:
            out.console.print(f"operating point {run['operating_point']}")
            _render(out.console, run)
        out.console.print(f"family of {len(d['family'])} LIMs, scheduled by speed: "
                          f"{shown(d['family_path'])}")

    out.emit(doc, render, stored=_stored(runs_doc) + f" and {doc['family_path']}")
    return doc


def _render(console, doc: dict) -> None:
    from rich.table import Table

    from lim.core.cli.cmd_sweep import render_cells

    render_cells(console, {"cells": [c for c in doc["cells"] if c["channel"] != "both"]})
    outputs = list(doc["models"]["mimo"]["fit"])
    table = Table(title="models: checks on held-out approved trials (MIMO: combined trials)")
    for col in ("model", "id", "order", "trials", *(f"{o} rest / 60 s" for o in outputs),
                "worst trial (rest)", "max pole", "step err", "both err"):
        table.add_column(col, justify="right" if col != "model" else "left")
    for name, m in doc["models"].items():
        c = m.get("checks") or {}
        rest = (c.get("from_rest") or {}).get("pooled", {})
        ahead = ((c.get("kstep") or {}).get("60") or {}).get("pooled", {})
        poles = c.get("poles") or {}
        steps = [v for st in (c.get("steps") or {}).values()
                 for per in st["max_abs_error_pct"].values() for v in per.values()
                 if v is not None]
        both = [v for per in ((c.get("combined_steps") or {}).get("max_abs_error_pct")
                              or {}).values() for v in per.values() if v is not None]
        table.add_row({"mimo_coupled": "coupled"}.get(name, name), str(m["model_id"]),
                      str(m["order"]),
                      str(m.get("trials_used", m.get("combined_trials", ""))),
                      *(f"{_fit(rest.get(o))} / {_fit(ahead.get(o))}" for o in outputs),
                      worst_trial(c.get("from_rest") or {}),
                      "-" if not poles else
                      (f"{poles['max_non_integrator']:.4f}" + (" UNSTABLE" if poles["unstable"]
                                                              else "")),
                      f"{max(steps):.1f} %" if steps else "-",
                      f"{max(both):.1f} %" if both else "-")
    console.print(table)
    coupled = doc["models"].get("mimo_coupled")
    extra = (f" (refined on {coupled['refined_on']} combined trials: "
             f"{shown(doc['coupled_path'])})" if coupled else "")
    main = doc.get("main") or {}
    which = ("the coupled refinement" if main.get("model") == "mimo_coupled"
             else "the plain merge")
    plain = f", plain merge {shown(doc['plain_path'])}" if doc.get("plain_path") else ""
    for channel, g in (doc.get("grids") or {}).items():
        console.print(f"grid of {shown(channel)} ({g['source']}): stds "
                      f"{', '.join(f'{v:g}' for v in g['stds'])}, periods "
                      f"{', '.join(f'{v:g}' for v in g['periods_s'])} s")
    console.print(f"model written to {shown(doc['model_path'])}: {which} "
                  f"({shown(main.get('reason', ''))}){extra}{plain}; "
                  f"{doc['auto_approved']} trials auto-approved; {doc['elapsed_s']:.1f} s")


def worst_trial(part: dict) -> str:
    """The worst trial of a pooled fit, per output: ``dy 71.2 (#12)``."""
    worst, ids = part.get("worst") or {}, part.get("worst_trial") or {}
    return " ".join(f"{shown(o)} {v:.1f} (#{ids.get(o)})" for o, v in worst.items()
                    if v is not None) or "-"


def _fit(v) -> str:
    return "-" if v is None else f"{v:.1f}"
