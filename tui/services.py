"""The work lim-tui's screens run in thread workers, as plain functions over the store and
lim.core: no Textual here (a screen's worker calls one and posts what it returns).

- the model board: its summaries read while the board is built (:func:`read_summaries`),
  the poles of models stored without checks (:func:`poles_of`);
- merges: a MIMO LIM merged and validated (:func:`merge_and_validate`), and merged coupled,
  refined on combined trials (:func:`coupled_merge_and_validate`);
- identification: a channel identified (:func:`identify_channel`), the screen's merge with
  its fits (:func:`merge_with_fits`), the export (:func:`export_model`);
- a model against data: the model read with its trials (:func:`model_for_data`), one trial's
  prediction and residual analysis (:func:`predict_trial`);
- a model's plots: poles and frequency response (:func:`load_view`), the held steps against
  the plant (:func:`step_panels`);
- the MPC in closed loop: the models it can run (:func:`model_choices`,
  :func:`default_model`), one scenario run (:func:`run_mpc`);
- dynamics and design checks (:func:`analyse_dynamics`, :func:`period_warnings`).

The review's reading ahead of decoded trials is the session's
(:class:`lim.tui.review_session.TrialCache`).

lim.core's identification, control and study stages import SciPy and the compiled simulator
(about 1 s each on a 2-core machine): each is imported where a function first needs it, in
the worker thread, so no screen waits for it to open and ``lim-tui`` starts without it.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lim.core.base.errors import BadInput, LimError
from lim.core.base.usertext import clean
from lim.core.plant import Plant
from lim.core.plant.stored import plant_of
from lim.data.trial_filter import TrialFilter

# -- threads -----------------------------------------------------------------------------------

def in_thread(fn) -> Future:
    """``fn()`` started now in a daemon thread; its result (or its error) in the future."""
    future: Future = Future()

    def run() -> None:
        try:
            future.set_result(fn())
        except BaseException as exc:  # re-raised where the result is taken
            future.set_exception(exc)

    threading.Thread(target=run, name="lim-tui-read", daemon=True).start()
    return future


# -- the model board ---------------------------------------------------------------------------

def read_summaries(store) -> Future:
    """The board's rows (``store.views.model_summaries()``) read in a thread: SQLite parses
    the stored JSON without the GIL while Textual builds the screen."""
    return in_thread(store.views.model_summaries)


def poles_of(store, ids: list[int]) -> dict[int, dict]:
    """Model id -> :func:`lim.core.ident.checks.pole_report` of models stored without checks,
    from their matrices; a damaged record is left out (it stays "not checked")."""
    # lazy: lim.core.ident.checks and the workflow load SciPy (about 1 s)
    from lim.core.ident.checks import pole_report
    from lim.core.pipeline.workflow import model_from_row  # lazy: see above

    found = {}
    for model_id in ids:
        try:
            model = model_from_row(store.models.get(model_id))
            found[model_id] = pole_report(model.A, model.integrator_states or None)
        except Exception:  # a damaged record stays "not checked"
            continue
    return found


# -- merges ------------------------------------------------------------------------------------

class MergeCancelled(Exception):
    """Raised by the progress callback to stop a refinement the user cancelled."""


def merge_ids(summaries: list[dict]) -> tuple[dict | None, str | None]:
    """``{channel: model id}`` of marked channel models, or why they cannot be merged."""
    if len(summaries) < 2:
        return None, (f"mark a channel model of each channel with space to merge them "
                      f"({len(summaries)} marked)")
    merged = [s for s in summaries if s["kind"] != "simo"]
    if merged:
        return None, (f"model {merged[0]['id']} is already a merge: mark channel models "
                      "only")
    ids: dict = {}
    for s in summaries:
        if s["channel"] in ids:
            return None, (f"models {ids[s['channel']]} and {s['id']} are both of channel "
                          f"{clean(s['channel'])}: mark one model per channel")
        ids[s["channel"]] = s["id"]
    return ids, None


def merge_parts(ids: dict) -> str:
    """``#3 (n) + #4 (delta)``: the channel models of a merge."""
    return " + ".join(f"#{i} ({clean(ch)})" for ch, i in ids.items())


