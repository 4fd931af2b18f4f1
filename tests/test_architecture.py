"""The house rules, checked on the source: lim.core and lim.data are libraries (no Textual, no
printing), the layers import one way down, the import graph has no cycle (imports inside
functions included), and an import inside a function says why it is there."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"core": "lim.core", "data": "lim.data", "tui": "lim.tui"}

LAYERS = (
    # bottom to top: a module may import its own layer and the layers below it, never above
    "lim.core.base",        # errors, names, trials, verdicts, signals, deviations, files
    "lim.core.plant",       # the plant interface, its declaration, loading and checking
    "lim.core.sim",         # simulation of trials
    "lim.core.screening",   # criteria, screening, re-screening
    "lim.core.ident",       # trial sets, estimation, the LIM, its checks, export
    "lim.core.plants",      # the built-in plants (found by name, never imported by the library)
    "lim.core.control",     # the MPC and the closed loop
    "lim.core.study",       # dynamics, design, sweeps, plans, measured trials
    "lim.core.pipeline",    # the method over a store: workflow, batch, selection
    "lim.core.report",      # the campaign report
    "lim.core",             # the public API (lazy: imports nothing at import time)
    "lim.data",             # the SQLite store (implements lim.core.base.ports)
    "lim.core.cli",         # lim-core: core and data composed
    "lim.tui",              # lim-tui: everything composed
)

LAZY_MARK = "# lazy:"
"""An import inside a function carries this comment with its reason (start-up time: what the
import costs and who is spared it), on its line or the line above."""

LAZY_BY_RULE = ("lim.core.cli.cmd_",)
"""Modules whose function-level imports are lazy by a documented rule: each ``lim-core``
command imports its work inside ``run`` (:mod:`lim.core.cli.main`), so ``lim-core --help`` and
every other command load none of it."""


def _modules():
    for folder, package in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            yield ".".join([package, *parts]), path


MODULES = dict(_modules())


ENTRY_POINTS = {"lim.core.__main__": "lim.core.cli"}
"""Modules that sit in a package but run a front end (``python -m lim.core`` is ``lim-core``):
they belong to the front end's layer."""


def layer_of(module: str) -> int:
    if module in ENTRY_POINTS:
        return LAYERS.index(ENTRY_POINTS[module])
    best = max((lay for lay in LAYERS if module == lay or module.startswith(lay + ".")),
               key=len)
    return LAYERS.index(best)


def _resolve(name: str) -> str:
    """The lim module an imported name lives in (``a.b.func`` -> ``a.b``)."""
    while name not in MODULES and "." in name:
        name = name.rsplit(".", 1)[0]
    return name


@cache
def imports(module: str) -> tuple[tuple[int, str, bool], ...]:
    """(line, imported lim module, inside a function) for every import of ``module``."""
    path = MODULES[module]
    tree = ast.parse(path.read_text())
    top = {id(node) for node in tree.body}
    top |= {id(n) for node in tree.body if isinstance(node, (ast.If, ast.Try))
            for n in ast.walk(node)}
    found = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names]
        for name in names:
            if name.startswith("lim."):
                target = _resolve(name)
                if target != module:
                    found.append((node.lineno, target, id(node) not in top))
    return tuple(found)


