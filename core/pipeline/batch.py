"""The whole pipeline headless (``lim-core batch``): sweep, approve, identify, merge, validate,
export.

1. Sweep each channel's grid (default: the plant's declared grid, the paper's Table 1 for the
   built-in ship) and the combined validation trials (every input varies), screened and
   stored; resumable like any sweep.
2. Approve the trials that passed screening, recorded as decisions of reviewer ``auto``, unless
   ``require_decisions``: then only the analyst's decisions count. A trial an analyst has
   already decided is never touched.
3. Identify each channel from the campaign's approved trials (hold-out split inside), merge the
   SIMO models into the MIMO LIM, validate it on the held-out and combined trials, export JSON.
4. When the plant declares scheduled inputs and ``validation.refine_seeds`` > 0: refine the
   merged LIM on more combined trials (:mod:`lim.core.ident.coupled`), validate it on the same
   combined trials as the plain merge (the validation ones: neither model was fitted on
   them), export it beside (``-coupled`` added to the name), and the plain merge too
   (``-plain``).
5. The main file (``output.model``) is the best-validated MIMO model (:func:`main_choice`):
   the refined one when its mean from-rest fit over the outputs on the combined validation
   trials is higher than the plain merge's, the plain merge otherwise (ties, no refinement, or
   no combined validation trial to decide on).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass

from lim.core.base.errors import BadInput, Hint
from lim.core.base.names import COMBINED
from lim.core.base.output_file import check_output
from lim.core.base.resources import check_sweep
from lim.core.base.trial import InputDesign, TrialSpec
from lim.core.ident.data import decimation_factor
from lim.core.ident.identification import check_options
from lim.core.pipeline.batch_config import BatchConfig
from lim.core.pipeline.workflow import (
    ValidationReport,
    export_model,
    identify_trials,
    merge_models,
    operating_point_of,
    validate_model,
)
from lim.core.plant import load_plant, ref_with
from lim.core.screening.screen import load_criteria
from lim.core.sim.simulate import check_designs
from lim.core.study.sweep import (
    COMBINED_SEED_OFFSET,
    CellSummary,
    SweepGrid,
    acceptance_map,
    new_campaign,
    run_sweep,
)

AUTO_REVIEWER = "auto"

VALIDATION_SEED_OFFSET = COMBINED_SEED_OFFSET
"""Combined trials draw seeds from here on, so their input sequences never repeat those of
the channel trials the models are estimated from (same seed, same stream, per input); the
same as ``lim-core sweep --channel both``'s (:class:`~lim.core.study.sweep.CombinedGrid`)."""

REFINE_SEED_OFFSET = 2_000_000
"""The combined trials that refine the merged LIM (:mod:`lim.core.ident.coupled`) draw seeds from
here on: disjoint from the channel trials and from the combined trials that validate."""

REFINE = "refine"
"""Key of the refining combined trials in :func:`campaign_specs`."""


@dataclass
class BatchResult:
    """What a batch run produced (ids refer to the store)."""
    cells: list[CellSummary]
    models: dict
    """Per channel: {model_id, order, fit, trials_used}; ``mimo``: {model_id, order, fit}."""
    validation: ValidationReport
    model_path: str
    auto_approved: int
    elapsed_s: float
    coupled_path: str | None = None
    """The refined model's file, when the batch refined the merge."""
    main: dict | None = None
    """Which MIMO model the main file holds and why (:func:`main_choice`)."""
    plain_path: str | None = None
    """The plain merge's own file, when the batch refined the merge."""


def mean_fit(fit: dict | None) -> float | None:
    """Mean over the outputs of a from-rest pooled fit (output -> %, ``None`` not fitted)."""
    values = [v for v in (fit or {}).values() if v is not None]
    return sum(values) / len(values) if values else None