def merge_and_validate(store, ids: dict) -> dict:
    """The identification screen's merge: the MIMO LIM stored, then validated on the
    channels' held-out and the combined trials. Returns ``model_id`` and ``text`` (what was
    done, for people), or ``error``."""
    # lazy: the workflow loads SciPy (about 1 s), in the merge's worker
    from lim.core.pipeline.workflow import merge_models

    try:
        model_id, model = merge_models(store, ids)
    except Exception as exc:  # reported on screen, never a traceback
        return {"error": clean(exc)}
    return validated(store, model_id, model, f"merged from {merge_parts(ids)}")


COMBINED_HINT = (" — combined trials (channel both) come from a sweep of both channels "
                 "together: the design-and-sweep screen (s) or lim-core sweep --channel "
                 "both; approve them in the trials table (channel filter: both), then merge "
                 "again")
"""Said when the coupled merge finds too few approved combined trials: where they come from."""


def coupled_merge_and_validate(store, ids: dict, progress=None, stored=None) -> dict:
    """The coupled merge of the channel models ``ids`` ({channel: model id}), stored and
    validated: the same refinement as ``lim-core merge --coupled`` and the batch (every other
    approved combined trial of the plant; the rest check it). ``progress(stage, done,
    total)`` may raise :class:`MergeCancelled` to stop it before the model is stored;
    ``stored(model_id)`` is called once it is. Returns :func:`merge_and_validate`'s fields,
    or ``{"cancelled": True}``."""
    # lazy: the workflow loads SciPy (about 1 s), in the merge's worker
    from lim.core.pipeline.workflow import merge_models, refinement_trials

    try:
        first = store.models.get(next(iter(ids.values())))
        trials = refinement_trials(store, (first["provenance"] or {}).get("plant_hash"))
        model_id, model = merge_models(store, ids, coupled_trial_ids=trials,
                                       progress=progress)
        if stored:
            stored(model_id)
    except MergeCancelled:
        return {"cancelled": True}
    except BadInput as exc:
        hint = COMBINED_HINT if exc.param == "coupled" else ""
        return {"error": clean(exc) + hint}
    except Exception as exc:  # reported on screen, never a traceback
        return {"error": clean(exc)}
    return validated(store, model_id, model, f"merged coupled from {merge_parts(ids)}",
                     refined=f", refined on {len(trials)} combined trials", kind="coupled, ",
                     combined="other combined")


def validated(store, model_id: int, model, merged: str, refined: str = "",
              kind: str = "", combined: str = "combined") -> dict:
    """A stored merge validated (:func:`lim.core.pipeline.workflow.validate_model`), as
    ``model_id`` and ``text``: ``model #N {merged}: order O{refined}, validated on H held-out
    and C {combined} trials``; a failed validation says the model is stored and why it is
    unchecked (``kind``: ``"coupled, "`` or ``""``)."""
    # lazy: the workflow loads SciPy (about 1 s), in the merge's worker
    from lim.core.pipeline.workflow import validate_model

    try:
        report = validate_model(store, model_id)
    except Exception as exc:  # the model is stored: say so, with why it is unchecked
        return {"model_id": model_id,
                "text": f"model #{model_id} stored ({kind}order {model.order}); its "
                        f"validation failed: {clean(exc)}"}
    stable = "" if report.stable else " — UNSTABLE: a growing mode"
    held_out = sum(c["trials"] for c in report.holdout.values())
    return {"model_id": model_id,
            "text": f"model #{model_id} {merged}: order {model.order}{refined}, validated "
                    f"on {held_out} held-out and {len(report.combined_ids)} {combined} "
                    f"trials{stable}"}


# -- identification ----------------------------------------------------------------------------

