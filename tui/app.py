"""The lim-tui application: owns the store, the reviewer and the navigation between screens.

The screens follow the paper's algorithm, one mode each: dynamics -> design and sweep ->
trials and review -> identification (merge, validate, export). The App holds the state the
screens share (the open store, the reviewer, the review session: the trials table's set and
the review's walk, :mod:`lim.tui.review_session`); the screens are views of it, reading it
through ``self.lim`` (:class:`lim.tui.screens.base.LimApi`). Long work runs in thread workers
(:mod:`lim.tui.services`) that use the App's one store: one connection per process, as
SQLite recommends, shared under the store's lock (a second connection in the same process
is never needed).
"""

from __future__ import annotations

from pathlib import Path

from textual.actions import SkipAction
from textual.app import App
from textual.binding import Binding
from textual.screen import ModalScreen
from textual.widgets import DataTable, Input, TextArea
from textual.worker import WorkerFailed

from lim.core.base.errors import BadInput, LimError
from lim.core.base.usertext import clean
from lim.core.plant import load_plant
from lim.core.plant.stored import plant_info_of
from lim.data.errors import (
    CorruptDatabase,
    DamagedRecord,
    DatabaseLocked,
    MissingDatabase,
    NewerSchema,
    NotADatabase,
)
from lim.data.store import Store
from lim.tui.commands import LimCommands
from lim.tui.markup import escape
from lim.tui.review_session import ReviewSession
from lim.tui.screens.error_screen import ErrorScreen
from lim.tui.screens.modals import ConfirmScreen
from lim.tui.sweeping import describe_default_campaign

UI_BUSY_TIMEOUT_S = 2.0
"""How long a decision waits for another process's write lock before it is reported as not
recorded (reads never wait: WAL). A batch holds the lock for one batch's insert, far less."""

SWEEP_GROUPS = ("sweep", "campaign")
"""Worker groups of the screens that run sweeps (cancelled before quitting)."""

QUIT_POLL_S = 0.05
QUIT_WAIT_S = 30.0
"""Quitting waits at most this long for a cancelled sweep's batch in flight (a batch of 64
600-s trials takes well under a second once the simulator is compiled)."""

LIVE_POLL_S = 1.0
"""How often the app asks the store whether another process changed the database [s]
(``PRAGMA data_version``: microseconds; the screens are read again only when it moved)."""

NAMED_CHANGES = 3
"""Decisions by other reviewers named in the notice (the rest are counted)."""

FATAL_STORE_ERRORS = (NotADatabase, NewerSchema, MissingDatabase, DamagedRecord, DatabaseLocked)
"""Store errors no screen can recover from (see :meth:`LimApp._handle_exception`)."""


def describe_others(events: list, unread: int = 0, hidden: frozenset = frozenset()) -> str:
    """``3 decisions by another reviewer since you opened this: trial 12 rejected by bob,
    ...`` (``unread``: more events not read one by one; ``hidden``: ids of events the
    analyst may not see yet, four eyes, named without their verdict)."""
    n = len(events) + unread
    named = []
    for e in events[-NAMED_CHANGES:][::-1]:
        what = ("decided (hidden until you decide: four eyes)" if e.id in hidden else
                {"approve": "approved", "reject": "rejected"}.get(e.verdict, "undone"))
        named.append(f"trial {e.trial_id} {what} by {clean(e.reviewer)}")
    more = f" and {n - len(named)} more" if n > len(named) else ""
    reviewers = {e.reviewer for e in events}
    who = "another reviewer" if len(reviewers) == 1 else "other reviewers"
    return (f"{n} decision{'s' if n != 1 else ''} by {who} since you opened this: "
            + ", ".join(named) + more)


def missing_folder(db_path: str | Path) -> Path | None:
    """The folder of ``db_path`` when it does not exist (nothing can be created there)."""
    folder = Path(db_path).expanduser().absolute().parent
    return None if folder.is_dir() else folder


# The screens are imported when first shown: lim-tui starts with the trials screen only.

def _home():
    # lazy: the trials screen is the first shown; imported with the app's start, not main's
    from lim.tui.screens.home_screen import HomeScreen

    return HomeScreen()


