"""Exceptions raised by lim, with the input they concern as data.

``BadInput`` is a problem with what the user gave (an argument, a config key, a file's
contents): the CLI turns it into exit code 2 and one line on stderr, the screens into a
notice. It says which input is wrong in its attributes, never in words of one front end:
the CLI shows ``param`` as its flag, the screens as their field, each from its own table.
Any other ``LimError`` is a failure of the work (exit 1).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass


class LimError(Exception):
    """Base class of every error lim raises on purpose."""


@dataclass(frozen=True)
class Source:
    """Where in a file a bad value is: the file as the caller named it, then the 1-based
    line and column when known. ``str()`` gives ``FILE:LINE:COLUMN``."""

    file: str
    line: int | None = None
    column: int | None = None

    def __str__(self) -> str:
        parts = [self.file, self.line, self.column if self.line is not None else None]
        return ":".join(str(p) for p in parts if p is not None)


@dataclass(frozen=True)
class Hint:
    """Advice naming another input that would let the call through: set ``param`` (a
    library parameter name) to ``value`` ``does`` (``Hint("overwrite", "to replace it")``;
    ``value`` None: a value of the user's choice). A front end renders ``param`` its own
    way; the screens, which ask instead, leave it out.
    """

    param: str
    does: str
    value: object = True

    def __str__(self) -> str:
        setting = self.param if self.value is None else f"{self.param}={self.value!r}"
        return f"use {setting} {self.does}"


class BadInput(ValueError, LimError):
    """The user's input is wrong.

    Parameters
    ----------
    message : str
        The human sentence about the value, naming no flag or field: ``"must be > 0, got
        -1"``.
    param : str, optional
        The library's name of the input: a function argument or dataclass field
        (``period_s``, ``seeds``), a config key (``campaign.seeds``, ``n.dx.max_abs``) or,
        with ``source``, the key or column within that file (CSV column ``psi``). None when
        the message alone (or ``source``) says what is wrong.
    value : object, optional
        The offending value (None when not given).
    source : Source, optional
        The file, line and column of a value read from a file (CSV, TOML, JSON); set for a
        file that cannot be read too.
    hint : Hint, optional
        Another input that would let the call through (``overwrite`` for an existing file).

    Notes
    -----
    ``str(exc)``, the library's form, is one line: ``[SOURCE: ][PARAM: ]MESSAGE[; HINT]``,
    e.g. ``"period_s: must be > 0, got -1"``, ``"trials.csv:7:5: x: not a finite number:
    'abc'"``, ``"path: 'm.json' exists; use overwrite=True to replace it"``. Front ends render
    from the attributes instead (``message`` is the sentence alone).

    Examples
    --------
    >>> exc = BadInput("must be > 0, got -1", param="period_s", value=-1)
    >>> str(exc), exc.param, exc.value, isinstance(exc, ValueError)
    ('period_s: must be > 0, got -1', 'period_s', -1, True)
    >>> str(BadInput("not a finite number: 'abc'", param="x", source=Source("t.csv", 7, 5)))
    "t.csv:7:5: x: not a finite number: 'abc'"
    """

    def __init__(self, message: str, *, param: str | None = None, value: object = None,
                 source: Source | None = None, hint: Hint | None = None):
        super().__init__(message)
        self.message = message
        self.param = param
        self.value = value
        self.source = source
        self.hint = hint

    def __str__(self) -> str:
        text = ": ".join(str(p) for p in (self.source, self.param, self.message) if p)
        return f"{text}; {self.hint}" if self.hint else text

    def replace(self, **changes) -> BadInput:
        """A copy of this error (its class too) with some attributes changed, e.g. the
        config key a wrapped setting came from: ``exc.replace(param="campaign.seeds")``."""
        attrs = {k: getattr(self, k) for k in ("message", "param", "value", "source", "hint")}
        return type(self)(**{**attrs, **changes})


# tomllib before Python 3.14 gives a syntax error's position only at the end of its text
_TOML_AT = re.compile(r"(.*) \(at line (\d+), column (\d+)\)", re.S)


def not_toml(exc: tomllib.TOMLDecodeError, file: str) -> BadInput:
    """A TOML syntax error of ``file`` as bad input at its line and column (when the
    error has one: not at the end of the document)."""
    msg, line, column = (getattr(exc, k, None) for k in ("msg", "lineno", "colno"))
    if msg is None:
        at = _TOML_AT.fullmatch(str(exc))
        msg, line, column = (at[1], int(at[2]), int(at[3])) if at else (str(exc), None, None)
    return BadInput(f"not valid TOML: {msg}", source=Source(file, line, column))
