"""Campaigns, plants and trials: the store's ``campaigns``, ``plants``, ``trials``, ``signals``
and ``criteria`` tables (``store.campaigns``, ``store.plants``, ``store.trials``)."""

from __future__ import annotations

import builtins
import sqlite3
import zlib
from collections.abc import Iterable, Sequence

from lim.core.base import version
from lim.core.base.errors import BadInput
from lim.core.base.names import check_name
from lim.core.base.trial import TrialResult
from lim.core.base.verdict import Verdict
from lim.core.plant.info import PlantInfo
from lim.data.codec import DEFAULT_CODEC
from lim.data.errors import DamagedRecord, UnknownId
from lim.data.records import (
    TRIAL_COLUMNS,
    AddResult,
    PreparedTrial,
    StoredTrial,
    from_json,
    prepare_batch,
    prepare_trial,
    stored_trial,
    to_json,
    utc_now,
)
from lim.data.sql import CHUNK, Connected, all_rows, inserted_id, one
from lim.data.trial_filter import TrialFilter

DECISION_FILTERS = ("approve", "reject", "pending")
APPROVED_SQL = ("(CASE WHEN review IS NULL THEN decision = 'approve' ELSE "
                "review IN ('agreed', 'resolved') AND review_verdict = 'approve' END)")
"""The trials identification uses: approved, and in a four-eyes campaign approved by two
reviewers or on resolution (``trials.review`` is NULL in a campaign of one reviewer)."""
ORDER_COLUMNS = ("id", "channel", "std", "period_s", "seed", "passed", "failed_criteria",
                 "decision", "reviewer", "created_at", "decided_at")

_LIST_COLUMNS = ("id, key, campaign_id, source, channel, std, period_s, seed, status, "
                 "plant_hash, signal_kind, passed, failed_criteria, clipped_fraction, decision, "
                 "reviewer, decided_at, created_at, screening_id, changed, software_version, "
                 "software_commit, review")


class Campaigns:
    """The sweeps' campaigns (``store.campaigns``)."""

    def __init__(self, store: Connected):
        self._store = store

    def create(self, name: str, settings: dict, plant_name: str | None,
               plant_hash: str | None) -> int:
        """A sweep's campaign id; the same (name, settings, plant hash) returns the same id."""
        if not name:
            raise BadInput("must not be empty", param="name", value=name)
        text, stamp = to_json(settings), version.commit()  # before the write: git may run
        with self._store._write() as c:
            row = c.execute("SELECT id FROM campaigns WHERE name = ? AND settings = ? AND "
                            "plant_hash IS ?", (name, text, plant_hash)).fetchone()
            if row:
                return row[0]
            return inserted_id(c.execute(
                "INSERT INTO campaigns (name, settings, plant_name, plant_hash, "
                "software_version, software_commit, created_at) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (name, text, plant_name, plant_hash, version.__version__, stamp,
                 utc_now())))

    def discard_empty(self, campaign_id: int) -> bool:
        """Delete the campaign if no trial belongs to it (a sweep that failed before storing
        any); whether it was deleted."""
        with self._store._write() as c:
            gone = c.execute("DELETE FROM campaigns WHERE id = ? AND NOT EXISTS (SELECT 1 "
                             "FROM trials WHERE campaign_id = ?)", (campaign_id, campaign_id))
            return gone.rowcount > 0

    def get(self, campaign_id: int) -> dict:
        """One campaign (``settings`` decoded)."""
        with self._store._read() as c:
            row = one(c, "SELECT * FROM campaigns WHERE id = ?", (campaign_id,))
        if row is None:
            raise UnknownId(f"no such campaign {campaign_id!r} in {self._store.path}",
                            param="campaign_id", value=campaign_id)
        row["settings"] = from_json(row["settings"])
        return row

    def list(self) -> builtins.list[dict]:
        """Every campaign, oldest first (``settings`` decoded)."""
        with self._store._read() as c:
            rows = all_rows(c, "SELECT * FROM campaigns ORDER BY id")
        for r in rows:
            r["settings"] = from_json(r["settings"])
        return rows


