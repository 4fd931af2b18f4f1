"""The marker table in conftest.py stays in step with the tests it marks.

A module missing from the table, a test renamed away from its entry, or a new test that spawns
a process or drives the TUI without saying so would silently change what ``pytest -m "not
slow"`` (the fast tier) or ``-m "not process"`` runs.
"""

from __future__ import annotations

import ast
import re
import tomllib
from functools import cache
from pathlib import Path

import pytest
from conftest import FAST, MARKS, SAMPLED, SNAPSHOT_TEXTUAL, markers_of

HERE = Path(__file__).resolve().parent
MODULES = sorted(p.name for p in HERE.glob("test_*.py"))

# what a test's source (or a fixture or helper of its module it uses) shows it does
DOES = {
    "process": re.compile(r"subprocess\.|Popen|sys\.executable|multiprocessing|ProcessPool"
                          r"|[\"']--workers[\"']|os\.fork|SIGKILL"),
    "tui": re.compile(r"run_test\(|open_board\(|snap_compare|\bpilot\b"),
    "browser": re.compile(r"[Cc]hromium"),
}


def registered() -> set[str]:
    ini = tomllib.loads((HERE.parent / "pyproject.toml").read_text())["tool"]["pytest"]
    return {line.split(":")[0] for line in ini["ini_options"]["markers"]}


@cache
def functions(module: str) -> dict[str, ast.FunctionDef]:
    tree = ast.parse((HERE / module).read_text())
    return {n.name: n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}


@cache
def direct(module: str) -> dict[str, tuple[set[str], set[str]]]:
    """Per function of a module: what its own source does, and the module's functions it uses."""
    source, funcs = (HERE / module).read_text(), functions(module)
    out = {}
    for name, node in funcs.items():
        text = ast.get_source_segment(source, node)
        used = {c.func.id for c in ast.walk(node) if isinstance(c, ast.Call)
                and isinstance(c.func, ast.Name)} | {a.arg for a in node.args.args}
        out[name] = ({m for m, pattern in DOES.items() if pattern.search(text)},
                     used & set(funcs) - {name})
    return out


def what_it_does(module: str, name: str) -> set[str]:
    """The markers a test's source calls for, its module's fixtures and helpers included."""
    table, found, todo, seen = direct(module), set(), [name], {name}
    while todo:
        does, uses = table[todo.pop()]
        found |= does
        todo += uses - seen
        seen |= uses
    return found


def test_every_module_is_in_the_table_and_every_entry_is_a_module():
    assert sorted(MARKS) == MODULES


@pytest.mark.parametrize("module", MODULES)
def test_entries_name_tests_that_exist_and_registered_markers(module):
    tests = {n for n in functions(module) if n.startswith("test_")}
    entries = MARKS.get(module)
    assert entries is not None, f"add {module!r} to MARKS in tests/conftest.py"
    assert set(entries) - {"*"} <= tests, "the table names tests the module does not have"
    used = {m for marks in entries.values() for m in marks.split()}
    assert used - {FAST} <= registered()
    if any(FAST in marks.split() for marks in entries.values()):
        assert "slow" in entries.get("*", "").split(), f"{FAST!r} only keeps a slow module's test"


def test_sampled_corpora_are_parametrised_tests_of_the_table():
    for (module, name), every in SAMPLED.items():
        assert module in MARKS and every > 1
        decorators = [ast.unparse(d) for d in functions(module)[name].decorator_list]
        assert any(d.startswith("pytest.mark.parametrize") for d in decorators), name


@pytest.mark.parametrize("module", MODULES)
def test_a_test_that_spawns_or_drives_the_tui_says_so(module):
    missing = {}
    for name in functions(module):
        if name.startswith("test_"):
            lacks = what_it_does(module, name) - markers_of(module, name, None)
            if lacks:
                missing[name] = sorted(lacks)
    assert not missing, f"add to MARKS[{module!r}] in tests/conftest.py: {missing}"


def test_the_collected_tests_carry_the_table_s_markers(request):
    for item in request.session.items:
        indices = getattr(item, "callspec", None) and item.callspec.indices
        case = next(iter(indices.values())) if indices and len(indices) == 1 else None
        want = markers_of(item.path.name, item.originalname, case)
        assert want <= {m.name for m in item.iter_markers()}, item.nodeid


def test_the_fast_tier_samples_a_corpus_and_keeps_a_tui_test_of_a_slow_module():
    module = "test_bad_input_corpus.py"
    name = "test_bad_input_is_one_line_exit_2_and_stores_nothing"
    every = SAMPLED[(module, name)]
    assert "slow" not in markers_of(module, name, 0)
    assert "slow" not in markers_of(module, name, every)
    assert "slow" in markers_of(module, name, 1)
    assert markers_of("test_tui_review.py", "test_home_filters_and_counts", None) == {"tui"}
    assert markers_of("test_tui_review.py", "test_navigation_and_next_pending", None) == {
        "tui", "slow"}


def test_the_snapshots_are_pinned_to_a_textual_the_pyproject_allows():
    from packaging.requirements import Requirement
    from packaging.version import Version

    deps = tomllib.loads((HERE.parent / "pyproject.toml").read_text())["project"]["dependencies"]
    textual = next(Requirement(d) for d in deps if Requirement(d).name == "textual")
    assert Version(SNAPSHOT_TEXTUAL) in textual.specifier
