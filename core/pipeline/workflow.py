"""The store-backed steps of the method, shared by ``lim-core``, ``lim-core batch`` and ``lim-tui``.

Each function takes an open store (a :class:`lim.core.base.ports.WorkflowStore`, as
``lim.data.Store`` is; this module never imports it) and does one step of the paper's
algorithm on what is stored: identify a channel from its approved trials, merge channel models
into the MIMO LIM, validate a model, export it. Every model is judged the way an MPC uses it
(:func:`lim.core.ident.checks.check_model`: from rest, k steps ahead, poles, held steps against
the plant when its code can be loaded), and stored with those checks. Nothing here prints.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from lim.core.base import version
from lim.core.base.errors import BadInput, Hint, LimError
from lim.core.base.names import COMBINED
from lim.core.base.output_file import check_output
from lim.core.base.ports import WorkflowStore
from lim.core.ident.checks import HORIZONS_S, check_horizons, check_model, headline, pole_report
from lim.core.ident.coupled import coupled_merge
from lim.core.ident.data import ChannelTrial, at_rest, content_order
from lim.core.ident.export import export, model_from_dict, model_to_dict
from lim.core.ident.identification import (
    LEGACY_HOLDOUT_RULE,
    check_options,
    holdout_split,
    identify_channel_model,
)
from lim.core.ident.model import LimModel, merge
from lim.core.plant.info import PlantInfo
from lim.core.plant.stored import plant_info_of, plant_of


@dataclass(frozen=True)
class IdentifiedChannel:
    """A channel model identified from the store, and the id it was stored under."""
    model_id: int
    model: LimModel
    trial_ids: list[int]


@dataclass(frozen=True)
class TrialSet:
    """Stored trials ready for identification or validation: one step, one plant."""
    trials: list[ChannelTrial]
    dt_s: float
    plant_name: str | None
    plant_hash: str | None
    plant: PlantInfo


def load_trials(store: WorkflowStore, trial_ids: Sequence[int]) -> TrialSet:
    """Read trials with every input column, the achieved inputs and the rest test, each
    with its stored content key, in content-key order (never in the order of the ids: a
    sweep on several processes stores trials in the order they finish).

    Raises
    ------
    BadInput
        No trials; trials with different time steps or from different plants (they cannot
        form one identification data set: decimation and the model would be wrong).
    """
    if not trial_ids:
        raise BadInput("none given", param="trial_ids")
    trials: list[ChannelTrial] = []
    steps: dict[float, int] = {}
    plants: dict[str | None, tuple[int, str | None, int]] = {}
    for tid in trial_ids:
        stored = store.trials.get(tid)
        r = stored.result
        dt = round(float(r.t_s[1] - r.t_s[0]), 12)
        steps.setdefault(dt, tid)
        plants.setdefault(stored.plant_hash, (tid, stored.plant_name, r.du.shape[1]))
        rest = (True if r.source == "simulated" or r.meta.get("starts_at_rest")
                else at_rest(r.du, r.dy, dt))  # measured after a steady run-in: at rest
        trials.append(ChannelTrial(tid, r.du, r.dy, r.ua, rest, key=stored.key))
    if len(steps) > 1:
        detail = ", ".join(f"{dt:g} s (trial {tid})" for dt, tid in steps.items())
        raise BadInput(f"trials with different time steps cannot be identified together: "
                       f"{detail}", param="trial_ids")
    if len(plants) > 1:
        detail = ", ".join(f"{name} {h} (trial {tid})" for h, (tid, name, _) in plants.items())
        raise BadInput(f"trials of different plants cannot be identified together: {detail}",
                       param="trial_ids")
    (plant_hash, (_, plant_name, m)), = plants.items()
    info = plant_info_of(store, plant_hash, plant_name, m)
    return TrialSet(content_order(trials), next(iter(steps)), plant_name, plant_hash, info)


def channel_trials(store: WorkflowStore, channel: str, trial_ids: Sequence[int] | None = None,
                   any_decision: bool = False) -> TrialSet:
    """The channel's approved trials (or ``trial_ids``) as identification takes them.

    Approved: in a four-eyes campaign, agreed on or resolved as approve by its reviewers;
    ``any_decision`` takes every trial whose current decision is approve.
    """
    ids = list(store.trials.approved(channel, any_decision) if trial_ids is None
               else trial_ids)
    if not ids and trial_ids is None and not any_decision:
        single = len(store.trials.approved(channel, any_decision=True))
        if single:  # four eyes: approved, but not by two reviewers
            raise BadInput(f"no trials of channel {channel} approved by two reviewers or on "
                           f"resolution ({single} approved by one)", param="channel",
                           value=channel, hint=Hint("any_decision", "to use them"))
    if not ids:
        raise BadInput(f"no approved trials for channel {channel}", param="channel",
                       value=channel)
    data = load_trials(store, ids)
    data.plant.check_channel(channel, combined=False)
    return data


def operating_point_of(plant) -> dict:
    """The operating point a LIM is exported with: every input's value, and ``u_mps``.

    ``plant`` is a :class:`~lim.core.plant.Plant` or a :class:`PlantInfo`.
    """
    info = plant if isinstance(plant, PlantInfo) else plant.info()
    return {**{i.name: i.operating for i in info.inputs}, "u_mps": info.speed_mps}


# ----------------------------------------------------------------- identify

def identify_channel(store: WorkflowStore, channel: str, **options) -> IdentifiedChannel:
    """Identify and store the model of ``channel`` from its approved trials.

    Options are those of :func:`identify_trials`.
    """
    return identify_trials(store, channel, None, **options)


def identify_trials(store: WorkflowStore, channel: str, trial_ids: Sequence[int] | None, *,
                    campaign_id: int | None = None, horizons_s: Sequence[float] | None = None,
                    any_decision: bool = False, **options) -> IdentifiedChannel:
    """Identify a channel from ``trial_ids`` (default: its approved trials), check the model
    on the held-out trials (every one when none is held out, labelled so) and store both.

    Parameters
    ----------
    store : WorkflowStore
    channel : str
        A channel of the trials' plant (the input varied).
    campaign_id : int, optional
        Recorded in the model's provenance.
    horizons_s : sequence of float, optional
        The k-step horizons of the checks [s], refused unless they fit the trials; default
        :data:`~lim.core.ident.checks.HORIZONS_S`, those that do not fit skipped with a
        warning in the checks.
    any_decision : bool
        Without ``trial_ids``: every trial whose current decision is approve, also in a
        four-eyes campaign where its two reviewers have not agreed (default: agreed or
        resolved ones only there).
    **options
        Of :func:`lim.core.ident.identification.identify_channel_model`: ``method``,
        ``input_map``, ``order``, ``ts_s``, ``horizon``, ``subspace_method``, ``refine``,
        ``holdout_every``, ``not_excited``, ``x0``, ``progress`` (each order scanned; the
        checks are reported as the last stage).

    Raises
    ------
    BadInput
        No approved trials for the channel, mixed steps or plants, bad options.
    """
    data = channel_trials(store, channel, trial_ids, any_decision)
    shortest_s = data.dt_s * (min(len(t.dy) for t in data.trials) - 1) if data.trials else 0.0
    if data.trials:  # every option, the checks' horizons included, before the work
        keys = ("ts_s", "horizon", "order", "holdout_every", "method", "subspace_method")
        check_options(shortest_s, data.dt_s, n_outputs=len(data.plant.outputs),
                      horizons_s=horizons_s,  # None: the defaults, checked as they apply
                      **{k: options[k] for k in keys if options.get(k) is not None})
    model = identify_channel_model(data.trials, data.plant, channel, dt_s=data.dt_s,
                                   **options)
    model.operating_point = operating_point_of(data.plant)
    ids = [int(t.trial_id) for t in data.trials]
    held = set(model.identification["holdout_ids"])
    on = "holdout" if held else "estimation"
    check_on = [t for t in data.trials if t.trial_id in held] or data.trials
    if options.get("progress"):
        options["progress"](f"check the model on {len(check_on)} trials", 1, 1)
    model.checks = check_model(model, check_on, data.dt_s, plant=plant_of(store,
                                                                          data.plant_hash),
                               horizons_s=horizons_s or HORIZONS_S)
    model.checks["on"] = on
    model.provenance.update({"campaign_id": campaign_id, "trial_ids": ids,
                             "trial_keys": [t.key for t in data.trials],
                             "dt_s": data.dt_s, "plant_name": data.plant_name,
                             "plant_hash": data.plant_hash,
                             "software_version": version.__version__})
    model_id = store.models.save("simo", channel, model.order, model.ts_s, model_to_dict(model),
                                 options=model.identification.get("options"),
                                 provenance=model.provenance, fit=headline(model.checks))
    return IdentifiedChannel(model_id, model, ids)


# ----------------------------------------------------------------- stored models

def model_from_row(row: dict) -> LimModel:
    """A stored model (either kind) as a :class:`LimModel`; models stored by lim 0.1 (before
    the input map and the checks) are read as plain-deviation models."""
    payload = row["payload"]
    if isinstance(payload, dict) and payload.get("format"):
        return model_from_dict(payload)
    return _legacy_channel_model(payload, row)


def _legacy_channel_model(d: dict, row: dict) -> LimModel:
    try:
        return LimModel(d["A"], d["B"], d["C"], d["D"], float(d["ts_s"]),
                        input_names=(d["input_name"],), input_units=(d.get("input_unit", ""),),
                        output_names=tuple(d["output_names"]),
                        output_units=tuple(d["output_units"]), excited=tuple(d["excited"]),
                        channel=row.get("channel"),
                        provenance={"software_commit": row.get("software_commit"),
                                    **(row.get("provenance") or {})},
                        identification={"method": "subspace (lim 0.1)",
                                        "holdout_rule": LEGACY_HOLDOUT_RULE,
                                        "order": d.get("order"),
                                        "order_reason": d.get("order_reason", ""),
                                        "estimation_ids": d.get("estimation_ids", []),
                                        "holdout_ids": d.get("holdout_ids", []),
                                        "singular_values": d.get("singular_values", [])})
    except (KeyError, TypeError, ValueError) as exc:
        raise LimError(f"model {row.get('id')}: a stored model lim cannot read ({exc})"
                       ) from None


def model_from_store(store: WorkflowStore, model_id: int | None = None) -> tuple[int, LimModel]:
    """The stored model ``model_id`` (default: the newest MIMO model)."""
    if model_id is None:
        row = store.models.latest("mimo")
        if row is None:
            raise BadInput("no MIMO model stored: run lim-core merge first")
    else:
        row = store.models.get(model_id)
    return row["id"], model_from_row(row)


def mean_fit(fit: dict) -> float | None:
    """Mean of the non-null fits [%], ``None`` when nothing was fitted."""
    values = [v for v in fit.values() if v is not None]
    return sum(values) / len(values) if values else None


# ----------------------------------------------------------------- merge

def merge_models(store: WorkflowStore, model_ids: dict, reduce_tol: float | None = None,
                 operating_point: dict | None = None,
                 coupled_trial_ids: Sequence[int] | None = None,
                 progress: Callable[[str, int, int], None] | None = None
                 ) -> tuple[int, LimModel]:
    """Merge the channel models ``{channel: id}`` into the MIMO LIM and store it.

    With ``coupled_trial_ids`` (combined trials), the merge is refined with the plant's
    scheduled inputs (:func:`lim.core.ident.coupled.coupled_merge`) on those trials; they are
    recorded in the model's provenance and left out of its combined checks.
    ``progress(stage, done, total)`` is called as the refinement loads and fits its trials;
    an exception it raises stops the merge before anything is stored.

    Raises
    ------
    BadInput
        A model is not a channel model, or the models come from different plants; for the
        refinement: trials that are not combined ones of the same plant, or a plant without
        scheduled inputs.
    """
    rows = {ch: store.models.get(i) for ch, i in model_ids.items()}
    for ch, row in rows.items():
        if row["kind"] != "simo" or row["channel"] != ch:
            raise BadInput(f"model {row['id']}: not a channel model of channel {ch}",
                           param="model_ids", value=row["id"])
    hashes = {row["provenance"].get("plant_hash") for row in rows.values()}
    if len(hashes) > 1:
        raise BadInput(f"models {sorted(model_ids.values())} come from different plants "
                       f"({', '.join(sorted(map(str, hashes)))}): identify every channel on "
                       "one plant", param="model_ids")
    first = next(iter(rows.values()))["provenance"]
    plant = plant_info_of(store, first.get("plant_hash"), first.get("plant_name"))
    order = [ch for ch in plant.input_names if ch in rows]
    models = [model_from_row(rows[ch]) for ch in order]
    prov = {"simo_model_ids": dict(model_ids), "plant_name": first.get("plant_name"),
            "plant_hash": first.get("plant_hash"), "campaign_id": first.get("campaign_id")}
    op = operating_point or operating_point_of(plant)
    if coupled_trial_ids is not None:

        if reduce_tol is not None:
            raise BadInput("the coupled refinement keeps the structure; reduce the plain "
                           "merge instead", param="reduce_tol", value=reduce_tol)
        if progress:
            progress("load the combined trials", 0, len(coupled_trial_ids))
        data = load_trials(store, list(coupled_trial_ids))
        if data.plant_hash != first.get("plant_hash"):
            raise BadInput("not trials of the models' plant", param="coupled_trial_ids")
        for t in coupled_trial_ids:
            if store.trials.get(t).channel != COMBINED:
                raise BadInput(f"trial {t} is not a combined trial (every input varies)",
                               param="coupled_trial_ids", value=t)
        model = coupled_merge(models, data.trials, data.dt_s, plant, op, prov,
                              progress=progress)
    else:
        model = merge(models, operating_point=op, provenance=prov, reduce_tol=reduce_tol)
    model = with_turn_geometry(model, plant)
    model_id = store.models.save("mimo", None, model.order, model.ts_s, model_to_dict(model),
                                 options={"reduce_tol": reduce_tol,
                                          "coupled": coupled_trial_ids is not None},
                                 provenance=model.provenance)
    return model_id, model


def with_turn_geometry(model: LimModel, plant: PlantInfo) -> LimModel:
    """A merged model with the along-track loss of a turn its plant declares
    (``combined.turn_geometry``, :func:`lim.core.ident.model.turn_loss`)."""
    declared = plant.combined.turn_geometry if plant.combined else ()
    if not declared or any(o not in model.output_names for o in declared):
        return model
    heading, along = declared
    return replace(model, turn_geometry={
        "heading": heading, "along": along, "speed_mps": float(plant.speed_mps),
        "heading_unit": "rad" if plant.unit_of(heading) == "rad" else "deg",
        "formula": f"{along} -= u0 * ts * sum(1 - cos({heading}))"})


def merge_latest(store: WorkflowStore, reduce_tol: float | None = None,
                 operating_point: dict | None = None, coupled: bool = False,
                 coupled_trial_ids: Sequence[int] | None = None,
                 progress: Callable[[str, int, int], None] | None = None
                 ) -> tuple[int, LimModel]:
    """Merge the newest channel model of each channel of the newest model's plant.

    ``coupled``: refine it (:func:`merge_models`) on ``coupled_trial_ids``, by default on
    half the approved combined trials of the plant (:func:`refinement_trials`; the rest stay
    for the checks); ``progress`` as :func:`merge_models`.
    """
    newest = store.models.latest("simo")
    if newest is not None:
        prov = newest["provenance"]
    else:  # no model yet: name the first channel of the plant the trials are of
        plants = [p for p in store.plants.list() if p["trials"]]
        prov = {"plant_hash": plants[0]["hash"] if len(plants) == 1 else None,
                "plant_name": plants[0]["name"] if len(plants) == 1 else None}
    plant = plant_info_of(store, prov.get("plant_hash"), prov.get("plant_name"))
    ids = {}
    for channel in plant.channel_names:
        row = store.models.latest("simo", channel)
        if row is None or row["provenance"].get("plant_hash") != prov.get("plant_hash"):
            raise BadInput(f"no SIMO model for channel {channel} of plant {plant.name}: "
                           "identify the channel first (lim-core identify)")
        ids[channel] = row["id"]
    if coupled and coupled_trial_ids is None:
        coupled_trial_ids = refinement_trials(store, prov.get("plant_hash"))
    return merge_models(store, ids, reduce_tol, operating_point,
                        coupled_trial_ids if coupled else None, progress=progress)


def refinement_trials(store: WorkflowStore, plant_hash: str | None) -> list[int]:
    """The combined trials a coupled merge is refined on by default: the estimation half of
    the plant's approved combined trials in a hold-out split by content key
    (:func:`~lim.core.ident.identification.holdout_split`, one in two held out for its
    checks), never chosen by id.

    Raises
    ------
    BadInput
        Fewer than two approved combined trials.
    """
    agreed = set(store.trials.approved(COMBINED))  # four eyes: agreed or resolved only
    rows = [r for r in store.trials.list(channel=COMBINED, decision="approve")
            if r.get("plant_hash") == plant_hash and r["id"] in agreed]
    if len(rows) < 2:
        raise BadInput(f"{len(rows)} approved combined trials; the coupled refinement "
                       "needs some to fit and some to check", param="coupled")
    return holdout_split([r["id"] for r in rows], 2, keys=[r["key"] for r in rows])[0]


# ----------------------------------------------------------------- validate

@dataclass(frozen=True)
class ValidationReport:
    """Model checks of a model: on each channel's held-out trials and on combined trials."""
    model_id: int
    holdout: dict
    """Channel -> the checks on its approved trials held out from estimation."""
    holdout_on: dict
    """Channel -> ``"holdout"``, or ``"estimation"`` when nothing was held out."""
    combined: dict | None
    """The checks on trials where every input varies; ``None`` when there are none."""
    combined_ids: list
    combined_selection: str
    """``"approved"`` or ``"passed screening"``: which combined trials were used."""
    output_names: tuple[str, ...] = ()
    warnings: list = field(default_factory=list)

    @property
    def fit(self) -> dict:
        """The headline fit from rest: on combined trials when there are some, else, per
        output, the mean over the channels that fit it."""
        if self.combined is not None:
            return self.combined["from_rest"]["pooled"]
        per = [c["from_rest"]["pooled"] for c in self.holdout.values()]
        return {k: _mean([h.get(k) for h in per]) for k in self.output_names}

    @property
    def stable(self) -> bool:
        """No unstable pole in any of the checks."""
        checks = [*self.holdout.values(), *([self.combined] if self.combined else [])]
        return all(not (c.get("poles") or {}).get("unstable") for c in checks)


