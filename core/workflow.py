"""The store-backed steps of the method, shared by ``lim-core``, ``lim-core batch`` and ``lim-tui``.

Each function takes an open store (:class:`lim.data.store.Store`) and does one step of the
paper's algorithm on what is stored: identify a channel from its approved trials, merge SIMO
models into the MIMO LIM, validate a model, export it. Nothing here prints.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lim.core import __version__
from lim.core.errors import BadInput
from lim.core.export import export, model_from_dict, model_to_dict
from lim.core.identification import (
    DEFAULT_NOISE_FLOOR,
    ChannelTrial,
    SimoModel,
    excited_outputs,
    identify_simo,
)
from lim.core.lim_model import LimModel, merge, validate
from lim.core.plant_info import COMBINED, PlantInfo


@dataclass(frozen=True)
class IdentifiedChannel:
    """A SIMO model identified from the store, and the id it was stored under."""

    model_id: int
    model: SimoModel
    trial_ids: list[int]


@dataclass(frozen=True)
class TrialSet:
    """Stored trials ready for identification or validation: one step, one plant."""

    trials: list[ChannelTrial]
    dt_s: float
    plant_name: str | None
    plant_hash: str | None
    plant: PlantInfo


def plant_info_of(store, plant_hash: str | None, plant_name: str | None = None,
                  n_inputs: int = 2) -> PlantInfo:
    """The declaration the store keeps for ``plant_hash``.

    Trials stored by an older lim (or a script) may have none: trials of the built-in plant
    (by name) get its declaration, any other a generic one (inputs ``u0..``).
    """
    info = store.plant_info(plant_hash)
    if info is not None:
        return info
    from lim.core.plant import load_plant

    default = load_plant(None)
    if plant_name in (None, default.name):
        return default.info()
    return PlantInfo.generic(plant_name or "unknown", n_inputs, parameter_hash=plant_hash or "")


def load_trials(store, trial_ids: Sequence[int], columns: Sequence[int] | None = None
                ) -> TrialSet:
    """Read trials, keeping the input ``columns`` of each ``du`` (default: all).

    Raises
    ------
    BadInput
        No trials; trials with different time steps or from different plants (they cannot
        form one identification data set: decimation and the model would be wrong).
    """
    if not trial_ids:
        raise BadInput("trials: none given")
    trials, steps, plants = [], {}, {}
    for tid in trial_ids:
        stored = store.get_trial(tid)
        r = stored.result
        steps.setdefault(round(float(r.t_s[1] - r.t_s[0]), 12), tid)
        plants.setdefault(stored.plant_hash, (tid, stored.plant_name, r.du.shape[1]))
        du = r.du if columns is None else r.du[:, list(columns)]
        trials.append(ChannelTrial(tid, du, r.dy))
    if len(steps) > 1:
        detail = ", ".join(f"{dt:g} s (trial {tid})" for dt, tid in steps.items())
        raise BadInput(f"trials: those with different time steps cannot be identified "
                       f"together: {detail}")
    if len(plants) > 1:
        detail = ", ".join(f"{name} {h} (trial {tid})" for h, (tid, name, _) in plants.items())
        raise BadInput(f"trials: those of different plants cannot be identified together: "
                       f"{detail}")
    (plant_hash, (_, plant_name, m)), = plants.items()
    info = plant_info_of(store, plant_hash, plant_name, m)
    return TrialSet(trials, next(iter(steps)), plant_name, plant_hash, info)


def channel_trials(store, channel: str, trial_ids: Sequence[int] | None = None) -> TrialSet:
    """The channel's approved trials (or ``trial_ids``) as identification takes them: the
    channel's own input column and every output."""
    ids = list(store.approved_trials(channel) if trial_ids is None else trial_ids)
    if not ids:
        raise BadInput(f"channel: no approved trials for channel {channel}")
    data = load_trials(store, ids)
    data.plant.check_channel(channel, combined=False)
    k = data.plant.input_index(channel)
    trials = [ChannelTrial(t.trial_id, t.du[:, [k]], t.dy) for t in data.trials]
    return TrialSet(trials, data.dt_s, data.plant_name, data.plant_hash, data.plant)


