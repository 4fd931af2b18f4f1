"""The screen shown when the database cannot be used: the message, and a way out.

When SQLite reports the file damaged, ``c`` runs ``lim-core check --full`` on it (in a
worker, without changing it) and lists what is affected.
"""

from __future__ import annotations

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.message import Message
from textual.widgets import Footer, Header, Static

from lim.core.base.usertext import clean
from lim.data.check import check_database
from lim.tui.screens.base import LimScreen
from lim.tui.widgets.dialog import Dialog


class ErrorScreen(LimScreen):
    """A database lim cannot open (corrupt, newer schema, not SQLite): say why, no traceback."""

    DEFAULT_CSS = """
    ErrorScreen #error-message {
        color: $error;
    }
    """

    BINDINGS = [
        Binding("q,escape", "app.quit", "Quit", id="error.quit"),
        Binding("c", "check", "Check the database", id="error.check"),
    ]

    class Checked(Message):
        def __init__(self, lines: list[str]) -> None:
            super().__init__()
            self.lines = lines

    def __init__(self, message: str, check_path: str | None = None) -> None:
        super().__init__()
        self.message = message
        self.check_path = check_path

    def compose(self) -> ComposeResult:
        yield Header()
        with Dialog(classes="error"):
            yield Static("lim-tui cannot open this database", classes="question")
            yield Static(clean(self.message), id="error-message", markup=False)
            hint = ("Nothing was changed. Point --db at another file, or move this one "
                    "away and start again.")
            if self.check_path:
                hint += " Press c to check which records are affected."
            yield Static(hint, classes="hint", id="error-hint")
            yield Static("", id="error-check", markup=False)
        yield Footer()

    def check_action(self, action: str, parameters: tuple) -> bool | None:
        if action == "check":
            return self.check_path is not None
        return True

    def action_check(self) -> None:
        self.query_one("#error-check", Static).update("checking (integrity_check, every "
                                                       "record)…")
        self.run_check(self.check_path)

    @work(thread=True, exclusive=True, group="check")
    def run_check(self, path: str) -> None:
        try:
            report = check_database(path, full=True)
            lines = (["the check found nothing wrong"] if report.ok else report.findings())
        except Exception as exc:  # shown, never a traceback
            lines = [f"the check failed: {exc}"]
        self.post_message(self.Checked([clean(line) for line in lines]))

    def on_error_screen_checked(self, msg: Checked) -> None:
        self.query_one("#error-check", Static).update("\n".join(msg.lines[:30]))
