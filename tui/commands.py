"""Command-palette provider (ctrl+p): every step of the method, by name."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from textual.command import DiscoveryHit, Hit, Hits, Provider


def _home_action(app, action: str) -> None:
    """Run an action of the trials screen (e.g. ``bulk_decide``), going there first."""
    if app.store is None:
        return
    app.action_goto("home")
    home = app.trials_screen()
    if home is not None:
        getattr(home, f"action_{action}")()


class LimCommands(Provider):
    """Navigation and actions of lim-tui, searchable in the command palette."""

    def _commands(self) -> list[tuple[str, str, Callable[[], object]]]:
        app = self.app
        cmds: list[tuple[str, str, Callable[[], object]]] = [
            ("Go to trials", "the trials table with the counts per channel",
             partial(app.run_action, "goto('home')")),
            ("Go to dynamics", "step responses, delay, settling and change-period bounds",
             partial(app.run_action, "goto('dynamics')")),
            ("Go to design and sweep", "choose std, periods and seeds, run a sweep",
             partial(app.run_action, "goto('sweep')")),
            ("Go to identification", "identify, merge, validate and export the LIM",
             partial(app.run_action, "goto('identify')")),
            ("Go to the model board", "every stored model with its checks: sort, compare, "
             "merge, against data", partial(app.run_action, "goto('models')")),
            ("Go to the MPC in closed loop", "a stored LIM driving the nonlinear plant in a "
             "scenario (k)", partial(app.run_action, "goto('mpc')")),
            ("Write the campaign report", "one self-contained HTML file (R)",
             partial(app.run_action, "report")),
            ("Review next pending trial", "the next trial without a decision",
             partial(app.run_action, "next_pending")),
            ("Four-eyes agreement", "two reviewers' kappa per channel and criterion, the "
             "disagreement queue (A)", partial(app.run_action, "agreement")),
            ("Show keys", "every key binding of every screen",
             partial(app.run_action, "help")),
            ("Run default campaign", "Table 1 grid on the built-in plant, screened",
             partial(app.run_action, "default_campaign")),
            ("Decide all trials of the filter", "approve or reject every trial shown (B)",
             partial(_home_action, app, "bulk_decide")),
            ("Undo my last group of decisions", "take back the last bulk decision (U)",
             partial(_home_action, app, "undo_group")),
            ("Re-screen trials with a criteria file", "a new screening version of the "
             "trials shown, decisions untouched (C)",
             partial(_home_action, app, "rescreen")),
        ]
        channels = app.plant_info.channel_names if app.store is not None else ()
        for channel in channels:
            cmds.append((f"Trials of channel {channel}", f"filter the table to channel {channel}",
                         partial(app.show_trials, channel=channel)))
        for decision in ("pending", "approved", "rejected"):
            cmds.append((f"Show {decision} trials", f"filter the table to {decision} trials",
                         partial(app.show_trials, decision=decision)))
        return cmds

    async def discover(self) -> Hits:
        for name, help_text, command in self._commands():
            yield DiscoveryHit(name, command, help=help_text)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for name, help_text, command in self._commands():
            score = matcher.match(name)
            if score > 0:
                yield Hit(score, matcher.highlight(name), command, help=help_text)
