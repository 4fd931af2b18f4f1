"""The frame of every lim-tui dialog: a bordered panel, its question in bold, hints muted,
the buttons on the right."""

from __future__ import annotations

from textual.containers import Vertical


class Dialog(Vertical):
    """A dialog's panel (``error``: the database error's, wider, in the error colour)."""

    DEFAULT_CSS = """
    Dialog {
        width: 70;
        max-width: 95%;
        height: auto;
        max-height: 90%;
        padding: 1 2;
        border: thick $primary;
        background: $surface;
    }

    Dialog.error {
        border: thick $error;
        width: 90;
        margin: 2 4;
    }

    Dialog .question {
        width: 100%;
        text-style: bold;
        margin-bottom: 1;
    }

    Dialog .hint {
        color: $text-muted;
        margin-top: 1;
    }

    Dialog .buttons {
        height: auto;
        margin-top: 1;
        align-horizontal: right;
    }

    Dialog .buttons Button {
        margin-left: 2;
    }
    """
