"""Step, frequency and poles of one stored model (issue 10, Add 3).

Three views, one key each:

1. **Step**: the held step of each channel's input (its declared typical deviation, up and
   down) of the model against the nonlinear plant, as the model checks simulate them
   (:func:`lim.core.ident.checks.held_step_response`), one plot per output the channel
   drives, with the signed error at the check times;
2. **Bode**: the magnitude of each input-output pair's frequency response
   (:func:`lim.core.ident.analysis.frequency_magnitude`), one plot per model input;
3. **Poles**: the pole map with the unit circle, the integrators and any unstable pole
   marked (:func:`lim.core.ident.checks.pole_report`).

An unstable model is flagged in the header line of every view. The model, its poles and its
frequency response are read and computed in a thread worker, then the plant's held steps
(a few hundred ms each): :func:`lim.tui.services.load_view` and
:func:`lim.tui.services.step_panels`; the screen stays responsive meanwhile.
"""

from __future__ import annotations

import numpy as np
from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical
from textual.message import Message
from textual.widgets import DataTable, Header, Static, TabbedContent, TabPane

from lim.core.base.usertext import clean
from lim.tui.markup import escape
from lim.tui.plotting import downsample, points_for_width
from lim.tui.screens.base import LimScreen
from lim.tui.services import OFF_SCALE, ModelView, StepPanel, load_view, step_panels
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.widgets.pole_map import PoleMap
from lim.tui.widgets.titles import TitledPlot

MIN_DB = -200.0
"""A pair whose magnitude stays below this [dB] everywhere is structurally zero: not drawn."""

COLORS = ("cyan", "magenta", "green", "yellow", "blue", "red")


def _pct(error: float | None) -> str:
    """A signed error [%] to one decimal, never "-0.0%"."""
    if error is None:
        return "-"
    return "0.0%" if abs(error) < 0.05 else f"{error:+.1f}%"


def stability_text(poles: dict) -> tuple[str, bool]:
    """A line about the poles (markup) and whether the model is unstable."""
    if poles["unstable"]:
        return (f"UNSTABLE: {poles['unstable']} pole(s) outside the unit circle, spectral "
                f"radius {poles['spectral_radius']:.4f}: a growing mode, not fit for an MPC",
                True)
    ints = poles["integrators"]
    return (f"stable: {ints} integrator(s) at z = 1, largest other pole "
            f"{poles['max_non_integrator']:.4f}", False)


# ------------------------------------------------------------------ the screen