def main_choice(plain: dict, coupled: dict | None) -> dict:
    """Which MIMO model is the batch's main file.

    The rule: the coupled refinement when its mean from-rest fit over the outputs on the
    combined validation trials (neither model was fitted on them) is strictly higher than the
    plain merge's; the plain merge otherwise (a tie, no refinement, or no combined validation
    trial).

    Parameters
    ----------
    plain, coupled : dict
        The batch's ``models["mimo"]`` and ``models["mimo_coupled"]`` entries (``fit``:
        output -> %, ``combined_trials``).

    Returns
    -------
    dict
        ``model`` (``"mimo"`` or ``"mimo_coupled"``), ``reason``, ``mean_fit`` (model -> %).

    Examples
    --------
    >>> main_choice({"fit": {"dx": 90.0, "dy": 70.0}, "combined_trials": 40},
    ...             {"fit": {"dx": 90.0, "dy": 88.0}, "combined_trials": 40})["model"]
    'mimo_coupled'
    >>> main_choice({"fit": {"dx": 90.0}, "combined_trials": 0}, None)["reason"]
    'no coupled refinement'
    """
    score = {"mimo": mean_fit(plain.get("fit"))}
    if coupled is None:
        return {"model": "mimo", "reason": "no coupled refinement", "mean_fit": score}
    score["mimo_coupled"] = mean_fit(coupled.get("fit"))
    n = plain.get("combined_trials") or 0
    if not n or score["mimo"] is None or score["mimo_coupled"] is None:
        return {"model": "mimo", "reason": "no combined validation trial to compare them on",
                "mean_fit": score}
    if score["mimo_coupled"] > score["mimo"]:
        return {"model": "mimo_coupled", "mean_fit": score,
                "reason": f"mean fit from rest {score['mimo_coupled']:.1f} % against "
                          f"{score['mimo']:.1f} % (plain merge) on {n} combined validation "
                          "trials"}
    return {"model": "mimo", "mean_fit": score,
            "reason": f"mean fit from rest {score['mimo']:.1f} % against "
                      f"{score['mimo_coupled']:.1f} % (coupled) on {n} combined validation "
                      "trials (ties go to the plain merge)"}


def campaign_specs(config: BatchConfig) -> dict[str, list[TrialSpec]]:
    """The trials of the campaign per channel, and the combined ones.

    Raises
    ------
    BadInput
        A design the trials reject, ``param`` the config key of the value
        (``channel.n.periods_s``, ``validation.delta.period_s``, ``campaign.dt_s``).
    """
    specs = {}
    for channel, grid in config.channels.items():
        with _config_keys(f"channel.{channel}", _GRID_KEYS):
            specs[channel] = SweepGrid(channel, grid.stds, grid.periods_s, config.seeds,
                                       grid.duration_s, config.dt_s, config.signal,
                                       config.first_seed).specs()
    v = config.validation
    designs = []
    for inp in v.stds:
        with _config_keys(f"validation.{inp}", _DESIGN_KEYS):
            designs.append(InputDesign(inp, v.stds[inp], v.periods_s[inp], config.signal))
    with _config_keys("validation", _VALIDATION_KEYS, v.periods_s):
        specs[COMBINED] = [] if not designs else [
            TrialSpec(COMBINED, tuple(designs), config.first_seed + VALIDATION_SEED_OFFSET + k,
                      v.duration_s, config.dt_s) for k in range(v.seeds)]
        specs[REFINE] = [] if not designs else [
            TrialSpec(COMBINED, tuple(designs), config.first_seed + REFINE_SEED_OFFSET + k,
                      v.duration_s, config.dt_s) for k in range(v.refine_seeds)]
    return specs


_CAMPAIGN_KEYS = {"seeds": "seeds", "seed": "first_seed", "first_seed": "first_seed",
                  "dt_s": "dt_s", "kind": "signal"}
"""Parameter of a sweep grid or trial -> key of the config's [campaign] table."""
_GRID_KEYS = {"stds": "stds", "std": "stds", "periods_s": "periods_s",
              "period_s": "periods_s", "duration_s": "duration_s"}
_DESIGN_KEYS = {"std": "std", "period_s": "period_s"}
_VALIDATION_KEYS = {"duration_s": "duration_s"}


@contextmanager
def _config_keys(section: str, keys: dict, periods: dict | None = None):
    """Errors of the trials a config section designs, with ``param`` the config key the
    value came from (``periods``: input -> period, to name the validation input whose period
    a trial refuses)."""
    try:
        yield
    except BadInput as exc:
        if exc.param in keys:
            key = f"{section}.{keys[exc.param]}"
        elif exc.param == "period_s" and periods:
            key = next((f"{section}.{i}.period_s" for i, p in periods.items()
                        if p == exc.value), section)
        elif exc.param in _CAMPAIGN_KEYS:
            key = f"campaign.{_CAMPAIGN_KEYS[exc.param]}"
        else:
            key = section
        raise exc.replace(param=key) from None


