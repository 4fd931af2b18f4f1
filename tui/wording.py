"""Library messages in the analyst's words: field names, never command-line flags.

lim.core reports bad input for the command line (``-o: 'm.json' exists; use --force to
replace it``); the screens show the same message with the name of the field the value came
from (``file: 'm.json' exists``).
"""

from __future__ import annotations

import re

FLAG_FIELDS = {
    "-o": "file",
    "--output": "file",
    "--format": "file type",
    "--order": "order",
    "--order-rule": "order rule",
    "--seeds": "seeds",
    "--std": "std",
    "--periods": "periods",
    "--channel": "channel",
}
"""Command-line option -> the field of the screens that gives the same value."""

_CLI_ADVICE = re.compile(r";?\s*(use|pass|or use|add) --[a-z][a-z-]*[^;.)]*", re.IGNORECASE)
_FLAG = re.compile(r"(?<![\w-])(--[a-z][a-z-]*|-o)(?![\w-])")


def field_message(message: object, fields: dict[str, str] | None = None) -> str:
    """``message`` with every command-line flag named by its field (advice such as
    "use --force to replace it" dropped: the screens ask instead).

    Parameters
    ----------
    message : object
        A library error or its text.
    fields : dict, optional
        Extra or overriding flag -> field names for one screen.
    """
    names = {**FLAG_FIELDS, **(fields or {})}
    text = _CLI_ADVICE.sub("", str(message))
    return _FLAG.sub(lambda m: names.get(m.group(1), m.group(1).lstrip("-").replace("-", " ")),
                     text)
