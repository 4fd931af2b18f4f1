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
        Binding("ctrl+g", "merge", "Merge & validate", id="identify.merge"),
        Binding("ctrl+e", "export", "Export", id="identify.export"),
    ]

    class Merged(Message):
        def __init__(self, model=None, model_id: int | None = None, fits=None,
                     error: str | None = None) -> None:
            super().__init__()
            self.model, self.model_id, self.fits, self.error = model, model_id, fits, error

    class Exported(Message):
        def __init__(self, path: str | None = None, error: str | None = None) -> None:
            super().__init__()
            self.path, self.error = path, error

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
            yield Button("Merge", id="ident-merge", compact=True)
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
        self.mimo = None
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
        if getattr(self, "mimo", None) is not None:
            for label, count, fit in self.mimo_fits:
                table.add_row(f"MIMO #{self.mimo_id}", str(self.mimo.order),
                              *[fit_text(fit.get(o)) for o in ("dx", "dy", "dpsi")],
                              f"{count} {label}")

    # -- merge, validate, export ------------------------------------------------------------

    @on(Button.Pressed, "#ident-merge")
    def action_merge(self) -> None:
        missing = [ch for ch in ("n", "delta") if ch not in self.models]
        if missing:
            self.notify(f"identify channel {' and '.join(missing)} first", severity="warning")
            return
        self._status("merging the SIMO models and validating the MIMO LIM…")
        self.merge_and_validate(dict(self.models))

    @work(thread=True, exclusive=True, group="identify")
    def merge_and_validate(self, simos: dict) -> None:
        try:
            from lim.core.export import model_to_dict
            from lim.core.lim_model import merge, validate

            names, speed = self.app.plant_facts_default()
            plant = self.app._default_plant
            op = {"n": plant.operating_point.inputs.get("n"),
                  "delta_deg": plant.operating_point.inputs.get("delta"), "u_mps": speed}
            model = merge([simos["n"], simos["delta"]], operating_point=op,
                          provenance={"plant_name": plant.name,
                                      "plant_hash": plant.parameter_hash(),
                                      "source": "lim-tui"})
            store = self.app.worker_store()
            try:
                model_id = store.save_model("mimo", None, model.order, model.ts_s,
                                            model_to_dict(model), provenance=model.provenance)
                fits = []
                held = [i for ch in ("n", "delta") for i in simos[ch].holdout_ids]
                both = store.approved_trials("both") or [
                    r["id"] for r in store.list_trials(channel="both", passed=True)]
                for label, ids in (("held-out approved trials", held),
                                   ("trials varying both inputs", both)):
                    if not ids:
                        continue
                    trials, dt_s = _full_trials(store, ids)
                    v = validate(model, trials, dt_s)
                    store.save_validation(model_id, v.fit, v.trial_ids, label)
                    fits.append((label, len(ids), v.fit))
            finally:
                store.close()
        except Exception as exc:  # reported on screen, never a traceback
            self.post_message(self.Merged(error=str(exc)))
            return
        self.post_message(self.Merged(model, model_id, fits))

    def on_identify_screen_merged(self, msg: Merged) -> None:
        if msg.error:
            self._status(f"[red]merge/validation failed: {msg.error}[/]")
            return
        self.mimo, self.mimo_id, self.mimo_fits = msg.model, msg.model_id, msg.fits
        self._fill_fits()
        self._status(f"MIMO LIM #{msg.model_id}: order {msg.model.order}, inputs "
                     f"{', '.join(msg.model.input_names)} · ctrl+e exports it")

    @on(Button.Pressed, "#ident-export")
    @on(Input.Submitted, "#ident-path")
    def action_export(self) -> None:
        if getattr(self, "mimo", None) is None:
            self.notify("merge the channels first (ctrl+g)", severity="warning")
            return
        path = self.query_one("#ident-path", Input).value.strip()
        if not path:
            self.notify("give a file name (.json, .mat or .npz)", severity="error")
            return
        self.export_model(self.mimo, path)

    @work(thread=True, exclusive=True, group="export")
    def export_model(self, model, path: str) -> None:
        try:
            from lim.core.export import export

            written = export(model, path)
        except Exception as exc:  # reported on screen, never a traceback
            self.post_message(self.Exported(error=str(exc)))
            return
        self.post_message(self.Exported(str(written)))

    def on_identify_screen_exported(self, msg: Exported) -> None:
        if msg.error:
            self._status(f"[red]export failed: {msg.error}[/]")
            return
        self.notify(f"model written to {msg.path}", timeout=5)
        self._status(f"MIMO LIM #{self.mimo_id} exported to {msg.path}")


def _full_trials(store, ids):
    """Trials with every input (for a MIMO model), and their step [s]."""
    from lim.core.identification import ChannelTrial

    out, dt_s = [], 0.1
    for i in ids:
        r = store.get_trial(i).result
        dt_s = float(r.t_s[1] - r.t_s[0])
        out.append(ChannelTrial(i, r.du, r.dy))
    return out, dt_s