def check_batch(config: BatchConfig, db_path: str | None = None, overwrite: bool = False,
                plant=None) -> dict[str, list[TrialSpec]]:
    """Every setting that can be checked before anything runs; returns the campaign's specs.

    ``plant`` is the :class:`~lim.core.plant.info.PlantInfo` the campaign runs on (default:
    the built-in plant's).

    Raises
    ------
    BadInput
        A grid or validation design the trials reject (period shorter than dt, duration not a
        multiple of dt, ...), an identification sample time that is not a multiple of dt, or
        an output file in a folder that does not exist.
    """
    from pathlib import Path

    _check_campaign_size(config, db_path, plant)
    specs = campaign_specs(config)
    if plant is not None:
        for channel, chan_specs in specs.items():
            try:
                check_designs(plant, chan_specs)
            except BadInput as exc:  # the config key the std came from
                raise exc.replace(param=f"channel.{channel}.stds" if channel in config.channels
                                  else "validation") from None
    try:
        decimation_factor(config.dt_s, config.identification.ts_s)
    except BadInput as exc:
        raise exc.replace(param="identification.ts_s") from None
    ident = config.identification
    for channel, grid in config.channels.items():
        opts = ident.for_channel(channel)
        try:
            check_options(grid.duration_s, config.dt_s, opts["ts_s"], opts["horizon"],
                          opts["order"], opts["holdout_every"], opts["method"],
                          subspace_method=opts["subspace_method"],
                          horizons_s=opts["horizons_s"])
        except BadInput as exc:  # the config key the option came from
            key = f"order.{channel}" if exc.param == "order" else exc.param
            raise exc.replace(param=f"identification.{key}",
                              message=f"{exc.message} (channel {channel})") from None
    try:
        load_criteria(config.criteria_file, plant)
    except BadInput as exc:  # one naming the criteria file itself stays as it is
        raise (exc if exc.source else exc.replace(param="criteria.file")) from None
    out = Path(config.model_path)
    if out.is_dir() or not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise BadInput(f"{config.model_path!r} is not a file in an existing folder",
                       param="output.model", value=config.model_path)
    protected = [db_path] if db_path else []
    check_output(out, overwrite=overwrite, protected=protected, param="output.model")
    if config.validation.refine_seeds:
        for path, what in ((coupled_path(config.model_path), "the refined model"),
                           (plain_path(config.model_path), "the plain merge")):
            try:
                check_output(path, overwrite=overwrite, protected=protected,
                             param="output.model")
            except BadInput as exc:
                raise exc.replace(message=f"{exc.message} ({what})") from None
    if config.config_dir is not None and not overwrite:
        inside = Path(config.config_dir).resolve()
        if inside not in out.resolve().parents:
            raise BadInput(f"{config.model_path!r} leaves the folder of the config file "
                           f"({inside})", param="output.model", value=config.model_path,
                           hint=Hint("overwrite", "to write there"))
    return specs


def _check_campaign_size(config: BatchConfig, db_path: str | None, plant) -> None:
    """Refuse a campaign the machine cannot hold, from the config's numbers alone: before
    its trial specs exist (``campaign.seeds = 1e9`` would build them for minutes)."""
    try:
        dt_s = float(config.dt_s)
        grids = config.channels.values()
        n_trials = sum(len(g.stds) * len(g.periods_s) for g in grids) * int(config.seeds)
        v = config.validation
        if v.stds:
            n_trials += int(v.seeds) + int(v.refine_seeds)
        longest_s = max([g.duration_s for g in grids] + ([v.duration_s] if v.stds else []),
                        default=0.0)
        n_samples = int(round(longest_s / dt_s)) + 1
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        return  # a malformed number: campaign_specs names its key
    n_inputs = len(plant.inputs) if plant is not None else 2
    check_sweep(n_trials, n_samples, n_inputs, db_path=db_path, what="the batch campaign")


def _sweep_channels(store, config: BatchConfig, specs: dict, plant_ref: str | None, phash: str,
                    campaign: int, workers: int,
                    progress: Callable[[str, int, int], None] | None) -> dict[str, list[int]]:
    """Sweep each channel's trials into the campaign; the ids of each channel's trials."""
    ids: dict[str, list[int]] = {}
    for channel, chan_specs in specs.items():
        if not chan_specs:
            ids[channel] = []
            continue

        def update(done, total, stage=f"sweep {channel}"):
            if progress:
                progress(stage, done, total)

        run_sweep(chan_specs, store, plant_ref=plant_ref, criteria_path=config.criteria_file,
                  campaign_id=campaign, workers=workers, progress=update)
        keys = {s.key(phash) for s in chan_specs}
        ids[channel] = [r["id"] for r in store.trials.list(channel=chan_specs[0].channel)
                        if r["key"] in keys]
    return ids


