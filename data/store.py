"""The trial store: one SQLite file, one :class:`Store` object owning its connection.

The store is a small core (the connection, its transactions, migrations and backup) with
one repository per part of the schema, each reading and writing through the core's
transactions (never a connection of its own):

=======================  ==================================================================
``store.campaigns``      sweeps' campaigns (:class:`lim.data.trials.Campaigns`)
``store.plants``         plants' declarations (:class:`lim.data.trials.Plants`)
``store.trials``         trials, signals, criteria (:class:`lim.data.trials.Trials`)
``store.decisions``      decisions, comments, groups (:class:`lim.data.decisions.Decisions`)
``store.screenings``     re-screenings (:class:`lim.data.screenings.Screenings`)
``store.models``         models, validations, exports (:class:`lim.data.models.Models`)
``store.views``          read models: the model board's (:class:`lim.data.views.Views`)
=======================  ==================================================================

Schema (version :data:`lim.data.migrations.SCHEMA_VERSION`, in ``PRAGMA user_version``):

``campaigns``
    id, name, settings (JSON: a sweep's grid and options), plant_name, plant_hash,
    software_version, created_at, software_commit. (name, plant_hash, settings) is unique:
    rerunning a sweep reuses its campaign.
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
    screening_failure are the current screening's; software_commit.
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
    provenance, fit (JSON), software_version, created_at, software_commit.
``validations``
    id, model_id, label, fit (JSON), trial_ids (JSON), created_at.
``exports``
    id, model_id, path (absolute), format (json/mat/npz), who, via (the program that wrote
    the file: ``lim-core export``, ``lim-core batch``, ``lim-tui``), at, software_version,
    software_commit. Append-only: the record of every model file written for use (the MPC
    screen's default model is the most recently exported MIMO one).

``software_version`` and ``software_commit`` (:func:`lim.core.base.version.commit`) name the
lim that wrote a row, read in the process that inserts it; the commit is NULL (unknown) in
rows written before schema 6.

Connection: WAL, ``synchronous=FULL`` (a commit is fsynced: a decision survives a power
cut, measured 0.5-3.5 ms median here, see ``bench/store.py``), foreign keys on, a busy timeout
(default 10 s) after which :class:`~lim.data.errors.DatabaseLocked` is raised. Every
write is one ``BEGIN IMMEDIATE`` transaction. The connection is opened with
``check_same_thread=False`` and every transaction holds the store's lock, so one Store
(its repositories included) may be shared by the TUI's worker threads; a process started by
fork/spawn opens its own Store.
"""

from __future__ import annotations

import os
import random
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from lim.core.base.errors import BadInput, LimError, Source
from lim.core.base.output_file import check_output, replace_synced, temporary_beside
from lim.core.base.version import __version__
from lim.data.decisions import Decisions
from lim.data.errors import (
    CorruptDatabase,
    DatabaseLocked,
    MissingDatabase,
    NewerSchema,
    NotADatabase,
)
from lim.data.migrations import SCHEMA_VERSION, migrate
from lim.data.models import Models
from lim.data.screenings import Screenings
from lim.data.trials import Campaigns, Plants, Trials
from lim.data.views import Views

if TYPE_CHECKING:
    import sqlite_utils

DEFAULT_DB = "lim.db"


def default_db_path(path: str | os.PathLike | None = None) -> str:
    """The database to use: ``path`` (``--db``), else ``$LIM_DB``, else ``./lim.db``."""
    return os.fspath(path) if path else (os.environ.get("LIM_DB") or DEFAULT_DB)


