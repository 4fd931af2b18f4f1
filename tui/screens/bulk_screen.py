"""Decisions at scale and re-screening from the trials screen (keys B, U and C).

- **B**: approve or reject every trial of the current filter, after a modal that states the
  count and how many each verdict would set against the screening; recorded as one group
  (one decision per trial, one transaction).
- **U**: undo the reviewer's last group, after confirmation (decisions made since on its
  trials are kept, and counted).
- **C** (and the command palette): re-screen the trials of the current filter with a
  criteria file, as a new screening version; decisions are not touched.

Before a bulk decision or a re-screen a backup of the database is written beside it
(``<name>-backup-<UTC time>.db``, :meth:`lim.data.Store.backup`) and its path is shown.
The backup and the writing run in a thread worker; results come back to the screen through
``call_from_thread``.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.widgets import Button, Input, Label, Static
from textual.worker import get_current_worker

from lim.core.base.errors import LimError
from lim.core.base.usertext import clean
from lim.tui.markup import escape
from lim.tui.screens.base import LimModal
from lim.tui.screens.modals import CommentScreen, ConfirmScreen
from lim.tui.widgets.dialog import Dialog
from lim.tui.wording import field_message


def backup_path(db_path: str | Path, now: datetime | None = None) -> Path:
    """``<db folder>/<db stem>-backup-YYYYmmddTHHMMSSZ.db`` (UTC), beside the database; a
    suffix ``-2``, ``-3`` ... when that name exists."""
    db = Path(db_path)
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%dT%H%M%SZ")
    path = db.with_name(f"{db.stem}-backup-{stamp}.db")
    k = 2
    while path.exists():
        path = db.with_name(f"{db.stem}-backup-{stamp}-{k}.db")
        k += 1
    return path


# --------------------------------------------------------------------- modals

def _these(count: int, description: str, every: str = "") -> str:
    """``all 40 trials`` or ``the 12 trials (channel n, pending)`` (markup-safe)."""
    if description == "all trials":
        return f"all {count} trials"
    return f"{every or 'the '}{count} trials ({escape(clean(description))})"


class BulkDecisionScreen(LimModal[str | None]):
    """Approve or reject every trial of a selection; dismisses with the verdict or None."""

    BINDINGS = [
        Binding("a", "answer('approve')", "Approve all", id="bulk.approve"),
        Binding("r", "answer('reject')", "Reject all", id="bulk.reject"),
        Binding("escape,n", "answer(None)", "Cancel", id="bulk.cancel"),
    ]

    def __init__(self, description: str, count: int, against: dict[str, int]) -> None:
        super().__init__()
        self.description, self.count, self.against = description, count, against

    def compose(self) -> ComposeResult:
        a, r = self.against["approve"], self.against["reject"]
        text = (f"Decide {_these(self.count, self.description, 'all ')}?\n\n"
                f"Approve all: {a} of them against the screening (failed it).\n"
                f"Reject all: {r} of them against the screening (passed it).\n\n"
                "One decision per trial, recorded together; U undoes the group. A backup of "
                "the database is written first.")
        with Dialog():
            yield Label(text, classes="question", id="bulk-question")
            with Horizontal(classes="buttons"):
                yield Button(f"Approve {self.count} (a)", variant="success", id="approve")
                yield Button(f"Reject {self.count} (r)", variant="error", id="reject")
                yield Button("Cancel (Esc)", id="cancel")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(None if event.button.id == "cancel" else event.button.id)

    def action_answer(self, verdict: str | None) -> None:
        self.dismiss(verdict)


class RescreenScreen(LimModal[object]):
    """Ask for a criteria file; dismisses with a checked RescreenJob, or None."""

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="rescreen.cancel")]

    def __init__(self, description: str, count: int) -> None:
        super().__init__()
        self.description, self.count = description, count

    def compose(self) -> ComposeResult:
        with Dialog():
            yield Label(f"Re-screen {_these(self.count, self.description)} with a criteria "
                        "file (TOML, "
                        "merged onto the plant's criteria). Their verdicts become a new "
                        "screening version; decisions are not touched. A backup of the "
                        "database is written first.", classes="question")
            yield Input(placeholder="criteria file, Enter to re-screen", id="criteria-path")
            yield Static("", id="rescreen-error")
            with Horizontal(classes="buttons"):
                yield Button("Re-screen (Enter)", variant="primary", id="go")
                yield Button("Cancel (Esc)", id="cancel")

    def on_mount(self) -> None:
        self.query_one(Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self._check(event.value)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        if event.button.id == "go":
            self._check(self.query_one(Input).value)
        else:
            self.dismiss(None)

    def _check(self, text: str) -> None:
        """Load and check the file (fast); a bad one is said here, the dialog stays."""
        # lazy: lim.data.rescreening loads lim.core's screening (about 0.2 s), on the first C
        from lim.data.rescreening import prepare_rescreen

        where, description = self.lim.session.selection()
        path = text.strip()
        try:
            if not path:
                raise LimError("give the path of a criteria file")
            job = prepare_rescreen(self.lim.store, str(Path(path).expanduser()), where,
                                   f"{path} on {description}")
        except LimError as exc:
            self.query_one("#rescreen-error", Static).update(
                f"[b red]{escape(field_message(exc))}[/]")
            return
        self.dismiss(job)

    def action_cancel(self) -> None:
        self.dismiss(None)


# --------------------------------------------------------------------- actions

def start_bulk_decision(home) -> None:
    """B: the modal with the counts, then backup and the group in a worker."""
    app, lim = home.app, home.lim
    if not lim.session.total:
        app.notify("no trials in this filter: nothing to decide", severity="warning", timeout=4)
        return
    where, description = lim.session.selection()
    try:
        approve = lim.store.decisions.group_preview(where, "approve")
        reject = lim.store.decisions.group_preview(where, "reject")
    except LimError as exc:
        app.notify(f"nothing to decide: {escape(clean(exc))}", severity="warning", timeout=5)
        return
    against = {"approve": approve.against_screening, "reject": reject.against_screening}

    def answered(verdict: str | None) -> None:
        if verdict is None:
            app.notify("bulk decision cancelled: nothing recorded", timeout=3)
            return
        word = {"approve": "Approve", "reject": "Reject"}[verdict]
        app.push_screen(CommentScreen(
            f"{word} {approve.count} trials: why? (stored with each decision)",
            placeholder="reason (optional), Enter to decide, Esc to cancel"),
            lambda reason: reasoned(verdict, reason))

    def reasoned(verdict: str, reason: str | None) -> None:
        if reason is None:
            app.notify("bulk decision cancelled: nothing recorded", timeout=3)
            return
        app.run_worker(lambda: _bulk_worker(home, where, description, verdict, reason or None),
                       thread=True, exclusive=True, group="bulk", name="bulk decision")

    app.push_screen(BulkDecisionScreen(description, approve.count, against), answered)


def _backup_first(home, what: str):
    """The backup written before a bulk change (in a worker thread); ``None`` when it failed,
    said to the analyst ("backup failed, nothing WHAT")."""
    app, lim = home.app, home.lim
    try:
        return lim.store.backup(backup_path(lim.db_path))
    except LimError as exc:
        app.call_from_thread(app.notify, f"backup failed, nothing {what}: "
                                         f"{escape(clean(exc))}", severity="error", timeout=10)
        return None


def _bulk_worker(home, where, description: str, verdict: str,
                 reason: str | None = None) -> None:
    app, lim = home.app, home.lim
    path = _backup_first(home, "decided")
    if path is None:
        return
    try:
        group = lim.store.decisions.decide_group(where, verdict, lim.reviewer, reason,
                                                 description=description)
    except LimError as exc:
        app.call_from_thread(app.notify, f"bulk decision not recorded: {escape(clean(exc))} "
                                         f"(backup {escape(str(path))})", severity="error",
                             timeout=10)
        return
    done = {"approve": "approved", "reject": "rejected"}[verdict]
    message = (f"group {group.id}: {done} {group.count} trials ({group.against_screening} "
               f"against the screening); U undoes it. Backup written to {escape(str(path))}")
    app.call_from_thread(_finished, home, message)


def _finished(home, message: str, severity: str = "information") -> None:
    home.app.notify(message, severity=severity, timeout=12)
    home.reload(keep_cursor=True)
    home.query_one("#table-status").update(message)


def start_undo_group(home) -> None:
    """U: confirm, then undo the reviewer's last group."""
    app, lim = home.app, home.lim
    group = lim.store.decisions.last_group(lim.reviewer)
    if group is None:
        app.notify(f"no decision group of {escape(clean(lim.reviewer))} to undo", timeout=4)
        return

    def answered(yes: bool | None) -> None:
        if not yes:
            return
        try:
            result = lim.store.decisions.undo_group(group.id, lim.reviewer)
        except LimError as exc:
            app.notify(f"group {group.id} not undone: {escape(clean(exc))}",
                       severity="warning", timeout=8)
            return
        skipped = (f"; {result.skipped} kept, decided again since" if result.skipped else "")
        # after the trials screen has resumed (it reloads then)
        home.call_after_refresh(_finished, home, f"group {group.id} undone: {result.undone} "
                                                 f"decisions taken back{skipped}")

    app.push_screen(ConfirmScreen(
        f"Undo group {group.id}: {group.verdict} of {group.count} trials "
        f"({clean(group.description or '')}) at {group.at}?\n\nDecisions made on "
        "these trials since are kept.", yes="Undo", no="Keep"), answered)


