"""Home: counts per channel and the table of trials, filtered, sorted, loaded page by page.

A 10,000-trial database must open at once, so the table holds only the pages fetched so
far (:data:`lim.tui.review_session.PAGE` rows each, sorted and filtered in SQL); the next
page is fetched when the cursor or the scroll position nears the end of what is loaded. The
set, its filters and order are the app's review session
(:class:`lim.tui.review_session.ReviewSession`): a review opened here walks all of it.
"""

from __future__ import annotations

from textual import on
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.widgets import DataTable, Header, Label, Select, Static

from lim.tui.review_session import ReviewSession
from lim.tui.screens.base import LimScreen
from lim.tui.screens.bulk_screen import start_bulk_decision, start_rescreen, start_undo_group
from lim.tui.widgets.channel_counts import ChannelCounts
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.widgets.trial_table import TRIAL_COLUMNS, trial_row

VERDICT_OPTIONS = [("any verdict", None), ("passed", "passed"), ("failed", "failed"),
                   ("verdict changed", "changed")]
"""``changed``: trials whose pass/fail verdict the latest re-screening flipped."""
DECISION_OPTIONS = [("any decision", None), ("pending", "pending"), ("approved", "approve"),
                    ("rejected", "reject")]

HEADER_SORT = {"failed": "failed_criteria"}
"""Table column keys whose store column has another name."""

SORT_LABELS = {**{HEADER_SORT.get(key, key): label for key, label, _w in TRIAL_COLUMNS},
               "decided_at": "decision time"}
"""The sort key as the analyst reads it: the table's column header, never the store's name."""

SELECTS = {"f-channel": "channel", "f-verdict": "verdict", "f-decision": "decision"}
"""The filter fields and the session's filters they set."""

NEAR_END_ROWS = 20
"""The next page is read when the cursor comes this close to the last row loaded."""


