"""The campaign report from the TUI (app key ``R``): one self-contained HTML file.

A dialog asks for the file (default: beside the database, ``<name>-report.html``); an
existing file is replaced only after a confirmation. :func:`lim.core.report.write_report`
runs in a thread worker with its progress shown (Escape cancels; the file is written
atomically, so a cancelled report leaves no half-written file), then the dialog says where
the report is.
"""

from __future__ import annotations

from pathlib import Path

from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.message import Message
from textual.widgets import Button, Checkbox, Input, Label, ProgressBar, Static
from textual.worker import get_current_worker

from lim.core.base.errors import BadInput
from lim.core.base.output_file import check_output
from lim.core.base.usertext import clean
from lim.tui.markup import escape
from lim.tui.screens.base import LimModal
from lim.tui.screens.modals import ConfirmScreen
from lim.tui.widgets.dialog import Dialog


class ReportCancelled(Exception):
    """Raised by the progress callback to stop a report the user cancelled."""


def default_report_path(db_path: Path) -> Path:
    """``<folder of the database>/<its name>-report.html``."""
    return db_path.with_name(f"{db_path.stem}-report.html")


def refuse_path(text: str, db_path: Path) -> str | None:
    """Why ``text`` cannot be the report's file (``None``: it can; it may exist, the dialog
    asks before replacing it): the rule every output of lim follows
    (:func:`lim.core.base.output_file.check_output`)."""
    if not text.strip():
        return "give a file name for the report"
    try:
        check_output(text, overwrite=True, protected=[db_path])
    except BadInput as exc:
        return clean(exc.message)
    return None


class ReportScreen(LimModal[str | None]):
    """Ask for the file, confirm a replacement, write the report; dismisses with its path
    (``None`` when nothing was written)."""

    DEFAULT_CSS = """
    ReportScreen #report-progress { margin-top: 1; }
    ReportScreen #report-status { margin-top: 1; height: auto; }
    """

    BINDINGS = [Binding("escape", "close", "Cancel / close", id="report.close")]

    class Progress(Message):
        def __init__(self, stage: str, done: int, total: int) -> None:
            super().__init__()
            self.stage, self.done, self.total = stage, done, total

    class Written(Message):
        def __init__(self, doc: dict | None = None, error: str | None = None,
                     cancelled: bool = False) -> None:
            super().__init__()
            self.doc, self.error, self.cancelled = doc, error, cancelled

    def __init__(self, default_path: str | Path) -> None:
        super().__init__()
        self.default_path = str(default_path)
        self.running = False
        self.written: str | None = None

    def compose(self) -> ComposeResult:
        with Dialog():
            yield Label("Write the campaign report: one HTML file, figures embedded, opens "
                        "offline", classes="question")
            yield Input(self.default_path, id="report-path")
            yield Checkbox("run the MPC scenarios on the newest MIMO model (slower)",
                           value=True, id="report-mpc", compact=True)
            yield ProgressBar(total=100, id="report-progress", show_eta=False)
            yield Static("Enter writes it; Esc closes", id="report-status")
            with Horizontal(classes="buttons"):
                yield Button("Write (Enter)", variant="primary", id="report-write")
                yield Button("Close (Esc)", id="report-close")

    @on(Input.Submitted, "#report-path")
    @on(Button.Pressed, "#report-write")
    def ask(self, event) -> None:
        event.stop()
        if self.running:
            return
        text = self.query_one("#report-path", Input).value.strip()
        why = refuse_path(text, self.lim.db_path)
        if why:
            self._status(f"[red]{escape(why)}[/]")
            return
        target = Path(text).expanduser()
        if not target.exists():
            self._start(target, overwrite=False)
            return

        def answered(replace: bool | None) -> None:
            if replace:
                self._start(target, overwrite=True)
            else:
                self.query_one(ProgressBar).update(total=100, progress=0)
                self._status(f"not written: {escape(clean(target))} exists and was kept; give "
                             "another file name")

        self.app.push_screen(ConfirmScreen(f"{clean(target)} exists.\n\nReplace it with the "
                                           "new report?", yes="Replace", no="Keep it"),
                             answered)

    @on(Button.Pressed, "#report-close")
    def _close_button(self, event) -> None:
        event.stop()
        self.action_close()

    def _status(self, text: str) -> None:
        self.query_one("#report-status", Static).update(text)

    def _start(self, target: Path, overwrite: bool) -> None:
        self.running = True
        self.query_one(ProgressBar).update(total=None, progress=0)
        self._status(f"writing {escape(clean(target))}… (Esc cancels)")
        self.write(target, overwrite, self.query_one("#report-mpc", Checkbox).value)

    @work(thread=True, exclusive=True, group="report")
    def write(self, target: Path, overwrite: bool, mpc: bool) -> None:
        worker = get_current_worker()

        def progress(stage: str, done: int, total: int) -> None:
            if worker.is_cancelled:
                raise ReportCancelled
            self.post_message(self.Progress(stage, done, total))

        try:
            # lazy: lim.core.report loads the whole method (about 1.7 s), in the worker
            from lim.core.report import write_report

            doc = write_report(self.lim.store, target, overwrite=overwrite, mpc=mpc,
                               progress=progress)
        except ReportCancelled:
            self.post_message(self.Written(cancelled=True))
            return
        except Exception as exc:  # shown in the dialog, never a traceback
            self.post_message(self.Written(error=clean(exc)))
            return
        self.post_message(self.Written(doc))

    def on_report_screen_progress(self, msg: Progress) -> None:
        self.query_one(ProgressBar).update(total=max(msg.total, 1), progress=msg.done)
        self._status(f"writing the report: {escape(clean(msg.stage))} ({msg.done}/{msg.total})"
                     "… (Esc cancels)")

    def on_report_screen_written(self, msg: Written) -> None:
        self.running = False
        if msg.cancelled:
            self.query_one(ProgressBar).update(total=1, progress=0)
            self._status("cancelled: no report written")
            return
        if msg.error:
            self.query_one(ProgressBar).update(total=1, progress=0)
            self._status(f"[red]report not written: {escape(msg.error)}[/]")
            return
        doc = msg.doc
        path = str(Path(doc["path"]).resolve())
        self.written = path
        self.query_one(ProgressBar).update(total=1, progress=1)
        mpc = "" if doc.get("mpc") else ", no MPC runs"
        text = (f"report written to {clean(path)}: {doc['bytes'] / 1e6:.2f} MB, "
                f"{doc['figures']} figures, {doc['trials']} trials{mpc}")
        self._status(f"[green]{escape(text)}[/]")
        self.app.notify(escape(text), timeout=8)

    def action_close(self) -> None:
        if self.running:
            for w in self.workers:
                if w.group == "report" and w.is_running:
                    w.cancel()
            self._status("cancelling…")
            return
        self.dismiss(self.written)
