"""Modal screens: confirm a decision, write a comment, create a missing database."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.widgets import Button, Input, Label

from lim.tui.screens.base import LimModal
from lim.tui.widgets.dialog import Dialog


class ConfirmScreen(LimModal[bool]):
    """Ask a yes/no question (plain text, no markup); dismisses with ``True`` for yes."""

    BINDINGS = [
        Binding("y", "answer(True)", "Yes", id="confirm.yes"),
        Binding("n,escape", "answer(False)", "No", id="confirm.no"),
    ]

    def __init__(self, question: str, yes: str = "Yes", no: str = "No",
                 screen_id: str | None = None) -> None:
        super().__init__(id=screen_id)
        self.question = question
        self.yes, self.no = yes, no

    def compose(self) -> ComposeResult:
        with Dialog():
            # plain text: a file name or a comment in the question is shown as typed, never
            # read as markup (a name like "[b]x.html" was rendered bold)
            yield Label(self.question, classes="question", markup=False)
            with Horizontal(classes="buttons"):
                yield Button(f"{self.yes} (y)", variant="primary", id="yes")
                yield Button(f"{self.no} (n)", id="no")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(event.button.id == "yes")

    def action_answer(self, value: bool) -> None:
        self.dismiss(value)


class CommentScreen(LimModal[str | None]):
    """Ask for a free-text comment; dismisses with the text ('' allowed) or ``None``."""

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="comment.cancel")]

    def __init__(self, title: str, placeholder: str = "comment (optional), Enter to save") -> None:
        super().__init__()
        self.title_text = title
        self.placeholder = placeholder

    def compose(self) -> ComposeResult:
        with Dialog():
            yield Label(self.title_text, classes="question")
            yield Input(placeholder=self.placeholder, id="comment-input")
            with Horizontal(classes="buttons"):
                yield Button("Save (Enter)", variant="primary", id="save")
                yield Button("Cancel (Esc)", id="cancel")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.dismiss(event.value.strip())

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        if event.button.id == "save":
            self.dismiss(self.query_one(Input).value.strip())
        else:
            self.dismiss(None)

    def action_cancel(self) -> None:
        self.dismiss(None)
