"""Schema migrations as code; the schema version is ``PRAGMA user_version``.

``MIGRATIONS[i]`` takes a database from version ``i`` to ``i + 1``; :data:`SCHEMA_VERSION`
is their count. :func:`migrate` runs the missing ones inside the caller's write
transaction (``BEGIN IMMEDIATE``), so a crash mid-migration leaves the old version.
A new migration is appended, never edited once released.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # sqlite-utils imports pandas when installed: only at a migration
    import sqlite_utils


def _v1_initial(db: sqlite_utils.Database) -> None:
    """Campaigns, trials, signals, criteria, append-only decisions, models, validations."""
    db.table("campaigns").create({
        "id": int, "name": str, "settings": str, "plant_name": str, "plant_hash": str,
        "software_version": str, "created_at": str,
    }, pk="id", not_null={"name", "settings", "created_at"})
    db.table("campaigns").create_index(["name", "plant_hash", "settings"], unique=True)

    db.table("trials").create({
        "id": int, "campaign_id": int, "key": str, "source": str, "channel": str,
        "std": float, "period_s": float, "seed": int, "duration_s": float, "dt_s": float,
        "signal_kind": str, "design": str, "plant_name": str, "plant_hash": str,
        "software_version": str, "status": str, "reason": str, "passed": int,
        "failed_criteria": str, "screening_failure": str, "clipped_fraction": float,
        "pose0": str, "meta": str, "created_at": str,
        # derived from the decisions history, kept in the same transaction
        "decision": str, "reviewer": str, "decided_at": str,
    }, pk="id", foreign_keys=[("campaign_id", "campaigns", "id")],
        not_null={"key", "source", "channel", "status", "passed", "created_at"})
    db.table("trials").create_index(["key"], unique=True)
    db.table("trials").create_index(["channel", "decision", "id"])
    db.table("trials").create_index(["channel", "passed", "id"])
    db.table("trials").create_index(["decision", "id"])
    db.table("trials").create_index(["campaign_id"])

    db.table("signals").create({
        "trial_id": int, "codec": str, "n_samples": int, "n_inputs": int, "dt_s": float,
        "t0_s": float, "du": bytes, "dy": bytes, "t": bytes,
    }, pk="trial_id", foreign_keys=[("trial_id", "trials", "id")],
        not_null={"codec", "n_samples", "n_inputs", "dt_s", "t0_s", "du", "dy"})

    db.table("criteria").create({
        "trial_id": int, "position": int, "name": str, "value": float, "limit_text": str,
        "passed": int, "unit": str, "description": str,
    }, pk=("trial_id", "position"), foreign_keys=[("trial_id", "trials", "id")],
        not_null={"name", "passed"})

    db.table("decisions").create({
        "id": int, "trial_id": int, "event": str, "verdict": str, "cancels": int,
        "reviewer": str, "at": str, "comment": str,
    }, pk="id", foreign_keys=[("trial_id", "trials", "id"), ("cancels", "decisions", "id")],
        not_null={"trial_id", "event", "reviewer", "at"})
    db.table("decisions").create_index(["trial_id", "id"])
    for op in ("UPDATE", "DELETE"):
        db.execute(f"CREATE TRIGGER decisions_no_{op.lower()} BEFORE {op} ON decisions "
                   "BEGIN SELECT RAISE(ABORT, 'decisions are append-only'); END")

    db.table("models").create({
        "id": int, "kind": str, "channel": str, "model_order": int, "ts_s": float,
        "payload": str, "options": str, "provenance": str, "fit": str,
        "software_version": str, "created_at": str,
    }, pk="id", not_null={"kind", "model_order", "ts_s", "payload", "created_at"})
    db.table("models").create_index(["kind", "channel", "id"])

    db.table("validations").create({
        "id": int, "model_id": int, "label": str, "fit": str, "trial_ids": str,
        "created_at": str,
    }, pk="id", foreign_keys=[("model_id", "models", "id")],
        not_null={"model_id", "fit", "trial_ids", "created_at"})
    db.table("validations").create_index(["model_id"])


def _v2_no_replace(db: sqlite_utils.Database) -> None:
    """``INSERT OR REPLACE`` deletes the old row without firing DELETE triggers: refuse an
    insert that reuses an existing decision id, so the history stays append-only."""
    db.execute("CREATE TRIGGER decisions_no_replace BEFORE INSERT ON decisions "
               "WHEN NEW.id IS NOT NULL AND EXISTS (SELECT 1 FROM decisions WHERE id = NEW.id) "
               "BEGIN SELECT RAISE(ABORT, 'decisions are append-only'); END")


_NUM = r"[-+]?(?:inf|\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)"
_LIMIT = re.compile(rf"^\s*({_NUM})?\s*(\.\.|<=|>=)?\s*({_NUM})?"
                    rf"(?:\s+or\s+max\|(\w+)\|\s*<=\s*({_NUM}))?\s*$")


def _limit_numbers(text: str | None) -> tuple[float, float, float | None]:
    """(low, high, quiet) of a limit text written by lim before schema 3."""
    m = _LIMIT.match(text or "")
    if not m:
        return 0.0, math.inf, None
    a, op, b, _, quiet = m.groups()
    q = float(quiet) if quiet else None
    if op == "..":
        return float(a), float(b), q
    if op == "<=":
        return 0.0, float(b), q
    if op == ">=":
        return float(b), math.inf, q
    return 0.0, math.inf, q


def _v3_plants_and_numbers(db: sqlite_utils.Database) -> None:
    """Plants declare themselves: their declarations are kept beside their trials.

    - ``plants``: hash, name, the plant reference (``default`` or ``module:factory``) and
      its declaration (JSON of :class:`lim.core.plant.info.PlantInfo`).
    - ``signals.n_outputs`` (3 for every existing trial) and ``signals.ua``: the inputs as
      the actuators achieved them (NULL where not recorded).
    - ``criteria.low``, ``high``, ``quiet``, ``output``: the limits as numbers, filled for
      existing rows from the limit text lim wrote.
    """
    db.table("plants").create({"hash": str, "name": str, "ref": str, "info": str,
                         "created_at": str}, pk="hash", not_null={"name", "info", "created_at"})
    db.execute("ALTER TABLE signals ADD COLUMN n_outputs INTEGER NOT NULL DEFAULT 3")
    db.execute("ALTER TABLE signals ADD COLUMN ua BLOB")
    for col, kind in (("low", "FLOAT"), ("high", "FLOAT"), ("quiet", "FLOAT"),
                      ("output", "TEXT")):
        db.execute(f"ALTER TABLE criteria ADD COLUMN {col} {kind}")
    rows = db.execute("SELECT DISTINCT limit_text FROM criteria").fetchall()
    for (text,) in rows:
        low, high, quiet = _limit_numbers(text)
        db.execute("UPDATE criteria SET low = ?, high = ?, quiet = ? WHERE limit_text IS ?",
                   (low, None if math.isinf(high) else high, quiet, text))
    for (name,) in db.execute("SELECT DISTINCT name FROM criteria").fetchall():
        output = name.removeprefix("max_abs_").split("_")[0] if name != "circulation" else ""
        db.execute("UPDATE criteria SET output = ? WHERE name = ?", (output, name))


def _append_only(db: sqlite_utils.Database, table: str) -> None:
    """Triggers refusing UPDATE, DELETE and an INSERT reusing an id of ``table``."""
    for op in ("UPDATE", "DELETE"):
        db.execute(f"CREATE TRIGGER {table}_no_{op.lower()} BEFORE {op} ON {table} "
                   f"BEGIN SELECT RAISE(ABORT, '{table} are append-only'); END")
    db.execute(f"CREATE TRIGGER {table}_no_replace BEFORE INSERT ON {table} "
               f"WHEN NEW.id IS NOT NULL AND EXISTS (SELECT 1 FROM {table} WHERE id = NEW.id) "
               f"BEGIN SELECT RAISE(ABORT, '{table} are append-only'); END")


def _v4_groups_and_screenings(db: sqlite_utils.Database) -> None:
    """Decisions at scale and re-screening.

    - ``decision_groups`` (append-only): id, at, reviewer, verdict (approve/reject, or undo
      for a group that took back another), comment, description (the filter or ids it was
      made from), count (events recorded), against_screening (approvals of failed and
      rejections of passed trials, at the time), undoes (the group an undo group took back).
    - ``decisions.group_id``: the group a decide or undo event belongs to (NULL: single).
    - ``screenings``: id, at, criteria (the merged criteria document, JSON), description,
      source, plant_hash, trials, changed, completed_at. Rows are never deleted; a
      screening is written in batches and becomes current only when ``completed_at`` is
      set (the one update allowed, once).
    - ``screening_verdicts`` (append-only): (screening_id, trial_id), passed,
      failed_criteria, screening_failure, criteria (JSON list of the criterion results),
      prev_passed, prev_failed_criteria, prev_screening_failure (the verdict it replaced,
      so the verdict stored with the trial is never lost).
    - ``trials.screening_id`` (the screening of the current verdict, NULL: the verdict
      stored with the trial) and ``trials.changed`` (1 when that screening changed its
      pass/fail verdict), derived caches like ``trials.decision``.
    """
    db.table("decision_groups").create({
        "id": int, "at": str, "reviewer": str, "verdict": str, "comment": str,
        "description": str, "count": int, "against_screening": int, "undoes": int,
    }, pk="id", foreign_keys=[("undoes", "decision_groups", "id")],
        not_null={"at", "reviewer", "verdict", "count", "against_screening"})
    db.table("decision_groups").create_index(["reviewer", "id"])
    db.table("decision_groups").create_index(["undoes"])
    _append_only(db, "decision_groups")
    # ADD COLUMN keeps the decisions table and its append-only triggers as they are
    db.execute("ALTER TABLE decisions ADD COLUMN group_id INTEGER "
               "REFERENCES decision_groups(id)")
    db.execute("CREATE INDEX idx_decisions_group_id ON decisions (group_id)")

    db.table("screenings").create({
        "id": int, "at": str, "criteria": str, "description": str, "source": str,
        "plant_hash": str, "trials": int, "changed": int, "completed_at": str,
    }, pk="id", not_null={"at", "criteria"})
    db.execute("CREATE TRIGGER screenings_no_delete BEFORE DELETE ON screenings "
               "BEGIN SELECT RAISE(ABORT, 'screenings are append-only'); END")
    db.execute("CREATE TRIGGER screenings_complete_once BEFORE UPDATE ON screenings "
               "WHEN OLD.completed_at IS NOT NULL OR NEW.id IS NOT OLD.id "
               "OR NEW.at IS NOT OLD.at OR NEW.criteria IS NOT OLD.criteria "
               "OR NEW.description IS NOT OLD.description OR NEW.source IS NOT OLD.source "
               "OR NEW.plant_hash IS NOT OLD.plant_hash "
               "BEGIN SELECT RAISE(ABORT, 'screenings are append-only'); END")
    db.table("screening_verdicts").create({
        "screening_id": int, "trial_id": int, "passed": int, "failed_criteria": str,
        "screening_failure": str, "criteria": str, "prev_passed": int,
        "prev_failed_criteria": str, "prev_screening_failure": str,
    }, pk=("screening_id", "trial_id"),
        foreign_keys=[("screening_id", "screenings", "id"), ("trial_id", "trials", "id")],
        not_null={"passed", "criteria"})
    db.table("screening_verdicts").create_index(["trial_id", "screening_id"])
    for op in ("UPDATE", "DELETE"):
        db.execute(f"CREATE TRIGGER screening_verdicts_no_{op.lower()} BEFORE {op} ON "
                   "screening_verdicts BEGIN SELECT RAISE(ABORT, 'screening verdicts are "
                   "append-only'); END")
    db.execute("ALTER TABLE trials ADD COLUMN screening_id INTEGER REFERENCES screenings(id)")
    db.execute("ALTER TABLE trials ADD COLUMN changed INTEGER NOT NULL DEFAULT 0")
    db.execute("CREATE INDEX idx_trials_screening_changed ON trials (screening_id, changed)")


def _v5_exports(db: sqlite_utils.Database) -> None:
    """A record of every model written for use (append-only): ``exports`` with id, model_id,
    path (absolute), format (json/mat/npz), who (the login or reviewer name), via (the
    program: ``lim-core export``, ``lim-core batch``, ``lim-tui``), at (UTC ISO),
    software_version. Nothing existing changes."""
    db.table("exports").create({
        "id": int, "model_id": int, "path": str, "format": str, "who": str, "via": str,
        "at": str, "software_version": str,
    }, pk="id", foreign_keys=[("model_id", "models", "id")],
        not_null={"model_id", "path", "format", "who", "via", "at"})
    db.table("exports").create_index(["model_id", "id"])
    _append_only(db, "exports")


def _v6_commits(db: sqlite_utils.Database) -> None:
    """``software_commit`` beside every ``software_version`` (campaigns, trials, models,
    exports): the git commit of the lim that wrote the row, so two rows of one version can be
    told apart. NULL (unknown) for every existing row: the commit was not recorded then."""
    for table in ("campaigns", "trials", "models", "exports"):
        # ADD COLUMN fires no trigger: the append-only exports stay as they are
        db.execute(f"ALTER TABLE {table} ADD COLUMN software_commit TEXT")


def _v7_four_eyes(db: sqlite_utils.Database) -> None:
    """Four-eyes review: a campaign may require two independent reviewers per trial.

    - ``campaigns.reviewers_required`` (1 or 2; 1 for every existing campaign).
    - ``decisions.role``: the place a decide event takes in a four-eyes review (``first``,
      ``second``, ``resolution`` by a third reviewer, ``joint``, or ``auto`` for the batch's
      approval, which counts as no reviewer); NULL for every existing event and for every
      decision in a campaign of one reviewer.
    - ``trials.review`` and ``trials.review_verdict``: derived from the history like
      ``trials.decision`` (NULL in a campaign of one reviewer; else ``pending``,
      ``awaiting``, ``agreed``, ``disputed`` or ``resolved``, and the verdict agreed or
      resolved on).
    Existing decisions are untouched (ADD COLUMN fires no trigger).
    """
    db.execute("ALTER TABLE campaigns ADD COLUMN reviewers_required INTEGER NOT NULL "
               "DEFAULT 1")
    db.execute("ALTER TABLE decisions ADD COLUMN role TEXT")
    db.execute("ALTER TABLE trials ADD COLUMN review TEXT")
    db.execute("ALTER TABLE trials ADD COLUMN review_verdict TEXT")
    db.execute("CREATE INDEX idx_trials_review ON trials (review, id)")


MIGRATIONS: tuple[Callable[[sqlite_utils.Database], None], ...] = (
    _v1_initial, _v2_no_replace, _v3_plants_and_numbers, _v4_groups_and_screenings,
    _v5_exports, _v6_commits, _v7_four_eyes)
SCHEMA_VERSION = len(MIGRATIONS)


def migrate(db: sqlite_utils.Database, from_version: int) -> int:
    """Apply the migrations after ``from_version`` (inside the open transaction).

    Returns the new version (:data:`SCHEMA_VERSION`).
    """
    if not 0 <= from_version <= SCHEMA_VERSION:
        raise ValueError(f"no migration from schema version {from_version}")
    for version in range(from_version, SCHEMA_VERSION):
        MIGRATIONS[version](db)
        db.execute(f"PRAGMA user_version = {version + 1}")
    return SCHEMA_VERSION