class Plants:
    """The plants' declarations kept beside their trials (``store.plants``)."""

    def __init__(self, store: Connected):
        self._store = store

    def register(self, info: PlantInfo, ref: str | None = None) -> None:
        """Keep a plant's declaration beside its trials (once per parameter hash).

        ``ref`` is how to load the plant again (``"default"`` or ``"module:factory"``),
        when known; a later registration with a reference fills in a missing one.
        """
        text = to_json(info.to_dict())
        with self._store._write() as c:
            c.execute("INSERT INTO plants (hash, name, ref, info, created_at) VALUES "
                      "(?, ?, ?, ?, ?) ON CONFLICT(hash) DO UPDATE SET "
                      "ref = coalesce(plants.ref, excluded.ref)",
                      (info.parameter_hash, info.name, ref, text, utc_now()))

    def info(self, plant_hash: str | None) -> PlantInfo | None:
        """The declaration stored for ``plant_hash``, or ``None``."""
        with self._store._read() as c:
            row = c.execute("SELECT info FROM plants WHERE hash = ?", (plant_hash,)).fetchone()
        if row is None:
            return None
        try:
            return PlantInfo.from_dict(from_json(row[0]))
        except (ValueError, TypeError, KeyError, BadInput) as exc:
            raise DamagedRecord(f"{self._store.path}: plant {plant_hash}: its stored "
                                f"declaration cannot be read ({exc})") from None

    def list(self) -> builtins.list[dict]:
        """Every stored plant: ``hash``, ``name``, ``ref``, ``trials`` (count)."""
        with self._store._read() as c:
            rows = c.execute("SELECT p.hash, p.name, p.ref, (SELECT count(*) FROM trials t "
                             "WHERE t.plant_hash = p.hash) FROM plants p ORDER BY p.created_at"
                             ).fetchall()
        return [{"hash": h, "name": n, "ref": r, "trials": k} for h, n, r, k in rows]