def _mean(values):
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def combined_trial_ids(store: WorkflowStore, plant_hash: str | None = None
                       ) -> tuple[list[int], str]:
    """Trials where every input varies (of ``plant_hash`` when given): the approved ones,
    else those that passed screening."""
    def mine(rows):
        return [r["id"] for r in rows if plant_hash is None or r.get("plant_hash") == plant_hash]

    agreed = set(store.trials.approved(COMBINED))  # four eyes: agreed or resolved only
    approved = [i for i in mine(store.trials.list(channel=COMBINED, decision="approve"))
                if i in agreed]
    if approved:
        return approved, "approved"
    return mine(store.trials.list(channel=COMBINED, passed=True)), "passed screening"


def validate_model(store: WorkflowStore, model_id: int | None = None,
                   horizons_s: Sequence[float] | None = None,
                   exclude_ids: Sequence[int] = (),
                   progress: Callable[[str, int, int], None] | None = None
                   ) -> ValidationReport:
    """Check a stored model on each channel's held-out trials and on the combined trials,
    and store the checks (one validation row per trial set). Horizons (default
    :data:`~lim.core.ident.checks.HORIZONS_S`) longer than a set's trials are skipped there
    with a warning; given ones must be multiples of the model's sample time. Combined trials
    a refined model was fitted on (provenance ``coupled_trial_ids``) and ``exclude_ids`` are
    left out of the combined checks. ``progress(stage, done, total)`` is called before each
    trial set is checked."""
    model_id, model = model_from_store(store, model_id)
    if horizons_s is not None:
        check_horizons(horizons_s, model.ts_s, float("inf"))
    horizons_s = horizons_s or HORIZONS_S
    prov = model.provenance
    plant = plant_of(store, prov.get("plant_hash"))
    holdout, holdout_on, warnings = {}, {}, []
    channels = prov.get("channels") or {}
    if model.channel is not None:  # a channel model: its own record
        channels = {model.channel: {"identification": model.identification,
                                    "excited": list(model.excited)}}
    total = len(channels) + 1  # each channel's trials, then the combined ones
    for k, (channel, info) in enumerate(channels.items()):
        ident = info.get("identification") or {}
        held = ident.get("holdout_ids") or []
        ids = held or ident.get("estimation_ids") or []
        if not ids:
            continue
        if progress:
            progress(f"check channel {channel}", k, total)
        data = load_trials(store, ids)
        checks = check_model(model, data.trials, data.dt_s, plant=plant,
                             channels=_channel_infos(data.plant, [channel]),
                             horizons_s=horizons_s)
        checks = _restrict(checks, info.get("excited"), model.output_names)
        holdout[channel] = checks
        holdout_on[channel] = "holdout" if held else "estimation"
        warnings += checks["warnings"]
        store.models.save_validation(model_id, checks, ids,
                                     label=f"{holdout_on[channel]} {channel}")
    combined, ids, how = None, [], ""
    info_plant = plant_info_of(store, prov.get("plant_hash"), prov.get("plant_name"))
    if model.channel is None and len(info_plant.inputs) > 1:
        ids, how = combined_trial_ids(store, prov.get("plant_hash"))
        skip = set(exclude_ids) | set(prov.get("coupled_trial_ids") or ())
        ids = [i for i in ids if i not in skip]
        if ids:
            if progress:
                progress(f"check {len(ids)} combined trials", total - 1, total)
            data = load_trials(store, ids)
            combined = check_model(model, data.trials, data.dt_s, plant=plant,
                                   horizons_s=horizons_s)
            warnings += combined["warnings"]
            store.models.save_validation(model_id, combined, ids, label=f"combined ({how})")
    return ValidationReport(model_id, holdout, holdout_on, combined, ids, how,
                            model.output_names, sorted(set(warnings)))


