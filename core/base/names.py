"""Names of inputs, outputs and channels, and the combined channel's name."""

from __future__ import annotations

import re

from lim.core.base.errors import BadInput

COMBINED = "both"
"""The channel whose trials vary every input at once (validation of the merged model)."""

NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")
"""Input, output and channel names: identifiers (they become CLI values and TOML keys)."""


def check_name(param: str, name: object, what: str = "") -> str:
    """``name`` if it is an identifier, else :class:`BadInput` of ``param`` (``what``, if
    given, starts the message: which of the param's names is wrong)."""
    if not isinstance(name, str) or not NAME.match(name):
        raise BadInput(f"{what}expected a name of letters, digits and _ (not starting with a "
                       f"digit), got {name!r}", param=param, value=name)
    return name
