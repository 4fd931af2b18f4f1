"""lim.core and lim.data are libraries: no Textual, and lim.core prints only in its CLI."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _modules(folder: str, package: str):
    for path in sorted((ROOT / folder).rglob("*.py")):
        rel = path.relative_to(ROOT / folder).with_suffix("")
        parts = [p for p in rel.parts if p != "__init__"]
        yield ".".join([package, *parts]), path


def test_core_and_data_never_import_textual():
    names = [m for f, p in (("core", "lim.core"), ("data", "lim.data")) for m, _ in _modules(f, p)]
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
    for name, path in _modules("core", "lim.core"):
        if name.startswith("lim.core.cli"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print":
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not offenders, f"print() in library code: {offenders}"


LAYERS = {
    # importer prefix -> modules it must never import (the CLI composes core and data, the
    # TUI composes everything; the libraries never reach up)
    "lim.core": ("lim.data", "lim.tui", "lim.core.cli"),
    "lim.data": ("lim.tui", "lim.core.cli"),
    "lim.tui": ("lim.core.cli",),
}


def _imports(path: Path) -> list[tuple[int, str]]:
    """Every module a file imports, at any depth (lazy imports inside functions too)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
    return found


def test_the_layers_import_downwards_only():
    offenders = []
    for folder, package in (("core", "lim.core"), ("data", "lim.data"), ("tui", "lim.tui")):
        for name, path in _modules(folder, package):
            if name.startswith("lim.core.cli"):
                continue  # the lim-core application: core and data composed
            for line, module in _imports(path):
                for forbidden in LAYERS[package]:
                    if module == forbidden or module.startswith(forbidden + "."):
                        offenders.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    assert not offenders, offenders


SHIP_NAMES = {"n", "delta", "dx", "dy", "dpsi", "dn", "ddelta"}
"""The built-in ship's input, output and input-deviation names."""

ALLOWED = {
    # the signals table's column of output deviations (beside du), not the ship's dy output
    ("data/migrations.py", "dy"), ("data/records.py", "dy"),
    # the key n (next trial) of the model-against-data screen, not the ship's input
    ("tui/screens/model_data_screen.py", "n"),
}
NOT_YET_GENERIC: set[str] = set()
"""Files still allowed to name the ship (none: the MPC's tuning and scenarios are the
plant's declaration)."""


def test_no_layer_names_the_ship_outside_its_own_modules():
    """A plant declares its names: nothing outside lim.core.plants uses the built-in ship's
    input or output names as values (keys, defaults, choices)."""
    offenders = []
    for folder in ("core", "data", "tui"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = str(path.relative_to(ROOT))
            if rel.startswith("core/plants/") or rel in NOT_YET_GENERIC:
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if (isinstance(node, ast.Constant) and node.value in SHIP_NAMES
                        and (rel, node.value) not in ALLOWED):
                    offenders.append(f"{rel}:{node.lineno}: {node.value!r}")
    assert not offenders, offenders