def validate_on(store: WorkflowStore, model_id: int, trial_ids: Sequence[int], label: str,
                channel: str | None = None,
                horizons_s: Sequence[float] | None = None) -> dict:
    """Check a stored model on a given trial set and store it as a validation ``label``: the
    set another model was checked on, so that two models compared are scored on the same
    trials (the comparison's fair figures).

    ``channel``: the set's channel (its held-out or estimation trials), whose held steps are
    compared and whose undriven outputs read as not excited, as :func:`validate_model` does;
    ``None`` for combined trials. Returns the checks stored."""
    model_id, model = model_from_store(store, model_id)
    horizons_s = horizons_s or HORIZONS_S
    prov = model.provenance
    data = load_trials(store, trial_ids)
    channels = _channel_infos(data.plant, [channel]) if channel else None
    if model.channel is not None:  # a channel model: held steps of its own channel only
        channels = _channel_infos(data.plant, [model.channel])
    checks = check_model(model, data.trials, data.dt_s,
                         plant=plant_of(store, prov.get("plant_hash")), channels=channels,
                         horizons_s=horizons_s)
    if model.channel is not None:
        checks = _restrict(checks, list(model.excited), model.output_names)
    elif channel is not None:
        excited = ((prov.get("channels") or {}).get(channel) or {}).get("excited")
        checks = _restrict(checks, excited, model.output_names)
    store.models.save_validation(model_id, checks, list(trial_ids), label=label)
    return checks


