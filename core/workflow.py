"""The store-backed steps of the method, shared by ``lim-core`` and ``lim-tui``.

Each function takes an open store (:class:`lim.data.store.Store`) and does one step of the
paper's algorithm on what is stored: identify a channel from its approved trials, merge the
latest SIMO models into the MIMO LIM, validate a model, export it. Nothing here prints.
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


@dataclass(frozen=True)
class IdentifiedChannel:
    """A SIMO model identified from the store, and the id it was stored under."""

    model_id: int
    model: SimoModel
    trial_ids: list[int]


def channel_trials(store, channel: str, trial_ids: Sequence[int] | None = None
                   ) -> list[ChannelTrial]:
    """The channel's approved trials (or ``trial_ids``) as identification takes them.

    The input column is :data:`CHANNEL_COLUMNS` of the channel.
    """
    if channel not in CHANNEL_INPUTS:
        raise BadInput(f"--channel: expected n or delta, got {channel!r}")
    ids = list(store.approved_trials(channel) if trial_ids is None else trial_ids)
    if not ids:
        raise BadInput(f"no approved trials for channel {channel}")
    column = CHANNEL_COLUMNS[channel]
    out = []
    for tid in ids:
        r = store.get_trial(tid).result
        out.append(ChannelTrial(tid, r.du[:, [column]], r.dy))
    return out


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
        No approved trials for the channel, bad options, too little data for the order.
    """
    trials = channel_trials(store, channel)
    options = {"order": order, "ts_s": ts_s, "horizon": horizon, "method": method,
               "refine": refine, "holdout_every": holdout_every, "not_excited": not_excited}
    return _identify_and_store(store, channel, trials, campaign_id, options)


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


def identify_trials(store, channel: str, trial_ids: Sequence[int], *, campaign_id=None,
                    **options) -> IdentifiedChannel:
    """Like :func:`identify_channel`, on the given approved ``trial_ids`` only."""
    trials = channel_trials(store, channel, trial_ids)
    return _identify_and_store(store, channel, trials, campaign_id, options)


def _identify_and_store(store, channel, trials, campaign_id, options) -> IdentifiedChannel:
    first = store.get_trial(trials[0].trial_id)
    dt_s = float(first.result.t_s[1] - first.result.t_s[0])
    options = dict(options)
    skip = tuple(options.pop("not_excited", ()) or ())
    unknown = sorted(set(skip) - set(OUTPUT_NAMES))
    if unknown:
        raise BadInput(f"--not-excited: unknown output {unknown[0]!r} "
                       f"(outputs: {', '.join(OUTPUT_NAMES)})")
    if skip:  # the analyst's call overrides the data-driven rule for these outputs only
        by_data = excited_outputs([t.dy for t in trials], DEFAULT_NOISE_FLOOR)
        options["excited"] = tuple(bool(e) and name not in skip
                                   for name, e in zip(OUTPUT_NAMES, by_data, strict=True))
    model = identify_simo(trials, CHANNEL_INPUTS[channel], dt_s=dt_s, **options)
    ids = [int(t.trial_id) for t in trials]
    provenance = {"campaign_id": campaign_id, "trial_ids": ids,
                  "estimation_ids": [int(i) for i in model.estimation_ids],
                  "holdout_ids": [int(i) for i in model.holdout_ids],
                  "plant_name": first.plant_name, "plant_hash": first.plant_hash,
                  "software_version": __version__}
    model_id = store.save_model("simo", channel, model.order, model.ts_s, model.to_dict(),
                                options=model.options, provenance=provenance, fit=model.fit)
    return IdentifiedChannel(model_id, model, ids)


# ----------------------------------------------------------------- merge, validate, export

