"""Small SQL helpers the repositories share: rows as dicts, chunked ``IN`` lists, id ranges
in messages."""

from __future__ import annotations

import sqlite3
from collections.abc import Sequence
from contextlib import AbstractContextManager
from typing import Protocol

from lim.data.errors import UnknownId
from lim.data.trial_filter import merge_ranges

CHUNK = 500
"""Ids per ``IN (...)`` list: far below SQLite's limit of bound parameters."""


def one(c: sqlite3.Connection, sql: str, params: Sequence = ()) -> dict | None:
    """The first row of ``sql`` as a dict keyed by column name, or ``None``."""
    cur = c.execute(sql, params)
    row = cur.fetchone()
    return None if row is None else dict(zip([d[0] for d in cur.description], row,
                                             strict=True))


def all_rows(c: sqlite3.Connection, sql: str, params: Sequence = ()) -> list[dict]:
    """Every row of ``sql`` as a dict keyed by column name."""
    cur = c.execute(sql, params)
    names = [d[0] for d in cur.description]
    return [dict(zip(names, r, strict=True)) for r in cur.fetchall()]


def inserted_id(cur: sqlite3.Cursor) -> int:
    """The rowid of the row the ``INSERT`` just run on ``cur`` added (sqlite3 sets
    ``lastrowid`` after every ``execute``; it is ``None`` only before one)."""
    rowid = cur.lastrowid
    if rowid is None:
        raise RuntimeError("no INSERT was executed on this cursor")
    return rowid


def ranges_text(ids: Sequence[int], at_most: int = 12) -> str:
    """``1-50, 60, 70-72`` (the first ``at_most`` ranges, then how many more)."""
    ranges = merge_ranges([(i, i) for i in ids])
    text = ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in ranges[:at_most])
    return text + (f", ... ({len(ranges) - at_most} more ranges)" if len(ranges) > at_most
                   else "")


def require_trial(c: sqlite3.Connection, trial_id, path: str) -> None:
    """Raise :class:`UnknownId` unless trial ``trial_id`` is stored (in the file ``path``)."""
    if not c.execute("SELECT 1 FROM trials WHERE id = ?", (trial_id,)).fetchone():
        raise UnknownId(f"no such trial {trial_id!r} in {path}", param="trial_id",
                        value=trial_id)


class Connected(Protocol):
    """The store core as its repositories see it (:class:`lim.data.store.Store`): the file's
    path for messages, and its transactions (a repository never holds a connection)."""

    path: str

    def _read(self) -> AbstractContextManager[sqlite3.Connection]: ...

    def _write(self) -> AbstractContextManager[sqlite3.Connection]: ...
