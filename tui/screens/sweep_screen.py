"""Design and sweep: choose std and period lists and seeds, run the grid, read the map.

The acceptance map is one table per channel: std down, change period across, each cell
the share of its trials that passed screening (coloured, with counts). Enter on a cell
opens its trials in the trials table. The sweep runs in a thread worker posting progress;
Escape cancels it after the batch in flight (stored trials are kept; a rerun resumes).
Enter in a field moves to the next one (only ctrl+r or the Run button start a sweep); a cell
with fewer trials than the fullest cell of the map (a cancelled sweep) is marked partial.
Channel ``both`` (a plant with several inputs) makes combined trials, every input at once,
one std and period per input (``n=0.8, delta=2``), as ``lim-core sweep --channel both``.
"""

from __future__ import annotations

import threading

from rich.text import Text
from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.message import Message
from textual.reactive import var
from textual.widgets import (
    Button,
    DataTable,
    Header,
    Input,
    Label,
    ProgressBar,
    Select,
    Static,
)

from lim.core.base.errors import LimError
from lim.core.base.names import COMBINED
from lim.core.study.sweep import CombinedGrid, SweepGrid, acceptance_map
from lim.tui.markup import escape
from lim.tui.screens.base import LimScreen
from lim.tui.services import period_warnings
from lim.tui.sweeping import SweepFinished, SweepProgress, sweep_worker_body
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.wording import field_message

DEFAULT_SEEDS = 10

PARTIAL_MARK = "*"
"""Appended to a map cell holding fewer trials than the fullest cell (a cancelled sweep)."""


def parse_list(text: str, what: str, unit: str = "") -> tuple[float, ...]:
    """``"0.6, 0.8;1"`` -> (0.6, 0.8, 1.0); raises ValueError naming ``what`` and the value."""
    items = [s.strip() for s in text.replace(";", ",").split(",") if s.strip()]
    if not items:
        raise ValueError(f"{what}: give at least one value")
    out = []
    for s in items:
        try:
            v = float(s)
        except ValueError:
            raise ValueError(f"{what}: not a number: {s!r}") from None
        if not v > 0 or v == float("inf"):
            raise ValueError(f"{what}: values must be > 0{unit}, got {s!r}")
        out.append(v)
    return tuple(dict.fromkeys(out))


def parse_per_input(text: str, what: str, inputs) -> dict[str, float]:
    """``"n=0.8, delta=2"`` -> {"n": 0.8, "delta": 2.0}, every one of ``inputs``; raises
    ValueError naming ``what`` and the value."""
    out: dict[str, float] = {}
    for item in (s.strip() for s in text.replace(";", ",").split(",") if s.strip()):
        name, sep, value = (part.strip() for part in item.partition("="))
        if not sep or name not in inputs:
            raise ValueError(f"{what}: give input=value for each of {', '.join(inputs)}, "
                             f"got {item!r}")
        out[name] = parse_list(value, f"{what} of {name}")[0]
    missing = [i for i in inputs if i not in out]
    if missing:
        raise ValueError(f"{what}: {', '.join(missing)} missing")
    return out


def acceptance_style(share: float, trials: int) -> str:
    if trials == 0:
        return "dim"
    if share >= 0.5:
        return "bold green"
    if share > 0:
        return "yellow"
    return "red"


