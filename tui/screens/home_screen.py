"""Home: counts per channel and the table of trials, filtered, sorted, loaded page by page.

A 10,000-trial database must open at once, so the table holds only the pages fetched so
far (:data:`PAGE` rows each, sorted and filtered in SQL); the next page is fetched when the
cursor or the scroll position nears the end of what is loaded.
"""

from __future__ import annotations

from textual import on
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.screen import Screen
from textual.widgets import DataTable, Header, Label, Select, Static

from lim.tui.widgets.channel_counts import ChannelCounts
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.widgets.trial_table import TRIAL_COLUMNS, trial_row

PAGE = 200
"""Rows fetched per query; a page of 200 takes a few ms on 10,000 trials."""

VERDICT_OPTIONS = [("any verdict", None), ("passed", "passed"), ("failed", "failed"),
                   ("verdict changed", "changed")]
"""``changed``: trials whose pass/fail verdict the latest re-screening flipped."""
DECISION_OPTIONS = [("any decision", None), ("pending", "pending"), ("approved", "approve"),
                    ("rejected", "reject")]
SORT_KEYS = ["id", "channel", "std", "period_s", "seed", "passed", "failed_criteria",
             "decision", "reviewer", "decided_at"]
"""Columns the store sorts by (lim.data.trials.ORDER_COLUMNS shown in the table)."""

HEADER_SORT = {"failed": "failed_criteria"}
"""Table column keys whose store column has another name."""

SORT_LABELS = {**{HEADER_SORT.get(key, key): label for key, label, _w in TRIAL_COLUMNS},
               "decided_at": "decision time"}
"""The sort key as the analyst reads it: the table's column header, never the store's name."""


