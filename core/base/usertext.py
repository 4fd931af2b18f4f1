"""Text that came from a user (reviewer names, comments, file names and contents) is data.

It is stored exactly as given, and cleaned only where it is shown: a terminal must never
receive an escape sequence from the database (``ESC ] 52`` writes the clipboard, others
move the cursor or recolour the screen), nor bidirectional overrides that make a line read
differently from what it holds. Markup escaping is the display layer's job (rich, Textual);
this module removes what no display should ever receive.
"""

from __future__ import annotations

import re
import unicodedata

_ANSI = re.compile(r"\x1b(?:\[[0-?]*[ -/]*[@-~]|\][^\x07\x1b]*(?:\x07|\x1b\\)|[@-Z\\-_])")
"""CSI and OSC sequences and two-character escapes, removed whole (not just their ESC)."""

_BIDI = frozenset("\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069\u200e\u200f")


def clean(text: object) -> str:
    """``text`` as a string safe for a terminal: no escape sequences, no control characters.

    Tabs and newlines become spaces (one record is one line wherever it is shown); other
    control characters (Unicode category Cc) and bidirectional overrides are dropped.

    Parameters
    ----------
    text : object
        Usually a str; ``None`` gives ``""``, anything else ``str(text)``.

    Returns
    -------
    str
    """
    if text is None:
        return ""
    s = _ANSI.sub("", str(text))
    out = []
    for ch in s:
        if ch in "\t\n\r":
            out.append(" ")
        elif unicodedata.category(ch) == "Cc" or ch in _BIDI:
            continue
        else:
            out.append(ch)
    return "".join(out)