def identify_channel(store, plant_info, channel: str, order: int | str | None):
    """Identify ``channel`` with the batch's defaults for this plant (``order``: ``None`` the
    default, ``"auto"`` from the singular values, else the order); the model is stored.
    Returns :func:`lim.core.pipeline.workflow.identify_channel`'s result."""
    # lazy: the batch configuration and the workflow load SciPy (about 1 s), in the worker
    from lim.core.pipeline.batch_config import default_config
    from lim.core.pipeline.workflow import identify_channel as identify  # lazy: see above

    options = default_config(plant_info).identification.for_channel(channel)
    if order is not None:
        options["order"] = None if order == "auto" else order
    return identify(store, channel, **options)


def merge_with_fits(store, model_ids: dict) -> tuple[int, object, list]:
    """The identification screen's merge of ``model_ids`` (the models it shows, not whatever
    another process stored last), validated: ``(model id, model, fits)``, the fits as
    ``(label, trials, {output: fit %})`` per check."""
    # lazy: the workflow loads SciPy (about 1 s), in the merge's worker
    from lim.core.pipeline.workflow import merge_models, validate_model

    model_id, model = merge_models(store, model_ids)
    report = validate_model(store, model_id)
    fits = [(f"held-out {ch} trials", checks["trials"], checks["from_rest"]["pooled"])
            for ch, checks in report.holdout.items()]
    if report.combined is not None:
        fits.append((f"trials varying every input ({report.combined_selection})",
                     len(report.combined_ids), report.combined["from_rest"]["pooled"]))
    return model_id, model, fits


def export_model(store, model_id: int, path: str, overwrite: bool, who: str) -> Path:
    """The stored model written as ``lim-core export`` writes it (its validations with it, a
    growing mode marked in the file) and the export recorded in the store."""
    # lazy: the workflow loads SciPy (about 1 s), in the export's worker
    from lim.core.pipeline.workflow import export_model as export

    return export(store, model_id, str(Path(path).expanduser()), overwrite=overwrite,
                  allow_unstable=True, who=who, via="lim-tui")


# -- a model against data ----------------------------------------------------------------------

def trial_choices(model, validations: list[dict]) -> list[tuple[int, str]]:
    """(trial id, why it is offered) for a stored model: the trials it was checked on
    (held out, combined), then those it was estimated or refined on, each once."""
    seen: dict[int, str] = {}
    ident = model.identification or {}
    channels = (model.provenance.get("channels") or {}) if model.channel is None else {
        model.channel: {"identification": ident}}
    for ch, info in channels.items():
        for tid in (info.get("identification") or {}).get("holdout_ids") or []:
            seen.setdefault(int(tid), f"held out ({ch})")
    for v in validations:
        for tid in v["trial_ids"]:
            seen.setdefault(int(tid), f"checked: {v['label']}")
    for ch, info in channels.items():
        for tid in (info.get("identification") or {}).get("estimation_ids") or []:
            seen.setdefault(int(tid), f"estimation ({ch}): trained on")
    for tid in model.provenance.get("coupled_trial_ids") or []:
        seen.setdefault(int(tid), "refinement: trained on")
    return list(seen.items())


def model_for_data(store, model_id: int) -> tuple[object, dict, list[tuple[int, str]]]:
    """Stored model ``model_id`` with its summary (kind, order, poles, the k-step horizons
    [s] of its checks) and the trials it can be shown against (:func:`trial_choices`)."""
    # lazy: lim.core.ident.checks and the workflow load SciPy (about 1 s), in the worker
    from lim.core.ident.checks import HORIZONS_S, pole_report
    from lim.core.pipeline.workflow import model_from_row  # lazy: see above

    row = store.models.get(model_id)
    model = model_from_row(row)
    poles = pole_report(model.A, model.integrator_states or None)
    summary = {"id": row["id"], "kind": row["kind"], "channel": row["channel"],
               "order": model.order, "coupled": bool((row.get("options") or {}).get(
                   "coupled")), "stable": not poles["unstable"],
               "unstable": poles["unstable"], "spectral_radius": poles["spectral_radius"]}
    choices = trial_choices(model, store.models.validations(model_id))
    summary["horizons"] = sorted({float(h) for h in (model.checks.get("kstep") or {})}
                                 or set(HORIZONS_S))
    return model, summary, choices


