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
from lim.core.trial import OUTPUT_NAMES

CHANNEL_INPUTS = {"n": "dn", "delta": "ddelta"}
"""Input deviation identified in each channel."""

CHANNEL_COLUMNS = {"n": 0, "delta": 1}
"""Column of each channel's input in a trial's ``du``: the input order of the default plant,
which a plant identified channel by channel keeps (inputs ``n`` then ``delta``)."""

_CHANNEL_OF_INPUT = {v: k for k, v in CHANNEL_INPUTS.items()}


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


def load_trials(store, trial_ids: Sequence[int], columns: Sequence[int]) -> TrialSet:
    """Read trials, keeping the input ``columns`` of each ``du``.

    Raises
    ------
    BadInput
        No trials; trials with different time steps or from different plants (they cannot
        form one identification data set: decimation and the model would be wrong).
    """
    if not trial_ids:
        raise BadInput("no trials given")
    trials, steps, plants = [], {}, {}
    for tid in trial_ids:
        stored = store.get_trial(tid)
        r = stored.result
        steps.setdefault(round(float(r.t_s[1] - r.t_s[0]), 12), tid)
        plants.setdefault(stored.plant_hash, (tid, stored.plant_name))
        trials.append(ChannelTrial(tid, r.du[:, list(columns)], r.dy))
    if len(steps) > 1:
        detail = ", ".join(f"{dt:g} s (trial {tid})" for dt, tid in steps.items())
        raise BadInput(f"trials with different time steps cannot be identified together: "
                       f"{detail}")
    if len(plants) > 1:
        detail = ", ".join(f"{name} {h} (trial {tid})" for h, (tid, name) in plants.items())
        raise BadInput(f"trials of different plants cannot be identified together: {detail}")
    (plant_hash, (_, plant_name)), = plants.items()
    return TrialSet(trials, next(iter(steps)), plant_name, plant_hash)


def channel_trials(store, channel: str, trial_ids: Sequence[int] | None = None) -> TrialSet:
    """The channel's approved trials (or ``trial_ids``) as identification takes them."""
    if channel not in CHANNEL_INPUTS:
        raise BadInput(f"--channel: expected n or delta, got {channel!r}")
    ids = list(store.approved_trials(channel) if trial_ids is None else trial_ids)
    if not ids:
        raise BadInput(f"no approved trials for channel {channel}")
    return load_trials(store, ids, [CHANNEL_COLUMNS[channel]])


