"""Re-screenings (``store.screenings``): the append-only ``screenings`` and
``screening_verdicts`` tables, and the current verdict each complete screening gives its
trials (cached in ``trials.passed``, ``failed_criteria``, ``screening_failure``,
``screening_id`` and ``changed``)."""

from __future__ import annotations

import builtins
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass

from lim.core.base.errors import BadInput
from lim.core.base.verdict import Verdict
from lim.data.errors import UnknownId
from lim.data.records import criterion_rows, from_json, to_json, utc_now
from lim.data.sql import (
    CHUNK,
    Connected,
    all_rows,
    inserted_id,
    one,
    ranges_text,
    require_trial,
)


@dataclass(frozen=True)
class PendingScreening:
    """A screening being written (:meth:`Screenings.begin`): its verdicts wait in this
    connection's temporary tables, invisible to every other reader, until
    :meth:`Screenings.complete` stores them and makes them current in one transaction."""

    token: int


class Screenings:
    """Screen stored trials again, batch by batch, and make the new verdicts current at once
    (``store.screenings``).

    The batches are staged in temporary tables of the store's connection rather than in the
    database: a re-screening that fails, is cancelled or is killed half-way leaves nothing in
    the file, and staging takes no write lock, so other processes keep writing meanwhile.
    """

    def __init__(self, store: Connected):
        self._store = store
        self._staged = False

    def begin(self, criteria: dict, description: str | None = None,
              source: str | None = None, plant_hash: str | None = None) -> PendingScreening:
        """Start a screening (nothing stored until :meth:`complete`).

        ``criteria`` is the merged criteria document (JSON-serialisable) the verdicts are
        judged by; it is stored with the screening.
        """
        with self._store._read() as c:
            self._stage_tables(c)
            cur = c.execute("INSERT INTO temp.staged_screenings (at, criteria, description, "
                            "source, plant_hash) VALUES (?, ?, ?, ?, ?)",
                            (utc_now(), to_json(criteria), description, source, plant_hash))
            return PendingScreening(inserted_id(cur))

    def add_verdicts(self, pending: PendingScreening,
                     rows: Sequence[tuple[int, Verdict]]) -> int:
        """Stage one batch of ``(trial_id, verdict)`` of a screening :meth:`begin` started;
        returns how many.

        Raises
        ------
        UnknownId
            No such screening or trial.
        BadInput
            The screening is complete already, or a trial is given twice.
        """
        with self._store._read() as c:
            self._check_open(c, pending)
            ids = [int(t) for t, _ in rows]
            found: set[int] = set()
            for start in range(0, len(ids), CHUNK):
                chunk = ids[start:start + CHUNK]
                found.update(r[0] for r in c.execute(
                    f"SELECT id FROM trials WHERE id IN ({', '.join('?' * len(chunk))})",
                    chunk))
            missing = [t for t in ids if t not in found]
            if missing:
                raise UnknownId(f"no such trials {ranges_text(missing)} in {self._store.path}",
                                param="rows", value=missing)
            values = [(pending.token, tid, int(v.passed), ",".join(v.failed_names), v.failure,
                       to_json(criterion_rows(v))) for tid, v in
                      zip(ids, (v for _, v in rows), strict=True)]
            c.execute("SAVEPOINT stage")  # the batch whole or not at all
            try:
                c.executemany("INSERT INTO temp.staged_verdicts (token, trial_id, passed, "
                              "failed_criteria, screening_failure, criteria) VALUES "
                              "(?, ?, ?, ?, ?, ?)", values)
            except BaseException as exc:
                c.execute("ROLLBACK TO stage")
                c.execute("RELEASE stage")
                if isinstance(exc, sqlite3.IntegrityError) and "UNIQUE" in str(exc):
                    raise BadInput("the screening being written: a trial was given twice",
                                   param="rows") from None
                raise
            c.execute("RELEASE stage")
        return len(values)

    def complete(self, pending: PendingScreening) -> dict:
        """Store a screening and make it current (one transaction): every trial it screened
        takes its verdict, each verdict row keeping the one it replaced; returns ``{"id",
        "trials", "changed"}`` (``changed``: pass/fail flipped). Analyst decisions are not
        touched."""
        with self._store._write() as c:
            self._check_open(c, pending)
            screening_id = inserted_id(c.execute(
                "INSERT INTO screenings (at, criteria, description, source, plant_hash, "
                "trials, changed, completed_at) SELECT at, criteria, description, source, "
                "plant_hash, 0, 0, NULL FROM temp.staged_screenings WHERE token = ?",
                (pending.token,)))
            c.execute("INSERT INTO screening_verdicts (screening_id, trial_id, passed, "
                      "failed_criteria, screening_failure, criteria, prev_passed, "
                      "prev_failed_criteria, prev_screening_failure) SELECT ?, s.trial_id, "
                      "s.passed, s.failed_criteria, s.screening_failure, s.criteria, "
                      "t.passed, t.failed_criteria, t.screening_failure FROM "
                      "temp.staged_verdicts s JOIN trials t ON t.id = s.trial_id WHERE "
                      "s.token = ? ORDER BY s.trial_id", (screening_id, pending.token))
            n = c.execute("SELECT count(*) FROM screening_verdicts WHERE screening_id = ?",
                          (screening_id,)).fetchone()[0]
            c.execute("UPDATE trials SET changed = (trials.passed != v.passed), "
                      "passed = v.passed, failed_criteria = v.failed_criteria, "
                      "screening_failure = v.screening_failure, screening_id = v.screening_id "
                      "FROM screening_verdicts v WHERE v.screening_id = ? AND "
                      "v.trial_id = trials.id", (screening_id,))
            changed = c.execute("SELECT count(*) FROM trials WHERE screening_id = ? AND "
                                "changed = 1", (screening_id,)).fetchone()[0]
            c.execute("UPDATE screenings SET trials = ?, changed = ?, completed_at = ? "
                      "WHERE id = ?", (n, changed, utc_now(), screening_id))
            c.execute("DELETE FROM temp.staged_verdicts WHERE token = ?", (pending.token,))
            c.execute("UPDATE temp.staged_screenings SET completed_id = ?, completed_at = ? "
                      "WHERE token = ?", (screening_id, utc_now(), pending.token))
        return {"id": screening_id, "trials": n, "changed": changed}

    def discard(self, pending: PendingScreening) -> None:
        """Drop a screening that will not be completed (failed, cancelled): its staged
        verdicts are freed; nothing had been stored."""
        with self._store._read() as c:
            if self._staged:
                c.execute("DELETE FROM temp.staged_verdicts WHERE token = ?", (pending.token,))
                c.execute("DELETE FROM temp.staged_screenings WHERE token = ? AND "
                          "completed_id IS NULL", (pending.token,))

    def current(self) -> dict | None:
        """The latest complete screening (``None``: every verdict is the one stored with its
        trial). Keys: id, at, criteria (decoded), description, source, plant_hash, trials,
        changed, completed_at."""
        with self._store._read() as c:
            row = one(c, "SELECT * FROM screenings WHERE completed_at IS NOT NULL "
                         "ORDER BY id DESC LIMIT 1")
        if row is not None:
            row["criteria"] = from_json(row["criteria"])
        return row

    def list(self) -> builtins.list[dict]:
        """Every complete screening, oldest first (criteria decoded)."""
        with self._store._read() as c:
            rows = all_rows(c, "SELECT * FROM screenings WHERE completed_at IS NOT NULL "
                               "ORDER BY id")
        for r in rows:
            r["criteria"] = from_json(r["criteria"])
        return rows

    def history(self, trial_id: int) -> builtins.list[dict]:
        """The trial's verdicts, oldest first: the one stored with it (``screening_id``
        ``None``), then one per complete screening that judged it. Keys: screening_id,
        passed (bool), failed (list), failure."""
        with self._store._read() as c:
            require_trial(c, trial_id, self._store.path)
            rows = c.execute("SELECT v.screening_id, v.passed, v.failed_criteria, "
                             "v.screening_failure, v.prev_passed, v.prev_failed_criteria, "
                             "v.prev_screening_failure FROM screening_verdicts v JOIN "
                             "screenings s ON s.id = v.screening_id WHERE v.trial_id = ? AND "
                             "s.completed_at IS NOT NULL ORDER BY v.screening_id",
                             (trial_id,)).fetchall()
            now = c.execute("SELECT passed, failed_criteria, screening_failure FROM trials "
                            "WHERE id = ?", (trial_id,)).fetchone()
        first = rows[0][4:] if rows else now

        def entry(sid, passed, failed, failure):
            return {"screening_id": sid, "passed": passed == 1,
                    "failed": failed.split(",") if failed else [], "failure": failure}

        return [entry(None, *first)] + [entry(*r[:4]) for r in rows]

    def _stage_tables(self, c: sqlite3.Connection) -> None:
        if self._staged:
            return
        c.execute("CREATE TEMP TABLE IF NOT EXISTS staged_screenings (token INTEGER PRIMARY "
                  "KEY, at TEXT, criteria TEXT, description TEXT, source TEXT, plant_hash "
                  "TEXT, completed_id INTEGER, completed_at TEXT)")
        c.execute("CREATE TEMP TABLE IF NOT EXISTS staged_verdicts (token INTEGER, trial_id "
                  "INTEGER, passed INTEGER, failed_criteria TEXT, screening_failure TEXT, "
                  "criteria TEXT, PRIMARY KEY (token, trial_id))")
        self._staged = True

    def _check_open(self, c: sqlite3.Connection, pending) -> None:
        row = None
        if self._staged and isinstance(pending, PendingScreening):
            row = c.execute("SELECT completed_id, completed_at FROM temp.staged_screenings "
                            "WHERE token = ?", (pending.token,)).fetchone()
        if row is None:
            raise UnknownId(f"no such screening being written: {pending!r}",
                            param="screening_id", value=pending)
        if row[0] is not None:
            raise BadInput(f"screening {row[0]}: already complete (at {row[1]})")
