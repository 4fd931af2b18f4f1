"""What a campaign report shows, read from a store as plain data (dicts, lists, arrays).

:func:`gather_report` takes an open store (a :class:`lim.core.base.ports.ReportStore`, as
``lim.data.Store`` is; this module never imports it) and returns the document
:func:`lim.core.report.build_report` renders: the design grid with the acceptance of each
cell, example trials with their criterion limits, reviewer decisions against the screening,
each stored model's checks (with poles, held steps against the plant recomputed when its code
loads, and the frequency response), and MPC runs on the newest MIMO model. ``lim-core report``
and the TUI call it alike. Signals are thinned to at most ``max_points`` samples per series
here, so the document stays small whatever the trials' length.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable
from datetime import UTC, datetime

import numpy as np

from lim.core.base import version
from lim.core.base.deviations import trajectory
from lim.core.base.errors import BadInput, LimError, Source
from lim.core.base.ports import ReportStore
from lim.core.control.closed_loop import builtin_scenarios, load_scenario, run_scenario
from lim.core.control.mpc import DEFAULT_HORIZON_S
from lim.core.ident.checks import held_step_response, pole_report, step_outputs
from lim.core.ident.export import model_to_dict
from lim.core.pipeline.workflow import model_from_row
from lim.core.plant.stored import plant_info_of, plant_of
from lim.core.report.stats import cohen_kappa, confusion, wilson_interval
from lim.core.screening.agreement import agreement

AUTOMATIC_REVIEWERS = ("auto",)
"""Reviewer names lim itself records decisions under (``lim-core batch``'s auto-approval)."""

BODE_POINTS = 200
STEP_HORIZON_S = 400.0
"""Length of the recomputed held steps [s] of a channel declaring no step times (else its
longest: the held-step check compares there)."""

Progress = Callable[[str, int, int], None]


def gather_report(store: ReportStore, *, mpc: bool = True, mpc_duration_s: float | None = None,
                  all_models: bool = False, examples_per_channel: int = 2,
                  max_points: int = 800, progress: Progress | None = None) -> dict:
    """Read everything the report shows from ``store``.

    Parameters
    ----------
    store : ReportStore
    mpc : bool
        Run the built-in MPC scenarios on the newest MIMO model (when there is one and its
        plant loads; else the report says why not).
    mpc_duration_s : float, optional
        Length of each MPC run [s] (default: each scenario's own, 1,200 s).
    all_models : bool
        Figures (poles, held steps, frequency response) for every stored model; default
        only for the newest model of each channel and the newest MIMO model (every model
        is listed in the tables).
    examples_per_channel : int
        Accepted and rejected example trials shown per channel (each).
    max_points : int
        Samples kept per plotted series (evenly thinned).
    progress : callable(stage, done, total), optional

    Returns
    -------
    dict
        ``meta``, ``channels`` (each with ``cells`` and ``examples``), ``reviewers``,
        ``comments``, ``four_eyes`` (the agreement of a four-eyes review, ``None`` without
        second decisions), ``models`` (each with its ``trials``, ``{"estimation": [...], "check":
        [...]}`` of ``{"id", "decision", "reviewer", "decided_at"}``, and ``trial_warnings``
        for those whose approval no longer stands), ``mpc`` (each run with the mean errors,
        ``settling_note``, ``qp_excess`` and ``offset``), ``notes``; see
        :func:`lim.core.report.build_report`.

    Raises
    ------
    BadInput
        The store holds no trials; ``examples_per_channel`` or ``max_points`` out of range;
        ``mpc_duration_s`` not positive or shorter than the MPC's prediction horizon.
    """
    if not 0 <= examples_per_channel <= 10:
        raise BadInput(f"must be from 0 to 10, got {examples_per_channel!r}",
                       param="examples_per_channel", value=examples_per_channel)
    if max_points < 50:
        raise BadInput(f"must be at least 50, got {max_points!r}", param="max_points",
                       value=max_points)
    if mpc_duration_s is not None:
        _check_mpc_duration(mpc_duration_s)
    step = progress or (lambda stage, done, total: None)
    rows = store.trials.list()
    if not rows:
        raise BadInput("no trials stored, nothing to report (run lim-core sweep or lim-core "
                       "batch first)", source=Source(str(store.path)))
    notes: list[str] = []
    plants = store.plants.list()
    info = _main_plant_info(store, rows, plants)
    step("trials", 0, 1)
    channels = _channels(store, rows, info, examples_per_channel, max_points)
    step("reviews", 0, len(rows))
    reviewers, comments = _reviews(store, rows, step)
    four_eyes = _four_eyes(store)
    step("models", 0, 1)
    models = _models(store, all_models, max_points, notes, step)
    _add_model_trials(store, models, {r["id"]: r for r in rows})
    mpc_doc = _mpc(store, mpc_duration_s, max_points, notes, step) if mpc else \
        {"ran": False, "reason": "not asked for"}
    meta = {"database": str(store.path), "generated_at": _now(),
            "software_version": version.__version__, "software_commit": version.commit(),
            "trials": len(rows), "stored_by": _stored_by(rows), "plant": info.name,
            "plants": [{k: p[k] for k in ("name", "hash", "trials")} for p in plants],
            "campaigns": [{k: c.get(k) for k in ("id", "name", "plant_name", "created_at",
                                                 "software_version", "software_commit")}
                          for c in store.campaigns.list()]}
    return {"meta": meta, "channels": channels, "reviewers": reviewers, "comments": comments,
            "four_eyes": four_eyes, "models": models, "mpc": mpc_doc, "notes": notes}


def _check_mpc_duration(duration_s: float) -> None:

    horizon = DEFAULT_HORIZON_S  # a plant declaring a longer one is refused per run
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise BadInput(f"must be a finite number > 0, got {duration_s!r}",
                       param="mpc_duration_s", value=duration_s)
    if duration_s <= horizon:
        raise BadInput(f"{duration_s:g} s is not longer than the MPC's prediction horizon "
                       f"({horizon:g} s)", param="mpc_duration_s", value=duration_s)


def _stored_by(rows: list[dict]) -> list[dict]:
    """The lims (version, commit) that stored the trials, with how many each, oldest first:
    trials stored before and after a change of lim (of its criteria) are told apart."""
    first: dict[tuple, int] = {}
    counts: dict[tuple, int] = defaultdict(int)
    for r in rows:
        key = (r.get("software_version"), r.get("software_commit"))
        first.setdefault(key, r["id"])
        counts[key] += 1
    return [{"software_version": v, "software_commit": c, "trials": counts[(v, c)],
             "first_trial_id": first[(v, c)]} for v, c in sorted(first, key=first.__getitem__)]


def _now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def thin(n: int, max_points: int) -> slice:
    """Every k-th sample so that at most about ``max_points`` of ``n`` remain."""
    return slice(None, None, max(1, math.ceil(n / max_points)))


# ----------------------------------------------------------------- plant

def _main_plant_info(store: ReportStore, rows: list[dict], plants: list[dict]):
    """The declaration of the plant most trials are of (names, units, channels)."""
    counts: dict = defaultdict(int)
    for r in rows:
        counts[r["plant_hash"]] += 1
    plant_hash = max(counts, key=lambda h: (counts[h], str(h)))
    name = {p["hash"]: p["name"] for p in plants}.get(plant_hash)
    return plant_info_of(store, plant_hash, name)


# ----------------------------------------------------------------- channels

def _channel_order(names, info) -> list[str]:
    known = [c for c in info.all_channels if c in names]
    return known + sorted(set(names) - set(known))


def _channels(store: ReportStore, rows, info, n_examples: int, max_points: int) -> list[dict]:
    by_channel: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_channel[r["channel"]].append(r)
    out = []
    for ch in _channel_order(by_channel, info):
        mine = by_channel[ch]
        unit = info.unit_of(ch) if ch in info.input_names else ""
        out.append({
            "name": ch, "std_unit": unit, "trials": len(mine),
            "passed": sum(r["passed"] for r in mine),
            "approved": sum(r["decision"] == "approve" for r in mine),
            "rejected": sum(r["decision"] == "reject" for r in mine),
            "pending": sum(r["decision"] is None for r in mine),
            "failed_simulations": sum(r["status"] != "ok" for r in mine),
            "cells": _cells(mine),
            "failed_criteria": _failed_counts(mine),
            "examples": _examples(store, mine, info, n_examples, max_points),
        })
    return out


def _cells(rows: list[dict]) -> list[dict]:
    """Acceptance (screening) and decisions per (std, period) cell, with Wilson 95 %."""
    cells: dict[tuple, dict] = {}
    for r in rows:
        if r.get("std") is None or r.get("period_s") is None:
            continue  # measured trials have no design
        key = (float(r["std"]), float(r["period_s"]))
        c = cells.setdefault(key, {"std": key[0], "period_s": key[1], "trials": 0,
                                   "accepted": 0, "approved": 0, "rejected": 0})
        c["trials"] += 1
        c["accepted"] += bool(r["passed"])
        c["approved"] += r["decision"] == "approve"
        c["rejected"] += r["decision"] == "reject"
    out = []
    for key in sorted(cells):
        c = cells[key]
        c["share"] = c["accepted"] / c["trials"]
        c["ci_low"], c["ci_high"] = wilson_interval(c["accepted"], c["trials"])
        out.append(c)
    return out


def _failed_counts(rows: list[dict]) -> dict:
    counts: dict[str, int] = defaultdict(int)
    for r in rows:
        for name in r["failed"]:
            counts[name] += 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def _spread(items: list, k: int) -> list:
    """``k`` items spread evenly over ``items`` (their order kept)."""
    if len(items) <= k:
        return list(items)
    idx = np.linspace(0, len(items) - 1, k).round().astype(int)
    return [items[i] for i in dict.fromkeys(idx.tolist())]


def _examples(store: ReportStore, rows, info, k: int, max_points: int) -> list[dict]:
    """``k`` accepted trials (approved ones first) and ``k`` rejected ones (rejected by a
    reviewer first), spread over the channel's trials."""
    if k == 0:
        return []
    ok = [r for r in rows if r["status"] == "ok"]
    accepted = [r for r in ok if r["passed"] and r["decision"] != "reject"]
    failed = [r for r in ok if not r["passed"]]
    chosen = [("accepted", r) for r in _preferring(accepted, "approve", k)] + \
        [("rejected", r) for r in _preferring(failed, "reject", k)]
    return [_example(store.trials.get(r["id"]), kind, info, max_points) for kind, r in chosen]


def _preferring(rows: list[dict], decision: str, k: int) -> list[dict]:
    """``k`` rows spread over those with ``decision``, filled up from the others."""
    first = _spread([r for r in rows if r["decision"] == decision], k)
    rest = _spread([r for r in rows if r["decision"] != decision], k - len(first))
    return sorted(first + rest, key=lambda r: r["id"])


def _example(st, kind: str, info, max_points: int) -> dict:
    """One trial: its signals (thinned), trajectory, criteria and the limits drawn."""
    r = st.result
    sl = thin(len(r.t_s), max_points)
    n_in = r.du.shape[1]
    names = info.input_names if len(info.input_names) == n_in else \
        tuple(f"u{k}" for k in range(n_in))
    units = [info.unit_of(n) if n in info.input_names else "" for n in names]
    outputs = info.output_names if r.dy.shape[1] == len(info.output_names) else \
        tuple(f"y{k}" for k in range(r.dy.shape[1]))
    out_units = info.output_units if outputs == info.output_names else ("",) * len(outputs)
    criteria = [{"name": c.name, "value": None if c.value != c.value else float(c.value),
                 "limit": c.limit, "passed": bool(c.passed), "unit": c.unit,
                 "output": c.output} for c in st.verdict.criteria]
    x, y, x_ref, y_ref = trajectory(r.t_s, r.dy, info.speed_mps, r.pose0)
    return {
        "kind": kind, "trial_id": st.id, "channel": st.channel, "std": st.std,
        "period_s": st.period_s, "seed": st.seed, "passed": st.passed,
        "decision": st.decision, "reviewer": st.reviewer,
        "failed": list(st.verdict.failed_names), "screening_failure": st.verdict.failure,
        "t_s": r.t_s[sl],
        "inputs": [{"name": f"d{n}", "unit": u, "values": r.du[sl, i],
                    "achieved": None if r.ua is None else r.ua[sl, i]}
                   for i, (n, u) in enumerate(zip(names, units, strict=True))],
        "outputs": [{"name": o, "unit": u, "values": r.dy[sl, j],
                     "limits": _limits(st.verdict.criteria, o)}
                    for j, (o, u) in enumerate(zip(outputs, out_units, strict=True))],
        "trajectory": {"x_m": x[sl], "y_m": y[sl], "x_ref_m": x_ref[sl], "y_ref_m": y_ref[sl]},
        "criteria": criteria,
    }


def _limits(criteria, output: str) -> list[dict]:
    """The magnitude limits on ``output`` (drawn at +- value): the peak band of
    ``max_abs_<output>``, the circulation limit, and the quiet level of the shape tests."""
    out = []
    for c in criteria:
        if c.output != output:
            continue
        if c.name in (f"max_abs_{output}", "circulation"):
            what = "circulation" if c.name == "circulation" else "max"
            if math.isfinite(c.high):
                out.append({"kind": what, "value": float(c.high), "passed": bool(c.passed)})
            if c.low > 0:
                out.append({"kind": "min", "value": float(c.low), "passed": bool(c.passed)})
        elif c.quiet is not None and not any(x["kind"] == "quiet" for x in out):
            out.append({"kind": "quiet", "value": float(c.quiet), "passed": True})
    return out


# ----------------------------------------------------------------- reviews

def _reviews(store: ReportStore, rows, step) -> tuple[list[dict], list[dict]]:
    """Each reviewer's own standing decisions against the screening, and the comments.

    A reviewer's decision on a trial is their latest decide event that no undo cancelled
    (another reviewer deciding later does not erase it: agreement is per reviewer).
    """
    passed = {r["id"]: bool(r["passed"]) for r in rows}
    pairs: dict[str, list] = defaultdict(list)
    standing_pairs = []
    comments = []
    for done, r in enumerate(rows):
        if done % 500 == 0:
            step("reviews", done, len(rows))
        history = store.decisions.history(r["id"])
        if not history:
            continue
        cancelled = {e.cancels for e in history if e.event == "undo"}
        latest: dict[str, str | None] = {}
        for e in history:
            if e.event == "decide" and e.id not in cancelled:
                latest[e.reviewer] = e.verdict
            if e.comment and e.reviewer not in AUTOMATIC_REVIEWERS:
                comments.append({"trial_id": r["id"], "reviewer": e.reviewer, "at": e.at,
                                 "event": e.event, "verdict": e.verdict, "text": e.comment})
        for reviewer, verdict in latest.items():
            pairs[reviewer].append((passed[r["id"]], verdict))
        if r["decision"] is not None:
            standing_pairs.append((passed[r["id"]], r["decision"]))
    reviewers = [_agreement(name, p, name in AUTOMATIC_REVIEWERS)
                 for name, p in sorted(pairs.items())]
    if standing_pairs:
        reviewers.append(_agreement("standing decisions (all reviewers)", standing_pairs,
                                    False, combined=True))
    comments.sort(key=lambda c: c["at"], reverse=True)
    return reviewers, comments


def _four_eyes(store: ReportStore) -> dict | None:
    """The two reviewers' agreement (:func:`lim.core.screening.agreement.agreement`) when a
    four-eyes campaign has second decisions; ``None`` otherwise (no section)."""
    reviewed = store.decisions.reviewed_trials()
    if not any(t.second is not None for t in reviewed):
        return None
    return agreement(reviewed)


def _agreement(name: str, pairs, automatic: bool, combined: bool = False) -> dict:
    m = confusion(pairs)
    n = int(m.sum())
    return {"name": name, "automatic": automatic, "combined": combined, "decided": n,
            "confusion": m.tolist(), "agreement": float(np.trace(m)) / n if n else None,
            "kappa": cohen_kappa(m)}


# ----------------------------------------------------------------- models

def _detailed_ids(model_rows: list[dict]) -> set[int]:
    """The newest MIMO model and the newest model of each channel."""
    newest: dict = {}
    for row in model_rows:  # ascending ids: the last one wins
        newest[(row["kind"], row["channel"])] = row["id"]
    return set(newest.values())


def _models(store: ReportStore, all_models: bool, max_points: int, notes: list, step) -> list[dict]:

    rows = store.models.list()
    detailed = {r["id"] for r in rows} if all_models else _detailed_ids(rows)
    plants: dict = {}
    out = []
    for done, row in enumerate(rows):
        step("models", done, len(rows))
        try:
            model = model_from_row(row)
        except LimError as exc:
            notes.append(str(exc))
            continue
        prov = model.provenance
        doc = {"id": row["id"], "kind": row["kind"], "channel": row["channel"],
               "order": model.order, "ts_s": model.ts_s, "created_at": row["created_at"],
               "software_version": row.get("software_version"),
               "software_commit": row.get("software_commit"),
               "input_names": list(model.input_names), "input_units": list(model.input_units),
               "output_names": list(model.output_names),
               "output_units": list(model.output_units), "excited": list(model.excited),
               "method": model.identification.get("method"),
               "order_reason": model.identification.get("order_reason"),
               "trials_used": len(prov.get("trial_ids") or []) or None,
               "plant_name": prov.get("plant_name"),
               "simo_model_ids": prov.get("simo_model_ids"),
               "check_sets": _check_sets(store, row["id"], model),
               "estimation_ids": _estimation_ids(model),
               "checked_ids": [int(i) for i in model.checks.get("trial_ids") or []],
               "poles": _poles(model), "detailed": row["id"] in detailed}
        if doc["detailed"]:
            doc["bode"] = _bode(model)
            h = prov.get("plant_hash")
            if h not in plants:
                plants[h] = plant_of(store, h)
            info = plant_info_of(store, h, prov.get("plant_name"))
            doc["steps"], why = _steps(model, plants[h], info, max_points)
            if why:
                doc["steps_note"] = why
        out.append(doc)
    step("models", len(rows), len(rows))
    return out


def _estimation_ids(model) -> list[int]:
    """The trials the model was estimated on: its channel's trials but the held-out ones,
    and the combined trials a coupled refinement used."""
    held = set(model.identification.get("holdout_ids") or [])
    ids = [int(i) for i in model.provenance.get("trial_ids") or [] if i not in held]
    coupled = (model.identification.get("coupled") or {}).get("trial_ids") or []
    return sorted(set(ids) | {int(i) for i in coupled})


def _add_model_trials(store: ReportStore, models: list[dict], trials: dict) -> None:
    """Each model's ``trials``: the trials it was estimated and checked on (a merged model:
    its channel models'), who approved them, and ``trial_warnings`` for those whose
    approval no longer stands (rejected or undone since)."""
    by_id = {m["id"]: m for m in models}
    for m in models:
        est = set(m["estimation_ids"])
        checked = set(m["checked_ids"])
        for child in (m.get("simo_model_ids") or {}).values():
            sub = by_id.get(int(child)) if str(child).isdigit() else None
            if sub is not None:
                est |= set(sub["estimation_ids"])
                checked |= set(sub["checked_ids"])
        for s in m["check_sets"]:
            checked |= set(s.get("trial_ids") or [])
        roles = [("estimation", sorted(est)), ("check", sorted(checked - est))]
        m["trials"] = {role: [_trial_decision(trials.get(i), i) for i in ids]
                       for role, ids in roles}
        m["trial_warnings"] = [_approval_gone(store, t, role, m["created_at"])
                               for role, ts in m["trials"].items() for t in ts
                               if t["decision"] != "approve"]


def _trial_decision(row: dict | None, trial_id: int) -> dict:
    if row is None:
        return {"id": trial_id, "decision": "deleted", "reviewer": None, "decided_at": None}
    return {"id": trial_id, "decision": row["decision"], "reviewer": row.get("reviewer"),
            "decided_at": row.get("decided_at")}


def _approval_gone(store: ReportStore, trial: dict, role: str, model_at: str) -> str:
    """Why a trial the model used stands without an approval: its latest decision event."""
    used = "estimated on" if role == "estimation" else "checked on"
    if trial["decision"] == "deleted":
        return f"trial {trial['id']} ({used}) is no longer in the store"
    history = [e for e in store.decisions.history(trial["id"]) if e.event != "comment"]
    last = history[-1] if history else None
    when = "" if last is None else (
        f" by {last.reviewer} at {last.at}" + (" (after the model was made)"
                                             if model_at and last.at > model_at else ""))
    if trial["decision"] == "reject":
        return f"trial {trial['id']} ({used}): rejected{when}"
    if last is not None and last.event == "undo":
        return f"trial {trial['id']} ({used}): its approval undone{when}, now pending"
    return f"trial {trial['id']} ({used}): pending, never approved"


def _check_sets(store: ReportStore, model_id: int, model) -> list[dict]:
    """The checks stored with the model and the latest validation on each trial set."""
    sets: list[dict] = []
    if model.checks.get("from_rest"):
        sets.append({"label": f"at identification ({model.checks.get('on', 'held-out')} "
                              f"trials)", "checks": _plain_checks(model.checks),
                     "created_at": None})
    latest: dict = {}
    for v in store.models.validations(model_id):
        latest[v["label"]] = v
    for label, v in latest.items():
        sets.append({"label": f"validation: {label}", "checks": _plain_checks(v["fit"]),
                     "created_at": v["created_at"],
                     "trial_ids": [int(i) for i in v.get("trial_ids") or []]})
    return sets


def _plain_checks(checks: dict) -> dict:
    """The parts of a checks document the report shows (fits, warnings, step errors)."""
    keep = ("trials", "from_rest", "kstep", "compare_x0_estimated", "warnings",
            "from_rest_x0_estimated")
    out = {k: checks.get(k) for k in keep if k in checks}
    steps = {ch: s.get("max_abs_error_pct") for ch, s in (checks.get("steps") or {}).items()}
    both = (checks.get("combined_steps") or {}).get("max_abs_error_pct")
    if both:  # a merged model's held steps of every input at once
        steps["every input at once"] = both
    out["step_errors"] = steps
    return out


def _poles(model) -> dict:

    r = pole_report(model.A, model.integrator_states or None)
    return {"real": r["poles"].real, "imag": r["poles"].imag, "classes": r["classes"],
            "spectral_radius": r["spectral_radius"],
            "max_non_integrator": r["max_non_integrator"], "integrators": r["integrators"],
            "unstable": r["unstable"]}


def _bode(model) -> dict:
    """Magnitude [dB] of the model's frequency response, shape (p, m, F), from 1e-3 rad/s
    to the Nyquist frequency (python-control)."""
    omega = np.logspace(-3, np.log10(np.pi / model.ts_s), BODE_POINTS)
    mag = np.asarray(model.to_ss().frequency_response(omega).magnitude, dtype=float)
    mag = mag.reshape(len(model.output_names), len(model.input_names), omega.size)
    with np.errstate(divide="ignore"):
        db = 20.0 * np.log10(mag)
    return {"omega_rad_s": omega, "magnitude_db": db}


def _steps(model, plant, info, max_points: int) -> tuple[list[dict], str | None]:
    """Held steps (+- each channel's typical deviation) of model and plant, recomputed."""
    if plant is None:
        return [], ("held steps not recomputed: the plant's code cannot be loaded (measured "
                    "trials, an unknown plant reference, or parameters changed since)")
    channels = [model.channel] if model.channel else list(info.channel_names)
    out, notes = [], []
    for ch in channels:
        if ch not in info.channels:
            continue
        cinfo = info.channels[ch]
        outputs = step_outputs(model, ch, cinfo, merged_driven=False)
        if not outputs:
            continue
        responses = []
        hold_s = max(cinfo.step_times_s, default=STEP_HORIZON_S)  # the channel's own check
        for amp in (cinfo.step, -cinfo.step):
            try:
                dev, y = held_step_response(model, plant, ch, amp, hold_s, info.dt_s)
            except (BadInput, ValueError) as exc:
                notes.append(f"held step {amp:+g} of {ch} not run: {exc}")
                continue
            t_p = np.arange(dev.shape[0]) * info.dt_s
            sl = thin(dev.shape[0], max_points)
            responses.append({"amplitude": amp, "t_plant_s": t_p[sl],
                              "plant": dev[sl][:, outputs],
                              "t_model_s": np.arange(y.shape[0]) * model.ts_s,
                              "model": y[:, outputs]})
        if responses:
            out.append({"channel": ch, "unit": info.unit_of(ch),
                        "outputs": [model.output_names[j] for j in outputs],
                        "output_units": [model.output_units[j] for j in outputs],
                        "responses": responses})
    return out, "; ".join(notes) or None


# ----------------------------------------------------------------- MPC

def _mpc(store: ReportStore, duration_s, max_points: int, notes: list, step) -> dict:

    row = store.models.latest("mimo")
    if row is None:
        return {"ran": False, "reason": "no MIMO model stored (lim-core merge makes one)"}
    try:
        model = model_from_row(row)
    except LimError as exc:
        return {"ran": False, "reason": str(exc)}
    plant = plant_of(store, model.provenance.get("plant_hash"))
    if plant is None:
        return {"ran": False, "reason": f"the plant of model {row['id']} cannot be loaded"}
    over = {} if duration_s is None else {
        "scenario": {"duration_s": float(duration_s),
                     "transient_s": min(200.0, 0.5 * float(duration_s))}}
    names = builtin_scenarios(plant)
    if not names:
        return {"ran": False, "model_id": row["id"],
                "reason": f"plant {plant.name!r} declares no closed-loop scenarios"}
    runs = []
    payload = model_to_dict(model)
    for done, name in enumerate(names):
        step("mpc", done, len(names))
        scenario = load_scenario(name, plant, over)
        try:
            res = run_scenario(plant, payload, scenario, keep_series=True,
                               model_label=f"model {row['id']}")
        except BadInput as exc:
            return {"ran": False, "model_id": row["id"],
                    "reason": f"scenario {name}: {exc}"}
        runs.append(_mpc_run(res, scenario, plant, max_points))
    step("mpc", len(names), len(names))
    return {"ran": True, "model_id": row["id"], "runs": runs}


def _mpc_run(res, scenario, plant, max_points: int) -> dict:
    s = res.series
    t = np.asarray(s["t_s"])
    sl = thin(t.size, max_points)
    dev = np.asarray(s["deviations"])
    supply = scenario.supply_position(t, plant.operating_point.speed_mps)
    limits = [{"name": i.name, "unit": plant.inputs[plant.input_index(i.name)].unit,
               "lower": i.lower, "upper": i.upper, "actuator_lower": i.actuator_lower,
               "actuator_upper": i.actuator_upper, "rate_per_s": i.rate_limit_per_s}
              for i in res.inputs]
    t_mpc = np.asarray(s["t_mpc_s"])
    sl_m = thin(t_mpc.size, max_points)
    return {
        "scenario": res.scenario, "description": scenario.description, "model": res.model,
        "stable": res.stable, "tracked": res.tracked, "failed": res.failed,
        "reason": res.reason, "duration_s": res.duration_s, "simulated_s": res.simulated_s,
        "transient_s": scenario.transient_s, "events_s": scenario.events(),
        "tolerance": dict(scenario.settle_tolerance),
        "outputs": [{"name": o.name, "unit": o.unit, "rms": o.rms, "max_abs": o.max_abs,
                     "peak_abs": o.peak_abs, "settling_s": o.settling_s, "mean": o.mean,
                     "settling_note": o.settling_note} for o in res.outputs],
        "inputs": [{"name": i.name, "min": i.min, "max": i.max,
                    "rms_deviation": i.rms_deviation, "max_abs_rate": i.max_abs_rate,
                    "violations": i.band_violations + i.actuator_violations
                    + i.rate_violations} for i in res.inputs],
        "hard_violations": res.hard_violations, "qp": res.qp, "qp_excess": res.qp_excess,
        "offset": res.offset,
        "qp_failure_count": res.qp_failure_count, "wall_s": res.wall_s,
        "limits": limits,
        "series": {"t_s": t[sl], "deviations": dev[sl], "reference": np.asarray(
            s["reference"])[sl], "ship_x_m": (supply + dev[:, 0])[sl], "ship_y_m": dev[sl, 1],
            "supply_x_m": supply[sl], "t_mpc_s": t_mpc[sl_m],
            "commands": np.asarray(s["commands"])[sl_m],
            "solve_ms": np.asarray(s["solve_ms"])[sl_m]},
    }
