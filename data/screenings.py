"""Re-screenings (``store.screenings``): the append-only ``screenings`` and
``screening_verdicts`` tables, and the current verdict each complete screening gives its
trials (cached in ``trials.passed``, ``failed_criteria``, ``screening_failure``,
``screening_id`` and ``changed``)."""

from __future__ import annotations

import builtins
import sqlite3
from collections.abc import Sequence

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


class Screenings:
    """Screen stored trials again, batch by batch, and make the new verdicts current at once
    (``store.screenings``)."""

    def __init__(self, store: Connected):
        self._store = store

    def begin(self, criteria: dict, description: str | None = None,
              source: str | None = None, plant_hash: str | None = None) -> int:
        """Start a screening (not current until :meth:`complete`); its id.

        ``criteria`` is the merged criteria document (JSON-serialisable) the verdicts are
        judged by; it is stored with the screening.
        """
        with self._store._write() as c:
            return inserted_id(c.execute(
                "INSERT INTO screenings (at, criteria, description, source, "
                "plant_hash, trials, changed, completed_at) VALUES "
                "(?, ?, ?, ?, ?, 0, 0, NULL)",
                (utc_now(), to_json(criteria), description, source, plant_hash)))

    def add_verdicts(self, screening_id: int, rows: Sequence[tuple[int, Verdict]]) -> int:
        """Store one batch of ``(trial_id, verdict)`` of an unfinished screening (one
        transaction); returns how many. Each row keeps the verdict it will replace.

        Raises
        ------
        UnknownId
            No such screening or trial.
        BadInput
            The screening is complete already, or a trial is given twice.
        """
        with self._store._write() as c:
            self._check_open(c, screening_id)
            ids = [int(t) for t, _ in rows]
            prev: dict[int, tuple] = {}
            for start in range(0, len(ids), CHUNK):
                chunk = ids[start:start + CHUNK]
                prev.update((r[0], r[1:]) for r in c.execute(
                    "SELECT id, passed, failed_criteria, screening_failure FROM trials WHERE "
                    f"id IN ({', '.join('?' * len(chunk))})", chunk))
            missing = [t for t in ids if t not in prev]
            if missing:
                raise UnknownId(f"no such trials {ranges_text(missing)} in {self._store.path}",
                                param="rows", value=missing)
            values = [(screening_id, tid, int(v.passed), ",".join(v.failed_names), v.failure,
                       to_json(criterion_rows(v)), *prev[tid]) for tid, v in
                      zip(ids, (v for _, v in rows), strict=True)]
            try:
                c.executemany("INSERT INTO screening_verdicts (screening_id, trial_id, passed, "
                              "failed_criteria, screening_failure, criteria, prev_passed, "
                              "prev_failed_criteria, prev_screening_failure) VALUES "
                              "(?, ?, ?, ?, ?, ?, ?, ?, ?)", values)
            except sqlite3.IntegrityError as exc:
                if "UNIQUE" not in str(exc):
                    raise
                raise BadInput(f"screening {screening_id}: a trial was given twice",
                               param="rows") from None
        return len(values)

    def complete(self, screening_id: int) -> dict:
        """Make a screening current (one transaction): every trial it screened takes its
        verdict; returns ``{"id", "trials", "changed"}`` (``changed``: pass/fail flipped).
        Analyst decisions are not touched."""
        with self._store._write() as c:
            self._check_open(c, screening_id)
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
        return {"id": screening_id, "trials": n, "changed": changed}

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

    def _check_open(self, c: sqlite3.Connection, screening_id) -> None:
        row = c.execute("SELECT completed_at FROM screenings WHERE id = ?",
                        (screening_id,)).fetchone()
        if row is None:
            raise UnknownId(f"no such screening {screening_id!r} in {self._store.path}",
                            param="screening_id", value=screening_id)
        if row[0] is not None:
            raise BadInput(f"screening {screening_id}: already complete (at {row[0]})")
