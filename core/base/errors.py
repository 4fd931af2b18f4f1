"""Exceptions raised by lim.

``BadInput`` is a problem with what the user gave (an option, a file, a value): the
CLI turns it into exit code 2 and one line on stderr. Any other ``LimError`` is exit 1.
"""


class LimError(Exception):
    """Base class of every error lim raises on purpose."""


class BadInput(LimError):
    """The user's input is wrong: the message names the option, file, line or value."""