def _channel_infos(plant: PlantInfo, channels) -> dict:
    return {c: plant.channels[c] for c in channels if c in plant.channels}


def _restrict(checks: dict, excited, names) -> dict:
    """A channel's checks of a merged model: the outputs that channel does not drive shown
    as not excited (their fit says nothing about the channel)."""
    if excited is None:
        return checks
    keep = dict(zip(names, excited, strict=True))
    out = dict(checks)
    for key in ("from_rest", "compare_x0_estimated"):
        out[key] = {k: ({o: (v if keep.get(o) else None) for o, v in part.items()}
                        if isinstance(part, dict) else part)
                    for k, part in checks[key].items()}
    out["kstep"] = {h: {k: {o: (v if keep.get(o) else None) for o, v in part.items()}
                        for k, part in r.items()} for h, r in checks["kstep"].items()}
    return out


# ----------------------------------------------------------------- export

EXPORT_VIA = "lim-core export"
"""The program an export is recorded as by default (``via`` of :func:`export_model`)."""


def login_name() -> str:
    """Who is exporting, for the record: the login name, ``unknown`` where there is none."""
    import getpass

    try:
        return getpass.getuser() or "unknown"
    except (KeyError, OSError):  # no login name (some containers)
        return "unknown"


def trials_behind(store: WorkflowStore, model: LimModel) -> list[dict]:
    """The trials a model was made and checked from, with the decision that let each in:
    ``trial_id``, ``key``, ``channel``, ``role`` (``estimation``, ``holdout`` or
    ``coupled``), ``decision``, ``reviewer``, ``decided_at`` (the standing decision now),
    in content-key order per channel and role."""
    records = [(model.channel, model.identification)] if model.channel is not None else [
        (ch, (info or {}).get("identification") or {})
        for ch, info in (model.provenance.get("channels") or {}).items()]
    wanted = [(ch, role, tid) for ch, ident in records
              for role in ("estimation", "holdout") for tid in ident.get(f"{role}_ids") or []]
    wanted += [(COMBINED, "coupled", tid) for tid in model.provenance.get("coupled_trial_ids")
               or []]
    if not wanted:
        return []
    rows = {r["id"]: r for r in store.trials.list()}
    out = []
    for channel, role, tid in wanted:
        row = rows.get(tid) or {}
        out.append({"trial_id": tid, "key": row.get("key"), "channel": channel, "role": role,
                    "decision": row.get("decision"), "reviewer": row.get("reviewer"),
                    "decided_at": row.get("decided_at")})
    return out