class Trials:
    """The trials with their signals and criteria (``store.trials``)."""

    def __init__(self, store: Connected):
        self._store = store

    # ----------------------------------------------------------------- write

    def add(self, results: Sequence[TrialResult], verdicts: Sequence[Verdict | None],
            plant_name: str | None, plant_hash: str | None,
            campaign_id: int | None = None, codec: str = DEFAULT_CODEC) -> AddResult:
        """Encode and store a batch in ONE transaction, skipping keys already stored.

        ``verdicts[i]`` screens ``results[i]`` (``None``: not screened). See
        :meth:`add_prepared` for the insert and the returned :class:`AddResult`.
        """
        if len(results) != len(verdicts):
            raise BadInput(f"{len(results)} results but {len(verdicts)} verdicts",
                           param="verdicts")
        prepared = [prepare_trial(r, v, plant_name, plant_hash, codec)
                    for r, v in zip(results, verdicts, strict=True)]
        return self.add_prepared(prepared, campaign_id)

    def add_prepared(self, prepared: Sequence[PreparedTrial],
                     campaign_id: int | None = None) -> AddResult:
        """Insert trials prepared by :func:`lim.data.prepare_trial` (e.g. in workers).

        One transaction: every new trial gets its row, signals and criteria, or none of
        them does. A key already stored (or repeated in the batch) is skipped and its
        existing id returned, so a rerun sweep never duplicates a trial. The commit is this
        process's, read here and not by the workers that prepared the trials: one commit
        per sweep, and git asked once.
        """
        cols = ", ".join(("campaign_id", *TRIAL_COLUMNS, "software_commit", "created_at"))
        marks = ", ".join("?" * (len(TRIAL_COLUMNS) + 3))
        insert_trial = f"INSERT INTO trials ({cols}) VALUES ({marks})"
        ids: list[int] = []
        inserted: list[bool] = []
        now, stamp = utc_now(), version.commit()  # before the write: git may run
        with self._store._write() as c:
            if campaign_id is not None and not c.execute(
                    "SELECT 1 FROM campaigns WHERE id = ?", (campaign_id,)).fetchone():
                raise UnknownId(f"no such campaign {campaign_id!r} in {self._store.path}",
                                param="campaign_id", value=campaign_id)
            known = _ids_by_key(c, [p.key for p in prepared])
            signal_rows: list[tuple] = []
            criteria_rows: list[tuple] = []
            for p in prepared:
                if p.key in known:
                    ids.append(known[p.key])
                    inserted.append(False)
                    continue
                tid = inserted_id(c.execute(insert_trial, (campaign_id, *p.values, stamp, now)))
                known[p.key] = tid
                ids.append(tid)
                inserted.append(True)
                s = p.signals
                signal_rows.append((tid, s.codec, s.n_samples, s.n_inputs, s.dt_s, s.t0_s,
                                    s.du, s.dy, s.t, s.n_outputs, s.ua))
                criteria_rows.extend((tid, *row) for row in p.criteria)
            c.executemany("INSERT INTO signals (trial_id, codec, n_samples, n_inputs, dt_s, "
                          "t0_s, du, dy, t, n_outputs, ua) VALUES "
                          "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", signal_rows)
            c.executemany("INSERT INTO criteria (trial_id, position, name, value, limit_text, "
                          "passed, unit, description, low, high, quiet, output) VALUES "
                          "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", criteria_rows)
        return AddResult(ids, inserted)

    prepare_batch = staticmethod(prepare_batch)
    """Encode a screened batch into rows for :meth:`add_prepared` (sweeps call it, in
    worker processes too: a module-level function, picklable by reference)."""

    def existing_keys(self, keys: Iterable[str]) -> set[str]:
        """The subset of ``keys`` already stored."""
        with self._store._read() as c:
            return set(_ids_by_key(c, list(keys)))

    # ----------------------------------------------------------------- read

    def list(self, channel: str | None = None, passed: bool | None = None,
             decision: str | None = None, campaign_id: int | None = None,
             source: str | None = None, limit: int | None = None, offset: int = 0,
             order_by: str = "id", *, where: TrialFilter | None = None
             ) -> builtins.list[dict]:
        """Trials as dicts, without signals (fast: indexed columns only).

        Keys: id, key, campaign_id, source, channel, std, period_s, seed, status,
        plant_hash, signal_kind, passed (bool), failed (list of criterion names),
        clipped_fraction, decision (approve/reject/None), reviewer, decided_at, created_at,
        screening_id (the screening of the current verdict, ``None``: the verdict stored
        with the trial), changed (bool: that screening changed the pass/fail verdict),
        software_version and software_commit (the lim that stored it; commit ``None``:
        unknown).

        ``decision`` filters by ``"approve"``, ``"reject"`` or ``"pending"``; ``where`` is
        a :class:`~lim.data.trial_filter.TrialFilter` (the keyword filters given override
        its fields); ``order_by`` is one of :data:`ORDER_COLUMNS`, prefixed by ``-`` for
        descending.
        """
        sql_where, params = where_sql(where, channel, passed, decision, campaign_id, source)
        column = order_by.removeprefix("-")
        if column not in ORDER_COLUMNS:
            raise BadInput(f"expected one of {', '.join(ORDER_COLUMNS)} (optionally prefixed "
                           f"by -), got {order_by!r}", param="order_by", value=order_by)
        direction = "DESC" if order_by.startswith("-") else "ASC"
        sql = f"SELECT {_LIST_COLUMNS} FROM trials{sql_where} ORDER BY {column} {direction}"
        if column != "id":
            sql += f", id {direction}"
        if limit is not None or offset:
            sql += " LIMIT ? OFFSET ?"
            params += [-1 if limit is None else int(limit), int(offset)]
        with self._store._read() as c:
            cur = c.execute(sql, params)
            names = [d[0] for d in cur.description]
            fetched = cur.fetchall()
        rows = []
        for values in fetched:  # one pass: 10,000 rows in a few tens of ms
            r = dict(zip(names, values))  # noqa: B905 - same length by construction
            r["passed"] = r["passed"] == 1
            fc = r.pop("failed_criteria")
            r["failed"] = fc.split(",") if fc else []
            r["changed"] = r["changed"] == 1
            rows.append(r)
        return rows

    def count(self, channel: str | None = None, passed: bool | None = None,
              decision: str | None = None, campaign_id: int | None = None,
              source: str | None = None, *, where: TrialFilter | None = None) -> int:
        """How many trials :meth:`list` would return without limit."""
        sql, params = where_sql(where, channel, passed, decision, campaign_id, source)
        with self._store._read() as c:
            return c.execute(f"SELECT count(*) FROM trials{sql}", params).fetchone()[0]

    def ids(self, where: TrialFilter | None = None) -> builtins.list[int]:
        """Ids of the trials ``where`` selects (all without it), ascending."""
        sql, params = where_sql(where)
        with self._store._read() as c:
            return [r[0] for r in c.execute(f"SELECT id FROM trials{sql} ORDER BY id", params)]

    def count_by_channel(self) -> dict[str, dict[str, int]]:
        """Per channel: ``trials``, ``passed``, ``approved``, ``rejected``, ``pending``."""
        sql = ("SELECT channel, count(*), sum(passed), sum(decision = 'approve'), "
               "sum(decision = 'reject'), sum(decision IS NULL) FROM trials GROUP BY channel "
               "ORDER BY channel")
        with self._store._read() as c:
            rows = c.execute(sql).fetchall()
        keys = ("trials", "passed", "approved", "rejected", "pending")
        return {r[0]: dict(zip(keys, (int(v or 0) for v in r[1:]), strict=True)) for r in rows}

    def get(self, trial_id: int) -> StoredTrial:
        """One trial with its decoded signals, screening and current decision."""
        path = self._store.path
        with self._store._read() as c:
            row = one(c, "SELECT * FROM trials WHERE id = ?", (trial_id,))
            if row is None:
                raise UnknownId(f"no such trial {trial_id!r} in {path}", param="trial_id",
                                value=trial_id)
            signals = one(c, "SELECT * FROM signals WHERE trial_id = ?", (trial_id,))
            if row.get("screening_id") is None:
                criteria = all_rows(c, "SELECT * FROM criteria WHERE trial_id = ? ORDER BY "
                                       "position", (trial_id,))
            else:  # re-screened: the current screening's criteria
                text = c.execute("SELECT criteria FROM screening_verdicts WHERE "
                                 "screening_id = ? AND trial_id = ?",
                                 (row["screening_id"], trial_id)).fetchone()
                criteria = from_json(text[0]) if text else []
        if signals is None:  # impossible by construction: rows are inserted together
            raise DamagedRecord(f"{path}: trial {trial_id} has no signals")
        try:
            return stored_trial(row, signals, criteria)
        except (zlib.error, ValueError, KeyError, TypeError) as exc:  # a flipped byte
            raise DamagedRecord(f"{path}: trial {trial_id}: its stored record cannot be "
                                f"decoded ({exc}); the rest of the database is intact"
                                ) from None

    def results(self, trial_ids: Iterable[int]) -> builtins.list[TrialResult]:
        """The decoded :class:`TrialResult` of each id, in order (e.g. for identification)."""
        return [self.get(i).result for i in trial_ids]

    def next_pending(self, after_id: int | None = None, channel: str | None = None,
                     passed: bool | None = None, *, where: TrialFilter | None = None
                     ) -> int | None:
        """The smallest id > ``after_id`` with no standing decision, or ``None``."""
        sql, params = where_sql(where, channel, passed, "pending")
        sql += " AND id > ?"
        params.append(-1 if after_id is None else int(after_id))
        with self._store._read() as c:
            row = c.execute(f"SELECT min(id) FROM trials{sql}", params).fetchone()
        return row[0]

    def channels(self) -> builtins.list[str]:
        """The channels stored trials belong to, sorted."""
        with self._store._read() as c:
            return [r[0] for r in c.execute("SELECT DISTINCT channel FROM trials ORDER BY "
                                            "channel")]

    def approved(self, channel: str, any_decision: bool = False) -> builtins.list[int]:
        """Ids of the trials of ``channel`` identification uses, ascending: those whose
        current decision is approve; in a four-eyes campaign those whose two reviewers
        agreed on approve or whose dispute was resolved as approve (``any_decision``: the
        current decision alone, whoever made it)."""
        check_name("channel", channel)
        rule = "decision = 'approve'" if any_decision else APPROVED_SQL
        with self._store._read() as c:
            rows = c.execute(f"SELECT id FROM trials WHERE channel = ? AND {rule} "
                             "ORDER BY id", (channel,)).fetchall()
        return [r[0] for r in rows]

    def plants(self, where: TrialFilter | None = None) -> builtins.list[dict]:
        """The plants of the trials ``where`` selects: ``hash``, ``name``, ``trials``."""
        sql, params = where_sql(where)
        with self._store._read() as c:
            rows = c.execute(f"SELECT plant_hash, plant_name, count(*) FROM trials{sql} "
                             "GROUP BY plant_hash, plant_name ORDER BY min(id)", params)
            return [{"hash": h, "name": n, "trials": k} for h, n, k in rows.fetchall()]


def where_sql(where: TrialFilter | None = None, channel=None, passed=None, decision=None,
              campaign_id=None, source=None) -> tuple[str, list]:
    """The SQL of ``where`` with the keyword filters of the older API set over it."""
    if decision is not None and decision not in DECISION_FILTERS:
        raise BadInput(f"expected one of {', '.join(DECISION_FILTERS)}, got {decision!r}",
                       param="decision", value=decision)
    if where is not None and not isinstance(where, TrialFilter):
        raise BadInput(f"expected a TrialFilter, got {type(where).__name__}", param="where")
    chosen = (where or TrialFilter()).merged(
        channel=channel, passed=None if passed is None else bool(passed),
        decision=decision, campaign_id=None if campaign_id is None else int(campaign_id),
        source=source)
    return chosen.to_sql()


def _ids_by_key(c: sqlite3.Connection, keys: list[str]) -> dict[str, int]:
    found: dict[str, int] = {}
    for i in range(0, len(keys), CHUNK):
        chunk = keys[i:i + CHUNK]
        q = f"SELECT key, id FROM trials WHERE key IN ({', '.join('?' * len(chunk))})"
        found.update(c.execute(q, chunk).fetchall())
    return found
