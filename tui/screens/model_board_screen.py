"""The model board: every model of the database side by side, as an MPC user judges them.

One row per stored model (channel models, merges, coupled merges, from every run), with the
checks stored with it or its latest validations (``store.views.model_summaries``: only
the headline figures are read, never the matrices, so 200 models open at once). Fits are the
weakest output's pooled fit [%]: from rest, and k steps ahead at each stored horizon, on the
check set the row names (which trials, how many: :mod:`lim.tui.check_sets`); rows on
different sets are said to be, and ``c`` scores two models on one.
Space marks a model; ``c`` compares the two marked; ``g`` merges the marked channel models
(the identification screen's path: :func:`lim.core.pipeline.workflow.merge_models`, then
:func:`~lim.core.pipeline.workflow.validate_model`), ``G`` merges them coupled (refined on combined
trials, as ``lim-core merge --coupled``: :mod:`lim.tui.screens.coupled_merge_screen`); Enter
shows the model against a trial; ``p`` its step response, Bode magnitude and poles. The work
runs in thread workers (:mod:`lim.tui.services`).
"""

from __future__ import annotations

from concurrent.futures import Future

from rich.text import Text
from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.message import Message
from textual.widgets import DataTable, Header, Static

from lim.core.base.usertext import clean
from lim.tui.check_sets import describe, headline_name, headline_set
from lim.tui.markup import escape
from lim.tui.screens.base import LimScreen
from lim.tui.screens.model_actions import open_plots, start_merge
from lim.tui.services import merge_and_validate, merge_ids, poles_of, read_summaries
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.widgets.model_figures import (
    fit_cell,
    horizons_of,
    model_name,
    number_cell,
    off_point_mark,
    pooled,
    radius_cell,
    stability_cell,
    weakest,
)

MARK = "●"


def worst_trial(headline: dict | None) -> tuple[float, object] | None:
    """The lowest per-trial from-rest fit over the outputs and that trial's id (``None``
    unknown: a check stored before lim recorded it, or an averaged held-out set)."""
    part = (headline or {}).get("from_rest") or {}
    worst, ids = part.get("worst") or {}, part.get("worst_trial") or {}
    known = [(v, ids.get(o)) for o, v in worst.items() if v is not None]
    return min(known, key=lambda p: p[0]) if known else None


def worst_cell(headline: dict | None) -> Text:
    """The worst trial beside the pooled fit: ``-62.0 #17`` (``-`` unknown)."""
    found = worst_trial(headline)
    if found is None:
        return Text("-", style="dim", justify="right")
    cell = fit_cell(found[0])
    if found[1] is not None:
        cell.append(f" #{found[1]}", style="dim")
    return cell


def worst_of(headline: dict | None) -> str:
    """`` · worst trial #17 -62.0 %`` for the detail line ("" unknown)."""
    found = worst_trial(headline)
    if found is None:
        return ""
    which = f" #{found[1]}" if found[1] is not None else ""
    return f" · worst trial{which} {found[0]:.1f} %"


def combined_cell(summary: dict) -> Text:
    """A merge's combined validation trials; ``0 !`` marked when it was validated on none
    (its fits are the channels' own); blank for a channel model."""
    n = summary.get("combined_trials")
    if n is None:
        return Text("", justify="right")
    if n == 0:
        return Text("0 !", style="bold yellow", justify="right")
    return Text(str(n), justify="right")