class Store:
    """The trials, decisions and models in one SQLite file, one repository per part.

    Open with :meth:`open` (or ``with Store.open(path) as store:``); the constructor is
    internal. The repositories are attributes: :attr:`campaigns`, :attr:`plants`,
    :attr:`trials`, :attr:`decisions`, :attr:`screenings`, :attr:`models` and :attr:`views`
    (e.g. ``store.trials.get(7)``, ``store.decisions.decide(7, "approve", "ann")``).
    """
    def __init__(self, conn: sqlite3.Connection, path: str, busy_timeout_s: float):
        self._conn = conn
        self._sqlite_utils_db: sqlite_utils.Database | None = None
        self._lock = threading.RLock()
        self._jitter = random.Random()
        self.path = path
        self.busy_timeout_s = busy_timeout_s
        self.campaigns = Campaigns(self)
        self.plants = Plants(self)
        self.trials = Trials(self)
        self.decisions = Decisions(self)
        self.screenings = Screenings(self)
        self.models = Models(self)
        self.views = Views(self)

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
            Create the file when missing (or write the schema into an empty one); else raise
            :class:`MissingDatabase` for either, and leave the file as it is.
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
            raise BadInput(f"expected FULL or NORMAL, got {synchronous!r}",
                           param="synchronous", value=synchronous)
        p = Path(path)
        if p.is_dir():
            raise NotADatabase("is a directory, not an SQLite database", source=Source(path))
        if not p.exists():
            if not create:
                raise MissingDatabase("no such database", source=Source(path))
            if not p.parent.exists():
                raise BadInput(f"directory {str(p.parent)!r} does not exist",
                               source=Source(path))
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
                if not create and _is_empty(conn):
                    # a zero-length file (or one SQLite holds no page of): lim never wrote
                    # it, and a command that only reads must not write its schema into it
                    raise MissingDatabase("no lim database here (an empty file)",
                                          source=Source(path))
                mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if mode.lower() != "wal":
                    raise NotADatabase(f"cannot switch to WAL (journal_mode {mode})",
                                       source=Source(path))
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
                              database=True)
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

    # ----------------------------------------------------------------- change notification

    def data_version(self) -> int:
        """A number that changes when another connection (another process, or another
        store on the same file) commits to the database; this store's own commits leave it
        as it is (SQLite's ``PRAGMA data_version``: microseconds, no read of the data).

        Examples
        --------
        >>> import tempfile, os
        >>> path = os.path.join(tempfile.mkdtemp(), "v.db")
        >>> with Store.open(path) as a, Store.open(path) as b:
        ...     before = a.data_version()
        ...     _ = b.trials.channels()  # a read changes nothing
        ...     unchanged = a.data_version() == before
        ...     _ = b.campaigns.create("other", {}, None, None)  # another connection commits
        ...     (unchanged, a.data_version() != before)
        (True, True)
        """
        with self._read() as c:
            return c.execute("PRAGMA data_version").fetchone()[0]

    def last_decision_event(self) -> int:
        """The id of the newest decision event (0: none yet)."""
        with self._read() as c:
            return c.execute("SELECT coalesce(max(id), 0) FROM decisions").fetchone()[0]

    def decision_events_after(self, event_id: int, limit: int = 50) -> tuple[list, int]:
        """The decision events newer than ``event_id``, oldest first, at most ``limit`` of
        them (:class:`lim.data.records.DecisionEvent`), and how many there are in all."""
        with self._read() as c:
            total = c.execute("SELECT count(*) FROM decisions WHERE id > ?",
                              (int(event_id),)).fetchone()[0]
            ids = [r[0] for r in c.execute("SELECT id FROM decisions WHERE id > ? ORDER BY id "
                                           "LIMIT ?", (int(event_id), int(limit)))]
        return [self.decisions.event(i) for i in ids], total

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def db(self) -> sqlite_utils.Database:
        """The sqlite-utils view of the connection (for reads; writes go through the
        repositories)."""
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
                raise NewerSchema(_newer_message(version), source=Source(self.path))
            migrate(self._db, version)

    # ----------------------------------------------------------------- transactions

    @contextmanager
    def _read(self) -> Iterator[sqlite3.Connection]:
        """The connection under the store's lock, its errors translated: the repositories'
        reads (autocommit: each statement is its own read transaction)."""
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


# --------------------------------------------------------------------- helpers

def _newer_message(version: int) -> str:
    return (f"schema version {version} is newer than this lim ({__version__}, schema "
            f"{SCHEMA_VERSION}); upgrade lim — the file was not modified")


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
            raise BadInput(f"cannot open or write the database ({text})",
                           source=Source(path)) from None
        if "syntax error" in text or text.startswith("no such"):
            raise  # a bug in lim's SQL, not the user's file: keep the traceback
        raise LimError(f"{path}: {text}") from None  # disk full, I/O error, ...
    except sqlite3.DatabaseError as e:
        if isinstance(e, sqlite3.IntegrityError | sqlite3.ProgrammingError):
            raise
        if "not a database" in str(e):
            raise NotADatabase(f"not an SQLite database ({e})", source=Source(path)) from None
        raise CorruptDatabase(f"the database is damaged ({e})", source=Source(path)) from None


def _is_empty(conn: sqlite3.Connection) -> bool:
    """Whether the database has no schema at all (asked of SQLite, after its WAL replay)."""
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    return version == 0 and conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0] == 0


def _check_schema(conn: sqlite3.Connection, path: str) -> None:
    """Refuse, without writing anything, a file that is not lim's or is of a newer schema.

    SQLite itself reads the header (``file is not a database``) and the schema (``malformed``);
    its errors are translated by :func:`_translated`.
    """
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    tables = [r[0] for r in conn.execute(
        "SELECT name FROM sqlite_master WHERE type = 'table'").fetchall()]
    if version > SCHEMA_VERSION:
        raise NewerSchema(_newer_message(version), source=Source(path))
    if version < 0:
        raise NotADatabase(f"schema version {version} is not one lim ever wrote",
                           source=Source(path))
    if version == 0 and tables:
        raise NotADatabase(f"an SQLite database but not lim's (tables: "
                           f"{', '.join(sorted(tables)[:5])})", source=Source(path))
