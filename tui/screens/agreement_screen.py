"""Four-eyes review (key ``A``, the command palette): how far the two reviewers agree and the
disagreement queue.

Cohen's kappa overall, per channel and per failing criterion
(:func:`lim.core.screening.agreement.agreement`), each reviewer against the screening, the
cells where they disagree most, and the disputed trials. ``enter`` on a disputed trial (or
``v``) reviews it with ``n``/``p`` walking the queue: a third reviewer's decision there is
recorded as the resolution (``lim-core decide --role resolution`` from the shell); ``f5``
reads the store again.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.widgets import DataTable, Header, Static

from lim.core.base.errors import LimError
from lim.core.base.usertext import clean
from lim.core.screening.agreement import agreement
from lim.tui.markup import escape
from lim.tui.screens.base import LimScreen
from lim.tui.widgets.lim_footer import LimFooter


def kappa_cell(k: dict) -> str:
    """A kappa for a table cell: two decimals, ``n/a`` when undefined, ``-`` without pairs."""
    if not k["pairs"]:
        return "-"
    return "n/a" if k["kappa"] is None else f"{k['kappa']:.2f}"


def fill(table: DataTable, header: list[str], rows: list[list], keys=None) -> None:
    """Replace the table's columns and rows; each column as wide as its widest cell."""
    table.clear(columns=True)
    cells = [[str(v) for v in row] for row in rows]
    for i, name in enumerate(header):
        table.add_column(name, width=max([len(name), *(len(r[i]) for r in cells)]))
    for k, row in enumerate(cells):
        table.add_row(*row, key=None if keys is None else str(keys[k]))


class AgreementScreen(LimScreen):
    """The agreement of the four-eyes campaigns of the database and their queue."""

    DEFAULT_CSS = """
    AgreementScreen #agreement-summary {
        height: auto;
        padding: 0 1;
        background: $boost;
    }

    AgreementScreen DataTable {
        height: auto;
        max-height: 14;
        margin: 1 0 0 0;
    }
    """

    BINDINGS = [
        Binding("enter,v", "review_queue", "Review disputed", id="agreement.review"),
        Binding("f5", "reload", "Reload", id="agreement.reload"),
        Binding("escape", "close", "Back", id="agreement.back"),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.doc: dict | None = None

    def compose(self) -> ComposeResult:
        yield Header()
        with VerticalScroll():
            yield Static("", id="agreement-summary")
            yield DataTable(id="queue", cursor_type="row")
            yield DataTable(id="by-channel", cursor_type="row")
            yield DataTable(id="by-criterion", cursor_type="row")
            yield DataTable(id="against-screening", cursor_type="row")
        yield LimFooter()

    def on_mount(self) -> None:
        self.title = "Four-eyes agreement"
        self.reload()
        self.query_one("#queue", DataTable).focus()  # enter reviews the queue

    def reload(self) -> None:
        store = self.lim.store
        assert store is not None  # a lim screen is shown with its store open
        try:
            self.doc = agreement(store.decisions.reviewed_trials())
        except LimError as exc:
            self.notify(f"agreement: {escape(clean(exc))}", severity="error", timeout=8)
            return
        self._show(self.doc)

    def _show(self, d: dict) -> None:
        summary = self.query_one("#agreement-summary", Static)
        status = ", ".join(f"{v} {k}" for k, v in d["status"].items())
        if not d["trials"]:
            summary.update("no four-eyes campaign in this database: lim-core agreement "
                           "--require 2 makes its campaigns require two reviewers per trial")
        else:
            k = d["overall"]
            agree = ("" if not k["pairs"] else
                     f" ({100 * k['observed']:.0f} % of {k['pairs']} agree)")
            most = "; ".join(f"{escape(clean(c['channel']))} / {escape(clean(c['criterion']))}: "
                             f"{c['disagreements']} of {c['pairs']}"
                             for c in d["disagree_most"][:3])
            summary.update(f"[b]{d['trials']} trials[/] in four-eyes review: {status}\n"
                           f"Cohen's kappa overall [b]{kappa_cell(k)}[/]{agree}"
                           + (f"\nmost disagreement: {most}" if most else "")
                           + f"\n[b]queue[/]: {len(d['queue'])} disputed trials (enter: "
                           "review them)")
        self._fill_queue(d)
        for wid, part, title in (("#by-channel", d["by_channel"], "channel"),
                                 ("#by-criterion", d["by_criterion"], "failing criterion")):
            rows = []
            for name, k in part.items():
                (aa, ar), (ra, rr) = k["table"]
                rows.append([clean(name), k["pairs"], kappa_cell(k),
                             f"{100 * k['observed']:.0f}" if k["pairs"] else "-", aa, ar, ra,
                             rr])
            fill(self.query_one(wid, DataTable), [title, "pairs", "kappa", "agree %",
                                                  "both approve", "first only",
                                                  "second only", "both reject"], rows)
        fill(self.query_one("#against-screening", DataTable),
             ["reviewer", "approve passed", "approve failed", "reject passed",
              "reject failed"],
             [[clean(r), c["approve_passed"], c["approve_failed"], c["reject_passed"],
               c["reject_failed"]] for r, c in d["against_screening"].items()])

    def _fill_queue(self, d: dict) -> None:
        store = self.lim.store
        assert store is not None
        queue = set(d["queue"])
        rows, keys = [], []
        for t in store.decisions.reviewed_trials():
            if t.trial_id not in queue or t.first is None or t.second is None:
                continue
            screening = "passed" if t.passed else "failed " + ", ".join(t.failed)
            rows.append([t.trial_id, clean(t.channel), clean(screening),
                         clean(f"{t.first[0]}: {t.first[1]}"),
                         clean(f"{t.second[0]}: {t.second[1]}")])
            keys.append(t.trial_id)
        fill(self.query_one("#queue", DataTable),
             ["disputed trial", "channel", "screening", "first", "second"], rows, keys)

    def action_reload(self) -> None:
        self.reload()
        self.notify("agreement read again", timeout=2)

    def action_review_queue(self) -> None:
        """Review the disputed trial under the cursor; n/p walk the queue."""
        queue = (self.doc or {}).get("queue") or []
        if not queue:
            self.notify("no disputed trial: the queue is empty", timeout=3)
            return
        table = self.query_one("#queue", DataTable)
        row = table.cursor_row if 0 <= table.cursor_row < len(queue) else 0
        self.lim.open_review(queue[row], list(queue))

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        if event.data_table.id == "queue":
            self.action_review_queue()

    def action_close(self) -> None:
        self.dismiss()

    def on_screen_resume(self) -> None:
        self.reload()  # decisions made in the review meanwhile