class ModelPlotsScreen(LimScreen):
    """Step against the plant, Bode magnitude and pole map of stored model ``model_id``."""

    DEFAULT_CSS = """
    ModelPlotsScreen #mp-info, ModelPlotsScreen #mp-flag {
        height: 1; padding: 0 1; background: $boost; text-wrap: nowrap;
        text-overflow: ellipsis;
    }
    ModelPlotsScreen #mp-flag.unstable { background: $error; color: $text; text-style: bold; }
    ModelPlotsScreen TabbedContent { height: 1fr; }
    ModelPlotsScreen TabPane { padding: 0; }
    ModelPlotsScreen .mp-grid { height: 1fr; grid-size: 2; grid-gutter: 0 1; }
    ModelPlotsScreen .mp-grid.single { grid-size: 1; grid-rows: 1fr 6; }
    ModelPlotsScreen #mp-bode-grid.single { grid-rows: 1fr; }
    ModelPlotsScreen #mp-step-errors { height: auto; max-height: 8; }
    ModelPlotsScreen #mp-step-note, ModelPlotsScreen #mp-bode-note {
        height: auto; max-height: 2; padding: 0 1; color: $text-muted;
    }
    ModelPlotsScreen #mp-poles-body { height: 1fr; }
    ModelPlotsScreen #mp-poles { width: 1fr; }
    ModelPlotsScreen #mp-pole-table { width: 44; max-width: 50%; }
    """

    BINDINGS = [
        Binding("1", "view('mp-step')", "Step", id="model_plots.step"),
        Binding("2", "view('mp-bode')", "Bode", id="model_plots.bode"),
        Binding("3", "view('mp-pole-tab')", "Poles", id="model_plots.poles"),
        Binding("escape", "close", "Back", id="model_plots.back"),
    ]

    class Loaded(Message):
        def __init__(self, view: ModelView | None = None, error: str | None = None) -> None:
            super().__init__()
            self.view, self.error = view, error

    class Steps(Message):
        def __init__(self, panels: list, note: str | None = None,
                     error: str | None = None) -> None:
            super().__init__()
            self.panels, self.note, self.error = panels, note, error

    def __init__(self, model_id: int) -> None:
        super().__init__()
        self.model_id = int(model_id)
        self.view: ModelView | None = None
        self.panels: list[StepPanel] = []
        self.unstable = False

    def compose(self) -> ComposeResult:
        yield Header()
        yield Static(f"model #{self.model_id}: reading…", id="mp-info")
        yield Static("", id="mp-flag")
        with TabbedContent(id="mp-tabs"):
            with TabPane("1 Step vs plant", id="mp-step"):
                with Vertical():
                    yield Grid(id="mp-step-grid", classes="mp-grid")
                    yield Static("held steps of model and plant: simulating…",
                                 id="mp-step-note")
            with TabPane("2 Bode", id="mp-bode"):
                with Vertical():
                    yield Grid(id="mp-bode-grid", classes="mp-grid")
                    yield Static("", id="mp-bode-note")
            with TabPane("3 Poles", id="mp-pole-tab"):
                with Horizontal(id="mp-poles-body"):
                    yield PoleMap(id="mp-poles")
                    yield DataTable(id="mp-pole-table", cursor_type="row",
                                    zebra_stripes=True)
        yield LimFooter()

    def on_mount(self) -> None:
        self.title = f"Model #{self.model_id}: step, frequency, poles"
        table = self.query_one("#mp-pole-table", DataTable)
        table.add_columns("pole", "|z|", "class")
        self.compute(self.model_id)

    # -- work ------------------------------------------------------------------------------

    @work(thread=True, exclusive=True, group="model-plots")
    def compute(self, model_id: int) -> None:
        store = self.lim.store
        try:
            view = load_view(store, model_id)
        except Exception as exc:  # shown on screen, never a traceback
            self.post_message(self.Loaded(error=clean(exc)))
            return
        self.post_message(self.Loaded(view))
        try:
            panels, note = step_panels(store, view.model)
        except Exception as exc:  # shown on screen, never a traceback
            self.post_message(self.Steps([], error=clean(exc)))
            return
        self.post_message(self.Steps(panels, note))

    # -- showing ---------------------------------------------------------------------------

    def on_model_plots_screen_loaded(self, msg: Loaded) -> None:
        info = self.query_one("#mp-info", Static)
        if msg.error:
            info.update(f"[red]model #{self.model_id}: {escape(msg.error)}[/]")
            self.query_one("#mp-step-note", Static).update("")
            self.query_one(PoleMap).show_message("no model")
            return
        self.view = v = msg.view
        m = v.model
        kind = (f"channel {m.channel}" if m.channel else "MIMO (merged)")
        text, self.unstable = stability_text(v.poles)
        flag = self.query_one("#mp-flag", Static)
        flag.set_class(self.unstable, "unstable")
        flag.update(text)
        plant = f" · plant {v.plant_name}" if v.plant_name else ""
        info.update(escape(clean(
            f"model #{v.model_id} · {kind} · order {m.order} · Ts {m.ts_s:g} s · "
            f"{', '.join(m.input_names)} → {', '.join(m.fitted_outputs)}{plant}")))
        self._show_poles(v)
        self._show_bode(v)

    def _show_poles(self, v: ModelView) -> None:
        p = v.poles
        self.query_one(PoleMap).show(p["poles"], p["classes"],
                                     "UNSTABLE" if p["unstable"] else "poles",
                                     f"spectral radius {p['spectral_radius']:.4f}")
        table = self.query_one("#mp-pole-table", DataTable)
        table.clear()
        order = np.argsort(-np.abs(p["poles"]), kind="stable")
        for k in order:
            z, cls = p["poles"][k], p["classes"][k]
            sign = "+" if z.imag >= 0 else "-"
            style = {"unstable": "bold red", "integrator": "yellow"}.get(cls, "")
            table.add_row(f"{z.real:.4f} {sign} {abs(z.imag):.4f}j", f"{abs(z):.4f}",
                          Text(cls, style=style))

    def _show_bode(self, v: ModelView) -> None:
        grid = self.query_one("#mp-bode-grid", Grid)
        grid.remove_children()
        b = v.bode
        m = v.model
        omega = np.log10(b["omega_rad_s"])
        plots, quiet = [], []
        for i, name in enumerate(b["input_names"]):
            plot = TitledPlot(classes="mp-bode-plot")
            plots.append((plot, i, name))
        grid.set_class(len(plots) == 1, "single")
        grid.mount(*[p for p, _, _ in plots])
        for plot, i, name in plots:
            plt = plot.plt
            plt.clear_figure()
            unit = m.input_units[i] or "-"
            plot.set_title(f"|{name} [{unit}] → outputs| [dB]", "vs log10 ω [rad/s]")
            for j, out in enumerate(b["output_names"]):
                db = b["magnitude_db"][j, i]
                ok = np.isfinite(db)
                if not m.excited[j] or not ok.any() or np.max(db[ok]) < MIN_DB:
                    quiet.append(f"{name} → {out}")
                    continue
                plt.plot(omega[ok].tolist(), db[ok].tolist(), marker="braille",
                         color=COLORS[j % len(COLORS)],
                         label=clean(f"{out} [{m.output_units[j]}]"))
            plt.xlim(float(omega[0]), float(omega[-1]))
            plot.refresh()
        nyq = float(b["omega_rad_s"][-1])
        self.query_one("#mp-bode-note", Static).update(escape(clean(
            f"from 1e-3 rad/s to the Nyquist frequency {nyq:.3g} rad/s (Ts {m.ts_s:g} s)"
            + (f" · not drawn (not excited or zero): {', '.join(quiet)}" if quiet else ""))))

    def on_model_plots_screen_steps(self, msg: Steps) -> None:
        note = self.query_one("#mp-step-note", Static)
        if msg.error:
            note.update(f"[red]held steps failed: {escape(msg.error)}[/]")
            return
        self.panels = msg.panels
        grid = self.query_one("#mp-step-grid", Grid)
        grid.remove_children()
        if not msg.panels:
            note.update(escape(msg.note or "no held steps: the model drives no output its "
                                            "channels excite"))
            return
        widgets = [TitledPlot(classes="mp-step-plot") for _ in msg.panels]
        table = DataTable(id="mp-step-errors", cursor_type="row", zebra_stripes=True)
        grid.set_class(len(widgets) == 1, "single")
        grid.mount(*widgets, table)
        for plot, panel in zip(widgets, msg.panels, strict=True):
            self._draw_step(plot, panel)
        times = msg.panels[0].times_s
        table.add_columns("error at", *[f"{t:g} s" for t in times])
        for panel in msg.panels:
            for amp, errs in panel.errors():
                table.add_row(Text(clean(f"{panel.channel} {amp:+g} → {panel.output}")),
                              *[_pct(e) for e in errs])
        text = ("model (yellow) against the nonlinear plant (cyan), held steps from rest; "
                "error = 100 (model - plant) / |plant| at the check times")
        if msg.note:
            text += f" · {msg.note}"
        note.update(escape(clean(text)))

    def _draw_step(self, plot: TitledPlot, panel: StepPanel) -> None:
        plt = plot.plt
        plt.clear_figure()
        unit = "" if panel.channel_unit in ("", "-") else f" {panel.channel_unit}"
        amp = abs(panel.responses[0][0])
        off_scale = panel.off_scale()
        step = f"after {panel.channel} ±{amp:g}{unit}"
        name = f"{panel.output} [{panel.output_unit}]"
        if off_scale:  # said first: it must survive a narrow plot
            plot.set_title(f"{name}: model off scale", step)
        else:
            plot.set_title(f"{name} {step}")
        width = max(plot.size.width, 60)
        for k, (_amp, tp, plant, tm, model) in enumerate(panel.responses):
            ts, ys = downsample(tp, plant, points_for_width(width))
            plt.plot(ts.tolist(), ys.tolist(), color="cyan", marker="braille",
                     label="plant" if k == 0 else None)
            plt.plot(tm.tolist(), model.tolist(), color="yellow", marker="braille",
                     label="model" if k == 0 else None)
        for t in panel.times_s:
            plt.vline(t, "gray")
        plt.xlim(0.0, float(max(panel.times_s)))
        if off_scale:  # a growing model would flatten the plant to a line
            plt.ylim(-OFF_SCALE * panel.plant_peak(), OFF_SCALE * panel.plant_peak())
        plot.refresh()

    # -- keys ------------------------------------------------------------------------------

    def action_view(self, tab: str) -> None:
        self.query_one("#mp-tabs", TabbedContent).active = tab

    def action_close(self) -> None:
        self.dismiss()