def quiet_on_trial(store, trial_id: int, output_names, plant_info=None) -> np.ndarray:
    """Per output, whether trial ``trial_id``'s channel leaves it unexcited (its plant's
    ``not_excited``): a MIMO model's fit on such an output of a channel trial (dx on a
    rudder trial: -68.7 %) says nothing about the model. All ``False`` for a combined trial
    or a plant that declares nothing; ``plant_info``: the declaration when the store holds
    none for the trial's plant."""
    row = store.trials.list(where=TrialFilter(ids=((trial_id, trial_id),)))
    info = (store.plants.info(row[0]["plant_hash"]) if row else None) or plant_info
    channel = info.channels.get(row[0]["channel"]) if info is not None else None
    quiet = set(channel.not_excited) if channel is not None else set()
    return np.array([name in quiet for name in output_names], dtype=bool)


def predict_trial(store, model, trial_id: int, horizon_s: float, max_lag: int,
                  confidence: float, plant_info=None) -> tuple[dict, dict]:
    """``model`` on trial ``trial_id``: the prediction (measured, simulated, predicted
    ``horizon_s`` ahead, fits) and the residual analysis of both residuals (from rest or x0,
    and k steps ahead; the text of why not where too few samples). An output the trial's
    channel does not excite is marked so (:func:`quiet_on_trial`)."""
    # lazy: lim.core.ident.analysis and the workflow load SciPy (about 1 s), in the worker
    from lim.core.ident.analysis import RESIDUALS, residual_analysis, trial_prediction
    from lim.core.pipeline.workflow import load_trials  # lazy: see above

    data = load_trials(store, [trial_id])
    pred = trial_prediction(model, data.trials[0], data.dt_s, horizon_s=horizon_s)
    pred["excited"] = pred["excited"] & ~quiet_on_trial(store, trial_id, pred["output_names"],
                                                        plant_info)
    corrs: dict = {}
    for which in RESIDUALS:  # both: the screen switches between them at once
        try:
            corrs[which] = residual_analysis(pred, which, max_lag=max_lag,
                                             confidence=confidence)
        except BadInput as exc:
            corrs[which] = clean(exc)
    return pred, corrs


# -- a model's plots ---------------------------------------------------------------------------

OFF_SCALE = 3.0
"""A model response beyond this many times the plant's peak is clipped (the plant stays
readable) and the plot says so."""


@dataclass
class StepPanel:
    """One channel's held steps on one output: plant and model, up and down."""

    channel: str
    channel_unit: str
    output: str
    output_unit: str
    responses: list = field(default_factory=list)
    """(amplitude, t_plant_s, plant, t_model_s, model) per step."""
    times_s: tuple = ()
    """The check times [s]."""

    def off_scale(self) -> bool:
        """Whether the model's response leaves :data:`OFF_SCALE` times the plant's peak (a
        growing mode): the plot is then clipped to the plant's scale."""
        plant_peak = self.plant_peak()
        model_peak = max(float(np.max(np.abs(r[4]))) for r in self.responses)
        return plant_peak > 0 and model_peak > OFF_SCALE * plant_peak

    def plant_peak(self) -> float:
        return max(float(np.max(np.abs(r[2]))) for r in self.responses)

    def errors(self) -> list[tuple[float, list[float | None]]]:
        """Per amplitude, the signed error [%] of the model at each check time
        (``100 (model - plant) / |plant|``; ``None`` where the plant is 0)."""
        out = []
        for amp, tp, plant, tm, model in self.responses:
            row = []
            for t in self.times_s:
                pv = float(np.interp(t, tp, plant))
                mv = float(np.interp(t, tm, model))
                row.append(100.0 * (mv - pv) / abs(pv) if pv != 0 else None)
            out.append((amp, row))
        return out


@dataclass
class ModelView:
    """Everything the plots screen shows of one model (computed off the event loop)."""

    model_id: int
    kind: str
    model: object
    poles: dict
    bode: dict
    plant_name: str | None


