"""Help: every key of every screen, read from the bindings themselves (never out of date).

The table is generated: the app's own keys first (the help reads them from the app it runs
in, never importing the app's module), then every module of :mod:`lim.tui.screens` and
:mod:`lim.tui.widgets` is imported and every screen or widget class of lim.tui that declares
``BINDINGS`` gets a section, so a screen added later (with ids and descriptions on its
bindings, as the project requires) appears here without an edit. A class may name its
section with ``HELP_SECTION``.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
import sys

from textual.app import ComposeResult
from textual.binding import Binding
from textual.dom import DOMNode
from textual.keys import format_key
from textual.widgets import DataTable, Static

from lim.tui.screens.base import LimModal
from lim.tui.widgets.dialog import Dialog

WORKFLOW = (
    "The method, screen by screen: [b]d[/] dynamics (delay, settling, admissible change "
    "periods) -> [b]s[/] design and sweep (acceptance map) -> [b]h[/] trials: review each one, "
    "approve or reject -> [b]i[/] identification from the approved trials, merge, validate, "
    "export. [b]Tab[/] moves between the fields of a screen, in reading order. "
    "[b]ctrl+p[/] searches every command; the mouse works everywhere."
)

SECTION_ORDER = ("everywhere", "trials", "review", "dynamics", "sweep", "identification")
"""The workflow's screens first; any other section follows in alphabetical order."""

SECTION_NAMES = {"LimApp": "everywhere", "HomeScreen": "trials",
                 "IdentifyScreen": "identification", "ConfirmScreen": "dialog: confirm",
                 "CommentScreen": "dialog: comment", "CampaignScreen": "dialog: campaign",
                 "ErrorScreen": "database error", "HelpScreen": "this help"}

PACKAGES = ("lim.tui.screens", "lim.tui.widgets")

EXTRA_KEYS = [
    ("everywhere", "ctrl+p", "command palette (themes, screens, actions)", ""),
    ("everywhere", "ctrl+c", "tells how to quit (ctrl+q)", ""),
    ("everywhere", "tab, shift+tab", "next / previous field of the screen", ""),
]
"""Keys Textual itself provides (no binding of lim's own)."""


def section_name(cls: type) -> str:
    """``HELP_SECTION``, else a known name, else the class name in words
    (``ModelBoardScreen`` -> ``model board``)."""
    own = cls.__dict__.get("HELP_SECTION")
    if own:
        return own
    if cls.__name__ in SECTION_NAMES:
        return SECTION_NAMES[cls.__name__]
    name = re.sub(r"(Screen|Modal)$", "", cls.__name__) or cls.__name__
    return re.sub(r"(?<!^)(?=[A-Z])", " ", name).lower()


def _import_all() -> None:
    for package in PACKAGES:
        pkg = importlib.import_module(package)
        for info in pkgutil.iter_modules(pkg.__path__):
            importlib.import_module(f"{package}.{info.name}")


def _subclasses(cls: type) -> list[type]:
    out = []
    for sub in cls.__subclasses__():
        out.append(sub)
        out.extend(_subclasses(sub))
    return out


def binding_classes(app_class: type) -> list[type]:
    """``app_class`` (lim's App) and every screen or widget class of lim.tui declaring its
    own BINDINGS."""
    _import_all()
    classes = [c for c in dict.fromkeys(_subclasses(DOMNode))
               if c.__module__.startswith("lim.tui.") and c.__dict__.get("BINDINGS")
               and c is not app_class and _importable(c)]
    return [app_class, *classes]


def _importable(cls: type) -> bool:
    """A public class its module exports (not a test's leftover or a private helper)."""
    module = sys.modules.get(cls.__module__)
    return not cls.__name__.startswith("_") and getattr(module, cls.__name__, None) is cls


def help_rows(app_class: type) -> list[tuple[str, str, str, str]]:
    """(section, keys, what it does, binding id) for every binding of ``app_class`` (lim's
    App) and its screens, in workflow order."""
    rows: dict[str, list[tuple[str, str, str, str]]] = {}
    for cls in binding_classes(app_class):
        section = section_name(cls)
        for b in cls.__dict__["BINDINGS"]:
            if isinstance(b, Binding):
                rows.setdefault(section, []).append(
                    (section, _key_text(b.key), b.description, b.id or ""))
    for row in EXTRA_KEYS:
        rows.setdefault(row[0], []).append(row)
    order = [s for s in SECTION_ORDER if s in rows] + sorted(set(rows) - set(SECTION_ORDER))
    return [row for s in order for row in rows[s]]


def _key_text(key: str) -> str:
    """The keys as typed (``[``, ``/``, ``?``), never Textual's names for the characters
    (``left_square_bracket``); named keys (``enter``, ``right``, ``ctrl+q``) by name."""
    return ", ".join(_one_key(k.strip()) for k in key.split(","))


def _one_key(key: str) -> str:
    typed = format_key(key)
    return typed if len(typed) == 1 and typed.isascii() and typed.isprintable() else key


class HelpScreen(LimModal[None]):
    """A table of keys: where, key, what, binding id (for keymaps)."""

    DEFAULT_CSS = """
    HelpScreen Dialog {
        width: 96;
        height: 90%;
    }

    HelpScreen #help-keys {
        height: 1fr;
    }
    """

    BINDINGS = [Binding("escape,q,question_mark,f1", "dismiss", "Close", id="help.close")]

    def compose(self) -> ComposeResult:
        # the table scrolls, the title and the workflow stay in view
        with Dialog():
            yield Static("lim-tui keys", classes="question")
            yield Static(WORKFLOW, classes="hint")
            yield DataTable(id="help-keys", cursor_type="row", zebra_stripes=True)

    def on_mount(self) -> None:
        table = self.query_one(DataTable)
        table.add_columns("screen", "key", "does", "id")
        for row in help_rows(type(self.app)):
            table.add_row(*row)
        table.focus()
