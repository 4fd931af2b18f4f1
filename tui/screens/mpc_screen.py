"""The MPC in closed loop (issue 11): a stored LIM drives the nonlinear plant in a scenario.

Choose a model (default: the MIMO model exported last, from the store's record of exports,
else the newest merged, MIMO, model of the database; the status line says which and why; or
the plant linearised, for comparison) and one of the plant's scenarios (or a TOML file),
optionally a shorter run, and run it (ctrl+r):
:func:`lim.core.control.closed_loop.run_scenario` in a thread
worker, with progress; Escape cancels it. Then three views, one key each:

1. **Tracking**: the ship's track beside the supply ship's station point (lateral deviation
   against the distance along the track) and the tracking error of every output with its
   settling band and the events (reference changes, speed change);
2. **Inputs**: every command with its hard band, and the QP's solve time per step;
3. **Metrics**: RMS, maximum and peak error and settling time per output, input use and
   hard-constraint violations, QP time (median, p99), stable or diverged.

``p`` opens the model plots (step, Bode, poles) of the chosen stored model.

The model and the plant are built as ``lim-core mpc`` builds them: the stored model in its
exported form (:func:`lim.core.ident.export.model_to_dict`, input map included) and the plant its
trials were simulated on (:func:`lim.core.pipeline.workflow.plant_of`).
"""

from __future__ import annotations

import math

import numpy as np
from rich.text import Text
from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical
from textual.message import Message
from textual.widgets import (
    Button,
    DataTable,
    Header,
    Input,
    Label,
    ProgressBar,
    Select,
    Static,
    TabbedContent,
    TabPane,
)
from textual.worker import get_current_worker

from lim.core.base.usertext import clean
from lim.tui.markup import escape
from lim.tui.plotting import downsample, points_for_width
from lim.tui.screens.base import LimScreen
from lim.tui.services import (
    IDEAL,
    RunCancelled,
    default_model,
    model_choices,
    run_mpc,
    scenarios_of,
)
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.widgets.titles import TitledPlot

TRANSIENT_CAP_S = 200.0
"""With a shorter run, the transient left out of the metrics is half the run, at most this
(as ``lim-core mpc --duration``)."""


def duration_overrides(text: str) -> dict:
    """The scenario overrides of the duration field (``""``: none).

    Raises
    ------
    ValueError
        Not a number > 0 (the message names the field).
    """
    text = text.strip()
    if not text:
        return {}
    try:
        duration = float(text)
    except ValueError:
        raise ValueError(f"duration: not a number: {text!r}") from None
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration: must be a number of seconds > 0, got {text!r}")
    return {"scenario": {"duration_s": duration,
                         "transient_s": min(TRANSIENT_CAP_S, 0.5 * duration)}}


def input_axis(command: np.ndarray, lower: float, upper: float) -> tuple[float, float]:
    """y range of a command's plot: its data, with each limit of the band that lies within
    one data span of it (drawn as a line); a far limit (a +-35 deg band around a +-3 deg
    command) would flatten the signal and is left to the title."""
    lo, hi = float(np.min(command)), float(np.max(command))
    span = max(hi - lo, 1e-3 * max(1.0, abs(lo), abs(hi)))
    for level in (lower, upper):
        if math.isfinite(level) and (lo - span <= level <= hi + span):
            lo, hi = min(lo, level), max(hi, level)
    pad = 0.05 * (hi - lo)
    return lo - pad, hi + pad


def _fmt(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}"