def identify_channel(store, channel: str, *, order: int | None = None, ts_s: float = 1.0,
                     horizon: int = 20, method: str = "moesp", refine: bool = False,
                     holdout_every: int = 5, not_excited: Sequence[str] = (),
                     campaign_id: int | None = None) -> IdentifiedChannel:
    """Identify and store the SIMO model of ``channel`` from its approved trials.

    Parameters
    ----------
    store : a store (see :class:`lim.core.sweep.TrialSink`; ``lim.data.Store``)
    channel : str
        A channel of the trials' plant (the input varied).
    order : int, optional
        Manual model order; automatic from the singular values when omitted.
    ts_s : float
        Identification sample time [s] (trials are decimated to it, anti-aliased).
    horizon, method, refine, holdout_every
        As :func:`lim.core.identification.identify_simo`.
    not_excited : sequence of str
        Outputs not to fit in this channel (reported as not excited), e.g. the speed lost
        in turns of a symmetric ship; the others follow the data-driven rule.
    campaign_id : int, optional
        Recorded in the model's provenance.

    Raises
    ------
    BadInput
        No approved trials for the channel, mixed steps or plants, bad options, too little
        data for the order.
    """
    return identify_trials(store, channel, None, campaign_id=campaign_id, order=order,
                           ts_s=ts_s, horizon=horizon, method=method, refine=refine,
                           holdout_every=holdout_every, not_excited=not_excited)


def identify_trials(store, channel: str, trial_ids: Sequence[int] | None, *,
                    campaign_id: int | None = None, not_excited: Sequence[str] = (),
                    **options) -> IdentifiedChannel:
    """Like :func:`identify_channel`, on ``trial_ids`` (default: every approved trial)."""
    data = channel_trials(store, channel, trial_ids)
    plant = data.plant
    names = plant.output_names
    skip = tuple(not_excited or ())
    unknown = sorted(set(skip) - set(names))
    if unknown:
        raise BadInput(f"not_excited: unknown output {unknown[0]!r} "
                       f"(outputs: {', '.join(names)})")
    if set(skip) >= set(names):
        raise BadInput(f"not_excited: {', '.join(skip)} leaves no output to identify")
    if skip:  # the analyst's call overrides the data-driven rule for these outputs only
        by_data = excited_outputs([t.dy for t in data.trials], DEFAULT_NOISE_FLOOR)
        options["excited"] = tuple(bool(e) and name not in skip
                                   for name, e in zip(names, by_data, strict=True))
    inp = plant.input(channel)
    model = identify_simo(data.trials, inp.deviation_name, dt_s=data.dt_s,
                          output_names=names, output_units=plant.output_units,
                          input_unit=inp.unit, **options)
    ids = [int(t.trial_id) for t in data.trials]
    provenance = {"campaign_id": campaign_id, "trial_ids": ids,
                  "estimation_ids": [int(i) for i in model.estimation_ids],
                  "holdout_ids": [int(i) for i in model.holdout_ids],
                  "dt_s": data.dt_s, "plant_name": data.plant_name,
                  "plant_hash": data.plant_hash, "software_version": __version__}
    model_id = store.save_model("simo", channel, model.order, model.ts_s, model.to_dict(),
                                options=model.options, provenance=provenance, fit=model.fit)
    return IdentifiedChannel(model_id, model, ids)


def simo_from_store(store, model_id: int) -> SimoModel:
    """The :class:`SimoModel` stored under ``model_id``."""
    row = store.get_model(model_id)
    if row["kind"] != "simo":
        raise BadInput(f"model {model_id}: a {row['kind']} model, not a SIMO model")
    return SimoModel.from_dict(row["payload"])


def mean_fit(fit: dict) -> float | None:
    """Mean of the non-null fits [%], ``None`` when nothing was fitted."""
    values = [v for v in fit.values() if v is not None]
    return float(np.mean(values)) if values else None


