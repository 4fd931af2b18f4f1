"""Errors of the store; each message is one line naming the database file.

Subclasses of :class:`lim.core.base.errors.BadInput` make the CLI exit 2 (a file the user
pointed at is wrong: newer schema, not a database, corrupt, unknown id); a lock held too
long by another process is a :class:`lim.core.base.errors.LimError` (exit 1).
"""

from __future__ import annotations

from lim.core.base.errors import BadInput, LimError


class NewerSchema(BadInput):
    """The database was written by a newer lim: its schema version is unknown here."""


class NotADatabase(BadInput):
    """The file is not an SQLite database, or it is corrupt."""


class CorruptDatabase(NotADatabase):
    """SQLite reports the file damaged (a malformed page, schema or index)."""


class DamagedRecord(LimError):
    """One stored row cannot be decoded (a flipped byte in a signal blob or a model's JSON).

    The database itself opens; the message names the file and the trial or model.
    """


class MissingDatabase(BadInput):
    """``Store.open(path, create=False)`` and there is no file at ``path``."""


class UnknownId(BadInput):
    """No trial, model or campaign with that id."""


class DatabaseLocked(LimError):
    """Another process held the database longer than the busy timeout."""
