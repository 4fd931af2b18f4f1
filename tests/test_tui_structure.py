"""lim-tui's structure, checked on the source: it uses Textual, textual-plotext and plotext
through their public API only; its screens reach lim's state through the typed
``self.lim`` (:class:`lim.tui.screens.base.LimApi`, which LimApp implements); the app's
stylesheet holds app-wide rules only (each screen and widget styles itself)."""

from __future__ import annotations

import ast
import importlib
import inspect
import re
from pathlib import Path

import pytest

pytest.importorskip("textual")

from textual.app import App  # noqa: E402
from textual.dom import DOMNode  # noqa: E402
from textual.screen import Screen  # noqa: E402

from lim.tui.app import LimApp  # noqa: E402
from lim.tui.screens.base import LimApi, LimModal, LimScreen  # noqa: E402

ROOT = Path(__file__).resolve().parents[1] / "tui"
FOREIGN = ("textual", "textual_plotext", "plotext")

PRIVATE_USES_ALLOWED = {
    # the standard library's documented way out at once (lim.tui.main.run)
    ("main.py", "_exit"),
    # Textual has no public hook for an error no handler caught: LimApp turns a damaged or
    # locked database into the store's one line and exit code (see its docstring)
    ("app.py", "_handle_exception"),
}


def _sources():
    for path in sorted(ROOT.rglob("*.py")):
        yield path.relative_to(ROOT).as_posix(), ast.parse(path.read_text())


def _modules():
    for path in sorted(ROOT.rglob("*.py")):
        parts = [p for p in path.relative_to(ROOT).with_suffix("").parts if p != "__init__"]
        yield importlib.import_module(".".join(["lim.tui", *parts]))


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def test_no_private_module_or_name_of_textual_or_plotext_is_imported():
    offenders = []
    for rel, tree in _sources():
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [f"{node.module}.{a.name}" for a in node.names]
            else:
                continue
            for name in names:
                parts = name.split(".")
                if parts[0] in FOREIGN and any(_private(p) for p in parts):
                    offenders.append(f"tui/{rel}:{node.lineno}: {name}")
    assert not offenders, offenders


def test_no_private_attribute_of_another_object_is_used():
    """``x._name`` only on ``self`` (lim's own privates): never a private of Textual's
    objects, of plotext's figures, or of another lim object."""
    offenders = []
    for rel, tree in _sources():
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and _private(node.attr)
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self",
                                                                                    "cls"))
                    and (rel, node.attr) not in PRIVATE_USES_ALLOWED):
                offenders.append(f"tui/{rel}:{node.lineno}: .{node.attr}")
    assert not offenders, offenders


def _lim_dom_classes():
    for module in _modules():
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == module.__name__ and issubclass(cls, DOMNode):
                yield cls


METACLASS_NAMES = {"_computes", "_css_type_name", "_css_type_names", "_decorated_handlers",
                   "_inherit_bindings", "_inherit_component_classes", "_inherit_css",
                   "_merged_bindings", "_reactives"}
"""Names Textual's metaclass writes into every DOMNode subclass (not lim's own)."""


def _private_names_used(cls) -> set[str]:
    """The private names a lim class defines or uses on itself: its methods and class
    attributes, and every ``self._x`` it reads or writes."""
    names = {n for n in cls.__dict__ if _private(n)} - METACLASS_NAMES
    for node in ast.walk(ast.parse(inspect.getsource(cls))):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id == "self" and _private(node.attr)):
            names.add(node.attr)
    return names


def test_no_lim_class_uses_or_replaces_a_private_of_its_textual_bases():
    """A method or attribute of lim's named like one of Textual's privates replaces it
    (Textual calls it, or reads it, as its own); ``self._x`` of Textual's reads its
    internals."""
    offenders = []
    for cls in _lim_dom_classes():
        bases = [b for b in cls.__mro__[1:] if not b.__module__.startswith("lim.")]
        instance = bases[0].__new__(bases[0])
        bases[0].__init__(instance)
        for name in sorted(_private_names_used(cls)):
            if any(name in vars(b) for b in bases) or name in vars(instance):
                offenders.append(f"{cls.__module__}.{cls.__name__}.{name}")
    assert offenders == ["lim.tui.app.LimApp._handle_exception"], offenders


def test_the_app_implements_what_the_screens_use_of_it():
    app = LimApp("unused.db", reviewer="anna")
    for name, declared in vars(LimApi).items():
        if name.startswith("_"):
            continue
        assert hasattr(app, name) or name in getattr(LimApi, "__annotations__", {}), name
        if callable(declared) and not isinstance(declared, property):
            mine = inspect.signature(getattr(LimApp, name))
            theirs = inspect.signature(declared)
            assert list(mine.parameters) == list(theirs.parameters), name
    for name in LimApi.__annotations__:
        assert hasattr(app, name), name


LIM_STATE = {"store", "session", "reviewer", "db_path", "plant", "plant_info", "plant_ref",
             "dynamics_cache", "trial_plant", "decide", "comment", "show_trials",
             "open_review", "last_reviewed_id"}


def test_screens_and_widgets_reach_lims_state_through_the_typed_accessor():
    """``self.lim.store``, never ``self.app.store``: what a screen uses of the app is typed."""
    offenders = []
    for rel, tree in _sources():
        if not rel.startswith(("screens/", "widgets/")):
            continue
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr in LIM_STATE
                    and isinstance(node.value, ast.Attribute) and node.value.attr == "app"):
                offenders.append(f"tui/{rel}:{node.lineno}: .app.{node.attr}")
    assert not offenders, offenders


def test_every_screen_of_lim_has_the_typed_app():
    untyped = [cls.__qualname__ for cls in _lim_dom_classes()
               if issubclass(cls, Screen) and not issubclass(cls, (LimScreen, LimModal))]
    assert not untyped, untyped


def test_the_app_stylesheet_holds_app_wide_rules_only():
    """No id and no lim screen or widget in app.tcss: those style themselves
    (DEFAULT_CSS), so a screen's look is read in its module."""
    css = re.sub(r"/\*.*?\*/", "", (ROOT / "app.tcss").read_text(), flags=re.S)
    selectors = [s.strip() for s in re.findall(r"([^{}]+)\{", css)]
    lim_names = {cls.__name__ for cls in _lim_dom_classes()}
    assert selectors, "app.tcss is empty: drop CSS_PATH instead"
    for selector in selectors:
        assert "#" not in selector, selector
        assert not set(re.findall(r"[A-Za-z]\w*", selector)) & lim_names, selector
    assert App.CSS_PATH is None and LimApp.CSS_PATH == "app.tcss"
