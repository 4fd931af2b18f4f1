"""Review of one trial: the paper's scopes (inputs and deviations, track) and verdicts.

The analyst approves (``a``) or rejects (``r``) every trial; each decision is written to the
store at once and the next trial of the list is shown. A decision against the automatic
verdict asks for a confirmation first. ``u`` undoes the analyst's standing decision on the
trial shown (an undo event in the history, nothing is deleted) and says what it undid.

The list walked by ``n``/``p``/``j`` is the whole filtered set of the trials screen, or the
result of a search (``/``); ``g`` goes to any trial by id. The walk is the app's review
session (:class:`lim.tui.review_session.ReviewSession`: the list paged in from the store as
needed, the position, the decoded trials); this screen shows it.

Every designed input is plotted (a combined trial drives several), each output deviation
with its limit lines, on the data's scale (``l`` toggles the limits' scale); ``z``/``Z``
zoom the time axis and ``[``/``]`` pan it. The side shows the criteria (which bound failed),
the trial's decision history and the track (lateral deviation against along-track distance).

Redraw speed: decoded trials are cached (the neighbours of the one shown are read, and their
plots built, ahead in a thread: :mod:`lim.tui.widgets.review_plot`), each signal is reduced
to a min/max envelope of 4 points per character column of its plot, and a plot whose content
did not change is not rebuilt.
"""

from __future__ import annotations

from functools import partial

import numpy as np
from rich.text import Text
from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical, VerticalScroll
from textual.reactive import var
from textual.widgets import Header, Static

from lim.core.base.deviations import trajectory
from lim.core.base.errors import BadInput, LimError
from lim.core.base.usertext import clean
from lim.data.decisions import standing_decision
from lim.data.four_eyes import undo_target
from lim.tui.markup import escape
from lim.tui.plotting import (
    SCALES,
    draw_message,
    draw_signal,
    draw_track,
    output_limits,
    track,
    window_slice,
)
from lim.tui.review_session import ReviewList, ReviewSession
from lim.tui.screens.base import LimScreen
from lim.tui.screens.modals import CommentScreen, ConfirmScreen
from lim.tui.widgets.criteria_table import CriteriaTable, bound_text
from lim.tui.widgets.lim_footer import LimFooter
from lim.tui.widgets.review_plot import ReviewPlot, build_picture
from lim.tui.widgets.trial_table import DECISION_WORDS

MIN_PLOT_ROWS = 7
"""Rows a review plot gets at least before the plots go three to a row."""

FIXED_ROWS = 6
"""The review's rows outside its plots: header, trial info (3), status, footer."""

READ_AHEAD_AFTER_S = 0.3
"""How long a trial is in view before its neighbours are read and drawn ahead [s]."""

ZOOM_MIN_S = 1.0
"""The narrowest time window ``z`` zooms to [s]."""

PREBUILT_PLOTS = 4 * 8
"""Pictures built ahead kept (about four trials' plots)."""


def _when(at: str | None) -> str:
    """``2026-12-18T17:50:12.345Z`` as ``2026-12-18 17:50`` (UTC)."""
    return "" if not at else at[:16].replace("T", " ")


def _pending_note(in_list: bool, wrapped: bool) -> str:
    """What ``j`` did, in words (``""``: the next pending trial after the one shown)."""
    if not in_list:
        return "next pending trial: beyond this list, added at its end"
    return "none pending after it: back to the list's first pending trial" if wrapped else ""


