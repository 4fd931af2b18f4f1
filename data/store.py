"""The trial store: one SQLite file, one :class:`Store` object owning its connection.

Schema (version :data:`lim.data.migrations.SCHEMA_VERSION`, in ``PRAGMA user_version``):

``campaigns``
    id, name, settings (JSON: a sweep's grid and options), plant_name, plant_hash,
    software_version, created_at. (name, plant_hash, settings) is unique: rerunning a
    sweep reuses its campaign.
``trials``
    id, campaign_id (nullable), key (UNIQUE: ``TrialSpec.key(plant_hash)`` if simulated,
    a content hash if measured), source (simulated/measured), channel, std, period_s,
    seed, duration_s, dt_s, signal_kind, design (JSON of the TrialSpec), plant_name,
    plant_hash, software_version, status (ok/failed), reason, passed (0/1),
    failed_criteria (comma-separated names), screening_failure, clipped_fraction, pose0
    (JSON [x0 m, y0 m, psi0 deg]), meta (JSON), created_at, and the *derived* current
    decision: decision (approve/reject/NULL = pending), reviewer, decided_at; and the
    *derived* current screening: screening_id (NULL: the verdict stored with the trial),
    changed (1 when that screening flipped pass/fail); passed, failed_criteria and
    screening_failure are the current screening's.
``signals``
    trial_id, codec, n_samples, n_inputs, dt_s, t0_s, du, dy (blobs, see
    :mod:`lim.data.codec`), t (blob, only when the time axis is not uniform bit for bit).
``criteria``
    (trial_id, position), name, value (NULL for NaN), limit_text, passed, unit, description.
``decisions``
    id, trial_id, event (decide/undo/comment), verdict (approve/reject for decide),
    cancels (the decide event an undo cancels), reviewer, at (UTC ISO, ms), comment,
    group_id (the decision group, NULL for a single decision).
    Append-only: triggers abort any UPDATE or DELETE. The history is the truth; the
    ``trials.decision`` cache is rewritten from it in the same transaction.
``decision_groups``
    id, at, reviewer, verdict (approve/reject/undo), comment, description (the selection),
    count, against_screening, undoes (for an undo group). Append-only.
``screenings``, ``screening_verdicts``
    Re-screenings: a screening's criteria document and, per trial, its verdict and the one
    it replaced. Append-only; a screening is current once ``completed_at`` is set.
``models``
    id, kind (simo/mimo), channel, model_order, ts_s, payload (JSON matrices), options,
    provenance, fit (JSON), software_version, created_at.
``validations``
    id, model_id, label, fit (JSON), trial_ids (JSON), created_at.
``exports``
    id, model_id, path (absolute), format (json/mat/npz), who, via (the program that wrote
    the file: ``lim-core export``, ``lim-core batch``, ``lim-tui``), at, software_version.
    Append-only: the record of every model file written for use (the MPC screen's default
    model is the most recently exported MIMO one).

Connection: WAL, ``synchronous=FULL`` (a commit is fsynced: a decision survives a power
cut, measured 0.5-3.5 ms median here, see ``bench/store.py``), foreign keys on, a busy timeout
(default 10 s) after which :class:`~lim.data.errors.DatabaseLocked` is raised. Every
write is one ``BEGIN IMMEDIATE`` transaction. The connection is opened with
``check_same_thread=False`` and every method holds a lock, so one Store may be shared by
the TUI's worker threads; a process started by fork/spawn opens its own Store.
"""

from __future__ import annotations

import os
import random
import sqlite3
import threading
import time
import zlib
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from lim.core.base.errors import BadInput, LimError
from lim.core.base.names import check_name
from lim.core.base.output_file import check_output, replace_synced, temporary_beside
from lim.core.base.trial import TrialResult
from lim.core.base.verdict import Verdict
from lim.core.base.version import __version__
from lim.core.plant.info import PlantInfo
from lim.data.codec import DEFAULT_CODEC

if TYPE_CHECKING:
    import sqlite_utils
from lim.data.errors import (
    CorruptDatabase,
    DamagedRecord,
    DatabaseLocked,
    MissingDatabase,
    NewerSchema,
    NotADatabase,
    UnknownId,
)
from lim.data.migrations import SCHEMA_VERSION, migrate
from lim.data.records import (
    TRIAL_COLUMNS,
    AddResult,
    DecisionEvent,
    DecisionGroup,
    GroupPreview,
    GroupUndo,
    PreparedTrial,
    StoredTrial,
    criterion_rows,
    from_json,
    prepare_batch,
    prepare_trial,
    stored_trial,
    to_json,
    utc_now,
)
from lim.data.trial_filter import TrialFilter, merge_ranges

DEFAULT_DB = "lim.db"
VERDICTS = ("approve", "reject")
DECISION_FILTERS = ("approve", "reject", "pending")
MODEL_KINDS = ("simo", "mimo")
EXPORT_FORMATS = ("json", "mat", "npz")
ORDER_COLUMNS = ("id", "channel", "std", "period_s", "seed", "passed", "failed_criteria",
                 "decision", "reviewer", "created_at", "decided_at")

_LIST_COLUMNS = ("id, key, campaign_id, source, channel, std, period_s, seed, status, "
                 "plant_hash, signal_kind, passed, failed_criteria, clipped_fraction, decision, "
                 "reviewer, decided_at, created_at, screening_id, changed")
_EVENT_COLUMNS = "id, trial_id, event, verdict, cancels, reviewer, at, comment, group_id"
_GROUP_COLUMNS = ("g.id, g.at, g.reviewer, g.verdict, g.comment, g.description, g.count, "
                  "g.against_screening, g.undoes, (SELECT min(u.id) FROM decision_groups u "
                  "WHERE u.undoes = g.id) AS undone_by")
_CHUNK = 500


def default_db_path(path: str | os.PathLike | None = None) -> str:
    """The database to use: ``path`` (``--db``), else ``$LIM_DB``, else ``./lim.db``."""
    return os.fspath(path) if path else (os.environ.get("LIM_DB") or DEFAULT_DB)