def _dynamics():
    # lazy: the dynamics screen and its plots (textual-plotext), on the first d
    from lim.tui.screens.dynamics_screen import DynamicsScreen

    return DynamicsScreen()


def _sweep():
    # lazy: the sweep screen and lim.core.study (SciPy, the simulator: 1 s), on the first s
    from lim.tui.screens.sweep_screen import SweepScreen

    return SweepScreen()


def _identify():
    # lazy: the identification screen and its plot (textual-plotext), on the first i
    from lim.tui.screens.identify_screen import IdentifyScreen

    return IdentifyScreen()


def _models():
    # lazy: the model board and its comparison and merge dialogs, on the first m
    from lim.tui.screens.model_board_screen import ModelBoardScreen

    return ModelBoardScreen()


def _mpc():
    # lazy: the MPC screen and its plots, on the first k
    from lim.tui.screens.mpc_screen import MpcScreen

    return MpcScreen()


SCREEN_TITLES = {
    "dynamics": "Dynamics",
    "sweep": "Design & sweep",
    "home": "Trials",
    "identify": "Identification",
    "models": "Models",
    "mpc": "MPC in closed loop",
}


class LimApp(App):
    """lim's terminal UI on one database."""

    CSS_PATH = "app.tcss"
    TITLE = "lim"
    COMMANDS = App.COMMANDS | {LimCommands}
    MODES = {"home": _home, "dynamics": _dynamics, "sweep": _sweep, "identify": _identify,
             "models": _models, "mpc": _mpc}
    BINDINGS = [
        Binding("question_mark,f1", "help", "Help", id="app.help"),
        # shown in the footer of the trials screen (the hub); active everywhere
        Binding("h", "goto('home')", "Trials", id="app.home", show=False),
        Binding("d", "goto('dynamics')", "Dynamics", id="app.dynamics", show=False),
        Binding("s", "goto('sweep')", "Sweep", id="app.sweep", show=False),
        Binding("i", "goto('identify')", "Identify", id="app.identify", show=False),
        Binding("m", "goto('models')", "Models", id="app.models", show=False),
        Binding("k", "goto('mpc')", "MPC", id="app.mpc", show=False),
        Binding("R", "report", "Write report", id="app.report", show=False),
        Binding("A", "agreement", "Four-eyes agreement", id="app.agreement", show=False),
        Binding("ctrl+t", "change_theme", "Theme", id="app.theme", show=False),
        Binding("q", "quit", "Quit", id="app.quit"),
        # q is typed into a text field: there the footer shows the key that quits
        Binding("ctrl+q", "quit('field')", "Quit", id="app.quit_from_field", priority=True),
        # a row table's Home/End go to its first/last row (Textual's scroll it sideways);
        # elsewhere (a text field) the key goes on to the focused widget
        Binding("home", "table_edge(0)", "First row", id="app.first_row", show=False,
                priority=True),
        Binding("end", "table_edge(-1)", "Last row", id="app.last_row", show=False,
                priority=True),
        # Esc leaves a screen's text field (its letters are the screen's keys again) where
        # the screen gives Esc no other use; a dialog's Esc stays its cancel
        Binding("escape", "leave_field", "Leave the field", id="app.leave_field",
                show=False),
    ]

    def __init__(self, db_path: str | Path, reviewer: str, *, offer_create: bool = True) -> None:
        super().__init__()
        self.db_path = Path(db_path)
        self.reviewer = reviewer
        self.offer_create = offer_create
        self.store: Store | None = None
        self.session: ReviewSession | None = None
        """The trials table's set and the review's walk through it (opened with the store)."""
        self._session_decisions: list[tuple[int, int]] = []
        """(trial id, decide event id) of this session's decisions, for undo."""
        self._plant = None
        self.plant_ref: str | None = None
        """How worker processes load :attr:`plant` (``None``: the built-in plant)."""
        self._plant_info = None
        self._trial_plants: dict = {}
        self.dynamics_cache: dict = {}
        """channel -> lim.core.study.dynamics.DynamicsResult, computed once per session."""
        self._review = None
        self._quitting = False
        self._styles_changed = 0
        """How often the stylesheet changed since the start (a theme change)."""
        self._styled_modes: dict[str, int] = {}
        """Mode -> :attr:`_styles_changed` when its screens were last styled."""
        self._switching: str | None = None
        self.sub_title = f"{clean(self.db_path)}  ·  reviewer {clean(reviewer)}"

    # -- start -----------------------------------------------------------------------------

    def on_mount(self) -> None:
        folder = missing_folder(self.db_path)
        if folder is not None:
            self.show_error(f"{self.db_path}: the folder {folder} does not exist; create it "
                            "first or choose another database file")
            return
        if not self.db_path.exists():
            if self.offer_create:
                self._offer_create()
            else:
                self.show_error(f"{self.db_path}: no such database")
            return
        if self.open_store():
            self.switch_mode("home")

    def open_store(self, create: bool = False) -> bool:
        """Open the store on the main thread; on a bad database show the error screen."""
        try:
            self.store = Store.open(self.db_path, create=create, busy_timeout_s=UI_BUSY_TIMEOUT_S)
        except LimError as exc:
            damaged = isinstance(exc, CorruptDatabase)
            self.show_error(str(exc), check_path=str(self.db_path) if damaged else None)
            return False
        self.session = ReviewSession(self.store, self.reviewer)
        self._watch_store()
        return True

    # -- live screens: another process's changes ---------------------------------------------

    live_poll_s = LIVE_POLL_S
    """The store's poll interval [s] (tests set it)."""

    def _watch_store(self) -> None:
        self._data_version = self.store.data_version()
        self._seen_event = self.store.last_decision_event()
        self._others: list = []
        """Decision events by other reviewers since the screen shown was opened."""
        self._others_screen = None
        self._hidden: frozenset = frozenset()
        """Of those, the ids hidden from the analyst until deciding (four eyes)."""
        self.set_interval(self.live_poll_s, self._poll_store)

    def _poll_store(self) -> None:
        """Another connection committed: read what changed in a thread, then redraw."""
        try:
            version = self.store.data_version()
        except LimError:  # closed or locked: the next poll tries again
            return
        if version == self._data_version:
            return
        self._data_version = version
        self.run_worker(self._read_changes, thread=True, group="live", exclusive=True,
                        exit_on_error=False)

    def _read_changes(self) -> None:
        events, total = self.store.decision_events_after(self._seen_event)
        seen = (events[-1].id if total <= len(events) and events
                else self.store.last_decision_event())
        self.call_from_thread(self._store_changed, events, total, seen,
                              self._hidden_events(events))

    def _hidden_events(self, events: list) -> frozenset:
        """Ids of ``events`` the reviewer may not see yet (a second reviewer's view of a
        four-eyes trial before deciding it)."""
        hidden: set[int] = set()
        for trial_id in {e.trial_id for e in events if e.reviewer != self.reviewer}:
            try:
                visible, n_hidden = self.store.decisions.history_for(trial_id, self.reviewer)
            except LimError:
                continue
            if n_hidden:
                shown = {v.id for v in visible}
                hidden |= {e.id for e in events if e.trial_id == trial_id and e.id not in shown}
        return frozenset(hidden)

    def _store_changed(self, events: list, total: int, seen: int,
                       hidden: frozenset = frozenset()) -> None:
        self._seen_event = max(self._seen_event, seen)
        screen = self.screen
        if hasattr(screen, "store_changed"):
            screen.store_changed()
        others = [e for e in events if e.reviewer != self.reviewer and e.event != "comment"]
        if not others:
            return
        if self._others_screen is not screen:
            self._others, self._others_screen, self._hidden = [], screen, frozenset()
        self._others.extend(others)
        self._hidden = self._hidden | hidden
        self.notify(escape(describe_others(self._others, total - len(events), self._hidden)),
                    title="changed by another process", timeout=8)


    def _offer_create(self) -> None:
        def answered(create: bool | None) -> None:
            if not create:
                self.exit(return_code=1, message=f"lim-tui: {self.db_path}: no database, "
                                                 "nothing created")
                return
            if self.open_store(create=True):
                self.switch_mode("home")
                self.action_default_campaign()

        self.push_screen(ConfirmScreen(
            f"{self.db_path} does not exist.\n\nCreate it and run the default campaign: "
            f"{describe_default_campaign(self.plant_info)}, screened and stored for you to "
            "review?", yes="Create", no="Quit"), answered)

    def show_error(self, message: str, check_path: str | None = None) -> None:
        self.push_screen(ErrorScreen(message, check_path))

    # -- styles: a mode's first open ----------------------------------------------------------

    def switch_mode(self, mode: str):
        """Switch to ``mode``, restyling its screens only when the stylesheet changed since
        they were styled.

        Textual restyles the whole app (every stylesheet source parsed again, every node
        restyled, twice) when a mode's screen is first shown, about 110 ms of the model
        board's first open, although nothing in the stylesheet changed: a new screen styles
        its widgets as they mount. A theme change still restyles the screens of every mode
        (the current ones at once, the others when next shown). Tested in
        tests/test_tui_app_fixes.py (every mode looks as with Textual's restyle).
        """
        styled = self._styled_modes.get(mode, self._styles_changed) == self._styles_changed
        self._switching = "styled" if styled else "restyle"
        try:
            return super().switch_mode(mode)
        finally:
            self._switching = None
            self._styled_modes[mode] = self._styles_changed

    def refresh_css(self, animate: bool = True) -> None:
        if self._switching == "styled":
            return  # a screen built, or restyled, since the styles last changed
        super().refresh_css(animate)
        if self._switching is None:  # the stylesheet changed: the other modes restyle
            self._styles_changed += 1
            self._styled_modes[self.current_mode] = self._styles_changed

    # -- quitting --------------------------------------------------------------------------

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "quit":
            # ctrl+q quits everywhere; the footer shows q, or ctrl+q where q is typed
            in_field = self.text_field_focused()
            return in_field if parameters == ("field",) else not in_field
        return True

    def action_table_edge(self, which: int) -> None:
        """Home/End on a table of rows: its first or last row (the screen's
        ``table_edge(table, which)`` when it pages rows in, as the trials table does)."""
        table = self.focused
        if not isinstance(table, DataTable) or table.cursor_type != "row" or not table.row_count:
            raise SkipAction()
        edge = getattr(self.screen, "table_edge", None)
        if edge is not None:
            edge(table, which)
            return
        table.move_cursor(row=0 if which == 0 else table.row_count - 1, animate=False)

    def action_leave_field(self) -> None:
        if not self.leave_field():
            raise SkipAction()

    def leave_field(self) -> bool:
        """Take the focus out of a screen's text field (not a dialog's); whether it did.
        A screen whose Esc cancels a run calls it when no run is going."""
        if not self.text_field_focused() or isinstance(self.screen, ModalScreen):
            return False
        self.screen.set_focus(None)
        return True

    def text_field_focused(self) -> bool:
        """Whether the focused widget takes typed letters (``q`` does not quit there)."""
        return isinstance(self.focused, (Input, TextArea))

    def running_sweeps(self) -> list:
        """The screens whose sweep worker is still running (each has ``cancel_sweep()``)."""
        return list(dict.fromkeys(
            w.node for w in self.workers
            if w.group in SWEEP_GROUPS and not w.is_finished and hasattr(w.node, "cancel_sweep")))

    async def action_quit(self, where: str | None = None) -> None:
        """Quit; while a sweep runs, ask first, then cancel it and quit once it stopped."""
        running = self.running_sweeps()
        if not running:
            self.exit()
            return
        if self._quitting:
            return
        if isinstance(self.screen, ConfirmScreen) and self.screen.id == "confirm-quit":
            return

        def answered(ok: bool | None) -> None:
            if ok:
                self._cancel_sweeps_and_quit()

        self.push_screen(ConfirmScreen(
            "A sweep is running: cancel it and quit?\n\nThe batches already stored are "
            "kept (a rerun of the same grid resumes); the batch in flight is dropped.",
            yes="Cancel sweep and quit", no="Keep sweeping", screen_id="confirm-quit"),
            answered)

    def _cancel_sweeps_and_quit(self) -> None:
        self._quitting = True
        for screen in self.running_sweeps():
            screen.cancel_sweep()
        self.notify("cancelling the sweep: quitting once the batch in flight is stopped…",
                    timeout=10)
        waited = [0.0]

        def poll() -> None:
            waited[0] += QUIT_POLL_S
            if not self.running_sweeps() or waited[0] >= QUIT_WAIT_S:
                self.exit()

        self.set_interval(QUIT_POLL_S, poll)

    # -- navigation ------------------------------------------------------------------------

    def action_goto(self, mode: str) -> None:
        if self.store is None:
            return
        if self.current_mode != mode:
            self.switch_mode(mode)

    def action_help(self) -> None:
        # lazy: the help imports every screen to read its keys; on the first ?
        from lim.tui.screens.help_screen import HelpScreen

        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen())

    def trials_screen(self):
        """The trials screen (the trials mode's first screen), once it was shown."""
        try:
            return self.get_screen_stack("home")[0]
        except (KeyError, IndexError):  # the trials mode not opened yet
            return None

    def show_trials(self, **filters) -> None:
        """Go to the trials table with ``filters`` (channel, verdict, decision, std, period_s)."""
        self.action_goto("home")
        home = self.trials_screen()
        if home is not None:
            while len(self.screen_stack) > 1:
                self.pop_screen()
            home.set_filters(**filters)

    def open_review(self, trial_id: int, ids: list[int] | None = None) -> None:
        """Push the review of ``trial_id``; n/p walk ``ids``, else the trials table's whole
        filtered, sorted set (:class:`lim.tui.review_session.ReviewSession`)."""
        # lazy: the review screen and its plots (about 45 ms), on the first trial opened
        from lim.tui.screens.review_screen import ReviewScreen

        self.action_goto("home")
        self.session.open(trial_id, ids)
        self._review = ReviewScreen()
        self.push_screen(self._review)

    def last_reviewed_id(self) -> int | None:
        """The trial the review screen showed last, once, when the trials table comes back
        into view after it (its cursor goes there); ``None`` otherwise."""
        review, self._review = self._review, None
        if review is None or review in self.screen_stack:  # still open
            self._review = review
            return None
        return self.session.trial_id

    def action_next_pending(self) -> None:
        """Review the next trial without a decision (from the start of the database)."""
        if self.store is None:
            return
        on_table = self.screen is self.trials_screen()
        if on_table and self._next_pending_in_table():
            return
        channel = self.session.filters["channel"] if on_table else None
        next_id = self.store.trials.next_pending(channel=channel)
        if next_id is None:
            where = f" in channel {channel}" if channel else ""
            self.notify(f"no pending trial{where}: every trial has a decision", timeout=3)
            return
        # from the table: its whole set is walked (the trial may lie outside its filter)
        self.open_review(next_id, None if on_table else [next_id])

    def _next_pending_in_table(self) -> bool:
        """``j`` on the trials table: review the first pending trial at or after the cursor
        in the table's order (filtered and sorted), wrapping to its start; whether one was
        found."""
        next_id, wrapped = self.session.first_pending_in_table(self.screen.cursor_trial_id())
        if next_id is None:
            return False
        self.open_review(next_id)
        if wrapped:
            self.notify("no pending trial after the cursor: from the start of the list",
                        timeout=4)
        return True

    def action_report(self) -> None:
        """Write the campaign report (asks for the file, and before replacing one)."""
        if self.store is None:
            return
        # lazy: the report dialog (lim.core.report loads in its worker); on the first R
        from lim.tui.screens.report_screen import ReportScreen, default_report_path

        if not isinstance(self.screen, ReportScreen):
            self.push_screen(ReportScreen(default_report_path(self.db_path)))

    def action_agreement(self) -> None:
        """The four-eyes agreement and the disagreement queue."""
        if self.store is None:
            return
        # lazy: the agreement screen, on the first A
        from lim.tui.screens.agreement_screen import AgreementScreen

        if not isinstance(self.screen, AgreementScreen):
            self.push_screen(AgreementScreen())

    def action_default_campaign(self) -> None:
        if self.store is None:
            return
        # lazy: the campaign dialog and the sweep it runs (SciPy, the simulator: about 1 s)
        from lim.tui.screens.campaign_screen import CampaignScreen

        self.push_screen(CampaignScreen())

    # -- decisions (written at once, remembered for undo) -----------------------------------

    def decide(self, trial_id: int, verdict: str, comment: str | None = None) -> bool:
        """Record ``verdict`` ("approve" or "reject") on ``trial_id`` by the reviewer.

        Returns whether it was written; a store error (e.g. the database locked by another
        process past the busy timeout) is shown, never raised into the event loop.
        """
        try:
            event = self.store.decisions.decide(trial_id, verdict, reviewer=self.reviewer,
                                                comment=comment)
        except LimError as exc:
            self.notify(f"decision not recorded: {escape(clean(exc))}", severity="error", timeout=8)
            return False
        self._session_decisions.append((trial_id, event.id))
        return True

    def undo_last(self) -> int | None:
        """Undo this session's last decision that still stands; returns its trial id.

        A decision someone else made on the trial since (another reviewer, lim-core decide)
        is never cancelled: that session decision is skipped, with a notice.
        """
        while self._session_decisions:
            trial_id, event_id = self._session_decisions.pop()
            try:
                self.store.decisions.undo(trial_id, reviewer=self.reviewer, event_id=event_id)
            except BadInput as exc:  # superseded or already undone elsewhere
                self.notify(f"not undone: {escape(clean(exc))}", severity="warning", timeout=6)
                continue
            except LimError as exc:
                self._session_decisions.append((trial_id, event_id))
                self.notify(f"undo not recorded: {escape(clean(exc))}", severity="error", timeout=8)
                return None
            return trial_id
        return None

    def comment(self, trial_id: int, text: str) -> bool:
        """A comment-only event on ``trial_id``; returns whether it was written."""
        try:
            self.store.decisions.comment(trial_id, self.reviewer, text)
        except LimError as exc:
            self.notify(f"comment not recorded: {escape(clean(exc))}", severity="error", timeout=8)
            return False
        return True

    # -- plants ------------------------------------------------------------------------------

    @property
    def plant(self):
        """The plant this database works on: the one whose trials it holds (loaded by the
        reference stored with it), else the built-in plant. Loaded once."""
        if self._plant is None:
            ref = None
            if self.store is not None:
                plants = [p for p in self.store.plants.list() if p["trials"] and p["ref"]]
                ref = plants[0]["ref"] if len(plants) == 1 else None
            self._plant = load_plant(ref)
            self.plant_ref = None if ref in (None, "default") else ref
        return self._plant

    @property
    def plant_info(self):
        """:meth:`plant`'s declaration (cached with it)."""
        if self._plant_info is None:
            self._plant_info = self.plant.info()
        return self._plant_info

    def trial_plant(self, trial):
        """The declaration of a stored trial's plant (names, units, speed, limits)."""
        key = (trial.plant_hash, trial.plant_name)
        if key not in self._trial_plants:
            self._trial_plants[key] = plant_info_of(self.store, trial.plant_hash,
                                                    trial.plant_name,
                                                    trial.result.du.shape[1])
        return self._trial_plants[key]

    def on_unmount(self) -> None:
        for screen in self.running_sweeps():  # never let a sweep run on without its UI
            screen.cancel_sweep()
        if self.store is not None:
            self.store.close()

    def _handle_exception(self, error: Exception) -> None:
        """A store error no screen caught (the database damaged, or locked by another
        process, while in use): the store's one line and its exit code (2 for a damaged or
        newer database, 1 for a lock or one damaged record), as ``lim-core`` reports it,
        not a traceback. Every decision was committed as it was made, so nothing is lost.
        Any other error is Textual's to report (a traceback: a bug).

        Textual's one private lim-tui overrides: Textual has no public hook for an error no
        handler caught, and every screen reads the store (tests/test_tui_structure.py).
        """
        cause = error.error if isinstance(error, WorkerFailed) else error
        if not isinstance(cause, FATAL_STORE_ERRORS):
            super()._handle_exception(error)
            return
        code = 2 if isinstance(cause, BadInput) else 1
        text = clean(cause)
        if str(self.db_path) not in text:
            text = f"{self.db_path}: {text}"
        advice = ("another process held the database too long; start lim-tui again"
                  if isinstance(cause, DatabaseLocked) else
                  "lim-core check --full lists what is damaged")
        self.exit(return_code=code, message=f"lim-tui: {text} (every decision made before "
                                            f"this was stored; {advice})")