def fit_line(line: Text, width: int, keep: int) -> Text:
    """``line`` in ``width`` cells: its first ``keep`` cells (at most half the width) and
    its end, the middle replaced by an ellipsis."""
    if line.cell_len <= width or width < 8:
        return line
    keep = min(keep, width // 2)
    tail = width - keep - 1
    return line[:keep] + Text("…") + line[len(line) - tail:]


def clamp_window(window: tuple[float, float] | None, t) -> tuple[float, float] | None:
    """``window`` [s] shifted and cut to lie within the times ``t`` (``None``: the whole)."""
    if window is None or len(t) < 2:
        return None
    t0, t1 = float(t[0]), float(t[-1])
    w = min(window[1] - window[0], t1 - t0)
    start = min(max(window[0], t0), t1 - w)
    return (start, start + w)


class ReviewScreen(LimScreen):
    """One trial at a time, walking the app's review session."""

    DEFAULT_CSS = """
    ReviewScreen #trial-info {
        /* identity and designs, verdict and decision: they wrap at 80 columns; a fixed
           height, so the plots keep their size from trial to trial (no relayout, no redraw) */
        height: 3;
        padding: 0 1;
        background: $boost;
    }

    ReviewScreen #review-status {
        /* the counter and the last feedback: one line of its own, visible at every size */
        height: 1;
        padding: 0 1;
        background: $boost;
        color: $text;
    }

    ReviewScreen #review-body {
        height: 1fr;
    }

    ReviewScreen #plots {
        width: 1fr;
        grid-size: 2 2;
        grid-gutter: 0 1;
    }

    ReviewScreen #side {
        /* grows with the terminal (46 columns at every size cut the history's comments) */
        width: 34%;
        min-width: 36;
        max-width: 45%;
    }

    ReviewScreen #p-xy {
        height: 1fr;
        min-height: 6;
    }

    ReviewScreen #criteria {
        height: auto;
        max-height: 45%;
        /* scrolled sideways by the keys, with no horizontal scrollbar coming and going with a
           wider row (it would take a line from the track plot and re-lay the screen out) */
        overflow-x: auto;
        scrollbar-size-horizontal: 0;
    }

    ReviewScreen #history-panel {
        /* every event, newest first, comments wrapped in full; H (or Tab) focuses it and the
           arrows scroll it. Its share of the side is fixed, so a longer history never
           re-lays the plots out */
        height: 1fr;
        min-height: 4;
        border-top: solid $primary-darken-2;
        border-left: outer $background 0%;
        scrollbar-size-vertical: 1;
    }

    ReviewScreen #history-panel:focus {
        border-left: outer $accent;
    }

    ReviewScreen #history {
        width: 1fr;
        height: auto;
        padding: 0 1 0 0;
    }
    """

    BINDINGS = [
        Binding("a", "approve", "Approve", id="review.approve"),
        Binding("r", "reject", "Reject", id="review.reject"),
        Binding("u", "undo", "Undo", id="review.undo",
                tooltip="undo your standing decision on the trial shown"),
        Binding("n,right", "step(1)", "Next", id="review.next"),
        Binding("p,left", "step(-1)", "Prev", id="review.previous"),
        Binding("j", "next_pending", "Pending", id="review.next_pending"),
        Binding("c", "comment", "Comment", id="review.comment"),
        Binding("g", "goto_trial", "Go to", id="review.goto"),
        Binding("slash", "search", "Search", id="review.search"),
        Binding("l", "toggle_scale", "Scale", id="review.scale",
                tooltip="y scales: the data's, or the limits'"),
        Binding("z", "zoom(0.5)", "Zoom", id="review.zoom_in"),
        Binding("Z", "zoom(2)", "Zoom out", id="review.zoom_out", show=False),
        Binding("left_square_bracket", "pan(-1)", "Pan left", id="review.pan_left",
                show=False),
        Binding("right_square_bracket", "pan(1)", "Pan right", id="review.pan_right",
                show=False),
        Binding("H", "focus_history", "History", id="review.history", show=False,
                tooltip="focus the decision history (arrows scroll it; H again leaves it)"),
        Binding("escape", "close", "Back", id="review.back"),
    ]

    scale = var("data", init=False, always_update=True)
    """The y scales: the data's, or the limits' (every limit line in view)."""
    window: var[tuple[float, float] | None] = var(None, init=False, always_update=True)
    """The zoomed time window [s], ``None`` for the whole trial."""

    def __init__(self) -> None:
        super().__init__()
        self.trial = None
        """The trial shown, decoded."""
        self.history: list = []
        self._history_empty = False
        """Whether the history shown is the one-line "no decision yet"."""
        self.opened_event = 0
        """The trial's newest event when it was opened (a decision asks first when another
        reviewer's came after it)."""
        self.hidden = 0
        """Events of the history hidden from the reviewer (four eyes, before deciding)."""
        self.notice = ""
        self._prebuilt: dict[tuple, tuple] = {}
        """(plot id, picture key) -> picture built ahead (see :class:`ReviewPlot`)."""
        self._drawn: dict[str, tuple] = {}
        self.spans: dict[str, float] = {}
        """Plot id -> half height of its y scale (the plot spans -span..span)."""
        self._layout: tuple | None = None
        self._redraw_pending = False
        self._ahead_timer = None

    @property
    def session(self) -> ReviewSession:
        """The walk this screen shows (the app's)."""
        return self.lim.session

    @property
    def trial_id(self) -> int | None:
        """The trial shown."""
        return self.session.trial_id

    @property
    def list(self) -> ReviewList | None:
        """The list ``n``/``p`` walk (the trials table's set, or a search's matches)."""
        return self.session.list

    def compose(self) -> ComposeResult:
        yield Header()
        yield Static("", id="trial-info")
        yield Static("", id="review-status")
        with Horizontal(id="review-body"):
            with Grid(id="plots"):
                for k in range(self._max_inputs()):
                    yield ReviewPlot(id=f"p-in{k}")
                for k in range(self._max_outputs()):
                    yield ReviewPlot(id=f"p-out{k}")
            with Vertical(id="side"):
                yield CriteriaTable(id="criteria")
                with VerticalScroll(id="history-panel"):
                    yield Static("", id="history")
                yield ReviewPlot(id="p-xy")
        yield LimFooter()

    def _max_inputs(self) -> int:
        return max(len(self.lim.plant_info.inputs), 1) if self.lim.store else 1

    def _max_outputs(self) -> int:
        return max(len(self.lim.plant_info.outputs), 1) if self.lim.store else 3

    def on_mount(self) -> None:
        self.show(self.session.trial_id)

    @on(ReviewPlot.Resized)
    def plot_resized(self) -> None:
        """A plot changed size: redraw, once, after the layout settles."""
        if self.trial is not None and not self._redraw_pending:
            self._redraw_pending = True
            self.call_after_refresh(self._redraw_resized)

    def _redraw_resized(self) -> None:
        self._redraw_pending = False
        if self.trial is not None:
            self._draw_plots()  # only the plots whose size changed are rebuilt
            self._schedule_read_ahead()  # the neighbours' pictures, at the new sizes

    # -- reading ahead ---------------------------------------------------------------------

    @work(thread=True, exclusive=True, group="review-read-ahead", exit_on_error=False)
    def _read_ahead(self, ids: list[int], sizes: dict, scale: str, window_of, theme: str,
                    plotext_theme: str) -> None:
        """Decode the neighbours of the trial shown and build their plots, before they are
        asked for (the analyst looks at a trial far longer than this takes)."""
        session, console = self.session, self.app.console
        for trial_id in ids:
            try:
                tr = session.trials.get(trial_id)
                plant = self.lim.trial_plant(tr)
                _, plan = self._plan(tr, plant, sizes, scale, window_of)
            except Exception:  # shown (with its message) when the analyst gets there
                return
            for wid, key, draw in plan:
                if (wid, key) in self._prebuilt:
                    continue
                w, h = key[-2], key[-1]
                built = build_picture(draw, w, h, plotext_theme, console)
                if built is not None:
                    picture, span = built
                    self._prebuilt[(wid, key)] = ((w, h), theme, picture, span)
            try:
                while len(self._prebuilt) > PREBUILT_PLOTS:
                    self._prebuilt.pop(next(iter(self._prebuilt)), None)
            except RuntimeError:  # the screen took one meanwhile: trimmed next time
                pass

    def _schedule_read_ahead(self) -> None:
        ahead = self.session.neighbours()
        if ahead and self.is_attached:
            xy = self.query_one("#p-xy", ReviewPlot)
            self._read_ahead(ahead, self._sizes(), self.scale,
                             partial(clamp_window, self.window), self.app.theme,
                             xy.plotext_theme())

    # -- showing a trial -------------------------------------------------------------------

    def show(self, trial_id: int, live: bool = False) -> None:
        """Read trial ``trial_id`` (cache first) and redraw everything; ``live``: the same
        trial again because another process changed the database (what the analyst saw
        when the trial was opened stays the reference for "decided meanwhile")."""
        try:
            # four eyes: a second reviewer sees no other reviewer's decision until deciding
            history, self.hidden = self.lim.store.decisions.history_for(trial_id,
                                                                        self.lim.reviewer)
            trial = self.session.show(trial_id)
        except LimError as exc:
            self.notify(f"trial {trial_id} cannot be shown: {escape(clean(exc))}",
                        severity="error", timeout=8)
            return
        if not live:
            self.opened_event = history[-1].id if history else 0
        self.trial, self.history = trial, history
        self._draw_plots()
        self.query_one(CriteriaTable).show_verdict(trial.verdict)
        self._show_history()
        self._show_info()
        # once the analyst has the trial in view: the thread then competes with no key
        # press for the interpreter, and the plots have their real sizes
        if self._ahead_timer is not None:
            self._ahead_timer.stop()
        self._ahead_timer = self.set_timer(READ_AHEAD_AFTER_S, self._schedule_read_ahead)

    def store_changed(self) -> None:
        """Another process changed the database: the trial shown again (its decision and
        history); the plots are redrawn only if they changed."""
        if self.trial is not None:
            self.show(self.trial.id, live=True)

    def _standing(self):
        return standing_decision(self.history)

    @staticmethod
    def _designed_inputs(trial, plant) -> list[int]:
        """Indices of the plant inputs this trial's design drives (all of a combined one)."""
        names = [i.name for i in plant.inputs]
        spec = trial.spec
        if spec is not None:
            ks = [names.index(d.input) for d in spec.designs if d.input in names]
            if ks:
                return ks
        if trial.channel in names:
            return [names.index(trial.channel)]
        du = trial.result.du
        moving = [k for k in range(du.shape[1]) if np.any(du[:, k] != 0)]
        return moving or [0]

    def _sizes(self) -> dict[str, tuple[int, int]]:
        """Plot id -> (width, height) in characters (a default before the first layout)."""
        ids = ([f"p-in{k}" for k in range(self._max_inputs())]
               + [f"p-out{k}" for k in range(self._max_outputs())] + ["p-xy"])
        out = {}
        for wid in ids:
            size = self.query_one(f"#{wid}").size
            out[wid] = (size.width or (40 if wid == "p-xy" else 60), size.height or 12)
        return out

    def _plan(self, tr, plant, sizes: dict, scale: str, window_of) -> tuple[tuple, list]:
        """What to draw for trial ``tr``: its layout and, per plot, (id, key, draw).

        ``draw(plt)`` draws on any plotext figure (the widget's, or one in a thread that
        builds the picture ahead); ``key`` identifies the picture (same key, same picture).
        Pure: touches no widget, so the read-ahead thread runs it too.
        """
        res = tr.result
        t = res.t_s
        shown_in = self._designed_inputs(tr, plant)[:self._max_inputs()]
        outputs = list(plant.outputs)[:self._max_outputs()]
        window = window_of(t)
        plan = []
        for slot, k in enumerate(shown_in):
            inp = plant.inputs[k] if k < len(plant.inputs) else None
            label = clean(f"{inp.deviation_name} [{inp.unit or '-'}]" if inp else f"du{k}")
            wid = f"p-in{slot}"
            w, h = sizes[wid]

            def draw(plt, y=res.du[:, k], label=label, w=w, h=h):
                return draw_signal(plt, t, y, label, color="yellow", width=w, height=h,
                                   scale=scale, window=window)

            plan.append((wid, ("in", tr.id, k, label, scale, window, w, h), draw))
        for col, out in enumerate(outputs):
            levels = tuple(output_limits(tr.verdict.criteria, out.name))
            title = clean(f"{out.name} [{out.unit}]")
            wid = f"p-out{col}"
            w, h = sizes[wid]

            def draw(plt, y=res.dy[:, col], title=title, levels=levels, w=w, h=h):
                return draw_signal(plt, t, y, title, levels=levels, color="cyan", width=w,
                                   height=h, scale=scale, window=window)

            plan.append((wid, ("out", tr.id, col, title, levels, scale, window, w, h), draw))
        w, h = sizes["p-xy"]
        plan.append(("p-xy", ("xy", tr.id, window, w, h),
                     lambda plt: self._track_on(plt, tr, plant, window, w, h)))
        return (len(shown_in), len(outputs)), plan

    @staticmethod
    def _track_on(plt, tr, plant, window, width: int, height: int) -> None:
        res = tr.result
        speed = plant.speed_mps if np.isfinite(plant.speed_mps) else None
        if speed is None or res.dy.shape[1] < 2:
            draw_message(plt, "track", "operating speed of this plant unknown")
            return
        part = slice(None) if window is None else window_slice(res.t_s, window)
        x, y, _, _ = trajectory(res.t_s, res.dy, speed, res.pose0)
        along, lateral = track(np.asarray(x)[part], np.asarray(y)[part], res.pose0)
        draw_track(plt, along, lateral, width=width, height=height)

    def _draw_plots(self) -> None:
        tr = self.trial
        plant = self.lim.trial_plant(tr)
        layout, plan = self._plan(tr, plant, self._sizes(), self.scale,
                                  partial(clamp_window, self.window))
        self.arrange_plots(*layout)
        for wid, key, draw in plan:
            if self._drawn.get(wid) == key:
                continue
            widget = self.query_one(f"#{wid}", ReviewPlot)
            built = self._prebuilt.pop((wid, key), None)
            if built is not None:  # the picture is ready: the figure's data only if needed
                span = built[3]
                widget.use_prebuilt(built[:3], draw)
            else:
                span = draw(widget.plt)  # sets the figure's data; built on render
                widget.use_prebuilt(None)
            if span is not None:
                self.spans[wid] = span
            self._drawn[wid] = key
            widget.refresh()

    def _plot_columns(self, n_plots: int) -> int:
        """Two plots per row; three when two would leave each fewer than
        :data:`MIN_PLOT_ROWS` rows (a combined trial's five plots at 80x24 were 2 rows of
        data high)."""
        body = (self.size.height or self.app.size.height) - FIXED_ROWS
        if n_plots > 4 and body // -(-n_plots // 2) < MIN_PLOT_ROWS:
            return 3
        return 2

    def arrange_plots(self, n_inputs: int, n_outputs: int) -> None:
        """Show one plot per designed input and output, two (or three) per row."""
        columns = self._plot_columns(n_inputs + n_outputs)
        layout = (n_inputs, n_outputs, columns)
        if layout == self._layout:
            return
        self._layout = layout
        for slot in range(self._max_inputs()):
            self.query_one(f"#p-in{slot}").display = slot < n_inputs
        for slot in range(self._max_outputs()):
            self.query_one(f"#p-out{slot}").display = slot < n_outputs
        grid = self.query_one("#plots", Grid)
        grid.styles.grid_size_columns = columns
        grid.styles.grid_size_rows = max(1, -(-(n_inputs + n_outputs) // columns))

    def _designs_text(self, plant) -> str:
        tr = self.trial
        units = {i.name: i.unit for i in plant.inputs}
        spec = tr.spec
        if spec is None:
            std = "-" if tr.std is None else f"{tr.std:g}"
            period = "-" if tr.period_s is None else f"{tr.period_s:g} s"
            return f"std {std} · period {period}"
        parts = []
        for d in spec.designs:
            unit = units.get(d.input, "")
            unit = "" if unit in ("-", "1") else unit  # dimensionless
            kind = "" if d.kind == "blwn" else f" {d.kind}"
            parts.append(f"{clean(d.input)}: std {d.std:g}{(' ' + clean(unit)) if unit else ''}"
                         f", period {d.period_s:g} s{clean(kind)}")
        return " · ".join(parts)

    def _show_info(self) -> None:
        tr = self.trial
        plant = self.lim.trial_plant(tr)
        failed = [f"{c.name} {bound_text(c)}" for c in tr.verdict.criteria if not c.passed]
        failed_text = ", ".join(failed) or tr.verdict.failure or ""
        verdict = ("[green]✔ passed[/]" if tr.verdict.passed else
                   f"[red]✘ failed[/] ({escape(clean(failed_text))})")
        standing = self._standing()
        decision = DECISION_WORDS.get(standing.verdict if standing else None, "pending")
        style = {"approved": "bold green", "rejected": "bold red"}.get(decision, "yellow")
        who = f" by {escape(clean(standing.reviewer))}" if standing else ""
        clipped = (f" · [yellow]clipped {tr.result.clipped_fraction:.0%}[/]"
                   if tr.result.clipped_fraction > 0 else "")
        seed = "-" if tr.seed is None else str(tr.seed)
        line1 = (f"[b]trial {tr.id}[/] · seed {seed} · channel {escape(clean(tr.channel))} · "
                 f"{escape(self._designs_text(plant))}")
        line2 = f"auto {verdict} · decision [{style}]{decision}[/]{who}{clipped}"
        if self.hidden:
            line2 += (" · [yellow]four eyes: another reviewer's decision hidden until you "
                      "decide[/]")
        # a fixed height (three lines): never a new layout, the plots keep their size
        self.query_one("#trial-info", Static).update(f"{line1}\n{line2}", layout=False)
        self._show_status()

    def _counter(self) -> str:
        session = self.session
        n = len(session)
        title = session.list.title if session.list is not None else ""
        where = f" {escape(clean(title))}" if title else ""
        if session.position is None:
            return f"[yellow]not in the list[/] ({n}{where})"
        return f"[b]{session.position + 1}/{n}[/]{where}"

    def _show_status(self) -> None:
        parts = [self._counter()]
        if self.scale == "limits":
            parts.append("limits' scale")
        if self.window is not None and self.trial is not None:
            t = self.trial.result.t_s
            w0, w1 = clamp_window(self.window, t)
            parts.append(f"zoom {w0:g}-{w1:g} s of {float(t[-1] - t[0]):g} s")
        head = Text.from_markup(" · ".join(parts))
        line = head + Text.from_markup(" · " + self.notice) if self.notice else head
        status = self.query_one("#review-status", Static)
        width = status.content_region.width or self.app.size.width - 2
        # one fixed line: never a new layout; too long, the middle of the notice goes (a
        # comment echoed), never its end, which says what to do next ("p then u undoes")
        status.update(fit_line(line, width, len(head) + 2), layout=False)

    def _show_history(self) -> None:
        events = self.history
        widget = self.query_one("#history", Static)
        if not events:
            # one line, as the last pending trial's: no new layout (most trials of a review)
            empty = (f"history: {self.hidden} event(s) of another reviewer hidden until you "
                     "decide (four eyes)" if self.hidden else "history: no decision yet")
            widget.update(Text(empty, style="dim"), layout=not self._history_empty)
            self._history_empty = True
            return
        self._history_empty = False
        text = Text()
        by_id = {e.id: e for e in events}
        text.append(f"history ({len(events)} event{'s' if len(events) != 1 else ''}, "
                    "newest first)", style="bold")
        for e in events[::-1]:
            if e.event == "decide":
                what, style = DECISION_WORDS.get(e.verdict, e.verdict), (
                    "green" if e.verdict == "approve" else "red")
            elif e.event == "undo":
                undone = by_id.get(e.cancels)
                what = "undid " + ({"approve": "the approval", "reject": "the rejection"}
                                   .get(undone.verdict, "a decision") if undone else
                                   "a decision")
                style = "yellow"
            else:
                what, style = "comment", "cyan"
            text.append(f"\n{_when(e.at)} ")
            text.append(clean(e.reviewer), style="bold")
            text.append(f" {what}", style=style)
            if e.comment:
                text.append(f": {clean(e.comment)}")
        # laid out again (the text wraps to its panel and scrolls in it); the panel's own
        # height is fixed, so the plots keep their size
        widget.update(text)
        panel = self.query_one("#history-panel")
        if panel.scroll_y:  # a new trial's history starts at its newest event
            panel.scroll_home(animate=False)

    def action_focus_history(self) -> None:
        panel = self.query_one("#history-panel")
        if panel.has_focus:
            self.set_focus(None)
        else:
            panel.focus()

    # -- scale and zoom --------------------------------------------------------------------

    def action_toggle_scale(self) -> None:
        scale = SCALES[(SCALES.index(self.scale) + 1) % len(SCALES)]
        self.notice = ("y scales: the limits' (every limit line in view)"
                       if scale == "limits" else "y scales: the data's")
        self.scale = scale

    def watch_scale(self) -> None:
        self._draw_plots()
        self._show_status()

    def action_zoom(self, factor: float) -> None:
        t = self.trial.result.t_s
        t0, t1 = float(t[0]), float(t[-1])
        w0, w1 = clamp_window(self.window, t) or (t0, t1)
        width = min(max((w1 - w0) * factor, ZOOM_MIN_S), t1 - t0)
        if width >= t1 - t0 - 1e-9:
            self.notice = "zoom: the whole trial"
            self.window = None
        else:
            mid = 0.5 * (w0 + w1)
            self.notice = "z in, Z out, [ ] pan"
            self.window = clamp_window((mid - width / 2, mid + width / 2), t)

    def action_pan(self, direction: int) -> None:
        t = self.trial.result.t_s
        window = clamp_window(self.window, t)
        if window is None:
            self.notify("zoom in first (z): the whole trial is shown", timeout=2)
            return
        shift = 0.5 * (window[1] - window[0]) * direction
        panned = clamp_window((window[0] + shift, window[1] + shift), t)
        if panned == window:
            self.app.bell()
        self.notice = "z in, Z out, [ ] pan"
        self.window = panned

    def watch_window(self) -> None:
        if self.trial is not None:
            self._draw_plots()
            self._show_status()

    # -- navigation ------------------------------------------------------------------------

    def _go(self, trial_id: int, notice: str = "") -> None:
        self.notice = notice
        self.show(trial_id)

    def action_step(self, delta: int) -> None:
        next_id = self.session.step(delta)
        if next_id is None:
            self.app.bell()
            n = len(self.session)
            self.notify(f"first trial of the list (1/{n})" if delta < 0 else
                        f"last trial of the list ({n}/{n}): j goes to the next pending one",
                        timeout=3)
            return
        self._go(next_id)

    def action_next_pending(self) -> None:
        next_id, in_list = self.session.next_pending()
        if next_id is None:
            self.notify("no pending trial left: every trial has a decision", timeout=3)
            return
        self._go(next_id, _pending_note(in_list, self.session.wrapped))

    def action_goto_trial(self) -> None:
        def go(text: str | None) -> None:
            if not text:
                return
            try:
                trial_id = int(text.lstrip("#"))
            except ValueError:
                self.notify(f"go to: {escape(clean(text))!r} is not a trial id (a whole number)",
                            severity="warning", timeout=4)
                return
            self._goto(trial_id)

        self.app.push_screen(CommentScreen("Go to trial", placeholder="trial id, Enter to go"),
                             go)

    def _goto(self, trial_id: int) -> None:
        try:
            in_list = self.session.leave_for(trial_id)
        except LimError as exc:
            self.notify(f"go to: {escape(clean(exc))}", severity="warning", timeout=5)
            return
        self._go(trial_id, "" if in_list else "not in this list: n/p return to it")

    def action_search(self) -> None:
        def found(text: str | None) -> None:
            if text is None:
                return
            if not text:
                if self.session.end_search():
                    self.notice = "search cleared: back to the list"
                    self._show_status()
                return
            ids = self.session.search(text)
            if not ids:
                self.notify(f"search: no trial has {escape(clean(text))!r} in its comments "
                            "or failed criteria", severity="warning", timeout=5)
                return
            self._go(ids[0], "n/p walk the matches · / then Enter on an empty field: back")

        self.app.push_screen(CommentScreen(
            "Search comments and failed criteria",
            placeholder="text, e.g. drift or max_abs; Enter to search, empty: back to the list"),
            found)

    def action_close(self) -> None:
        self.dismiss()

    # -- decisions -------------------------------------------------------------------------

    def action_approve(self) -> None:
        self._decide("approve")

    def action_reject(self) -> None:
        self._decide("reject")

    def _decide(self, verdict: str) -> None:
        trial = self.trial
        against = (verdict == "approve") != trial.verdict.passed

        def write(comment: str | None) -> None:
            if comment is None:
                return
            if not self.lim.decide(trial.id, verdict, comment or None):
                return
            self.notice = (f"trial {trial.id} {DECISION_WORDS[verdict]}"
                           + (f" ({escape(clean(comment))})" if comment else "")
                           + " · p then u undoes")
            self._advance(trial.id)

        def ask_comment() -> None:
            if verdict == "reject":
                self.app.push_screen(CommentScreen(f"Reject trial {trial.id}: why?"), write)
            elif against:  # the reason an approval overrides the screening is recorded
                self.app.push_screen(CommentScreen(
                    f"Approve trial {trial.id} against the screening: why?",
                    placeholder="reason (optional), Enter to approve"), write)
            else:
                write("")

        def ask_against() -> None:
            if not against:
                ask_comment()
                return
            auto = "passed" if trial.verdict.passed else "failed"
            failed = ", ".join(f"{c.name} {bound_text(c)}" for c in trial.verdict.criteria
                               if not c.passed) or trial.verdict.failure or ""
            question = (f"Trial {trial.id} {auto} the automatic screening"
                        + ("" if trial.verdict.passed else f" ({clean(failed)})")
                        + f".\n{verdict.capitalize()} it anyway?")
            self.app.push_screen(ConfirmScreen(question, yes=verdict.capitalize(), no="Cancel"),
                                 lambda ok: ask_comment() if ok else None)

        meanwhile = self._decided_meanwhile(trial.id)
        if meanwhile is None:
            ask_against()
            return
        self.app.push_screen(ConfirmScreen(
            meanwhile + f"\n{verdict.capitalize()} it anyway?", yes=verdict.capitalize(),
            no="Cancel", screen_id="confirm-meanwhile"),
            lambda ok: ask_against() if ok else None)

    def _decided_meanwhile(self, trial_id: int) -> str | None:
        """What another reviewer decided on ``trial_id`` since it was opened, in words
        (``None``: nothing)."""
        try:
            # four eyes: what the analyst may see (a first reviewer's decision is no news
            # to tell a second one before deciding)
            history, _ = self.lim.store.decisions.history_for(trial_id, self.lim.reviewer)
        except LimError:
            return None  # the decision itself reports the store's error
        later = [e for e in history if e.id > self.opened_event and e.event != "comment"
                 and e.reviewer != self.lim.reviewer]
        if not later:
            return None
        e = later[-1]
        what = DECISION_WORDS.get(e.verdict, e.verdict) if e.event == "decide" else "undone"
        return (f"Since you opened trial {trial_id}, {clean(e.reviewer)} has {what} it "
                f"({_when(e.at)} UTC).")

    def _advance(self, decided_id: int) -> None:
        """Show the next trial of the list; past its end, the next pending one."""
        next_id, from_list = self.session.after_decision(decided_id)
        if next_id is None:
            self.notice += " · last trial of the list, no pending trial left"
            self.show(decided_id)
            return
        if not from_list:
            self.notice += (" · end of the list: back to its first pending trial"
                            if self.session.wrapped else " · end of the list: next pending trial")
        self.show(next_id)

    def action_undo(self) -> None:
        """Undo the reviewer's standing decision on the trial shown; say what was undone."""
        store = self.lim.store
        trial_id, reviewer = self.trial_id, self.lim.reviewer
        try:
            history = store.decisions.history(trial_id)
        except LimError as exc:
            self.notify(f"undo: {escape(clean(exc))}", severity="error", timeout=8)
            return
        standing = standing_decision(history)
        if store.decisions.review(trial_id) is not None:  # four eyes: one's own decision
            standing = undo_target(history, reviewer, None) or standing
        if standing is None:
            self.notify(f"trial {trial_id} has no decision to undo (p goes back to the "
                        "trial before)", timeout=4)
            return
        if standing.reviewer != reviewer:
            self.notify(escape(f"not undone: the standing decision on trial {trial_id} is "
                               f"{DECISION_WORDS[standing.verdict]} by {clean(standing.reviewer)}"
                               f" ({_when(standing.at)} UTC), not yours"),
                        severity="warning", timeout=8)
            return
        try:
            # event_id: refused if someone decided meanwhile (never cancels their decision)
            store.decisions.undo(trial_id, reviewer=reviewer, event_id=standing.id)
        except BadInput as exc:
            self.notify(f"not undone: {escape(clean(exc))}", severity="warning", timeout=8)
            return
        except LimError as exc:
            self.notify(f"undo not recorded: {escape(clean(exc))}", severity="error",
                        timeout=8)
            return
        self.history = store.decisions.history(trial_id)
        now = self._standing()
        after = ("pending again" if now is None else
                 f"now {DECISION_WORDS[now.verdict]} by {clean(now.reviewer)} (the decision "
                 "before)")
        noun = {"approve": "approval", "reject": "rejection"}[standing.verdict]
        self.notice = escape(f"undid your {noun} of trial {trial_id} ({_when(standing.at)} "
                             f"UTC): {after}")
        self.show(trial_id)

    def action_comment(self) -> None:
        trial_id = self.trial_id

        def save(text: str | None) -> None:
            if text and self.lim.comment(trial_id, text):
                self.notice = f"comment saved on trial {trial_id}"
                if trial_id == self.trial_id:
                    self.show(trial_id)

        self.app.push_screen(CommentScreen(f"Comment on trial {trial_id}",
                                           placeholder="comment, Enter to save"), save)