def load_view(store, model_id: int) -> ModelView:
    """Read model ``model_id`` and compute its poles and frequency response."""
    # lazy: lim.core.ident and the workflow load SciPy (about 1 s), in the worker
    from lim.core.ident.analysis import frequency_magnitude
    from lim.core.ident.checks import pole_report  # lazy: see above
    from lim.core.pipeline.workflow import model_from_row  # lazy: see above

    row = store.models.get(model_id)
    model = model_from_row(row)
    poles = pole_report(model.A, model.integrator_states or None)
    bode = frequency_magnitude(model)
    return ModelView(model_id, row["kind"], model, poles, bode,
                     model.provenance.get("plant_name"))


def step_panels(store, model) -> tuple[list[StepPanel], str | None]:
    """The held steps of the model's channels against the plant it was identified on.

    Returns the panels and, when they cannot all be computed, why (the plant's code cannot
    be loaded, a step the plant does not survive).
    """
    # lazy: lim.core.ident.checks loads SciPy (about 1 s), in the worker
    from lim.core.ident.checks import held_step_response, step_outputs

    plant = plant_of(store, model.provenance.get("plant_hash"))
    if plant is None:
        return [], ("no held steps: the plant's code cannot be loaded (measured trials, an "
                    "unknown plant reference, or parameters changed since)")
    info = plant.info()
    channels = [model.channel] if model.channel else list(info.channel_names)
    panels, notes = [], []
    for ch in channels:
        if ch not in info.channels:
            continue
        cinfo = info.channels[ch]
        outputs = step_outputs(model, ch, cinfo)
        if not outputs:
            continue
        horizon = float(max(cinfo.step_times_s))
        mine = {j: StepPanel(ch, info.unit_of(ch), model.output_names[j],
                             model.output_units[j], times_s=tuple(cinfo.step_times_s))
                for j in outputs}
        for amp in (cinfo.step, -cinfo.step):
            try:
                dev, y = held_step_response(model, plant, ch, amp, horizon, info.dt_s)
            except (BadInput, ValueError) as exc:
                notes.append(f"step {amp:+g} of {ch} not run: {exc}")
                continue
            t_p = np.arange(dev.shape[0]) * info.dt_s
            t_m = np.arange(y.shape[0]) * model.ts_s
            for j in outputs:
                mine[j].responses.append((amp, t_p, dev[:, j], t_m, y[:, j]))
        panels += [p for p in mine.values() if p.responses]
    return panels, "; ".join(notes) or None


# -- the MPC in closed loop --------------------------------------------------------------------

IDEAL = "ideal"
"""The model choice of the plant linearised at its operating point (``lim-core mpc --models
ideal``)."""


class RunCancelled(Exception):
    """Raised by the progress callback to stop a run the user cancelled."""


def model_choices(store, plant) -> list[tuple[str, str]]:
    """(label, value) of the models an MPC can run: the stored MIMO models, newest first,
    then the plant linearised when the plant offers it."""
    out = [(f"#{r['id']} MIMO, order {r['order']}" + (" UNSTABLE" if unstable(r) else ""),
            str(r["id"])) for r in reversed(store.models.list("mimo"))]
    if type(plant).reference_model is not Plant.reference_model:
        out.append(("plant linearised (ideal)", IDEAL))
    return out


def default_model(store, choices: list[tuple[str, str]]) -> tuple[str | None, str]:
    """The model choice the screen starts with and why: the MIMO model exported last
    (the store's record of exports), else the newest MIMO model, else the first choice."""
    values = [v for _, v in choices]
    record = store.models.latest_export("mimo")
    if record is not None and str(record["model_id"]) in values:
        return str(record["model_id"]), (
            f"model #{record['model_id']}: the MIMO model exported last "
            f"({clean(record['at'])[:16].replace('T', ' ')} by {clean(record['who'])}, "
            f"{clean(record['via'])}, to {clean(Path(record['path']).name)})")
    stored = [v for v in values if v != IDEAL]
    if stored:
        return stored[0], (f"model #{stored[0]}: the newest MIMO model (no MIMO model "
                           "exported yet)")
    return (values[0] if values else None), ""