def test_core_and_data_never_import_textual():
    names = [m for m in MODULES if not m.startswith("lim.tui")]
    code = ("import importlib, sys\n"
            f"for m in {names!r}: importlib.import_module(m)\n"
            "bad = sorted(m for m in sys.modules\n"
            "             if m.split('.')[0] in ('textual', 'textual_plotext'))\n"
            "print(','.join(bad))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", f"Textual imported by lim.core/lim.data: {proc.stdout}"


def test_core_library_does_not_print():
    offenders = []
    for name, path in MODULES.items():
        if name.startswith(("lim.core.cli", "lim.tui")):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print":
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not offenders, f"print() in library code: {offenders}"


def test_every_module_is_in_a_layer():
    assert all(any(m == lay or m.startswith(lay + ".") for lay in LAYERS) for m in MODULES)


def test_the_layers_import_downwards_only():
    offenders = []
    for module, path in MODULES.items():
        for line, target, _ in imports(module):
            if layer_of(target) > layer_of(module):
                offenders.append(f"{path.relative_to(ROOT)}:{line}: {module} "
                                 f"({LAYERS[layer_of(module)]}) imports {target} "
                                 f"({LAYERS[layer_of(target)]})")
    assert not offenders, "\n".join(offenders)


def test_the_library_never_imports_its_own_public_facade():
    """``lim.core`` (the package) re-exports the public API lazily; the modules below it
    import the module that defines a name, never the facade (a cycle at run time)."""
    offenders = [f"{MODULES[m].relative_to(ROOT)}:{line}" for m in MODULES
                 if m.startswith("lim.core.") and not m.startswith("lim.core.cli")
                 for line, target, _ in imports(m) if target == "lim.core"]
    assert not offenders, offenders


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


PACKAGES = [pytest.param("lim.core", id="core"), pytest.param("lim.data", id="data"),
            pytest.param("lim.tui", id="tui")]


@pytest.mark.parametrize("package", PACKAGES)
def test_the_import_graph_has_no_cycle_inside_functions_too(package):
    inside = [m for m in MODULES if m == package or m.startswith(package + ".")]
    graph = {m: {t for _, t, _ in imports(m) if t in inside} for m in inside}
    cycle = _cycle(graph)  # across packages the layers forbid one
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_a_cycle_is_found_where_there_is_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize("package", PACKAGES)
def test_an_import_inside_a_function_says_why(package):
    offenders = []
    for module, path in MODULES.items():
        if module.startswith(LAZY_BY_RULE) or not module.startswith(package + "."):
            continue
        lines = path.read_text().splitlines()
        for line, target, inside in imports(module):
            if not inside:
                continue
            here, above = lines[line - 1], lines[line - 2] if line > 1 else ""
            if LAZY_MARK not in here and LAZY_MARK not in above:
                offenders.append(f"{path.relative_to(ROOT)}:{line}: {target}")
    assert not offenders, (f"{len(offenders)} imports inside functions without a "
                           f"'{LAZY_MARK} reason' comment:\n" + "\n".join(offenders))


SHIP_NAMES = {"n", "delta", "dx", "dy", "dpsi", "dn", "ddelta"}
"""The built-in ship's input, output and input-deviation names."""

ALLOWED = {
    # the signals table's column of output deviations (beside du), not the ship's dy output
    ("data/migrations.py", "dy"), ("data/records.py", "dy"),
    # the key n (next trial) of the model-against-data screen, not the ship's input
    ("tui/screens/model_data_screen.py", "n"),
}


def test_no_layer_names_the_ship_outside_its_own_modules():
    """A plant declares its names: nothing outside lim.core.plants uses the built-in ship's
    input or output names as values (keys, defaults, choices)."""
    offenders = []
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = str(path.relative_to(ROOT))
            if rel.startswith("core/plants/"):
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if (isinstance(node, ast.Constant) and node.value in SHIP_NAMES
                        and (rel, node.value) not in ALLOWED):
                    offenders.append(f"{rel}:{node.lineno}: {node.value!r}")
    assert not offenders, offenders


FLAG = re.compile(r"(?<![\w-])(--[a-z][\w-]*|-o)(?![\w-])")
"""A command-line flag in a text (``--period``, ``-o``)."""


def error_classes() -> set[str]:
    """The names of lim's error classes: LimError and every subclass the library defines."""
    import lim.core.base.errors
    import lim.core.control.mpc  # noqa: F401 - defines QpFailed
    import lim.data.errors  # noqa: F401 - the store's errors

    classes, todo = set(), [lim.core.base.errors.LimError]
    while todo:
        cls = todo.pop()
        classes.add(cls.__name__)
        todo += cls.__subclasses__()
    return classes


def flags_in_errors(source: str, classes: set[str]) -> list[tuple[int, str]]:
    """(line, text) of every string literal naming a flag in an error of ``source``: in a
    ``raise`` statement, or in a call of an error class anywhere (a helper that builds the
    error it returns), f-string parts included."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        called = node.func.attr if isinstance(node, ast.Call) and isinstance(
            node.func, ast.Attribute) else getattr(getattr(node, "func", None), "id", None)
        if isinstance(node, ast.Raise) or called in classes:
            found |= {(sub.lineno, sub.value) for sub in ast.walk(node)
                      if isinstance(sub, ast.Constant) and isinstance(sub.value, str)
                      and FLAG.search(sub.value)}
    return sorted(found)


def test_no_library_error_names_a_command_line_flag():
    """lim.core (outside its CLI) and lim.data say which input is wrong in an error's
    attributes: no message of theirs names a flag of lim-core (the CLI renders one)."""
    classes = error_classes()
    offenders = [f"{path.relative_to(ROOT)}:{line}: {text!r}"
                 for module, path in MODULES.items()
                 if module.startswith(("lim.core.", "lim.data"))
                 and not module.startswith("lim.core.cli")
                 for line, text in flags_in_errors(path.read_text(), classes)]
    assert not offenders, "\n".join(offenders)


def test_a_flag_in_an_error_is_found_wherever_it_is():
    classes = error_classes()
    planted = '''
def check(period_s, path):
    if period_s <= 0:
        raise BadInput(f"--period: must be > 0, got {period_s}")
    if path.exists():
        raise BadInput(f"{path!r} exists; use --force to replace it") from None
    return UnknownId("model 3: no such model (lim-core export 3 -o m.json)")


def fine(period_s):
    label = "--period"  # not an error: the CLI's own text may name flags
    raise BadInput("must be > 0", param="period_s", value=period_s)
'''
    assert [text for _, text in flags_in_errors(planted, classes)] == [
        "--period: must be > 0, got ", " exists; use --force to replace it",
        "model 3: no such model (lim-core export 3 -o m.json)"]
