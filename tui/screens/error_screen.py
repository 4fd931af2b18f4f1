"""The screen shown when the database cannot be used: the message, and a way out."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import Screen
from textual.widgets import Footer, Header, Static


class ErrorScreen(Screen):
    """A database lim cannot open (corrupt, newer schema, not SQLite): say why, no traceback."""

    BINDINGS = [Binding("q,escape", "app.quit", "Quit", id="error.quit")]

    def __init__(self, message: str) -> None:
        super().__init__()
        self.message = message

    def compose(self) -> ComposeResult:
        yield Header()
        with Vertical(classes="dialog error"):
            yield Static("lim-tui cannot open this database", classes="question")
            yield Static(self.message, id="error-message", markup=False)
            yield Static("Nothing was changed. Point --db at another file, or move this one "
                         "away and start again.", classes="hint")
        yield Footer()