def merge_latest(store, reduce_tol: float | None = None, operating_point: dict | None = None
                 ) -> tuple[int, LimModel]:
    """Merge the newest SIMO model of each channel into the MIMO LIM and store it.

    Raises
    ------
    BadInput
        A channel has no identified model yet.
    """
    simos, ids = [], {}
    for channel in CHANNEL_INPUTS:
        row = store.latest_model("simo", channel)
        if row is None:
            raise BadInput(f"no SIMO model for channel {channel}: run lim-core identify "
                           f"--channel {channel} first")
        simos.append(SimoModel.from_dict(row["payload"]))
        ids[channel] = row["id"]
    plant = {k: store.get_model(i)["provenance"].get(k) for i in ids.values()
             for k in ("plant_name", "plant_hash")}
    model = merge(simos, operating_point=operating_point or _operating_point(),
                  provenance={"simo_model_ids": ids, **plant}, reduce_tol=reduce_tol)
    model_id = store.save_model("mimo", None, model.order, model.ts_s, model_to_dict(model),
                                options={"reduce_tol": reduce_tol},
                                provenance=model.provenance)
    return model_id, model


def _operating_point() -> dict:
    from lim.core.plant import load_plant

    op = load_plant(None).operating_point
    return {"n": op.inputs["n"], "delta_deg": op.inputs["delta"], "u_mps": op.speed_mps}


def model_from_store(store, model_id: int | None = None) -> tuple[int, LimModel]:
    """The stored model ``model_id`` (default: the newest MIMO model) as a :class:`LimModel`.

    A SIMO model becomes a one-input LIM.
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
    return row["id"], merge([simo], operating_point=_operating_point(),
                            provenance=row["provenance"])


@dataclass(frozen=True)
class ValidationReport:
    """Fits [%] of a model: on each channel's held-out trials and on combined trials."""

    model_id: int
    holdout: dict
    """Channel -> {output: fit}, on the approved trials held out from estimation."""
    combined: dict | None
    """{output: fit} on trials where both inputs vary; ``None`` when there are none."""
    combined_ids: list
    combined_selection: str
    """``"approved"`` or ``"passed screening"``: which combined trials were used."""

    @property
    def fit(self) -> dict:
        """The headline fit: on combined trials when there are some, else the mean hold-out."""
        if self.combined is not None:
            return self.combined
        outputs = next(iter(self.holdout.values()), {})
        return {k: _mean([h.get(k) for h in self.holdout.values()]) for k in outputs}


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
    row = store.get_model(model_id)
    holdout = {}
    channels = row["provenance"].get("channels") or {}
    for input_name, info in channels.items():
        channel = _CHANNEL_OF_INPUT[input_name]
        ids = info.get("holdout_ids") or info.get("estimation_ids") or []
        if not ids:
            continue
        trials = _model_trials(store, model, ids)
        v = validate(model, trials, _step(store, ids[0]))
        holdout[channel] = v.fit
        store.save_validation(model_id, v.fit, ids, label=f"holdout {channel}")
    combined, ids, how = None, [], ""
    if model.B.shape[1] == len(CHANNEL_INPUTS):
        ids, how = combined_trial_ids(store)
        if ids:
            v = validate(model, _model_trials(store, model, ids), _step(store, ids[0]))
            combined = v.fit
            store.save_validation(model_id, v.fit, ids, label=f"combined ({how})")
    return ValidationReport(model_id, holdout, combined, ids, how)


_CHANNEL_OF_INPUT = {v: k for k, v in CHANNEL_INPUTS.items()}


def _model_trials(store, model: LimModel, ids: Sequence[int]) -> list[ChannelTrial]:
    cols = [CHANNEL_COLUMNS[_CHANNEL_OF_INPUT[n]] for n in model.input_names]
    out = []
    for tid in ids:
        r = store.get_trial(tid).result
        out.append(ChannelTrial(tid, r.du[:, cols], r.dy))
    return out


def _step(store, trial_id: int) -> float:
    t = store.get_trial(trial_id).result.t_s
    return float(t[1] - t[0])


def export_model(store, model_id: int | None, path: str, fmt: str | None = None) -> str:
    """Write a stored model (default: the newest MIMO) as json, mat or npz; returns the path."""
    _, model = model_from_store(store, model_id)
    return str(export(model, path, fmt))