def unstable(row: dict) -> bool:
    """Whether a stored model has a pole outside the unit circle (from its matrix; a model
    lim cannot read counts as not unstable here: running it says why it cannot run)."""
    # the MPC screen lists its models when it opens, the app never
    # lazy: lim.core.ident.checks and the workflow load SciPy (about 1 s)
    from lim.core.ident.checks import pole_report
    from lim.core.pipeline.workflow import model_from_row  # lazy: see above

    try:
        model = model_from_row(row)
    except LimError:
        return False
    return bool(pole_report(model.A, model.integrator_states or None)["unstable"])


def load_model(store, choice: str, default_plant):
    """``(plant, MpcModel, label)`` of a model choice (a stored id or :data:`IDEAL`).

    Raises
    ------
    LimError
        An unknown id, a model lim cannot read or use in an MPC, a plant that cannot be
        loaded.
    """
    # lim.core.control, lim.core.ident and the workflow: SciPy and the QP solver (1.5 s)
    # lazy: in the run's worker
    from lim.core.control.mpc import MpcModel
    from lim.core.ident.checks import pole_report  # lazy: see above
    from lim.core.ident.export import model_to_dict  # lazy: see above
    from lim.core.pipeline.workflow import model_from_store  # lazy: see above

    if choice == IDEAL:
        return default_plant, MpcModel.from_dict(default_plant.reference_model()), IDEAL
    model_id, model = model_from_store(store, int(choice))
    plant = plant_of(store, model.provenance.get("plant_hash"))
    if plant is None:
        raise BadInput(f"model {model_id}: the plant it was identified on cannot be loaded "
                       "(measured trials, an unknown plant reference, or parameters changed "
                       "since)")
    try:
        mpc_model = MpcModel.from_dict(model_to_dict(model))
    except BadInput as exc:
        raise BadInput(f"model {model_id}: {exc}") from None
    flag = " (UNSTABLE)" if pole_report(model.A, model.integrator_states or None)["unstable"] \
        else ""
    return plant, mpc_model, f"model {model_id}{flag}"


def scenarios_of(plant) -> list[str]:
    """The names of the scenarios ``plant`` declares."""
    # the MPC screen lists them when it opens, the app never
    # lazy: lim.core.control loads SciPy and the QP solver (about 1 s)
    from lim.core.control.closed_loop import builtin_scenarios

    return builtin_scenarios(plant)


def run_mpc(store, choice: str, scenario_ref: str, overrides: dict, default_plant,
            progress=None):
    """One closed-loop run of model ``choice`` (:func:`load_model`) in scenario
    ``scenario_ref`` (a declared name or a TOML file) with ``overrides``: ``(result,
    scenario, plant)``. ``progress(done, total)`` may raise :class:`RunCancelled`."""
    # lazy: lim.core.control loads SciPy and the QP solver (about 1 s), in the run's worker
    from lim.core.control.closed_loop import load_scenario, run_scenario

    plant, model, label = load_model(store, choice, default_plant)
    scenario = load_scenario(scenario_ref, plant, overrides)
    result = run_scenario(plant, model, scenario, keep_series=True, progress=progress,
                          model_label=label)
    return result, scenario, plant


# -- dynamics and design -----------------------------------------------------------------------

def analyse_dynamics(plant, channel: str):
    """The step analysis of ``channel`` (a few step runs of the plant):
    :func:`lim.core.study.dynamics.analyse_dynamics`."""
    # lazy: lim.core.study loads SciPy and the simulator (about 1 s), in the worker
    from lim.core.study.dynamics import analyse_dynamics as analyse

    return analyse(plant, channel)


def period_warnings(plant, channel: str, stds, periods_s) -> list[str]:
    """The periods of a sweep below the channel's delay or above a std's admissible bound
    (``lim-core sweep``'s warnings, about 0.4 s); an analysis that cannot run says nothing."""
    # lazy: lim.core.study loads SciPy and the simulator (about 1 s), in the sweep's worker
    from lim.core.study.design import period_warnings as warnings

    try:
        found = warnings(plant, channel, stds, periods_s)
    except (LimError, ValueError, ArithmeticError):
        return []
    return [w.message for w in found]

