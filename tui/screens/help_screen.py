"""Help: every key of every screen, read from the bindings themselves (never out of date)."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import DataTable, Static

WORKFLOW = (
    "The method, screen by screen: [b]d[/] dynamics (delay, settling, admissible change "
    "periods) -> [b]s[/] design and sweep (acceptance map) -> [b]h[/] trials: review each one, "
    "approve or reject -> [b]i[/] identification from the approved trials, merge, validate, "
    "export. [b]ctrl+p[/] searches every command; the mouse works everywhere."
)


def _sections():
    from lim.tui.app import LimApp
    from lim.tui.screens.dynamics_screen import DynamicsScreen
    from lim.tui.screens.home_screen import HomeScreen
    from lim.tui.screens.identify_screen import IdentifyScreen
    from lim.tui.screens.model_plots_screen import ModelPlotsScreen
    from lim.tui.screens.mpc_screen import MpcScreen
    from lim.tui.screens.review_screen import ReviewScreen
    from lim.tui.screens.sweep_screen import SweepScreen

    return [("everywhere", LimApp), ("trials", HomeScreen), ("review", ReviewScreen),
            ("dynamics", DynamicsScreen), ("sweep", SweepScreen),
            ("identification", IdentifyScreen), ("model plots", ModelPlotsScreen),
            ("MPC", MpcScreen)]


def _key_text(key: str) -> str:
    return ", ".join(k.replace("question_mark", "?") for k in key.split(","))


class HelpScreen(ModalScreen[None]):
    """A table of keys: where, key, what, binding id (for keymaps)."""

    BINDINGS = [Binding("escape,q,question_mark,f1", "dismiss", "Close", id="help.close")]

    def compose(self) -> ComposeResult:
        with VerticalScroll(classes="dialog help"):
            yield Static("lim-tui keys", classes="question")
            yield Static(WORKFLOW, classes="hint")
            yield DataTable(id="help-keys", cursor_type="row", zebra_stripes=True)

    def on_mount(self) -> None:
        table = self.query_one(DataTable)
        table.add_columns("screen", "key", "does", "id")
        for section, cls in _sections():
            for b in cls.BINDINGS:
                if isinstance(b, Binding):
                    table.add_row(section, _key_text(b.key), b.description, b.id or "")
        table.add_row("everywhere", "ctrl+p", "command palette (themes, screens, actions)", "")
