"""Does selection help? Models from approved, random and rejected trials of one sweep.

The method's claim is that screening (and the expert's review) selects the trials a LIM should
be identified from. :func:`selection_study` measures it: per seed block and environment it runs
the campaign's sweep (the plant's grid, as ``lim-core batch``), screens it, holds out one in
``holdout_every`` approved trials of each channel (by content key), and identifies the
channel from

- ``approved``: the remaining approved trials (N of them),
- ``random``: N trials drawn from the whole sweep but the held-out ones (approved or not),
- ``rejected``: N trials drawn from the rejected ones (all of them when fewer),

with the same options, once per identification method given (``structured``, the
default, and ``subspace``, the black-box estimation the paper used: selection may matter to
one and not to the other). Each model is judged by the MPC-grade checks
(:func:`lim.core.ident.checks.check_model`): on the held-out approved trials, on an independent
unscreened sweep (every cell, ``independent_seeds`` new seeds, failed trials left out) and, after
merging the three sets' channel models, on the combined trials that passed screening; held
steps are always against the calm plant (the dynamics a LIM should have; under a disturbance
the data's fits also measure the disturbance the LIM does not model). Trials
that diverged never enter a set.

Environments are the plant's presets (:meth:`lim.core.plant.Plant.environments`): parameter
changes (measurement noise, a current, wind gusts) and the screening changes they need (a
prefilter for noisy trials; limits that the disturbance alone breaks, e.g. the ship's channel-n
limits on dy and dpsi under a current, which judge a coupling the current swamps). Everything
is seeded: the sweep by the block, the random draws by the block and channel.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from lim.core.base.errors import BadInput, LimError
from lim.core.base.names import COMBINED
from lim.core.ident.checks import check_model, headline
from lim.core.ident.data import ChannelTrial
from lim.core.ident.identification import holdout_split, identify_channel_model
from lim.core.ident.model import LimModel, merge
from lim.core.pipeline.batch import campaign_specs
from lim.core.pipeline.batch_config import BatchConfig
from lim.core.plant import Plant
from lim.core.screening.screen import load_criteria, screen_results, with_overrides
from lim.core.sim.simulate import simulate_trials

SETS = ("approved", "random", "rejected")

METHODS = ("structured", "subspace")
"""Identification methods the study can compare (:func:`identify_channel_model`)."""

INDEPENDENT_SEED_OFFSET = 500_000
"""Seeds of the independent sweep start here (never those of the campaign or combined)."""

RANDOM_STREAM = 4000
"""The random set of a block and channel draws from ``default_rng([block, RANDOM_STREAM, k])``."""


def environment_plant(plant: Plant, name: str) -> tuple[Plant, dict]:
    """The plant in one of its environments and the screening changes it needs (a criteria
    document: the prefilter, limits a disturbance breaks by itself).

    Raises
    ------
    BadInput
        An environment the plant does not declare (the message lists those it does).
    """
    if name == "calm":
        return plant, {}
    presets = plant.environments()
    if name not in presets:
        known = ", ".join(["calm", *presets])
        raise BadInput(f"plant {plant.name!r} has no environment {name!r} (known: {known})",
                       param="environments", value=name)
    preset = presets[name]
    return plant.with_parameters(**preset.get("parameters", {})), dict(
        preset.get("criteria", {}))


def selection_study(plant: Plant, config: BatchConfig, blocks: Sequence[int],
                    environments: Sequence[str] = ("calm",), holdout_every: int = 5,
                    independent_seeds: int = 5,
                    progress: Callable[[int, int, str], None] | None = None,
                    methods: Sequence[str] | None = None) -> dict:
    """Identify each channel from approved, random and rejected trials and check the models.

    Parameters
    ----------
    plant : Plant
    config : BatchConfig
        The campaign (grid per channel, seeds per cell, combined trials, identification
        options); ``first_seed`` is replaced by each block.
    blocks : sequence of int
        First seeds of the seed blocks.
    environments : sequence of str
        ``"calm"`` and the plant's presets.
    holdout_every : int
        Every k-th approved trial of a channel is held out for the checks (>= 2).
    independent_seeds : int
        Seeds per cell of the independent, unscreened check sweep (0: none).
    progress : callable, optional
        ``progress(done, total, label)`` after each block and environment.
    methods : sequence of str, optional
        Identification methods (``structured``, ``subspace``), each run on the same sets;
        default the config's. A manual order in the config applies to its own method only.

    Returns
    -------
    dict
        ``runs``: one entry per block and environment with ``channels`` (per channel: trials,
        approved, hold-out and independent counts) and ``methods`` (per method: ``channels``,
        per channel and set: trials, acceptance, the checks' headline on each check set, the
        mean of each model input over the set; ``mimo``, per set, on the passed combined
        trials); ``summary``: per environment, method, check set and trial set, the spread
        over blocks of the from-rest and 60-s fits and the step error.
    """
    methods = _methods(methods, config)
    if int(holdout_every) != holdout_every or holdout_every < 2:
        raise BadInput(f"must be a whole number >= 2, got {holdout_every!r}",
                       param="holdout_every", value=holdout_every)
    if not blocks:
        raise BadInput("give at least one first seed", param="blocks")
    runs = []
    plants = [environment_plant(plant, env) for env in environments]  # bad names fail first
    total = len(environments) * len(blocks)
    for env, (env_plant, screening) in zip(environments, plants, strict=True):
        for block in blocks:
            t0 = time.perf_counter()
            run, _ = _one_run(env_plant, plant, replace(config, first_seed=int(block)), env,
                              screening, holdout_every, independent_seeds, methods)
            run["elapsed_s"] = time.perf_counter() - t0
            runs.append(run)
            if progress is not None:
                progress(len(runs), total, f"{env}, block {block}")
    return {"runs": runs, "summary": summarise(runs), "sets": list(SETS),
            "methods": list(methods), "holdout_every": holdout_every,
            "independent_seeds": independent_seeds}


def _methods(methods: Sequence[str] | None, config: BatchConfig) -> tuple[str, ...]:
    """The methods asked for, checked before anything runs (default the config's)."""
    if methods is None:
        return (config.identification.method,)
    chosen = tuple(dict.fromkeys(methods))
    if not chosen or any(m not in METHODS for m in chosen):
        bad = next((m for m in chosen if m not in METHODS), "")
        raise BadInput(f"unknown identification method {bad!r} (known: {', '.join(METHODS)})",
                       param="methods", value=bad)
    return chosen


# ----------------------------------------------------------------- one block, one environment

def selection_models(plant: Plant, config: BatchConfig, block: int = 0,
                     environment: str = "calm", holdout_every: int = 5,
                     method: str | None = None) -> dict:
    """The merged MIMO LIMs of one block's sets, e.g. to compare them in the MPC's loop.

    The sets of :func:`selection_study` (same sweep, hold-out and random draws); each set's
    channel models are merged as ``lim-core merge`` does.

    Returns
    -------
    dict
        Set name (``approved``, ``random``, ``rejected``) ->
        :class:`~lim.core.ident.model.LimModel`,
        for the sets whose every channel could be identified; ``"run"``: the block's study
        entry (trials and checks per set), as in :func:`selection_study`.
    """
    if int(holdout_every) != holdout_every or holdout_every < 2:
        raise BadInput(f"must be a whole number >= 2, got {holdout_every!r}",
                       param="holdout_every", value=holdout_every)
    (chosen,) = _methods(None if method is None else [method], config)
    env_plant, screening = environment_plant(plant, environment)
    run, fitted = _one_run(env_plant, plant, replace(config, first_seed=int(block)),
                           environment, screening, holdout_every, 0, (chosen,))
    models = fitted[chosen]
    out: dict = {s: merge([models[s][c] for c in config.channels]) for s in SETS
                 if len(models[s]) == len(config.channels)}
    out["run"] = run
    return out


def _one_run(plant: Plant, calm: Plant, config: BatchConfig, env: str, screening: dict,
             holdout_every: int, independent_seeds: int,
             methods: Sequence[str]) -> tuple[dict, dict]:
    """One block in one environment; held steps are against the ``calm`` plant (the
    dynamics the LIM is meant to have, without the disturbance). Returns the run's entry
    and the channel models per method and set."""
    info = plant.info()
    criteria = load_criteria(config.criteria_file, info)
    if screening:
        criteria = with_overrides(criteria, screening, info, f"environment {env}")
    specs = campaign_specs(config)
    run: dict[str, Any] = {"environment": env, "block": config.first_seed, "channels": {},
                           "methods": {m: {"channels": {}, "mimo": {}} for m in methods}}
    models: dict[str, dict[str, dict[str, LimModel]]] = {m: {s: {} for s in SETS}
                                                          for m in methods}
    for channel in config.channels:
        trials = _simulated(plant, specs[channel], criteria)
        independent = [t for t, _ in _simulated(plant, _independent(specs[channel],
                                                                    independent_seeds),
                                                criteria)]
        doc, chosen, held = _sets(config, channel, trials, holdout_every)
        doc["independent_trials"] = len(independent)
        run["channels"][channel] = doc
        for m in methods:
            entries, fitted = _fit_sets(calm, info, config, channel, m, chosen, held,
                                        independent)
            run["methods"][m]["channels"][channel] = {"sets": entries}
            for s, model in fitted.items():
                models[m][s][channel] = model
    combined = [t for t, ok in _simulated(plant, specs.get(COMBINED, []), criteria) if ok]
    for m in methods:
        for s in SETS:
            if len(models[m][s]) != len(config.channels) or not combined:
                continue
            mimo = merge([models[m][s][c] for c in config.channels])
            checks = check_model(mimo, combined, config.dt_s, plant=calm,
                                 horizons_s=config.identification.horizons_s)
            run["methods"][m]["mimo"][s] = {"trials": len(combined),
                                            "checks": headline(checks)}
    return run, models


def _independent(specs, seeds: int):
    """The same cells with ``seeds`` new seeds each (offset :data:`INDEPENDENT_SEED_OFFSET`)."""
    cells: dict[tuple, list] = {}
    for s in specs:
        cells.setdefault(s.designs, []).append(s)
    return [replace(first, seed=first.seed + INDEPENDENT_SEED_OFFSET + k)
            for members in cells.values() for first in members[:1] for k in range(seeds)]


def _simulated(plant: Plant, specs, criteria) -> list[tuple[ChannelTrial, bool]]:
    """Simulated, screened trials that did not diverge: (trial, passed screening)."""
    if not specs:
        return []
    results = simulate_trials(plant, specs)
    verdicts = screen_results(results, criteria)
    out = []
    for k, (r, v) in enumerate(zip(results, verdicts, strict=True)):
        if r.ok:
            out.append((ChannelTrial(k, r.du, r.dy, r.ua, True), v.passed))
    return out


def _sets(config: BatchConfig, channel: str, trials, holdout_every: int):
    """The channel's trial sets (the same for every method): the count entry, the members
    of each set and the held-out approved trials."""
    # content-key order: the split and the random draws below follow the trials, not the
    # order they were simulated in
    trials = sorted(trials, key=lambda pair: pair[0].key)
    approved = [t for t, ok in trials if ok]
    rejected = [t for t, ok in trials if not ok]
    doc: dict[str, Any] = {"trials": len(trials), "approved": len(approved)}
    if len(approved) < 2 * holdout_every:
        doc["note"] = (f"{len(approved)} approved trials: too few for a hold-out split and a "
                       "model")
        doc["holdout_trials"] = 0
        return doc, {}, []
    est_ids, held_ids = holdout_split([t.trial_id for t in approved], holdout_every,
                                      keys=[t.key for t in approved])
    held = [t for t in approved if t.trial_id in set(held_ids)]
    pool = [t for t, _ in trials if t.trial_id not in set(held_ids)]
    n = len(est_ids)
    rng = np.random.default_rng([config.first_seed, RANDOM_STREAM,
                                 list(config.channels).index(channel)])
    chosen = {"approved": [t for t in approved if t.trial_id in set(est_ids)],
              "random": [pool[i] for i in sorted(rng.choice(len(pool), n, replace=False))],
              "rejected": ([rejected[i] for i in sorted(rng.choice(len(rejected), n,
                                                                   replace=False))]
                           if len(rejected) > n else list(rejected))}
    doc["holdout_trials"] = len(held)
    return doc, chosen, held


def _fit_sets(plant, info, config, channel, method, chosen, held, independent):
    """Each set's model of ``channel`` by ``method``, checked on the held-out approved and
    the independent trials: (entries per set, models per set)."""
    approved_ids = {t.trial_id for t in chosen.get("approved", [])} | {t.trial_id
                                                                        for t in held}
    options = config.identification.for_channel(channel)
    # a manual order is the config's method's (structured: rate dynamics; subspace: whole)
    order = options["order"] if method == options["method"] else None
    entries, fitted = {}, {}
    for s, members in chosen.items():
        entry: dict[str, Any] = {"trials": len(members),
                                 "approved_share": sum(1 for t in members
                                                       if t.trial_id in approved_ids)
                                 / max(1, len(members))}
        entries[s] = entry
        if len(members) < 4:
            entry["note"] = f"{len(members)} trials: too few to identify"
            continue
        try:
            model = identify_channel_model(
                members, info, channel, dt_s=config.dt_s, ts_s=options["ts_s"],
                method=method, input_map=options["input_map"], order=order,
                horizon=options["horizon"], subspace_method=options["subspace_method"],
                holdout_every=0, not_excited=options["not_excited"], x0=options["x0"],
                drift=options["drift"])
        except LimError as exc:
            entry["note"] = str(exc)
            continue
        entry["order"] = model.order
        entry["input_means"] = _input_means(model, members)
        for label, check_on in (("holdout", held), ("independent", independent)):
            if check_on:
                checks = check_model(model, check_on, config.dt_s, plant=plant,
                                     horizons_s=options["horizons_s"])
                entry[label] = headline(checks)
        fitted[s] = model
    return entries, fitted


def _input_means(model, members) -> dict:
    """Mean of each model input over the set (e.g. the thrust surplus of a pair map)."""
    v = np.concatenate([model.model_inputs(t.du, t.ua) for t in members])
    return {name: float(m) for name, m in zip(model.input_names, v.mean(axis=0), strict=True)}


# ----------------------------------------------------------------- the spread over blocks

def summarise(runs: list[dict]) -> dict:
    """Per environment, method, check set (``CHANNEL holdout``, ``CHANNEL independent``,
    ``mimo combined``) and trial set: min, mean and max over the blocks of the from-rest and
    longest-horizon fits (per output) and of the worst held-step error."""
    out: dict = {}
    for run in runs:
        for method, fits in run["methods"].items():
            by_check = out.setdefault(run["environment"], {}).setdefault(method, {})
            for label, s, h in _headlines(fits):
                cell = by_check.setdefault(label, {}).setdefault(s, {})
                for key in ("from_rest", "kstep"):
                    for o, v in h[key].items():
                        if v is not None:
                            cell.setdefault(f"{key} {o}", []).append(v)
                if h.get("worst_step_error_pct") is not None:
                    cell.setdefault("step_error_pct", []).append(h["worst_step_error_pct"])
    for env in out.values():
        for by_check in env.values():
            for by_set in by_check.values():
                for s, cell in by_set.items():
                    by_set[s] = {k: {"min": min(v), "mean": sum(v) / len(v), "max": max(v),
                                     "blocks": len(v)} for k, v in cell.items()}
    return out


def _headlines(fits: dict) -> list[tuple[str, str, dict]]:
    """(check set, trial set, headline) of one method's fits in one run."""
    rows = [(f"{c} {where}", s, e[where]) for c, d in fits["channels"].items()
            for s, e in d["sets"].items() for where in ("holdout", "independent") if where in e]
    return rows + [("mimo combined", s, e["checks"]) for s, e in fits["mimo"].items()]
