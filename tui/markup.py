"""Text shown literally in Textual markup, whatever it holds.

``rich.markup.escape`` (and Textual's) escape only a ``[`` that starts a rich tag: a stored
reviewer name ``[$error]`` passed through them, and Textual read it as a style variable (the
name vanished from the review header). Here every ``[`` is escaped as ``\\[``, which Textual's
markup reads back as the bracket (a backslash before anything else is text to it).
"""

from __future__ import annotations


def escape(text: object) -> str:
    r"""``text`` as markup that renders as exactly ``text``.

    Examples
    --------
    >>> from textual.content import Content
    >>> Content.from_markup(escape("[$error] by [b]anna[/b]")).plain
    '[$error] by [b]anna[/b]'
    >>> Content.from_markup(escape("C:\\[x]")).plain
    'C:\\[x]'
    """
    return str(text).replace("[", r"\[")