def start_rescreen(home) -> None:
    """C: the criteria-file modal, then backup and the re-screening in a worker."""
    app, lim = home.app, home.lim
    where, description = lim.session.selection()
    count = lim.store.trials.count(where=where) if lim.session.total else 0
    if not count:
        app.notify("no trials to re-screen in this filter", severity="warning", timeout=4)
        return

    def answered(job) -> None:
        if job is None:
            return
        app.run_worker(lambda: _rescreen_worker(home, job), thread=True, exclusive=True,
                       group="rescreen", name="re-screening")

    app.push_screen(RescreenScreen(description, count), answered)


def _rescreen_worker(home, job) -> None:
    # lazy: lim.data.rescreening loads lim.core's screening (about 0.2 s), in the worker
    from lim.data.rescreening import run_rescreen

    app, lim = home.app, home.lim
    worker = get_current_worker()
    path = _backup_first(home, "re-screened")
    if path is None:
        return
    app.call_from_thread(app.notify, f"re-screening {job.count} trials; backup written to "
                                     f"{escape(str(path))}", timeout=6)

    def progress(done: int, total: int) -> None:
        app.call_from_thread(home.query_one("#table-status").update,
                             f"re-screening: {done} of {total} trials")

    try:
        doc = run_rescreen(lim.store, job, progress=progress,
                           cancelled=lambda: worker.is_cancelled)
    except LimError as exc:
        app.call_from_thread(app.notify, f"re-screening stopped, the previous screening stays "
                                         f"current: {escape(clean(exc))}", severity="error",
                             timeout=10)
        return
    if doc["cancelled"]:
        app.call_from_thread(_finished, home, "re-screening cancelled: the previous screening "
                                              "stays current")
        return
    s = doc["screening"]
    app.call_from_thread(_finished, home, (
        f"screening {s['id']}: {doc['trials']} trials re-screened, {doc['changed']} changed "
        f"verdict ({len(doc['now_pass'])} now pass, {len(doc['now_fail'])} now fail); "
        f"decisions untouched. Backup written to {escape(str(path))}"))