# ----------------------------------------------------------------- merge, validate, export

def operating_point_of(plant) -> dict:
    """The operating point a LIM is exported with: every input's value, and ``u_mps``.

    ``plant`` is a :class:`~lim.core.plant.Plant` or a :class:`PlantInfo`.
    """
    info = plant if isinstance(plant, PlantInfo) else plant.info()
    return {**{i.name: i.operating for i in info.inputs}, "u_mps": info.speed_mps}


def merge_models(store, model_ids: dict, reduce_tol: float | None = None,
                 operating_point: dict | None = None) -> tuple[int, LimModel]:
    """Merge the SIMO models ``{channel: id}`` into the MIMO LIM and store it.

    Parameters
    ----------
    operating_point : dict, optional
        Of the plant the trials came from; by default from its stored declaration.

    Raises
    ------
    BadInput
        A model is not a SIMO model, or the models come from different plants.
    """
    rows = {ch: store.get_model(i) for ch, i in model_ids.items()}
    for ch, row in rows.items():
        if row["kind"] != "simo" or row["channel"] != ch:
            raise BadInput(f"model {row['id']}: not a SIMO model of channel {ch}")
    hashes = {row["provenance"].get("plant_hash") for row in rows.values()}
    if len(hashes) > 1:
        raise BadInput(f"SIMO models {sorted(model_ids.values())} come from different plants "
                       f"({', '.join(sorted(map(str, hashes)))}): identify every channel on "
                       "one plant")
    first = next(iter(rows.values()))["provenance"]
    plant = plant_info_of(store, first.get("plant_hash"), first.get("plant_name"))
    order = [ch for ch in plant.input_names if ch in rows]
    simos = [SimoModel.from_dict(rows[ch]["payload"]) for ch in order]
    model = merge(simos, operating_point=operating_point or operating_point_of(plant),
                  provenance={"simo_model_ids": dict(model_ids),
                              "plant_name": first.get("plant_name"),
                              "plant_hash": first.get("plant_hash"),
                              "campaign_id": first.get("campaign_id")},
                  reduce_tol=reduce_tol)
    model_id = store.save_model("mimo", None, model.order, model.ts_s, model_to_dict(model),
                                options={"reduce_tol": reduce_tol},
                                provenance=model.provenance)
    return model_id, model


def merge_latest(store, reduce_tol: float | None = None, operating_point: dict | None = None
                 ) -> tuple[int, LimModel]:
    """Merge the newest SIMO model of each channel of the newest SIMO model's plant."""
    newest = store.latest_model("simo")
    if newest is not None:
        prov = newest["provenance"]
    else:  # no model yet: name the first channel of the plant the trials are of
        plants = [p for p in store.list_plants() if p["trials"]]
        prov = {"plant_hash": plants[0]["hash"] if len(plants) == 1 else None,
                "plant_name": plants[0]["name"] if len(plants) == 1 else None}
    plant = plant_info_of(store, prov.get("plant_hash"), prov.get("plant_name"))
    ids = {}
    for channel in plant.channel_names:
        row = store.latest_model("simo", channel)
        if row is None or row["provenance"].get("plant_hash") != prov.get("plant_hash"):
            raise BadInput(f"no SIMO model for channel {channel} of plant {plant.name}: run "
                           f"lim-core identify --channel {channel} first")
        ids[channel] = row["id"]
    return merge_models(store, ids, reduce_tol, operating_point)


def model_from_store(store, model_id: int | None = None) -> tuple[int, LimModel]:
    """The stored model ``model_id`` (default: the newest MIMO model) as a :class:`LimModel`.

    A SIMO model becomes a one-input LIM whose provenance names its channel, as a merged
    model's does.
    """
    if model_id is None:
        row = store.latest_model("mimo")
        if row is None:
            raise BadInput("no MIMO model stored: run lim-core merge first")
    else:
        row = store.get_model(model_id)
    if row["kind"] == "mimo":
        return row["id"], model_from_dict(row["payload"])
    simo = SimoModel.from_dict(row["payload"])
    prov = row["provenance"]
    plant = plant_info_of(store, prov.get("plant_hash"), prov.get("plant_name"))
    return row["id"], merge([simo], operating_point=operating_point_of(plant),
                            provenance=prov)