class HomeScreen(LimScreen):
    """The trials of the database: Enter reviews the selected one, j the next pending one."""

    DEFAULT_CSS = """
    HomeScreen #filters {
        height: 1;
        padding: 0 1;
    }

    HomeScreen #filters Select {
        width: 20;
        margin-right: 1;
    }

    HomeScreen #f-cell {
        color: $accent;
        padding-left: 1;
    }

    HomeScreen #trials {
        height: 1fr;
    }

    HomeScreen #table-status {
        height: 1;
        color: $text-muted;
        padding: 0 1;
    }
    """

    BINDINGS = [
        Binding("enter", "review", "Review", id="home.review", show=False),
        Binding("j", "app.next_pending", "Next pending", id="home.next_pending"),
        Binding("o", "cycle_sort", "Sort", id="home.sort"),
        Binding("O", "reverse_sort", "Reverse", id="home.reverse", show=False),
        Binding("x", "clear_filters", "Clear filters", id="home.clear"),
        Binding("f5", "reload", "Reload", id="home.reload", show=False),
        Binding("d", "app.goto('dynamics')", "Dynamics", id="home.dynamics"),
        Binding("s", "app.goto('sweep')", "Sweep", id="home.sweep"),
        Binding("i", "app.goto('identify')", "Identify", id="home.identify"),
        Binding("B", "bulk_decide", "Decide all in filter", id="home.bulk", show=False),
        Binding("U", "undo_group", "Undo last group", id="home.undo_group", show=False),
        Binding("C", "rescreen", "Re-screen with criteria", id="home.rescreen", show=False),
    ]

    @property
    def session(self) -> ReviewSession:
        """The set the table shows (the app's: a review walks the same)."""
        return self.lim.session

    def compose(self) -> ComposeResult:
        yield Header()
        yield ChannelCounts(id="counts")
        with Horizontal(id="filters"):
            store = self.lim.store
            channels = store.trials.channels() if store else []
            self._channels = channels
            yield Select([("all channels", None), *((c, c) for c in channels)], value=None,
                         allow_blank=False, id="f-channel", compact=True)
            yield Select(VERDICT_OPTIONS, value=None, allow_blank=False, id="f-verdict",
                         compact=True)
            yield Select(DECISION_OPTIONS, value=None, allow_blank=False, id="f-decision",
                         compact=True)
            yield Label("", id="f-cell")
        yield DataTable(id="trials", cursor_type="row", zebra_stripes=True)
        yield Static("", id="table-status")
        yield LimFooter()

    def on_mount(self) -> None:
        table = self.query_one("#trials", DataTable)
        for key, label, width in TRIAL_COLUMNS:
            table.add_column(label, key=key, width=width)
        self.watch(table, "scroll_y", self._maybe_fetch_on_scroll, init=False)
        self.reload()
        table.focus()

    def on_screen_resume(self) -> None:
        # back from a review: decisions may have changed; the cursor goes to the trial
        # reviewed last (where the analyst left off), else stays where it was
        self.reload(keep_cursor=True)
        reviewed = self.lim.last_reviewed_id()
        if reviewed is not None:
            self.move_to_trial(reviewed)
            self.query_one("#trials", DataTable).focus()

    def move_to_trial(self, trial_id: int) -> bool:
        """Put the cursor on ``trial_id``'s row, fetching pages up to it; whether it is in
        the table (it may be filtered out)."""
        table = self.query_one("#trials", DataTable)
        key = str(trial_id)
        while key not in table.rows and not self.session.exhausted:
            self.fetch_page()
        if key not in table.rows:
            return False
        table.move_cursor(row=table.get_row_index(key), animate=False)
        return True

    # -- data ------------------------------------------------------------------------------

    def reload(self, keep_cursor: bool = False) -> None:
        """Counts and the first page(s) again, from the database (main thread, a few ms)."""
        store = self.lim.store
        if store is None:
            return
        table = self.query_one("#trials", DataTable)
        row = table.cursor_row if keep_cursor else 0
        self.query_one(ChannelCounts).update_counts(store.trials.count_by_channel())
        self._update_channel_options()
        self._read_screening()
        self.session.restart()
        table.clear()
        while self.session.loaded <= row and not self.session.exhausted:
            self.fetch_page()
        if keep_cursor and table.row_count:
            table.move_cursor(row=min(row, table.row_count - 1), animate=False)
        self._show_status()

    def store_changed(self) -> None:
        """Another process changed the database: counts, filter options and rows again."""
        self.reload(keep_cursor=True)

    def _update_channel_options(self) -> None:
        """The channel filter offers the channels stored now (``both`` appears once a
        combined trial is stored, without a restart)."""
        channels = self.lim.store.trials.channels()
        chosen = self.session.filters["channel"]
        if chosen is not None and chosen not in channels:  # kept while it is the filter
            channels.append(chosen)
        if channels == self._channels:
            return
        self._channels = channels
        select = self.query_one("#f-channel", Select)
        with self.prevent(Select.Changed):
            select.set_options([("all channels", None), *((c, c) for c in channels)])
            select.value = chosen

    _channels: list | None = None

    def fetch_page(self) -> None:
        """Append the session's next page of rows to the table."""
        table = self.query_one("#trials", DataTable)
        for r in self.session.next_page():
            table.add_row(*trial_row(r, self.lim.reviewer), key=str(r["id"]))
        self._show_status()

    def _show_status(self) -> None:
        s = self.session
        arrow = "descending" if s.descending else "ascending"
        label = SORT_LABELS.get(s.order_by, s.order_by.replace("_", " "))
        self.query_one("#table-status", Static).update(
            f"{s.loaded} of {s.total} trials{self._screening} · sorted by "
            f"{label} {arrow} · Enter reviews the trial under the cursor")
        cell = s.cell_words()
        self.query_one("#f-cell", Label).update(("cell: " + cell) if cell else "")

    _screening: str = ""
    """`` · screening 2 (312 changed)`` once the trials were re-screened, else empty."""

    def _read_screening(self) -> None:
        current = self.lim.store.screenings.current()
        self._screening = ("" if current is None else
                           f" · screening {current['id']} ({current['changed']} changed)")

    def _maybe_fetch_on_scroll(self, _old: float, _new: float) -> None:
        table = self.query_one("#trials", DataTable)
        if (not self.session.exhausted
                and table.scroll_y >= table.max_scroll_y - table.size.height):
            self.fetch_page()

    @on(DataTable.RowHighlighted, "#trials")
    def _near_end(self, event: DataTable.RowHighlighted) -> None:
        if (not self.session.exhausted
                and event.cursor_row >= self.session.loaded - NEAR_END_ROWS):
            self.fetch_page()

    # -- filters and sorting ---------------------------------------------------------------

    def set_filters(self, **filters) -> None:
        """Set some filters (others cleared): channel, verdict, decision, std, period_s."""
        self.session.set_filters(**filters)
        self._sync_selects()
        self.reload()

    def _sync_selects(self) -> None:
        with self.prevent(Select.Changed):
            for select_id, name in SELECTS.items():
                self.query_one(f"#{select_id}", Select).value = self.session.filters[name]

    @on(Select.Changed)
    def _filter_changed(self, event: Select.Changed) -> None:
        value = None if event.value is Select.BLANK else event.value
        if self.session.set_filter(SELECTS[event.select.id], value):
            self.reload()
        # back to the table: the next Enter opens a trial, not this filter again
        self.query_one("#trials", DataTable).focus()

    def action_clear_filters(self) -> None:
        self.set_filters()

    def action_cycle_sort(self) -> None:
        self.session.cycle_sort()
        self.reload()

    def action_reverse_sort(self) -> None:
        self.session.descending = not self.session.descending
        self.reload()

    @on(DataTable.HeaderSelected, "#trials")
    def _sort_by_header(self, event: DataTable.HeaderSelected) -> None:
        key = event.column_key.value
        if self.session.sort_by(HEADER_SORT.get(key, key)):
            self.reload()

    def action_reload(self) -> None:
        self.reload(keep_cursor=True)

    # -- decisions at scale, re-screening (lim.tui.screens.bulk_screen) ---------------------

    def action_bulk_decide(self) -> None:
        start_bulk_decision(self)

    def action_undo_group(self) -> None:
        start_undo_group(self)

    def action_rescreen(self) -> None:
        start_rescreen(self)

    # -- review ----------------------------------------------------------------------------

    def loaded_ids(self) -> list[int]:
        """The ids of the rows loaded into the table, in its order."""
        table = self.query_one("#trials", DataTable)
        return [int(k.value) for k in table.rows]

    @on(DataTable.RowSelected, "#trials")
    def _selected(self, event: DataTable.RowSelected) -> None:
        self.lim.open_review(int(event.row_key.value))

    def table_edge(self, table: DataTable, which: int) -> None:
        """Home/End: the first row, or the last of the whole set (every page read in)."""
        if which != 0:
            while not self.session.exhausted:
                self.fetch_page()
        table.move_cursor(row=0 if which == 0 else table.row_count - 1, animate=False)

    def cursor_trial_id(self) -> int | None:
        """The trial under the table's cursor (``None``: the table is empty)."""
        table = self.query_one("#trials", DataTable)
        if not table.row_count:
            return None
        return int(table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value)

    def action_review(self) -> None:
        table = self.query_one("#trials", DataTable)
        if table.row_count:
            key = table.coordinate_to_cell_key(table.cursor_coordinate).row_key
            self.lim.open_review(int(key.value))
