"""``lim-core check``: is the database whole, and if not, what is affected?

:func:`check_database` runs SQLite's own check (``PRAGMA quick_check``, or the slower
``integrity_check``), then lim's: every trial has its signals, every screened trial its
criteria, the cached current decision agrees with the append-only history, and with
``full`` every signal blob and model JSON decodes. It works on a file the store refuses to
open (a damaged schema): SQLite's findings are still reported.
"""

from __future__ import annotations

import json
import sqlite3
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from lim.core.base.errors import Source
from lim.data.codec import EncodedSignals, decode_signals
from lim.data.decisions import standing_decision
from lim.data.errors import MissingDatabase, NotADatabase
from lim.data.four_eyes import review_state
from lim.data.records import DecisionEvent

COUNTED = ("campaigns", "trials", "signals", "criteria", "decisions", "models", "validations")


@dataclass
class CheckReport:
    """Findings of :func:`check_database`; ``ok`` when there are none."""

    path: str
    full: bool
    schema_version: int | None = None
    sqlite: list[str] = field(default_factory=list)
    """SQLite's check: ``["ok"]`` or its messages (at most 100)."""
    counts: dict = field(default_factory=dict)
    missing_signals: list[int] = field(default_factory=list)
    missing_screening: list[int] = field(default_factory=list)
    decision_mismatch: list[int] = field(default_factory=list)
    """Trials whose cached decision differs from the one derived from the history."""
    damaged: list[dict] = field(default_factory=list)
    """``{"kind": "trial"|"model", "id": ..., "error": ...}`` (``full`` only)."""
    error: str | None = None
    """The check could not run to its end (the file is not readable as SQLite)."""

    @property
    def ok(self) -> bool:
        return (self.error is None and self.sqlite == ["ok"] and not self.missing_signals
                and not self.missing_screening and not self.decision_mismatch
                and not self.damaged)

    def findings(self) -> list[str]:
        """One line per problem, for the analyst."""
        out = []
        if self.error:
            out.append(self.error)
        out += [f"SQLite: {m}" for m in self.sqlite if m != "ok"]
        for what, ids in (("have no signals", self.missing_signals),
                          ("have no screening", self.missing_screening),
                          ("have a cached decision or review that differs from their history",
                           self.decision_mismatch)):
            if ids:
                out.append(f"{len(ids)} trials {what}: {_ids(ids)}")
        out += [f"{d['kind']} {d['id']}: {d['error']}" for d in self.damaged]
        return out

    def to_dict(self) -> dict:
        return {"path": self.path, "ok": self.ok, "full": self.full,
                "schema_version": self.schema_version, "sqlite": self.sqlite,
                "counts": self.counts, "missing_signals": self.missing_signals,
                "missing_screening": self.missing_screening,
                "decision_mismatch": self.decision_mismatch, "damaged": self.damaged,
                "error": self.error, "findings": self.findings()}


def _ids(ids: list[int]) -> str:
    shown = ", ".join(map(str, ids[:20]))
    return shown + (f", ... ({len(ids) - 20} more)" if len(ids) > 20 else "")


def check_database(path: str, full: bool = False, busy_timeout_s: float = 10.0
                   ) -> CheckReport:
    """Check the database at ``path`` without changing it.

    Parameters
    ----------
    path : str
    full : bool
        ``integrity_check`` instead of ``quick_check``, and decode every stored record.

    Raises
    ------
    MissingDatabase
        There is no file at ``path`` (nothing is created).
    """
    if not Path(path).exists():
        raise MissingDatabase("no such database", source=Source(str(path)))
    report = CheckReport(str(path), full)
    conn = sqlite3.connect(path, timeout=busy_timeout_s, isolation_level=None)
    try:
        try:
            report.schema_version = conn.execute("PRAGMA user_version").fetchone()[0]
            pragma = "integrity_check" if full else "quick_check"
            report.sqlite = [r[0] for r in conn.execute(f"PRAGMA {pragma}(100)")]
        except sqlite3.DatabaseError as exc:
            if "not a database" in str(exc):  # not damaged: the wrong file
                raise NotADatabase(f"not an SQLite database ({exc})",
                                   source=Source(str(path))) from None
            report.error = f"SQLite cannot read the file: {exc}"
            return report
        try:
            _lim_checks(conn, report)
        except sqlite3.DatabaseError as exc:  # a damaged page met by lim's own queries
            report.error = f"reading lim's tables failed: {exc}"
    finally:
        conn.close()
    return report


