"""The README and the reference pages in docs/ say what the program does and lead where they
say: the README's links resolve, every page is in the MkDocs nav (so the built site has it),
and the reference lists every command option, every workbench key and every database column
the program has. (``mkdocs build --strict`` itself runs in CI, not here.)"""

import argparse
import re
import sqlite3
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MKDOCS = ROOT / "mkdocs.yml"

INSTALL_AND_RUN = (
    "python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/lim-core batch")
INSTALL_AND_TEST = ('python3 -m venv .venv && .venv/bin/pip install ".[test]" && '
                    ".venv/bin/python -m pytest -q")

LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
"""A Markdown inline link; group 1 is its target."""


def _code_free(text: str) -> str:
    """Markdown without its fenced blocks and code spans (a ``[x](y)`` there is no link)."""
    text = re.sub(r"(?ms)^```.*?^```", "", text)
    return re.sub(r"`[^`\n]*`", "", text)


def _relative_links(path: Path) -> list[str]:
    return [t for t in LINK.findall(_code_free(path.read_text()))
            if not re.match(r"[a-z][a-z0-9+.-]*:", t) and not t.startswith("#")]


def _nav_pages() -> list[str]:
    """Every page file the nav of mkdocs.yml names, nested sections included."""
    pages: list[str] = []

    def walk(node):
        if isinstance(node, str):
            pages.append(node)
        elif isinstance(node, list):
            for item in node:
                walk(item)
        elif isinstance(node, dict):
            for value in node.values():
                walk(value)

    walk(yaml.safe_load(MKDOCS.read_text())["nav"])
    return pages


def _section(text: str, heading: str) -> str:
    """The text under a heading line, up to the next heading of the same or a higher level."""
    level = len(heading) - len(heading.lstrip("#"))
    lines = text.splitlines()
    start = lines.index(heading)
    out = []
    for line in lines[start + 1:]:
        m = re.match(r"(#+) ", line)
        if m and len(m.group(1)) <= level:
            break
        out.append(line)
    return "\n".join(out)


def test_the_readme_starts_with_the_two_commands_and_ci_runs_the_second():
    lines = README.read_text().splitlines()
    first_block = lines[lines.index("```bash") + 1:][:2]
    assert first_block == [INSTALL_AND_RUN, INSTALL_AND_TEST]
    assert lines.index("```bash") < 5  # first, right under the title
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert INSTALL_AND_TEST in ci


def test_every_relative_link_of_the_readme_resolves():
    links = _relative_links(README)
    assert links, "the README leads into docs/"
    for target in links:
        path = target.split("#", 1)[0]
        assert (ROOT / path).exists(), f"README links to {target}, which does not exist"


def test_the_readme_links_to_every_docs_page_it_names_and_they_are_in_the_nav():
    nav = set(_nav_pages())
    to_docs = [t.split("#", 1)[0] for t in _relative_links(README) if t.startswith("docs/")]
    assert "docs/index.md" in to_docs
    for target in to_docs:
        assert target.removeprefix("docs/") in nav, f"README links to {target}, not in the nav"


def test_every_page_under_docs_is_in_the_nav_and_every_nav_entry_exists():
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    nav = _nav_pages()
    assert len(nav) == len(set(nav)), "a page listed twice in the nav"
    assert set(nav) == pages, (f"left out of mkdocs.yml's nav: {sorted(pages - set(nav))}; "
                               f"in the nav but missing: {sorted(set(nav) - pages)}")


def test_the_site_is_built_strictly_from_docs():
    config = yaml.safe_load(MKDOCS.read_text())
    assert config["strict"] is True and config["docs_dir"] == "docs"
    # under strict, these warnings fail the build: a page left out, a broken link or anchor
    assert config["validation"]["nav"]["omitted_files"] == "warn"
    assert config["validation"]["links"]["not_found"] == "warn"
    assert config["validation"]["links"]["anchors"] == "warn"


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    from lim.core.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


SHARED_OPTIONS = {"-h", "--help", "--json", "--db", "--plant", "--operating-point", "--band",
                  "--set"}
"""Documented once at the top of docs/cli.md, not in each command's table."""


@pytest.mark.parametrize("command", sorted(_subcommands()))
def test_the_commands_page_lists_exactly_the_options_of_each_command(command):
    parser = _subcommands()[command]
    section = _section((DOCS / "cli.md").read_text(), f"### `{command}`")
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    documented = {flag for row in rows
                  for flag in re.findall(r"`(--?[\w-]+)`", row.split(" | ")[0])}
    actual = {o for a in parser._actions for o in a.option_strings} - SHARED_OPTIONS
    assert documented == actual, (f"lim-core {command}: undocumented {sorted(actual - documented)},"
                                  f" documented but gone {sorted(documented - actual)}")


def test_the_workbench_page_lists_every_key_the_help_lists():
    from lim.tui.app import LimApp
    from lim.tui.screens.help_screen import help_rows

    pretty = {"slash": "/", "left_square_bracket": "[", "right_square_bracket": "]"}
    table = _section((DOCS / "workbench.md").read_text(), "## Every key")
    documented = set()
    for row in table.splitlines():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        if len(cells) == 3:
            documented.add((cells[0], tuple(re.findall(r"`([^`]+)`", cells[1]))))
    for section, keys, description, _ in help_rows(LimApp):
        shown = tuple(pretty.get(k.strip(), k.strip()) for k in keys.split(","))
        assert (section, shown) in documented, f"{section}: {keys} ({description}) missing"


def test_the_storage_page_lists_every_table_and_column_of_a_new_database(tmp_path):
    from lim.data import Store

    Store.open(tmp_path / "new.db").close()
    db = sqlite3.connect(tmp_path / "new.db")
    tables = [n for (n,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'table' "
                                       "AND name NOT LIKE 'sqlite_%'")]
    version = db.execute("PRAGMA user_version").fetchone()[0]
    schema = _section((DOCS / "storage.md").read_text(), "## The database schema")
    assert f"Schema version {version} " in schema
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `(\w+)` \| ([^|]*) \|", schema,
                                                         re.M)}
    assert set(rows) == set(tables)
    for table in tables:
        columns = [c[1] for c in db.execute(f"PRAGMA table_info('{table}')")]
        assert re.findall(r"`(\w+)`", rows[table]) == columns, table


def test_the_layout_page_lists_the_public_api():
    import lim.core

    section = _section((DOCS / "layout.md").read_text(), "## From Python: the public API")
    table = [row for row in section.splitlines() if row.startswith("| ")]
    listed = {name for row in table for name in re.findall(r"`(\w+)`", row.split(" | ")[-1])}
    assert listed == set(lim.core.__all__) - {"__version__"}
