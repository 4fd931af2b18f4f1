"""Review of one trial: the paper's scopes (input and deviations, trajectory) and verdicts.

The analyst approves (``a``) or rejects (``r``) every trial; each decision is written to the
store at once and the next trial of the list is shown. A decision against the automatic
verdict asks for a confirmation first. ``u`` undoes the last decision of this session (an
undo event in the history, nothing is deleted).

Redraw speed: a trial is read and decoded on the event loop (a few ms for 6,001 samples)
and each signal is reduced to a min/max envelope of a few hundred points before plotting.
"""

from __future__ import annotations

import numpy as np
from rich.markup import escape
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Footer, Header, Static
from textual_plotext import PlotextPlot

from lim.core.usertext import clean
from lim.tui.plotting import draw_message, draw_signal, draw_xy, output_limits
from lim.tui.widgets.criteria_table import CriteriaTable
from lim.tui.widgets.trial_table import DECISION_WORDS


class ReviewScreen(Screen):
    """One trial at a time, walking through ``ids`` (the trials table as loaded)."""

    BINDINGS = [
        Binding("a", "approve", "Approve", id="review.approve"),
        Binding("r", "reject", "Reject", id="review.reject"),
        Binding("u", "undo", "Undo", id="review.undo"),
        Binding("n,right", "step(1)", "Next", id="review.next"),
        Binding("p,left", "step(-1)", "Prev", id="review.previous"),
        Binding("j", "next_pending", "Pending", id="review.next_pending"),
        Binding("c", "comment", "Comment", id="review.comment"),
        Binding("escape", "close", "Back", id="review.back"),
    ]

    def __init__(self, trial_id: int, ids: list[int]) -> None:
        super().__init__()
        self.ids = list(ids)
        if trial_id not in self.ids:
            self.ids.append(trial_id)
        self.trial_id = trial_id
        self.trial = None
        self.notice = ""

    def compose(self) -> ComposeResult:
        yield Header()
        yield Static("", id="trial-info")
        with Horizontal(id="review-body"):
            with Grid(id="plots"):
                yield PlotextPlot(id="p-input")
                for k in range(3):  # the plant's three output deviations
                    yield PlotextPlot(id=f"p-out{k}")
            with Vertical(id="side"):
                yield CriteriaTable(id="criteria")
                yield PlotextPlot(id="p-xy")
        yield Footer()

    def on_mount(self) -> None:
        self.show(self.trial_id)

    # -- showing a trial -------------------------------------------------------------------

    def show(self, trial_id: int) -> None:
        """Read trial ``trial_id`` and redraw everything."""
        self.trial_id = trial_id
        self.trial = self.app.store.get_trial(trial_id)
        self._draw_plots()
        self.query_one(CriteriaTable).show_verdict(self.trial.verdict)
        self._show_info()

    def _draw_plots(self) -> None:
        tr = self.trial
        res = tr.result
        t = res.t_s
        plant = self.app.trial_plant(tr)
        inputs = plant.inputs
        p_input = self.query_one("#p-input", PlotextPlot)
        names = [i.name for i in inputs]
        k = names.index(tr.channel) if tr.channel in names else 0
        inp = inputs[k] if k < len(inputs) else None
        label = f"{inp.deviation_name} [{inp.unit or '-'}]" if inp else f"du{k}"
        draw_signal(p_input.plt, t, res.du[:, k], clean(label), color="yellow",
                    width=p_input.size.width)
        p_input.refresh()
        for col, out in enumerate(plant.outputs):
            widget = self.query_one(f"#p-out{col}", PlotextPlot)
            levels = output_limits(tr.verdict.criteria, out.name)
            draw_signal(widget.plt, t, res.dy[:, col], clean(f"{out.name} [{out.unit}]"),
                        levels=levels, width=widget.size.width)
            widget.refresh()
        xy = self.query_one("#p-xy", PlotextPlot)
        speed = plant.speed_mps if np.isfinite(plant.speed_mps) else None
        if speed is None:
            draw_message(xy.plt, "trajectory", "operating speed of this plant unknown")
        else:
            from lim.core.deviations import trajectory

            x, y, x_ref, y_ref = trajectory(t, res.dy, speed, res.pose0)
            draw_xy(xy.plt, np.asarray(x), np.asarray(y), np.asarray(x_ref), np.asarray(y_ref),
                    width=xy.size.width)
        xy.refresh()

    def _show_info(self) -> None:
        tr = self.trial
        failed = ", ".join(tr.verdict.failed_names) or tr.verdict.failure
        verdict = ("[green]✔ passed[/]" if tr.verdict.passed else
                   f"[red]✘ failed[/] ({escape(clean(failed))})")
        decision = DECISION_WORDS.get(tr.decision, tr.decision)
        style = {"approved": "bold green", "rejected": "bold red"}.get(decision, "yellow")
        who = f" by {escape(clean(tr.reviewer))}" if tr.reviewer else ""
        pos = self.ids.index(self.trial_id) + 1
        std = "-" if tr.std is None else f"{tr.std:g}"
        period = "-" if tr.period_s is None else f"{tr.period_s:g} s"
        clipped = (f" · [yellow]clipped {tr.result.clipped_fraction:.0%}[/]"
                   if tr.result.clipped_fraction > 0 else "")
        text = (f"[b]trial {tr.id}[/] · channel {tr.channel} · std {std} · period {period} · "
                f"seed {tr.seed} · auto {verdict} · decision [{style}]{decision}[/]{who}"
                f"{clipped} · {pos}/{len(self.ids)}")
        if self.notice:
            text += f"\n{self.notice}"
        self.query_one("#trial-info", Static).update(text)

    # -- navigation ------------------------------------------------------------------------

    def action_step(self, delta: int) -> None:
        i = self.ids.index(self.trial_id) + delta
        if 0 <= i < len(self.ids):
            self.notice = ""
            self.show(self.ids[i])
        else:
            self.app.bell()
            self.notify("first trial of the list" if i < 0 else "last trial of the list",
                        timeout=2)

    def _next_pending_id(self) -> int | None:
        """The next pending trial: after this one in its channel, then anywhere."""
        store, channel = self.app.store, self.trial.channel
        for kwargs in ({"after_id": self.trial_id, "channel": channel}, {"channel": channel},
                       {"after_id": self.trial_id}, {}):
            next_id = store.next_pending(**kwargs)
            if next_id is not None:
                return next_id
        return None

    def action_next_pending(self) -> None:
        next_id = self._next_pending_id()
        if next_id is None:
            self.notify("no pending trial left: every trial has a decision", timeout=3)
            return
        if next_id not in self.ids:
            self.ids.append(next_id)
        self.notice = ""
        self.show(next_id)

    def action_close(self) -> None:
        self.dismiss()

    # -- decisions -------------------------------------------------------------------------

    def action_approve(self) -> None:
        self._decide("approve")

    def action_reject(self) -> None:
        self._decide("reject")

    def _decide(self, verdict: str) -> None:
        from lim.tui.screens.modals import CommentScreen, ConfirmScreen

        trial = self.trial
        against = (verdict == "approve") != trial.verdict.passed

        def write(comment: str | None) -> None:
            if comment is None:
                return
            if not self.app.decide(trial.id, verdict, comment or None):
                return
            self.notice = (f"trial {trial.id} {DECISION_WORDS[verdict]}"
                           + (f" ({escape(clean(comment))})" if comment else "") + " · u undoes")
            self._advance(trial.id)

        def ask_comment() -> None:
            if verdict == "reject":
                self.app.push_screen(CommentScreen(f"Reject trial {trial.id}: why?"), write)
            else:
                write("")

        if against:
            auto = "passed" if trial.verdict.passed else "failed"
            question = (f"Trial {trial.id} {auto} the automatic screening"
                        + ("" if trial.verdict.passed else
                           f" ({', '.join(trial.verdict.failed_names) or trial.verdict.failure})")
                        + f".\n{verdict.capitalize()} it anyway?")
            self.app.push_screen(ConfirmScreen(question, yes=verdict.capitalize(), no="Cancel"),
                                 lambda ok: ask_comment() if ok else None)
        else:
            ask_comment()

    def _advance(self, decided_id: int) -> None:
        """Show the next trial of the list; past its end, the next pending one."""
        i = self.ids.index(decided_id)
        if i + 1 < len(self.ids):
            self.show(self.ids[i + 1])
            return
        next_id = self._next_pending_id()
        if next_id is None:
            self.notice += " · last trial of the list, no pending trial left"
            self.show(decided_id)
            return
        self.ids.append(next_id)
        self.notice += " · end of the list: next pending trial"
        self.show(next_id)

    def action_undo(self) -> None:
        undone = self.app.undo_last()
        if undone is None:
            self.notify("nothing to undo in this session", timeout=3)
            return
        if undone not in self.ids:
            self.ids.append(undone)
        self.notice = f"decision on trial {undone} undone: pending again"
        self.show(undone)

    def action_comment(self) -> None:
        from lim.tui.screens.modals import CommentScreen

        trial_id = self.trial_id

        def save(text: str | None) -> None:
            if text and self.app.comment(trial_id, text):
                self.notify(f"comment saved on trial {trial_id}", timeout=2)

        self.app.push_screen(CommentScreen(f"Comment on trial {trial_id}",
                                           placeholder="comment, Enter to save"), save)