class ModelBoardScreen(LimScreen):
    """Every stored model with its checks: sort, mark two, compare, merge, inspect."""

    DEFAULT_CSS = """
    ModelBoardScreen #board-info {
        height: 1;
        padding: 0 1;
        background: $boost;
    }

    ModelBoardScreen #board-table {
        height: 1fr;
    }

    ModelBoardScreen #board-detail {
        height: 3;
        padding: 0 1;
        color: $text-muted;
    }
    """

    BINDINGS = [
        Binding("space", "mark", "Mark", id="board.mark"),
        Binding("c", "compare", "Compare", id="board.compare"),
        Binding("g", "merge", "Merge marked", id="board.merge"),
        Binding("G", "merge_coupled", "Merge marked, coupled",
                id="board.merge_coupled", show=False),
        Binding("enter", "data", "Against data", id="board.data", show=False),
        Binding("v", "data", "Against data", id="board.data_key"),
        Binding("p", "plots", "Step/Bode/poles", id="board.plots"),
        Binding("o", "cycle_sort", "Sort", id="board.sort"),
        Binding("O", "reverse_sort", "Reverse", id="board.reverse", show=False),
        Binding("f5", "reload", "Reload", id="board.reload", show=False),
    ]

    class Loaded(Message):
        def __init__(self, poles: dict) -> None:
            super().__init__()
            self.poles = poles

    class Merged(Message):
        def __init__(self, model_id: int | None = None, text: str = "",
                     error: str | None = None) -> None:
            super().__init__()
            self.model_id, self.text, self.error = model_id, text, error

    def __init__(self) -> None:
        super().__init__()
        self.summaries: list[dict] = []
        self.by_id: dict[int, dict] = {}
        self.marked: list[int] = []
        self.sort_key = "id"
        self.descending = False
        self.horizons: list[str] = []
        self._reload_pending = False
        self._signature: list | None = None
        self._prefetch: tuple[Future, int] | None = None
        self._reloads = 0

    # -- layout ------------------------------------------------------------------------------

    def compose(self) -> ComposeResult:
        self._start_prefetch()
        yield Header()
        yield Static("", id="board-info")
        yield DataTable(id="board-table", cursor_type="row", zebra_stripes=True)
        yield Static("", id="board-detail")
        yield LimFooter()

    def on_screen_resume(self) -> None:
        # Textual may post several resumes for one switch (and one on the first show):
        # the board is read once for them
        if not self._reload_pending:
            self._reload_pending = True
            self._start_prefetch()
            # after the first frame: Textual restyles and resizes a new screen once more,
            # which would make the table render twice
            self.call_after_refresh(self._resumed)

    def _start_prefetch(self) -> None:
        """Read the summaries in a thread while Textual builds and styles the screen
        (SQLite parses the stored JSON without the GIL): the board's first frame waits for
        whichever takes longer, not for both."""
        store = self.lim.store
        if store is not None and self._prefetch is None:
            self._prefetch = (read_summaries(store), self._reloads)

    def _resumed(self) -> None:
        self._reload_pending = False
        pending, self._prefetch = self._prefetch, None
        # a read started before the board was last reloaded (a merge shown meanwhile) is
        # older than the table: the store is read again instead
        fresh = pending is not None and pending[1] == self._reloads
        self.reload(keep_cursor=True, summaries=pending[0] if fresh else None)

    def columns(self) -> list[tuple[str, str]]:
        """(key, label) of the table's columns."""
        return [("mark", " "), ("id", "id"), ("model", "model"), ("order", "order"),
                ("trials", "trials"), ("rest", "rest"), ("worst", "worst trial"),
                *((f"k{h}", f"{h} s") for h in self.horizons), ("checkset", "on · trials"),
                ("rho", "ρ"), ("stability", "poles"), ("step", "step %"),
                ("combined", "both")]

    def sort_value(self, s: dict, key: str):
        head = s.get("headline")
        if key == "id":
            return s["id"]
        if key == "model":
            return (s["kind"] != "simo", model_name(s))
        if key == "order":
            return s["order"]
        if key == "trials":
            return s["trials"]
        if key == "rest":
            return weakest(pooled(head, "from_rest"))
        if key.startswith("k") and key[1:] in self.horizons:
            return weakest(pooled(head, "kstep", key[1:]))
        if key == "rho":
            return s.get("spectral_radius")
        if key == "stability":
            return {True: 0, None: 1, False: 2}[s.get("stable")]
        if key == "step":
            return (head or {}).get("worst_step_error_pct")
        return s["id"]

    SORTABLE = ("id", "model", "order", "trials", "rest", "k*", "rho", "stability", "step")

    def sort_keys(self) -> list[str]:
        keys = []
        for k in self.SORTABLE:
            keys += [f"k{h}" for h in self.horizons] if k == "k*" else [k]
        return keys

    def column_label(self, key: str) -> str:
        return {"id": "id", "model": "model", "order": "order", "trials": "trials",
                "rest": "from-rest fit", "rho": "spectral radius", "stability": "stability",
                "step": "held-step error"}.get(key, f"{key[1:]}-s-ahead fit")

    # -- data --------------------------------------------------------------------------------

    def reload(self, keep_cursor: bool = False, force: bool = False,
               cursor_id: int | None = None, summaries: Future | None = None) -> None:
        """Read the summaries (or take them from ``summaries``, a read started when the
        screen was shown); the table is rebuilt only when a model or a check changed.
        The cursor stays on its model (``keep_cursor``) or goes to ``cursor_id``."""
        store = self.lim.store
        if store is None:
            return
        table = self.query_one("#board-table", DataTable)
        current = cursor_id if cursor_id is not None else (
            self.current_id() if keep_cursor else None)
        summaries = summaries.result() if summaries is not None else store.views.model_summaries()
        self._reloads += 1
        signature = [(s["id"], s["created_at"], [(c["label"], c["created_at"])
                                                 for c in s["checks"]]) for s in summaries]
        if signature == self._signature and table.columns and not force:
            return
        self._signature = signature
        self.summaries = summaries
        self.by_id = {s["id"]: s for s in self.summaries}
        self.marked = [i for i in self.marked if i in self.by_id]
        horizons = horizons_of(self.summaries)
        if horizons != self.horizons or not table.columns:
            self.horizons = horizons
            table.clear(columns=True)
            for key, label in self.columns():
                table.add_column(label, key=key)
        self.fill(current)
        unchecked = [s["id"] for s in self.summaries if s["stable"] is None]
        if unchecked:
            self.check_poles(unchecked)

    def fill(self, cursor_id: int | None = None) -> None:
        """Rebuild the table, every row at once (rows added after the first frame would
        make the table measure and paint twice)."""
        table = self.query_one("#board-table", DataTable)
        table.clear()
        for s in self.ordered():
            table.add_row(*self.row(s), key=str(s["id"]))
        self._place_cursor(cursor_id)
        self.show_info()
        self.show_detail()

    def _place_cursor(self, cursor_id: int | None) -> None:
        table = self.query_one("#board-table", DataTable)
        if cursor_id is not None and str(cursor_id) in table.rows:
            table.move_cursor(row=table.get_row_index(str(cursor_id)))

    def ordered(self) -> list[dict]:
        """The summaries in the board's order; models without the figure always last."""
        key = self.sort_key
        present = [s for s in self.summaries if self.sort_value(s, key) is not None]
        missing = [s for s in self.summaries if self.sort_value(s, key) is None]
        present.sort(key=lambda s: (self.sort_value(s, key), s["id"]), reverse=self.descending)
        return present + missing

    def row(self, s: dict) -> list:
        head = s.get("headline")
        unstable = s.get("stable") is False
        ident = Text(f"{s['id']}{' !' if unstable else ''}", justify="right",
                     style="bold red" if unstable else "")
        return [Text(MARK if s["id"] in self.marked else "", style="bold cyan"), ident,
                Text(model_name(s)) + self.point_mark(s), Text(str(s["order"]), justify="right"),
                number_cell(s["trials"], "{:d}"),
                fit_cell(weakest(pooled(head, "from_rest"))), worst_cell(head),
                *(fit_cell(weakest(pooled(head, "kstep", h))) for h in self.horizons),
                self.check_set_cell(s),
                radius_cell(s), stability_cell(s),
                number_cell((head or {}).get("worst_step_error_pct"), "{:.1f}"),
                combined_cell(s)]

    def check_set_cell(self, s: dict) -> Text:
        """The set the row's figures are on, and its size (``held-out n · 12``)."""
        return Text(headline_name(s), style="" if s.get("headline") else "dim")

    def check_set_note(self) -> str:
        """The info line's word on fairness: the rows' figures are on how many sets."""
        names = {headline_name(s).split(" · ")[0] for s in self.summaries if s.get("headline")}
        if len(names) < 2:
            return ""
        return (f" · [yellow]figures on {len(names)} different check sets[/]: "
                "c scores two marked models on one")

    def point_mark(self, s: dict) -> Text:
        """The model's operating point when it is not the plant's (bold: off its point for
        this plant, :data:`lim.core.control.schedule.OFF_POINT_SHARE`)."""
        # lazy: the MPC's modules (scipy.sparse) stay out of lim-tui's start-up
        from lim.core.control.schedule import OFF_POINT_SHARE

        info = self.lim.plant_info
        return off_point_mark(s, {i.name: i.operating for i in info.inputs}, info.speed_mps,
                              OFF_POINT_SHARE)

    def current_id(self) -> int | None:
        table = self.query_one("#board-table", DataTable)
        if not table.row_count:
            return None
        key = table.coordinate_to_cell_key((table.cursor_row, 0)).row_key
        return int(key.value)

    def show_info(self, extra: str = "") -> None:
        n = len(self.summaries)
        unstable = sum(1 for s in self.summaries if s["stable"] is False)
        order = "descending" if self.descending else "ascending"
        marked = ", ".join(f"#{i}" for i in self.marked) or "none (space marks)"
        text = (f"{n} model{'s' if n != 1 else ''}"
                + (f" · [bold red]{unstable} unstable[/]" if unstable else "")
                + f" · sorted by {self.column_label(self.sort_key)} ({order}) · marked: "
                + marked + " · fits [%]: weakest output, pooled, on the row's check set"
                + self.check_set_note())
        if not n:
            text = "no models yet: identify a channel (i, or lim-core identify)"
        self.query_one("#board-info", Static).update(text + (f" · {extra}" if extra else ""))

    @on(DataTable.RowHighlighted, "#board-table")
    def show_detail(self) -> None:
        model_id = self.current_id()
        detail = self.query_one("#board-detail", Static)
        if model_id is None or model_id not in self.by_id:
            detail.update("")
            return
        s = self.by_id[model_id]
        head = s.get("headline")
        lines = [f"#{s['id']} {escape(model_name(s))}, order {s['order']}, Ts {s['ts_s']:g} s, "
                 f"{escape(clean(s.get('method') or 'merge'))}, "
                 f"{escape(clean(s.get('created_at') or ''))[:19]}"]
        if head is None:
            lines.append("no checks stored: lim-core validate checks it")
        else:
            rest = pooled(head, "from_rest")
            fits = ", ".join(f"{escape(clean(o))} {v:.1f}" for o, v in rest.items()
                             if v is not None)
            label, n_trials = headline_set(s) or ("", None)
            lines.append(f"checked on {escape(describe(label, n_trials))}: from rest "
                         f"{fits or '-'}{worst_of(head)}")
            if s.get("combined_trials") == 0:
                lines.append("[yellow]validated on 0 combined trials[/]: the fits are the "
                             "channels' own, blind to the inputs' coupling")
        if s.get("max_non_integrator") is not None:
            lines[-1] += (f" · largest non-integrator pole {s['max_non_integrator']:.4f}, "
                          f"{s['integrators']} integrator(s)")
        detail.update("\n".join(lines))

    @work(thread=True, exclusive=True, group="board-poles")
    def check_poles(self, ids: list[int]) -> None:
        """Poles of models stored without checks, from their matrices (after the board is
        shown: only these few are decoded)."""
        self.post_message(self.Loaded(poles_of(self.lim.store, ids)))

    def on_model_board_screen_loaded(self, msg: Loaded) -> None:
        for model_id, poles in msg.poles.items():
            s = self.by_id.get(model_id)
            if s is None:
                continue
            s.update(spectral_radius=poles["spectral_radius"], unstable=poles["unstable"],
                     max_non_integrator=poles["max_non_integrator"],
                     integrators=poles["integrators"], stable=not poles["unstable"],
                     poles_from="matrices")
        self.fill(self.current_id())

    # -- actions -----------------------------------------------------------------------------

    def action_mark(self) -> None:
        model_id = self.current_id()
        if model_id is None:
            return
        if model_id in self.marked:
            self.marked.remove(model_id)
        else:
            self.marked.append(model_id)
        table = self.query_one("#board-table", DataTable)
        table.update_cell(str(model_id), "mark",
                          Text(MARK if model_id in self.marked else "", style="bold cyan"))
        self.show_info()

    def marked_pair(self) -> tuple[int, int] | None:
        if len(self.marked) != 2:
            self.notify(f"mark two models with space to compare them ({len(self.marked)} "
                        "marked)", severity="warning")
            return None
        return self.marked[0], self.marked[1]

    def action_compare(self) -> None:
        pair = self.marked_pair()
        if pair is None:
            return
        # lazy: the comparison screen, on the first c (the board opens without it)
        from lim.tui.screens.model_compare_screen import ModelCompareScreen

        self.app.push_screen(ModelCompareScreen(self.by_id[pair[0]], self.by_id[pair[1]]),
                             self.compared)

    def compared(self, merged_id: int | None) -> None:
        """Back from the comparison: a model merged there gets the cursor."""
        if merged_id is None:
            return
        self.marked = []
        self.reload(cursor_id=merged_id)

    def move_to(self, model_id: int) -> None:
        self._place_cursor(model_id)

    def action_cycle_sort(self) -> None:
        keys = self.sort_keys()
        nxt = keys[(keys.index(self.sort_key) + 1) % len(keys)] if self.sort_key in keys \
            else keys[0]
        self.set_sort(nxt)

    def set_sort(self, key: str, descending: bool | None = None) -> None:
        self.sort_key = key
        best_desc = key in ("trials", "rest") or key.startswith("k")
        self.descending = best_desc if descending is None else descending
        self.fill(self.current_id())

    def action_reverse_sort(self) -> None:
        self.set_sort(self.sort_key, not self.descending)

    @on(DataTable.HeaderSelected, "#board-table")
    def header_sort(self, event: DataTable.HeaderSelected) -> None:
        key = event.column_key.value
        if key in self.sort_keys():
            if key == self.sort_key:
                self.action_reverse_sort()
            else:
                self.set_sort(key)

    def action_reload(self) -> None:
        self.reload(keep_cursor=True, force=True)

    @on(DataTable.RowSelected, "#board-table")
    def action_data(self) -> None:
        model_id = self.current_id()
        if model_id is None:
            return
        # lazy: the model-against-data screen and its tabs (about 80 ms), on the first v
        from lim.tui.screens.model_data_screen import ModelDataScreen

        self.app.push_screen(ModelDataScreen(model_id))

    def action_plots(self) -> None:
        model_id = self.current_id()
        if model_id is None:
            return
        open_plots(self.app, model_id)

    # -- merge -------------------------------------------------------------------------------

    def action_merge(self) -> None:
        start_merge(self, [self.by_id[i] for i in self.marked])

    def action_merge_coupled(self) -> None:
        """The marked channel models merged and refined on combined trials, in a dialog
        with its progress (:mod:`lim.tui.screens.coupled_merge_screen`)."""
        ids, why = merge_ids([self.by_id[i] for i in self.marked])
        if ids is None:
            self.notify(escape(why), severity="warning", timeout=6)
            return
        # lazy: the coupled merge's dialog, on the first G (the board opens without it)
        from lim.tui.screens.coupled_merge_screen import CoupledMergeScreen

        self.app.push_screen(CoupledMergeScreen(ids), self.coupled_merged)

    def coupled_merged(self, result: dict | None) -> None:
        if not result or result.get("cancelled"):
            self.notify("coupled merge cancelled: nothing stored", timeout=4)
            self.show_info("coupled merge cancelled")
            return
        self.on_model_board_screen_merged(self.Merged(**result))

    @work(thread=True, exclusive=True, group="board-merge")
    def merge(self, ids: dict) -> None:
        self.post_message(self.Merged(**merge_and_validate(self.lim.store, ids)))

    def on_model_board_screen_merged(self, msg: Merged) -> None:
        if msg.error:
            self.notify(f"merge failed: {escape(msg.error)}", severity="error", timeout=8)
            self.show_info("[red]merge failed[/]")
            return
        self.marked = []
        self.reload(cursor_id=msg.model_id)
        self.notify(escape(msg.text), timeout=6)
        self.show_info(escape(msg.text))

