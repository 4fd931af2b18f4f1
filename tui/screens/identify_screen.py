"""Identification: a SIMO model per channel from its approved trials, the singular values
to choose the order, the fit per output; then merge, validate and export the MIMO LIM.

Identification reads the approved trials and runs the subspace method in a thread worker
(its own store connection); each model is saved in the store as soon as it is identified.
"""

from __future__ import annotations

import math

from rich.text import Text
from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.message import Message
from textual.screen import Screen
from textual.widgets import Button, DataTable, Footer, Header, Input, Label, Select, Static
from textual_plotext import PlotextPlot

INPUT_DEVIATION = {"n": "dn", "delta": "ddelta"}


def fit_text(value) -> Text:
    """A fit [%] coloured by quality; ``None`` (not excited) as such."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return Text("not excited", style="dim")
    style = "green" if value >= 80 else ("yellow" if value >= 50 else "red")
    return Text(f"{value:.1f} %", style=style)


def channel_trials(store, channel: str, plant_input_names: tuple[str, ...]):
    """The approved trials of ``channel`` as :class:`lim.core.identification.ChannelTrial`."""
    from lim.core.identification import ChannelTrial

    ids = store.approved_trials(channel)
    k = plant_input_names.index(channel)
    out, dt_s = [], 0.1
    for i in ids:
        r = store.get_trial(i).result
        dt_s = float(r.t_s[1] - r.t_s[0])
        out.append(ChannelTrial(i, r.du[:, k:k + 1], r.dy))
    return out, dt_s


class IdentifyScreen(Screen):
    """Identify each channel, choose the order, merge, validate, export."""

    BINDINGS = [
        Binding("ctrl+r", "identify", "Identify", id="identify.run"),
        Binding("ctrl+m", "merge", "Merge", id="identify.merge", show=False),
        Binding("ctrl+e", "export", "Export", id="identify.export"),
    ]

    class Identified(Message):
        def __init__(self, channel: str, model=None, model_id: int | None = None,
                     error: str | None = None) -> None:
            super().__init__()
            self.channel, self.model, self.model_id, self.error = channel, model, model_id, error

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="ident-controls"):
            yield Label("channel")
            yield Select([("n", "n"), ("delta", "delta")], value="n", allow_blank=False,
                         id="ident-channel", compact=True)
            yield Label("order")
            yield Input(placeholder="auto", id="ident-order", type="integer", compact=True)
            yield Button("Identify", id="ident-run", variant="primary", compact=True)
            yield Label(" file")
            yield Input("lim-model.json", id="ident-path", compact=True)
            yield Button("Export", id="ident-export", compact=True)
        with Horizontal(id="ident-body"):
            yield PlotextPlot(id="sv-plot")
            yield DataTable(id="fit-table", cursor_type="row", zebra_stripes=True)
        yield Static("", id="ident-status")
        yield Footer()

    def on_mount(self) -> None:
        table = self.query_one("#fit-table", DataTable)
        table.add_column("model", key="model")
        table.add_column("order", key="order")
        for name in ("dx", "dy", "dpsi"):
            table.add_column(f"fit {name}", key=name)
        table.add_column("on", key="on")
        self.models: dict[str, object] = {}
        self.model_ids: dict[str, int] = {}
        self._status()
        self._draw_sv(None)

    def on_screen_resume(self) -> None:
        self._status()

    @property
    def channel(self) -> str:
        return self.query_one("#ident-channel", Select).value

    def _status(self, extra: str = "") -> None:
        store = self.app.store
        if store is None:
            return
        counts = store.count_by_channel()
        parts = [f"{ch}: {counts.get(ch, {}).get('approved', 0)} approved"
                 for ch in ("n", "delta")]
        self.query_one("#ident-status", Static).update(
            " · ".join(parts) + " · ctrl+r identifies the channel (order blank = automatic)"
            + (f"\n{extra}" if extra else ""))

    def _order(self) -> int | None:
        text = self.query_one("#ident-order", Input).value.strip()
        if not text:
            return None
        order = int(text)
        if order < 1:
            raise ValueError(f"order: at least 1, got {order}")
        return order

    @on(Button.Pressed, "#ident-run")
    def action_identify(self) -> None:
        try:
            order = self._order()
        except ValueError as exc:
            self.notify(str(exc), severity="error")
            return
        channel = self.channel
        self._status(f"identifying channel {channel}…")
        self.identify(channel, order)

    @work(thread=True, exclusive=True, group="identify")
    def identify(self, channel: str, order: int | None) -> None:
        try:
            from lim.core.identification import identify_simo

            store = self.app.worker_store()
            try:
                names = self.app.plant_facts_default()[0]
                trials, dt_s = channel_trials(store, channel, names)
                model = identify_simo(trials, INPUT_DEVIATION[channel], dt_s=dt_s, order=order)
                model_id = store.save_model(
                    "simo", channel, model.order, model.ts_s, model.to_dict(),
                    options=model.options, fit=model.fit,
                    provenance={"trial_ids": [t.trial_id for t in trials],
                                "source": "lim-tui"})
            finally:
                store.close()
        except Exception as exc:  # reported on screen, never a traceback
            self.post_message(self.Identified(channel, error=f"{exc}"))
            return
        self.post_message(self.Identified(channel, model, model_id))

    def on_identify_screen_identified(self, msg: Identified) -> None:
        if msg.error:
            self._status(f"[red]channel {msg.channel}: {msg.error}[/]")
            return
        self.models[msg.channel] = msg.model
        self.model_ids[msg.channel] = msg.model_id
        m = msg.model
        self._status(f"channel {msg.channel}: model {msg.model_id}, order {m.order} "
                     f"({m.order_reason}), {len(m.estimation_ids)} trials estimated, "
                     f"{len(m.holdout_ids)} held out")
        self._draw_sv(m)
        self._fill_fits()

    def _draw_sv(self, model) -> None:
        plot = self.query_one("#sv-plot", PlotextPlot)
        plt = plot.plt
        plt.clear_figure()
        if model is None:
            plt.title("singular values (log10): identify a channel to see them")
            plot.refresh()
            return
        sv = [float(v) for v in model.singular_values if v > 0]
        logs = [math.log10(v) for v in sv]
        idx = list(range(1, len(logs) + 1))
        plt.title(f"singular values (log10), channel {self.channel}: order {model.order}")
        plt.plot(idx, logs, marker="braille", color="cyan")
        plt.scatter(idx, logs, marker="dot", color="cyan")
        plt.vline(model.order + 0.5, "yellow")
        plot.refresh()

    def _fill_fits(self) -> None:
        table = self.query_one("#fit-table", DataTable)
        table.clear()
        for channel, m in self.models.items():
            table.add_row(f"{channel} (SIMO #{self.model_ids[channel]})", str(m.order),
                          *[fit_text(m.fit.get(o)) for o in ("dx", "dy", "dpsi")], m.fit_on)

    @on(Button.Pressed, "#ident-export")
    def action_export(self) -> None:
        self.notify("merge/validate/export: waiting for lim.core's MIMO model API",
                    severity="warning")

    def action_merge(self) -> None:
        self.action_export()