@dataclass(frozen=True)
class ValidationReport:
    """Fits [%] of a model: on each channel's held-out trials and on combined trials.

    An output a channel's SIMO model does not fit (not excited) is ``None`` in that channel's
    fits, never a number.
    """

    model_id: int
    holdout: dict
    """Channel -> {output: fit}, on the approved trials held out from estimation."""
    holdout_on: dict
    """Channel -> ``"holdout"``, or ``"estimation"`` when nothing was held out."""
    combined: dict | None
    """{output: fit} on trials where every input varies; ``None`` when there are none."""
    combined_ids: list
    combined_selection: str
    """``"approved"`` or ``"passed screening"``: which combined trials were used."""
    output_names: tuple[str, ...] = ()

    @property
    def fit(self) -> dict:
        """The headline fit: on combined trials when there are some, else the mean hold-out
        over the channels that fit each output."""
        if self.combined is not None:
            return self.combined
        return {k: _mean([h.get(k) for h in self.holdout.values()])
                for k in self.output_names}


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def combined_trial_ids(store, plant_hash: str | None = None) -> tuple[list[int], str]:
    """Trials where every input varies (of ``plant_hash`` when given): the approved ones,
    else those that passed screening."""
    def mine(rows):
        return [r["id"] for r in rows if plant_hash is None or r.get("plant_hash") == plant_hash]

    approved = mine(store.list_trials(channel=COMBINED, decision="approve"))
    if approved:
        return approved, "approved"
    return mine(store.list_trials(channel=COMBINED, passed=True)), "passed screening"


def validate_model(store, model_id: int | None = None) -> ValidationReport:
    """Validate a stored model and store the fits (one validation row per trial set)."""
    model_id, model = model_from_store(store, model_id)
    plant = plant_info_of(store, model.provenance.get("plant_hash"),
                          model.provenance.get("plant_name"))
    by_deviation = {i.deviation_name: i.name for i in plant.inputs}
    columns = [plant.input_index(by_deviation[n]) for n in model.input_names]
    holdout, holdout_on = {}, {}
    for input_name, info in (model.provenance.get("channels") or {}).items():
        channel = by_deviation[input_name]
        on = "holdout" if info.get("holdout_ids") else "estimation"
        ids = info.get("holdout_ids") or info.get("estimation_ids") or []
        if not ids:
            continue
        data = load_trials(store, ids, columns)
        fit = validate(model, data.trials, data.dt_s).fit
        excited = info.get("excited") or [True] * len(model.output_names)
        fit = {k: (v if e else None) for (k, v), e in zip(fit.items(), excited, strict=True)}
        holdout[channel], holdout_on[channel] = fit, on
        store.save_validation(model_id, fit, ids, label=f"{on} {channel}")
    combined, ids, how = None, [], ""
    if model.B.shape[1] == len(plant.inputs) > 1:
        ids, how = combined_trial_ids(store, model.provenance.get("plant_hash"))
        if ids:
            data = load_trials(store, ids, columns)
            combined = validate(model, data.trials, data.dt_s).fit
            store.save_validation(model_id, combined, ids, label=f"combined ({how})")
    return ValidationReport(model_id, holdout, holdout_on, combined, ids, how,
                            model.output_names)


def export_model(store, model_id: int | None, path: str, fmt: str | None = None,
                 overwrite: bool = False) -> str:
    """Write a stored model (default: the newest MIMO) as json, mat or npz; returns the path.

    An existing file is replaced only with ``overwrite``.
    """
    _, model = model_from_store(store, model_id)
    return str(export(model, path, fmt, overwrite=overwrite))