class MpcScreen(LimScreen):
    """Run one closed-loop scenario and read its trajectory, errors, inputs and metrics."""

    DEFAULT_CSS = """
    MpcScreen #mpc-controls, MpcScreen #mpc-file-row { height: 1; margin: 0 0 0 0; }
    MpcScreen #mpc-controls { margin-top: 1; }
    MpcScreen #mpc-controls Label, MpcScreen #mpc-file-row Label { padding: 0 1; }
    MpcScreen #mpc-model { width: 26; }
    MpcScreen #mpc-scenario { width: 21; }
    MpcScreen #mpc-run { margin-left: 2; }
    MpcScreen #mpc-duration { width: 12; }
    MpcScreen #mpc-file { width: 1fr; }
    MpcScreen #mpc-progress { width: 24; padding-left: 1; }
    MpcScreen TabbedContent { height: 1fr; }
    MpcScreen TabPane { padding: 0; }
    MpcScreen .mpc-grid { height: 1fr; grid-size: 2; grid-gutter: 0 1; }
    MpcScreen #mpc-summary { height: auto; padding: 0 1; }
    MpcScreen #mpc-summary.diverged { background: $error; color: $text; text-style: bold; }
    MpcScreen #mpc-outputs, MpcScreen #mpc-inputs { height: auto; max-height: 10; }
    MpcScreen #mpc-status { height: auto; max-height: 2; padding: 0 1; color: $text-muted; }
    """

    BINDINGS = [
        Binding("ctrl+r", "run", "Run", id="mpc.run"),
        Binding("escape", "cancel", "Cancel", id="mpc.cancel"),
        Binding("p", "plots", "Model plots", id="mpc.plots"),
        # the tab labels show these keys: kept out of the footer, which must fit 80 columns
        Binding("1", "view('mpc-tracking')", "Tracking view", id="mpc.tracking", show=False),
        Binding("2", "view('mpc-inputs-tab')", "Inputs view", id="mpc.inputs", show=False),
        Binding("3", "view('mpc-metrics')", "Metrics view", id="mpc.metrics", show=False),
    ]

    class Progress(Message):
        def __init__(self, done: int, total: int) -> None:
            super().__init__()
            self.done, self.total = done, total

    class Finished(Message):
        def __init__(self, result=None, scenario=None, plant=None, error: str | None = None,
                     cancelled: bool = False) -> None:
            super().__init__()
            self.result, self.scenario, self.plant = result, scenario, plant
            self.error, self.cancelled = error, cancelled

    def __init__(self) -> None:
        super().__init__()
        self.result = None
        """The last run shown (a :class:`lim.core.control.closed_loop.ScenarioResult`)."""
        self.scenario = None
        self.plant = None
        self.running = False

    def compose(self) -> ComposeResult:
        plant = self.lim.plant
        info = self.lim.plant_info
        models = model_choices(self.lim.store, plant)
        self._default, self._default_why = default_model(self.lim.store, models)
        scenarios = scenarios_of(plant)
        yield Header()
        with Horizontal(id="mpc-controls"):
            yield Label("model")
            yield Select(models, value=self._default if models else Select.BLANK,
                         allow_blank=not models, prompt="no model: merge first",
                         id="mpc-model", compact=True)
            yield Label("scenario")
            yield Select([(s, s) for s in scenarios],
                         value=scenarios[0] if scenarios else Select.BLANK,
                         allow_blank=not scenarios, prompt="none declared",
                         id="mpc-scenario", compact=True)
            yield Button("Run", id="mpc-run", variant="primary", compact=True)
        with Horizontal(id="mpc-file-row"):
            yield Label("duration")
            yield Input(placeholder="scenario's", id="mpc-duration", compact=True)
            yield Label("s · or file")
            yield Input(placeholder="a scenario TOML file (instead of the list)",
                        id="mpc-file", compact=True)
            yield ProgressBar(total=100, id="mpc-progress", show_eta=False,
                              show_percentage=False)
        with TabbedContent(id="mpc-tabs"):
            with TabPane("1 Tracking", id="mpc-tracking"):
                with Grid(classes="mpc-grid"):
                    yield TitledPlot(id="mpc-track")
                    for k in range(len(info.outputs)):
                        yield TitledPlot(id=f"mpc-err{k}")
            with TabPane("2 Inputs", id="mpc-inputs-tab"):
                with Grid(classes="mpc-grid"):
                    for k in range(len(info.inputs)):
                        yield TitledPlot(id=f"mpc-in{k}")
                    yield TitledPlot(id="mpc-qp")
            with TabPane("3 Metrics", id="mpc-metrics"):
                with Vertical():
                    yield Static("no run yet", id="mpc-summary")
                    yield DataTable(id="mpc-outputs", cursor_type="row", zebra_stripes=True)
                    yield DataTable(id="mpc-inputs", cursor_type="row", zebra_stripes=True)
        yield Static("", id="mpc-status")
        yield LimFooter()

    def on_mount(self) -> None:
        self.title = "MPC in closed loop"
        self.query_one("#mpc-outputs", DataTable).add_columns(
            "output", "RMS", "mean", "max", "peak", "settling [s]", "band")
        self.query_one("#mpc-inputs", DataTable).add_columns(
            "input", "min", "max", "RMS dev.", "max rate /s", "at bound", "QP excess")
        self._empty_plots("run a scenario (ctrl+r)")
        choice = self.query_one("#mpc-model", Select).value
        if choice is Select.BLANK or choice == IDEAL:
            offered = "" if choice is Select.BLANK else " (the plant linearised is offered " \
                                                       "for comparison)"
            self._status("no MIMO model in this database: identify both channels and merge "
                         f"(i, ctrl+r, ctrl+g), then come back (k){offered}")
        else:
            self._status(escape(self._default_why)
                         + " · ctrl+r runs the scenario with it; Esc cancels a run")

    def on_screen_resume(self) -> None:
        """A model merged meanwhile joins the list; the choice is kept when it still exists
        and the user chose it, else it follows the default (a model exported meanwhile)."""
        select = self.query_one("#mpc-model", Select)
        models = model_choices(self.lim.store, self.lim.plant)
        current = select.value
        followed = current == self._default
        self._default, why = default_model(self.lim.store, models)
        select.set_options(models)
        values = [v for _, v in models]
        if current in values and not followed:
            select.value = current
        elif self._default is not None:
            select.value = self._default
            if (why != self._default_why or current != self._default) and not self.running:
                self._status(escape(why) + " · ctrl+r runs the scenario with it")
        self._default_why = why

    def _status(self, text: str) -> None:
        self.query_one("#mpc-status", Static).update(text)

    def _empty_plots(self, message: str) -> None:
        for plot in self.query(TitledPlot):
            plot.plt.clear_figure()
            plot.set_title(message)

    # -- running ---------------------------------------------------------------------------

    @on(Button.Pressed, "#mpc-run")
    @on(Input.Submitted, "#mpc-duration")
    @on(Input.Submitted, "#mpc-file")
    def action_run(self) -> None:
        if self.running:
            self.notify("a run is in progress (Esc cancels it)", timeout=3)
            return
        model = self.query_one("#mpc-model", Select).value
        if model is Select.BLANK:
            self.notify("no model to run: merge the channels first (identification, ctrl+g)",
                        severity="warning")
            return
        file = self.query_one("#mpc-file", Input).value.strip()
        scenario = file or self.query_one("#mpc-scenario", Select).value
        if scenario is Select.BLANK:
            self.notify("the plant declares no scenario: give a scenario file",
                        severity="warning")
            return
        try:
            over = duration_overrides(self.query_one("#mpc-duration", Input).value)
        except ValueError as exc:
            self.notify(escape(str(exc)), severity="error")
            return
        self.running = True
        self.query_one(ProgressBar).update(total=100, progress=0)
        which = "the plant linearised" if model == IDEAL else f"model {model}"
        self._status(escape(clean(f"running {scenario} with {which}… (Esc cancels)")))
        self.run_mpc(model, scenario, over)

    @work(thread=True, exclusive=True, group="mpc")
    def run_mpc(self, model_choice: str, scenario_ref: str, overrides: dict) -> None:
        worker = get_current_worker()

        def progress(done: int, total: int) -> None:
            if worker.is_cancelled:
                raise RunCancelled
            self.post_message(self.Progress(done, total))

        try:
            result, scenario, plant = run_mpc(self.lim.store, model_choice, scenario_ref,
                                              overrides, self.lim.plant, progress)
        except RunCancelled:
            self.post_message(self.Finished(cancelled=True))
            return
        except Exception as exc:  # shown on screen, never a traceback
            self.post_message(self.Finished(error=clean(exc)))
            return
        self.post_message(self.Finished(result, scenario, plant))

    def action_cancel(self) -> None:
        if not self.running:
            self.lim.leave_field()  # nothing to cancel: Esc leaves the field
            return
        for w in self.workers:
            if w.group == "mpc" and w.is_running:
                w.cancel()
        self._status("cancelling…")

    def on_mpc_screen_progress(self, msg: Progress) -> None:
        self.query_one(ProgressBar).update(total=max(msg.total, 1), progress=msg.done)

    def on_mpc_screen_finished(self, msg: Finished) -> None:
        self.running = False
        if msg.cancelled:
            self.query_one(ProgressBar).update(progress=0)
            self._status("run cancelled: nothing shown from it"
                         + (" (the plots are of the previous run)" if self.result else ""))
            return
        if msg.error:
            self.query_one(ProgressBar).update(progress=0)
            self._status(f"[red]run failed: {escape(msg.error)}[/]")
            return
        self.result, self.scenario = msg.result, msg.scenario
        self.plant = msg.plant
        self.show_result()

    # -- showing ---------------------------------------------------------------------------

    def show_result(self) -> None:
        res, sc = self.result, self.scenario
        ok = res.stable and not res.failed
        verdict = ("tracked" if res.tracked else "stable, not tracked") if ok else (
            "DIVERGED" if not res.stable else "FAILED (QP not solved)")
        summary = self.query_one("#mpc-summary", Static)
        summary.set_class(not ok, "diverged")
        qp = res.qp
        summary.update(escape(clean(
            f"{res.model} · {res.scenario}: {verdict} · {res.simulated_s:g} of "
            f"{res.duration_s:g} s simulated · QP excess over the hard limits "
            + ", ".join(f"{n} {v:.2g}" for n, v in res.qp_excess.items())
            + f" (applied commands projected: {res.hard_violations} outside) · QP median "
            f"{_fmt(qp['median_ms'])} ms, p99 "
            f"{_fmt(qp['p99_ms'])} ms over {qp['steps']} steps"
            + (f" ({res.qp_failure_count} not solved)" if res.qp_failure_count else "")
            + f" · wall {res.wall_s:.1f} s"
            + (f"\n{res.reason}" if res.reason else ""))))
        outs = self.query_one("#mpc-outputs", DataTable)
        outs.clear()
        for o in res.outputs:
            settle = _settle_text(o) if o.settling_s is None else f"{o.settling_s:.1f}"
            outs.add_row(Text(clean(f"{o.name} [{o.unit}]")), _fmt(o.rms), _fmt(o.mean),
                         _fmt(o.max_abs),
                         _fmt(o.peak_abs), settle, f"±{o.tolerance:g}")
        ins = self.query_one("#mpc-inputs", DataTable)
        ins.clear()
        for i in res.inputs:
            bad = i.band_violations + i.actuator_violations + i.rate_violations
            ins.add_row(Text(clean(i.name)), _fmt(i.min, 4), _fmt(i.max, 4), _fmt(i.rms_deviation),
                        _fmt(i.max_abs_rate), f"{100 * i.share_at_bound:.0f} %",
                        Text(f"{i.max_qp_excess:.2g}" + (f" ({bad} applied!)" if bad else ""),
                             style="bold red" if bad else "green"))
        self._draw_track(res, sc)
        for k, o in enumerate(res.outputs):
            self._draw_error(k, o, res, sc)
        for k, i in enumerate(res.inputs):
            self._draw_input(k, i, res)
        self._draw_qp(res)
        self._status(escape(clean(
            f"{res.scenario} with {res.model}: {verdict}"
            + "".join(f" · RMS {o.name} {_fmt(o.rms)} {o.unit}" for o in res.outputs)
            + " · 1 tracking, 2 inputs, 3 metrics")))
        self.query_one(ProgressBar).update(total=1, progress=1)
        if isinstance(self.focused, Input):  # so that 1, 2, 3 switch the views at once
            self.query_one("#mpc-tabs Tabs").focus()

    def _draw_track(self, res, sc) -> None:
        plot = self.query_one("#mpc-track", TitledPlot)
        plt = plot.plt
        plt.clear_figure()
        s = res.series
        t = np.asarray(s["t_s"])
        dev = np.asarray(s["deviations"])
        ref = np.asarray(s["reference"])
        unit = res.outputs[0].unit
        supply = sc.supply_position(t, self.plant.operating_point.speed_mps)
        n = points_for_width(max(plot.size.width, 60))
        idx = np.unique(np.linspace(0, t.size - 1, min(t.size, n)).astype(int))
        plot.set_title(f"track: across vs along [{unit}]", "ship beside the supply ship")
        plt.plot(supply[idx].tolist(), np.zeros(idx.size).tolist(), color="gray",
                 marker="braille", label="supply ship's station point")
        plt.plot((supply + ref[:, 0])[idx].tolist(), ref[idx, 1].tolist(), color="yellow",
                 marker="braille", label="reference")
        plt.plot((supply + dev[:, 0])[idx].tolist(), dev[idx, 1].tolist(), color="cyan",
                 marker="braille", label="ship")
        plot.refresh()

    def _draw_error(self, k: int, o, res, sc) -> None:
        plot = self.query_one(f"#mpc-err{k}", TitledPlot)
        plt = plot.plt
        plt.clear_figure()
        s = res.series
        t = np.asarray(s["t_s"])
        err = np.asarray(s["deviations"])[:, k] - np.asarray(s["reference"])[:, k]
        ok = np.isfinite(err)
        settle = _settle_text(o) if o.settling_s is None else f"settles {o.settling_s:.0f} s"
        plot.set_title(f"{o.name} error [{o.unit}]", f"RMS {_fmt(o.rms)}", settle,
                       f"max {_fmt(o.max_abs)}")
        if ok.any():
            ts, ys = downsample(t[ok], err[ok], points_for_width(max(plot.size.width, 60)))
            plt.plot(ts.tolist(), ys.tolist(), color="cyan", marker="braille")
        plt.hline(o.tolerance, "gray")
        plt.hline(-o.tolerance, "gray")
        for e in sc.events():
            if e > 0:
                plt.vline(e, "yellow")
        plt.xlim(0.0, float(res.duration_s))
        plot.refresh()

    def _draw_input(self, k: int, i, res) -> None:
        plot = self.query_one(f"#mpc-in{k}", TitledPlot)
        plt = plot.plt
        plt.clear_figure()
        s = res.series
        t = np.asarray(s["t_mpc_s"])
        c = np.asarray(s["commands"])[:, k]
        unit = self.lim.plant_info.unit_of(i.name)
        unit = "" if unit in ("", "-") else f" [{unit}]"
        bad = i.band_violations + i.actuator_violations + i.rate_violations
        plot.set_title(f"{i.name}{unit}", f"{bad} violations", f"band {i.lower:g}..{i.upper:g}",
                       f"rate <= {i.rate_limit_per_s:.3g}/s")
        if c.size:
            plt.plot(t.tolist(), c.tolist(), color="green", marker="braille")
            lo, hi = input_axis(c, i.lower, i.upper)
            for level in (i.lower, i.upper):
                if lo <= level <= hi:
                    plt.hline(level, "red")
            plt.ylim(lo, hi)
        plt.xlim(0.0, float(res.duration_s))
        plot.refresh()

    def _draw_qp(self, res) -> None:
        plot = self.query_one("#mpc-qp", TitledPlot)
        plt = plot.plt
        plt.clear_figure()
        s = res.series
        t = np.asarray(s["t_mpc_s"])
        ms = np.asarray(s["solve_ms"])
        plot.set_title("QP solve time [ms]", f"median {_fmt(res.qp['median_ms'])}",
                       f"p99 {_fmt(res.qp['p99_ms'])}")
        if ms.size:
            plt.plot(t.tolist(), ms.tolist(), color="magenta", marker="braille")
        plt.xlim(0.0, float(res.duration_s))
        plot.refresh()

    def action_view(self, tab: str) -> None:
        self.query_one("#mpc-tabs", TabbedContent).active = tab

    def action_plots(self) -> None:
        """Step, Bode and poles of the chosen stored model."""
        choice = self.query_one("#mpc-model", Select).value
        if choice is Select.BLANK or choice == IDEAL:
            self.notify("choose a stored model to see its plots", severity="warning")
            return
        # lazy: the plots screen and its tabs, on the first p (the MPC screen opens without)
        from lim.tui.screens.model_plots_screen import ModelPlotsScreen

        self.app.push_screen(ModelPlotsScreen(int(choice)))


def _settle_text(o) -> str:
    """Why an output has no settling time: no step in the scenario, or not settled."""
    return "no step" if (o.settling_note or "").startswith("no step") else "not settled"
