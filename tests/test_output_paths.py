"""No output option may destroy the store: every command that writes a file refuses the
database, its -wal and -shm, and any other SQLite database in use, while a second process
holds the database and keeps deciding; nothing existing is replaced without --force, and what
is written lands atomically."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from test_store_processes import seed_db

from lim.core.base.errors import BadInput
from lim.core.base.output_file import check_output, write_atomic

HERE = Path(__file__).resolve().parent
LIM_CORE = [sys.executable, "-m", "lim.core.cli.main"]

HOLDER = textwrap.dedent(f"""
import sys
sys.path.insert(0, {str(HERE)!r})
from test_store_processes import seed_db
from lim.data import Store
db, first = sys.argv[1], int(sys.argv[2])
seed_db(db, 40) if first == 1 else None
store = Store.open(db)
for tid in range(first, first + 10):
    store.decisions.decide(tid, "approve", "holder")
print("ready", flush=True)
sys.stdin.readline()               # the commands run meanwhile
for tid in range(first + 10, first + 20):
    store.decisions.decide(tid, "reject", "holder")
store.close()
print("closed", flush=True)
""")

COMMANDS = {
    "simulate": ["simulate", "--channel", "n", "--std", "0.6", "--period", "10", "--seed", "1",
                 "--duration", "20", "--out"],
    "export": ["export", "1", "--format", "json", "-o"],
    "backup": ["backup", "-o"],
    "report": ["report", "--no-mpc", "-o"],
    "plan": ["plan", "--channel", "n", "--format", "csv", "-o"],
    "batch": ["batch", "-o"],
}


def cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([*LIM_CORE, *argv], capture_output=True, text=True, timeout=120)


def hold(db: Path, first: int = 1) -> subprocess.Popen:
    child = subprocess.Popen([sys.executable, "-c", HOLDER, str(db), str(first)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready", child.stderr.read()
    return child


def release(child: subprocess.Popen) -> None:
    child.stdin.write("go\n")
    child.stdin.flush()
    assert child.stdout.readline().strip() == "closed", child.stderr.read()
    assert child.wait(timeout=30) == 0


def decisions(db: Path) -> list[tuple[int, str]]:
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        return conn.execute("SELECT trial_id, verdict FROM decisions ORDER BY id").fetchall()
    finally:
        conn.close()


def test_no_output_option_names_the_database_or_its_companions(tmp_path):
    db = tmp_path / "lim.db"
    child = hold(db)
    refused = []
    for name, argv in COMMANDS.items():
        for target in (db, Path(f"{db}-wal"), Path(f"{db}-shm")):
            # --force: even when told to replace a file
            done = cli(*argv, str(target), "--force", "--db", str(db))
            lines = done.stderr.strip().splitlines()
            refused.append((name, target.name))
            assert done.returncode == 2, (name, target, done.stderr)
            assert len(lines) == 1 and str(target.name) in lines[0], done.stderr
            assert Path(f"{db}-wal").exists() and Path(f"{db}-shm").exists(), (
                f"{name} -> {target.name}: a live companion was removed")
    release(child)
    assert decisions(db) == [(t, "approve") for t in range(1, 11)] + [
        (t, "reject") for t in range(11, 21)]
    assert len(refused) == 18


def test_another_database_in_use_is_never_written_over(tmp_path):
    """Outputs aimed at a database another lim process holds (not this command's --db)."""
    mine, theirs = tmp_path / "mine.db", tmp_path / "theirs.db"
    seed_db(mine, 3)
    child = hold(theirs)
    for name, argv in COMMANDS.items():
        done = cli(*argv, str(theirs), "--force", "--db", str(mine))
        assert done.returncode == 2, (name, done.stderr)
        assert "SQLite database" in done.stderr and len(done.stderr.strip().splitlines()) == 1
    release(child)
    assert len(decisions(theirs)) == 20


def test_a_backup_replaces_an_idle_database_only_with_force(tmp_path):
    db, old = tmp_path / "lim.db", tmp_path / "old-backup.db"
    child = hold(db)
    first = cli("backup", "-o", str(old), "--db", str(db))
    assert first.returncode == 0, first.stderr
    again = cli("backup", "-o", str(old), "--db", str(db))
    assert again.returncode == 2 and "--force" in again.stderr
    forced = cli("backup", "-o", str(old), "--force", "--db", str(db))
    assert forced.returncode == 0, forced.stderr
    release(child)
    assert len(decisions(db)) == 20
    assert len(decisions(old)) == 10  # the copy as of its instant, self-contained
    assert not Path(f"{old}-wal").exists()


def test_an_output_is_replaced_only_with_force(tmp_path):
    db = tmp_path / "lim.db"
    child = hold(db)
    target = tmp_path / "signals.npz"
    target.write_bytes(b"keep me")
    argv = [*COMMANDS["simulate"], str(target), "--db", str(db)]
    refused = cli(*argv)
    assert refused.returncode == 2 and "exists; use --force" in refused.stderr
    assert target.read_bytes() == b"keep me"
    forced = cli(*argv, "--force")
    assert forced.returncode == 0, forced.stderr
    assert target.read_bytes()[:2] == b"PK"  # the npz (a zip archive) in its place
    release(child)
    assert len(decisions(db)) == 20
    assert not list(tmp_path.glob(".*.tmp")), "a temporary file was left behind"


# --------------------------------------------------------------- the rule, in process

def test_check_output_names_each_refusal(tmp_path):
    db = tmp_path / "lim.db"
    sqlite3.connect(db).execute("CREATE TABLE t (x)").connection.close()
    cases = {
        str(db): "is the database itself",
        f"{db}-wal": "write-ahead log",
        f"{db}-shm": "shared-memory index",
        f"{db}-journal": "journal",
    }
    for path, words in cases.items():
        with pytest.raises(BadInput, match=words):
            check_output(path, protected=[db], overwrite=True)
    link = tmp_path / "hard.db"
    os.link(db, link)
    with pytest.raises(BadInput, match="database itself"):
        check_output(link, protected=[db], overwrite=True)
    sym = tmp_path / "sym.json"
    sym.symlink_to(db)
    with pytest.raises(BadInput, match="database itself"):
        check_output(sym, protected=[db], overwrite=True)
    # unprotected, but SQLite's own names and files still refused
    with pytest.raises(BadInput, match="write-ahead log"):
        check_output(f"{db}-wal", overwrite=True)
    with pytest.raises(BadInput, match="is an SQLite database"):
        check_output(db, overwrite=True)
    assert check_output(db, overwrite=True, database=True) == db  # idle: a backup may
    Path(f"{db}-wal").write_bytes(b"")
    with pytest.raises(BadInput, match="in use"):
        check_output(db, overwrite=True, database=True)
    with pytest.raises(BadInput, match="does not exist"):
        check_output(tmp_path / "missing" / "x.json")
    with pytest.raises(BadInput, match="directory"):
        check_output(tmp_path)
    with pytest.raises(BadInput, match="empty path"):
        check_output(" ")


def test_write_atomic_leaves_the_old_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "model.json"
    target.write_text("old")

    def fail(f):
        f.write(b"half")
        raise RuntimeError("disk gone")

    with pytest.raises(RuntimeError):
        write_atomic(target, fail)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["model.json"]