class HomeScreen(Screen):
    """The trials of the database: Enter reviews the selected one, j the next pending one."""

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

    def __init__(self) -> None:
        super().__init__()
        self.filters: dict = {"channel": None, "verdict": None, "decision": None,
                              "std": None, "period_s": None}
        self.order_by = "id"
        self.descending = False
        self.loaded = 0
        self.total = 0
        self._exhausted = False
        self._cell_cache: list[dict] | None = None

    def compose(self) -> ComposeResult:
        yield Header()
        yield ChannelCounts(id="counts")
        with Horizontal(id="filters"):
            channels = self.app.store.trials.channels() if self.app.store else []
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
        reviewed = self.app.last_reviewed_id()
        if reviewed is not None:
            self.move_to_trial(reviewed)
            self.query_one("#trials", DataTable).focus()

    def move_to_trial(self, trial_id: int) -> bool:
        """Put the cursor on ``trial_id``'s row, fetching pages up to it; whether it is in
        the table (it may be filtered out)."""
        table = self.query_one("#trials", DataTable)
        key = str(trial_id)
        while key not in table.rows and not self._exhausted:
            self.fetch_page()
        if key not in table.rows:
            return False
        table.move_cursor(row=table.get_row_index(key), animate=False)
        return True

    # -- data ------------------------------------------------------------------------------

    def query_args(self) -> dict:
        """Filters the store applies in SQL: channel, passed, decision."""
        f = self.filters
        passed = {"passed": True, "failed": False}.get(f["verdict"])
        args = {"channel": f["channel"], "passed": passed, "decision": f["decision"]}
        if f["verdict"] == "changed":
            from lim.data.trial_filter import TrialFilter

            args["where"] = TrialFilter(changed=True)
        return args

    @property
    def cell_filter(self) -> bool:
        return self.filters["std"] is not None or self.filters["period_s"] is not None

    def _cell_rows(self) -> list[dict]:
        # The store filters by channel/verdict/decision only; a sweep cell (std, period) is
        # selected here from the channel's rows (10,000 rows: tens of ms, only on demand).
        f = self.filters
        rows = self.app.store.trials.list(**self.query_args(), order_by=self._order())
        return [r for r in rows
                if (f["std"] is None or _same(r["std"], f["std"]))
                and (f["period_s"] is None or _same(r["period_s"], f["period_s"]))]

    def _order(self) -> str:
        return ("-" if self.descending else "") + self.order_by

    def reload(self, keep_cursor: bool = False) -> None:
        """Counts and the first page(s) again, from the database (main thread, a few ms)."""
        store = self.app.store
        if store is None:
            return
        table = self.query_one("#trials", DataTable)
        row = table.cursor_row if keep_cursor else 0
        self.query_one(ChannelCounts).update_counts(store.trials.count_by_channel())
        self._read_screening()
        self._cell_cache = self._cell_rows() if self.cell_filter else None
        self.total = (len(self._cell_cache) if self._cell_cache is not None
                      else store.trials.count(**self.query_args()))
        table.clear()
        self.loaded = 0
        self._exhausted = False
        while self.loaded <= row and not self._exhausted:
            self.fetch_page()
        if keep_cursor and table.row_count:
            table.move_cursor(row=min(row, table.row_count - 1), animate=False)
        self._show_status()

    def fetch_page(self) -> None:
        """Append the next :data:`PAGE` rows to the table."""
        if self._cell_cache is not None:
            rows = self._cell_cache[self.loaded:self.loaded + PAGE]
        else:
            rows = self.app.store.trials.list(**self.query_args(), order_by=self._order(),
                                              limit=PAGE, offset=self.loaded)
        table = self.query_one("#trials", DataTable)
        for r in rows:
            table.add_row(*trial_row(r), key=str(r["id"]))
        self.loaded += len(rows)
        self._exhausted = len(rows) < PAGE
        self._show_status()

    def _show_status(self) -> None:
        arrow = "descending" if self.descending else "ascending"
        label = SORT_LABELS.get(self.order_by, self.order_by.replace("_", " "))
        self.query_one("#table-status", Static).update(
            f"{self.loaded} of {self.total} trials{self._screening_text()} · sorted by "
            f"{label} {arrow} · Enter reviews the trial under the cursor")
        cell = []
        if self.filters["std"] is not None:
            cell.append(f"std {self.filters['std']:g}")
        if self.filters["period_s"] is not None:
            cell.append(f"period {self.filters['period_s']:g} s")
        self.query_one("#f-cell", Label).update(("cell: " + ", ".join(cell)) if cell else "")

    _screening: str = ""

    def _screening_text(self) -> str:
        """`` · screening 2 (312 changed)`` once the trials were re-screened, else empty."""
        return self._screening

    def _read_screening(self) -> None:
        current = self.app.store.screenings.current() if self.app.store is not None else None
        self._screening = ("" if current is None else
                           f" · screening {current['id']} ({current['changed']} changed)")

    def _maybe_fetch_on_scroll(self, _old: float, _new: float) -> None:
        table = self.query_one("#trials", DataTable)
        if not self._exhausted and table.scroll_y >= table.max_scroll_y - table.size.height:
            self.fetch_page()

    @on(DataTable.RowHighlighted, "#trials")
    def _near_end(self, event: DataTable.RowHighlighted) -> None:
        if not self._exhausted and event.cursor_row >= self.loaded - 20:
            self.fetch_page()

    # -- filters and sorting ---------------------------------------------------------------

    def set_filters(self, **filters) -> None:
        """Set some filters (others cleared): channel, verdict, decision, std, period_s."""
        self.filters = {k: filters.get(k) for k in self.filters}
        self._sync_selects()
        self.reload()

    def _sync_selects(self) -> None:
        with self.prevent(Select.Changed):
            self.query_one("#f-channel", Select).value = self.filters["channel"]
            self.query_one("#f-verdict", Select).value = self.filters["verdict"]
            self.query_one("#f-decision", Select).value = self.filters["decision"]

    @on(Select.Changed)
    def _filter_changed(self, event: Select.Changed) -> None:
        name = {"f-channel": "channel", "f-verdict": "verdict",
                "f-decision": "decision"}[event.select.id]
        value = None if event.value is Select.BLANK else event.value
        if self.filters[name] != value:
            self.filters[name] = value
            self.reload()
        # back to the table: the next Enter opens a trial, not this filter again
        self.query_one("#trials", DataTable).focus()

    def action_clear_filters(self) -> None:
        self.set_filters()

    def action_cycle_sort(self) -> None:
        i = SORT_KEYS.index(self.order_by) if self.order_by in SORT_KEYS else -1
        self.order_by = SORT_KEYS[(i + 1) % len(SORT_KEYS)]
        self.reload()

    def action_reverse_sort(self) -> None:
        self.descending = not self.descending
        self.reload()

    @on(DataTable.HeaderSelected, "#trials")
    def _sort_by_header(self, event: DataTable.HeaderSelected) -> None:
        key = HEADER_SORT.get(event.column_key.value, event.column_key.value)
        if key not in SORT_KEYS:
            return
        if key == self.order_by:
            self.descending = not self.descending
        else:
            self.order_by, self.descending = key, False
        self.reload()

    def action_reload(self) -> None:
        self.reload(keep_cursor=True)

    # -- decisions at scale, re-screening (lim.tui.screens.bulk_screen) ---------------------

    def action_bulk_decide(self) -> None:
        from lim.tui.screens.bulk_screen import start_bulk_decision

        start_bulk_decision(self)

    def action_undo_group(self) -> None:
        from lim.tui.screens.bulk_screen import start_undo_group

        start_undo_group(self)

    def action_rescreen(self) -> None:
        from lim.tui.screens.bulk_screen import start_rescreen

        start_rescreen(self)

    # -- review ----------------------------------------------------------------------------

    def review_query(self):
        """The filtered, sorted set a review opened here walks (all of it, not the rows
        loaded)."""
        from lim.tui.review_list import TrialQuery

        return TrialQuery.of_home(self)

    def loaded_ids(self) -> list[int]:
        table = self.query_one("#trials", DataTable)
        return [int(k.value) for k in table.rows]

    @on(DataTable.RowSelected, "#trials")
    def _selected(self, event: DataTable.RowSelected) -> None:
        self.app.open_review(int(event.row_key.value), self.loaded_ids(),
                             query=self.review_query())

    def action_review(self) -> None:
        table = self.query_one("#trials", DataTable)
        if table.row_count:
            key = table.coordinate_to_cell_key(table.cursor_coordinate).row_key
            self.app.open_review(int(key.value), self.loaded_ids(), query=self.review_query())


def _same(a: float | None, b: float) -> bool:
    return a is not None and abs(a - b) <= 1e-9 * max(1.0, abs(b))