class Store:
    """The repository of trials, decisions and models in one SQLite file.

    Open with :meth:`open` (or ``with Store.open(path) as store:``); the constructor is
    internal.
    """
    def __init__(self, conn: sqlite3.Connection, path: str, busy_timeout_s: float):
        self._conn = conn
        self._sqlite_utils_db = None
        self._lock = threading.RLock()
        self._jitter = random.Random()
        self.path = path
        self.busy_timeout_s = busy_timeout_s

    # ----------------------------------------------------------------- lifecycle

    @classmethod
    def open(cls, path: str | os.PathLike | None = None, *, create: bool = True,
             busy_timeout_s: float = 10.0, synchronous: str = "FULL") -> Store:
        """Open (and if needed create or migrate) the store at ``path``.

        Parameters
        ----------
        path : str or path-like, optional
            Database file; ``None`` resolves through :func:`default_db_path`.
        create : bool
            Create the file when missing; else raise :class:`MissingDatabase`.
        busy_timeout_s : float
            How long to wait for another process's write lock [s].
        synchronous : str
            ``"FULL"`` (every commit fsynced) or ``"NORMAL"`` (survives a process kill,
            may lose the last commits on power loss).

        Raises
        ------
        NewerSchema
            The file's schema is newer than this code; the file is not modified.
        NotADatabase
            Not an SQLite file, corrupt, or an SQLite file that is not lim's.
        DatabaseLocked
            Another process held the lock longer than ``busy_timeout_s``.
        """
        path = default_db_path(path)
        if synchronous not in ("FULL", "NORMAL"):
            raise BadInput(f"synchronous: expected FULL or NORMAL, got {synchronous!r}")
        p = Path(path)
        if p.is_dir():
            raise NotADatabase(f"{path}: is a directory, not an SQLite database")
        if not p.exists():
            if not create:
                raise MissingDatabase(f"{path}: no such database")
            if not p.parent.exists():
                raise BadInput(f"{path}: directory {str(p.parent)!r} does not exist")
        # Every check goes through this one connection: never open() the file itself, since
        # closing any descriptor of it drops this process's SQLite locks (POSIX), and never
        # judge the file's size before SQLite has replayed its WAL.
        with _translated(path, busy_timeout_s):
            conn = sqlite3.connect(path, timeout=busy_timeout_s, isolation_level=None,
                                   check_same_thread=False)
        store = cls(conn, path, busy_timeout_s)
        try:
            with _translated(path, busy_timeout_s):
                conn.execute(f"PRAGMA busy_timeout = {int(busy_timeout_s * 1000)}")
                _check_schema(conn, path)  # before anything is written to the file
                mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if mode.lower() != "wal":
                    raise NotADatabase(f"{path}: cannot switch to WAL (journal_mode {mode})")
                conn.execute(f"PRAGMA synchronous = {synchronous}")
                conn.execute("PRAGMA foreign_keys = ON")
                # 32 MB page cache: a 10,000-trial listing is served from memory
                conn.execute("PRAGMA cache_size = -32768")
            store._migrate()
        except BaseException:
            conn.close()
            raise
        return store

    def close(self) -> None:
        with self._lock:
            self._conn.close()

    def backup(self, path: str | os.PathLike, overwrite: bool = False) -> Path:
        """A consistent copy of the whole database at ``path`` (SQLite's online backup).

        Other processes keep writing meanwhile: the copy is the database as of one instant.
        It is written beside ``path`` and renamed into place, so a failure never leaves a
        half copy; an existing file is replaced only with ``overwrite``.

        Raises
        ------
        BadInput
            ``path`` exists (without ``overwrite``), is this database or its ``-wal``/``-shm``,
            a database in use, or its folder is missing
            (:func:`lim.core.base.output_file.check_output`).
        """
        target = check_output(path, overwrite=overwrite, protected=[self.path],
                              database=True, label="-o")
        tmp = temporary_beside(target)
        dest = sqlite3.connect(tmp)
        try:
            # one step, one read transaction: a consistent snapshot that never restarts
            # because another process wrote meanwhile
            with self._lock, _translated(self.path, self.busy_timeout_s):
                self._conn.backup(dest)
            dest.execute("PRAGMA journal_mode = DELETE")  # one self-contained file
            dest.close()
            replace_synced(tmp, target)
        except BaseException:
            dest.close()
            tmp.unlink(missing_ok=True)
            raise
        return target

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def db(self) -> sqlite_utils.Database:
        """The sqlite-utils view of the connection (for reads; writes go through methods)."""
        return self._db

    @property
    def _db(self) -> sqlite_utils.Database:
        # made on first use: sqlite-utils imports pandas when it is installed (0.3 s of
        # lim-tui's cold start), and an up-to-date database never needs it to open
        if self._sqlite_utils_db is None:
            import sqlite_utils

            self._sqlite_utils_db = sqlite_utils.Database(self._conn)
        return self._sqlite_utils_db

    @property
    def schema_version(self) -> int:
        with self._read() as c:
            return c.execute("PRAGMA user_version").fetchone()[0]

    def _migrate(self) -> None:
        if self.schema_version == SCHEMA_VERSION:
            return
        with self._write():
            version = self._conn.execute("PRAGMA user_version").fetchone()[0]
            if version > SCHEMA_VERSION:  # migrated by a newer lim since we checked
                raise NewerSchema(_newer_message(self.path, version))
            migrate(self._db, version)

    # ----------------------------------------------------------------- transactions

    @contextmanager
    def _read(self) -> Iterator[sqlite3.Connection]:
        with self._lock, _translated(self.path, self.busy_timeout_s):
            yield self._conn

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One ``BEGIN IMMEDIATE`` transaction: committed on success, else rolled back."""
        with self._lock, _translated(self.path, self.busy_timeout_s):
            self._begin_immediate()
            try:
                yield self._conn
                self._conn.execute("COMMIT")
            except BaseException:  # a failed COMMIT too: never leave the transaction open
                if self._conn.in_transaction:
                    self._conn.execute("ROLLBACK")
                raise

    def _begin_immediate(self) -> None:
        """Take the write lock, polling with jittered waits of about a millisecond.

        SQLite's own busy handler backs off to 100-ms sleeps, so a process that waits is
        overtaken again and again by one that writes in a loop (an analyst stalled seconds
        behind a script). Polling every 0.2-1 ms, at random phases, serves every writer within
        a few of the others' transactions; the deadline is still ``busy_timeout_s``.
        """
        conn = self._conn
        deadline = time.monotonic() + self.busy_timeout_s
        wait_s = 0.0002
        conn.execute("PRAGMA busy_timeout = 0")
        try:
            while True:
                try:
                    conn.execute("BEGIN IMMEDIATE")
                    return
                except sqlite3.OperationalError as exc:
                    text = str(exc)
                    if ("locked" not in text and "busy" not in text) or \
                            time.monotonic() >= deadline:
                        raise
                time.sleep(self._jitter.uniform(0.5, 1.5) * wait_s)
                wait_s = min(1.5 * wait_s, 0.001)
        finally:
            conn.execute(f"PRAGMA busy_timeout = {int(self.busy_timeout_s * 1000)}")

    # ----------------------------------------------------------------- campaigns

    def create_campaign(self, name: str, settings: dict, plant_name: str | None,
                        plant_hash: str | None) -> int:
        """A sweep's campaign id; the same (name, settings, plant hash) returns the same id."""
        if not name:
            raise BadInput("campaign name: must not be empty")
        text = to_json(settings)
        with self._write() as c:
            row = c.execute("SELECT id FROM campaigns WHERE name = ? AND settings = ? AND "
                            "plant_hash IS ?", (name, text, plant_hash)).fetchone()
            if row:
                return row[0]
            return c.execute(
                "INSERT INTO campaigns (name, settings, plant_name, plant_hash, "
                "software_version, created_at) VALUES (?, ?, ?, ?, ?, ?)",
                (name, text, plant_name, plant_hash, __version__, utc_now())).lastrowid

    def get_campaign(self, campaign_id: int) -> dict:
        with self._read() as c:
            row = _one(c, "SELECT * FROM campaigns WHERE id = ?", (campaign_id,))
        if row is None:
            raise UnknownId(f"campaign {campaign_id!r}: no such campaign in {self.path}")
        row["settings"] = from_json(row["settings"])
        return row

    def list_campaigns(self) -> list[dict]:
        with self._read() as c:
            rows = _all(c, "SELECT * FROM campaigns ORDER BY id")
        for r in rows:
            r["settings"] = from_json(r["settings"])
        return rows

    # ----------------------------------------------------------------- trials: write

    def add_trials(self, results: Sequence[TrialResult], verdicts: Sequence[Verdict | None],
                   plant_name: str | None, plant_hash: str | None,
                   campaign_id: int | None = None, codec: str = DEFAULT_CODEC) -> AddResult:
        """Encode and store a batch in ONE transaction, skipping keys already stored.

        ``verdicts[i]`` screens ``results[i]`` (``None``: not screened). See
        :meth:`add_prepared` for the insert and the returned :class:`AddResult`.
        """
        if len(results) != len(verdicts):
            raise BadInput(f"add_trials: {len(results)} results but {len(verdicts)} verdicts")
        prepared = [prepare_trial(r, v, plant_name, plant_hash, codec)
                    for r, v in zip(results, verdicts, strict=True)]
        return self.add_prepared(prepared, campaign_id)

    def add_prepared(self, prepared: Sequence[PreparedTrial],
                     campaign_id: int | None = None) -> AddResult:
        """Insert trials prepared by :func:`lim.data.prepare_trial` (e.g. in workers).

        One transaction: every new trial gets its row, signals and criteria, or none of
        them does. A key already stored (or repeated in the batch) is skipped and its
        existing id returned, so a rerun sweep never duplicates a trial.
        """
        cols = ", ".join(("campaign_id", *TRIAL_COLUMNS, "created_at"))
        marks = ", ".join("?" * (len(TRIAL_COLUMNS) + 2))
        insert_trial = f"INSERT INTO trials ({cols}) VALUES ({marks})"
        ids: list[int] = []
        inserted: list[bool] = []
        now = utc_now()
        with self._write() as c:
            if campaign_id is not None and not c.execute(
                    "SELECT 1 FROM campaigns WHERE id = ?", (campaign_id,)).fetchone():
                raise UnknownId(f"campaign {campaign_id!r}: no such campaign in {self.path}")
            known = self._ids_by_key(c, [p.key for p in prepared])
            signal_rows, criteria_rows = [], []
            for p in prepared:
                if p.key in known:
                    ids.append(known[p.key])
                    inserted.append(False)
                    continue
                tid = c.execute(insert_trial, (campaign_id, *p.values, now)).lastrowid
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
    def register_plant(self, info: PlantInfo, ref: str | None = None) -> None:
        """Keep a plant's declaration beside its trials (once per parameter hash).

        ``ref`` is how to load the plant again (``"default"`` or ``"module:factory"``),
        when known; a later registration with a reference fills in a missing one.
        """
        text = to_json(info.to_dict())
        with self._write() as c:
            c.execute("INSERT INTO plants (hash, name, ref, info, created_at) VALUES "
                      "(?, ?, ?, ?, ?) ON CONFLICT(hash) DO UPDATE SET "
                      "ref = coalesce(plants.ref, excluded.ref)",
                      (info.parameter_hash, info.name, ref, text, utc_now()))

    def plant_info(self, plant_hash: str | None) -> PlantInfo | None:
        """The declaration stored for ``plant_hash``, or ``None``."""
        with self._read() as c:
            row = c.execute("SELECT info FROM plants WHERE hash = ?", (plant_hash,)).fetchone()
        if row is None:
            return None
        try:
            return PlantInfo.from_dict(from_json(row[0]))
        except (ValueError, TypeError, KeyError, BadInput) as exc:
            raise DamagedRecord(f"{self.path}: plant {plant_hash}: its stored declaration "
                                f"cannot be read ({exc})") from None

    def list_plants(self) -> list[dict]:
        """Every stored plant: ``hash``, ``name``, ``ref``, ``trials`` (count)."""
        with self._read() as c:
            rows = c.execute("SELECT p.hash, p.name, p.ref, (SELECT count(*) FROM trials t "
                             "WHERE t.plant_hash = p.hash) FROM plants p ORDER BY p.created_at"
                             ).fetchall()
        return [{"hash": h, "name": n, "ref": r, "trials": k} for h, n, r, k in rows]

    def existing_keys(self, keys: Iterable[str]) -> set[str]:
        """The subset of ``keys`` already stored."""
        with self._read() as c:
            return set(self._ids_by_key(c, list(keys)))

    @staticmethod
    def _ids_by_key(c: sqlite3.Connection, keys: list[str]) -> dict[str, int]:
        found: dict[str, int] = {}
        for i in range(0, len(keys), 500):
            chunk = keys[i:i + 500]
            q = f"SELECT key, id FROM trials WHERE key IN ({', '.join('?' * len(chunk))})"
            found.update(c.execute(q, chunk).fetchall())
        return found

    # ----------------------------------------------------------------- trials: read

    def list_trials(self, channel: str | None = None, passed: bool | None = None,
                    decision: str | None = None, campaign_id: int | None = None,
                    source: str | None = None, limit: int | None = None, offset: int = 0,
                    order_by: str = "id", *, where: TrialFilter | None = None) -> list[dict]:
        """Trials as dicts, without signals (fast: indexed columns only).

        Keys: id, key, campaign_id, source, channel, std, period_s, seed, status,
        plant_hash, signal_kind, passed (bool), failed (list of criterion names),
        clipped_fraction, decision (approve/reject/None), reviewer, decided_at, created_at,
        screening_id (the screening of the current verdict, ``None``: the verdict stored
        with the trial), changed (bool: that screening changed the pass/fail verdict).

        ``decision`` filters by ``"approve"``, ``"reject"`` or ``"pending"``; ``where`` is
        a :class:`~lim.data.trial_filter.TrialFilter` (the keyword filters given override
        its fields); ``order_by`` is one of :data:`ORDER_COLUMNS`, prefixed by ``-`` for
        descending.
        """
        where, params = self._where(where, channel, passed, decision, campaign_id, source)
        column = order_by.removeprefix("-")
        if column not in ORDER_COLUMNS:
            raise BadInput(f"order_by: expected one of {', '.join(ORDER_COLUMNS)} "
                           f"(optionally prefixed by -), got {order_by!r}")
        direction = "DESC" if order_by.startswith("-") else "ASC"
        sql = f"SELECT {_LIST_COLUMNS} FROM trials{where} ORDER BY {column} {direction}"
        if column != "id":
            sql += f", id {direction}"
        if limit is not None or offset:
            sql += " LIMIT ? OFFSET ?"
            params += [-1 if limit is None else int(limit), int(offset)]
        with self._read() as c:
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

    def count_trials(self, channel: str | None = None, passed: bool | None = None,
                     decision: str | None = None, campaign_id: int | None = None,
                     source: str | None = None, *, where: TrialFilter | None = None) -> int:
        """How many trials :meth:`list_trials` would return without limit."""
        where, params = self._where(where, channel, passed, decision, campaign_id, source)
        with self._read() as c:
            return c.execute(f"SELECT count(*) FROM trials{where}", params).fetchone()[0]

    def trial_ids(self, where: TrialFilter | None = None) -> list[int]:
        """Ids of the trials ``where`` selects (all without it), ascending."""
        sql, params = self._where(where)
        with self._read() as c:
            return [r[0] for r in c.execute(f"SELECT id FROM trials{sql} ORDER BY id", params)]

    def count_by_channel(self) -> dict[str, dict[str, int]]:
        """Per channel: ``trials``, ``passed``, ``approved``, ``rejected``, ``pending``."""
        sql = ("SELECT channel, count(*), sum(passed), sum(decision = 'approve'), "
               "sum(decision = 'reject'), sum(decision IS NULL) FROM trials GROUP BY channel "
               "ORDER BY channel")
        with self._read() as c:
            rows = c.execute(sql).fetchall()
        keys = ("trials", "passed", "approved", "rejected", "pending")
        return {r[0]: dict(zip(keys, (int(v or 0) for v in r[1:]), strict=True)) for r in rows}

    def get_trial(self, trial_id: int) -> StoredTrial:
        """One trial with its decoded signals, screening and current decision."""
        with self._read() as c:
            row = _one(c, "SELECT * FROM trials WHERE id = ?", (trial_id,))
            if row is None:
                raise UnknownId(f"trial {trial_id!r}: no such trial in {self.path}")
            signals = _one(c, "SELECT * FROM signals WHERE trial_id = ?", (trial_id,))
            if row.get("screening_id") is None:
                criteria = _all(c, "SELECT * FROM criteria WHERE trial_id = ? ORDER BY "
                                   "position", (trial_id,))
            else:  # re-screened: the current screening's criteria
                text = c.execute("SELECT criteria FROM screening_verdicts WHERE "
                                 "screening_id = ? AND trial_id = ?",
                                 (row["screening_id"], trial_id)).fetchone()
                criteria = from_json(text[0]) if text else []
        if signals is None:  # impossible by construction: rows are inserted together
            raise DamagedRecord(f"{self.path}: trial {trial_id} has no signals; lim-core "
                                f"check lists every damaged record")
        try:
            return stored_trial(row, signals, criteria)
        except (zlib.error, ValueError, KeyError, TypeError) as exc:  # a flipped byte
            raise DamagedRecord(f"{self.path}: trial {trial_id}: its stored record cannot be "
                                f"decoded ({exc}); the rest of the database is intact, lim-core "
                                f"check --full lists every damaged record") from None

    def get_results(self, trial_ids: Iterable[int]) -> list[TrialResult]:
        """The decoded :class:`TrialResult` of each id, in order (e.g. for identification)."""
        return [self.get_trial(i).result for i in trial_ids]

    def next_pending(self, after_id: int | None = None, channel: str | None = None,
                     passed: bool | None = None, *, where: TrialFilter | None = None
                     ) -> int | None:
        """The smallest id > ``after_id`` with no standing decision, or ``None``."""
        where, params = self._where(where, channel, passed, "pending")
        where += " AND id > ?"
        params.append(-1 if after_id is None else int(after_id))
        with self._read() as c:
            row = c.execute(f"SELECT min(id) FROM trials{where}", params).fetchone()
        return row[0]

    def channels(self) -> list[str]:
        """The channels stored trials belong to, sorted."""
        with self._read() as c:
            return [r[0] for r in c.execute("SELECT DISTINCT channel FROM trials ORDER BY "
                                            "channel")]

    def approved_trials(self, channel: str) -> list[int]:
        """Ids of the trials of ``channel`` whose current decision is approve, ascending."""
        _check_channel(channel)
        with self._read() as c:
            rows = c.execute("SELECT id FROM trials WHERE channel = ? AND decision = 'approve' "
                             "ORDER BY id", (channel,)).fetchall()
        return [r[0] for r in rows]

    @staticmethod
    def _where(where: TrialFilter | None = None, channel=None, passed=None, decision=None,
               campaign_id=None, source=None) -> tuple[str, list]:
        """The SQL of ``where`` with the keyword filters of the older API set over it."""
        if decision is not None and decision not in DECISION_FILTERS:
            raise BadInput(f"decision: expected one of {', '.join(DECISION_FILTERS)}, "
                           f"got {decision!r}")
        if where is not None and not isinstance(where, TrialFilter):
            raise BadInput(f"where: expected a TrialFilter, got {type(where).__name__}")
        chosen = (where or TrialFilter()).merged(
            channel=channel, passed=None if passed is None else bool(passed),
            decision=decision, campaign_id=None if campaign_id is None else int(campaign_id),
            source=source)
        return chosen.to_sql()

    # ----------------------------------------------------------------- decisions

    def decide(self, trial_id: int, verdict: str, reviewer: str,
               comment: str | None = None) -> DecisionEvent:
        """Record ``approve`` or ``reject``; durable when this returns."""
        if verdict not in VERDICTS:
            raise BadInput(f"decision: expected approve or reject, got {verdict!r}")
        return self._append(trial_id, "decide", verdict, reviewer, comment)

    def undo(self, trial_id: int, reviewer: str, comment: str | None = None,
             event_id: int | None = None, own: bool = False) -> DecisionEvent:
        """Cancel the standing decision (a new event; nothing is deleted).

        With ``event_id`` (the decide event a reviewer wants to take back), refuse with
        :class:`BadInput` unless that event is still the standing one, so an undo never
        cancels a later decision made by someone else. With ``own``, refuse unless the
        standing decision is ``reviewer``'s. The returned event's ``cancels`` is the id of
        the decision taken back (:meth:`decision_event` reads it).
        """
        return self._append(trial_id, "undo", None, reviewer, comment, expect=event_id,
                            own=own)

    def decision_event(self, event_id: int) -> DecisionEvent:
        """One event of the decision history by id."""
        with self._read() as c:
            row = c.execute(f"SELECT {_EVENT_COLUMNS} FROM decisions WHERE id = ?",
                            (event_id,)).fetchone()
        if row is None:
            raise UnknownId(f"decision event {event_id!r}: no such event in {self.path}")
        return DecisionEvent(*row)

    def approve_pending(self, trial_ids: Iterable[int], reviewer: str,
                        comment: str | None = None) -> list[int]:
        """Approve, in ONE transaction, those of ``trial_ids`` that have no standing decision.

        Returns the ids approved. A trial an analyst decides meanwhile is left alone: the
        check and the approvals happen under the same write lock.
        """
        if not isinstance(reviewer, str) or not reviewer.strip():
            raise BadInput(f"reviewer: must be a non-empty name, got {reviewer!r}")
        ids = [int(i) for i in trial_ids]
        done: list[int] = []
        with self._write() as c:
            at = utc_now()
            for start in range(0, len(ids), 500):
                chunk = ids[start:start + 500]
                marks = ", ".join("?" * len(chunk))
                pending = [r[0] for r in c.execute(
                    f"SELECT id FROM trials WHERE id IN ({marks}) AND decision IS NULL "
                    "ORDER BY id", chunk)]
                c.executemany("INSERT INTO decisions (trial_id, event, verdict, cancels, "
                              "reviewer, at, comment) VALUES (?, 'decide', 'approve', NULL, "
                              "?, ?, ?)", [(t, reviewer, at, comment) for t in pending])
                c.executemany("UPDATE trials SET decision = 'approve', reviewer = ?, "
                              "decided_at = ? WHERE id = ?", [(reviewer, at, t) for t in pending])
                done.extend(pending)
        return done

    # ----------------------------------------------------------------- decisions at scale

    def group_preview(self, selection: Iterable[int] | TrialFilter, verdict: str
                      ) -> GroupPreview:
        """What :meth:`decide_group` would record, without storing anything.

        Raises
        ------
        BadInput
            ``verdict`` is not approve/reject, or the selection is empty.
        UnknownId
            An id of ``selection`` is not stored.
        """
        _check_verdict(verdict)
        with self._read() as c:
            ids = self._selection(c, selection)
            return GroupPreview(len(ids), self._against(c, ids, verdict), ids)

    def decide_group(self, selection: Iterable[int] | TrialFilter, verdict: str,
                     reviewer: str, comment: str | None = None,
                     description: str | None = None) -> DecisionGroup:
        """Record ``verdict`` on every selected trial in ONE transaction, as one group.

        Each trial gets its own decide event (its history reads as if decided one by one);
        the events share the new group's id, so :meth:`undo_group` takes them back
        together. A :class:`~lim.data.trial_filter.TrialFilter` is resolved inside the
        transaction: the count recorded is the count decided.

        Parameters
        ----------
        selection : iterable of int, or TrialFilter
        verdict : {"approve", "reject"}
        reviewer : str
        comment : str, optional
            Stored on every event of the group.
        description : str, optional
            What the selection was; default the filter's CLI form or the id ranges.

        Returns
        -------
        DecisionGroup
            With ``count`` and ``against_screening`` (approvals of failed trials and
            rejections of passed ones, as they stood).

        Raises
        ------
        BadInput
            Bad verdict or reviewer, or an empty selection (nothing stored).
        UnknownId
            An id that is not stored (nothing stored).
        """
        _check_verdict(verdict)
        _check_reviewer(reviewer)
        if description is None:
            description = (selection.describe() if isinstance(selection, TrialFilter)
                           else None)
        with self._write() as c:
            ids = self._selection(c, selection)
            if description is None:
                description = "ids " + _ranges_text(ids)
            against = self._against(c, ids, verdict)
            at = utc_now()
            gid = c.execute("INSERT INTO decision_groups (at, reviewer, verdict, comment, "
                            "description, count, against_screening, undoes) VALUES "
                            "(?, ?, ?, ?, ?, ?, ?, NULL)",
                            (at, reviewer, verdict, comment, description, len(ids), against)
                            ).lastrowid
            c.executemany("INSERT INTO decisions (trial_id, event, verdict, cancels, reviewer, "
                          "at, comment, group_id) VALUES (?, 'decide', ?, NULL, ?, ?, ?, ?)",
                          [(t, verdict, reviewer, at, comment, gid) for t in ids])
            c.executemany("UPDATE trials SET decision = ?, reviewer = ?, decided_at = ? "
                          "WHERE id = ?", [(verdict, reviewer, at, t) for t in ids])
            return DecisionGroup(gid, at, reviewer, verdict, comment, description, len(ids),
                                 against)

    def undo_group(self, group_id: int, reviewer: str, comment: str | None = None
                   ) -> GroupUndo:
        """Take back, in ONE transaction, the events of a group still standing.

        Each event of group ``group_id`` that is still its trial's standing decision gets
        an undo event (as :meth:`undo` with ``event_id`` would); an event a later decision
        superseded is left alone and counted in ``skipped``. The undo events form a new
        group (verdict ``"undo"``, ``undoes`` = ``group_id``).

        Raises
        ------
        UnknownId
            No such group.
        BadInput
            The group is another reviewer's, is itself an undo, was already undone, or has
            no event left to take back (nothing stored).
        """
        _check_reviewer(reviewer)
        with self._write() as c:
            g = self._group(c, group_id)
            if g.verdict == "undo":
                raise BadInput(f"group {g.id}: is itself the undo of group {g.undoes}; "
                               "decide again instead")
            if g.undone_by is not None:
                raise BadInput(f"group {g.id}: already undone by group {g.undone_by}")
            if g.reviewer != reviewer:
                raise BadInput(f"group {g.id}: is {g.reviewer}'s ({g.verdict} of {g.count} "
                               f"trials at {g.at}), not {reviewer}'s; only its reviewer can "
                               "undo it")
            events = c.execute("SELECT id, trial_id FROM decisions WHERE group_id = ? AND "
                               "event = 'decide' ORDER BY id", (g.id,)).fetchall()
            histories = self._histories(c, [t for _, t in events])
            undo, skipped = [], []
            for eid, tid in events:
                standing = standing_decision(histories[tid])
                (undo if standing is not None and standing.id == eid else skipped).append(
                    (eid, tid))
            if not undo:
                raise BadInput(f"group {g.id}: nothing to take back, all {len(events)} of its "
                               "decisions were superseded by later ones")
            at = utc_now()
            description = f"undo of group {g.id}"
            gid = c.execute("INSERT INTO decision_groups (at, reviewer, verdict, comment, "
                            "description, count, against_screening, undoes) VALUES "
                            "(?, ?, 'undo', ?, ?, ?, 0, ?)",
                            (at, reviewer, comment, description, len(undo), g.id)).lastrowid
            updates = []
            for eid, tid in undo:
                new_id = c.execute("INSERT INTO decisions (trial_id, event, verdict, cancels, "
                                   "reviewer, at, comment, group_id) VALUES "
                                   "(?, 'undo', NULL, ?, ?, ?, ?, ?)",
                                   (tid, eid, reviewer, at, comment, gid)).lastrowid
                new = DecisionEvent(new_id, tid, "undo", None, eid, reviewer, at, comment, gid)
                current = standing_decision([*histories[tid], new])
                updates.append((current and current.verdict, current and current.reviewer,
                                current and current.at, tid))
            c.executemany("UPDATE trials SET decision = ?, reviewer = ?, decided_at = ? "
                          "WHERE id = ?", updates)
            group = DecisionGroup(gid, at, reviewer, "undo", comment, description, len(undo),
                                  0, g.id)
        return GroupUndo(group, len(undo), len(skipped), sorted(t for _, t in skipped))

    def decision_groups(self, reviewer: str | None = None) -> list[DecisionGroup]:
        """Every decision group (of ``reviewer`` when given), oldest first."""
        sql, params = f"SELECT {_GROUP_COLUMNS} FROM decision_groups g", []
        if reviewer is not None:
            sql, params = sql + " WHERE g.reviewer = ?", [reviewer]
        with self._read() as c:
            return [DecisionGroup(*r) for r in c.execute(sql + " ORDER BY g.id", params)]

    def decision_group(self, group_id: int) -> DecisionGroup:
        """One group by id (:class:`UnknownId` when there is none)."""
        with self._read() as c:
            return self._group(c, group_id)

    def last_group(self, reviewer: str) -> DecisionGroup | None:
        """``reviewer``'s newest approve/reject group not undone yet (what the TUI's U takes
        back), or ``None``."""
        with self._read() as c:
            row = c.execute(f"SELECT {_GROUP_COLUMNS} FROM decision_groups g WHERE "
                            "g.reviewer = ? AND g.verdict != 'undo' AND NOT EXISTS (SELECT 1 "
                            "FROM decision_groups u WHERE u.undoes = g.id) ORDER BY g.id DESC "
                            "LIMIT 1", (reviewer,)).fetchone()
        return None if row is None else DecisionGroup(*row)

    def standing_comments(self, trial_ids: Iterable[int]) -> dict[int, str | None]:
        """Per trial, the comment that stands: the latest of its standing decision's comment
        and its comment-only events (``None``: no comment)."""
        with self._read() as c:
            histories = self._histories(c, [int(t) for t in trial_ids])
        out: dict[int, str | None] = {}
        for tid, history in histories.items():
            standing = standing_decision(history)
            text = None
            for e in history:
                if e.comment and (e.event == "comment" or (standing and e.id == standing.id)):
                    text = e.comment
            out[tid] = text
        return out

    def _group(self, c: sqlite3.Connection, group_id) -> DecisionGroup:
        row = c.execute(f"SELECT {_GROUP_COLUMNS} FROM decision_groups g WHERE g.id = ?",
                        (group_id,)).fetchone()
        if row is None:
            raise UnknownId(f"group {group_id!r}: no such decision group in {self.path}")
        return DecisionGroup(*row)

    def _selection(self, c: sqlite3.Connection, selection) -> list[int]:
        """The stored trial ids of ``selection`` (ids or a filter), ascending, non-empty."""
        if isinstance(selection, TrialFilter):
            where, params = selection.to_sql()
            ids = [r[0] for r in c.execute(f"SELECT id FROM trials{where} ORDER BY id",
                                           params)]
            if not ids:
                raise BadInput(f"selection: no trial matches {selection.describe()!r}")
            return ids
        if isinstance(selection, str | bytes):
            raise BadInput("selection: expected trial ids or a TrialFilter")
        try:
            ids = sorted({int(i) for i in selection})
        except (TypeError, ValueError):
            raise BadInput("selection: expected trial ids or a TrialFilter") from None
        if not ids:
            raise BadInput("selection: no trials given")
        found: set[int] = set()
        for start in range(0, len(ids), _CHUNK):
            chunk = ids[start:start + _CHUNK]
            found.update(r[0] for r in c.execute(
                f"SELECT id FROM trials WHERE id IN ({', '.join('?' * len(chunk))})", chunk))
        missing = [i for i in ids if i not in found]
        if missing:
            what = "trial" if len(missing) == 1 else "trials"
            raise UnknownId(f"{what} {_ranges_text(missing)}: no such trial in {self.path} "
                            "(nothing decided)")
        return ids

    @staticmethod
    def _against(c: sqlite3.Connection, ids: list[int], verdict: str) -> int:
        """How many of ``ids`` ``verdict`` contradicts (approve failed / reject passed)."""
        contradicted = 0 if verdict == "approve" else 1
        n = 0
        for start in range(0, len(ids), _CHUNK):
            chunk = ids[start:start + _CHUNK]
            n += c.execute(f"SELECT count(*) FROM trials WHERE id IN "
                           f"({', '.join('?' * len(chunk))}) AND passed = ?",
                           [*chunk, contradicted]).fetchone()[0]
        return n

    def comment(self, trial_id: int, reviewer: str, text: str) -> DecisionEvent:
        """A comment-only event: the current decision is unchanged."""
        if not text or not text.strip():
            raise BadInput("comment: must not be empty")
        return self._append(trial_id, "comment", None, reviewer, text)

    def decision_history(self, trial_id: int) -> list[DecisionEvent]:
        """Every event of the trial, oldest first."""
        with self._read() as c:
            self._require_trial(c, trial_id)
            return self._history(c, trial_id)

    def current_decision(self, trial_id: int) -> DecisionEvent | None:
        """The standing decide event, derived from the history (``None``: pending)."""
        return standing_decision(self.decision_history(trial_id))

    def _append(self, trial_id, event, verdict, reviewer, comment, expect=None, own=False
                ) -> DecisionEvent:
        if not isinstance(reviewer, str) or not reviewer.strip():
            raise BadInput(f"reviewer: must be a non-empty name, got {reviewer!r}")
        with self._write() as c:
            self._require_trial(c, trial_id)
            history = self._history(c, trial_id)
            standing = standing_decision(history)
            cancels = None
            if event == "undo":
                if standing is None:
                    raise BadInput(f"trial {trial_id}: no standing decision to undo")
                if expect is not None and standing.id != expect:
                    raise BadInput(f"trial {trial_id}: the decision to undo is no longer the "
                                   f"standing one ({standing.verdict} by {standing.reviewer} "
                                   f"at {standing.at} came after it)")
                if expect is None and own and standing.reviewer != reviewer:
                    raise BadInput(f"trial {trial_id}: the standing decision is "
                                   f"{standing.verdict} by {standing.reviewer} at "
                                   f"{standing.at} (event {standing.id}), not yours; to take "
                                   f"it back name it: --event {standing.id}")
                cancels = standing.id
            at = utc_now()
            eid = c.execute("INSERT INTO decisions (trial_id, event, verdict, cancels, "
                            "reviewer, at, comment) VALUES (?, ?, ?, ?, ?, ?, ?)",
                            (trial_id, event, verdict, cancels, reviewer, at, comment)
                            ).lastrowid
            new = DecisionEvent(eid, trial_id, event, verdict, cancels, reviewer, at, comment)
            if event != "comment":
                current = standing_decision([*history, new])
                c.execute("UPDATE trials SET decision = ?, reviewer = ?, decided_at = ? "
                          "WHERE id = ?", (current and current.verdict,
                                           current and current.reviewer,
                                           current and current.at, trial_id))
        return new

    @staticmethod
    def _history(c: sqlite3.Connection, trial_id: int) -> list[DecisionEvent]:
        rows = c.execute(f"SELECT {_EVENT_COLUMNS} FROM decisions WHERE trial_id = ? "
                         "ORDER BY id", (trial_id,))
        return [DecisionEvent(*r) for r in rows.fetchall()]

    @staticmethod
    def _histories(c: sqlite3.Connection, trial_ids: Sequence[int]
                   ) -> dict[int, list[DecisionEvent]]:
        """The history of each of ``trial_ids`` (a trial without events: an empty list)."""
        out: dict[int, list[DecisionEvent]] = {int(t): [] for t in trial_ids}
        ids = list(out)
        for start in range(0, len(ids), _CHUNK):
            chunk = ids[start:start + _CHUNK]
            marks = ", ".join("?" * len(chunk))
            for r in c.execute(f"SELECT {_EVENT_COLUMNS} FROM decisions WHERE trial_id IN "
                               f"({marks}) ORDER BY id", chunk):
                out[r[1]].append(DecisionEvent(*r))
        return out

    def _require_trial(self, c: sqlite3.Connection, trial_id) -> None:
        if not c.execute("SELECT 1 FROM trials WHERE id = ?", (trial_id,)).fetchone():
            raise UnknownId(f"trial {trial_id!r}: no such trial in {self.path}")

    # ----------------------------------------------------------------- re-screening

    def begin_screening(self, criteria: dict, description: str | None = None,
                        source: str | None = None, plant_hash: str | None = None) -> int:
        """Start a screening (not current until :meth:`complete_screening`); its id.

        ``criteria`` is the merged criteria document (JSON-serialisable) the verdicts are
        judged by; it is stored with the screening.
        """
        with self._write() as c:
            return c.execute("INSERT INTO screenings (at, criteria, description, source, "
                             "plant_hash, trials, changed, completed_at) VALUES "
                             "(?, ?, ?, ?, ?, 0, 0, NULL)",
                             (utc_now(), to_json(criteria), description, source, plant_hash)
                             ).lastrowid

    def add_screening_verdicts(self, screening_id: int,
                               rows: Sequence[tuple[int, Verdict]]) -> int:
        """Store one batch of ``(trial_id, verdict)`` of an unfinished screening (one
        transaction); returns how many. Each row keeps the verdict it will replace.

        Raises
        ------
        UnknownId
            No such screening or trial.
        BadInput
            The screening is complete already, or a trial is given twice.
        """
        with self._write() as c:
            self._open_screening(c, screening_id)
            ids = [int(t) for t, _ in rows]
            prev = {}
            for start in range(0, len(ids), _CHUNK):
                chunk = ids[start:start + _CHUNK]
                prev.update((r[0], r[1:]) for r in c.execute(
                    "SELECT id, passed, failed_criteria, screening_failure FROM trials WHERE "
                    f"id IN ({', '.join('?' * len(chunk))})", chunk))
            missing = [t for t in ids if t not in prev]
            if missing:
                raise UnknownId(f"trials {_ranges_text(missing)}: no such trial in "
                                f"{self.path}")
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
                raise BadInput(f"screening {screening_id}: a trial was given twice") from None
        return len(values)

    def complete_screening(self, screening_id: int) -> dict:
        """Make a screening current (one transaction): every trial it screened takes its
        verdict; returns ``{"id", "trials", "changed"}`` (``changed``: pass/fail flipped).
        Analyst decisions are not touched."""
        with self._write() as c:
            self._open_screening(c, screening_id)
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

    def current_screening(self) -> dict | None:
        """The latest complete screening (``None``: every verdict is the one stored with its
        trial). Keys: id, at, criteria (decoded), description, source, plant_hash, trials,
        changed, completed_at."""
        with self._read() as c:
            row = _one(c, "SELECT * FROM screenings WHERE completed_at IS NOT NULL "
                          "ORDER BY id DESC LIMIT 1")
        if row is not None:
            row["criteria"] = from_json(row["criteria"])
        return row

    def screenings(self) -> list[dict]:
        """Every complete screening, oldest first (criteria decoded)."""
        with self._read() as c:
            rows = _all(c, "SELECT * FROM screenings WHERE completed_at IS NOT NULL "
                           "ORDER BY id")
        for r in rows:
            r["criteria"] = from_json(r["criteria"])
        return rows

    def screening_history(self, trial_id: int) -> list[dict]:
        """The trial's verdicts, oldest first: the one stored with it (``screening_id``
        ``None``), then one per complete screening that judged it. Keys: screening_id,
        passed (bool), failed (list), failure."""
        with self._read() as c:
            self._require_trial(c, trial_id)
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

    def plants_of(self, where: TrialFilter | None = None) -> list[dict]:
        """The plants of the trials ``where`` selects: ``hash``, ``name``, ``trials``."""
        sql, params = self._where(where)
        with self._read() as c:
            rows = c.execute(f"SELECT plant_hash, plant_name, count(*) FROM trials{sql} "
                             "GROUP BY plant_hash, plant_name ORDER BY min(id)", params)
            return [{"hash": h, "name": n, "trials": k} for h, n, k in rows.fetchall()]

    def _open_screening(self, c: sqlite3.Connection, screening_id) -> None:
        row = c.execute("SELECT completed_at FROM screenings WHERE id = ?",
                        (screening_id,)).fetchone()
        if row is None:
            raise UnknownId(f"screening {screening_id!r}: no such screening in {self.path}")
        if row[0] is not None:
            raise BadInput(f"screening {screening_id}: already complete (at {row[0]})")

    # ----------------------------------------------------------------- models

    def save_model(self, kind: str, channel: str | None, order: int, ts_s: float,
                   payload: dict, options: dict | None = None,
                   provenance: dict | None = None, fit: dict | None = None) -> int:
        """Store an identified model; returns its id.

        ``payload`` holds the matrices (numpy arrays become lists), ``provenance`` the
        trial ids, plant hash, campaign, etc. (the software version is added).
        """
        if kind not in MODEL_KINDS:
            raise BadInput(f"model kind: expected simo or mimo, got {kind!r}")
        if channel is not None:
            _check_channel(channel)
        if int(order) != order or order < 0:
            raise BadInput(f"model order: expected a whole number >= 0, got {order!r}")
        if not ts_s > 0:
            raise BadInput(f"model ts_s: expected > 0, got {ts_s!r}")
        prov = {"software_version": __version__, **(provenance or {})}
        with self._write() as c:
            return c.execute(
                "INSERT INTO models (kind, channel, model_order, ts_s, payload, options, "
                "provenance, fit, software_version, created_at) VALUES "
                "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (kind, channel, int(order), float(ts_s), to_json(payload), to_json(options),
                 to_json(prov), to_json(fit), __version__, utc_now())).lastrowid

    def get_model(self, model_id: int) -> dict:
        """Keys: id, kind, channel, order, ts_s, payload, options, provenance, fit,
        software_version, created_at (JSON columns decoded)."""
        with self._read() as c:
            row = _one(c, "SELECT * FROM models WHERE id = ?", (model_id,))
        if row is None:
            raise UnknownId(f"model {model_id!r}: no such model in {self.path}")
        return _model(row, self.path)

    def latest_model(self, kind: str, channel: str | None = None) -> dict | None:
        """The newest model of ``kind`` (and ``channel`` when given), or ``None``."""
        sql, params = "SELECT * FROM models WHERE kind = ?", [kind]
        if channel is not None:
            sql += " AND channel = ?"
            params.append(channel)
        with self._read() as c:
            row = _one(c, sql + " ORDER BY id DESC LIMIT 1", params)
        return None if row is None else _model(row, self.path)

    def list_models(self, kind: str | None = None) -> list[dict]:
        sql, params = "SELECT * FROM models", []
        if kind is not None:
            sql, params = sql + " WHERE kind = ?", [kind]
        with self._read() as c:
            return [_model(r, self.path) for r in _all(c, sql + " ORDER BY id", params)]

    def save_validation(self, model_id: int, fit: dict, trial_ids: Sequence[int],
                        label: str | None = None) -> int:
        """Store a model's checks (a JSON document: fits per output, poles, steps) on
        ``trial_ids``; returns its id."""
        with self._write() as c:
            if not c.execute("SELECT 1 FROM models WHERE id = ?", (model_id,)).fetchone():
                raise UnknownId(f"model {model_id!r}: no such model in {self.path}")
            return c.execute(
                "INSERT INTO validations (model_id, label, fit, trial_ids, created_at) "
                "VALUES (?, ?, ?, ?, ?)", (model_id, label, to_json(fit),
                                           to_json([int(i) for i in trial_ids]),
                                           utc_now())).lastrowid

    def validations(self, model_id: int) -> list[dict]:
        """Validations of a model, oldest first (fit and trial_ids decoded)."""
        with self._read() as c:
            rows = _all(c, "SELECT * FROM validations WHERE model_id = ? ORDER BY id",
                        (model_id,))
        for r in rows:
            r["fit"], r["trial_ids"] = from_json(r["fit"]), from_json(r["trial_ids"])
        return rows

    # ----------------------------------------------------------------- exports

    def record_export(self, model_id: int, path: str | os.PathLike, fmt: str, who: str,
                      via: str) -> int:
        """Record that model ``model_id`` was written to ``path`` (kept absolute) in ``fmt``
        by ``who`` through ``via`` (the program); returns the record's id. Append-only."""
        if fmt not in EXPORT_FORMATS:
            raise BadInput(f"export format: expected one of {', '.join(EXPORT_FORMATS)}, got "
                           f"{fmt!r}")
        if not isinstance(who, str) or not who.strip():
            raise BadInput(f"export who: must be a non-empty name, got {who!r}")
        if not isinstance(via, str) or not via.strip():
            raise BadInput(f"export via: expected the program's name, got {via!r}")
        with self._write() as c:
            if not c.execute("SELECT 1 FROM models WHERE id = ?", (model_id,)).fetchone():
                raise UnknownId(f"model {model_id!r}: no such model in {self.path}")
            return c.execute(
                "INSERT INTO exports (model_id, path, format, who, via, at, software_version) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                (int(model_id), os.path.abspath(os.fspath(path)), fmt, who.strip(), via,
                 utc_now(), __version__)).lastrowid

    def exports(self, model_id: int | None = None) -> list[dict]:
        """The export records (of ``model_id`` when given), oldest first. Keys: id,
        model_id, path, format, who, via, at, software_version."""
        sql, params = "SELECT * FROM exports", []
        if model_id is not None:
            sql, params = sql + " WHERE model_id = ?", [model_id]
        with self._read() as c:
            return _all(c, sql + " ORDER BY id", params)

    def last_exports(self) -> dict[int, dict]:
        """Model id -> its most recent export record, for the models exported at least
        once."""
        with self._read() as c:
            rows = _all(c, "SELECT e.* FROM exports e JOIN (SELECT model_id, max(id) AS id "
                           "FROM exports GROUP BY model_id) m ON e.id = m.id ORDER BY e.id")
        return {r["model_id"]: r for r in rows}

    def latest_export(self, kind: str | None = None) -> dict | None:
        """The most recent export record (of a model of ``kind`` when given), or ``None``."""
        sql, params = "SELECT e.* FROM exports e JOIN models m ON m.id = e.model_id", []
        if kind is not None:
            if kind not in MODEL_KINDS:
                raise BadInput(f"model kind: expected simo or mimo, got {kind!r}")
            sql, params = sql + " WHERE m.kind = ?", [kind]
        with self._read() as c:
            return _one(c, sql + " ORDER BY e.id DESC LIMIT 1", params)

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
        ``warnings``), ``headline`` (the set a board shows: a channel model's own checks;
        a merge's check on combined trials, else its held-out sets averaged per output;
        ``None`` when unchecked) and the poles: ``spectral_radius``,
        ``max_non_integrator``, ``integrators``, ``unstable`` (count) and ``stable``
        (``None`` when no stored check covers the poles).
        """
        import json

        part_paths = ("from_rest", "kstep", "compare_x0_estimated", "poles.spectral_radius",
                      "poles.max_non_integrator", "poles.unstable", "poles.integrators",
                      "trials", "warnings")

        def extract(column: str, prefix: str) -> str:
            """The parts as one JSON array, then the worst held-step error (both in C)."""
            return (f"json_extract({column}, " + ", ".join(f"'$.{prefix}{p}'"
                                                           for p in part_paths)
                    + f"), (SELECT max(value) FROM json_tree({column}, '$.{prefix}steps') "
                    "WHERE type IN ('real', 'integer') AND path LIKE "
                    "'%max_abs_error_pct%')")

        def part(values: list, worst_step, label: str, source: str, trial_ids=None,
                 created_at=None) -> dict:
            (from_rest, kstep, compare, radius, max_other, unstable, integrators, trials,
             warnings) = values
            return {"label": label, "source": source, "created_at": created_at,
                    "trials": trials, "trial_ids": trial_ids,
                    "from_rest": from_rest or {}, "kstep": kstep or {},
                    "compare_x0_estimated": compare or {},
                    "spectral_radius": radius, "max_non_integrator": max_other,
                    "unstable": unstable, "integrators": integrators,
                    "worst_step_error_pct": worst_step, "warnings": warnings or []}

        def averaged(sets: list[dict]) -> dict:
            """Held-out sets of a merge: per output the mean of the sets that fit it."""
            def mean_of(dicts):
                names = dict.fromkeys(k for d in dicts for k in d)
                out = {}
                for k in names:
                    vals = [d[k] for d in dicts if d.get(k) is not None]
                    out[k] = sum(vals) / len(vals) if vals else None
                return out

            def fits(key):
                return {w: mean_of([(s[key] or {}).get(w) or {} for s in sets])
                        for w in ("pooled", "worst")}

            horizons = dict.fromkeys(h for s in sets for h in s["kstep"])
            errors = [s["worst_step_error_pct"] for s in sets
                      if s["worst_step_error_pct"] is not None]
            return {**sets[0], "label": " + ".join(s["label"] for s in sets),
                    "source": "validation", "trials": sum(s["trials"] or 0 for s in sets),
                    "trial_ids": None, "from_rest": fits("from_rest"),
                    "compare_x0_estimated": fits("compare_x0_estimated"),
                    "kstep": {h: {w: mean_of([((s["kstep"].get(h) or {}).get(w) or {})
                                             for s in sets if h in s["kstep"]])
                                  for w in ("pooled", "worst")} for h in horizons},
                    "worst_step_error_pct": max(errors) if errors else None,
                    "warnings": sorted({w for s in sets for w in s["warnings"]})}

        with self._read() as c:
            rows = c.execute(
                "SELECT id, kind, channel, model_order, ts_s, created_at, "
                "json_extract(options, '$.coupled'), "
                "json_extract(payload, '$.provenance.plant_name', '$.provenance.plant_hash', "
                "'$.identification.method', '$.provenance.simo_model_ids', "
                "'$.provenance.trial_ids', '$.provenance.coupled_trial_ids', '$.checks.on'), "
                + extract("payload", "checks.") + " FROM models ORDER BY id").fetchall()
            vrows = c.execute(
                "SELECT model_id, label, created_at, trial_ids, " + extract("fit", "")
                + " FROM validations WHERE id IN (SELECT MAX(id) FROM validations "
                "GROUP BY model_id, label) ORDER BY model_id, id").fetchall()
        validated: dict[int, list[dict]] = {}
        for model_id, label, created_at, trial_ids, parts, worst in vrows:
            validated.setdefault(model_id, []).append(
                part(json.loads(parts), worst, label or "validation", "validation",
                     json.loads(trial_ids), created_at))
        out, by_id = [], {}
        for mid, kind, channel, order, ts_s, created_at, coupled, meta, parts, worst in rows:
            plant_name, plant_hash, method, simo_ids, trial_ids, coupled_ids, on = (
                json.loads(meta) if meta else [None] * 7)
            sets = []
            values = json.loads(parts) if parts else None
            if values and values[0]:  # checks stored with the model
                sets.append(part(values, worst, f"identification ({on or 'held-out'} "
                                 "trials)", "model"))
            sets += validated.get(mid, [])
            headline = None
            if kind == "simo" or not validated.get(mid):
                headline = sets[0] if sets else None
            else:
                combined = [s for s in validated[mid] if s["label"].startswith("combined")]
                held = [s for s in validated[mid] if not s["label"].startswith("combined")]
                headline = combined[-1] if combined else averaged(held)
            poles = next((s for s in sets if s["spectral_radius"] is not None), None)
            trials = len(trial_ids) if trial_ids else None
            if kind == "mimo" and simo_ids:
                counts = [by_id[i]["trials"] for i in simo_ids.values()
                          if i in by_id and by_id[i]["trials"]]
                trials = (sum(counts) + len(coupled_ids or [])) if counts else trials
            summary = {
                "id": mid, "kind": kind, "channel": channel, "order": order, "ts_s": ts_s,
                "created_at": created_at, "coupled": bool(coupled), "plant_name": plant_name,
                "plant_hash": plant_hash, "method": method, "simo_model_ids": simo_ids,
                "trials": trials, "checks": sets, "headline": headline,
                "spectral_radius": poles and poles["spectral_radius"],
                "max_non_integrator": poles and poles["max_non_integrator"],
                "integrators": poles and poles["integrators"],
                "unstable": poles and poles["unstable"],
                "stable": None if poles is None else not poles["unstable"]}
            by_id[mid] = summary
            out.append(summary)
        return out


# --------------------------------------------------------------------- helpers

def standing_decision(history: Sequence[DecisionEvent]) -> DecisionEvent | None:
    """The current decision: decide events not cancelled by an undo, the latest wins."""
    stack: list[DecisionEvent] = []
    for e in history:
        if e.event == "decide":
            stack.append(e)
        elif e.event == "undo":
            stack = [s for s in stack if s.id != e.cancels]
    return stack[-1] if stack else None


def _check_channel(channel: str) -> None:
    check_name("channel", channel)


def _check_verdict(verdict: str) -> None:
    if verdict not in VERDICTS:
        raise BadInput(f"decision: expected approve or reject, got {verdict!r}")


def _check_reviewer(reviewer) -> None:
    if not isinstance(reviewer, str) or not reviewer.strip():
        raise BadInput(f"reviewer: must be a non-empty name, got {reviewer!r}")


def _ranges_text(ids: Sequence[int], at_most: int = 12) -> str:
    """``1-50, 60, 70-72`` (the first ``at_most`` ranges, then how many more)."""
    ranges = merge_ranges([(i, i) for i in ids])
    text = ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in ranges[:at_most])
    return text + (f", ... ({len(ranges) - at_most} more ranges)" if len(ranges) > at_most
                   else "")


def _one(c: sqlite3.Connection, sql: str, params: Sequence = ()) -> dict | None:
    cur = c.execute(sql, params)
    row = cur.fetchone()
    return None if row is None else dict(zip([d[0] for d in cur.description], row,
                                             strict=True))


def _all(c: sqlite3.Connection, sql: str, params: Sequence = ()) -> list[dict]:
    cur = c.execute(sql, params)
    names = [d[0] for d in cur.description]
    return [dict(zip(names, r, strict=True)) for r in cur.fetchall()]


def _model(row: dict, path: str = "") -> dict:
    out = dict(row)
    out["order"] = out.pop("model_order")
    for k in ("payload", "options", "provenance", "fit"):
        try:
            out[k] = from_json(out[k])
        except (ValueError, TypeError) as exc:
            raise DamagedRecord(f"{path}: model {out['id']}: its stored {k} cannot be decoded "
                                f"({exc}); lim-core check --full lists every damaged "
                                "record") from None
    return out


def _newer_message(path: str, version: int) -> str:
    return (f"{path}: schema version {version} is newer than this lim ({__version__}, "
            f"schema {SCHEMA_VERSION}); upgrade lim — the file was not modified")


@contextmanager
def _translated(path: str, busy_timeout_s: float) -> Iterator[None]:
    """Turn sqlite3 errors into one-line lim errors naming the file."""
    try:
        yield
    except sqlite3.OperationalError as e:
        text = str(e)
        if "locked" in text or "busy" in text:
            raise DatabaseLocked(f"{path}: database is locked by another process "
                                 f"(waited {busy_timeout_s:g} s)") from None
        if "unable to open" in text or "readonly" in text:
            raise BadInput(f"{path}: cannot open or write the database ({text})") from None
        if "syntax error" in text or text.startswith("no such"):
            raise  # a bug in lim's SQL, not the user's file: keep the traceback
        raise LimError(f"{path}: {text}") from None  # disk full, I/O error, ...
    except sqlite3.DatabaseError as e:
        if isinstance(e, sqlite3.IntegrityError | sqlite3.ProgrammingError):
            raise
        if "not a database" in str(e):
            raise NotADatabase(f"{path}: not an SQLite database ({e})") from None
        raise CorruptDatabase(f"{path}: the database is damaged ({e}); see what is "
                              f"affected with: lim-core check --full --db {path}") from None


def _check_schema(conn: sqlite3.Connection, path: str) -> None:
    """Refuse, without writing anything, a file that is not lim's or is of a newer schema.

    SQLite itself reads the header (``file is not a database``) and the schema (``malformed``);
    its errors are translated by :func:`_translated`.
    """
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    tables = [r[0] for r in conn.execute(
        "SELECT name FROM sqlite_master WHERE type = 'table'").fetchall()]
    if version > SCHEMA_VERSION:
        raise NewerSchema(_newer_message(path, version))
    if version < 0:
        raise NotADatabase(f"{path}: schema version {version} is not one lim ever wrote")
    if version == 0 and tables:
        raise NotADatabase(f"{path}: an SQLite database but not lim's (tables: "
                           f"{', '.join(sorted(tables)[:5])})")
