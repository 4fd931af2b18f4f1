"""A model against data: one trial's measured outputs with the model's simulation and k-step
prediction, the residuals, and the residual analysis of MATLAB's ``resid``.

The trials offered are those the model was checked on (held out from its estimation, and the
combined trials of a merge's validation) first, then the trials it was estimated on, marked
so. Per output: measured, simulated (from rest, or from the estimated initial state for a
trial that does not start at rest) and predicted k steps ahead (moving-horizon observer of
the model checks); the residual (measured - simulated, and measured - predicted); the
residual's autocorrelation and its cross-correlation with each model input, with the 99 %
band of white residuals independent of the input (:func:`lim.core.ident.analysis.
residual_analysis`), of the residual from rest or of the k-step one (``r`` toggles; the tab
and the plot titles say which). Computed in a thread worker; ``n`` / ``p`` walk the trials,
``k`` the horizon, ``o`` one output (on a terminal under 32 rows, one output at a time from
the start).
"""

from __future__ import annotations

import numpy as np
from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.reactive import var
from textual.widgets import Header, Label, Select, Static, TabbedContent, TabPane
from textual_plotext import PlotextPlot

from lim.core.base.usertext import clean
from lim.tui.markup import escape
from lim.tui.screens.base import LimScreen
from lim.tui.services import model_for_data, predict_trial
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.widgets.model_figures import unstable_banner

MAX_LAG = 25
"""Lags of the residual analysis [samples at the model's sample time] (MATLAB's default)."""

CONFIDENCE = 0.99

SMALL_HEIGHT = 32
"""Below this many terminal rows the plots show one output at a time (``o`` the next)."""


