"""Two models side by side: what they are, their poles, and their checks per output, both
scored on the same check set.

Opened from the model board with two models marked. Both models' figures are on one check set
(:mod:`lim.tui.check_sets`): one both were checked on, else the first model's, computed for the
second in a worker and stored as a validation; ``s`` moves to the next set either model has.
A set holding trials either model was fitted on is never offered. The set is named above the
figures (which trials, how many); the better figure of each row is bold. ``g`` merges the
two when they are channel models of two channels (the board's merge path); ``p`` / ``v``
open the plots / the model against data of the model chosen with ``tab``.
"""

from __future__ import annotations

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.message import Message
from textual.reactive import var
from textual.widgets import DataTable, Header, Static

from lim.core.base.errors import LimError
from lim.core.base.usertext import clean
from lim.tui.check_sets import describe, fair_sets, score_both
from lim.tui.markup import escape
from lim.tui.screens.base import LimScreen
from lim.tui.screens.model_actions import open_plots, start_merge
from lim.tui.services import merge_and_validate
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.widgets.model_figures import (
    fit_cell,
    model_name,
    number_cell,
    radius_cell,
    stability_cell,
    unstable_banner,
)


def _fits_rows(label: str, a: dict, b: dict, outputs) -> list:
    rows = []
    for o in outputs:
        va, vb = a.get(o), b.get(o)
        ca, cb = fit_cell(va), fit_cell(vb)
        if va is not None and vb is not None and va != vb:
            (ca if va > vb else cb).stylize("bold")
        rows.append((f"{label} {clean(o)}", ca, cb))
    return rows