def run_batch(store, config: BatchConfig, *, plant_ref: str | None = None,
              require_decisions: bool = False, workers: int = 1, overwrite: bool = False,
              progress: Callable[[str, int, int], None] | None = None) -> BatchResult:
    """Run the pipeline on ``store``; see the module docstring.

    Parameters
    ----------
    store : lim.data.store.Store
    config : BatchConfig
    plant_ref : str, optional
        ``module:factory`` of the plant (default plant when ``None``).
    require_decisions : bool
        Use only the analyst's decisions (no auto-approval).
    workers : int
        Local worker processes for the sweeps.
    overwrite : bool
        Replace an existing model file (and allow one outside the config file's folder).
    progress : callable(stage, done, total), optional

    Raises
    ------
    BadInput
        Bad settings, or a channel without approved trials.
    """
    t0 = time.perf_counter()
    plant = load_plant(plant_ref)
    specs = check_batch(config, store.path, overwrite, plant.info())
    phash = plant.parameter_hash()
    with new_campaign(store, "batch", config.settings(), plant.name, phash) as campaign:
        ids = _sweep_channels(store, config, specs, plant_ref, phash, campaign, workers,
                              progress)
    mine = {ch: set(chan_ids) for ch, chan_ids in ids.items()}
    rows = [r for ch in specs if specs[ch]
            for r in store.trials.list(channel=specs[ch][0].channel) if r["id"] in mine[ch]]
    approved = 0 if require_decisions else _auto_approve(store, rows)
    models = {}
    for channel in config.channels:
        chosen = [i for i in store.trials.approved(channel) if i in mine[channel]]
        if not chosen:
            how = "decide some with lim-tui or lim-core decide" if require_decisions else \
                "none passed screening: widen the grid or the criteria"
            raise BadInput(f"no approved trials for channel {channel} ({how})")
        if progress:
            progress(f"identify {channel}", 0, 1)
        ident = identify_trials(store, channel, chosen, campaign_id=campaign,
                                **config.identification.for_channel(channel))
        m = ident.model
        models[channel] = {"model_id": ident.model_id, "order": m.order,
                           "fit": m.checks["from_rest"]["pooled"], "trials_used": len(chosen),
                           "order_reason": m.identification.get("order_reason"),
                           "checks": m.checks}
    mimo_id, mimo = merge_models(store, {ch: models[ch]["model_id"] for ch in config.channels},
                                 operating_point=operating_point_of(plant))
    refine_ids = [i for i in store.trials.approved(COMBINED) if i in mine.get(REFINE, ())]
    # the plain merge and the refined one are checked on the same combined trials
    report = validate_model(store, mimo_id, config.identification.horizons_s,
                            exclude_ids=refine_ids)
    models["mimo"] = {"model_id": mimo_id, "order": mimo.order, "fit": report.fit,
                      "combined_trials": len(report.combined_ids),
                      "checks": report.combined, "holdout": report.holdout}
    if refine_ids:
        if progress:
            progress("refine the merged LIM", 0, 1)
        cid, coupled = merge_models(store, {ch: models[ch]["model_id"] for ch in
                                            config.channels},
                                    operating_point=operating_point_of(plant),
                                    coupled_trial_ids=sorted(refine_ids))
        rep = validate_model(store, cid, config.identification.horizons_s)
        models["mimo_coupled"] = {"model_id": cid, "order": coupled.order, "fit": rep.fit,
                                  "combined_trials": len(rep.combined_ids),
                                  "refined_on": len(refine_ids), "checks": rep.combined}
    main = main_choice(models["mimo"], models.get("mimo_coupled"))
    # an unstable model is still written (the report's table marks it, the file too)
    cpath = ppath = None
    if "mimo_coupled" in models:
        cpath = export_model(store, models["mimo_coupled"]["model_id"],
                             coupled_path(config.model_path), "json", overwrite=True,
                             allow_unstable=True, via="lim-core batch")
        ppath = export_model(store, mimo_id, plain_path(config.model_path), "json",
                             overwrite=True, allow_unstable=True, via="lim-core batch")
    path = export_model(store, models[main["model"]]["model_id"], config.model_path, "json",
                        overwrite=True, allow_unstable=True, via="lim-core batch")
    return BatchResult(acceptance_map(rows), models, report, path, approved,
                       time.perf_counter() - t0, cpath, main, ppath)