class ModelDataScreen(LimScreen):
    """The stored model ``model_id`` against a trial."""

    DEFAULT_CSS = """
    ModelDataScreen #md-controls {
        height: 1;
        margin: 1 0 0 0;
    }

    ModelDataScreen #md-controls Label {
        padding: 0 1;
    }

    ModelDataScreen #md-trial {
        width: 1fr;
        max-width: 60;
    }

    ModelDataScreen #md-horizon {
        width: 14;
    }

    ModelDataScreen #md-info {
        height: 2;
        padding: 0 1;
        background: $boost;
    }

    ModelDataScreen TabbedContent {
        height: 1fr;
    }

    ModelDataScreen TabPane {
        padding: 0;
        height: 1fr;
    }

    ModelDataScreen .md-col {
        width: 1fr;
        height: 1fr;
    }

    ModelDataScreen PlotextPlot {
        height: 1fr;
        min-height: 4;
    }
    """

    BINDINGS = [
        Binding("escape", "app.pop_screen", "Back", id="data.back"),
        Binding("n", "step_trial(1)", "Next trial", id="data.next"),
        Binding("p", "step_trial(-1)", "Previous trial", id="data.previous"),
        Binding("k", "next_horizon", "Horizon", id="data.horizon"),
        Binding("r", "toggle_residuals", "Resid: from rest / k-step",
                id="data.residuals", show=False),
        Binding("o", "focus_output", "One output", id="data.output"),
        Binding("t", "next_tab", "Next tab", id="data.tab"),
    ]

    focus_index: var[int | None] = var(None, init=False)
    """The one output shown (``o``), ``None`` for every output."""
    residuals = var("simulated", init=False)
    """The residuals analysed: of the simulation (from rest) or of the prediction (``r``)."""

    class Loaded(Message):
        def __init__(self, model=None, summary: dict | None = None, choices=None,
                     error: str | None = None) -> None:
            super().__init__()
            self.model, self.summary, self.choices, self.error = model, summary, choices, error

    class Computed(Message):
        def __init__(self, trial_id: int, prediction=None, correlations=None,
                     error: str | None = None) -> None:
            super().__init__()
            self.trial_id, self.prediction = trial_id, prediction
            self.correlations = correlations
            self.error = error

    def __init__(self, model_id: int, trial_id: int | None = None) -> None:
        super().__init__()
        self.model_id = model_id
        self.initial_trial = trial_id
        self.model = None
        self.summary: dict = {}
        self.choices: list[tuple[int, str]] = []
        self.horizons: list[float] = []
        self.horizon_s: float | None = None
        self.prediction = None
        self.correlation = None
        """The residual analysis shown (of :attr:`residuals`)."""
        self.correlations: dict = {}
        """Residuals ("simulated", "predicted") -> their analysis, or the text of why not."""
        self.trial_id: int | None = None

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="md-controls"):
            yield Label("trial")
            yield Select([], id="md-trial", compact=True, prompt="loading…")
            yield Label("ahead")
            yield Select([], id="md-horizon", compact=True, allow_blank=True, prompt="-")
        yield Static(f"model #{self.model_id}: loading…", id="md-info")
        with TabbedContent(id="md-tabs"):
            with TabPane("measured vs model", id="tab-fit"):
                yield Vertical(id="md-fit", classes="md-col")
            with TabPane("residuals", id="tab-resid"):
                yield Vertical(id="md-resid", classes="md-col")
            with TabPane("residual analysis", id="tab-corr"):
                with Horizontal():
                    yield Vertical(id="md-auto", classes="md-col")
                    yield Vertical(id="md-cross", classes="md-col")
        yield LimFooter()

    def on_mount(self) -> None:
        self.load()

    # -- loading -----------------------------------------------------------------------------

    @work(thread=True, exclusive=True, group="model-data")
    def load(self) -> None:
        try:
            model, summary, choices = model_for_data(self.lim.store, self.model_id)
        except Exception as exc:  # reported on screen, never a traceback
            self.post_message(self.Loaded(error=clean(exc)))
            return
        self.post_message(self.Loaded(model, summary, choices))

    def on_model_data_screen_loaded(self, msg: Loaded) -> None:
        info = self.query_one("#md-info", Static)
        if msg.error:
            info.update(f"[red]model #{self.model_id}: {escape(msg.error)}[/]")
            return
        self.model, self.summary, self.choices = msg.model, msg.summary, msg.choices
        self.horizons = msg.summary["horizons"]
        self.horizon_s = 60.0 if 60.0 in self.horizons else self.horizons[-1]
        self._make_plots()
        if self.app.size.height < SMALL_HEIGHT:  # one output at a time (o: the next)
            self.focus_index = next((k for k, e in enumerate(self.model.excited) if e), 0)
        horizon = self.query_one("#md-horizon", Select)
        horizon.set_options([(f"{h:g} s", h) for h in self.horizons])
        horizon.value = self.horizon_s
        select = self.query_one("#md-trial", Select)
        if not self.choices:
            info.update(self._model_line() + "\nno trials to show: the model records none "
                        "(held out, checked or estimated)")
            return
        select.set_options([(f"#{tid} {escape(clean(why))}", tid) for tid, why in self.choices])
        ids = [tid for tid, _ in self.choices]
        first = self.initial_trial if self.initial_trial in ids else ids[0]
        select.value = first  # Select.Changed starts the computation

    def _make_plots(self) -> None:
        names = self.model.output_names
        for box, prefix in (("#md-fit", "fit"), ("#md-resid", "res"), ("#md-auto", "auto"),
                            ("#md-cross", "cross")):
            self.query_one(box, Vertical).mount_all(
                [PlotextPlot(id=f"{prefix}-{k}") for k in range(len(names))])

    def _model_line(self) -> str:
        s = self.summary
        kind = (s["channel"] if s["kind"] == "simo" else
                ("MIMO coupled" if s["coupled"] else "MIMO"))
        return (f"model #{s['id']} {escape(clean(kind))}, order {s['order']}, Ts "
                f"{self.model.ts_s:g} s" + unstable_banner(s))

    # -- choosing ----------------------------------------------------------------------------

    @on(Select.Changed, "#md-trial")
    def trial_changed(self, event: Select.Changed) -> None:
        if event.value is Select.BLANK or event.value is None:
            return
        self.trial_id = int(event.value)
        self.compute_now()

    @on(Select.Changed, "#md-horizon")
    def horizon_changed(self, event: Select.Changed) -> None:
        if event.value is Select.BLANK or event.value is None:
            return
        if float(event.value) != self.horizon_s:
            self.horizon_s = float(event.value)
            self.compute_now()

    def compute_now(self) -> None:
        if self.model is None or self.trial_id is None:
            return
        why = dict(self.choices).get(self.trial_id, "")
        self.query_one("#md-info", Static).update(
            self._model_line() + f"\ntrial #{self.trial_id} ({escape(clean(why))}): computing…")
        self.compute(self.trial_id, self.horizon_s)

    def action_step_trial(self, step: int) -> None:
        if not self.choices or self.trial_id is None:
            return
        ids = [tid for tid, _ in self.choices]
        k = (ids.index(self.trial_id) + step) % len(ids) if self.trial_id in ids else 0
        self.query_one("#md-trial", Select).value = ids[k]

    def action_next_horizon(self) -> None:
        if not self.horizons:
            return
        k = (self.horizons.index(self.horizon_s) + 1) % len(self.horizons)
        self.query_one("#md-horizon", Select).value = self.horizons[k]

    def action_focus_output(self) -> None:
        if self.model is None:
            return
        p = len(self.model.output_names)
        self.focus_index = 0 if self.focus_index is None else (
            None if self.focus_index + 1 >= p else self.focus_index + 1)
        which = ("every output" if self.focus_index is None
                 else self.model.output_names[self.focus_index])
        self.notify(f"showing {escape(clean(which))} (o: next)", timeout=2)

    def watch_focus_index(self) -> None:
        for prefix in ("fit", "res", "auto", "cross"):
            for k in range(len(self.model.output_names)):
                self.query_one(f"#{prefix}-{k}", PlotextPlot).display = (
                    self.focus_index is None or self.focus_index == k)

    def action_toggle_residuals(self) -> None:
        """Analyse the other residuals: from rest (or the estimated x0) / k steps ahead."""
        self.residuals = "predicted" if self.residuals == "simulated" else "simulated"
        if self.prediction is not None:
            self.notify(f"residual analysis: the residuals {self._residual_name()} (r: the "
                        "others)", timeout=3)

    def watch_residuals(self) -> None:
        if self.prediction is not None:
            self._pick_correlation()
            self.draw()

    def _residual_name(self) -> str:
        """The residuals analysed, as the tab and the titles name them."""
        pr = self.prediction
        if self.residuals == "predicted":
            return f"{pr['horizon_s']:g} s ahead" if pr else "k steps ahead"
        return "from x0 est." if pr and pr["x0_estimated"] else "from rest"

    def _pick_correlation(self) -> None:
        """The analysis of the residuals chosen (``None`` when they cannot be analysed), and
        the tab's label naming them."""
        corr = self.correlations.get(self.residuals)
        self.correlation = corr if isinstance(corr, dict) else None
        self.query_one("#md-tabs", TabbedContent).get_tab("tab-corr").label = (
            f"residual analysis: {self._residual_name()} (r)")

    def action_next_tab(self) -> None:
        tabs = self.query_one("#md-tabs", TabbedContent)
        order = ["tab-fit", "tab-resid", "tab-corr"]
        tabs.active = order[(order.index(tabs.active) + 1) % len(order)]

    # -- computing ---------------------------------------------------------------------------

    @work(thread=True, exclusive=True, group="model-data")
    def compute(self, trial_id: int, horizon_s: float) -> None:
        try:
            # both residuals' analyses: r switches between them at once
            pred, corrs = predict_trial(self.lim.store, self.model, trial_id, horizon_s,
                                        MAX_LAG, CONFIDENCE, self.lim.plant_info)
        except Exception as exc:  # reported on screen, never a traceback
            self.post_message(self.Computed(trial_id, error=clean(exc)))
            return
        self.post_message(self.Computed(trial_id, pred, corrs))

    def on_model_data_screen_computed(self, msg: Computed) -> None:
        if msg.trial_id != self.trial_id:
            return  # an older choice finished late
        info = self.query_one("#md-info", Static)
        why = dict(self.choices).get(msg.trial_id, "")
        if msg.error:
            info.update(self._model_line() + f"\n[red]trial #{msg.trial_id}: "
                        f"{escape(msg.error)}[/]")
            return
        self.prediction, self.correlations = msg.prediction, msg.correlations
        self._pick_correlation()
        pr = msg.prediction
        fits = []
        for k, name in enumerate(pr["output_names"]):
            if not pr["excited"][k]:
                continue
            fits.append(f"{escape(clean(name))} {_pct(pr['fit_simulated'][k])} / "
                        f"{_pct(pr['fit_predicted'][k])}")
        start = "from the estimated x0" if pr["x0_estimated"] else "from rest"
        info.update(self._model_line() + f"\ntrial #{msg.trial_id} ({escape(clean(why))}): "
                    f"fit [%] {start} / {pr['horizon_s']:g} s ahead: " + ", ".join(fits))
        self.draw()

    def draw(self) -> None:
        pr = self.prediction
        t = pr["t_s"]
        start = "x0 est." if pr["x0_estimated"] else "from rest"
        ahead = f"{pr['horizon_s']:g} s ahead"
        units = dict(zip(self.model.output_names, self.model.output_units, strict=True))
        for k, name in enumerate(pr["output_names"]):
            label = clean(name) + (f" [{clean(units[name])}]" if units.get(name) else "")
            quiet = "" if pr["excited"][k] else " (not excited by this model)"
            y, sim, prd = pr["measured"][:, k], pr["simulated"][:, k], pr["predicted"][:, k]
            ok = np.isfinite(prd)
            plot = self.query_one(f"#fit-{k}", PlotextPlot)
            plt = plot.plt
            plt.clear_figure()
            plt.title(f"{label}: fit {start} {_pct(pr['fit_simulated'][k])} %, {ahead} "
                      f"{_pct(pr['fit_predicted'][k])} %{quiet}")
            plt.plot(t, y, label="measured", color="white", marker="braille")
            plt.plot(t, sim, label=start, color="cyan", marker="braille")
            if ok.any():
                plt.plot(t[ok], prd[ok], label=ahead, color="orange", marker="braille")
            _yticks(plt, y, sim, prd[ok])
            plot.refresh()

            plot = self.query_one(f"#res-{k}", PlotextPlot)
            plt = plot.plt
            plt.clear_figure()
            plt.title(f"{label}: residual (measured - model){quiet}")
            plt.plot(t, y - sim, label=start, color="cyan", marker="braille")
            if ok.any():
                plt.plot(t[ok], (y - prd)[ok], label=ahead, color="orange", marker="braille")
            plt.hline(0.0, "gray")
            _yticks(plt, y - sim, (y - prd)[ok], np.zeros(1))
            plot.refresh()

            self._draw_correlation(k, name)

    def _draw_correlation(self, k: int, name: str) -> None:
        """Output ``k``'s residual analysis: of the residuals chosen (r), named in the
        titles."""
        pr, cr = self.prediction, self.correlation
        tag = self._residual_name()
        auto_plot = self.query_one(f"#auto-{k}", PlotextPlot)
        cross_plot = self.query_one(f"#cross-{k}", PlotextPlot)
        if cr is None:  # too few samples of these residuals
            why = self.correlations.get(self.residuals) or "not computed"
            for plot, what in ((auto_plot, "autocorr."), (cross_plot, "x input")):
                plot.plt.clear_figure()
                plot.plt.title(f"{clean(name)} {what}, {tag}: {clean(why)}")
                plot.refresh()
            return
        band = cr["band"]
        plot = auto_plot
        plt = plot.plt
        plt.clear_figure()
        auto = cr["auto"][k][1:]  # lag 0 is 1 by definition
        lags1 = np.arange(1, auto.size + 1)
        if np.isfinite(auto).any():
            plt.title(f"{clean(name)} autocorr., {tag}: {100 * cr['auto_outside'][k]:.0f} % "
                      f"outside ±{band:.2f} (99 %)")
            plt.plot(lags1, auto, color="cyan", marker="braille")
            plt.scatter(lags1, auto, color="cyan", marker="dot")
            top = 1.1 * max(band, float(np.nanmax(np.abs(auto))))
            plt.ylim(-top, top)
            _yticks(plt, np.array([-top, top]))
        else:
            plt.title(f"{clean(name)} autocorr., {tag}: no residual")
        plt.hline(band, "red")
        plt.hline(-band, "red")
        plt.xticks(_ticks(lags1[0], lags1[-1]))
        plot.refresh()

        plot = cross_plot
        plt = plot.plt
        plt.clear_figure()
        # the inputs this trial varies only (a longer title than the plot is not drawn)
        outside = ", ".join(
            f"{clean(n)} {100 * cr['cross_outside'][i, k]:.0f} %"
            for i, n in enumerate(pr["input_names"]) if np.isfinite(cr["cross"][i, k]).any())
        plt.title(f"{clean(name)} x input, outside ±{band:.2f}: {outside or 'none varied'}")
        colours = ["green", "magenta", "yellow", "blue"]
        for i, n in enumerate(pr["input_names"]):
            c = cr["cross"][i, k]
            if np.isfinite(c).any():
                plt.plot(cr["lags"], c, label=clean(n), color=colours[i % len(colours)],
                         marker="braille")
        plt.hline(band, "red")
        plt.hline(-band, "red")
        top = 1.1 * max(band, float(np.nanmax(np.abs(cr["cross"][:, k])))
                        if np.isfinite(cr["cross"][:, k]).any() else band)
        plt.ylim(-top, top)
        _yticks(plt, np.array([-top, top]))
        plt.xticks(_ticks(int(cr["lags"][0]), int(cr["lags"][-1])))
        plot.refresh()


def _ticks(low: int, high: int) -> list[int]:
    """About five whole-number lag ticks from ``low`` to ``high``."""
    return sorted({int(round(v)) for v in np.linspace(low, high, 5)})


def _yticks(plt, *arrays) -> None:
    """Five y ticks over the data, labelled without a "-0" (plotext prints -0.00)."""
    values = np.concatenate([np.ravel(a) for a in arrays if np.size(a)])
    values = values[np.isfinite(values)]
    if not values.size:
        return
    low, high = float(values.min()), float(values.max())
    if high - low < 1e-12:
        low, high = low - 1.0, high + 1.0
    ticks = np.linspace(low, high, 5)
    decimals = max(0, 2 - int(np.floor(np.log10(high - low))))
    labels = []
    for v in ticks:
        text = f"{v:.{decimals}f}"
        labels.append("0" if float(text) == 0 else text)
    plt.yticks(list(ticks), labels)


def _pct(value) -> str:
    return "-" if value is None or not np.isfinite(value) else f"{value:.1f}"