class ModelCompareScreen(LimScreen):
    """Two stored models' checks side by side (summaries of ``store.views.model_summaries``)."""

    DEFAULT_CSS = """
    ModelCompareScreen #cmp-info {
        height: 2;
        padding: 0 1;
        background: $boost;
    }

    ModelCompareScreen #cmp-table {
        height: 1fr;
    }
    """

    BINDINGS = [
        Binding("escape", "back", "Back", id="compare.back"),
        Binding("g", "merge", "Merge these", id="compare.merge"),
        Binding("tab", "swap", "Other model", id="compare.swap", show=False),
        Binding("v", "data", "Against data", id="compare.data"),
        Binding("p", "plots", "Step/Bode/poles", id="compare.plots"),
        Binding("s", "next_set", "Next check set", id="compare.next_set"),
    ]

    chosen = var(0, init=False)
    """The model ``v`` and ``p`` open (0: the first, 1: the second; ``tab`` swaps)."""

    class Merged(Message):
        def __init__(self, model_id: int | None = None, text: str = "",
                     error: str | None = None) -> None:
            super().__init__()
            self.model_id, self.text, self.error = model_id, text, error

    class Scored(Message):
        """Both models' figures on one check set (``parts``), or why there are none."""

        def __init__(self, sets: list[dict], index: int, parts: tuple | None,
                     error: str | None = None) -> None:
            super().__init__()
            self.sets, self.index, self.parts, self.error = sets, index, parts, error

    def __init__(self, a: dict, b: dict) -> None:
        super().__init__()
        self.a, self.b = a, b
        self.merged_id: int | None = None
        self.sets: list[dict] = []
        """Every check set of either model (:func:`lim.tui.check_sets.union`)."""
        self.set_index = 0
        self.parts: tuple[dict, dict] | None = None
        """Both models' figures on ``sets[set_index]``; ``None`` until scored."""
        self.scoring = True

    def compose(self) -> ComposeResult:
        yield Header()
        yield Static("", id="cmp-info")
        yield DataTable(id="cmp-table", cursor_type="row", zebra_stripes=True)
        yield LimFooter()

    def on_mount(self) -> None:
        table = self.query_one("#cmp-table", DataTable)
        table.add_column("figure", key="figure")
        table.add_column(f"#{self.a['id']} {model_name(self.a)}", key="a")
        table.add_column(f"#{self.b['id']} {model_name(self.b)}", key="b")
        self.fill()
        self.score(None)

    def fill(self) -> None:
        table = self.query_one("#cmp-table", DataTable)
        table.clear()
        for label, *cells in self.rows():
            for c in cells:
                c.justify = "left"
            table.add_row(Text(label), *cells)
        self.show_info()

    # -- one check set for both ------------------------------------------------------------

    def check_set(self) -> dict | None:
        """The set both models' figures are on (``None``: not scored yet, or none)."""
        return self.sets[self.set_index] if self.parts is not None else None

    def check_set_text(self) -> str:
        chosen = self.check_set()
        if chosen is not None:
            return describe(chosen["label"], len(chosen["ids"]))
        return "scoring both on one check set..." if self.scoring else "no common check set"

    @work(thread=True, exclusive=True, group="compare-score")
    def score(self, index: int | None) -> None:
        """Both models on one set (the first of :func:`~lim.tui.check_sets.union`, or
        ``index``), computed where a model lacks it."""
        store = self.lim.store
        try:
            sets = self.sets or fair_sets(store, (self.a, self.b))
            if not sets:
                self.post_message(self.Scored([], 0, None, "no stored check set of either "
                                              "model is free of trials the other was "
                                              "fitted on: lim-core validate checks them"))
                return
            index = 0 if index is None else index % len(sets)
            parts = score_both(store, (self.a, self.b), sets[index])
            self.post_message(self.Scored(sets, index, parts))
        except LimError as exc:
            self.post_message(self.Scored(self.sets, self.set_index, None, str(exc)))

    def on_model_compare_screen_scored(self, msg: Scored) -> None:
        self.scoring = False
        self.sets, self.set_index, self.parts = msg.sets, msg.index, msg.parts
        if msg.error:
            self.notify(f"no common check set: {escape(msg.error)}", severity="warning",
                        timeout=8)
        self.fill()

    def action_next_set(self) -> None:
        if len(self.sets) < 2:
            self.notify("no other check set: both models have only this one", timeout=4)
            return
        self.scoring, self.parts = True, None
        self.fill()
        self.score(self.set_index + 1)

    def outputs(self) -> list[str]:
        names = list(getattr(self.lim.plant_info, "output_names", ()))
        for s in (self.a, self.b):
            head = s.get("headline") or {}
            for o in (head.get("from_rest") or {}).get("pooled") or {}:
                if o not in names:
                    names.append(o)
        return names

    def rows(self) -> list:
        a, b = self.a, self.b
        ha, hb = self.parts or ({}, {})
        outputs = self.outputs()

        def both(f, style=""):
            return Text(f(a), style=style), Text(f(b), style=style)

        rows = [("model", *both(lambda s: f"{model_name(s)} ({s['kind']})")),
                ("plant", *both(lambda s: clean(s.get("plant_name") or "-"))),
                ("method", *both(lambda s: clean(s.get("method") or "merge"))),
                ("order", *both(lambda s: str(s["order"]))),
                ("Ts [s]", *both(lambda s: f"{s['ts_s']:g}")),
                ("identified from [trials]", *both(lambda s: str(s["trials"] or "-"))),
                ("created", *both(lambda s: clean(s.get("created_at") or "")[:19])),
                ("check set (both)", *both(lambda s: self.check_set_text(), "bold")),
                ("poles", stability_cell(a), stability_cell(b)),
                ("spectral radius", radius_cell(a), radius_cell(b)),
                ("largest non-integrator pole", number_cell(a.get("max_non_integrator")),
                 number_cell(b.get("max_non_integrator"))),
                ("integrators", *both(lambda s: str(s.get("integrators")
                                                    if s.get("integrators") is not None
                                                    else "-")))]
        ea, eb = ha.get("worst_step_error_pct"), hb.get("worst_step_error_pct")
        ca, cb = number_cell(ea, "{:.2f}"), number_cell(eb, "{:.2f}")
        if ea is not None and eb is not None and ea != eb:
            (ca if ea < eb else cb).stylize("bold")
        rows.append(("held step, worst error [%]", ca, cb))

        def part(h, key, which="pooled", horizon=None):
            p = h.get(key) or {}
            if horizon is not None:
                p = p.get(horizon) or {}
            return p.get(which) or {}

        rows += _fits_rows("from rest, pooled", part(ha, "from_rest"), part(hb, "from_rest"),
                           outputs)
        rows += _fits_rows("from rest, worst trial", part(ha, "from_rest", "worst"),
                           part(hb, "from_rest", "worst"), outputs)
        horizons = sorted(set(ha.get("kstep") or {}) | set(hb.get("kstep") or {}), key=float)
        for h in horizons:
            rows += _fits_rows(f"{h} s ahead, pooled", part(ha, "kstep", horizon=h),
                               part(hb, "kstep", horizon=h), outputs)
        for h in horizons:
            rows += _fits_rows(f"{h} s ahead, worst trial",
                               part(ha, "kstep", "worst", horizon=h),
                               part(hb, "kstep", "worst", horizon=h), outputs)
        rows += _fits_rows("compare (x0 estimated)", part(ha, "compare_x0_estimated"),
                           part(hb, "compare_x0_estimated"), outputs)
        rows.append(("warnings", Text(str(len(ha.get("warnings") or []))),
                     Text(str(len(hb.get("warnings") or [])))))
        return rows

    def show_info(self, extra: str = "") -> None:
        lines = []
        for k, s in enumerate((self.a, self.b)):
            pick = "[b]▶[/] " if k == self.chosen else "  "
            lines.append(f"{pick}#{s['id']} {escape(model_name(s))}, order {s['order']}"
                         + unstable_banner(s))
        info = (" · ".join(lines) + f" · on {escape(self.check_set_text())}"
                + " · better figure in bold; s next check set, tab picks the model for v / p")
        self.query_one("#cmp-info", Static).update(info + (f"\n{extra}" if extra else ""))

    def action_back(self) -> None:
        """Back to the board, with the id of a model merged here (the board shows it)."""
        self.dismiss(self.merged_id)

    def action_swap(self) -> None:
        self.chosen = 1 - self.chosen

    def watch_chosen(self) -> None:
        self.show_info()

    def chosen_id(self) -> int:
        return (self.a, self.b)[self.chosen]["id"]

    def action_data(self) -> None:
        # lazy: the model-against-data screen and its tabs (about 80 ms), on the first v
        from lim.tui.screens.model_data_screen import ModelDataScreen

        self.app.push_screen(ModelDataScreen(self.chosen_id()))

    def action_plots(self) -> None:
        open_plots(self.app, self.chosen_id())

    def action_merge(self) -> None:
        start_merge(self, [self.a, self.b])

    @work(thread=True, exclusive=True, group="compare-merge")
    def merge(self, ids: dict) -> None:
        self.post_message(self.Merged(**merge_and_validate(self.lim.store, ids)))

    def on_model_compare_screen_merged(self, msg: Merged) -> None:
        if msg.error:
            self.notify(f"merge failed: {escape(msg.error)}", severity="error", timeout=8)
            self.show_info("[red]merge failed[/]")
            return
        self.merged_id = msg.model_id
        self.notify(escape(msg.text) + " · it is on the board (escape)", timeout=6)
        self.show_info(escape(msg.text))
