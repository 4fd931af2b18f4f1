"""Library errors in the analyst's words: the name of the field a value came from.

A :class:`~lim.core.base.errors.BadInput` says which input is wrong in its attributes
(``param``, ``source``); the screens show its message after the name of their field that
gives the same value (``file: 'm.json' is a directory, give a file name``), never a flag,
and leave out its hint (advice naming another input: the screens ask instead).
"""

from __future__ import annotations

from lim.core.base.errors import BadInput
from lim.core.base.usertext import clean

FIELDS = {
    "path": "file",
    "fmt": "file type",
    "order": "order",
    "order_rule": "order rule",
    "seeds": "seeds",
    "std": "std",
    "stds": "std",
    "period_s": "periods",
    "periods_s": "periods",
    "channel": "channel",
    "where": "selection",
}
"""The library's parameter -> the field of the screens that gives the same value."""


def field_message(error: object, fields: dict[str, str] | None = None) -> str:
    """``error`` as the screens show it, cleaned for the terminal.

    An error of bad input reads ``FIELD: MESSAGE`` when a field gives its ``param``,
    ``FILE:LINE:COLUMN: [KEY: ]MESSAGE`` when it concerns a file's contents, else its
    message alone; any other error or text reads as it is.

    Parameters
    ----------
    error : object
        An exception (usually a :class:`~lim.core.base.errors.BadInput`) or its text.
    fields : dict, optional
        Extra or overriding param -> field names for one screen.
    """
    if not isinstance(error, BadInput):
        return clean(error)
    if error.source is not None:
        return clean(": ".join(str(p) for p in (error.source, error.param, error.message)
                               if p))
    field = {**FIELDS, **(fields or {})}.get(error.param or "")
    return clean(f"{field}: {error.message}" if field else error.message)