def identify_channel(store, channel: str, *, order: int | None = None, ts_s: float = 1.0,
                     horizon: int = 20, method: str = "moesp", refine: bool = False,
                     holdout_every: int = 5, not_excited: Sequence[str] = (),
                     campaign_id: int | None = None) -> IdentifiedChannel:
    """Identify and store the SIMO model of ``channel`` from its approved trials.

    Parameters
    ----------
    store : lim.data.store.Store
    channel : str
        ``"n"`` or ``"delta"``.
    order : int, optional
        Manual model order; automatic from the singular values when omitted.
    ts_s : float
        Identification sample time [s] (trials are decimated to it, anti-aliased).
    horizon, method, refine, holdout_every
        As :func:`lim.core.identification.identify_simo`.
    not_excited : sequence of str
        Outputs not to fit in this channel (reported as not excited), e.g. ``["dx"]`` in
        channel delta of a symmetric ship; the others follow the data-driven rule.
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
    skip = tuple(not_excited or ())
    unknown = sorted(set(skip) - set(OUTPUT_NAMES))
    if unknown:
        raise BadInput(f"--not-excited: unknown output {unknown[0]!r} "
                       f"(outputs: {', '.join(OUTPUT_NAMES)})")
    if set(skip) >= set(OUTPUT_NAMES):
        raise BadInput(f"--not-excited: {', '.join(skip)} leaves no output to identify")
    if skip:  # the analyst's call overrides the data-driven rule for these outputs only
        by_data = excited_outputs([t.dy for t in data.trials], DEFAULT_NOISE_FLOOR)
        options["excited"] = tuple(bool(e) and name not in skip
                                   for name, e in zip(OUTPUT_NAMES, by_data, strict=True))
    model = identify_simo(data.trials, CHANNEL_INPUTS[channel], dt_s=data.dt_s, **options)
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
    """The operating point a LIM is exported with: ``n``, ``delta_deg``, ``u_mps``."""
    op = plant.operating_point
    return {"n": op.inputs.get("n"), "delta_deg": op.inputs.get("delta"),
            "u_mps": op.speed_mps}


def _default_operating_point() -> dict:
    from lim.core.plant import load_plant

    return operating_point_of(load_plant(None))


def merge_models(store, model_ids: dict, reduce_tol: float | None = None,
                 operating_point: dict | None = None) -> tuple[int, LimModel]:
    """Merge the SIMO models ``{"n": id, "delta": id}`` into the MIMO LIM and store it.

    Parameters
    ----------
    operating_point : dict, optional
        ``n``, ``delta_deg``, ``u_mps`` of the plant the trials came from; the default
        plant's when omitted.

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
                       f"({', '.join(sorted(map(str, hashes)))}): identify both channels on "
                       "one plant")
    first = next(iter(rows.values()))["provenance"]
    simos = [SimoModel.from_dict(rows[ch]["payload"]) for ch in CHANNEL_INPUTS if ch in rows]
    model = merge(simos, operating_point=operating_point or _default_operating_point(),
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
    """Merge the newest SIMO model of each channel (see :func:`merge_models`)."""
    ids = {}
    for channel in CHANNEL_INPUTS:
        row = store.latest_model("simo", channel)
        if row is None:
            raise BadInput(f"no SIMO model for channel {channel}: run lim-core identify "
                           f"--channel {channel} first")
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
    return row["id"], merge([simo], operating_point=_default_operating_point(),
                            provenance=row["provenance"])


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
    """{output: fit} on trials where both inputs vary; ``None`` when there are none."""
    combined_ids: list
    combined_selection: str
    """``"approved"`` or ``"passed screening"``: which combined trials were used."""

    @property
    def fit(self) -> dict:
        """The headline fit: on combined trials when there are some, else the mean hold-out
        over the channels that fit each output."""
        if self.combined is not None:
            return self.combined
        return {k: _mean([h.get(k) for h in self.holdout.values()]) for k in OUTPUT_NAMES}


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def combined_trial_ids(store) -> tuple[list[int], str]:
    """Trials where both inputs vary: the approved ones, else those that passed screening."""
    ids = store.approved_trials("both")
    if ids:
        return ids, "approved"
    return [r["id"] for r in store.list_trials(channel="both", passed=True)], "passed screening"


def validate_model(store, model_id: int | None = None) -> ValidationReport:
    """Validate a stored model and store the fits (one validation row per trial set)."""
    model_id, model = model_from_store(store, model_id)
    columns = [CHANNEL_COLUMNS[_CHANNEL_OF_INPUT[n]] for n in model.input_names]
    holdout, holdout_on = {}, {}
    for input_name, info in (model.provenance.get("channels") or {}).items():
        channel = _CHANNEL_OF_INPUT[input_name]
        on = "holdout" if info.get("holdout_ids") else "estimation"
        ids = info.get("holdout_ids") or info.get("estimation_ids") or []
        if not ids:
            continue
        data = load_trials(store, ids, columns)
        fit = validate(model, data.trials, data.dt_s).fit
        excited = info.get("excited") or [True] * len(OUTPUT_NAMES)
        fit = {k: (v if e else None) for (k, v), e in zip(fit.items(), excited, strict=True)}
        holdout[channel], holdout_on[channel] = fit, on
        store.save_validation(model_id, fit, ids, label=f"{on} {channel}")
    combined, ids, how = None, [], ""
    if model.B.shape[1] == len(CHANNEL_INPUTS):
        ids, how = combined_trial_ids(store)
        if ids:
            data = load_trials(store, ids, columns)
            combined = validate(model, data.trials, data.dt_s).fit
            store.save_validation(model_id, combined, ids, label=f"combined ({how})")
    return ValidationReport(model_id, holdout, holdout_on, combined, ids, how)


def export_model(store, model_id: int | None, path: str, fmt: str | None = None,
                 overwrite: bool = False) -> str:
    """Write a stored model (default: the newest MIMO) as json, mat or npz; returns the path.

    An existing file is replaced only with ``overwrite``.
    """
    _, model = model_from_store(store, model_id)
    return str(export(model, path, fmt, overwrite=overwrite))
