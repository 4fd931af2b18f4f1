"""Dynamics: per channel, the step responses and the derivative the paper observes, the
delay and settling estimates, and the admissible change-period bounds per std.

The analysis simulates a few step runs (lim.core.study.dynamics.analyse_dynamics, through
:func:`lim.tui.services.analyse_dynamics`) in a thread worker; results are kept by the App
for the session.
"""

from __future__ import annotations

from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical
from textual.message import Message
from textual.widgets import DataTable, Header, Label, Select, Static
from textual_plotext import PlotextPlot

from lim.tui.plotting import downsample
from lim.tui.screens.base import LimScreen
from lim.tui.services import analyse_dynamics
from lim.tui.widgets.lim_footer import LimFooter


class DynamicsScreen(LimScreen):
    """Step analysis of channel n or delta."""

    DEFAULT_CSS = """
    DynamicsScreen #dyn-body {
        height: 1fr;
    }

    DynamicsScreen #dyn-plots {
        height: 1fr;
        grid-size: 2 1;
        grid-gutter: 0 1;
    }

    DynamicsScreen #dyn-summary {
        height: 1;
        margin: 1 0 0 0;
        padding: 0 1;
    }

    DynamicsScreen #dyn-summary Select {
        width: 12;
    }

    DynamicsScreen #dyn-estimates {
        width: 1fr;
    }

    DynamicsScreen #dyn-bounds {
        height: auto;
        max-height: 8;
    }
    """

    BINDINGS = [
        Binding("ctrl+r", "analyse(True)", "Re-run", id="dynamics.rerun"),
        Binding("c", "toggle_channel", "Other channel", id="dynamics.channel"),
    ]

    class Done(Message):
        def __init__(self, channel: str, result, error: str | None = None) -> None:
            super().__init__()
            self.channel, self.result, self.error = channel, result, error

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="dyn-summary"):
            yield Label("channel ")
            channels = self.lim.plant_info.channel_names
            yield Select([(c, c) for c in channels], value=channels[0], allow_blank=False,
                         id="dyn-channel", compact=True)
            yield Static("", id="dyn-estimates")
        with Vertical(id="dyn-body"):
            with Grid(id="dyn-plots"):
                yield PlotextPlot(id="dyn-response")
                yield PlotextPlot(id="dyn-derivative")
            yield DataTable(id="dyn-bounds", cursor_type="row", zebra_stripes=True)
        yield LimFooter()

    def on_mount(self) -> None:
        table = self.query_one("#dyn-bounds", DataTable)
        table.add_columns("std", "shortest period [s] (delay)",
                          "longest period [s] (limit reached)", "admissible")
        self.action_analyse()

    @property
    def channel(self) -> str:
        return self.query_one("#dyn-channel", Select).value

    @on(Select.Changed, "#dyn-channel")
    def _channel_changed(self) -> None:
        self.action_analyse()

    def action_toggle_channel(self) -> None:
        select = self.query_one("#dyn-channel", Select)
        channels = self.lim.plant_info.channel_names
        select.value = channels[(channels.index(select.value) + 1) % len(channels)]

    def action_analyse(self, rerun: bool = False) -> None:
        cache = self.lim.dynamics_cache
        if not rerun and self.channel in cache:
            self.show(cache[self.channel])
            return
        self.query_one("#dyn-estimates", Static).update(
            f"  simulating the step responses of channel {self.channel}…")
        self.analyse(self.channel)

    @work(thread=True, exclusive=True, group="dynamics")
    def analyse(self, channel: str) -> None:
        try:
            result = analyse_dynamics(self.lim.plant, channel)
        except Exception as exc:  # shown on screen, never a traceback
            self.post_message(self.Done(channel, None, f"{type(exc).__name__}: {exc}"))
            return
        self.post_message(self.Done(channel, result))

    def on_dynamics_screen_done(self, msg: Done) -> None:
        if msg.error:
            self.query_one("#dyn-estimates", Static).update(f"  [red]{msg.error}[/]")
            return
        self.lim.dynamics_cache[msg.channel] = msg.result
        if msg.channel == self.channel:
            self.show(msg.result)

    def show(self, res) -> None:
        """Draw a :class:`lim.core.study.dynamics.DynamicsResult`."""
        info = self.lim.plant_info
        in_unit = info.unit_of(res.channel) or "-"
        out_unit = info.unit_of(res.observed)
        self.query_one("#dyn-estimates", Static).update(
            f"  step ±{res.steps[0]:g} {in_unit} · delay [b]{res.delay_s:.1f} s[/] · settling "
            f"[b]{res.settling_s:.1f} s[/] · final d({res.observed})/dt "
            f"{res.final_derivative[0]:+.3g} / {res.final_derivative[1]:+.3g} "
            f"{res.derivative_unit}")
        colors = ("cyan", "magenta")
        resp = self.query_one("#dyn-response", PlotextPlot)
        plt = resp.plt
        plt.clear_figure()
        plt.title(f"{res.observed} [{out_unit}] after steps ±{res.steps[0]:g}, limit ±"
                  f"{res.limit:g}")
        for k in range(2):
            t, y = downsample(res.t_s, res.deviation[k])
            plt.plot(t.tolist(), y.tolist(), color=colors[k], marker="braille",
                     label=f"{res.steps[k]:+g}")
        plt.hline(res.limit, "red")
        plt.hline(-res.limit, "red")
        # zoom on where the held step crosses the limit: that is what bounds the period
        reached = [b.max_period_s for b in res.period_bounds if b.max_period_s is not None]
        if reached:
            plt.xlim(0.0, min(float(res.t_s[-1]), 2.0 * max(reached)))
            plt.ylim(-3.0 * res.limit, 3.0 * res.limit)
        resp.refresh()
        der = self.query_one("#dyn-derivative", PlotextPlot)
        plt = der.plt
        plt.clear_figure()
        plt.title(f"d({res.observed})/dt [{res.derivative_unit}]: delay | settling")
        for k in range(2):
            t, y = downsample(res.t_s, res.derivative[k])
            plt.plot(t.tolist(), y.tolist(), color=colors[k], marker="braille")
        plt.hline(res.band, "gray")
        plt.hline(-res.band, "gray")
        plt.vline(res.delay_s, "yellow")
        plt.vline(res.settling_s, "green")
        der.refresh()
        table = self.query_one("#dyn-bounds", DataTable)
        table.clear()
        for b in res.period_bounds:
            longest = "not reached" if b.max_period_s is None else f"{b.max_period_s:.1f}"
            span = (f"{b.min_period_s:.1f} .. {longest}" if b.max_period_s is not None
                    else f">= {b.min_period_s:.1f}")
            table.add_row(f"{b.std:g} {in_unit}", f"{b.min_period_s:.1f}", longest, span)
