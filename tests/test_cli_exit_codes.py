"""``lim-core``'s exit codes are the table its help, the README and docs/cli.md print, for
every command on a damaged, a newer, an empty and a missing database.

A database lim cannot use as a whole is refused with exit 2 and one line naming the file,
before any work: the file keeps every byte and nothing is created beside it (no ``-wal``, no
output file).
"""

from __future__ import annotations

import hashlib
import re
import sqlite3
from pathlib import Path

import pytest
from test_cli_pipes import commands, write_inputs

from lim.core.cli.main import COMMANDS, EXIT_CODES, build_parser, main
from lim.data import Store

ROOT = Path(__file__).resolve().parents[1]
WITH_DB = [c for c in COMMANDS if c not in ("selection", "completion")]  # no database
#: The commands that work on stored trials or models: a missing or empty --db is refused.
NEEDS_STORED = ["trials", "decide", "rescreen", "plan", "identify", "merge", "validate",
                "export", "mpc", "plant", "report", "backup"]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """The commands' input files and a sound lim database of one stored trial."""
    d = tmp_path_factory.mktemp("exit_codes")
    write_inputs(d)
    assert main(["simulate", "--channel", "n", "--std", "0.6", "--period", "10", "--seed",
                 "1", "--duration", "20", "--db", str(d / "sound.db")]) == 0
    with Store.open(d / "sound.db"):
        pass  # closed: the WAL checkpointed into the one file
    return d


def newer(folder: Path, path: Path) -> Path:
    path.write_bytes((folder / "sound.db").read_bytes())
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA user_version = 999")
    conn.commit()
    conn.close()
    return path


def damaged(folder: Path, path: Path) -> Path:
    """The file header kept, the rest of page 1 (the schema's root) overwritten."""
    data = (folder / "sound.db").read_bytes()
    path.write_bytes(data[:100] + b"\xa5" * 4000 + data[4100:])
    return path


def empty(folder: Path, path: Path) -> Path:
    path.write_bytes(b"")
    return path


def state(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir()}


def run(capsys, argv) -> tuple[int, list[str]]:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err.strip().splitlines()


def refused(capsys, folder: Path, db: Path, name: str) -> list[str]:
    argv = commands({"dir": folder, "db": str(db), "model": "1"})[name]
    argv = [a for a in argv if a != "--no-store"]  # simulate: stored, so it opens the store
    if "--db" not in argv:  # plant, dynamics, design, simulate: the database is optional
        argv = [*argv, "--db", str(db)]
    before = state(folder)
    code, err = run(capsys, argv)
    assert code == 2, (argv, err)
    assert len(err) == 1 and db.name in err[0], err
    assert state(folder) == before  # every byte kept, nothing created beside it
    return err


@pytest.mark.parametrize("name", WITH_DB)
@pytest.mark.parametrize("make", [newer, damaged], ids=["newer", "damaged"])
def test_a_newer_or_damaged_database_is_exit_2_and_kept_as_it_was(capsys, folder, name, make):
    if name == "check":
        return  # the one that reports instead: its own test below
    db = make(folder, folder / f"{make.__name__}-{name}.db")
    err = refused(capsys, folder, db, name)
    if make is newer:
        assert "newer than this lim" in err[0]


@pytest.mark.parametrize("name", NEEDS_STORED)
@pytest.mark.parametrize("make", [empty, None], ids=["empty", "missing"])
def test_an_empty_or_missing_database_gets_nothing_written(capsys, folder, name, make):
    db = folder / f"{make.__name__ if make else 'missing'}-{name}.db"
    if make is not None:
        make(folder, db)
    refused(capsys, folder, db, name)
    assert not db.exists() or db.stat().st_size == 0


def test_check_reports_damage_with_1_and_a_newer_sound_file_with_0(capsys, folder):
    for make, code in ((damaged, 1), (newer, 0), (empty, 1)):
        db = make(folder, folder / f"check-{make.__name__}.db")
        before = state(folder)
        assert run(capsys, ["check", "--db", str(db)])[0] == code, make.__name__
        assert state(folder) == before


def test_the_help_the_readme_and_the_docs_give_the_same_exit_codes():
    parser = build_parser()
    subparsers = parser._subparsers._group_actions[0].choices  # argparse has no public walk
    for p in (parser, *subparsers.values()):
        help_text = " ".join(p.format_help().split())
        for code, text in EXIT_CODES.items():
            assert f"{code} {text}" in help_text, (p.prog, code)
    table = (ROOT / "docs" / "cli.md").read_text()
    rows = dict(re.findall(r"^\| (\d+) \| (.+) \|$", table, re.M))
    assert {int(c): t.replace("\\|", "|") for c, t in rows.items()} == EXIT_CODES
    readme = " ".join((ROOT / "README.md").read_text().split())
    said = re.search(r"Exit codes: (.+?)\(\[the table\]", readme).group(1)
    assert sorted(int(c) for c in re.findall(r"(?:^|; |, )(\d+) ", said)) == sorted(EXIT_CODES)
    two = said[said.index("; 2 "):said.index("; 1 ")]
    assert "damaged" in two and "newer" in two and "empty" in two  # the database as input
