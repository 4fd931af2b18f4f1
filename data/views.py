"""Read models (``store.views``): what a screen or document shows, read across tables in one
transaction and in SQL where it is cheaper there.

:meth:`Views.model_summaries` is the model board's: every model's headline checks without
decoding its matrices.
"""

from __future__ import annotations

import json

from lim.data.sql import Connected

_PART_PATHS = ("from_rest", "kstep", "compare_x0_estimated", "poles.spectral_radius",
               "poles.max_non_integrator", "poles.unstable", "poles.integrators", "trials",
               "warnings")
"""The parts of a checks document a summary reads (JSON paths below its root)."""


class Views:
    """Read models across the store's tables (``store.views``)."""

    def __init__(self, store: Connected):
        self._store = store

    def model_summaries(self) -> list[dict]:
        """Every stored model with its checks' headline figures, oldest first, for a board.

        Only the small parts of the stored JSON are read (SQLite's ``json_extract``: the
        matrices are never decoded in Python). Keys: ``id``, ``kind``, ``channel``,
        ``order``, ``ts_s``, ``created_at``, ``coupled`` (a merge refined on combined
        trials), ``plant_name``, ``plant_hash``, ``method``, ``simo_model_ids``, ``trials``
        (trials the model was identified from: a channel model's, a merge's channel models'
        plus its refinement trials), ``checks`` (one entry per trial set: the checks stored
        with the model, ``source`` "model", then the latest validation of each label,
        ``source`` "validation"; each with ``label``, ``trials``, ``trial_ids`` (none for
        "model"), ``from_rest`` / ``compare_x0_estimated`` {"pooled", "worst"} {output: %},
        ``kstep`` {horizon s: {"pooled", "worst"}}, ``worst_step_error_pct``,
        ``warnings``), ``operating_point`` (input -> value and ``u_mps``, the steady speed
        there), ``headline`` (the set a board shows: a channel model's own checks;
        a merge's check on combined trials, else its held-out sets averaged per output;
        ``None`` when unchecked) and the poles: ``spectral_radius``,
        ``max_non_integrator``, ``integrators``, ``unstable`` (count) and ``stable``
        (``None`` when no stored check covers the poles); ``combined_trials`` (a merge: the
        combined trials of its latest combined check, 0 when validated without one, ``None``
        unvalidated or a channel model).
        """
        with self._store._read() as c:
            rows = c.execute(
                "SELECT id, kind, channel, model_order, ts_s, created_at, "
                "json_extract(options, '$.coupled'), "
                "json_extract(payload, '$.provenance.plant_name', '$.provenance.plant_hash', "
                "'$.identification.method', '$.provenance.simo_model_ids', "
                "'$.provenance.trial_ids', '$.provenance.coupled_trial_ids', '$.checks.on', "
                "'$.operating_point'), "
                + _extract("payload", "checks.") + " FROM models ORDER BY id").fetchall()
            vrows = c.execute(
                "SELECT model_id, label, created_at, trial_ids, " + _extract("fit", "")
                + " FROM validations WHERE id IN (SELECT MAX(id) FROM validations "
                "GROUP BY model_id, label) ORDER BY model_id, id").fetchall()
        validated: dict[int, list[dict]] = {}
        for model_id, label, created_at, trial_ids, parts, worst in vrows:
            validated.setdefault(model_id, []).append(
                _part(json.loads(parts), worst, label or "validation", "validation",
                      json.loads(trial_ids), created_at))
        out: list[dict] = []
        by_id: dict[int, dict] = {}
        for row in rows:
            summary = _summary(row, validated.get(row[0], []), by_id)
            by_id[summary["id"]] = summary
            out.append(summary)
        return out


def _extract(column: str, prefix: str) -> str:
    """The parts as one JSON array, then the worst held-step error (both in C)."""
    return (f"json_extract({column}, " + ", ".join(f"'$.{prefix}{p}'" for p in _PART_PATHS)
            + f"), (SELECT max(value) FROM json_tree({column}, '$.{prefix}steps') "
            "WHERE type IN ('real', 'integer') AND path LIKE '%max_abs_error_pct%')")


