"""The default campaign for a new database, run in a worker with a progress bar."""

from __future__ import annotations

import threading

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.widgets import Label, ProgressBar, Static

from lim.tui.markup import escape
from lim.tui.screens.base import LimModal
from lim.tui.sweeping import (
    DEFAULT_CAMPAIGN_SEEDS,
    SweepFinished,
    SweepProgress,
    default_grids,
    sweep_worker_body,
)
from lim.tui.widgets.dialog import Dialog


class CampaignScreen(LimModal[dict | None]):
    """Runs the paper's Table 1 grid on both channels; Escape stops after the current batch."""

    DEFAULT_CSS = """
    CampaignScreen #campaign-progress {
        margin-top: 1;
    }
    """

    BINDINGS = [
        Binding("escape", "cancel", "Stop", id="campaign.cancel"),
        # a modal screen hides the app's keys: quitting (which asks first) is offered here
        Binding("q", "app.quit", "Quit", id="campaign.quit"),
    ]

    class Progress(SweepProgress):
        pass

    class Finished(SweepFinished):
        pass

    def __init__(self) -> None:
        super().__init__()
        self._stop = threading.Event()

    def compose(self) -> ComposeResult:
        with Dialog():
            yield Label("Default campaign", classes="question")
            yield Static(self._describe(DEFAULT_CAMPAIGN_SEEDS))
            yield ProgressBar(id="campaign-progress", show_eta=False)
            yield Static("starting…", id="campaign-status", classes="hint")

    def _describe(self, seeds: int) -> str:
        info = self.lim.plant_info
        cells = "; ".join(
            f"channel {ch}: std {'/'.join(f'{v:g}' for v in info.channels[ch].stds)} "
            f"{info.input(ch).unit} x period "
            f"{'/'.join(f'{v:g}' for v in info.channels[ch].periods_s)} s"
            for ch in info.channel_names)
        return (f"The declared grid of {info.name} (for the built-in ship, the paper's Table "
                f"1): {cells}; {seeds} seeds per cell, each trial screened and stored for "
                "your review.")

    def on_mount(self) -> None:
        # the count from the start: no animated bar of unknown length
        total = sum(len(g.specs()) for g in default_grids(self.lim.plant_info))
        self.query_one(ProgressBar).update(total=total, progress=0)
        self.run_campaign()

    @work(thread=True, exclusive=True, group="campaign")
    def run_campaign(self) -> None:
        sweep_worker_body(self, default_grids(self.lim.plant_info), self._stop.is_set)

    def on_campaign_screen_progress(self, msg: Progress) -> None:
        self.query_one(ProgressBar).update(total=msg.total, progress=msg.done)
        self.query_one("#campaign-status", Static).update(
            f"{msg.done} of {msg.total} trials · Esc stops (the trials stored are kept) · "
            "q quits")

    def on_campaign_screen_finished(self, msg: Finished) -> None:
        if msg.error:
            self.query_one("#campaign-status", Static).update(
                f"[red]the campaign failed: {escape(msg.error)}[/] (Escape closes)")
            self._stop.set()
            return
        s = msg.summary
        self.app.notify(f"campaign: {s['simulated']} trials simulated and screened"
                        + (" (stopped)" if s["cancelled"] else "")
                        + f" in {s['elapsed_s']:.1f} s", timeout=5)
        self.dismiss(s)

    def action_cancel(self) -> None:
        if self._stop.is_set():
            self.dismiss(None)
            return
        self.cancel_sweep()

    def cancel_sweep(self) -> None:
        """Stop after the batch in flight (the app calls it before quitting)."""
        self._stop.set()
        self.query_one("#campaign-status", Static).update("stopping after this batch…")