class SweepScreen(LimScreen):
    """Input design and sweep for one channel at a time."""

    DEFAULT_CSS = """
    SweepScreen #sweep-form {
        height: 1;
        margin: 1 0;
    }

    SweepScreen #sweep-form Label {
        padding: 0 1 0 1;
    }

    SweepScreen #sweep-form Input {
        width: 1fr;
    }

    SweepScreen #sweep-form Select {
        width: 14;
    }

    SweepScreen #sweep-seeds {
        max-width: 10;
    }

    SweepScreen #sweep-progress-row {
        /* the status wraps rather than being cut at 80 columns */
        height: auto;
        padding: 0 1;
    }

    SweepScreen #sweep-status {
        width: 1fr;
        height: auto;
        padding-left: 2;
    }

    SweepScreen #acceptance {
        height: 1fr;
    }

    SweepScreen #map-legend {
        height: auto;
        padding: 0 1;
        color: $text-muted;
    }
    """

    BINDINGS = [
        Binding("ctrl+r", "run", "Run sweep", id="sweep.run"),
        Binding("escape", "cancel", "Cancel sweep", id="sweep.cancel"),
        Binding("ctrl+o", "open_cell", "Open cell trials", id="sweep.open_cell"),
        Binding("ctrl+l", "table1", "Table 1 grid", id="sweep.table1", show=False),
    ]

    running = var(False, init=False)
    """Whether a sweep runs (its progress bar shown, with the time left)."""

    class Progress(SweepProgress):
        pass

    class Finished(SweepFinished):
        pass

    class PeriodWarnings(Message):
        """Periods of the sweep below the channel's delay or above a std's admissible
        bound (the warnings of ``lim-core sweep``; the sweep still runs)."""

        def __init__(self, messages: list[str]) -> None:
            super().__init__()
            self.messages = messages

    def __init__(self) -> None:
        super().__init__()
        self._stop = threading.Event()
        self._cells: dict[tuple[int, int], tuple[float, float]] = {}

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="sweep-form"):
            yield Label("channel")
            channels = self.lim.plant_info.all_channels
            yield Select([(c, c) for c in channels], value=channels[0], allow_blank=False,
                         id="sweep-channel", compact=True)
            yield Label("std")
            yield Input(id="sweep-std", compact=True)
            yield Label("periods s")
            yield Input(id="sweep-periods", compact=True)
            yield Label("seeds")
            yield Input(str(DEFAULT_SEEDS), id="sweep-seeds", type="integer", compact=True)
            yield Button("Run", id="sweep-run", variant="primary", compact=True)
        with Horizontal(id="sweep-progress-row"):
            yield ProgressBar(id="sweep-progress", show_eta=True)
            yield Static("ctrl+r runs the grid, Esc cancels; Enter on a cell opens its trials",
                         id="sweep-status")
        yield DataTable(id="acceptance", cursor_type="cell", zebra_stripes=False)
        yield Static("", id="map-legend")
        yield LimFooter()

    def on_mount(self) -> None:
        # no bar (and no animation) until a sweep runs
        self.query_one(ProgressBar).display = False
        self.action_table1()
        self.refresh_map()

    def watch_running(self, running: bool) -> None:
        if running:  # the bar stays once a sweep ran: its last count
            self.query_one(ProgressBar).display = True
        self._show_eta(running)

    def _show_eta(self, show: bool) -> None:
        for eta in self.query_one(ProgressBar).query("#eta"):
            eta.display = show

    @on(Input.Submitted)
    def _next_field(self, event: Input.Submitted) -> None:
        """Enter in a field moves to the next one; it never starts a sweep."""
        event.stop()
        self.focus_next()

    @property
    def channel(self) -> str:
        return self.query_one("#sweep-channel", Select).value

    def action_table1(self) -> None:
        """Fill the form with the channel's declared grid (the paper's Table 1 for the
        built-in ship) plus its longer periods for contrast; for combined trials the plant's
        combined design."""
        if self.channel == COMBINED:
            comb = self.lim.plant_info.combined
            for field, values in (("#sweep-std", comb.stds if comb else {}),
                                  ("#sweep-periods", comb.periods_s if comb else {})):
                self.query_one(field, Input).value = ", ".join(f"{k}={v:g}"
                                                               for k, v in values.items())
            return
        info = self.lim.plant_info.channel(self.channel)
        self.query_one("#sweep-std", Input).value = ", ".join(f"{v:g}" for v in info.stds)
        periods = info.periods_s + info.long_periods_s
        self.query_one("#sweep-periods", Input).value = ", ".join(f"{v:g}" for v in periods)

    @on(Select.Changed, "#sweep-channel")
    def _channel_changed(self) -> None:
        self.action_table1()
        self.refresh_map()

    def on_screen_resume(self) -> None:
        self.refresh_map()

    # -- the grid --------------------------------------------------------------------------

    def grid(self):
        """The SweepGrid of the form (a CombinedGrid for channel both); ValueError (or
        BadInput) with a message if wrong."""
        if self.channel == COMBINED:
            return self._combined_grid()
        unit = self.lim.plant_info.input(self.channel).unit
        unit = f" {unit}" if unit and unit != "-" else ""
        stds = parse_list(self.query_one("#sweep-std", Input).value, "std", unit)
        periods = parse_list(self.query_one("#sweep-periods", Input).value, "periods", " s")
        info = self.lim.plant_info
        return SweepGrid(self.channel, stds, periods, self._seeds(),
                         info.channel(self.channel).duration_s, info.dt_s)

    def _seeds(self) -> int:
        seeds_text = self.query_one("#sweep-seeds", Input).value.strip()
        try:
            seeds = int(seeds_text)
        except ValueError:
            raise ValueError(f"seeds: not a whole number: {seeds_text!r}") from None
        if seeds < 1:
            raise ValueError(f"seeds: at least 1, got {seeds}")
        return seeds

    def _combined_grid(self) -> CombinedGrid:
        """Combined trials: one std and period per input, the plant's combined length."""
        info = self.lim.plant_info
        names = info.input_names
        stds = parse_per_input(self.query_one("#sweep-std", Input).value, "std", names)
        periods = parse_per_input(self.query_one("#sweep-periods", Input).value, "periods",
                                  names)
        duration = info.combined.duration_s if info.combined else 200.0
        return CombinedGrid(stds, periods, self._seeds(), duration, info.dt_s)

    @on(Button.Pressed, "#sweep-run")
    def action_run(self) -> None:
        if self.running:
            self.notify("a sweep is already running (Esc cancels it)", timeout=3)
            return
        try:
            grid = self.grid()
        except (ValueError, LimError) as exc:
            self.notify(escape(field_message(exc)), severity="error", timeout=5)
            return
        self._stop.clear()
        self.query_one(ProgressBar).update(total=len(grid.specs()), progress=0)
        self.running = True
        self.query_one("#sweep-status", Static).update(
            f"sweeping {COMBINED}: {grid.seeds} combined trials…" if self.channel == COMBINED
            else f"sweeping {grid.channel}: {len(grid.stds)} std x {len(grid.periods_s)} "
                 f"periods x {grid.seeds} seeds…")
        self.run_sweep(grid)

    @work(thread=True, exclusive=True, group="sweep")
    def run_sweep(self, grid) -> None:
        self._check_periods(grid)
        sweep_worker_body(self, [grid], self._stop.is_set)

    def _check_periods(self, grid) -> None:
        """Post the periods the dynamics analysis finds below the delay or above a bound
        (about 0.4 s; in the worker). An analysis that cannot run says nothing here."""
        if isinstance(grid, CombinedGrid):  # each input against its own channel
            found = [w for i in grid.stds if i in self.lim.plant_info.channels
                     for w in period_warnings(self.lim.plant, i, [grid.stds[i]],
                                              [grid.periods_s[i]])]
        else:
            found = period_warnings(self.lim.plant, grid.channel, grid.stds, grid.periods_s)
        if found:
            self.post_message(self.PeriodWarnings(found))

    def on_sweep_screen_period_warnings(self, msg: PeriodWarnings) -> None:
        for text in msg.messages:
            self.notify(escape(text), title="period outside the admissible range",
                        severity="warning", timeout=10)

    def action_cancel(self) -> None:
        if not self.running:
            self.lim.leave_field()  # nothing to cancel: Esc leaves the field
            return
        self.cancel_sweep()

    def cancel_sweep(self) -> None:
        """Stop the sweep after the batch in flight (the app calls it before quitting)."""
        self._stop.set()
        self._show_eta(False)  # no countdown to a finish that will not come
        self.query_one("#sweep-status", Static).update("cancelling after the batch in flight…")

    def on_sweep_screen_progress(self, msg: Progress) -> None:
        self.query_one(ProgressBar).update(total=msg.total, progress=msg.done)

    def on_sweep_screen_finished(self, msg: Finished) -> None:
        self.running = False
        status = self.query_one("#sweep-status", Static)
        if msg.error:
            status.update(f"[red]sweep failed: {escape(field_message(msg.error))}[/]")
        else:
            s = msg.summary
            verb = "cancelled" if s["cancelled"] else "done"
            status.update(f"sweep {verb}: {s['simulated']} simulated, {s['skipped']} already "
                          f"stored, {s['failed']} failed, {s['elapsed_s']:.1f} s")
        self.refresh_map()

    # -- the acceptance map ----------------------------------------------------------------

    def refresh_map(self) -> None:
        """Acceptance per (std, period) cell of the channel, from every stored trial."""
        store = self.lim.store
        if store is None:
            return
        cells = acceptance_map(store.trials.list(channel=self.channel))
        table = self.query_one("#acceptance", DataTable)
        table.clear(columns=True)
        self._cells = {}
        stds = sorted({c.std for c in cells})
        periods = sorted({c.period_s for c in cells})
        unit = ("" if self.channel == COMBINED
                else self.lim.plant_info.input(self.channel).unit) or "-"
        by_key = {(c.std, c.period_s): c for c in cells}
        fullest = max((c.trials for c in cells), default=0)
        partial = 0
        rows = []
        for i, s in enumerate(stds):
            row = [Text(f"{s:g}", style="bold")]
            for j, p in enumerate(periods):
                c = by_key.get((s, p))
                if c is None:
                    row.append(Text("·", style="dim"))
                    continue
                self._cells[(i, j + 1)] = (s, p)
                mark = PARTIAL_MARK if c.trials < fullest else ""
                partial += bool(mark)
                row.append(Text(f"{c.acceptance:4.0%} {c.accepted}/{c.trials}{mark}",
                                style=acceptance_style(c.acceptance, c.trials), no_wrap=True))
            rows.append(row)
        # widths from the cells: an auto width kept the header's and cut the counts off
        table.add_column(f"std [{unit}] \\ period", key="std")
        for j, p in enumerate(periods):
            label = f"{p:g} s"
            width = max([len(label), *(r[j + 1].cell_len for r in rows)])
            table.add_column(label, key=f"{p:g}", width=width)
        for row in rows:
            table.add_row(*row)
        self.query_one("#map-legend", Static).update(
            "" if not cells else
            "share of the cell's trials that passed screening, passed/trials"
            + (f" · {PARTIAL_MARK} partial ({partial} cells): fewer trials than the fullest "
               f"cell ({fullest}); run the grid again to complete them" if partial else ""))
        if not cells:
            self.query_one("#sweep-status", Static).update(
                f"no {self.channel} trials yet: ctrl+r runs the grid above")

    @on(DataTable.CellSelected, "#acceptance")
    def _cell_selected(self, event: DataTable.CellSelected) -> None:
        self._open(event.coordinate.row, event.coordinate.column)

    def action_open_cell(self) -> None:
        table = self.query_one("#acceptance", DataTable)
        self._open(table.cursor_coordinate.row, table.cursor_coordinate.column)

    def _open(self, row: int, column: int) -> None:
        cell = self._cells.get((row, column))
        if cell is None:
            self.notify("choose a cell with trials", timeout=2)
            return
        std, period = cell
        self.lim.show_trials(channel=self.channel, std=std, period_s=period)