def _part(values: list, worst_step, label: str, source: str, trial_ids=None,
          created_at=None) -> dict:
    """One trial set's checks, from the parts :func:`_extract` read."""
    (from_rest, kstep, compare, radius, max_other, unstable, integrators, trials,
     warnings) = values
    return {"label": label, "source": source, "created_at": created_at,
            "trials": trials, "trial_ids": trial_ids,
            "from_rest": from_rest or {}, "kstep": kstep or {},
            "compare_x0_estimated": compare or {},
            "spectral_radius": radius, "max_non_integrator": max_other,
            "unstable": unstable, "integrators": integrators,
            "worst_step_error_pct": worst_step, "warnings": warnings or []}


def _mean_of(dicts: list[dict]) -> dict:
    """Per key, the mean of the dicts' values that are not ``None`` (``None``: none is)."""
    names = dict.fromkeys(k for d in dicts for k in d)
    out = {}
    for k in names:
        vals = [d[k] for d in dicts if d.get(k) is not None]
        out[k] = sum(vals) / len(vals) if vals else None
    return out


def _averaged(sets: list[dict]) -> dict:
    """Held-out sets of a merge: per output the mean of the sets that fit it."""
    def fits(key):
        return {w: _mean_of([(s[key] or {}).get(w) or {} for s in sets])
                for w in ("pooled", "worst")}

    horizons = dict.fromkeys(h for s in sets for h in s["kstep"])
    errors = [s["worst_step_error_pct"] for s in sets
              if s["worst_step_error_pct"] is not None]
    return {**sets[0], "label": " + ".join(s["label"] for s in sets),
            "source": "validation", "trials": sum(s["trials"] or 0 for s in sets),
            "trial_ids": None, "from_rest": fits("from_rest"),
            "compare_x0_estimated": fits("compare_x0_estimated"),
            "kstep": {h: {w: _mean_of([((s["kstep"].get(h) or {}).get(w) or {})
                                       for s in sets if h in s["kstep"]])
                          for w in ("pooled", "worst")} for h in horizons},
            "worst_step_error_pct": max(errors) if errors else None,
            "warnings": sorted({w for s in sets for w in s["warnings"]})}


def _headline(kind: str, sets: list[dict], validated: list[dict]) -> dict | None:
    """The set a board shows: a channel model's own checks; a merge's check on combined
    trials, else its held-out sets averaged."""
    if kind == "simo" or not validated:
        return sets[0] if sets else None
    combined = [s for s in validated if s["label"].startswith("combined")]
    held = [s for s in validated if not s["label"].startswith("combined")]
    return combined[-1] if combined else _averaged(held)


def _summary(row: tuple, validated: list[dict], by_id: dict[int, dict]) -> dict:
    """One model's summary from its row; ``by_id`` holds the summaries of older models (a
    merge counts its channel models' trials)."""
    mid, kind, channel, order, ts_s, created_at, coupled, meta, parts, worst = row
    plant_name, plant_hash, method, simo_ids, trial_ids, coupled_ids, on, point = (
        json.loads(meta) if meta else [None] * 8)
    sets = []
    values = json.loads(parts) if parts else None
    if values and values[0]:  # checks stored with the model
        sets.append(_part(values, worst, f"identification ({on or 'held-out'} trials)",
                          "model"))
    sets += validated
    poles = next((s for s in sets if s["spectral_radius"] is not None), None)
    trials = len(trial_ids) if trial_ids else None
    if kind == "mimo" and simo_ids:
        counts = [by_id[i]["trials"] for i in simo_ids.values()
                  if i in by_id and by_id[i]["trials"]]
        trials = (sum(counts) + len(coupled_ids or [])) if counts else trials
    return {
        "id": mid, "kind": kind, "channel": channel, "order": order, "ts_s": ts_s,
        "created_at": created_at, "coupled": bool(coupled), "plant_name": plant_name,
        "plant_hash": plant_hash, "method": method, "simo_model_ids": simo_ids,
        "trials": trials, "checks": sets, "headline": _headline(kind, sets, validated),
        "operating_point": point or {},
        "spectral_radius": poles and poles["spectral_radius"],
        "max_non_integrator": poles and poles["max_non_integrator"],
        "integrators": poles and poles["integrators"],
        "unstable": poles and poles["unstable"],
        "stable": None if poles is None else not poles["unstable"],
        "combined_trials": _combined_trials(kind, validated)}


def _combined_trials(kind: str, validated: list[dict]) -> int | None:
    """A merge's combined trials in its latest combined check (0: validated on none)."""
    if kind == "simo" or not validated:
        return None
    combined = [s for s in validated if s["label"].startswith("combined")]
    return (combined[-1]["trials"] or 0) if combined else 0
