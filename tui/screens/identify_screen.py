"""Identification: a SIMO model per channel from its approved trials, the singular values
to choose the order, the fit per output; then merge, validate and export the MIMO LIM.

Identification reads the approved trials and runs the subspace method in a thread worker
(:mod:`lim.tui.services`, on the app's store); each model is saved in the store as soon as
it is identified.
"""

from __future__ import annotations

import math
from pathlib import Path

from rich.text import Text
from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.message import Message
from textual.widgets import Button, DataTable, Header, Input, Label, Select, Static
from textual_plotext import PlotextPlot

from lim.core.base.errors import BadInput
from lim.core.base.output_file import check_output
from lim.core.base.usertext import clean
from lim.tui.markup import escape
from lim.tui.screens.base import LimScreen
from lim.tui.screens.modals import ConfirmScreen
from lim.tui.services import export_model as write_model
from lim.tui.services import identify_channel, merge_with_fits
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.wording import field_message


def pole_flag(checks: dict) -> str:
    """" UNSTABLE" when the checks found an unstable pole."""
    return " UNSTABLE" if (checks.get("poles") or {}).get("unstable") else ""


def fit_text(value) -> Text:
    """A fit [%] coloured by quality; ``None`` (not excited) as such."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return Text("not excited", style="dim")
    style = "green" if value >= 80 else ("yellow" if value >= 50 else "red")
    return Text(f"{value:.1f}", style=style)


class IdentifyScreen(LimScreen):
    """Identify each channel, choose the order, merge, validate, export."""

    DEFAULT_CSS = """
    IdentifyScreen #ident-controls {
        height: 1;
        margin: 1 0;
    }

    IdentifyScreen #ident-controls Label {
        padding: 0 1 0 1;
    }

    IdentifyScreen #ident-order {
        width: 10;
    }

    IdentifyScreen #ident-path {
        width: 1fr;
    }

    IdentifyScreen #ident-body {
        height: 1fr;
    }

    IdentifyScreen #sv-plot {
        width: 35%;
    }

    IdentifyScreen #fit-table {
        width: 65%;
    }

    IdentifyScreen #ident-status {
        height: auto;
        max-height: 3;
        padding: 0 1;
        color: $text-muted;
    }
    """

    BINDINGS = [
        Binding("ctrl+r", "identify", "Identify", id="identify.run"),
        Binding("ctrl+g", "merge", "Merge & validate", id="identify.merge"),
        # priority: a text field (the file name) would take ctrl+e as "end of line"
        Binding("ctrl+e", "export", "Export", id="identify.export", priority=True),
        Binding("p", "plots", "Model plots", id="identify.plots"),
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
            channels = self.lim.plant_info.channel_names
            yield Select([(c, c) for c in channels], value=channels[0], allow_blank=False,
                         id="ident-channel", compact=True)
            yield Label("order")
            yield Input(placeholder="default", id="ident-order", compact=True)
            yield Button("Identify", id="ident-run", variant="primary", compact=True)
            yield Button("Merge", id="ident-merge", compact=True)
            yield Label(" file")
            yield Input("lim-model.json", id="ident-path", compact=True)
            yield Button("Export", id="ident-export", compact=True)
        with Horizontal(id="ident-body"):
            yield PlotextPlot(id="sv-plot")
            yield DataTable(id="fit-table", cursor_type="row", zebra_stripes=True)
        yield Static("", id="ident-status")
        yield LimFooter()

    def on_mount(self) -> None:
        table = self.query_one("#fit-table", DataTable)
        table.add_column("model", key="model")
        table.add_column("order", key="order")
        for name in self.lim.plant_info.output_names:
            table.add_column(f"{name} [%]", key=name)
        table.add_column("on", key="on")
        self.models: dict[str, object] = {}
        self.mimo = None
        self.model_ids: dict[str, int] = {}
        self._status()
        self._draw_sv(None)

    def on_screen_resume(self) -> None:
        self._status(getattr(self, "_last_extra", ""))  # counts again, the message kept

    @property
    def channel(self) -> str:
        return self.query_one("#ident-channel", Select).value

    def _status(self, extra: str = "") -> None:
        store = self.lim.store
        if store is None:
            return
        self._last_extra = extra
        counts = store.trials.count_by_channel()
        parts = [f"{ch}: {counts.get(ch, {}).get('approved', 0)} approved"
                 for ch in self.lim.plant_info.channel_names]
        self.query_one("#ident-status", Static).update(
            " · ".join(parts) + " · ctrl+r identifies the channel (order: blank = the batch "
            "default, auto = from the singular values)"
            + (f"\n{extra}" if extra else ""))

    def _order(self) -> int | str | None:
        """``None``: the batch default; ``"auto"``: from the singular values; else the order."""
        text = self.query_one("#ident-order", Input).value.strip().lower()
        if not text:
            return None
        if text == "auto":
            return "auto"
        try:
            order = int(text)
        except ValueError:
            raise ValueError(f"order: a whole number or auto, got {text!r}") from None
        if order < 1:
            raise ValueError(f"order: at least 1, got {order}")
        return order

    @on(Button.Pressed, "#ident-run")
    def action_identify(self) -> None:
        try:
            order = self._order()
        except ValueError as exc:
            self.notify(escape(field_message(exc)), severity="error")
            return
        channel = self.channel
        self._status(f"identifying channel {channel}…")
        self.identify(channel, order)

    @work(thread=True, exclusive=True, group="identify")
    def identify(self, channel: str, order: int | str | None) -> None:
        try:
            ident = identify_channel(self.lim.store, self.lim.plant_info, channel, order)
        except Exception as exc:  # reported on screen, never a traceback
            self.post_message(self.Identified(channel, error=field_message(exc)))
            return
        self.post_message(self.Identified(channel, ident.model, ident.model_id))

    def on_identify_screen_identified(self, msg: Identified) -> None:
        if msg.error:
            self._status(f"[red]channel {msg.channel}: {escape(msg.error)}[/]")
            return
        self.models[msg.channel] = msg.model
        self.model_ids[msg.channel] = msg.model_id
        m = msg.model
        rec = m.identification
        warn = "".join(f"\n[yellow]warning:[/] {escape(clean(w))}" for w in m.checks["warnings"])
        self._status(f"channel {msg.channel}: model {msg.model_id}, {rec['method']}, order "
                     f"{m.order} ({escape(clean(rec.get('order_reason', '')))}), "
                     f"{len(rec['estimation_ids'])} trials estimated, "
                     f"{len(rec['holdout_ids'])} held out{warn}")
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
        rec = model.identification
        scan = rec.get("order_scan")
        if scan:  # structured: the held-out 60-s fit of each rate order tried
            orders = [s["order"] for s in scan]
            scores = [max(s["score"], -100.0) for s in scan]
            plt.title(f"order scan, channel {self.channel}: held-out 60-s fit [%] by rate order "
                      f"(chosen {rec['order']})")
            plt.plot(orders, scores, marker="braille", color="cyan")
            plt.scatter(orders, scores, marker="dot", color="cyan")
            plt.vline(rec["order"], "yellow")
        else:
            sv = [float(v) for v in rec.get("singular_values", []) if v > 0]
            logs = [math.log10(v) for v in sv]
            idx = list(range(1, len(logs) + 1))
            plt.title(f"singular values (log10), channel {self.channel}: order {model.order}")
            if logs:
                plt.plot(idx, logs, marker="braille", color="cyan")
                plt.scatter(idx, logs, marker="dot", color="cyan")
                plt.vline(model.order + 0.5, "yellow")
        plot.refresh()

    def _fill_fits(self) -> None:
        table = self.query_one("#fit-table", DataTable)
        table.clear()
        outputs = self.lim.plant_info.output_names
        for channel, m in self.models.items():
            fit = m.checks["from_rest"]["pooled"]
            table.add_row(f"{channel} (#{self.model_ids[channel]})", str(m.order),
                          *[fit_text(fit.get(o)) for o in outputs],
                          f"from rest, {m.checks['on']}" + pole_flag(m.checks))
        if getattr(self, "mimo", None) is not None:
            for label, count, fit in self.mimo_fits:
                table.add_row(f"MIMO #{self.mimo_id}", str(self.mimo.order),
                              *[fit_text(fit.get(o)) for o in outputs],
                              f"{count} {label}")

    def action_plots(self) -> None:
        """Step, Bode and poles of the model just made: the merged LIM once there is one,
        else the shown channel's model."""
        model_id = getattr(self, "mimo_id", None) if getattr(self, "mimo", None) is not None \
            else self.model_ids.get(self.channel)
        if model_id is None:
            self.notify("identify a channel first (ctrl+r)", severity="warning")
            return
        # lazy: the plots screen and its tabs, on the first p (identification opens without)
        from lim.tui.screens.model_plots_screen import ModelPlotsScreen

        self.app.push_screen(ModelPlotsScreen(model_id))

    # -- merge, validate, export ------------------------------------------------------------

    @on(Button.Pressed, "#ident-merge")
    def action_merge(self) -> None:
        missing = [ch for ch in self.lim.plant_info.channel_names if ch not in self.models]
        if missing:
            self.notify(f"identify channel {' and '.join(missing)} first", severity="warning")
            return
        self._status("merging the SIMO models and validating the MIMO LIM…")
        self.merge_and_validate(dict(self.models), dict(self.model_ids))

    @work(thread=True, exclusive=True, group="identify")
    def merge_and_validate(self, simos: dict, model_ids: dict) -> None:
        try:
            # the models shown on this screen, not whatever another process stored last
            model_id, model, fits = merge_with_fits(self.lim.store, model_ids)
        except Exception as exc:  # reported on screen, never a traceback
            self.post_message(self.Merged(error=field_message(exc)))
            return
        self.post_message(self.Merged(model, model_id, fits))

    def on_identify_screen_merged(self, msg: Merged) -> None:
        if msg.error:
            self._status(f"[red]merge/validation failed: {escape(msg.error)}[/]")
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
        if not Path(path).expanduser().is_file():
            self.export_model(self.mimo_id, path)
            return
        try:  # never offer to replace what may not be replaced (the database, its WAL)
            check_output(Path(path).expanduser(), overwrite=True,
                         protected=[self.lim.store.path])
        except BadInput as exc:
            self._status(f"[red]not exported: {escape(field_message(exc))}[/]")
            return

        model_id = self.mimo_id

        def answered(replace: bool | None) -> None:
            if replace:
                self.export_model(model_id, path, overwrite=True)
            else:
                self._status(f"not exported: {escape(clean(path))} exists and was kept")

        self.app.push_screen(ConfirmScreen(
            f"{clean(path)} exists.\n\nReplace it with MIMO LIM #{self.mimo_id}?",
            yes="Replace", no="Keep it", screen_id="confirm-overwrite"), answered)

    @work(thread=True, exclusive=True, group="export")
    def export_model(self, model_id: int, path: str, overwrite: bool = False) -> None:
        try:
            # the stored model, as lim-core export writes it, and the export recorded
            written = write_model(self.lim.store, model_id, path, overwrite,
                                  self.lim.reviewer)
        except Exception as exc:  # reported on screen, never a traceback
            self.post_message(self.Exported(error=field_message(exc)))
            return
        self.post_message(self.Exported(str(written)))

    def on_identify_screen_exported(self, msg: Exported) -> None:
        if msg.error:
            self._status(f"[red]export failed: {escape(msg.error)}[/]")
            return
        self.notify(f"model written to {escape(clean(msg.path))}", timeout=5)
        self._status(f"MIMO LIM #{self.mimo_id} exported to {escape(clean(msg.path))} "
                     "(recorded: the MPC screen, k, starts with it)")