def export_model(store: WorkflowStore, model_id: int | None, path: str, fmt: str | None = None,
                 overwrite: bool = False, allow_unstable: bool = False, *,
                 who: str | None = None, via: str = EXPORT_VIA) -> str:
    """Write a stored model (default: the newest MIMO) as json, mat or npz; returns the path.

    An existing file is replaced only with ``overwrite``. A model with a pole outside the
    unit circle is written only with ``allow_unstable``, and then marked in the file
    (``checks.poles.stable`` false, ``checks.export_warning``). The file's provenance lists
    the trials behind the model and their decisions (:func:`trials_behind`). The file
    written is recorded in the store (``store.models.record_export``: who, default
    :func:`login_name`, and ``via`` the program), right after it is in place.

    Raises
    ------
    BadInput
        ``path`` is the database itself (or its journal), or :func:`lim.core.ident.export.export`
        refuses it.
    LimError
        An unstable model without ``allow_unstable`` (nothing is written).
    """
    from pathlib import Path

    target = Path(path).expanduser()
    check_output(target, overwrite=overwrite, protected=[store.path])
    model_id, model = model_from_store(store, model_id)
    poles = pole_report(model.A, model.integrator_states or None)
    if poles["unstable"]:
        warning = (f"{poles['unstable']} unstable pole(s), spectral radius "
                   f"{poles['spectral_radius']:.6g}: not fit for an MPC")
        if not allow_unstable:
            raise LimError(f"model {model_id}: {warning}; not exported (allow_unstable writes "
                           "it, marked)")
        model.checks = {**model.checks, "export_warning": warning,
                        "poles": {**(model.checks.get("poles") or {}), "stable": False,
                                  "unstable": poles["unstable"],
                                  "spectral_radius": poles["spectral_radius"]}}
    model.provenance = {**model.provenance, "trials": trials_behind(store, model)}
    validations = {v["label"]: v["fit"] for v in store.models.validations(model_id)}
    if validations:  # the checks of its latest validation on each trial set go with it
        model.checks = {**model.checks, "validations": validations}
    written = export(model, target, fmt, overwrite=overwrite, protected=[store.path])
    store.models.record_export(model_id, written, fmt or written.suffix.lstrip(".").lower(),
                               who or login_name(), via)
    return str(written)
