"""The coupled merge of the board's marked channel models (``G`` on the model board).

The same refinement as ``lim-core merge --coupled`` and the batch: the merge refined with the
plant's scheduled inputs (:func:`lim.core.pipeline.workflow.merge_models` with the combined
trials of :func:`lim.core.pipeline.workflow.refinement_trials`: every other approved combined
trial of the plant, the rest check it), stored, then validated
(:func:`lim.core.pipeline.workflow.validate_model`, which leaves the trials it was fitted on out
of its combined checks): :func:`lim.tui.services.coupled_merge_and_validate`. It runs in a thread
worker with its progress in this dialog; Escape cancels it until the model is stored
(nothing is stored then); the validation of a stored model runs to its end.
"""

from __future__ import annotations

import threading

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.message import Message
from textual.widgets import Label, ProgressBar

from lim.core.base.usertext import clean
from lim.tui.markup import escape
from lim.tui.screens.base import LimModal
from lim.tui.services import MergeCancelled, coupled_merge_and_validate, merge_parts
from lim.tui.widgets.dialog import Dialog


class CoupledMergeScreen(LimModal[dict]):
    """Run the coupled merge of ``ids`` with its progress; dismisses with the result
    (:func:`coupled_merge_and_validate`'s dict)."""

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="coupled.cancel")]

    class Progress(Message):
        def __init__(self, stage: str, done: int, total: int) -> None:
            super().__init__()
            self.stage, self.done, self.total = stage, done, total

    class Done(Message):
        def __init__(self, result: dict) -> None:
            super().__init__()
            self.result = result

    def __init__(self, ids: dict) -> None:
        super().__init__(id="coupled-merge")
        self.ids = dict(ids)
        self.model_id: int | None = None
        """The merged model once it is stored (from then on Escape no longer cancels)."""
        self.cancelling = False
        self._result: dict | None = None
        self._cancel = threading.Event()
        """Set by Escape; the refinement stops at its next step. (The worker itself is never
        cancelled: it always ends with its result, so the dialog always closes.)"""

    def compose(self) -> ComposeResult:
        with Dialog():
            yield Label(f"Coupled merge of {escape(merge_parts(self.ids))}", classes="question")
            yield Label("choosing the combined trials…", id="coupled-stage")
            yield ProgressBar(total=1, id="coupled-progress", show_eta=False)
            yield Label("Esc cancels (nothing is stored)", id="coupled-hint")

    def on_mount(self) -> None:
        self.run_merge()

    @work(thread=True, exclusive=True, group="coupled-merge")
    def run_merge(self) -> None:
        def progress(stage: str, done: int, total: int) -> None:
            if self._cancel.is_set():
                raise MergeCancelled
            self.post_message(self.Progress(stage, done, total))

        def stored(model_id: int) -> None:
            self.model_id = model_id
            self.post_message(self.Progress(f"model #{model_id} stored; validating it on "
                                            "held-out and combined trials…", 0, 1))

        self.post_message(self.Done(coupled_merge_and_validate(self.lim.store, self.ids,
                                                               progress, stored)))

    def on_coupled_merge_screen_progress(self, msg: Progress) -> None:
        if not self.is_attached or (self.cancelling and self.model_id is None):
            return
        count = f" ({msg.done}/{msg.total})" if msg.total > 1 else ""
        self.query_one("#coupled-stage", Label).update(escape(clean(msg.stage)) + count)
        self.query_one(ProgressBar).update(total=max(1, msg.total), progress=msg.done)
        if self.model_id is not None:
            self.query_one("#coupled-hint", Label).update(
                "the model is stored: its validation runs to the end")

    def on_coupled_merge_screen_done(self, msg: Done) -> None:
        result = dict(msg.result)
        if self.cancelling and result.get("model_id") is not None:
            result["text"] += " (stored before the cancel took effect)"
        self._result = result
        self._close()

    def on_screen_resume(self) -> None:
        self._close()  # back from the help or another screen: close once the work is done

    def _close(self) -> None:
        """Dismiss with the result once there is one, and only while this dialog is the
        screen shown (dismissing pops the top screen of the current mode)."""
        if self._result is not None and self.app.screen is self:
            result, self._result = self._result, None
            self.dismiss(result)

    def action_cancel(self) -> None:
        if self.model_id is not None:
            self.notify(f"model #{self.model_id} is stored: its validation finishes in a "
                        "moment", timeout=4)
            return
        if not self.is_attached:
            return
        self.cancelling = True
        self._cancel.set()
        self.query_one("#coupled-stage", Label).update("cancelling…")