def family_path(model_path: str, point: dict) -> str:
    """The model file of one operating point of a family: ``lim-model-n6.5.json``."""
    from pathlib import Path

    p = Path(model_path)
    tag = "-".join(f"{k}{v:g}" for k, v in sorted(point.items()))
    return str(p.with_name(f"{p.stem}-{tag}{p.suffix}"))


def run_family(store, config: BatchConfig, *, plant_ref: str | None = None,
               overwrite: bool = False, **options) -> list[tuple[dict, BatchResult]]:
    """The campaign at each of ``config.operating_points`` (a family of LIMs for gain
    scheduling): every point its own plant (reference speed from the plant there), trials,
    models and files (:func:`family_path`); each model carries its point. Every point is
    checked before the first one runs.

    Raises
    ------
    BadInput
        No operating points, a point the plant refuses (outside its limits or bands), or a
        model file that exists without ``overwrite``.
    """
    runs = check_family(config, store.path, plant_ref, overwrite)
    results = [(point, run_batch(store, cfg, plant_ref=ref, overwrite=overwrite, **options))
               for point, ref, cfg in runs]
    export_family_file([r.model_path for _, r in results], family_file(config.model_path),
                       protected=[store.path])
    return results


def family_file(model_path: str) -> str:
    """The file holding every member of a family and its schedule, beside the members:
    ``lim-model.json`` -> ``lim-family.json`` (another name: ``NAME-family.json``)."""
    from pathlib import Path

    p = Path(model_path)
    stem = p.stem.replace("model", "family") if "model" in p.stem else f"{p.stem}-family"
    return str(p.with_name(f"{stem}{p.suffix}"))


def export_family_file(member_paths: list[str], path: str, protected=()) -> str:
    """The family of the members' model files (each point's main file) written as one file
    scheduled by the steady speed of each member's operating point
    (:class:`lim.core.ident.export.LimFamily`)."""
    # lazy: the export module (scipy.io) only for a family's batch, as the other exports
    from lim.core.ident.export import LimFamily, export_family, load_json

    family = LimFamily.of([load_json(p) for p in member_paths], variable="u_mps")
    return str(export_family(family, path, overwrite=True, protected=protected))


def check_family(config: BatchConfig, db_path: str | None, plant_ref: str | None = None,
                 overwrite: bool = False) -> list[tuple[dict, str | None, BatchConfig]]:
    """Every point of a family checked (:func:`check_batch` each) before anything runs:
    ``(point, plant reference, config)`` per point."""
    from dataclasses import replace

    if not config.operating_points:
        raise BadInput("the config lists none", param="campaign.operating_points")
    family = family_file(config.model_path)
    try:
        check_output(family, overwrite=overwrite,
                     protected=[db_path] if db_path is not None else (), param="output.model")
    except BadInput as exc:
        raise exc.replace(message=f"{exc.message} (the family file)") from None
    runs = []
    for point in config.operating_points:
        ref = ref_with(plant_ref, point)
        try:
            plant = load_plant(ref)
        except BadInput as exc:
            raise exc.replace(param="campaign.operating_points",
                              message=f"{point}: {exc.message}") from None
        cfg = replace(config, model_path=family_path(config.model_path, point),
                      operating_points=())
        check_batch(cfg, db_path, overwrite, plant.info())
        runs.append((point, ref, cfg))
    return runs


def coupled_path(model_path: str) -> str:
    """Where the batch writes the refined model: beside the plain one, ``-coupled`` added."""
    from pathlib import Path

    p = Path(model_path)
    return str(p.with_name(f"{p.stem}-coupled{p.suffix}"))


def plain_path(model_path: str) -> str:
    """Where the batch writes the plain merge when it refined it: ``-plain`` added."""
    from pathlib import Path

    p = Path(model_path)
    return str(p.with_name(f"{p.stem}-plain{p.suffix}"))


def _auto_approve(store, rows: list[dict]) -> int:
    """Approve passing trials with no decision yet, as reviewer ``auto``; returns how many.

    The store checks "no decision yet" in the same transaction as it approves, so a decision
    an analyst records meanwhile (lim-tui beside the batch) is never overridden.
    """
    passing = [r["id"] for r in rows if r["passed"]]
    return len(store.decisions.approve_pending(passing, AUTO_REVIEWER, "batch: passed screening"))