def _lim_checks(conn: sqlite3.Connection, report: CheckReport) -> None:
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    missing = [t for t in COUNTED if t not in tables]
    if missing:
        report.error = f"not a lim database or incomplete: no table {', '.join(missing)}"
        return
    report.counts = {t: conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                     for t in COUNTED}
    report.missing_signals = [r[0] for r in conn.execute(
        "SELECT id FROM trials t WHERE NOT EXISTS (SELECT 1 FROM signals s "
        "WHERE s.trial_id = t.id) ORDER BY id")]
    # a trial stored "not screened" (screening_failure set) has no criteria by design
    for extra in ("decision_groups", "screenings", "screening_verdicts",  # schema 4
                  "exports"):  # schema 5
        if extra in tables:
            report.counts[extra] = conn.execute(f"SELECT count(*) FROM {extra}").fetchone()[0]
    # a re-screened trial's criteria are its screening's (screening_verdicts)
    rescreened = ("AND NOT EXISTS (SELECT 1 FROM screening_verdicts v WHERE v.trial_id = t.id) "
                  if "screening_verdicts" in tables else "")
    report.missing_screening = [r[0] for r in conn.execute(
        "SELECT id FROM trials t WHERE screening_failure IS NULL AND NOT EXISTS "
        f"(SELECT 1 FROM criteria c WHERE c.trial_id = t.id) {rescreened}ORDER BY id")]
    report.decision_mismatch = _decision_mismatch(conn)
    if report.full:
        report.damaged = _damaged_records(conn)


def _decision_mismatch(conn: sqlite3.Connection) -> list[int]:

    four = "role" in {r[1] for r in conn.execute("PRAGMA table_info('decisions')")}
    role = ", NULL, role" if four else ""  # schema 7: the four-eyes role and review cache
    history: dict[int, list] = {}
    for row in conn.execute("SELECT id, trial_id, event, verdict, cancels, reviewer, at, "
                            f"comment{role} FROM decisions ORDER BY id"):
        history.setdefault(row[1], []).append(DecisionEvent(*row))
    review = (", t.review, t.review_verdict, coalesce(c.reviewers_required, 1)" if four
              else ", NULL, NULL, 1")
    bad = []
    for tid, decision, reviewer, status, verdict, required in conn.execute(
            f"SELECT t.id, t.decision, t.reviewer{review} FROM trials t LEFT JOIN campaigns c "
            "ON c.id = t.campaign_id ORDER BY t.id"):
        events = history.get(tid, [])
        standing = standing_decision(events)
        expected = (standing.verdict, standing.reviewer) if standing else (None, None)
        state = review_state(events) if required > 1 else None
        cached = (state.status, state.verdict) if state else (None, None)
        if (decision, reviewer) != expected or (status, verdict) != cached:
            bad.append(tid)
    return bad


def _damaged_records(conn: sqlite3.Connection) -> list[dict]:

    damaged = []
    for row in conn.execute("SELECT trial_id, codec, n_samples, n_inputs, dt_s, t0_s, du, "
                            "dy, t, n_outputs, ua FROM signals ORDER BY trial_id"):
        try:
            decode_signals(EncodedSignals(*row[1:]))
        except (zlib.error, ValueError, KeyError, TypeError) as exc:
            damaged.append({"kind": "trial", "id": row[0], "error": f"signals: {exc}"})
    for tid, design, meta, pose0 in conn.execute("SELECT id, design, meta, pose0 FROM trials "
                                                  "ORDER BY id"):
        for name, text in (("design", design), ("meta", meta), ("pose0", pose0)):
            try:
                json.loads(text) if text is not None else None
            except (json.JSONDecodeError, TypeError) as exc:
                damaged.append({"kind": "trial", "id": tid, "error": f"{name}: {exc}"})
    for mid, *texts in conn.execute("SELECT id, payload, options, provenance, fit FROM models "
                                    "ORDER BY id"):
        for name, text in zip(("payload", "options", "provenance", "fit"), texts,
                              strict=True):
            try:
                json.loads(text) if text is not None else None
            except (json.JSONDecodeError, TypeError) as exc:
                damaged.append({"kind": "model", "id": mid, "error": f"{name}: {exc}"})
    return damaged
